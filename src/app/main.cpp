// flexdem: the command line. Parses arguments, reads the config, runs, reports.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "core/types.hpp"
#include "io/checkpoint_file.hpp"
#include "io/config_reader.hpp"
#include "lab/config_schema.hpp"
#include "lab/study.hpp"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

/// One status line: refreshed in place on a terminal (5 per second at most), a plain line every
/// 5 s otherwise (a log file, a study's console.txt).
class Progress {
 public:
  explicit Progress(bool quiet)
      : quiet_(quiet), tty_(isatty(fileno(stderr)) != 0), t0_(Clock::now()), last_(t0_), stage_start_(t0_) {}

  void operator()(std::string_view stage, double strain, std::uint64_t step, double fraction) {
    if (quiet_) return;
    if (stage.starts_with("log:")) {
      clear();
      fmt::print(stderr, "{}\n", stage.substr(4));
      std::fflush(stderr);
      return;
    }
    const auto now = Clock::now();
    if (stage != stage_) {  // the ETA counts from the start of the stage
      stage_ = std::string(stage);
      stage_start_ = now;
      stage_fraction0_ = fraction;
    }
    const double since = seconds(last_, now);
    if (since < (tty_ ? 0.2 : 5.0)) return;
    const double rate = since > 0 ? static_cast<double>(step - last_step_) / since : 0.0;
    std::string eta;
    if (stage == "shear" && fraction > stage_fraction0_ + 0.02 && fraction < 1.0) {
      const double left = seconds(stage_start_, now) * (1.0 - fraction) / (fraction - stage_fraction0_);
      eta = fmt::format("  ~{:.0f} s left", left);
    }
    const std::string line =
        fmt::format("[{:>11}] step {:>9}  axial strain {:7.4f}  {:8.0f} steps/s  {:6.1f} s{}", stage, step, strain,
                    rate, seconds(t0_, now), eta);
    if (tty_) fmt::print(stderr, "\r{:<100}", line);
    else fmt::print(stderr, "{}\n", line);
    std::fflush(stderr);
    last_ = now;
    last_step_ = step;
    shown_ = true;
  }
  void clear() {
    if (tty_ && shown_) fmt::print(stderr, "\r{:<100}\r", "");
    shown_ = false;
  }

 private:
  static double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }
  bool quiet_, tty_;
  bool shown_ = false;
  Clock::time_point t0_, last_, stage_start_;
  double stage_fraction0_ = 0.0;
  std::uint64_t last_step_ = 0;
  std::string stage_;
};

/// scripts/plot_run.py beside the executable, else in the source tree it was built from.
std::optional<fs::path> plot_script(const fs::path& exe) { return flexdem::find_plot_script(exe, FLEXDEM_SOURCE_DIR); }

int plot(const fs::path& exe, const std::vector<std::string>& dirs, const std::string& out,
         const std::vector<double>& strains, bool quiet) {
  const auto script = plot_script(exe);
  if (!script) {
    if (!quiet)
      fmt::print(stderr, "flexdem: plot_run.py not found (beside {} or in {}/scripts; set FLEXDEM_PLOT_SCRIPT)\n",
                 exe.string(), FLEXDEM_SOURCE_DIR);
    return 1;
  }
  std::vector<fs::path> runs(dirs.begin(), dirs.end());
  return flexdem::run_plots(*script, runs, out, strains, quiet ? fs::path("/dev/null") : fs::path{});
}

/// The signal that asked the run to stop (SIGINT, SIGTERM), 0 while none did. A global
/// because a signal handler can reach nothing else; the run polls it (RunOptions::interrupt).
std::atomic<int> g_interrupt{0};
static_assert(std::atomic<int>::is_always_lock_free);  // so the handler may store into it

void on_interrupt(int sig) {
  if (g_interrupt.load() != 0) std::_Exit(128 + sig);  // a second Ctrl-C: stop now
  g_interrupt.store(sig);
}

void catch_interrupts() {
  std::signal(SIGINT, on_interrupt);
  std::signal(SIGTERM, on_interrupt);
}

struct RunArgs {
  bool quiet = false, make_plots = true;
};

/// Runs (or continues) the test of a checked config in out_dir; the exit code.
int execute(const fs::path& exe, flexdem::ConfigReader& cfg, const std::string& out_dir,
            flexdem::RunOptions options, const RunArgs& args) {
  const flexdem::CompressionSpec spec = flexdem::read_compression_spec(cfg);
  cfg.check_unknown_keys();  // every error is raised before anything is written
  Progress progress(args.quiet);
  catch_interrupts();
  options.interrupt = &g_interrupt;
  const auto res = flexdem::run_compression_test(
      spec, out_dir, cfg.resolved_toml(),
      [&](std::string_view stage, double strain, std::uint64_t step, double f) { progress(stage, strain, step, f); },
      options);
  progress.clear();
  if (res.end == flexdem::RunEnd::Stopped) {
    if (!args.quiet) fmt::print(stderr, "stopped at step {}: continue with flexdem resume {}\n", res.step, out_dir);
    return 0;
  }
  if (res.end == flexdem::RunEnd::Interrupted) {
    const int sig = g_interrupt.load();
    if (!args.quiet)
      fmt::print(stderr, "interrupted by signal {} at step {}{}: continue with flexdem resume {}\n", sig, res.step,
                 res.checkpointed ? " (checkpoint written)" : " (before shearing: resume starts again)", out_dir);
    return 128 + sig;
  }
  const auto& summary = res.summary;
  if (!args.quiet)
    fmt::print(stderr, "done: {} (peak q {:.2f} kPa, sigma3 {:.3f} kPa, {} escaped)\n", out_dir,
               summary.peak_q / 1e3, summary.sigma3_mean_shear / 1e3, summary.escaped_particles);
  if (args.make_plots && plot(exe, {out_dir}, "", {}, args.quiet) != 0 && !args.quiet)
    fmt::print(stderr, "plots incomplete (matplotlib missing? try: flexdem plot {})\n", out_dir);
  return 0;
}

int run(const fs::path& exe, const std::string& config, std::string out_dir, const std::vector<std::string>& sets,
        const RunArgs& args, bool resume, bool force) {
  auto cfg = flexdem::ConfigReader::from_file(config);
  for (const auto& s : sets) cfg.apply_override(s);
  if (out_dir.empty()) out_dir = (fs::path("runs") / fs::path(config).stem()).string();
  return execute(exe, cfg, out_dir, flexdem::RunOptions{.resume = resume, .force = force}, args);
}

/// Continues the run of a folder from its config.toml and last good checkpoint; a run stopped
/// before its first checkpoint (before shearing) starts again.
int resume_run(const fs::path& exe, const std::string& dir, const std::vector<std::string>& sets, const RunArgs& args) {
  const fs::path d(dir);
  if (!fs::exists(d / "config.toml"))
    throw flexdem::InputError(fmt::format("resume: '{}' is not a run folder (no config.toml)", dir));
  if (fs::exists(d / "summary.json"))
    throw flexdem::InputError(fmt::format("resume: the run in '{}' has finished (summary.json): nothing to resume", dir));
  auto cfg = flexdem::ConfigReader::from_file(d / "config.toml");
  cfg.apply_override("run.stop_after_steps=0");  // the saved config stopped there: go on to the end
  for (const auto& s : sets) cfg.apply_override(s);
  const bool from_checkpoint = flexdem::has_checkpoint(d);
  if (!from_checkpoint && !args.quiet)
    fmt::print(stderr, "resume: no checkpoint in {} (stopped before shearing): starting the run again\n", dir);
  return execute(exe, cfg, dir, flexdem::RunOptions{.resume = from_checkpoint, .force = !from_checkpoint}, args);
}

int study(const fs::path& exe, const std::string& config, const std::string& out_dir, int jobs, bool quiet,
          bool make_plots, bool dry_run) {
  const flexdem::StudyPlan plan = flexdem::read_study(config, out_dir);
  if (dry_run) {  // the plan only: every case checked, nothing written
    fmt::print("study {} in {}: {} cases\n", plan.name, plan.dir.string(), plan.cases.size());
    for (const auto& c : plan.cases) {
      std::string ov;
      for (const auto& o : c.overrides) ov += " --set " + o;
      fmt::print("  {:<32}{}\n", c.name, ov.empty() ? " (the base config)" : ov);
    }
    return 0;
  }
  flexdem::StudyOptions opt;
  opt.jobs = jobs;
  opt.quiet = quiet;
  opt.plots = make_plots;
  opt.executable = exe;
  opt.plot_script = plot_script(exe);
  const auto res = flexdem::run_study(plan, opt);
  return res.failed == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"flexdem: biaxial and triaxial DEM tests with rigid or flexible boundaries"};
  app.set_version_flag("--version", std::string("flexdem ") + FLEXDEM_VERSION);
  app.require_subcommand(1);
  const fs::path exe = flexdem::self_executable(argc > 0 ? argv[0] : nullptr);

  std::string config, out_dir;
  std::vector<std::string> sets;
  bool quiet = false, no_plot = false;
  auto* run_cmd = app.add_subcommand("run", "run the test a config file describes");
  run_cmd->add_option("config", config, "config file (TOML)")->required();
  run_cmd->add_option("-o,--output", out_dir, "run folder (default runs/<config name>)");
  run_cmd->add_option("--set", sets, "override a config key, e.g. --set servo.sigma3=1e5")->type_name("KEY=VALUE");
  run_cmd->add_flag("-q,--quiet", quiet, "no progress output");
  run_cmd->add_flag("--no-plot", no_plot, "do not make the plots at the end");
  bool resume = false, force = false;
  run_cmd->add_flag("--resume", resume, "continue from RUN_DIR's last checkpoint (same config and --set)");
  run_cmd->add_flag("--force", force, "overwrite the outputs of an earlier run in RUN_DIR");

  std::string resume_dir;
  std::vector<std::string> resume_sets;
  auto* resume_cmd = app.add_subcommand("resume", "continue an interrupted run from its last good checkpoint");
  resume_cmd->add_option("run_dir", resume_dir, "run folder (holds config.toml and checkpoint.bin)")->required();
  resume_cmd->add_option("--set", resume_sets, "override a key of the saved config")->type_name("KEY=VALUE");
  resume_cmd->add_flag("-q,--quiet", quiet, "no progress output");
  resume_cmd->add_flag("--no-plot", no_plot, "do not make the plots at the end");

  std::vector<std::string> plot_dirs;
  std::string plot_out;
  std::vector<double> strains;
  auto* plot_cmd = app.add_subcommand("plot", "make the PNG plots of one or more run folders");
  plot_cmd->add_option("runs", plot_dirs, "run folders (several: overlaid)")->required();
  plot_cmd->add_option("-o,--output", plot_out, "folder for the PNGs (default: the first run's plots/)");
  plot_cmd->add_option("--strains", strains, "axial strains [%] of the boundary shapes, e.g. --strains 0 5 10");
  plot_cmd->add_flag("-q,--quiet", quiet, "no output");

  std::string study_config, study_out;
  int jobs = 2;
  auto* study_cmd = app.add_subcommand("study", "run the sweep a config's [study] table declares (see README)");
  study_cmd->add_option("config", study_config, "config file with a [study] table")->required();
  study_cmd->add_option("-o,--output", study_out, "study folder (default runs/<study name>)");
  study_cmd->add_option("-j,--jobs", jobs, "cases run at the same time")->check(CLI::Range(1, 1024));
  study_cmd->add_flag("-q,--quiet", quiet, "no per-case lines");
  study_cmd->add_flag("--no-plot", no_plot, "no plots (report tables only)");
  bool dry_run = false;
  study_cmd->add_flag("-n,--dry-run", dry_run, "list the cases (checked) and run nothing");

  CLI11_PARSE(app, argc, argv);
  try {
    const RunArgs args{.quiet = quiet, .make_plots = !no_plot};
    if (*run_cmd) return run(exe, config, out_dir, sets, args, resume, force);
    if (*resume_cmd) return resume_run(exe, resume_dir, resume_sets, args);
    if (*plot_cmd) return plot(exe, plot_dirs, plot_out, strains, quiet) == 0 ? 0 : 1;
    if (*study_cmd) return study(exe, study_config, study_out, jobs, quiet, !no_plot, dry_run);
  } catch (const flexdem::InputError& e) {
    fmt::print(stderr, "flexdem: error: {}\n", e.what());
    return 2;
  } catch (const flexdem::SimulationError& e) {
    fmt::print(stderr, "flexdem: simulation stopped: {}\n", e.what());
    return 3;
  } catch (const std::exception& e) {
    fmt::print(stderr, "flexdem: internal error: {}\n", e.what());
    return 1;
  }
  return 0;
}
