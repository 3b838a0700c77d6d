// Periodic boundaries: a contact through the seam is the contact inside the box, its history
// survives the particles' wrapping back into the box, and a periodic box conserves momentum.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <random>

#include "gas.hpp"
#include "engine/simulation.hpp"
#include "lab/generate.hpp"

namespace flexdem {
namespace {

template <int Dim>
PeriodicBox<Dim> cube(double side) {
  PeriodicBox<Dim> b;
  for (int d = 0; d < Dim; ++d) {
    b.periodic[d] = true;
    b.hi[d] = side;
  }
  return b;
}

template <int Dim>
SimulationSettings<Dim> stiff_pair(bool periodic) {
  SimulationSettings<Dim> s;
  s.contact.particle = ContactParams{.law = LawKind::Linear, .kn = 1e6, .ks = 8e5, .friction = 0.3};
  s.contact.skin = 0.05;
  s.dt = 1e-3;
  s.threads = 1;
  if (periodic) s.periodic = cube<Dim>(10.0);
  return s;
}

struct PairRun {
  double shear_force = 0.0;   // [N] |history| at the end
  double normal_force = 0.0;  // [N]
  int wrapped = 0;            // times a centre was put back into the box
};

/// Two spheres pressed 0.1 m into each other, driven kinematically (fixed, moved by hand):
/// both drift 2 m along x, and j slides past i at 0.01 m/s, so that the shear spring
/// loads up while the pair crosses the seam (periodic, i starts at x0 = 9.6) or stays inside.
template <int Dim>
PairRun drive_pair(bool periodic, double x0) {
  Simulation<Dim> sim(stiff_pair<Dim>(periodic));
  auto& p = sim.particles();
  Vec<Dim> xi, xj;
  for (int d = 0; d < Dim; ++d) xi[d] = xj[d] = 5.0;
  xi[0] = x0;
  xj[0] = x0 + 0.7;  // inside [0, 10) or through the seam: 10.3 -> 0.3
  if (xj[0] >= 10.0) xj[0] -= 10.0;
  p.add(0, xi, 0.4, 2650.0);
  p.add(1, xj, 0.4, 2650.0);
  for (std::size_t k = 0; k < 2; ++k) {
    p.fixed[k] = 1;
    p.velocity[k][0] = 1.0;
  }
  p.velocity[1][1] = 0.01;
  PairRun r;
  for (int step = 0; step < 2000; ++step) {
    const double before = p.position[0][0] + p.position[1][0];
    sim.step();
    for (std::size_t k = 0; k < 2; ++k) p.position[k] += sim.dt() * p.velocity[k];
    if (p.position[0][0] + p.position[1][0] < before - 1.0) ++r.wrapped;
  }
  sim.step();  // the last pass's forces
  const auto h = sim.contacts().find_history(p, 0, 1);
  if (h) r.shear_force = norm(h->shear_force);
  sim.contacts().for_each_particle_contact(p, [&](std::size_t, std::size_t, double fn, const auto&) { r.normal_force = fn; });
  return r;
}

template <int Dim>
void pair_across_the_seam_is_the_pair_inside() {
  const PairRun seam = drive_pair<Dim>(true, 9.6), inside = drive_pair<Dim>(false, 3.6);
  EXPECT_GE(seam.wrapped, 1);
  ASSERT_GT(inside.shear_force, 1e3);  // ks * 0.02 m of slip = 1.6e4 N, below mu Fn = 3e4 N
  EXPECT_NEAR(seam.normal_force, 1e6 * 0.1, 1e3);  // overlap 0.1 m less the slip's 3e-4 m
  EXPECT_NEAR(seam.normal_force, inside.normal_force, 1e-9 * inside.normal_force);
  EXPECT_NEAR(seam.shear_force, inside.shear_force, 1e-9 * inside.shear_force);
}
TEST(Periodic, PairAcrossTheSeamHasTheForceAndHistoryOfThePairInside2D) { pair_across_the_seam_is_the_pair_inside<2>(); }
TEST(Periodic, PairAcrossTheSeamHasTheForceAndHistoryOfThePairInside3D) { pair_across_the_seam_is_the_pair_inside<3>(); }

using test::fill_gas;

/// Soft frictional particles in a fully periodic box.

template <int Dim>
SimulationSettings<Dim> soft_periodic(double side, int threads) {
  SimulationSettings<Dim> s;
  s.contact.particle = ContactParams{.kn = 1e4, .ks = 8e3, .friction = 0.3, .rolling_friction = 0.31};
  s.motion.local_damping = 0.0;
  s.threads = threads;
  s.periodic = cube<Dim>(side);
  return s;
}

template <int Dim>
void momentum_is_conserved_in_a_periodic_box() {
  const double side = Dim == 2 ? 1.2 : 0.35;
  Simulation<Dim> sim(soft_periodic<Dim>(side, 1));
  fill_gas(sim, 600, side, 7);
  const Vec<Dim> p0 = sim.momentum();
  double scale = 0.0;
  for (std::size_t i = 0; i < sim.particles().size(); ++i)
    scale += sim.particles().mass[i] * norm(sim.particles().velocity[i]);
  std::size_t seam_contacts = 0;
  for (int k = 0; k < 3000; ++k) {
    sim.step();
    const auto& p = sim.particles();
    sim.contacts().for_each_particle_contact(p, [&](std::size_t i, std::size_t j, double, const auto&) {
      if (norm(p.position[i] - p.position[j]) > 0.5 * side) ++seam_contacts;
    });
  }
  EXPECT_GT(seam_contacts, 20u);
  EXPECT_LT(norm(sim.momentum() - p0), 1e-12 * scale);
  for (std::size_t i = 0; i < sim.particles().size(); ++i)  // wrapped at the rebuilds: near the box
    for (int d = 0; d < Dim; ++d) {
      EXPECT_GT(sim.particles().position[i][d], -0.05 * side);
      EXPECT_LT(sim.particles().position[i][d], 1.05 * side);
    }
}
TEST(Periodic, MomentumIsConservedInAPeriodicBox2D) { momentum_is_conserved_in_a_periodic_box<2>(); }
TEST(Periodic, MomentumIsConservedInAPeriodicBox3D) { momentum_is_conserved_in_a_periodic_box<3>(); }

/// Enough particles (> kParallelMin) that two threads split the passes.
std::vector<Vec<2>> periodic_gas_two_threads() {
  Simulation<2> sim(soft_periodic<2>(2.4, 2));
  fill_gas(sim, 3000, 2.4, 5);
  sim.run(400);
  std::vector<Vec<2>> by_id(sim.particles().size());
  for (std::size_t i = 0; i < by_id.size(); ++i) by_id[sim.particles().id[i]] = sim.particles().position[i];
  return by_id;
}
TEST(Periodic, TwoThreadRerunIsBitIdentical) {
  const auto a = periodic_gas_two_threads(), b = periodic_gas_two_threads();
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(Vec<2>)), 0);
}

/// The lists of a dense random cloud in a periodic box hold exactly the pairs that brute force
/// finds within r_i + r_j + skin of the nearest image: none lost where the neighbour cells wrap
/// around (runs of cells split at the seam), none counted twice (3 cells a side: x - 1 and x + 1
/// are the same distance away).
template <int Dim>
void periodic_lists_hold_the_pairs_of_brute_force(double side, unsigned seed) {
  SimulationSettings<Dim> s = soft_periodic<Dim>(side, 1);
  s.contact.skin = 0.01;
  Simulation<Dim> sim(s);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const std::size_t n = Dim == 2 ? 1500 : 2500;
  for (std::size_t i = 0; i < n; ++i) {
    Vec<Dim> x;
    for (int d = 0; d < Dim; ++d) x[d] = side * u(rng);
    sim.particles().add(i, x, 0.01 * (1.0 + u(rng)), 2650.0);
  }
  sim.initialize();
  sim.contacts().update(sim.particles(), sim.walls());
  const auto& p = sim.particles();
  std::size_t within = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      Vec<Dim> d = p.position[j] - p.position[i];
      for (int k = 0; k < Dim; ++k) d[k] -= side * std::round(d[k] / side);
      within += norm(d) < p.radius[i] + p.radius[j] + 0.01 ? 1 : 0;
    }
  ASSERT_GT(within, n);
  EXPECT_EQ(sim.contacts().candidate_pairs(), within);
}
TEST(Periodic, ListsHoldThePairsOfBruteForce2D) {
  periodic_lists_hold_the_pairs_of_brute_force<2>(0.75, 3);  // 15 cells a side
  periodic_lists_hold_the_pairs_of_brute_force<2>(0.15, 4);  // 3
}
TEST(Periodic, ListsHoldThePairsOfBruteForce3D) {
  periodic_lists_hold_the_pairs_of_brute_force<3>(0.4, 5);   // 8 cells a side
  periodic_lists_hold_the_pairs_of_brute_force<3>(0.15, 6);  // 3
}

/// Every pair's history seen from its lower identity, from save().
template <int Dim>
std::map<std::pair<ParticleId, ParticleId>, ContactHistory<Dim>> histories(const Simulation<Dim>& sim) {
  const auto saved = sim.contacts().save(sim.particles());
  std::map<std::pair<ParticleId, ParticleId>, ContactHistory<Dim>> out;
  for (std::size_t k = 0; k < saved.pair_a.size(); ++k) {
    const ParticleId a = saved.pair_a[k], b = saved.pair_b[k];
    const auto& h = saved.pair_hist[k];
    out[{std::min(a, b), std::max(a, b)}] = a < b ? h : reversed(h);
  }
  return out;
}

/// A rebuild that sorts the slots again changes which particle of many pairs comes first, and
/// so which one owns the pair: every history is carried to the bit, seen from the same side.
template <int Dim>
void every_history_survives_a_sorting_rebuild() {
  const double side = Dim == 2 ? 1.2 : 0.35;
  Simulation<Dim> sim(soft_periodic<Dim>(side, 1));
  fill_gas(sim, 600, side, 11);
  sim.run(1500);
  auto& p = sim.particles();
  // Reverse the slots, so that the sort turns every pair around.
  for (std::size_t k = 0; k < p.size() / 2; ++k) p.swap_slots(k, p.size() - 1 - k);
  sim.contacts().request_rebuild();
  sim.contacts().refresh(p, sim.walls());  // moved back into cell order: the owners change
  const auto reversed_slots = histories(sim);
  sim.run(1);
  const auto before = histories(sim);
  for (std::size_t k = 0; k < p.size() / 2; ++k) p.swap_slots(k, p.size() - 1 - k);
  sim.contacts().request_rebuild();
  sim.contacts().refresh(p, sim.walls());
  const auto after = histories(sim);
  ASSERT_GT(before.size(), 40u);
  EXPECT_GT(reversed_slots.size(), 40u);
  EXPECT_EQ(before.size(), after.size());
  for (const auto& [key, h] : before) {
    const auto it = after.find(key);
    ASSERT_NE(it, after.end());
    EXPECT_EQ(it->second.shear_force, h.shear_force);
    EXPECT_EQ(it->second.rolling_moment, h.rolling_moment);
  }
}
TEST(Periodic, EveryHistorySurvivesASortingRebuild2D) { every_history_survives_a_sorting_rebuild<2>(); }
TEST(Periodic, EveryHistorySurvivesASortingRebuild3D) { every_history_survives_a_sorting_rebuild<3>(); }

TEST(Periodic, ABoxSideOfFewerThanThreeCellsIsRefused) {
  Simulation<3> sim(soft_periodic<3>(0.05, 1));  // cells of 2 rmax + skin >= 0.04 m
  sim.particles().add(0, Vec<3>{{0.01, 0.01, 0.01}}, 0.015, 2650.0);
  sim.particles().add(1, Vec<3>{{0.03, 0.03, 0.03}}, 0.015, 2650.0);
  EXPECT_THROW(sim.step(), std::invalid_argument);
}

}  // namespace
}  // namespace flexdem
