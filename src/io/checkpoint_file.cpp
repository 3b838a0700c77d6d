#include "io/checkpoint_file.hpp"

#include <fmt/format.h>

#include <cstring>
#include <system_error>

#include "core/types.hpp"
#include "io/atomic_file.hpp"

namespace flexdem {

namespace fs = std::filesystem;

namespace {

constexpr char kMagic[8] = {'F', 'L', 'E', 'X', 'D', 'E', 'M', 'C'};
constexpr std::size_t kHeader = sizeof(kMagic) + sizeof(std::uint32_t) + 2 * sizeof(std::uint64_t);

/// FNV-1a, 64 bit: catches truncation, flipped bits and torn writes (not an attacker).
std::uint64_t fnv1a(std::string_view bytes) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (const char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ull;
  }
  return h;
}

template <class T>
void put(std::string& out, T v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
template <class T>
T get(std::string_view in, std::size_t at) {
  T v;
  std::memcpy(&v, in.data() + at, sizeof(T));
  return v;
}

}  // namespace

fs::path latest_checkpoint(const fs::path& run_dir) { return run_dir / "checkpoint.bin"; }
fs::path previous_checkpoint(const fs::path& run_dir) { return run_dir / "checkpoint.prev.bin"; }

std::string frame_checkpoint(std::string_view payload) {
  std::string out(kMagic, sizeof(kMagic));
  put(out, kCheckpointFormat);
  put(out, static_cast<std::uint64_t>(payload.size()));
  put(out, fnv1a(payload));
  out += payload;
  return out;
}

std::string unframe_checkpoint(std::string_view bytes) {
  if (bytes.size() < kHeader || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
    throw InputError(bytes.size() < kHeader ? "truncated (shorter than the header)" : "not a flexdem checkpoint");
  const auto version = get<std::uint32_t>(bytes, sizeof(kMagic));
  if (version != kCheckpointFormat)
    throw InputError(fmt::format("format version {}, this build reads version {}", version, kCheckpointFormat));
  const auto length = get<std::uint64_t>(bytes, sizeof(kMagic) + 4);
  const auto checksum = get<std::uint64_t>(bytes, sizeof(kMagic) + 12);
  if (bytes.size() - kHeader != length)
    throw InputError(fmt::format("truncated ({} bytes of payload, the header says {})", bytes.size() - kHeader, length));
  const std::string_view payload = bytes.substr(kHeader);
  if (fnv1a(payload) != checksum) throw InputError("checksum mismatch (the file is corrupt)");
  return std::string(payload);
}

void write_checkpoint(const fs::path& run_dir, std::string_view payload) {
  fs::create_directories(run_dir);
  const fs::path latest = latest_checkpoint(run_dir), prev = previous_checkpoint(run_dir);
  fs::path tmp = latest;
  tmp += ".tmp";
  write_file_synced(tmp, frame_checkpoint(payload));
  std::error_code ec;
  if (fs::exists(latest)) {
    fs::rename(latest, prev, ec);
    if (ec) throw std::runtime_error(fmt::format("cannot rename '{}': {}", latest.string(), ec.message()));
  }
  fs::rename(tmp, latest, ec);
  if (ec) throw std::runtime_error(fmt::format("cannot rename '{}': {}", tmp.string(), ec.message()));
  sync_folder(run_dir);
}

std::optional<LoadedCheckpoint> read_checkpoint(const fs::path& run_dir) {
  LoadedCheckpoint out;
  bool any = false;
  for (const fs::path& f : {latest_checkpoint(run_dir), previous_checkpoint(run_dir)}) {
    if (!fs::exists(f)) continue;
    any = true;
    try {
      out.payload = unframe_checkpoint(read_file(f));
      out.file = f;
      return out;
    } catch (const InputError& e) {
      out.rejected.push_back(fmt::format("{}: {}", f.string(), e.what()));
    }
  }
  if (!any) return std::nullopt;
  std::string why;
  for (const auto& r : out.rejected) why += "\n  " + r;
  throw InputError(fmt::format("no usable checkpoint in '{}':{}", run_dir.string(), why));
}

bool has_checkpoint(const fs::path& run_dir) {
  return fs::exists(latest_checkpoint(run_dir)) || fs::exists(previous_checkpoint(run_dir));
}

void remove_checkpoints(const fs::path& run_dir) {
  std::error_code ec;
  fs::remove(latest_checkpoint(run_dir), ec);
  fs::remove(previous_checkpoint(run_dir), ec);
  fs::path tmp = latest_checkpoint(run_dir);
  tmp += ".tmp";
  fs::remove(tmp, ec);
}

}  // namespace flexdem
