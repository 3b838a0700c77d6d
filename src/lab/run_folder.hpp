#pragma once
// What a run writes into its folder, so that an earlier run is never overwritten by accident
// (`flexdem run` refuses without --force) and, with --force, is cleared completely (a stale
// summary.json or checkpoint must not survive into the new run).
#include <filesystem>
#include <vector>

namespace flexdem {

/// The files of a run folder that show a run was started there (config.toml, series.csv,
/// log.txt, summary.json, checkpoints), those present.
std::vector<std::filesystem::path> run_outputs_present(const std::filesystem::path& dir);

/// Removes everything a run writes (the files above, pieces.csv, summary.txt, error.txt,
/// specimen files, vtk/*.vtp|pvd, plots/*.png) and nothing else; `keep` is spared (a
/// specimen.file that lies in the folder).
void clear_run_outputs(const std::filesystem::path& dir, const std::vector<std::filesystem::path>& keep = {});

}  // namespace flexdem
