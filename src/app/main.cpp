// flexdem: the command line. Parses arguments, reads the config, runs, reports.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "core/types.hpp"
#include "io/config_reader.hpp"
#include "lab/config_schema.hpp"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

/// One status line: refreshed in place on a terminal, periodic plain lines otherwise.
class Progress {
 public:
  explicit Progress(bool quiet) : quiet_(quiet), tty_(isatty(fileno(stderr)) != 0), t0_(Clock::now()) {}

  void operator()(std::string_view stage, double strain, std::uint64_t step, double fraction) {
    if (quiet_) return;
    if (stage.starts_with("log:")) {
      clear();
      fmt::print(stderr, "{}\n", stage.substr(4));
      return;
    }
    const auto now = Clock::now();
    const double since = std::chrono::duration<double>(now - last_).count();
    if (since < (tty_ ? 0.2 : 5.0)) return;
    const double elapsed = std::chrono::duration<double>(now - t0_).count();
    const double rate = since > 0 ? static_cast<double>(step - last_step_) / since : 0.0;
    std::string eta = "";
    if (fraction > 0.02 && stage == "shear") {
      const double left = (now - stage_t0(stage)).count() * 1e-9 * (1.0 - fraction) / fraction;
      eta = fmt::format("  ~{:.0f} s left", left);
    }
    const std::string line = fmt::format("[{:>11}] step {:>9}  axial strain {:7.4f}  {:8.0f} steps/s  {:6.1f} s{}",
                                         stage, step, strain, rate, elapsed, eta);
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
  Clock::time_point stage_t0(std::string_view stage) {
    if (stage != stage_) {
      stage_ = std::string(stage);
      stage_start_ = Clock::now();
    }
    return stage_start_;
  }
  bool quiet_, tty_;
  bool shown_ = false;
  Clock::time_point t0_, last_{}, stage_start_{};
  std::uint64_t last_step_ = 0;
  std::string stage_;
};

int run(const std::string& config, std::string out_dir, const std::vector<std::string>& sets, bool quiet,
        bool plot) {
  auto cfg = flexdem::ConfigReader::from_file(config);
  for (const auto& s : sets) cfg.apply_override(s);
  const flexdem::CompressionSpec spec = flexdem::read_compression_spec(cfg);
  cfg.check_unknown_keys();  // every error is raised before anything is written
  if (out_dir.empty()) out_dir = (fs::path("runs") / fs::path(config).stem()).string();
  Progress progress(quiet);
  const auto summary = flexdem::run_compression_test(
      spec, out_dir, cfg.resolved_toml(),
      [&](std::string_view stage, double strain, std::uint64_t step, double f) { progress(stage, strain, step, f); });
  progress.clear();
  if (!quiet)
    fmt::print(stderr, "done: {} (peak q {:.2f} kPa, sigma3 {:.3f} kPa, {} escaped)\n", out_dir,
               summary.peak_q / 1e3, summary.sigma3_mean_shear / 1e3, summary.escaped_particles);
  if (plot) {
    const std::string cmd = fmt::format("/usr/bin/python3 '{}/scripts/plot_run.py' '{}' {}", FLEXDEM_SOURCE_DIR,
                                        out_dir, quiet ? "> /dev/null 2>&1" : "");
    if (std::system(cmd.c_str()) != 0 && !quiet) fmt::print(stderr, "plots skipped (matplotlib not available)\n");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"flexdem: biaxial and triaxial DEM tests with rigid or flexible boundaries"};
  app.set_version_flag("--version", std::string("flexdem ") + FLEXDEM_VERSION);
  app.require_subcommand(1);

  std::string config, out_dir;
  std::vector<std::string> sets;
  bool quiet = false, no_plot = false;
  auto* run_cmd = app.add_subcommand("run", "run the test a config file describes");
  run_cmd->add_option("config", config, "config file (TOML)")->required();
  run_cmd->add_option("-o,--output", out_dir, "run folder (default runs/<config name>)");
  run_cmd->add_option("--set", sets, "override a config key, e.g. --set servo.sigma3=1e5")->type_name("KEY=VALUE");
  run_cmd->add_flag("-q,--quiet", quiet, "no progress output");
  run_cmd->add_flag("--no-plot", no_plot, "do not make the plots at the end");

  std::vector<std::string> plot_dirs;
  auto* plot_cmd = app.add_subcommand("plot", "make the PNG plots of one or more run folders");
  plot_cmd->add_option("runs", plot_dirs, "run folders (several: overlaid)")->required();

  CLI11_PARSE(app, argc, argv);
  try {
    if (*run_cmd) return run(config, out_dir, sets, quiet, !no_plot);
    if (*plot_cmd) {
      std::string cmd = fmt::format("/usr/bin/python3 '{}/scripts/plot_run.py'", FLEXDEM_SOURCE_DIR);
      for (const auto& d : plot_dirs) cmd += " '" + d + "'";
      return std::system(cmd.c_str()) == 0 ? 0 : 1;
    }
  } catch (const flexdem::InputError& e) {
    fmt::print(stderr, "flexdem: error: {}\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    fmt::print(stderr, "flexdem: internal error: {}\n", e.what());
    return 1;
  }
  return 0;
}
