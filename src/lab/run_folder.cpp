#include "lab/run_folder.hpp"

#include <algorithm>
#include <array>
#include <string_view>
#include <system_error>

namespace flexdem {

namespace fs = std::filesystem;

namespace {

constexpr std::array<std::string_view, 6> kMarkers{"config.toml", "series.csv", "log.txt", "summary.json",
                                                   "checkpoint.bin", "checkpoint.prev.bin"};
constexpr std::array<std::string_view, 7> kOthers{"pieces.csv", "summary.txt", "error.txt", "specimen.csv",
                                                  "specimen.walls.csv", "checkpoint.bin.tmp", "plots.log"};

bool same_file(const fs::path& a, const std::vector<fs::path>& keep) {
  std::error_code ec;
  return std::any_of(keep.begin(), keep.end(), [&](const fs::path& k) { return fs::equivalent(a, k, ec); });
}

/// Files of `sub` whose extension is one of `exts`, then the folder if it is left empty.
void remove_in(const fs::path& sub, std::initializer_list<std::string_view> exts) {
  std::error_code ec;
  if (!fs::is_directory(sub, ec)) return;
  std::vector<fs::path> doomed;
  for (const auto& e : fs::directory_iterator(sub, ec)) {
    const std::string ext = e.path().extension().string();
    if (e.is_regular_file(ec) && std::find(exts.begin(), exts.end(), ext) != exts.end()) doomed.push_back(e.path());
  }
  for (const auto& f : doomed) fs::remove(f, ec);
  if (fs::is_empty(sub, ec)) fs::remove(sub, ec);
}

}  // namespace

std::vector<fs::path> run_outputs_present(const fs::path& dir) {
  std::vector<fs::path> out;
  std::error_code ec;
  for (const auto name : kMarkers)
    if (fs::exists(dir / name, ec)) out.push_back(dir / name);
  return out;
}

void clear_run_outputs(const fs::path& dir, const std::vector<fs::path>& keep) {
  std::error_code ec;
  const auto drop = [&](std::string_view name) {
    const fs::path f = dir / name;
    if (fs::exists(f, ec) && !same_file(f, keep)) fs::remove(f, ec);
  };
  for (const auto name : kMarkers) drop(name);
  for (const auto name : kOthers) drop(name);
  remove_in(dir / "vtk", {".vtp", ".pvd", ".tmp"});
  remove_in(dir / "plots", {".png", ".tmp"});
}

}  // namespace flexdem
