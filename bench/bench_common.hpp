#pragma once
// What the benchmarks share: the dense packings (built once, cached as packing CSVs) and
// the contact parameters of the reference case.
//
//   3D: 27,600 spheres, radii uniform in [2/3, 4/3] m, porosity 0.362 (the paper's triaxial specimen)
//   2D: 13,180 disks,   radii uniform in [2/3, 4/3] m, porosity 0.159 (the paper's biaxial specimen)
//   in a box (a, a, 2a) / (a, 2a) with plane walls; density 2650, kn 1.2e8, ks 1e8, mu 0.2.
//
// Built by random sequential addition at 72% (3D) / 75% (2D) of the final radii, a
// frictionless geometric radius growth over 3000 steps with local damping 0.7, then 2000
// steps of relaxation (dt 1e-3). Rows are written in identity order, so that the file is
// the same whatever order an engine keeps its slots in.
#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <string_view>
#include <vector>

#if defined(_OPENMP)
#include <omp.h>
#endif

#include "engine/simulation.hpp"
#include "io/packing.hpp"
#include "lab/generate.hpp"

namespace flexdem::bench {

namespace fs = std::filesystem;

constexpr double kRmin = 2.0 / 3.0, kRatio = 2.0, kDensity = 2650.0;

template <int Dim>
std::size_t default_count() { return Dim == 3 ? 27600 : 13180; }
template <int Dim>
double target_porosity() { return Dim == 3 ? 0.362 : 0.159; }

/// Box with sides (a, 2a) / (a, a, 2a) that holds the particles at the target porosity.
template <int Dim>
Vec<Dim> box_for(std::size_t count) {
  const double solid = static_cast<double>(count) * mean_particle_volume<Dim>(kRmin, kRatio);
  const double volume = solid / (1.0 - target_porosity<Dim>());
  const double a = std::pow(volume / 2.0, 1.0 / Dim);
  Vec<Dim> hi;
  for (int d = 0; d < Dim; ++d) hi[d] = a;
  hi[Dim - 1] = 2.0 * a;
  return hi;
}

template <int Dim>
void add_box_walls(Walls<Dim>& w, const Vec<Dim>& hi) {
  for (int d = 0; d < Dim; ++d) {
    Plane<Dim> lo_pl, hi_pl;
    lo_pl.normal[d] = 1.0;
    hi_pl.normal[d] = -1.0;
    hi_pl.point[d] = hi[d];
    w.add_plane(lo_pl);
    w.add_plane(hi_pl);
  }
}

inline ContactParams law_params(std::string_view law) {
  ContactParams p{.law = LawKind::Linear, .kn = 1.2e8, .ks = 1.0e8, .friction = 0.2, .rolling_friction = 0.0};
  if (law == "rrlinear") {
    p.law = LawKind::RollingResistanceLinear;
    p.rolling_friction = 0.31;
  }
  return p;
}

template <int Dim>
void set_threads(SimulationSettings<Dim>& s, int t) {
  // Engines without the setting (the baseline) use the OpenMP default set below.
  if constexpr (requires { s.threads; }) s.threads = t;
#if defined(_OPENMP)
  omp_set_num_threads(t);
#endif
}

/// The settings of one benchmark case: `law` linear (no damping: the LAMMPS reference case)
/// or rrlinear (mu_r 0.31, local damping 0.7: the lab's default); walls with the same law.
template <int Dim>
SimulationSettings<Dim> case_settings(std::string_view law, int threads, bool sort) {
  SimulationSettings<Dim> s;
  s.contact.particle = law_params(law);
  s.contact.wall = {s.contact.particle};
  s.contact.skin = 0.2;
  s.motion.local_damping = law == "rrlinear" ? 0.7 : 0.0;
  s.dt = 1e-3;
  set_threads(s, threads);
  if constexpr (requires { s.contact.spatial_sort; }) s.contact.spatial_sort = sort;
  (void)sort;
  return s;
}

/// The packing's particles (at rest) and its box walls into `sim`, then initialize().
template <int Dim>
void load(Simulation<Dim>& sim, const std::vector<PackingRow<Dim>>& rows) {
  for (std::size_t i = 0; i < rows.size(); ++i) sim.particles().add(i, rows[i].x, rows[i].r, kDensity);
  add_box_walls(sim.walls(), box_for<Dim>(rows.size()));
  sim.initialize();
}

/// Isotropic compression by geometric radius growth: every radius times `factor` in `steps`
/// steps (mass and inertia follow, density kDensity), then `relax` steps.
template <int Dim>
void grow_radii(Simulation<Dim>& sim, double factor, std::uint64_t steps, std::uint64_t relax) {
  const double growth = std::pow(factor, 1.0 / static_cast<double>(steps));
  auto& p = sim.particles();
  for (std::uint64_t k = 0; k < steps; ++k) {
    for (std::size_t i = 0; i < p.size(); ++i) {
      p.radius[i] *= growth;
      p.mass[i] = ParticleStore<Dim>::particle_mass(p.radius[i], kDensity);
      p.inertia[i] = ParticleStore<Dim>::particle_inertia(p.mass[i], p.radius[i]);
    }
    sim.step();
  }
  sim.run(relax);
}

/// The cached packing (cache/dense{Dim}d_{count}.csv), built on first use.
template <int Dim>
std::vector<PackingRow<Dim>> packing(const fs::path& cache) {
  const std::size_t n = default_count<Dim>();
  const fs::path file = cache / fmt::format("dense{}d_{}.csv", Dim, n);
  if (fs::exists(file)) return read_packing<Dim>(file);
  fmt::print("building the {}D packing ({} particles) into {} ...\n", Dim, n, file.string());
  const Vec<Dim> hi = box_for<Dim>(n);
  Region<Dim> box;
  box.hi = hi;
  const double fraction = Dim == 3 ? 0.72 : 0.75;
  const auto cloud = generate_cloud(box, GenerateSpec{.count = n, .rmin = fraction * kRmin, .ratio = kRatio, .seed = 2024});
  SimulationSettings<Dim> s;
  s.contact.particle = law_params("linear");
  s.contact.particle.friction = 0.0;  // frictionless preparation: the densest packing
  s.contact.wall = {s.contact.particle};
  s.contact.skin = 0.2;
  s.motion.local_damping = 0.7;
  s.dt = 1e-3;
  Simulation<Dim> sim(s);
  for (std::size_t i = 0; i < cloud.size(); ++i) sim.particles().add(i, cloud[i].centre, cloud[i].radius, kDensity);
  add_box_walls(sim.walls(), hi);
  sim.initialize();
  grow_radii(sim, 1.0 / fraction, 3000, 2000);  // the exact final radii: the sampled radii / fraction
  fmt::print("  done: {} contacts/particle, unbalanced force ratio {:.3g}\n",
             2.0 * static_cast<double>(sim.contacts().stats().particle_contacts) / static_cast<double>(n),
             sim.unbalanced_force_ratio());
  // Rows in identity (generation) order, whatever order the engine keeps its slots in.
  const auto& q = sim.particles();
  std::vector<std::size_t> slot_of(q.size());
  for (std::size_t i = 0; i < q.size(); ++i) slot_of[q.id[i]] = i;
  ParticleStore<Dim> by_id;
  for (std::size_t k = 0; k < q.size(); ++k) by_id.add(k, q.position[slot_of[k]], q.radius[slot_of[k]], kDensity);
  fs::create_directories(cache);
  write_packing(file, by_id);
  return read_packing<Dim>(file);
}

}  // namespace flexdem::bench
