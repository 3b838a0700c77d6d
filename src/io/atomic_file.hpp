#pragma once
// Whole-file reads and writes.
//
// Output files are written to "<path>.tmp" and renamed over the target, so a
// reader (ParaView following a run, a script polling a CSV) never sees a
// half-written file, and a run killed mid-write leaves the previous version
// intact. By default not durable against power loss (no fsync): snapshots are cheap to redo;
// checkpoints ask for Durability::Fsync (the data, then the folder entry, reach the disk).
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

namespace flexdem {

enum class Durability { Rename, Fsync };

/// Replaces `path` with `content` in one step; creates missing parent folders.
/// Throws std::runtime_error naming the path when anything fails.
void write_file_atomic(const std::filesystem::path& path, std::string_view content,
                       Durability durability = Durability::Rename);
/// The same with the content in parts, written one after the other (a large table's header and
/// body without joining them into one more copy first).
void write_file_atomic(const std::filesystem::path& path, std::span<const std::string_view> parts,
                       Durability durability = Durability::Rename);

/// Writes `content` to `path` (created or truncated) and fsyncs it: not atomic by itself, the
/// first half of a durable replace (see io/checkpoint_file.cpp). Throws std::runtime_error.
void write_file_synced(const std::filesystem::path& path, std::string_view content);
/// fsync of a folder: makes the renames inside it durable. Throws std::runtime_error.
void sync_folder(const std::filesystem::path& folder);

/// The whole file as bytes. Throws InputError "cannot read file 'X': <why>".
std::string read_file(const std::filesystem::path& path);

}  // namespace flexdem
