// Two-body analytic cases: collision duration, restitution, damping.
#include <gtest/gtest.h>

#include <cmath>

#include "engine/simulation.hpp"

namespace flexdem {
namespace {

struct CollisionResult {
  double contact_duration_s = 0.0;
  double restitution = 0.0;
  double energy_before = 0.0;
  double energy_after = 0.0;
};

template <int Dim>
CollisionResult collide(double kn, double damping, double speed = 0.1) {
  SimulationSettings<Dim> s;
  s.contact.particle = {.law = LawKind::Linear, .kn = kn, .ks = 0.8 * kn, .friction = 0.5};
  s.motion.local_damping = damping;
  const double r = 0.5, rho = 2650.0;
  const double m = ParticleStore<Dim>::particle_mass(r, rho);
  const double period = kPi * std::sqrt(0.5 * m / kn);
  s.dt = period / 2000.0;
  Simulation<Dim> sim(s);
  Vec<Dim> a{}, b{};
  b[0] = 2.0 * r + 1e-9;
  sim.particles().add(0, a, r, rho);
  sim.particles().add(1, b, r, rho);
  sim.particles().velocity[0][0] = speed;
  sim.particles().velocity[1][0] = -speed;
  CollisionResult out;
  out.energy_before = sim.kinetic_energy();
  int touching_steps = 0;
  for (int k = 0; k < 10000; ++k) {
    sim.step();
    if (sim.contacts().stats().particle_contacts > 0) ++touching_steps;
    const double gap = sim.particles().position[1][0] - sim.particles().position[0][0] - 2.0 * r;
    if (touching_steps > 0 && gap > 0.01) break;
  }
  out.contact_duration_s = touching_steps * sim.dt();
  out.restitution = (sim.particles().velocity[1][0] - sim.particles().velocity[0][0]) / (2.0 * speed);
  out.energy_after = sim.kinetic_energy();
  return out;
}

TEST(HeadOnCollision, LastsHalfThePeriodOfTheContactSpring3D) {
  const double kn = 1.2e8, m = ParticleStore<3>::particle_mass(0.5, 2650.0);
  const auto r = collide<3>(kn, 0.0);
  const double expected = kPi * std::sqrt(0.5 * m / kn);
  EXPECT_NEAR(r.contact_duration_s, expected, 0.01 * expected);
}

TEST(HeadOnCollision, LastsHalfThePeriodOfTheContactSpring2D) {
  const double kn = 1.2e8, m = ParticleStore<2>::particle_mass(0.5, 2650.0);
  const auto r = collide<2>(kn, 0.0);
  const double expected = kPi * std::sqrt(0.5 * m / kn);
  EXPECT_NEAR(r.contact_duration_s, expected, 0.01 * expected);
}

TEST(HeadOnCollision, IsElasticWithoutDamping) {
  EXPECT_NEAR(collide<3>(1.2e8, 0.0).restitution, 1.0, 1e-6);
  EXPECT_NEAR(collide<2>(1.2e8, 0.0).restitution, 1.0, 1e-6);
}

TEST(HeadOnCollision, LosesEnergyWithLocalDamping) {
  const auto r = collide<3>(1.2e8, 0.7);
  EXPECT_LT(r.energy_after, 0.5 * r.energy_before);
  EXPECT_GT(r.restitution, 0.0);
  EXPECT_LT(r.restitution, 0.9);
}

TEST(HeadOnCollision, ViscousNormalDampingLowersRestitution) {
  SimulationSettings<3> s;
  s.contact.particle = {.law = LawKind::Linear, .kn = 1e6, .ks = 1e6, .friction = 0.0, .normal_damping = 0.2};
  s.motion.local_damping = 0.0;
  Simulation<3> sim(s);
  sim.particles().add(0, Vec3{{0, 0, 0}}, 0.5, 1000.0);
  sim.particles().add(1, Vec3{{1.0 + 1e-9, 0, 0}}, 0.5, 1000.0);
  sim.particles().velocity[0][0] = 0.1;
  sim.particles().velocity[1][0] = -0.1;
  sim.run(20000);
  const double e = (sim.particles().velocity[1][0] - sim.particles().velocity[0][0]) / 0.2;
  // Linear spring-dashpot: e = exp(-zeta pi / sqrt(1 - zeta^2)) = 0.527 for zeta = 0.2 when
  // the dashpot may pull; with no tension the contact ends a little earlier and e is slightly
  // higher (Schwager & Poeschel 2007: 0.57 at zeta = 0.2).
  const double e_pulling = std::exp(-0.2 * kPi / std::sqrt(1.0 - 0.04));
  EXPECT_GT(e, e_pulling);
  EXPECT_LT(e, e_pulling + 0.06);
}

TEST(StableStep, UserStepAboveTheStableOneIsRefusedWithTheKeyNamed) {
  SimulationSettings<3> s;
  s.dt = 1.0;
  Simulation<3> sim(s);
  sim.particles().add(0, Vec3{}, 0.5, 2650.0);
  try {
    sim.initialize();
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("run.dt"), std::string::npos);
  }
}

TEST(StableStep, AutomaticStepIsTheSafetyFactorTimesTheStableOne) {
  SimulationSettings<3> s;
  s.dt_safety = 0.25;
  Simulation<3> sim(s);
  sim.particles().add(0, Vec3{}, 0.5, 2650.0);
  sim.initialize();
  const double stable = stable_step(sim.particles(), s.contact).value();
  EXPECT_DOUBLE_EQ(sim.dt(), 0.25 * stable);
  const double m = sim.particles().mass[0];
  EXPECT_LE(stable, std::sqrt(m / s.contact.particle.kn));
}

}  // namespace
}  // namespace flexdem
