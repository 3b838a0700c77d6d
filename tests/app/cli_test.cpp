// The flexdem command line end to end: plots, quiet and non-terminal output, VTK files read back by VTK.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "cli_helpers.hpp"
#include "lab/study.hpp"

namespace flexdem {
namespace {

namespace fs = std::filesystem;
using test::flexdem;
using test::Scratch;
using test::slurp;

struct PngSize {
  bool ok = false;
  std::uint32_t width = 0, height = 0;
};

/// The PNG signature and the IHDR chunk's width and height (big endian, bytes 16-23).
PngSize png_size(const fs::path& p) {
  const std::string b = slurp(p);
  PngSize s;
  if (b.size() < 24 || b.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0 || b.compare(12, 4, "IHDR") != 0) return s;
  const auto be32 = [&](std::size_t i) {
    return (std::uint32_t(std::uint8_t(b[i])) << 24) | (std::uint32_t(std::uint8_t(b[i + 1])) << 16) |
           (std::uint32_t(std::uint8_t(b[i + 2])) << 8) | std::uint32_t(std::uint8_t(b[i + 3]));
  };
  s = {true, be32(16), be32(20)};
  return s;
}

constexpr std::array<const char*, 10> kPngs{"stress_strain.png",  "confining_pressure.png", "coordination.png",
                                            "pressure_profile.png", "piece_pressure.png", "piece_pressure_std.png",
                                            "boundary_shape.png", "boundary_final.png", "rotation.png",
                                            "displacement.png"};

TEST(PlotCommand, OverlaysTwoRunsIntoTenPngsOfPlausibleSize) {
  if (!test::python_has("matplotlib")) GTEST_SKIP() << "matplotlib not importable by " << python_interpreter();
  Scratch tmp;
  test::small_run(tmp / "flex");
  test::small_run(tmp / "rigid", {"--set", "test.boundary=rigid", "--set",
                                  "specimen.file=" + (tmp / "flex" / "specimen.csv").string()});
  ASSERT_EQ(flexdem({"plot", (tmp / "flex").string(), (tmp / "rigid").string()}, tmp / "plot.out"), 0)
      << slurp(tmp / "plot.out");
  for (const char* name : kPngs) {
    const fs::path p = tmp / "flex" / "plots" / name;
    ASSERT_TRUE(fs::exists(p)) << name << "\n" << slurp(tmp / "plot.out");
    const PngSize s = png_size(p);
    EXPECT_TRUE(s.ok) << name << " is not a PNG";
    EXPECT_GE(s.width, 400u) << name;
    EXPECT_LE(s.width, 4000u) << name;
    EXPECT_GE(s.height, 300u) << name;
    EXPECT_LE(s.height, 4000u) << name;
    EXPECT_GT(fs::file_size(p), 10000u) << name << " looks empty";
  }
  // the field plots put the runs side by side: wider than one panel
  EXPECT_GT(png_size(tmp / "flex" / "plots" / "rotation.png").width, 700u);
}

TEST(RunCommand, QuietPrintsNothingAndStillMakesThePlots) {
  Scratch tmp;
  const fs::path run = tmp / "run";
  ASSERT_EQ(flexdem({"run", test::preset("biaxial-small.toml"), "-o", run.string(), "-q", "--set",
                     "specimen.count=300", "--set", "test.target_strain=0.005"},
                    tmp / "out.txt"),
            0);
  EXPECT_EQ(slurp(tmp / "out.txt"), "");
  EXPECT_TRUE(fs::exists(run / "summary.json"));
  if (test::python_has("matplotlib")) {
    EXPECT_TRUE(fs::exists(run / "plots" / "stress_strain.png"));
  }
}

TEST(RunCommand, ProgressWithoutATerminalIsPlainLines) {
  Scratch tmp;
  ASSERT_EQ(flexdem({"run", test::preset("biaxial-small.toml"), "-o", (tmp / "run").string(), "--no-plot", "--set",
                     "specimen.count=300", "--set", "test.target_strain=0.005"},
                    tmp / "out.txt"),
            0);
  const std::string out = slurp(tmp / "out.txt");
  EXPECT_EQ(out.find('\r'), std::string::npos) << "carriage returns in a log file";
  EXPECT_NE(out.find("consolidate: converged"), std::string::npos) << out;
  EXPECT_NE(out.find("done: "), std::string::npos) << out;
}

TEST(VtkSnapshots, AreReadBackByVtkWithRadiusAndRotationForEveryParticle) {
  if (!test::python_has("vtk")) GTEST_SKIP() << "python3 vtk (python3-vtk9) not importable";
  Scratch tmp;
  test::small_run(tmp / "run");
  const auto summary = read_flat_json(tmp / "run" / "summary.json");
  ASSERT_EQ(summary.at("n_particles"), "300");
  std::ofstream(tmp / "check.py") << R"(import glob, sys
import vtk
run, n = sys.argv[1], int(sys.argv[2])
parts = sorted(glob.glob(run + "/vtk/particles_*.vtp"))
walls = sorted(glob.glob(run + "/vtk/walls_*.vtp"))
assert len(parts) >= 2 and len(parts) == len(walls), (len(parts), len(walls))
for f in parts:
    r = vtk.vtkXMLPolyDataReader(); r.SetFileName(f); r.Update()
    d = r.GetOutput()
    assert d.GetNumberOfPoints() == n, (f, d.GetNumberOfPoints())
    assert d.GetNumberOfVerts() == n, (f, d.GetNumberOfVerts())
    pd = d.GetPointData()
    for name, comps in (("id", 1), ("radius", 1), ("velocity", 3), ("omega", 3), ("rotation", 3), ("displacement", 3), ("contacts", 1)):
        a = pd.GetArray(name)
        assert a is not None, (f, name)
        assert a.GetNumberOfComponents() == comps and a.GetNumberOfTuples() == n, (f, name)
    lo, hi = pd.GetArray("radius").GetRange()
    assert 0 < lo <= hi < 0.01, (lo, hi)
for f in walls:
    r = vtk.vtkXMLPolyDataReader(); r.SetFileName(f); r.Update()
    d = r.GetOutput()
    assert d.GetNumberOfLines() == 2 + 2 * 15, (f, d.GetNumberOfLines())  # platens + two 15-segment chains
    for name in ("piece", "group", "normal_force", "force"):
        assert d.GetCellData().GetArray(name) is not None, (f, name)
print("ok", len(parts))
)";
  const int code = wait_process(start_process(
      {python_interpreter(), (tmp / "check.py").string(), (tmp / "run").string(), "300"}, tmp / "check.out"));
  EXPECT_EQ(code, 0) << slurp(tmp / "check.out");
  EXPECT_NE(slurp(tmp / "check.out").find("ok"), std::string::npos) << slurp(tmp / "check.out");
}

TEST(PlotScript, IsFoundBesideAnInstalledOrBuildTreeExecutable) {
  Scratch tmp;
  ::unsetenv("FLEXDEM_PLOT_SCRIPT");
  const auto touch = [](const fs::path& p) {
    fs::create_directories(p.parent_path());
    std::ofstream(p) << "";
  };
  // installed: PREFIX/bin/flexdem, PREFIX/share/flexdem/plot_run.py
  touch(tmp / "prefix" / "bin" / "flexdem");
  touch(tmp / "prefix" / "share" / "flexdem" / "plot_run.py");
  EXPECT_EQ(find_plot_script(tmp / "prefix" / "bin" / "flexdem", tmp / "nowhere"),
            (tmp / "prefix" / "share" / "flexdem" / "plot_run.py").lexically_normal());
  // build tree: SOURCE/build/release/flexdem, SOURCE/scripts/plot_run.py
  touch(tmp / "src" / "build" / "release" / "flexdem");
  touch(tmp / "src" / "scripts" / "plot_run.py");
  EXPECT_EQ(find_plot_script(tmp / "src" / "build" / "release" / "flexdem"),
            (tmp / "src" / "scripts" / "plot_run.py").lexically_normal());
  // elsewhere: the source tree it was built from, else nothing
  EXPECT_EQ(find_plot_script(tmp / "elsewhere" / "flexdem", FLEXDEM_SOURCE_DIR),
            fs::path(FLEXDEM_SOURCE_DIR) / "scripts" / "plot_run.py");
  EXPECT_FALSE(find_plot_script(tmp / "elsewhere" / "flexdem").has_value());
}

}  // namespace
}  // namespace flexdem
