// The integrator: every particle gets the leapfrog update with PFC local damping, bit for
// bit the one-particle formula, whether it lands in a SIMD block, a block with a fixed
// particle, or the tail; fixed particles do not move.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "particles/integrator.hpp"

namespace flexdem {
namespace {

/// -alpha |f| sign(v) added to f (zero while v = 0), as documented in integrator.hpp.
double damped(double f, double v, double alpha) {
  const double s = (v > 0.0 ? 1.0 : 0.0) - (v < 0.0 ? 1.0 : 0.0);
  return f - alpha * std::abs(f) * s;
}

template <int Dim>
void every_particle_gets_the_one_particle_update() {
  constexpr int RD = kRotDim<Dim>;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  ParticleStore<Dim> p;
  const std::size_t n = 37;  // not a multiple of any lane count: a tail
  for (std::size_t k = 0; k < n; ++k) {
    Vec<Dim> x;
    for (int d = 0; d < Dim; ++d) x[d] = 10.0 * u(rng);
    p.add(static_cast<ParticleId>(k), x, 0.5 + 0.25 * u(rng), 2650.0);
    for (int d = 0; d < Dim; ++d) {
      p.velocity[k][d] = k % 5 == 0 ? 0.0 : u(rng);  // some zero: no damping on them
      p.force[k][d] = 1e4 * u(rng);
    }
    for (int d = 0; d < RD; ++d) {
      p.omega[k][d] = u(rng);
      p.moment[k][d] = 1e3 * u(rng);
      p.rotation[k][d] = u(rng);
    }
  }
  p.fixed[9] = 1;  // a block with a fixed particle goes one by one
  p.fixed[n - 1] = 1;
  IntegratorSettings<Dim> s;
  s.local_damping = 0.7;
  for (int d = 0; d < Dim; ++d) s.gravity[d] = d == Dim - 1 ? -9.81 : 0.5;
  const double dt = 1e-4;
  const ParticleStore<Dim> before = p;
  advance_particles(p, s, dt, 1);

  for (std::size_t k = 0; k < n; ++k) {
    if (before.fixed[k]) {
      EXPECT_EQ(p.position[k], before.position[k]);
      EXPECT_EQ(p.velocity[k], before.velocity[k]);
      EXPECT_EQ(p.omega[k], before.omega[k]);
      continue;
    }
    const double m = before.mass[k], inv_m = 1.0 / m, inv_i = 1.0 / before.inertia[k];
    for (int d = 0; d < Dim; ++d) {
      const double f = before.force[k][d] + m * s.gravity[d];
      const double v = before.velocity[k][d] + damped(f, before.velocity[k][d], s.local_damping) * inv_m * dt;
      EXPECT_EQ(p.velocity[k][d], v) << "particle " << k << " component " << d;
      EXPECT_EQ(p.position[k][d], before.position[k][d] + v * dt) << "particle " << k;
    }
    for (int d = 0; d < RD; ++d) {
      const double w = before.omega[k][d] + damped(before.moment[k][d], before.omega[k][d], s.local_damping) * inv_i * dt;
      EXPECT_EQ(p.omega[k][d], w) << "particle " << k << " component " << d;
      EXPECT_EQ(p.rotation[k][d], before.rotation[k][d] + w * dt) << "particle " << k;
    }
  }
}

TEST(Integrator, EveryParticleGetsTheOneParticleUpdate2D) { every_particle_gets_the_one_particle_update<2>(); }
TEST(Integrator, EveryParticleGetsTheOneParticleUpdate3D) { every_particle_gets_the_one_particle_update<3>(); }

/// Free fall without damping: the leapfrog velocity is exact, v_n = v_0 + n g dt, and the
/// position x_n = x_0 + dt sum v_k (to roundoff).
TEST(Integrator, FreeFallIsExactLeapfrog) {
  ParticleStore<3> p;
  for (int k = 0; k < 10; ++k) p.add(k, Vec<3>{{{1.0 * k, 0.0, 100.0}}}, 0.5, 2650.0);
  IntegratorSettings<3> s;
  s.local_damping = 0.0;
  s.gravity = Vec<3>{{{0.0, 0.0, -9.81}}};
  const double dt = 1e-3;
  const int steps = 1000;
  for (int k = 0; k < steps; ++k) advance_particles(p, s, dt, 1);
  const double t = steps * dt;
  // x_n = x_0 + dt^2 g n (n + 1) / 2 (v_0 = 0): 100 - 9.81 * 1.001 / 2
  for (int k = 0; k < 10; ++k) {
    EXPECT_NEAR(p.velocity[k][2], -9.81 * t, 1e-9);
    EXPECT_NEAR(p.position[k][2], 100.0 - 9.81 * dt * dt * steps * (steps + 1) / 2.0, 1e-9);
    EXPECT_EQ(p.position[k][0], 1.0 * k);
  }
}

}  // namespace
}  // namespace flexdem
