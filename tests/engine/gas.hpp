#pragma once
// A gas of particles for the many-body tests: a non-overlapping cloud in a box, random velocities.
#include <random>

#include "engine/simulation.hpp"
#include "lab/generate.hpp"

namespace flexdem::test {

/// n particles, radii U[0.01, 0.02] m, in [0, side]^Dim, velocity components N(0, 0.5) m/s.
template <int Dim>
void fill_gas(Simulation<Dim>& sim, std::size_t n, double side, std::uint64_t seed) {
  Region<Dim> box;
  for (int d = 0; d < Dim; ++d) box.hi[d] = side;
  const auto cloud = generate_cloud(box, GenerateSpec{.count = n, .rmin = 0.01, .ratio = 2.0, .seed = seed});
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 0.5);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    sim.particles().add(i, cloud[i].centre, cloud[i].radius, 2650.0);
    for (int d = 0; d < Dim; ++d) sim.particles().velocity[i][d] = g(rng);
  }
}

}  // namespace flexdem::test
