#pragma once
// Whole-file reads and writes.
//
// Output files are written to "<path>.tmp" and renamed over the target, so a
// reader (ParaView following a run, a script polling a CSV) never sees a
// half-written file, and a run killed mid-write leaves the previous version
// intact. Not durable against power loss (no fsync): snapshots are cheap to redo.
#include <filesystem>
#include <string>
#include <string_view>

namespace flexdem {

/// Replaces `path` with `content` in one step; creates missing parent folders.
/// Throws std::runtime_error naming the path when anything fails.
void write_file_atomic(const std::filesystem::path& path, std::string_view content);

/// The whole file as bytes. Throws InputError "cannot read file 'X': <why>".
std::string read_file(const std::filesystem::path& path);

}  // namespace flexdem
