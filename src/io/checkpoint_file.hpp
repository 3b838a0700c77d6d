#pragma once
// Checkpoint files of a run folder: two generations, checkpoint.bin (the latest) and
// checkpoint.prev.bin (the one before), so that a latest one that is truncated or corrupt
// (a kill or a full disk mid-write, a bad sector) falls back to the previous one.
//
// Each file frames an Archive payload (io/archive.hpp):
//   magic "FLEXDEMC" | u32 format version | u64 payload length | u64 FNV-1a checksum | payload
// and is written durably: a temp file, fsync, rename the latest to .prev, rename the temp
// file to the latest, fsync the folder. Between the two renames only .prev exists, and the
// reader takes it.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace flexdem {

inline constexpr std::uint32_t kCheckpointFormat = 8;

std::filesystem::path latest_checkpoint(const std::filesystem::path& run_dir);    // checkpoint.bin
std::filesystem::path previous_checkpoint(const std::filesystem::path& run_dir);  // checkpoint.prev.bin

/// The framed bytes of a payload, and back: unframe throws InputError saying what is wrong
/// (not a checkpoint, another format version, truncated, checksum mismatch).
std::string frame_checkpoint(std::string_view payload);
std::string unframe_checkpoint(std::string_view bytes);

/// Writes a new latest checkpoint, the old latest becoming the previous one.
void write_checkpoint(const std::filesystem::path& run_dir, std::string_view payload);

struct LoadedCheckpoint {
  std::string payload;
  std::filesystem::path file;           // the file it came from
  std::vector<std::string> rejected;    // "FILE: why" for every newer file that failed the checks
};
/// The newest good checkpoint of the folder; nullopt when there is none at all. InputError
/// (listing every file and why) when files exist but none passes the checks.
std::optional<LoadedCheckpoint> read_checkpoint(const std::filesystem::path& run_dir);

bool has_checkpoint(const std::filesystem::path& run_dir);
void remove_checkpoints(const std::filesystem::path& run_dir);

}  // namespace flexdem
