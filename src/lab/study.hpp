#pragma once
// Parameter studies (`flexdem study CONFIG`): a config whose [study] table declares a sweep.
//
//   [study]
//   name = "nl-sweep"                    # folder runs/<name> (default: the config file's stem)
//   vary = ["test.layers"]               # dotted keys, varied as a full product
//   values = [[5, 10, 15, 20]]           # one list per key of `vary`
//   also = [{ name = "rigid", "test.boundary" = "rigid" }]   # extra cases: overrides (+ optional name)
//   share_specimen = true                # prepare one specimen and load it in every case
//   plot_strains = [0, 5, 10]            # axial strains [%] of the boundary shape plot (default: spread)
//
// Every case is the rest of the file (the base config) plus its overrides, and runs as its own
// `flexdem run` process in DIR/<case>/ (input.toml: the case's config; console.txt: its output).
// With share_specimen, a prepare-only case DIR/_specimen/ (base config, rigid walls, no shearing)
// makes the consolidated specimen first and every case loads it (`specimen.file`), reconsolidating
// at its own sigma3; cases that vary specimen.*, run.seed or run.dimension get a specimen of their own.
// A case whose folder holds summary.json is skipped, so an interrupted study resumes. At the end
// DIR/report.md and DIR/summary.csv tabulate every case, and DIR/plots/ overlays them.
#include <cstddef>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace flexdem {

struct StudyCase {
  std::string name;                    // folder under the study folder
  std::vector<std::string> overrides;  // "key=value" (TOML values) on the base config, in order
  int specimen_source = -1;            // index of the case that prepares this case's specimen; -1: none
  bool prepare_only = false;           // a "_specimen" case: not in the report
  std::string input_toml;              // the case's complete config, written to DIR/<case>/input.toml
};

struct StudyPlan {
  std::string name;
  std::filesystem::path config;
  std::filesystem::path dir;           // the study folder
  int dimension = 2;
  std::vector<StudyCase> cases;        // prepare-only cases first
  std::vector<double> plot_strains;    // [%]
};

/// Reads the [study] table of `config` and checks every case's config (unknown keys, ranges) before
/// anything runs: InputError naming the case and the key. `out_dir`: the study folder (empty:
/// runs/<study name>); the cases load their specimen from there.
StudyPlan read_study(const std::filesystem::path& config, const std::filesystem::path& out_dir = {});

struct StudyOptions {
  int jobs = 2;                        // cases run at the same time
  bool plots = true;
  bool quiet = false;                  // no per-case lines
  std::filesystem::path executable;    // the flexdem binary that runs the cases
  std::optional<std::filesystem::path> plot_script;  // scripts/plot_run.py; none: no plots
};

enum class CaseStatus { Done, Skipped, Failed };

struct CaseOutcome {
  CaseStatus status = CaseStatus::Failed;
  double seconds = 0.0;                // wall time of this run (0 when skipped)
  std::string message;                 // why it failed, or a warning (config changed since it ran)
};

struct StudyResult {
  std::filesystem::path dir;
  std::vector<CaseOutcome> outcomes;   // one per plan case
  std::size_t ran = 0, skipped = 0, failed = 0;
  bool plots_made = false;
};

/// Runs the missing cases (at most opt.jobs at a time), then writes report.md, summary.csv and plots/.
StudyResult run_study(const StudyPlan& plan, const StudyOptions& opt);

/// report.md from the case folders' summary.json; `plots`: PNG paths relative to plan.dir.
std::string study_report(const StudyPlan& plan, const std::vector<CaseOutcome>& outcomes,
                         const std::vector<std::string>& plots, int jobs = 1);

// ---- processes and helper scripts (shared with the command line) --------------------------------

/// The running executable (/proc/self/exe), else argv0 made absolute.
std::filesystem::path self_executable(const char* argv0);

/// scripts/plot_run.py: $FLEXDEM_PLOT_SCRIPT, then beside the executable (../share/flexdem/,
/// ./scripts/, ../scripts/, ../../scripts/: installed, or build/<preset>/flexdem in the source
/// tree), then `fallback` (the source tree the binary was built from).
std::optional<std::filesystem::path> find_plot_script(const std::filesystem::path& executable,
                                                      const std::filesystem::path& fallback = {});

/// $FLEXDEM_PYTHON, else /usr/bin/python3 (where matplotlib is installed), else python3 on PATH.
std::string python_interpreter();

/// Starts argv (argv[0] a path or a name on PATH) with stdout and stderr to `output` (empty:
/// inherited) and `env` ("NAME=value") added to the environment. Returns the pid; throws
/// std::runtime_error if it cannot start.
int start_process(const std::vector<std::string>& argv, const std::filesystem::path& output = {},
                  const std::vector<std::string>& env = {});
/// Waits for `pid`; its exit code, 128 + signal if killed.
int wait_process(int pid);
inline int run_process(const std::vector<std::string>& argv, const std::filesystem::path& output = {}) {
  return wait_process(start_process(argv, output));
}

/// Runs plot_run.py over `runs` into `out` (empty: the first run's plots/), its output to `output`
/// (empty: inherited). Its exit code.
int run_plots(const std::filesystem::path& script, const std::vector<std::filesystem::path>& runs,
              const std::filesystem::path& out = {}, const std::vector<double>& strains = {},
              const std::filesystem::path& output = {});

/// The members of a flat JSON object (summary.json) as text: strings unquoted, numbers and
/// true/false as written; nested values skipped. Empty if the file cannot be read or parsed.
std::map<std::string, std::string> read_flat_json(const std::filesystem::path& file);

}  // namespace flexdem
