// Many-body checks: momentum conservation and bit-identical reruns.
#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "gas.hpp"
#include "engine/simulation.hpp"
#include "lab/generate.hpp"

namespace flexdem {
namespace {

using test::fill_gas;

/// Soft contacts (kn = 1e4 N/m) so that a few thousand steps see many collisions.
template <int Dim>
SimulationSettings<Dim> soft() {
  SimulationSettings<Dim> s;
  s.contact.particle = ContactParams{.kn = 1e4, .ks = 8e3, .friction = 0.3, .rolling_friction = 0.31};
  s.contact.wall = {ContactParams{.kn = 1e4, .ks = 8e3, .friction = 0.3}};
  return s;
}

template <int Dim>
void momentum_is_conserved_without_walls() {
  SimulationSettings<Dim> s = soft<Dim>();
  s.motion.local_damping = 0.0;
  s.contact.particle.rolling_friction = 0.31;
  Simulation<Dim> sim(s);
  fill_gas(sim, 600, Dim == 2 ? 1.2 : 0.35, 7);
  const Vec<Dim> p0 = sim.momentum();
  double scale = 0.0;
  for (std::size_t i = 0; i < sim.particles().size(); ++i)
    scale += sim.particles().mass[i] * norm(sim.particles().velocity[i]);
  std::size_t contacts = 0;
  for (int k = 0; k < 3000; ++k) {
    sim.step();
    contacts = std::max(contacts, sim.contacts().stats().particle_contacts);
  }
  ASSERT_GT(contacts, 20u);
  EXPECT_LT(norm(sim.momentum() - p0), 1e-12 * scale);
}
TEST(ManyBodies, MomentumIsConservedWithoutWalls2D) { momentum_is_conserved_without_walls<2>(); }
TEST(ManyBodies, MomentumIsConservedWithoutWalls3D) { momentum_is_conserved_without_walls<3>(); }

/// A cloud squeezed between two approaching platens, with local damping.
template <int Dim>
std::vector<Vec<Dim>> squeeze(std::uint64_t seed) {
  SimulationSettings<Dim> s = soft<Dim>();
  s.contact.particle.rolling_friction = 0.31;
  Simulation<Dim> sim(s);
  const double side = Dim == 2 ? 1.2 : 0.35;
  fill_gas(sim, 500, side, seed);
  Plane<Dim> bottom, top;
  bottom.normal[Dim - 1] = 1.0;
  top.normal[Dim - 1] = -1.0;
  top.point[Dim - 1] = side;
  top.velocity[Dim - 1] = -0.2;
  bottom.velocity[Dim - 1] = 0.2;
  sim.walls().add_plane(bottom);
  sim.walls().add_plane(top);
  for (int d = 0; d < Dim - 1; ++d) {
    Plane<Dim> a, b;
    a.normal[d] = 1.0;
    b.normal[d] = -1.0;
    b.point[d] = side;
    sim.walls().add_plane(a);
    sim.walls().add_plane(b);
  }
  sim.run(2000);
  EXPECT_GT(sim.walls().load(0).normal_force, 0.0);
  const auto& x = sim.particles().position;
  return {x.begin(), x.end()};
}

template <int Dim>
void rerun_is_bit_identical() {
  const auto a = squeeze<Dim>(11), b = squeeze<Dim>(11), c = squeeze<Dim>(12);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(Vec<Dim>)), 0);
  EXPECT_NE(std::memcmp(a.data(), c.data(), a.size() * sizeof(Vec<Dim>)), 0);
}
TEST(ManyBodies, SqueezedPackingIsBitIdenticalForTheSameSeed2D) { rerun_is_bit_identical<2>(); }
TEST(ManyBodies, SqueezedPackingIsBitIdenticalForTheSameSeed3D) { rerun_is_bit_identical<3>(); }

TEST(Generate, CloudHasNoOverlapAndTheRequestedSizes) {
  Region<3> cyl;
  cyl.cylinder_radius = 0.5;
  cyl.hi[2] = 2.0;
  const auto c = generate_cloud(cyl, GenerateSpec{.count = 2000, .rmin = 0.02, .ratio = 2.0, .seed = 3});
  ASSERT_EQ(c.size(), 2000u);
  for (std::size_t i = 0; i < c.size(); ++i) {
    EXPECT_GE(c[i].radius, 0.02);
    EXPECT_LE(c[i].radius, 0.04);
    EXPECT_TRUE(cyl.contains(c[i].centre, c[i].radius));
    for (std::size_t j = i + 1; j < c.size(); ++j)
      ASSERT_GE(norm(c[i].centre - c[j].centre), c[i].radius + c[j].radius);
  }
}

TEST(Generate, RminForPorosityReproducesThePapersTwoDimensionalSpecimen) {
  // 13,180 disks, porosity 0.159 in 100 mm x 50 mm: rmin = 0.2086 mm (SPEC section 1)
  EXPECT_NEAR(rmin_for_porosity<2>(13180, 0.1 * 0.05, 0.159, 2.0), 0.2086e-3, 0.0005e-3);
  // 27,588 spheres, porosity 0.362 in a 100 m x 50 m cylinder: rmin = 0.661 m
  EXPECT_NEAR(rmin_for_porosity<3>(27588, kPi * 25.0 * 25.0 * 100.0, 0.362, 2.0), 0.661, 0.001);
}

}  // namespace
}  // namespace flexdem
