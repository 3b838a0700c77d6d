// End-to-end biaxial and triaxial tests on small specimens (the presets, shortened where slow).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <cstdlib>
#include <fstream>
#include <map>
#include <vector>
#include <sys/wait.h>
#include <unistd.h>

#include "io/csv.hpp"
#include "lab/config_schema.hpp"

namespace flexdem {
namespace {

namespace fs = std::filesystem;

struct LabRun {
  CompressionSpec spec;
  CompressionSummary summary;
  fs::path dir;
};

LabRun run_preset(const std::string& preset, const std::string& name, const std::vector<std::string>& sets) {
  auto cfg = ConfigReader::from_file(fs::path(FLEXDEM_SOURCE_DIR) / "configs" / preset);
  for (const auto& s : sets) cfg.apply_override(s);
  cfg.apply_override("run.vtk=false");
  LabRun r;
  r.spec = read_compression_spec(cfg);
  cfg.check_unknown_keys();
  // one folder per process: ctest runs the tests of one fixture in parallel processes
  r.dir = fs::temp_directory_path() / ("flexdem_test_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(r.dir);
  r.summary = run_compression_test(r.spec, r.dir, cfg.resolved_toml());
  return r;
}

const LabRun& biaxial_flexible() {
  static const LabRun r = run_preset("biaxial-small.toml", "biaxial_flexible", {});
  return r;
}

TEST(BiaxialSmall, AllFourServoWallsConvergeToSigma3DuringConsolidation) {
  EXPECT_TRUE(biaxial_flexible().summary.consolidated);
  // the rows of the consolidation stage end near the target on both platens and walls: their
  // last four (2,000 steps), whose mean holds the target where one row alone does not (the
  // chain's stress at one instant swings by 1.5% about it: 203.2 kPa at one row, 199.8 at the last)
  const CsvData s = read_csv(biaxial_flexible().dir / "series.csv");
  const std::size_t stage = s.column("stage"), sigma1 = s.column("sigma1"), sigma3 = s.column("sigma3");
  std::vector<std::size_t> rows;
  for (std::size_t k = 0; k < s.rows.size(); ++k)
    if (s.rows[k][stage] == "consolidate") rows.push_back(k);
  ASSERT_GE(rows.size(), 4u);
  double s1 = 0.0, s3 = 0.0;
  for (std::size_t k = rows.size() - 4; k < rows.size(); ++k) {
    s1 += 0.25 * s.number(rows[k], sigma1);
    s3 += 0.25 * s.number(rows[k], sigma3);
  }
  EXPECT_NEAR(s1, 2e5, 0.01 * 2e5);
  EXPECT_NEAR(s3, 2e5, 0.01 * 2e5);
}

TEST(BiaxialSmall, FlexibleBoundaryHoldsSigma3WithinOnePercentDuringShear) {
  const auto& r = biaxial_flexible();
  EXPECT_NEAR(r.summary.sigma3_mean_shear, r.spec.sigma3, 0.01 * r.spec.sigma3);
  const CsvData s = read_csv(r.dir / "series.csv");
  const std::size_t stage = s.column("stage"), sigma3 = s.column("sigma3");
  for (std::size_t k = 0; k < s.rows.size(); ++k) {
    if (s.rows[k][stage] != "shear") continue;
    EXPECT_NEAR(s.number(k, sigma3), r.spec.sigma3, 0.05 * r.spec.sigma3) << k;
  }
}

TEST(BiaxialSmall, NoParticleEverEscapesAndTheTestReachesTenPercent) {
  const auto& r = biaxial_flexible();
  EXPECT_EQ(r.summary.escaped_particles, 0u);
  const CsvData s = read_csv(r.dir / "series.csv");
  EXPECT_GE(s.number(s.rows.size() - 1, s.column("axial_strain")), 0.1);
  EXPECT_GT(r.summary.peak_q, 0.2 * r.spec.sigma3);
}

TEST(BiaxialSmall, ChainStaysClosedFromPlatenToPlatenAfterNodeElimination) {
  const auto& r = biaxial_flexible();
  const CsvData p = read_csv(r.dir / "pieces.csv");
  const std::size_t step = p.column("step"), side = p.column("side"), z = p.column("z_center");
  const std::string last = p.rows.back()[step];
  std::map<int, std::vector<double>> heights;
  for (std::size_t k = 0; k < p.rows.size(); ++k)
    if (p.rows[k][step] == last) heights[static_cast<int>(p.number(k, side))].push_back(p.number(k, z));
  ASSERT_EQ(heights.size(), 2u);
  std::size_t total = 0;
  for (const auto& [s, zs] : heights) {
    ASSERT_FALSE(zs.empty());
    for (std::size_t k = 1; k < zs.size(); ++k) EXPECT_GT(zs[k], zs[k - 1]);  // ordered bottom to top
    total += zs.size();
  }
  EXPECT_EQ(total, r.summary.active_pieces);
  EXPECT_GT(r.summary.bulge, 0.0);  // the flexible boundary deforms
}

TEST(BiaxialSmall, RigidBoundaryStaysStraightAndReportsFifteenBinsPerSide) {
  const LabRun r = run_preset("biaxial-small.toml", "biaxial_rigid",
                           {"test.boundary=rigid", "test.target_strain=0.02", "specimen.count=400"});
  EXPECT_TRUE(r.summary.consolidated);
  EXPECT_EQ(r.summary.escaped_particles, 0u);
  EXPECT_DOUBLE_EQ(r.summary.bulge, 0.0);
  EXPECT_NEAR(r.summary.sigma3_mean_shear, 2e5, 0.01 * 2e5);
  const CsvData p = read_csv(r.dir / "pieces.csv");
  const std::string first = p.rows.front()[p.column("step")];
  std::size_t bins = 0;
  for (const auto& row : p.rows) bins += row[p.column("step")] == first ? 1 : 0;
  EXPECT_EQ(bins, 30u);
}

TEST(TriaxialSmall, WallRingAlgorithmHoldsSigma3AndLosesNoParticle) {
  const LabRun r = run_preset("triaxial-small.toml", "triaxial_wra",
                           {"specimen.count=800", "test.target_strain=0.02", "test.inertial_number=1e-3"});
  EXPECT_TRUE(r.summary.consolidated);
  EXPECT_TRUE(r.summary.reequilibrated);  // the rings settled after the replacement too
  EXPECT_EQ(r.summary.escaped_particles, 0u);
  EXPECT_NEAR(r.summary.sigma3_mean_shear, 2e5, 0.01 * 2e5);
  EXPECT_LT(r.summary.sigma3_piece_std_start, 0.01 * 2e5);
  // the membrane's contacts are timed apart from the pairs, within the step's time
  EXPECT_GT(r.summary.wall_row_seconds_per_10k_steps, 0.0);
  EXPECT_LT(r.summary.wall_row_seconds_per_10k_steps + r.summary.pair_seconds_per_10k_steps,
            r.summary.seconds_per_10k_steps);
  EXPECT_EQ(r.summary.folded_pieces_max, 0u);
  EXPECT_GT(r.summary.bulge, 0.0);
}

TEST(TriaxialSmall, StabilisedWallSegmentAlgorithmHoldsTheMeanAndLosesNoParticle) {
  // One servo per triangle (Appendix A) with about 6 particle diameters squared per triangle.
  // Without the stiffness weights the mean drifts off sigma3 by percents; without the
  // projection the nodes slide along the membrane.
  const LabRun r = run_preset("triaxial-small.toml", "triaxial_wsa",
                              {"specimen.count=800", "test.target_strain=0.02", "test.inertial_number=1e-3",
                               "test.boundary=\"wsa\"", "test.nodes_per_ring=8", "test.layers=4"});
  EXPECT_EQ(r.summary.escaped_particles, 0u);
  EXPECT_EQ(r.summary.folded_pieces_max, 0u);
  EXPECT_NEAR(r.summary.sigma3_mean_shear, 2e5, 0.005 * 2e5);
  // settled after the replacement: the mean, not the triangles' spread (the packing's)
  EXPECT_TRUE(r.summary.reequilibrated);
  EXPECT_GT(r.summary.sigma3_piece_std_start, 0.1 * 2e5);
}

TEST(ConfigErrors, AnImpossiblePorosityIsRefusedNamingTheKeyAndRange) {
  auto cfg = ConfigReader::from_string("[specimen]\nporosity = 0.05\n");
  try {
    read_compression_spec(cfg);
    FAIL();
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("specimen.porosity"), std::string::npos) << m;
    EXPECT_NE(m.find("0.12"), std::string::npos) << m;
  }
}

TEST(ConfigErrors, NegativeStiffnessAndUnknownKeysAreRefused) {
  auto cfg = ConfigReader::from_string("[contact.particle]\nkn = -1\n");
  EXPECT_THROW(read_compression_spec(cfg), InputError);
  auto typo = ConfigReader::from_string("[servo]\nsigma_3 = 1e5\n");
  read_compression_spec(typo);
  try {
    typo.check_unknown_keys();
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("servo.sigma_3"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace flexdem

namespace flexdem {
namespace {

TEST(BadInput, ADtAboveTheStableStepFailsBeforeAnythingIsWritten) {
  auto cfg = ConfigReader::from_file(std::filesystem::path(FLEXDEM_SOURCE_DIR) / "configs" / "biaxial-small.toml");
  cfg.apply_override("run.dt=1.0");
  const CompressionSpec spec = read_compression_spec(cfg);
  const auto dir = std::filesystem::temp_directory_path() / "flexdem_test_bad_dt";
  std::filesystem::remove_all(dir);
  try {
    run_compression_test(spec, dir, cfg.resolved_toml());
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("run.dt"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(dir));
}

TEST(BadInput, TheCommandLineExitsWithCodeTwoAndNamesTheUnknownKey) {
  const auto dir = std::filesystem::temp_directory_path() / "flexdem_test_cli";
  std::filesystem::remove_all(dir);
  const std::string cmd = std::string(FLEXDEM_BINARY) + " run " + FLEXDEM_SOURCE_DIR +
                          "/configs/biaxial-small.toml -q -o " + dir.string() + " --set servo.sigma=1 2> " +
                          dir.string() + ".err";
  const int status = std::system(cmd.c_str());
  EXPECT_EQ(WEXITSTATUS(status), 2);
  EXPECT_FALSE(std::filesystem::exists(dir));
  std::ifstream err(dir.string() + ".err");
  const std::string text((std::istreambuf_iterator<char>(err)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("servo.sigma"), std::string::npos) << text;
}

}  // namespace
}  // namespace flexdem

namespace flexdem {
namespace {

/// The series without the wall-clock column.
std::vector<std::string> series_without_clock(const std::filesystem::path& dir) {
  const CsvData s = read_csv(dir / "series.csv");
  const std::size_t clock = s.column("wall_seconds");
  std::vector<std::string> out;
  for (const auto& row : s.rows) {
    std::string line;
    for (std::size_t c = 0; c < row.size(); ++c)
      if (c != clock) line += row[c] + ",";
    out.push_back(line);
  }
  return out;
}

TEST(Checkpoint, AnInterruptedRunResumesAndEndsBitForBitLikeAnUninterruptedOne) {
  const std::vector<std::string> base{"specimen.count=300", "test.target_strain=0.01", "run.checkpoint_steps=1000",
                                      "run.checkpoint_seconds=0", "run.output_every=250"};
  const LabRun whole = run_preset("biaxial-small.toml", "ckpt_whole", base);
  ASSERT_EQ(whole.summary.escaped_particles, 0u);
  const CsvData s = read_csv(whole.dir / "series.csv");
  std::uint64_t first_shear = 0;
  for (std::size_t k = 0; k < s.rows.size() && first_shear == 0; ++k)
    if (s.rows[k][s.column("stage")] == "shear") first_shear = static_cast<std::uint64_t>(s.number(k, 0));
  const std::uint64_t stop = (first_shear / 1000 + 3) * 1000;
  ASSERT_LT(stop, whole.summary.steps);

  std::vector<std::string> interrupted = base;
  interrupted.push_back("run.stop_after_steps=" + std::to_string(stop));
  const LabRun part = run_preset("biaxial-small.toml", "ckpt_part", interrupted);
  ASSERT_TRUE(std::filesystem::exists(part.dir / "checkpoint.bin"));
  EXPECT_FALSE(std::filesystem::exists(part.dir / "summary.json"));

  // resume in the same folder, without the stop
  auto cfg = ConfigReader::from_file(std::filesystem::path(FLEXDEM_SOURCE_DIR) / "configs" / "biaxial-small.toml");
  for (const auto& o : base) cfg.apply_override(o);
  cfg.apply_override("run.vtk=false");
  const CompressionSpec spec = read_compression_spec(cfg);
  const CompressionSummary resumed = run_compression_test(spec, part.dir, cfg.resolved_toml(), {}, true);
  EXPECT_EQ(resumed.steps, whole.summary.steps);
  EXPECT_DOUBLE_EQ(resumed.peak_q, whole.summary.peak_q);
  EXPECT_DOUBLE_EQ(resumed.final_volumetric_strain, whole.summary.final_volumetric_strain);
  EXPECT_EQ(series_without_clock(part.dir), series_without_clock(whole.dir));
  EXPECT_FALSE(std::filesystem::exists(part.dir / "checkpoint.bin"));  // finished: nothing to resume
}

TEST(Checkpoint, ResumingWithoutACheckpointIsAClearError) {
  auto cfg = ConfigReader::from_file(std::filesystem::path(FLEXDEM_SOURCE_DIR) / "configs" / "biaxial-small.toml");
  const CompressionSpec spec = read_compression_spec(cfg);
  const auto dir = std::filesystem::temp_directory_path() / "flexdem_test_no_checkpoint";
  std::filesystem::remove_all(dir);
  EXPECT_THROW(run_compression_test(spec, dir, cfg.resolved_toml(), {}, true), InputError);
}

}  // namespace
}  // namespace flexdem

namespace flexdem {
namespace {

TEST(TriaxialSmall, ACoarseMeshUnderHighPressureLetsNoParticleOut) {
  // N_p = 8 (chords 0.38 D long, far wider than a sphere), N_l = 3, sigma3 = 2 MPa. The walls are
  // stiffer than Table 1's (whose 1.2e7 N/m lets a 2 MPa force chain sink a sphere through any wall
  // at the x1000 scale): this test is about the mesh staying closed, not about soft walls.
  const LabRun r = run_preset("triaxial-small.toml", "triaxial_coarse",
                              {"specimen.count=600", "test.nodes_per_ring=8", "test.layers=3", "servo.sigma3=2e6",
                               "contact.wall.kn=1.2e9", "contact.wall.ks=1.0e9", "test.target_strain=0.02",
                               "test.inertial_number=1e-3",
                               // 2 MPa on 600 spheres: force chains overlap ~0.55 r (the law is linear)
                               "stability.max_overlap=0.9"});
  EXPECT_EQ(r.summary.escaped_particles, 0u);
  EXPECT_NEAR(r.summary.sigma3_mean_shear, 2e6, 0.02 * 2e6);
  EXPECT_EQ(r.summary.folded_pieces_max, 0u);
}

}  // namespace
}  // namespace flexdem
