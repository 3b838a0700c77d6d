// Studies: the [study] table's cases, their shared specimen, the report, and resuming a study.
#include "lab/study.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "../app/cli_helpers.hpp"
#include "core/types.hpp"
#include "io/config_reader.hpp"

namespace flexdem {
namespace {

namespace fs = std::filesystem;
using test::Scratch;
using test::slurp;

/// A study config in `dir`: `study` is the [study] table's body, then a tiny 2D base config.
fs::path write_study(const fs::path& dir, const std::string& study, const std::string& name = "s.toml") {
  const fs::path p = dir / name;
  std::ofstream(p) << "[study]\n" << study << R"(
[run]
dimension = 2
vtk = false
[specimen]
count = 300
[servo]
relaxation = 0.8
integral = 0.001
[test]
inertial_number = 3e-4
target_strain = 0.004
)";
  return p;
}

std::vector<std::string> names(const StudyPlan& plan) {
  std::vector<std::string> out;
  for (const auto& c : plan.cases) out.push_back(c.name);
  return out;
}

TEST(StudyPlan, IsTheFullProductOfTheVariedKeysThenTheExtraCases) {
  Scratch tmp;
  const auto plan = read_study(write_study(tmp.path(), R"(
name = "p"
vary = ["test.boundary", "servo.sigma3"]
values = [["rigid", "flexible"], [1e5, 2e5]]
also = [{ name = "soft", "contact.particle.kn" = 6e7 }, { test.layers = 5 }]
)"),
                               tmp / "out");
  EXPECT_EQ(plan.name, "p");
  EXPECT_EQ(plan.dir, tmp / "out");
  EXPECT_EQ(names(plan),
            (std::vector<std::string>{"_specimen", "boundary-rigid_sigma3-100000", "boundary-rigid_sigma3-200000",
                                      "boundary-flexible_sigma3-100000", "boundary-flexible_sigma3-200000", "soft",
                                      "layers-5"}));
  // every case's config is the base plus its overrides, and loads the one shared specimen
  auto c = ConfigReader::from_string(plan.cases[3].input_toml);
  EXPECT_EQ(c.get_string("test.boundary", ""), "flexible");
  EXPECT_DOUBLE_EQ(c.get_double("servo.sigma3", 0.0), 1e5);
  EXPECT_EQ(c.get_int("specimen.count", 0), 300);
  const fs::path specimen = fs::absolute(tmp / "out").lexically_normal() / "_specimen" / "specimen.csv";
  EXPECT_EQ(c.get_string("specimen.file", ""), specimen.string());
  EXPECT_DOUBLE_EQ(ConfigReader::from_string(plan.cases[5].input_toml).get_double("contact.particle.kn", 0), 6e7);
  EXPECT_EQ(ConfigReader::from_string(plan.cases[6].input_toml).get_int("test.layers", 0), 5);
  for (std::size_t k = 1; k < plan.cases.size(); ++k) {
    EXPECT_EQ(plan.cases[k].specimen_source, 0) << plan.cases[k].name;
    EXPECT_EQ(plan.cases[k].input_toml.find("[study"), std::string::npos) << "a case is not a study";
  }
  // the specimen case: the base config in rigid walls, stopped right after consolidation
  EXPECT_TRUE(plan.cases[0].prepare_only);
  auto s = ConfigReader::from_string(plan.cases[0].input_toml);
  EXPECT_EQ(s.get_string("test.boundary", ""), "rigid");
  EXPECT_LE(s.get_double("test.target_strain", 1.0), 1e-5);
  EXPECT_EQ(s.get_string("specimen.file", "x"), "");
}

TEST(StudyPlan, CasesThatChangeTheSpecimenPrepareTheirOwn) {
  Scratch tmp;
  const auto plan = read_study(write_study(tmp.path(), R"(
vary = ["specimen.count", "test.layers"]
values = [[200, 300], [4, 8]]
)"));
  EXPECT_EQ(plan.name, "s");
  EXPECT_EQ(plan.dir, fs::path("runs") / "s");
  ASSERT_EQ(plan.cases.size(), 6u);
  EXPECT_EQ(plan.cases[0].name, "_specimen_count-200");
  EXPECT_EQ(plan.cases[1].name, "_specimen_count-300");
  EXPECT_EQ(ConfigReader::from_string(plan.cases[1].input_toml).get_int("specimen.count", 0), 300);
  EXPECT_EQ(plan.cases[2].name, "count-200_layers-4");
  EXPECT_EQ(plan.cases[2].specimen_source, 0);
  EXPECT_EQ(plan.cases[3].specimen_source, 0);
  EXPECT_EQ(plan.cases[4].specimen_source, 1);
  EXPECT_EQ(plan.cases[5].specimen_source, 1);
}

TEST(StudyPlan, WithoutSharingOrWithAGivenSpecimenFileNoCaseIsPrepared) {
  Scratch tmp;
  const auto own = read_study(write_study(tmp.path(), "vary = [\"test.layers\"]\nvalues = [[4, 8]]\nshare_specimen = false\n"));
  EXPECT_EQ(names(own), (std::vector<std::string>{"layers-4", "layers-8"}));
  EXPECT_EQ(own.cases[0].specimen_source, -1);
  const auto given = read_study(write_study(tmp.path(), "also = [{ \"specimen.file\" = \"x.csv\" }]\n"));
  EXPECT_EQ(names(given), (std::vector<std::string>{"_specimen", "base", "file-x.csv"}));
  EXPECT_EQ(given.cases[1].specimen_source, 0);
  EXPECT_EQ(given.cases[2].specimen_source, -1);
}

TEST(StudyPlan, RejectsABadStudyOrABadCaseBeforeAnythingRuns) {
  Scratch tmp;
  const auto error_of = [&](const std::string& study) {
    try {
      (void)read_study(write_study(tmp.path(), study));
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error_of("vari = [\"test.layers\"]\n").find("study.vari is not a study key"), std::string::npos);
  EXPECT_NE(error_of("vary = [\"test.layers\"]\nvalues = [[4], [5]]\n").find("one list per key"), std::string::npos);
  EXPECT_NE(error_of("vary = [\"test.layers\"]\nvalues = [[]]\n").find("non-empty list"), std::string::npos);
  const std::string typo = error_of("vary = [\"test.layer\"]\nvalues = [[4]]\n");
  EXPECT_NE(typo.find("study case 'layer-4'"), std::string::npos) << typo;
  EXPECT_NE(typo.find("did you mean 'test.layers'"), std::string::npos) << typo;
  EXPECT_NE(error_of("also = [{ \"servo.sigma3\" = -1 }]\n").find("servo.sigma3"), std::string::npos);
  EXPECT_NE(error_of("also = [{ name = \"a/b\" }]\n").find("names a folder"), std::string::npos);
  std::ofstream(tmp / "plain.toml") << "[test]\nlayers = 5\n";
  EXPECT_THROW((void)read_study(tmp / "plain.toml"), InputError);
}

TEST(StudyReport, TabulatesEveryCaseFromItsSummary) {
  Scratch tmp;
  const auto plan = read_study(write_study(tmp.path(), "vary = [\"test.layers\"]\nvalues = [[5]]\nalso = [{ name = \"rigid\", \"test.boundary\" = \"rigid\" }]\n"),
                               tmp / "st");
  fs::create_directories(tmp / "st" / "layers-5");
  fs::create_directories(tmp / "st" / "rigid");
  std::ofstream(tmp / "st" / "layers-5" / "summary.json")
      << R"({"dimension": 2, "boundary": "flexible", "layers": 5, "sigma3_target": 200000, "sigma3_mean_shear": 200014.2,
  "sigma3_mean_error": 7.1e-05, "sigma3_piece_mean_start": 200040.15, "sigma3_piece_std_start": 626.19,
  "sigma3_piece_mean_end": 200029.27, "sigma3_piece_std_end": 255.08, "peak_q": 256453.18, "axial_strain_at_peak": 0.0396,
  "final_axial_strain": 0.04, "final_volumetric_strain": 0.00176, "escaped_particles": 0, "seconds_per_10k_steps": 1.1})";
  std::ofstream(tmp / "st" / "rigid" / "summary.json")
      << R"({"dimension": 2, "boundary": "rigid", "layers": 15, "seconds_per_10k_steps": 1.0, "peak_q": 299113.5})";
  const std::vector<CaseOutcome> outcomes{{CaseStatus::Done, 0.5, ""}, {CaseStatus::Done, 4.7, ""},
                                          {CaseStatus::Skipped, 0.0, ""}};
  const std::string md = study_report(plan, outcomes, {"plots/stress_strain.png"}, 2);
  EXPECT_NE(md.find("| layers-5 | flexible | 5 | 200.0 | 200.014 | 0.0071 | 200.04 ± 0.626 | 200.03 ± 0.255 | 256.45 | "
                    "3.96 | 4.00 | 0.176 | 0 | 1.100 | +10.0% |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| rigid | rigid | – (rigid) |"), std::string::npos) << md;
  EXPECT_NE(md.find("![stress_strain](plots/stress_strain.png)"), std::string::npos) << md;
  EXPECT_NE(md.find("skipped (finished earlier)"), std::string::npos) << md;
}

TEST(FlatJson, ReadsNumbersStringsAndBooleansAndSkipsNestedValues) {
  Scratch tmp;
  std::ofstream(tmp / "s.json") << R"({"a": 1.5e3, "b": "wra \"x\"", "c": true, "d": [1, {"e": 2}], "f": -3})";
  const auto j = read_flat_json(tmp / "s.json");
  EXPECT_EQ(j.at("a"), "1.5e3");
  EXPECT_EQ(j.at("b"), "wra \"x\"");
  EXPECT_EQ(j.at("c"), "true");
  EXPECT_EQ(j.count("d"), 0u);
  EXPECT_EQ(j.at("f"), "-3");
  EXPECT_TRUE(read_flat_json(tmp / "missing.json").empty());
}

// ---- end to end: the binary ----

TEST(StudyRun, SecondRunSkipsTheFinishedCasesAndLeavesThemUntouched) {
  Scratch tmp;
  const fs::path cfg = write_study(tmp.path(), "name = \"tiny\"\nvary = [\"test.layers\"]\nvalues = [[4, 8]]\n");
  const fs::path dir = tmp / "st";
  ASSERT_EQ(test::flexdem({"study", cfg.string(), "-o", dir.string(), "--jobs", "2", "--no-plot"}, tmp / "1.out"), 0)
      << slurp(tmp / "1.out");
  const std::string first = slurp(tmp / "1.out");
  EXPECT_NE(first.find("start  [specimen] _specimen"), std::string::npos) << first;
  EXPECT_NE(first.find("done   [1/2] layers-4"), std::string::npos) << first;
  EXPECT_NE(first.find("done   [2/2] layers-8"), std::string::npos) << first;
  std::map<std::string, fs::file_time_type> mtime;
  for (const char* c : {"_specimen", "layers-4", "layers-8"}) {
    ASSERT_TRUE(fs::exists(dir / c / "summary.json")) << c;
    mtime[c] = fs::last_write_time(dir / c / "summary.json");
  }
  // the cases loaded the shared specimen
  EXPECT_NE(slurp(dir / "layers-8" / "config.toml").find("_specimen/specimen.csv"), std::string::npos);
  const std::string report = slurp(dir / "report.md");
  EXPECT_NE(report.find("| layers-4 | flexible | 4 | 200.0 |"), std::string::npos) << report;
  EXPECT_NE(report.find("| layers-8 | flexible | 8 | 200.0 |"), std::string::npos) << report;
  EXPECT_NE(slurp(dir / "summary.csv").find("layers-8,ran,2,flexible,8,"), std::string::npos);

  ASSERT_EQ(test::flexdem({"study", cfg.string(), "-o", dir.string(), "--no-plot"}, tmp / "2.out"), 0)
      << slurp(tmp / "2.out");
  const std::string second = slurp(tmp / "2.out");
  EXPECT_NE(second.find("skip   [1/2] layers-4: finished earlier"), std::string::npos) << second;
  EXPECT_NE(second.find("(0 ran, 3 skipped, 0 failed)"), std::string::npos) << second;
  EXPECT_EQ(second.find("start"), std::string::npos) << second;
  for (const auto& [c, t] : mtime) EXPECT_EQ(fs::last_write_time(dir / c / "summary.json"), t) << c;
  EXPECT_NE(slurp(dir / "report.md").find("skipped (finished earlier)"), std::string::npos);
}

TEST(StudyRun, ReRunsAnInterruptedCaseFromAnEmptyFolder) {
  Scratch tmp;
  const fs::path cfg = write_study(tmp.path(), "vary = [\"test.layers\"]\nvalues = [[4, 8]]\n");
  const fs::path dir = tmp / "st";
  ASSERT_EQ(test::flexdem({"study", cfg.string(), "-o", dir.string(), "--no-plot", "-q"}, tmp / "1.out"), 0)
      << slurp(tmp / "1.out");
  EXPECT_EQ(slurp(tmp / "1.out"), "") << "--quiet";
  const auto kept = fs::last_write_time(dir / "layers-4" / "summary.json");
  fs::remove(dir / "layers-8" / "summary.json");  // as if killed before the end
  std::ofstream(dir / "layers-8" / "stale.txt") << "left over";
  ASSERT_EQ(test::flexdem({"study", cfg.string(), "-o", dir.string(), "--no-plot"}, tmp / "2.out"), 0)
      << slurp(tmp / "2.out");
  const std::string out = slurp(tmp / "2.out");
  EXPECT_NE(out.find("done   [2/2] layers-8"), std::string::npos) << out;
  EXPECT_NE(out.find("(1 ran, 2 skipped, 0 failed)"), std::string::npos) << out;
  EXPECT_TRUE(fs::exists(dir / "layers-8" / "summary.json"));
  EXPECT_FALSE(fs::exists(dir / "layers-8" / "stale.txt"));
  EXPECT_EQ(fs::last_write_time(dir / "layers-4" / "summary.json"), kept);
}

TEST(StudyRun, AFailedCaseIsReportedAndTheStudyExitsNonZero) {
  Scratch tmp;
  // a specimen file that does not exist: the case fails at run time, not at planning
  const fs::path cfg = write_study(tmp.path(), "also = [{ name = \"broken\", \"specimen.file\" = \"/nonexistent/specimen.csv\" }]\nshare_specimen = false\n");
  const fs::path dir = tmp / "st";
  EXPECT_EQ(test::flexdem({"study", cfg.string(), "-o", dir.string(), "--no-plot"}, tmp / "1.out"), 1);
  const std::string out = slurp(tmp / "1.out");
  EXPECT_NE(out.find("FAILED [2/2] broken"), std::string::npos) << out;
  EXPECT_NE(out.find("done   [1/2] base"), std::string::npos) << out;
  EXPECT_NE(slurp(dir / "report.md").find("| broken | FAILED |"), std::string::npos);
}

}  // namespace
}  // namespace flexdem
