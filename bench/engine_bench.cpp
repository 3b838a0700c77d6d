// Whole-engine throughput on dense random packings (particle-steps per second).
//
//   engine_bench [--dim 2|3|all] [--steps N] [--warmup N] [--threads 1,2] [--repeat R]
//                [--cache DIR] [--laws linear,rrlinear] [--dump DIR] [--no-sort] [--interleave K]
//   engine_bench --compare DIR_A DIR_B   (dumps of two builds: bit-identical? largest difference)
//
// The packings are built once (random sequential addition at 70% of the final radii in a
// box with six / four plane walls, geometric radius growth to the final radii with local
// damping, then relaxation) and cached as packing CSVs (17 digits: read back bit-identical),
// so that every build, before and after a change, times the same specimen.
//
//   3D: 27,600 spheres, radii uniform in [2/3, 4/3] m, porosity 0.362 (the paper's triaxial specimen)
//   2D: 13,180 disks,   radii uniform in [2/3, 4/3] m, porosity 0.159 (the paper's biaxial specimen)
//   density 2650, kn 1.2e8, ks 1e8, mu 0.2, dt 1e-3, skin 0.2 m; walls with the same law.
//   linear:   LawKind::Linear, no damping (the LAMMPS reference case)
//   rrlinear: rolling resistance mu_r 0.31, local damping 0.7 (the lab's default)
//
// Each case runs a warm-up (not timed), then N timed steps; the best of R repeats is kept.
// p-steps/s is by the wall clock; cpu-rate by the CPU time of the process (all threads): on
// a shared machine the single-thread cpu-rate is the steadier measure.
// The ratios (2 threads / 1 thread, rrlinear / linear) come from the same run.
//
// --interleave K: every case (law x threads) is built and warmed up side by side, then the
// cases take turns, K rounds of N/K timed steps each (case A, B, C, A, B, C, ...). The rate is
// that of each case's fastest round, its median round and all its rounds together; the
// ratios are between cases of the same rounds (rounds long enough to hold a few rebuilds). On a machine whose speed drifts by tens of percent within minutes this is
// the measure to quote: the cases see the same drift, a few seconds apart.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#if defined(_OPENMP)
#include <omp.h>
#endif

#include "bench_common.hpp"

namespace fs = std::filesystem;
using namespace flexdem;
using namespace flexdem::bench;

namespace {

struct Options {
  std::vector<int> dims{3, 2};
  std::uint64_t steps3 = 400, steps2 = 1000;
  std::uint64_t warmup = 100;
  std::vector<int> threads{1, 2};
  std::vector<std::string> laws{"linear", "rrlinear"};
  int repeat = 2;
  fs::path cache = "bench_packings";
  bool sort = true;  // spatial sorting (engines that have it)
  fs::path dump;  // non-empty: final positions and velocities by id, one file per case
  int interleave = 0;  // > 0: the cases take turns, this many rounds
};

double cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

struct Result {
  double rate = 0.0;             // particle-steps / s (best repeat, wall clock)
  double cpu_rate = 0.0;         // particle-steps per CPU second of the process (best repeat)
  double seconds = 0.0;
  std::uint64_t rebuilds = 0;    // during the timed steps
  double rebuild_share = -1.0;   // of the timed wall time spent rebuilding (engines that measure it)
  double contacts_per_particle = 0.0;
  double candidates_per_particle = 0.0;
  double sliding = 0.0;          // fraction of the contacts at the Coulomb limit (last step)
  std::array<double, static_cast<std::size_t>(Stage::Count)> share{};  // of the timed steps
  double check = 0.0;            // sum |x| of the final state (same physics => same to roundoff)
};

template <int Dim>
Result run_case(const Options& opt, const std::vector<PackingRow<Dim>>& rows, std::string_view law, int threads) {
  const std::uint64_t steps = Dim == 3 ? opt.steps3 : opt.steps2;
  Result best;
  for (int rep = 0; rep < opt.repeat; ++rep) {
    Simulation<Dim> sim(case_settings<Dim>(law, threads, opt.sort));
    load(sim, rows);
    sim.run(opt.warmup);
    const Profile before = sim.profile();
    const std::uint64_t rebuilds0 = sim.contacts().stats().rebuilds;
    double rebuild_s0 = 0.0;
    if constexpr (requires { sim.contacts().stats().rebuild_seconds; }) rebuild_s0 = sim.contacts().stats().rebuild_seconds;
    const double c0 = cpu_seconds();
    const auto t0 = std::chrono::steady_clock::now();
    sim.run(steps);
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double csec = cpu_seconds() - c0;
    const double rate = static_cast<double>(rows.size()) * static_cast<double>(steps) / sec;
    best.cpu_rate = std::max(best.cpu_rate, static_cast<double>(rows.size()) * static_cast<double>(steps) / csec);
    if (rate > best.rate) {
      best.rate = rate;
      best.seconds = sec;
      best.rebuilds = sim.contacts().stats().rebuilds - rebuilds0;
      if constexpr (requires { sim.contacts().stats().rebuild_seconds; })
        best.rebuild_share = (sim.contacts().stats().rebuild_seconds - rebuild_s0) / sec;
      const double n = static_cast<double>(rows.size());
      best.contacts_per_particle = 2.0 * static_cast<double>(sim.contacts().stats().particle_contacts) / n;
      best.candidates_per_particle = 2.0 * static_cast<double>(sim.contacts().candidate_pairs()) / n;
      const auto& st = sim.contacts().stats();
      best.sliding = static_cast<double>(st.sliding) / static_cast<double>(std::max<std::size_t>(1, st.particle_contacts + st.wall_contacts));
      const Profile& after = sim.profile();
      for (std::size_t k = 0; k < best.share.size(); ++k) {
        const auto st = static_cast<Stage>(k);
        best.share[k] = (after.seconds(st) - before.seconds(st)) / sec;
      }
      double c = 0.0;
      for (std::size_t i = 0; i < sim.particles().size(); ++i) c += norm(sim.particles().position[i]);
      best.check = c;
    }
    if (rep == 0 && !opt.dump.empty()) {
      // By identity, so that slot order (spatial sorting) does not matter.
      const auto& p = sim.particles();
      std::vector<double> out(2 * Dim * p.size());
      for (std::size_t i = 0; i < p.size(); ++i)
        for (int d = 0; d < Dim; ++d) {
          out[2 * Dim * p.id[i] + d] = p.position[i][d];
          out[2 * Dim * p.id[i] + Dim + d] = p.velocity[i][d];
        }
      fs::create_directories(opt.dump);
      std::ofstream f(opt.dump / fmt::format("{}d_{}_{}t.bin", Dim, law, threads), std::ios::binary);
      f.write(reinterpret_cast<const char*>(out.data()), static_cast<std::streamsize>(out.size() * sizeof(double)));
    }
  }
  return best;
}

/// All cases side by side, taking turns in `opt.interleave` rounds (see the header).
template <int Dim>
void run_interleaved(const Options& opt, const std::vector<PackingRow<Dim>>& rows) {
  const std::uint64_t steps = Dim == 3 ? opt.steps3 : opt.steps2;
  const std::uint64_t chunk = std::max<std::uint64_t>(1, steps / static_cast<std::uint64_t>(opt.interleave));
  struct Case {
    std::string law;
    int threads;
    std::unique_ptr<Simulation<Dim>> sim;
    std::vector<double> seconds;  // per round
  };
  std::vector<Case> cases;
  for (const auto& law : opt.laws)
    for (int t : opt.threads) {
      Case c{law, t, std::make_unique<Simulation<Dim>>(case_settings<Dim>(law, t, opt.sort)), {}};
      load(*c.sim, rows);
      c.sim->run(opt.warmup);
      cases.push_back(std::move(c));
    }
  for (int round = 0; round < opt.interleave; ++round)
    for (auto& c : cases) {
      const auto t0 = std::chrono::steady_clock::now();
      c.sim->run(chunk);
      c.seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
  const double n = static_cast<double>(rows.size()) * static_cast<double>(chunk);
  auto best = [&](const Case& c) { return n / *std::min_element(c.seconds.begin(), c.seconds.end()); };
  auto median = [&](const Case& c) {
    std::vector<double> s = c.seconds;
    std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(s.size() / 2), s.end());
    return n / s[s.size() / 2];
  };
  fmt::print("\n{}D: {} particles, {} warm-up steps, then {} rounds of {} steps per case, interleaved\n", Dim,
             rows.size(), opt.warmup, opt.interleave, chunk);
  auto mean = [&](const Case& c) {
    double t = 0.0;
    for (double s : c.seconds) t += s;
    return n * static_cast<double>(c.seconds.size()) / t;
  };
  fmt::print("{:<9} {:>3} {:>12} {:>8} {:>12} {:>8} {:>12} {:>8}\n", "law", "thr", "best round", "x first",
             "median round", "x first", "all rounds", "x first");
  for (const auto& c : cases)
    fmt::print("{:<9} {:>3} {:>12.4g} {:>8.3f} {:>12.4g} {:>8.3f} {:>12.4g} {:>8.3f}\n", c.law, c.threads, best(c),
               best(c) / best(cases[0]), median(c), median(c) / median(cases[0]), mean(c), mean(c) / mean(cases[0]));
  std::fflush(stdout);
}

/// Compares the dumps of two runs: bitwise, and the largest position / velocity difference.
int compare(const fs::path& a, const fs::path& b) {
  auto load = [](const fs::path& f) {
    std::ifstream in(f, std::ios::binary);
    std::vector<double> v(fs::file_size(f) / sizeof(double));
    in.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(v.size() * sizeof(double)));
    return v;
  };
  std::vector<fs::path> names;
  for (const auto& e : fs::directory_iterator(a)) names.push_back(e.path().filename());
  std::sort(names.begin(), names.end());
  for (const auto& name : names) {
    if (!fs::exists(b / name)) continue;
    const auto x = load(a / name), y = load(b / name);
    if (x.size() != y.size()) {
      fmt::print("{:<24} sizes differ\n", name.string());
      continue;
    }
    const int dim = name.string()[0] - '0';
    double dx = 0.0, dv = 0.0, vmax = 0.0;
    for (std::size_t k = 0; k < x.size(); ++k) {
      const bool vel = (k % (2 * dim)) >= static_cast<std::size_t>(dim);
      (vel ? dv : dx) = std::max(vel ? dv : dx, std::abs(x[k] - y[k]));
      if (vel) vmax = std::max(vmax, std::abs(x[k]));
    }
    const bool same = std::equal(x.begin(), x.end(), y.begin(),
                                 [](double p, double q) { return std::memcmp(&p, &q, sizeof p) == 0; });
    fmt::print("{:<24} {:<13} max |dx| {:.3e} m   max |dv| {:.3e} m/s (max |v| {:.3e})\n", name.string(),
               same ? "bit-identical" : "differs", dx, dv, vmax);
  }
  return 0;
}

template <int Dim>
void run_dim(const Options& opt) {
  const auto rows = packing<Dim>(opt.cache);
  if (opt.interleave > 0) return run_interleaved<Dim>(opt, rows);
  const std::uint64_t steps = Dim == 3 ? opt.steps3 : opt.steps2;
  fmt::print("\n{}D: {} particles, {} warm-up + {} timed steps, best of {}\n", Dim, rows.size(), opt.warmup, steps,
             opt.repeat);
  fmt::print("{:<9} {:>3} {:>12} {:>7} {:>8} {:>11} {:>6} {:>6} {:>6}   {:>6} {:>6} {:>6} {:>6}  {}\n", "law", "thr",
             "p-steps/s", "x 1thr", "x linear", "cpu-rate", "c/p", "cand/p", "slide", "detect", "forces", "integ",
             "walls", "rebuilds (share)");
  std::vector<std::vector<Result>> res(opt.laws.size());
  for (std::size_t l = 0; l < opt.laws.size(); ++l)
    for (std::size_t t = 0; t < opt.threads.size(); ++t) {
      res[l].push_back(run_case<Dim>(opt, rows, opt.laws[l], opt.threads[t]));
      const Result& r = res[l].back();
      const double vs1 = r.rate / res[l][0].rate;
      const double vslin = r.rate / res[0][t].rate;
      fmt::print("{:<9} {:>3} {:>12.4g} {:>7.2f} {:>8.2f} {:>11.4g} {:>6.2f} {:>6.2f} {:>6.2f}   {:>5.1f}% {:>5.1f}% "
                 "{:>5.1f}% {:>5.1f}%  {} ({})   (check {:.15g})\n",
                 opt.laws[l], opt.threads[t], r.rate, vs1, vslin, r.cpu_rate, r.contacts_per_particle,
                 r.candidates_per_particle, r.sliding,
                 100 * r.share[0], 100 * r.share[1], 100 * r.share[3], 100 * r.share[4], r.rebuilds,
                 r.rebuild_share < 0 ? std::string("-") : fmt::format("{:.1f}%", 100 * r.rebuild_share), r.check);
      std::fflush(stdout);
    }
}

std::vector<std::string> split(std::string_view s) {
  std::vector<std::string> out;
  std::size_t b = 0;
  while (b <= s.size()) {
    const std::size_t e = std::min(s.find(',', b), s.size());
    if (e > b) out.emplace_back(s.substr(b, e - b));
    b = e + 1;
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  for (int a = 1; a < argc; ++a) {
    const std::string_view k = argv[a];
    auto value = [&]() -> std::string_view {
      if (a + 1 >= argc) {
        fmt::print(stderr, "{} needs a value\n", k);
        std::exit(2);
      }
      return argv[++a];
    };
    if (k == "--dim") {
      const auto v = value();
      opt.dims = v == "all" ? std::vector<int>{3, 2} : std::vector<int>{std::atoi(std::string(v).c_str())};
    } else if (k == "--steps") {
      opt.steps3 = opt.steps2 = std::strtoull(std::string(value()).c_str(), nullptr, 10);
    } else if (k == "--warmup") {
      opt.warmup = std::strtoull(std::string(value()).c_str(), nullptr, 10);
    } else if (k == "--threads") {
      opt.threads.clear();
      for (const auto& t : split(value())) opt.threads.push_back(std::atoi(t.c_str()));
    } else if (k == "--laws") {
      opt.laws = split(value());
    } else if (k == "--repeat") {
      opt.repeat = std::max(1, std::atoi(std::string(value()).c_str()));
    } else if (k == "--cache") {
      opt.cache = value();
    } else if (k == "--interleave") {
      opt.interleave = std::max(1, std::atoi(std::string(value()).c_str()));
    } else if (k == "--no-sort") {
      opt.sort = false;
    } else if (k == "--dump") {
      opt.dump = value();
    } else if (k == "--compare") {
      const fs::path a(value());
      return compare(a, fs::path(value()));
    } else {
      fmt::print(stderr,
                 "usage: engine_bench [--dim 2|3|all] [--steps N] [--warmup N] [--threads 1,2] [--laws linear,rrlinear]"
                 " [--repeat R] [--cache DIR] [--dump DIR] [--no-sort] [--interleave K]\n"
                 "       engine_bench --compare DIR_A DIR_B\n");
      return k == "--help" || k == "-h" ? 0 : 2;
    }
  }
  for (const auto& l : opt.laws)
    if (l != "linear" && l != "rrlinear") {
      fmt::print(stderr, "unknown law '{}'\n", l);
      return 2;
    }
#if defined(_OPENMP)
  fmt::print("OpenMP: {} threads available\n", omp_get_max_threads());
#else
  fmt::print("OpenMP: off\n");
#endif
  for (int d : opt.dims) {
    if (d == 3) run_dim<3>(opt);
    else if (d == 2) run_dim<2>(opt);
  }
  return 0;
}
