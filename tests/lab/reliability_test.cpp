// Reliability of a run: kill and resume, signals, checkpoints that do not change the result,
// instability stops, output folders that are not overwritten, bad input refused up front.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "../app/cli_helpers.hpp"
#include "io/atomic_file.hpp"
#include "io/csv.hpp"
#include "lab/study.hpp"

namespace flexdem {
namespace {

namespace fs = std::filesystem;
using test::flexdem;
using test::slurp;

/// A 300-disk biaxial test to 2% strain with a checkpoint every 200 steps (about 2 s).
std::vector<std::string> short_run(const fs::path& dir, const std::vector<std::string>& extra = {}) {
  std::vector<std::string> a{"run", test::preset("biaxial-small.toml"), "-o", dir.string(), "-q", "--no-plot",
                             "--set", "specimen.count=300", "--set", "test.target_strain=0.02",
                             "--set", "run.snapshot_every=0.005", "--set", "run.checkpoint_steps=200",
                             "--set", "run.output_every=100"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

/// The text of a CSV file without its wall-clock column: what must be bit-identical.
std::string without_clock(const fs::path& file) {
  const CsvData d = read_csv(file);
  const std::size_t clock = d.has_column("wall_seconds") ? d.column("wall_seconds") : d.header.size();
  std::string out;
  for (const auto& row : d.rows) {
    for (std::size_t c = 0; c < row.size(); ++c)
      if (c != clock) out += row[c] + ",";
    out += "\n";
  }
  return out;
}

/// Every result of a finished run that does not depend on the clock.
std::string results(const fs::path& dir) {
  auto j = read_flat_json(dir / "summary.json");
  for (const char* k : {"wall_seconds", "seconds_per_10k_steps", "pair_seconds_per_10k_steps",
                       "wall_row_seconds_per_10k_steps"}) j.erase(k);
  std::string out;
  for (const auto& [k, v] : j) out += k + "=" + v + "\n";
  out += without_clock(dir / "series.csv") + without_clock(dir / "pieces.csv");
  out += slurp(dir / "vtk" / "particles.pvd");
  for (const auto& e : fs::directory_iterator(dir / "vtk")) out += slurp(e.path());
  return out;
}

/// Starts the short run, waits until it has written two checkpoints (mid-shear), sends `sig`.
/// The exit code.
int start_and_signal(const fs::path& dir, int sig, const fs::path& output) {
  auto args = short_run(dir);
  args.insert(args.begin(), FLEXDEM_BINARY);
  const int pid = start_process(args, output);
  const auto t0 = std::chrono::steady_clock::now();
  while (!fs::exists(dir / "checkpoint.prev.bin") && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60))
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  ::kill(pid, sig);
  return wait_process(pid);
}

class KillAndResume : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scratch_ = new fs::path(fs::temp_directory_path() / ("flexdem_kill_" + std::to_string(::getpid())));
    fs::remove_all(*scratch_);
    fs::create_directories(*scratch_);
    // the reference: no checkpoints at all
    ASSERT_EQ(flexdem(short_run(*scratch_ / "whole", {"--set", "run.checkpoint_steps=0", "--set",
                                                      "run.checkpoint_seconds=0"}),
                      *scratch_ / "whole.out"),
              0)
        << slurp(*scratch_ / "whole.out");
  }
  static void TearDownTestSuite() {
    fs::remove_all(*scratch_);
    delete scratch_;
  }
  static fs::path dir(const std::string& name) { return *scratch_ / name; }
  static inline fs::path* scratch_ = nullptr;
};

TEST_F(KillAndResume, TheSameConfigTwiceGivesBitIdenticalOutputs) {
  ASSERT_EQ(flexdem(short_run(dir("again")), dir("again.out")), 0) << slurp(dir("again.out"));
  EXPECT_EQ(results(dir("again")), results(dir("whole")));  // with checkpoints every 200 steps: the same
}

TEST_F(KillAndResume, ARunKilledMidShearResumesBitIdenticalToAnUninterruptedOne) {
  const fs::path d = dir("killed");
  ASSERT_EQ(start_and_signal(d, SIGKILL, dir("killed.out")), 128 + SIGKILL);
  ASSERT_FALSE(fs::exists(d / "summary.json")) << "the run ended before the kill";
  ASSERT_EQ(flexdem({"resume", d.string(), "-q", "--no-plot"}, dir("killed.resume.out")), 0)
      << slurp(dir("killed.resume.out"));
  EXPECT_EQ(results(d), results(dir("whole")));
  EXPECT_FALSE(fs::exists(d / "checkpoint.bin"));
  EXPECT_FALSE(fs::exists(d / "checkpoint.prev.bin"));
}

TEST_F(KillAndResume, AResumedRunTimesTheWholeShearNotOnlyWhatItRanItself) {
  // Stopped with a checkpoint after about 80% of the shear, then resumed: the summary's times
  // per 10k steps are those of the whole shear (the stopped run's part in the checkpoint). They
  // were the resumed part's time alone over all the shear's steps (here 6% of the figure).
  // Without patched lists (both runs): the stop waits for a full rebuild, which then comes
  // within some hundred steps; with them, patches may carry the lists from the stop to the end
  // of the shear, and the run then ends without stopping.
  const fs::path reference = dir("whole-unpatched");
  ASSERT_EQ(flexdem(short_run(reference, {"--set", "run.checkpoint_steps=0", "--set", "run.checkpoint_seconds=0", "--set",
                                          "run.patch_lists=false"}),
                    dir("whole-unpatched.out")),
            0)
      << slurp(dir("whole-unpatched.out"));
  const auto whole = read_flat_json(reference / "summary.json");
  const double steps = std::stod(whole.at("steps")), shear = std::stod(whole.at("shear_steps"));
  const auto stop = static_cast<long long>(steps - 0.2 * shear);
  const fs::path d = dir("stopped");
  ASSERT_EQ(flexdem(short_run(d, {"--set", "run.stop_after_steps=" + std::to_string(stop), "--set", "run.patch_lists=false"}),
                    dir("stopped.out")),
            0)
      << slurp(dir("stopped.out"));
  ASSERT_FALSE(fs::exists(d / "summary.json")) << "the run did not stop";
  ASSERT_EQ(flexdem({"resume", d.string(), "-q", "--no-plot"}, dir("stopped.resume.out")), 0)
      << slurp(dir("stopped.resume.out"));
  EXPECT_EQ(results(d), results(reference));
  const auto resumed = read_flat_json(d / "summary.json");
  auto pair_seconds = [](const auto& j) {
    return std::stod(j.at("pair_seconds_per_10k_steps")) * std::stod(j.at("shear_steps")) / 1e4;
  };
  // The same pairs evaluated in both: the same time but for the machine's noise (not 3x).
  EXPECT_GT(pair_seconds(resumed), pair_seconds(whole) / 3.0);
  EXPECT_LT(pair_seconds(resumed), pair_seconds(whole) * 3.0);
  // The run's clock goes on from the checkpoint's (it started again from zero).
  const CsvData series = read_csv(d / "series.csv");
  const std::size_t clock = series.column("wall_seconds");
  for (std::size_t k = 1; k < series.rows.size(); ++k)
    ASSERT_GE(std::stod(series.rows[k][clock]), std::stod(series.rows[k - 1][clock])) << "row " << k;
}

TEST_F(KillAndResume, ATruncatedLatestCheckpointFallsBackToThePreviousOne) {
  const fs::path d = dir("torn");
  ASSERT_EQ(start_and_signal(d, SIGKILL, dir("torn.out")), 128 + SIGKILL);
  ASSERT_FALSE(fs::exists(d / "summary.json"));
  const std::string bytes = slurp(d / "checkpoint.bin");
  write_file_atomic(d / "checkpoint.bin", bytes.substr(0, bytes.size() - 100));
  ASSERT_EQ(flexdem({"resume", d.string(), "--no-plot"}, dir("torn.resume.out")), 0) << slurp(dir("torn.resume.out"));
  EXPECT_NE(slurp(d / "log.txt").find("checkpoint rejected: " + (d / "checkpoint.bin").string() + ": truncated"),
            std::string::npos);
  EXPECT_EQ(results(d), results(dir("whole")));
}

TEST_F(KillAndResume, ACorruptLatestCheckpointFallsBackToThePreviousOne) {
  const fs::path d = dir("flipped");
  ASSERT_EQ(start_and_signal(d, SIGKILL, dir("flipped.out")), 128 + SIGKILL);
  std::string bytes = slurp(d / "checkpoint.bin");
  bytes[bytes.size() / 2] ^= 0x10;
  write_file_atomic(d / "checkpoint.bin", bytes);
  ASSERT_EQ(flexdem({"resume", d.string(), "-q", "--no-plot"}, dir("flipped.resume.out")), 0);
  EXPECT_NE(slurp(d / "log.txt").find("checksum mismatch"), std::string::npos);
  EXPECT_EQ(results(d), results(dir("whole")));
}

TEST_F(KillAndResume, SigtermWritesACheckpointAndExitsCleanly) {
  const fs::path d = dir("term");
  EXPECT_EQ(start_and_signal(d, SIGTERM, dir("term.out")), 128 + SIGTERM);
  EXPECT_NE(slurp(d / "log.txt").find("interrupted (signal 15)"), std::string::npos) << slurp(d / "log.txt");
  ASSERT_EQ(flexdem({"resume", d.string(), "-q", "--no-plot"}, dir("term.resume.out")), 0);
  EXPECT_EQ(results(d), results(dir("whole")));
}

TEST_F(KillAndResume, AFinishedRunIsNotResumedAndNotOverwrittenWithoutForce) {
  const fs::path d = dir("whole");
  EXPECT_EQ(flexdem({"resume", d.string(), "-q"}, dir("finished.out")), 2);
  EXPECT_NE(slurp(dir("finished.out")).find("has finished"), std::string::npos);
  const std::string before = results(d);
  EXPECT_EQ(flexdem(short_run(d), dir("again.out")), 2);
  EXPECT_NE(slurp(dir("again.out")).find("--force"), std::string::npos) << slurp(dir("again.out"));
  EXPECT_EQ(results(d), before);
}

TEST(OutputFolder, ForceClearsTheEarlierRunFirst) {
  test::Scratch tmp;
  const fs::path d = tmp / "run";
  fs::create_directories(d / "vtk");
  write_file_atomic(d / "checkpoint.bin", "stale");
  write_file_atomic(d / "summary.json", "{}");
  write_file_atomic(d / "vtk" / "particles_000099.vtp", "stale");
  write_file_atomic(d / "notes.md", "the user's own file");
  test::small_run(d, {"--force"});
  EXPECT_FALSE(fs::exists(d / "checkpoint.bin"));
  EXPECT_FALSE(fs::exists(d / "vtk" / "particles_000099.vtp"));
  EXPECT_TRUE(fs::exists(d / "summary.json"));
  EXPECT_EQ(slurp(d / "notes.md"), "the user's own file");
}

TEST(Instability, AnOverlapBeyondTheBoundStopsWithTheParticlesStepAndASnapshot) {
  test::Scratch tmp;
  const fs::path d = tmp / "run";
  const int rc = flexdem({"run", test::preset("biaxial-small.toml"), "-o", d.string(), "--no-plot", "--set",
                          "specimen.count=300", "--set", "run.vtk=false", "--set", "stability.max_overlap=1e-4"},
                         tmp / "out.txt");
  const std::string out = slurp(tmp / "out.txt");
  EXPECT_EQ(rc, 3) << out;
  EXPECT_NE(out.find("unstable at step"), std::string::npos) << out;
  EXPECT_NE(out.find("overlap by"), std::string::npos) << out;
  EXPECT_NE(out.find("particles "), std::string::npos) << out;
  EXPECT_NE(slurp(d / "error.txt").find("overlap by"), std::string::npos);
  EXPECT_TRUE(fs::exists(d / "vtk" / "particles.pvd"));  // written even with run.vtk = false
  EXPECT_TRUE(fs::exists(d / "vtk" / "particles_000000.vtp"));
}

TEST(Instability, AServoThatCannotHoldSigma3StopsNamingTheWorstPiece) {
  test::Scratch tmp;
  const fs::path d = tmp / "run";
  const int rc = flexdem({"run", test::preset("biaxial-small.toml"), "-o", d.string(), "--no-plot", "--set",
                          "specimen.count=300", "--set", "run.vtk=false", "--set", "stability.servo_error=1e-6",
                          "--set", "stability.servo_checks=2"},
                         tmp / "out.txt");
  const std::string out = slurp(tmp / "out.txt");
  EXPECT_EQ(rc, 3) << out;
  EXPECT_NE(out.find("(shear): servo diverging"), std::string::npos) << out;
  EXPECT_NE(out.find("worst lateral piece"), std::string::npos) << out;
}

}  // namespace
}  // namespace flexdem
