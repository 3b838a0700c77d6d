// Instability detection: each kind of blow-up is named with the particle or wall piece.
#include "engine/stability.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace flexdem {
namespace {

/// Two disks of radius 1 mm side by side (gap `gap`), a floor plane under them, one step done.
Simulation<2> pair(double gap) {
  SimulationSettings<2> s;
  s.contact.particle = {.law = LawKind::Linear, .kn = 1e5, .ks = 1e5, .friction = 0.3};
  s.contact.wall = {{.law = LawKind::Linear, .kn = 1e5, .ks = 1e5, .friction = 0.3}};
  Simulation<2> sim(s);
  sim.particles().add(7, {{0.0, 0.0011}}, 1e-3, 2650.0);
  sim.particles().add(9, {{2e-3 + gap, 0.0011}}, 1e-3, 2650.0);
  Plane<2> floor;
  floor.normal = {{0.0, 1.0}};
  sim.walls().add_plane(floor, 3);
  sim.step();
  return sim;
}

std::string problem(const Simulation<2>& sim, StabilityBounds b = {}) {
  const auto why = find_instability(sim, b);
  return why ? *why : std::string();
}

TEST(Stability, AHealthyPairIsNotFlagged) { EXPECT_EQ(problem(pair(-1e-6)), ""); }

TEST(Stability, ANonFiniteVelocityNamesTheParticle) {
  auto sim = pair(1e-4);
  sim.particles().velocity[1][0] = std::numeric_limits<double>::quiet_NaN();
  const std::string m = problem(sim);
  EXPECT_NE(m.find("particle 9"), std::string::npos) << m;
  EXPECT_NE(m.find("velocity is not finite"), std::string::npos) << m;
}

TEST(Stability, AnInfinitePlaneNamesTheWallPiece) {
  auto sim = pair(1e-4);
  sim.walls().plane_of(0).velocity[1] = std::numeric_limits<double>::infinity();
  const std::string m = problem(sim);
  EXPECT_NE(m.find("wall piece 0"), std::string::npos) << m;
  EXPECT_NE(m.find("group 3"), std::string::npos) << m;
}

TEST(Stability, AParticleFasterThanTheBoundIsNamedWithItsSpeed) {
  auto sim = pair(1e-4);
  sim.particles().velocity[0] = {{3.0, 4.0}};
  const std::string m = problem(sim, {.max_speed = 4.9});
  EXPECT_NE(m.find("particle 7"), std::string::npos) << m;
  EXPECT_NE(m.find("speed 5 m/s"), std::string::npos) << m;
  EXPECT_EQ(problem(sim, {.max_speed = 5.1}), "");
}

TEST(Stability, AnOverlapBeyondTheFractionNamesBothParticles) {
  const auto sim = pair(-0.8e-3);  // 0.8 of the radius, a little less after the step
  const std::string m = problem(sim, {.max_overlap = 0.5});
  EXPECT_NE(m.find("particles 7 and 9 overlap by 0.7"), std::string::npos) << m;
  EXPECT_EQ(problem(sim, {.max_overlap = 0.9}), "");
}

TEST(Stability, ADeepWallOverlapNamesTheWallPiece) {
  auto sim = pair(1e-4);
  sim.particles().position[0][1] = 0.2e-3;  // 0.8 of the radius into the floor
  sim.step();
  const std::string m = problem(sim, {.max_overlap = 0.5, .max_wall_overlap = 0.5});
  EXPECT_NE(m.find("overlaps wall piece 0 (group 3)"), std::string::npos) << m;
}

}  // namespace
}  // namespace flexdem
