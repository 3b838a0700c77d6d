#include "io/atomic_file.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <system_error>

#include "core/types.hpp"

namespace flexdem {

namespace fs = std::filesystem;

namespace {

std::runtime_error write_error(const fs::path& path, const std::string& why) {
  return std::runtime_error(fmt::format("cannot write file '{}': {}", path.string(), why));
}

void make_parent(const fs::path& path) {
  std::error_code ec;
  if (!path.has_parent_path()) return;
  fs::create_directories(path.parent_path(), ec);
  if (ec) throw write_error(path, fmt::format("cannot create folder '{}': {}", path.parent_path().string(), ec.message()));
}

void write_stream(const fs::path& tmp, std::span<const std::string_view> parts) {
  std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
  if (!out) throw write_error(tmp, std::strerror(errno));
  for (std::string_view part : parts) out.write(part.data(), static_cast<std::streamsize>(part.size()));
  out.flush();
  out.close();
  if (out.fail()) throw write_error(tmp, std::strerror(errno));
}

void write_synced(const fs::path& path, std::span<const std::string_view> parts) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw write_error(path, std::strerror(errno));
  for (std::string_view content : parts) {
    std::size_t done = 0;
    while (done < content.size()) {
      const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const std::string why = std::strerror(errno);
        ::close(fd);
        throw write_error(path, why);
      }
      done += static_cast<std::size_t>(n);
    }
  }
  if (::fsync(fd) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    throw write_error(path, "fsync: " + why);
  }
  if (::close(fd) != 0) throw write_error(path, std::strerror(errno));
}

}  // namespace

void write_file_synced(const fs::path& path, std::string_view content) {
  write_synced(path, std::span<const std::string_view>(&content, 1));
}

void sync_folder(const fs::path& folder) {
  const fs::path f = folder.empty() ? fs::path(".") : folder;
  const int fd = ::open(f.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) throw write_error(f, std::strerror(errno));
  const int rc = ::fsync(fd);
  const std::string why = rc != 0 ? std::strerror(errno) : "";
  ::close(fd);
  if (rc != 0) throw write_error(f, "fsync of the folder: " + why);
}

void write_file_atomic(const fs::path& path, std::string_view content, Durability durability) {
  write_file_atomic(path, std::span<const std::string_view>(&content, 1), durability);
}

void write_file_atomic(const fs::path& path, std::span<const std::string_view> parts, Durability durability) {
  make_parent(path);
  // Same folder as the target: rename is atomic only within one file system.
  fs::path tmp = path;
  tmp += ".tmp";
  std::error_code ec;
  try {
    if (durability == Durability::Fsync) write_synced(tmp, parts);
    else write_stream(tmp, parts);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    const std::string why = ec.message();
    fs::remove(tmp, ec);
    throw write_error(path, fmt::format("cannot rename '{}' over it: {}", tmp.string(), why));
  }
  if (durability == Durability::Fsync) sync_folder(path.parent_path());
}

std::string read_file(const fs::path& path) {
  const auto fail = [&](const std::string& why) {
    return InputError(fmt::format("cannot read file '{}': {}", path.string(), why));
  };
  std::error_code ec;
  const auto st = fs::status(path, ec);
  if (!fs::exists(st)) throw fail("no such file");
  if (fs::is_directory(st)) throw fail("it is a folder");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw fail(std::strerror(errno));
  std::string content{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  if (in.bad()) throw fail("read error");
  return content;
}

}  // namespace flexdem
