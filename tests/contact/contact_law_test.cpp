// The rolling-resistance linear law, one contact at a time and on a wall.
#include <gtest/gtest.h>

#include <cmath>

#include "contact/contact_law.hpp"
#include "engine/simulation.hpp"

namespace flexdem {
namespace {

TEST(ContactLaw, RegistryListsBothLawsByConfigName) {
  ASSERT_NE(find_law("rrlinear"), nullptr);
  EXPECT_EQ(find_law("rrlinear")->kind, LawKind::RollingResistanceLinear);
  ASSERT_NE(find_law("linear"), nullptr);
  EXPECT_EQ(find_law("hertz"), nullptr);
  EXPECT_EQ(law_name(LawKind::Linear), "linear");
}

TEST(ContactLaw, NormalForceIsStiffnessTimesOverlapAndNeverTension) {
  const ContactParams p{.kn = 1e6, .ks = 5e5};
  ContactHistory<3> h{};
  ContactKinematics<3> k{.normal = Vec3{{1, 0, 0}}, .overlap = 1e-3, .rbar = 0.5, .mass_eff = 1.0};
  const auto f = evaluate_contact(p, k, h, 1e-4);
  EXPECT_DOUBLE_EQ(f.normal_force, 1e3);
  EXPECT_DOUBLE_EQ(f.force[0], -1e3);  // pushes i away from j
  ContactParams damped = p;
  damped.normal_damping = 1.0;
  k.rel_velocity = Vec3{{10.0, 0, 0}};  // separating fast: the dashpot would pull
  EXPECT_DOUBLE_EQ(evaluate_contact(damped, k, h, 1e-4).normal_force, 0.0);
}

TEST(ContactLaw, ShearSpringGrowsIncrementallyThenSlipsAtCoulomb) {
  const ContactParams p{.kn = 1e6, .ks = 5e5, .friction = 0.3};
  ContactHistory<2> h{};
  const ContactKinematics<2> k{.normal = Vec2{{0, -1}}, .overlap = 1e-3, .rel_velocity = Vec2{{0.01, 0}},
                               .rbar = 0.5, .mass_eff = 1.0};
  const double dt = 1e-3;
  auto f = evaluate_contact(p, k, h, dt);
  EXPECT_NEAR(f.force[0], p.ks * 0.01 * dt, 1e-12);
  EXPECT_FALSE(f.sliding);
  for (int s = 0; s < 1000; ++s) f = evaluate_contact(p, k, h, dt);
  EXPECT_TRUE(f.sliding);
  EXPECT_NEAR(norm(h.shear_force), 0.3 * 1e3, 1e-9);
}

TEST(ContactLaw, StoredShearForceTurnsWithTheContactPlaneKeepingItsMagnitude) {
  const ContactParams p{.kn = 1e6, .ks = 5e5, .friction = 1.0};
  ContactHistory<3> h{.shear_force = Vec3{{0, 10.0, 0}}, .rolling_moment = {}};
  const double c = std::cos(0.1), s = std::sin(0.1);
  const ContactKinematics<3> k{.normal = Vec3{{c, s, 0}}, .overlap = 1e-3, .rbar = 0.5, .mass_eff = 1.0};
  evaluate_contact(p, k, h, 1e-4);
  EXPECT_NEAR(norm(h.shear_force), 10.0, 1e-12);
  EXPECT_NEAR(dot(h.shear_force, k.normal), 0.0, 1e-12);
}

template <int Dim>
void rolling_moment_grows_then_saturates() {
  const ContactParams p{.law = LawKind::RollingResistanceLinear, .kn = 1e6, .ks = 5e5, .friction = 0.3,
                        .rolling_friction = 0.31};
  ContactHistory<Dim> h{};
  ContactKinematics<Dim> k{};
  k.normal[Dim - 1] = -1.0;
  k.overlap = 1e-3;
  k.rbar = 0.4;
  k.mass_eff = 1.0;
  k.rel_omega[0] = -0.05;  // 2D: spin about z; 3D: about x (in the contact plane)
  const double dt = 1e-3, kr = p.ks * k.rbar * k.rbar;
  ContactForce<Dim> f;
  for (int s = 0; s < 10; ++s) f = evaluate_contact(p, k, h, dt);
  EXPECT_NEAR(f.rolling_moment[0], kr * -0.05 * 10 * dt, 1e-12);
  for (int s = 0; s < 100000; ++s) f = evaluate_contact(p, k, h, dt);
  EXPECT_NEAR(std::abs(f.rolling_moment[0]), 0.31 * k.rbar * p.kn * k.overlap, 1e-9);
  EXPECT_NEAR(norm(f.rolling_moment), 0.31 * k.rbar * p.kn * k.overlap, 1e-9);
}
TEST(ContactLaw, RollingMomentGrowsWithKrAndSaturatesAtMuRTimesRbarTimesFn2D) { rolling_moment_grows_then_saturates<2>(); }
TEST(ContactLaw, RollingMomentGrowsWithKrAndSaturatesAtMuRTimesRbarTimesFn3D) { rolling_moment_grows_then_saturates<3>(); }

TEST(ContactLaw, ThreeDimensionalRollingIgnoresTwistAboutTheNormal) {
  const ContactParams p{.law = LawKind::RollingResistanceLinear, .kn = 1e6, .ks = 5e5, .rolling_friction = 0.31};
  ContactHistory<3> h{};
  const ContactKinematics<3> k{.normal = Vec3{{0, 0, -1}}, .overlap = 1e-3, .rel_omega = Vec3{{0, 0, 3.0}},
                               .rbar = 0.4, .mass_eff = 1.0};
  EXPECT_DOUBLE_EQ(norm(evaluate_contact(p, k, h, 1e-3).rolling_moment), 0.0);
}

/// A particle pressed on a floor by gravity (mu = 0.2 at the wall), pushed sideways.
template <int Dim>
Simulation<Dim> particle_on_floor(double rolling_friction_wall) {
  SimulationSettings<Dim> s;
  s.contact.wall = {ContactParams{.law = LawKind::RollingResistanceLinear, .kn = 1.2e7, .ks = 1.0e7,
                                  .friction = 0.2, .rolling_friction = rolling_friction_wall}};
  s.motion.local_damping = 0.0;
  s.motion.gravity[Dim - 1] = -9.81;
  Simulation<Dim> sim(s);
  Plane<Dim> floor;
  floor.normal[Dim - 1] = 1.0;
  sim.walls().add_plane(floor);
  Vec<Dim> x{};
  x[Dim - 1] = 0.1;
  sim.particles().add(0, x, 0.1, 2650.0);
  return sim;
}

template <int Dim>
void sliding_saturates_at_coulomb() {
  auto sim = particle_on_floor<Dim>(0.0);
  // settle, then slide fast enough that it keeps sliding for a while
  sim.motion().local_damping = 0.7;
  sim.run(4000);
  sim.motion().local_damping = 0.0;
  sim.particles().velocity[0][0] = 1.0;
  sim.particles().omega[0] = Rot<Dim>{};
  for (int s = 0; s < 200; ++s) sim.step();
  const auto& load = sim.walls().load(0);
  ASSERT_GT(load.normal_force, 0.0);
  const double weight = sim.particles().mass[0] * 9.81;
  EXPECT_NEAR(load.normal_force, weight, 0.05 * weight);
  EXPECT_NEAR(std::abs(load.force[0]), 0.2 * load.normal_force, 1e-9 * weight);
  EXPECT_EQ(sim.contacts().stats().sliding, 1u);
}
TEST(WallFriction, SlidingParticleTangentialForceSaturatesAtMuFn2D) { sliding_saturates_at_coulomb<2>(); }
TEST(WallFriction, SlidingParticleTangentialForceSaturatesAtMuFn3D) { sliding_saturates_at_coulomb<3>(); }

template <int Dim>
void spinning_particle_rolling_limit() {
  auto sim = particle_on_floor<Dim>(0.1);
  sim.motion().local_damping = 0.7;
  sim.run(4000);
  // hold the centre, spin it: rolling moment grows kr dtheta, then saturates
  sim.particles().fixed[0] = 1;
  Rot<Dim> w{};
  w[0] = 0.02;
  sim.particles().omega[0] = w;
  const double r = 0.1, kr = 1.0e7 * r * r;
  const int steps = 3;
  for (int s = 0; s < steps; ++s) sim.step();
  double m_roll = 0.0;
  double fn = 0.0;
  auto rolling_moment = [&] {
    sim.contacts().for_each_wall_contact([&](std::size_t, PieceId, const Vec<Dim>&, double f) { fn = f; });
    // moment on the particle minus that of the shear force about its centre
    const auto saved = sim.contacts().save(sim.particles());
    return saved.wall_hist.empty() ? 0.0 : saved.wall_hist[0].rolling_moment[0];
  };
  m_roll = rolling_moment();
  EXPECT_NEAR(m_roll, -kr * 0.02 * steps * sim.dt(), 1e-6 * std::abs(m_roll) + 1e-15);
  for (int s = 0; s < 100000; ++s) sim.step();
  m_roll = rolling_moment();
  EXPECT_NEAR(std::abs(m_roll), 0.1 * r * fn, 1e-9 * r * fn);
}
TEST(RollingResistance, SpinningParticleOnWallSaturatesAtMuRTimesRTimesFn2D) { spinning_particle_rolling_limit<2>(); }
TEST(RollingResistance, SpinningParticleOnWallSaturatesAtMuRTimesRTimesFn3D) { spinning_particle_rolling_limit<3>(); }

}  // namespace
}  // namespace flexdem
