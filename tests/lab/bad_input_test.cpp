// Input that cannot hurt: every bad value, unknown key and contradictory setting is refused
// before anything is written, with a message that names the key, the allowed range and its unit.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "../app/cli_helpers.hpp"
#include "lab/config_schema.hpp"

namespace flexdem {
namespace {

namespace fs = std::filesystem;

struct BadInput {
  const char* preset;
  std::vector<std::string> sets;
  const char* says;  // a part of the message
};

const std::vector<BadInput>& bad_inputs() {
  static const std::vector<BadInput> cases{
      {"biaxial-small.toml", {"run.dimension=4"}, "run.dimension = 4 is out of range: must be >= 2 and <= 3"},
      {"biaxial-small.toml", {"run.dimension=two"}, "run.dimension must be an integer"},
      {"biaxial-small.toml", {"run.dt=-1"}, "run.dt = -1 s is out of range: must be >= 0 s"},
      {"biaxial-small.toml", {"run.dt=1.0"}, "above the stable time step"},
      {"biaxial-small.toml", {"run.dt_safety=0"}, "run.dt_safety = 0 of the stable step is out of range"},
      {"biaxial-small.toml", {"run.dt_safety=1.5"}, "run.dt_safety"},
      {"biaxial-small.toml", {"run.seed=-3"}, "run.seed = -3 is out of range"},
      {"biaxial-small.toml", {"run.output_every=0"}, "run.output_every = 0 steps is out of range: must be >= 1 steps"},
      {"biaxial-small.toml", {"run.snapshot_every=-0.1"}, "run.snapshot_every"},
      {"biaxial-small.toml", {"run.vtk=3"}, "run.vtk must be true or false"},
      {"biaxial-small.toml", {"run.checkpoint_seconds=-1"}, "run.checkpoint_seconds = -1 s is out of range"},
      {"biaxial-small.toml", {"run.checkpoint_steps=1.5"}, "run.checkpoint_steps must be an integer"},
      {"biaxial-small.toml", {"run.skin_fraction=0"}, "run.skin_fraction"},
      {"biaxial-small.toml", {"run.skin_fraction=nan"}, "run.skin_fraction = nan"},
      {"biaxial-small.toml", {"run.stop_after_steps=-5"}, "run.stop_after_steps"},
      {"biaxial-small.toml", {"specimen.count=1"}, "specimen.count = 1 particles is out of range"},
      {"biaxial-small.toml", {"specimen.count=5"}, "specimen.count = 5 is too small for the specimen"},
      {"biaxial-small.toml", {"specimen.count=1e3.5"}, "specimen.count must be an integer"},
      {"biaxial-small.toml", {"specimen.porosity=0.05"}, "impossible with specimen.radius_ratio = 2 in 2D"},
      {"biaxial-small.toml", {"specimen.porosity=0.13", "specimen.radius_ratio=1"}, "must be >= 0.14"},
      {"triaxial-small.toml", {"specimen.porosity=0.25"}, "impossible with specimen.radius_ratio = 2 in 3D"},
      {"biaxial-small.toml", {"specimen.porosity=0.96"}, "specimen.porosity = 0.96 is out of range"},
      {"biaxial-small.toml", {"specimen.radius_ratio=0.5"}, "specimen.radius_ratio"},
      {"biaxial-small.toml", {"specimen.height=0"}, "specimen.height = 0 m is out of range: must be > 0 m"},
      {"biaxial-small.toml", {"specimen.width=-1"}, "specimen.width = -1 m"},
      {"biaxial-small.toml", {"specimen.initial_radius_fraction=1.2"}, "specimen.initial_radius_fraction"},
      {"biaxial-small.toml", {"specimen.expansion_steps=0"}, "specimen.expansion_steps"},
      {"biaxial-small.toml", {"specimen.file=/no/such/specimen.csv"}, "does not exist"},
      {"biaxial-small.toml", {"material.density=0"}, "material.density = 0 kg/m^3 is out of range"},
      {"biaxial-small.toml", {"material.local_damping=1"}, "material.local_damping"},
      {"biaxial-small.toml", {"material.density_scaling=-2"}, "material.density_scaling"},
      {"biaxial-small.toml", {"contact.particle.kn=-1"}, "contact.particle.kn = -1 N/m is out of range"},
      {"biaxial-small.toml", {"contact.wall.ks=-1"}, "contact.wall.ks = -1 N/m"},
      {"biaxial-small.toml", {"contact.particle.law=hertz"}, "choose one of"},
      {"biaxial-small.toml", {"contact.wall.friction=-0.1"}, "contact.wall.friction"},
      {"biaxial-small.toml", {"contact.particle.normal_damping=1"}, "contact.particle.normal_damping"},
      {"biaxial-small.toml", {"servo.sigma3=0"}, "servo.sigma3 = 0 Pa is out of range: must be > 0 Pa"},
      {"biaxial-small.toml", {"servo.sigma3=-2e5"}, "servo.sigma3 = -200000 Pa"},
      {"biaxial-small.toml", {"servo.sigma3=\"high\""}, "servo.sigma3 must be a number (in Pa)"},
      {"biaxial-small.toml", {"servo.relaxation=0"}, "servo.relaxation"},
      {"biaxial-small.toml", {"servo.integral=0.5"}, "servo.integral"},
      {"biaxial-small.toml", {"servo.tolerance=0"}, "servo.tolerance"},
      {"biaxial-small.toml", {"servo.check_every=0"}, "servo.check_every"},
      {"biaxial-small.toml", {"test.boundary=wra"}, "test.boundary = \"wra\" is not allowed"},
      {"triaxial-small.toml", {"test.boundary=flexible"}, "test.boundary = \"flexible\" is not allowed"},
      {"biaxial-small.toml", {"test.layers=0"}, "test.layers = 0 segments or rings is out of range: must be >= 1"},
      {"triaxial-small.toml", {"test.nodes_per_ring=5"}, "test.nodes_per_ring = 5 nodes is out of range: must be >= 6"},
      {"biaxial-small.toml", {"test.weights=heavy"}, "test.weights"},
      {"biaxial-small.toml", {"test.strain_rate=-1"}, "test.strain_rate = -1 1/s"},
      {"biaxial-small.toml", {"test.inertial_number=0.5"}, "test.inertial_number"},
      {"biaxial-small.toml", {"test.target_strain=0"}, "test.target_strain"},
      {"biaxial-small.toml", {"test.target_strain=0.9"}, "test.target_strain"},
      {"biaxial-small.toml", {"stability.max_overlap=0"}, "stability.max_overlap"},
      {"biaxial-small.toml", {"stability.speed_factor=0.5"}, "stability.speed_factor"},
      {"biaxial-small.toml", {"stability.check_every=0"}, "stability.check_every"},
      {"biaxial-small.toml", {"servo.sigma_3=1e5"}, "did you mean 'servo.sigma3'"},
      {"biaxial-small.toml", {"test.layer=5"}, "did you mean 'test.layers'"},
      {"biaxial-small.toml", {"tset.layers=5"}, "unknown key 'tset.layers'"},
      {"biaxial-small.toml", {"run=3"}, "run"},
  };
  return cases;
}

std::string preset(const char* name) { return (fs::path(FLEXDEM_SOURCE_DIR) / "configs" / name).string(); }

/// What `flexdem run` checks before it writes anything; the message, empty if accepted.
std::string refusal(const BadInput& c) {
  try {
    auto cfg = ConfigReader::from_file(preset(c.preset));
    for (const auto& s : c.sets) cfg.apply_override(s);
    const CompressionSpec spec = read_compression_spec(cfg);
    cfg.check_unknown_keys();
    check_compression_spec(spec);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(BadInput, EveryCaseIsRefusedWithAMessageNamingTheKeyRangeAndUnit) {
  for (const auto& c : bad_inputs()) {
    const std::string m = refusal(c);
    EXPECT_NE(m.find(c.says), std::string::npos) << c.sets.front() << " -> '" << m << "'";
  }
  std::cout << "[          ] " << bad_inputs().size() << " bad inputs refused\n";
}

TEST(BadInput, ThePresetsAndTheirResolvedConfigsAreAccepted) {
  for (const char* p : {"biaxial-small.toml", "triaxial-small.toml", "biaxial-paper.toml", "triaxial-paper.toml"})
    EXPECT_EQ(refusal({p, {}, ""}), "") << p;
}

TEST(BadInput, TheCommandLineExitsWithCodeTwoAndWritesNothingForEveryCase) {
  test::Scratch tmp;
  int k = 0;
  for (const auto& c : bad_inputs()) {
    const fs::path dir = tmp / ("run" + std::to_string(k++));
    std::vector<std::string> args{"run", preset(c.preset), "-o", dir.string(), "-q", "--no-plot"};
    for (const auto& s : c.sets) args.insert(args.end(), {"--set", s});
    EXPECT_EQ(test::flexdem(args, tmp / "out.txt"), 2) << c.sets.front() << ": " << test::slurp(tmp / "out.txt");
    EXPECT_FALSE(fs::exists(dir)) << c.sets.front();
  }
}

}  // namespace
}  // namespace flexdem
