// flexdem's side of the peer comparison (bench/peers/run_peers.py): the dense periodic
// packing, built once and exported for LAMMPS / LIGGGHTS, and the timed run on it.
//
//   peer_bench build --dim 2|3 --out DIR [--count N] [--porosity P] [--prep-friction MU] [--seed S]
//       DIR/packing{D}d.csv (x,y[,z],r by identity), DIR/packing{D}d.box (side [m]),
//       DIR/packing{D}d.data (LAMMPS atom_style sphere data file, ids = flexdem ids + 1)
//   peer_bench run --dim 2|3 --dir DIR [--steps 10000] [--warmup 100] [--threads T]
//       one line of key=value: rate (particle-steps/s of the timed steps, wall clock),
//       seconds, cpu_share (CPU time of the process / (wall time x threads): below 1 when the
//       machine is shared), mean_stress [Pa] (contact virial after the timed steps, compression
//       positive, as LAMMPS's `compute pressure NULL virial`), coordination, rebuilds
//   peer_bench scale --dim 3 --dir DIR --tiles A,B,C [--steps N] [--warmup N] [--threads T]
//       the packing repeated A x B x C times in a periodic box of A x B x C sides (the same
//       local structure at every size: what changes is only the memory traffic), timed like
//       `run`; also ns per particle-step and the peak resident memory per particle
//       (getrusage ru_maxrss of the whole process, packing loading included) and the share of
//       the resident memory in transparent huge pages at the end (/proc/self/smaps_rollup:
//       AnonHugePages / Rss; 0 where the kernel has none to give)
//
// The work is the peers' (see bench/README.md, *Peers*): radii uniform in [rmin, 2 rmin],
// rmin 2/3 m, density 2650, linear springs kn 1.2e8, kt 1e8 N/m with tangential history and
// Coulomb friction 0.2, no rolling resistance, no damping, no gravity, dt 1e-3 s, skin 0.2 m,
// periodic in every direction; velocities and histories zero at the start.
#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <array>
#include <cstdlib>
#include <sys/resource.h>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "bench_common.hpp"

namespace fs = std::filesystem;
using namespace flexdem;
using namespace flexdem::bench;

namespace {

struct Options {
  std::string command;
  int dim = 3;
  fs::path dir = "peers";
  std::size_t count = 0;         // 0: 27,600 (3D) / 13,180 (2D)
  double porosity = 0.0;         // 0: 0.394 (3D) / 0.18 (2D)
  double prep_friction = 0.2;    // friction while the radii grow (sets the coordination number)
  std::uint64_t seed = 2025;
  std::uint64_t steps = 10000, warmup = 100;
  int threads = 1;
  std::array<int, 3> tiles{1, 1, 1};
};

/// AnonHugePages / Rss of this process (/proc/self/smaps_rollup), 0 where not known.
double huge_page_share() {
  std::ifstream in("/proc/self/smaps_rollup");
  double rss = 0.0, huge = 0.0;
  for (std::string line; std::getline(in, line);) {  // "Rss:   1234 kB" (the first line: the range)
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = line.substr(0, colon);
    const double kb = std::atof(line.c_str() + colon + 1);
    if (key == "Rss") rss = kb;
    if (key == "AnonHugePages") huge = kb;
  }
  return rss > 0.0 ? huge / rss : 0.0;
}

double cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

template <int Dim>
fs::path file(const Options& o, std::string_view ext) {
  return o.dir / fmt::format("packing{}d.{}", Dim, ext);
}

template <int Dim>
SimulationSettings<Dim> peer_settings(double side, int threads) {
  SimulationSettings<Dim> s;
  s.contact.particle = law_params("linear");  // kn 1.2e8, ks 1e8, mu 0.2, no rolling, no damping
  s.contact.wall = {s.contact.particle};
  s.contact.skin = 0.2;
  s.motion.local_damping = 0.0;
  s.dt = 1e-3;
  s.threads = threads;
  for (int d = 0; d < Dim; ++d) {
    s.periodic.periodic[d] = true;
    s.periodic.hi[d] = side;
  }
  return s;
}

/// Random insertion at a fraction of the final radii in the periodic box, then an isotropic
/// compression by geometric radius growth (local damping 0.7, friction prep_friction), then
/// relaxation: the packing at the target porosity.
template <int Dim>
int build(const Options& o) {
  const std::size_t n = o.count ? o.count : (Dim == 3 ? 27600 : 13180);
  const double porosity = o.porosity > 0.0 ? o.porosity : (Dim == 3 ? 0.394 : 0.18);
  const double solid = static_cast<double>(n) * mean_particle_volume<Dim>(kRmin, kRatio);
  const double side = std::pow(solid / (1.0 - porosity), 1.0 / Dim);
  const double fraction = Dim == 3 ? 0.7 : 0.75;
  Region<Dim> box;
  for (int d = 0; d < Dim; ++d) box.hi[d] = side;
  const auto cloud = generate_cloud(box, GenerateSpec{.count = n, .rmin = fraction * kRmin, .ratio = kRatio, .seed = o.seed});
  SimulationSettings<Dim> s = peer_settings<Dim>(side, 1);
  s.contact.particle.friction = o.prep_friction;
  s.motion.local_damping = 0.7;
  Simulation<Dim> sim(s);
  for (std::size_t i = 0; i < cloud.size(); ++i) sim.particles().add(i, cloud[i].centre, cloud[i].radius, kDensity);
  sim.initialize();
  grow_radii(sim, 1.0 / fraction, 4000, 4000);
  const auto& p = sim.particles();
  double volume = 1.0, solid_now = 0.0;
  for (int d = 0; d < Dim; ++d) volume *= side;
  for (std::size_t i = 0; i < p.size(); ++i) solid_now += ParticleStore<Dim>::particle_volume(p.radius[i]);
  const auto w = sim.contacts().particle_virial(p);
  double trace = 0.0;
  for (int d = 0; d < Dim; ++d) trace += w[static_cast<std::size_t>(d * Dim + d)];
  fmt::print("{}D packing: {} particles, side {:.6g} m, porosity {:.4f}, coordination {:.3f}, mean stress {:.4g} Pa, "
             "unbalanced force ratio {:.3g}\n",
             Dim, n, side, 1.0 - solid_now / volume,
             2.0 * static_cast<double>(sim.contacts().stats().particle_contacts) / static_cast<double>(n),
             trace / (Dim * volume), sim.unbalanced_force_ratio());
  // Rows by identity, centres wrapped into [0, side) (LAMMPS's read_data drops atoms outside).
  std::vector<std::size_t> slot_of(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) slot_of[p.id[i]] = i;
  ParticleStore<Dim> by_id;
  for (std::size_t k = 0; k < p.size(); ++k) {
    Vec<Dim> x = p.position[slot_of[k]];
    for (int d = 0; d < Dim; ++d) {
      x[d] -= side * std::floor(x[d] / side);
      if (x[d] >= side) x[d] = 0.0;
    }
    by_id.add(k, x, p.radius[slot_of[k]], kDensity);
  }
  fs::create_directories(o.dir);
  write_packing(file<Dim>(o, "csv"), by_id);
  Vec<Dim> lo, hi;
  for (int d = 0; d < Dim; ++d) hi[d] = side;
  write_lammps_data(file<Dim>(o, "data"), by_id, lo, hi, kDensity);
  std::ofstream(file<Dim>(o, "box")) << fmt::format("{:.17g}\n", side);
  return 0;
}

template <int Dim>
int run(const Options& o) {
  double side = 0.0;
  std::ifstream(file<Dim>(o, "box")) >> side;
  if (!(side > 0.0)) {
    fmt::print(stderr, "no packing in {} (run `peer_bench build` first)\n", o.dir.string());
    return 2;
  }
  const auto tile = read_packing<Dim>(file<Dim>(o, "csv"));
  // The packing repeated tiles[d] times along d (periodic: the copies fit seamlessly).
  std::vector<PackingRow<Dim>> rows;
  std::array<int, 3> t = o.tiles;
  if constexpr (Dim == 2) t[2] = 1;
  rows.reserve(tile.size() * static_cast<std::size_t>(t[0] * t[1] * t[2]));
  for (int a = 0; a < t[0]; ++a)
    for (int b = 0; b < t[1]; ++b)
      for (int c = 0; c < t[2]; ++c)
        for (const auto& r : tile) {
          PackingRow<Dim> q = r;
          const int k[3] = {a, b, c};
          for (int d = 0; d < Dim; ++d) q.x[d] += k[d] * side;
          rows.push_back(q);
        }
  SimulationSettings<Dim> settings = peer_settings<Dim>(side, o.threads);
  for (int d = 0; d < Dim; ++d) settings.periodic.hi[d] = t[static_cast<std::size_t>(d)] * side;
  Simulation<Dim> sim(settings);
  for (std::size_t i = 0; i < rows.size(); ++i) sim.particles().add(i, rows[i].x, rows[i].r, kDensity);
  sim.initialize();
  sim.run(o.warmup);
  const std::uint64_t rebuilds0 = sim.contacts().stats().rebuilds;
  const std::size_t shared0 = sim.contacts().stats().shared_chunks;
  const double pairs0 = sim.contacts().stats().pair_seconds;
  const double rebuild0 = sim.contacts().stats().rebuild_seconds;
  const Profile profile0 = sim.profile();
  const double c0 = cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  sim.run(o.steps);
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = cpu_seconds() - c0;
  const std::uint64_t rebuilds = sim.contacts().stats().rebuilds - rebuilds0;
  const double shared_per_step =
      static_cast<double>(sim.contacts().stats().shared_chunks - shared0) / static_cast<double>(o.steps);
  const double pair_sec = sim.contacts().stats().pair_seconds - pairs0;
  const double rebuild_sec = sim.contacts().stats().rebuild_seconds - rebuild0;
  std::string stages;
  for (std::size_t k = 0; k < kStageNames.size(); ++k) {
    const auto st = static_cast<Stage>(k);
    stages += fmt::format(" {}_seconds={:.4g}", kStageNames[k], sim.profile().seconds(st) - profile0.seconds(st));
  }
  // The forces at the final positions (LAMMPS's thermo output at the last step).
  const StepContext ctx{.dt = sim.dt(), .index = sim.step_index(), .time = sim.time()};
  sim.contacts().refresh(sim.particles(), sim.walls());
  sim.contacts().compute_fresh_forces(sim.particles(), sim.walls(), ctx);
  const auto w = sim.contacts().particle_virial(sim.particles());
  double trace = 0.0, volume = 1.0;
  for (int d = 0; d < Dim; ++d) {
    trace += w[static_cast<std::size_t>(d * Dim + d)];
    volume *= settings.periodic.hi[d];
  }
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double huge_share = huge_page_share();
  const double peak_bytes = 1024.0 * static_cast<double>(usage.ru_maxrss);
  const double n = static_cast<double>(rows.size());
  fmt::print("rate={:.6g} seconds={:.6g} cpu_share={:.4f} mean_stress={:.9g} coordination={:.4f} rebuilds={} "
             "particles={} steps={} ns_per_particle_step={:.4g} peak_bytes_per_particle={:.1f} "
             "pair_seconds_thread0={:.4g} rebuild_seconds={:.4g} shared_chunks_per_step={:.2f} huge_page_share={:.3f}{}\n",
             n * static_cast<double>(o.steps) / sec, sec, cpu / (sec * o.threads), trace / (Dim * volume),
             2.0 * static_cast<double>(sim.contacts().stats().particle_contacts) / n, rebuilds, rows.size(), o.steps,
             1e9 * sec / (n * static_cast<double>(o.steps)), peak_bytes / n, pair_sec, rebuild_sec, shared_per_step, huge_share,
             stages);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (argc < 2) {
    fmt::print(stderr, "usage: peer_bench build|run --dim 2|3 --dir DIR [options] (see the source's header)\n");
    return 2;
  }
  o.command = argv[1];
  for (int a = 2; a < argc; ++a) {
    const std::string_view k = argv[a];
    if (a + 1 >= argc) {
      fmt::print(stderr, "{} needs a value\n", k);
      return 2;
    }
    const std::string v = argv[++a];
    if (k == "--dim") o.dim = std::atoi(v.c_str());
    else if (k == "--dir" || k == "--out") o.dir = v;
    else if (k == "--count") o.count = std::strtoull(v.c_str(), nullptr, 10);
    else if (k == "--porosity") o.porosity = std::atof(v.c_str());
    else if (k == "--prep-friction") o.prep_friction = std::atof(v.c_str());
    else if (k == "--seed") o.seed = std::strtoull(v.c_str(), nullptr, 10);
    else if (k == "--steps") o.steps = std::strtoull(v.c_str(), nullptr, 10);
    else if (k == "--warmup") o.warmup = std::strtoull(v.c_str(), nullptr, 10);
    else if (k == "--threads") o.threads = std::atoi(v.c_str());
    else if (k == "--tiles") {
      std::size_t b = 0;
      for (int d = 0; d < 3; ++d) {
        o.tiles[static_cast<std::size_t>(d)] = std::max(1, std::atoi(v.c_str() + b));
        b = v.find(',', b);
        if (b == std::string::npos) break;
        ++b;
      }
    }
    else {
      fmt::print(stderr, "unknown option {}\n", k);
      return 2;
    }
  }
  if (o.dim != 2 && o.dim != 3) return 2;
  if (o.command == "build") return o.dim == 3 ? build<3>(o) : build<2>(o);
  if (o.command == "run" || o.command == "scale") return o.dim == 3 ? run<3>(o) : run<2>(o);
  fmt::print(stderr, "unknown command {}\n", o.command);
  return 2;
}
