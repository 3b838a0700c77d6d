// Micro-benchmarks (Google Benchmark) of the parts of a step, 1 and 2 threads:
//
//   NeighbourBuild  the broad phase on the dense packing: cell grid, pair list, wall lists and the
//                   history transfer (update() after request_rebuild(); refresh() adds the sort)
//   ParticlePass    compute_forces() on the dense packing without walls (items: particles)
//   Integrate       advance_particles() on the dense packing (items: particles)
//   WallPass*       compute_forces() for a layer of separated particles each touching a plane,
//                   a segment chain (2D) or a triangle mesh (3D) (items: particles)
//   BoundaryUpdate  one step of a flexible boundary at N_l = 20 (the paper presets' geometry): the
//                   triangles' planes (3D: Walls::face_planes(), which a run's contact pass finds
//                   first), the servo of every piece from its loads, node velocities (WSA with the
//                   presets' stabilisation), walls.advance(), the
//                   vertex reset / protruding-node check (2D chain, WRA and WSA at N_p = 30);
//                   loads fixed at 0.1% above sigma3 on every piece (items: steps)
//
//   micro_bench [--cache=DIR] [google benchmark flags, e.g. --benchmark_filter=Wall --benchmark_repetitions=5]
//
// Names: Part/2D|3D/variant/threads:N (NeighbourBuild/refresh sorts first, as the engine does).
//
// The dense packings are those of engine_bench (bench_common.hpp), cached in DIR
// (default bench_packings; built on first use, about a minute).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "bench_common.hpp"
#include "boundary/flexible_chain.hpp"
#include "boundary/flexible_mesh.hpp"

using namespace flexdem;
using namespace flexdem::bench;

namespace {

fs::path g_cache = "bench_packings";

/// The dense packing after a short warm-up (contacts with history), walls optional; then at
/// rest, so that repeated passes see the same contacts (moving bodies would load every
/// shear spring to the Coulomb limit over the repetitions).
template <int Dim>
std::unique_ptr<Simulation<Dim>> dense(std::string_view law, int threads, bool walls) {
  static const auto rows = packing<Dim>(g_cache);
  auto sim = std::make_unique<Simulation<Dim>>(case_settings<Dim>(law, threads, true));
  for (std::size_t i = 0; i < rows.size(); ++i) sim->particles().add(i, rows[i].x, rows[i].r, kDensity);
  if (walls) add_box_walls(sim->walls(), box_for<Dim>(rows.size()));
  sim->initialize();
  sim->run(20);
  auto& p = sim->particles();
  std::fill(p.velocity.begin(), p.velocity.end(), Vec<Dim>{});
  std::fill(p.omega.begin(), p.omega.end(), Rot<Dim>{});
  return sim;
}

template <int Dim>
void NeighbourBuild(benchmark::State& state) {
  auto sim = dense<Dim>("linear", static_cast<int>(state.range(0)), true);
  auto& c = sim->contacts();
  const bool sort = state.range(1) != 0;
  for (auto _ : state) {
    c.request_rebuild();
    if (sort) c.refresh(sim->particles(), sim->walls());
    else c.update(sim->particles(), sim->walls());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(sim->particles().size()));
  state.counters["pairs/particle"] =
      static_cast<double>(c.candidate_pairs()) / static_cast<double>(sim->particles().size());
}

template <int Dim>
void forces(benchmark::State& state, Simulation<Dim>& sim) {
  auto& p = sim.particles();
  const StepContext ctx{.dt = sim.dt()};
  for (auto _ : state) {
    p.clear_forces();
    sim.contacts().compute_forces(p, sim.walls(), ctx);
    benchmark::DoNotOptimize(p.force.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(p.size()));
  const auto& st = sim.contacts().stats();
  state.counters["contacts"] = static_cast<double>(st.particle_contacts + st.wall_contacts);
  state.counters["sliding"] = static_cast<double>(st.sliding);
}

template <int Dim, bool Rolling>
void ParticlePass(benchmark::State& state) {
  auto sim = dense<Dim>(Rolling ? "rrlinear" : "linear", static_cast<int>(state.range(0)), false);
  forces(state, *sim);
}

/// advance_particles on the dense packing (forces of one pass; the positions drift a little).
template <int Dim>
void Integrate(benchmark::State& state) {
  auto sim = dense<Dim>("rrlinear", static_cast<int>(state.range(0)), true);
  auto& p = sim->particles();
  sim->contacts().compute_forces(p, sim->walls(), StepContext{.dt = sim->dt()});
  IntegratorSettings<Dim> motion = sim->settings().motion;
  for (auto _ : state) {
    advance_particles(p, motion, sim->dt(), static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(p.position.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(p.size()));
}

/// The per-step check of the Verlet skin (largest displacement and growth since the build).
template <int Dim>
void SkinCheck(benchmark::State& state) {
  auto sim = dense<Dim>("linear", static_cast<int>(state.range(0)), true);
  for (auto _ : state) benchmark::DoNotOptimize(sim->contacts().needs_rebuild(sim->particles(), sim->walls()));
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(sim->particles().size()));
}

/// `count` particles (r = 1) on a square / line lattice of spacing 2.5 r, each overlapping
/// the surface z = 0 (2D: y = 0) by 1% of its radius and touching no other particle.
template <int Dim>
std::unique_ptr<Simulation<Dim>> layer(int threads, std::size_t side) {
  SimulationSettings<Dim> s = case_settings<Dim>("linear", threads, true);
  auto sim = std::make_unique<Simulation<Dim>>(s);
  const double r = 1.0, a = 2.5 * r;
  std::size_t id = 0;
  for (std::size_t u = 0; u < side; ++u)
    for (std::size_t v = 0; v < (Dim == 3 ? side : 1); ++v) {
      Vec<Dim> x;
      x[0] = (static_cast<double>(u) + 0.5) * a;
      if constexpr (Dim == 3) x[1] = (static_cast<double>(v) + 0.5) * a;
      x[Dim - 1] = 0.99 * r;
      sim->particles().add(id++, x, r, kDensity);
    }
  return sim;
}

template <int Dim>
void WallPassPlane(benchmark::State& state) {
  auto sim = layer<Dim>(static_cast<int>(state.range(0)), Dim == 3 ? 100 : 10000);
  Plane<Dim> floor;
  floor.normal[Dim - 1] = 1.0;
  sim->walls().add_plane(floor);
  sim->initialize();
  sim->run(2);
  forces(state, *sim);
}

/// 2D: segments of length 2a; 3D: a grid of squares of side 2a, two triangles each.
template <int Dim>
void WallPassMesh(benchmark::State& state) {
  const std::size_t side = Dim == 3 ? 100 : 10000;
  auto sim = layer<Dim>(static_cast<int>(state.range(0)), side);
  auto& w = sim->walls();
  const double step = 2.0 * 2.5;
  const std::size_t cells = side / 2 + 1;
  if constexpr (Dim == 2) {
    NodeId prev = w.add_node(Vec2{{0.0, 0.0}});
    for (std::size_t k = 1; k <= cells; ++k) {
      const NodeId next = w.add_node(Vec2{{static_cast<double>(k) * step, 0.0}});
      w.add_piece({next, prev});  // normal (left of the direction) up
      prev = next;
    }
  } else {
    std::vector<NodeId> nodes;
    for (std::size_t u = 0; u <= cells; ++u)
      for (std::size_t v = 0; v <= cells; ++v)
        nodes.push_back(w.add_node(Vec3{{static_cast<double>(u) * step, static_cast<double>(v) * step, 0.0}}));
    auto at = [&](std::size_t u, std::size_t v) { return nodes[u * (cells + 1) + v]; };
    for (std::size_t u = 0; u < cells; ++u)
      for (std::size_t v = 0; v < cells; ++v) {
        w.add_piece({at(u, v), at(u + 1, v), at(u + 1, v + 1)});
        w.add_piece({at(u, v), at(u + 1, v + 1), at(u, v + 1)});
      }
  }
  sim->initialize();
  sim->run(2);
  forces(state, *sim);
}

/// The paper presets' geometry: 2D 50 mm x 100 mm (disks d50 0.63 mm), 3D 50 m x 100 m
/// (spheres d50 2 m, the x1000 scale); platens at the bottom and the top, the boundary at the
/// sides; particle-wall kn 1.2e7, sigma3 200 kPa, alpha_r 0.8.
template <int Dim>
void BoundaryUpdate(benchmark::State& state) {
  const bool wsa = state.range(0) != 0;
  const double width = Dim == 2 ? 0.05 : 50.0, height = 2.0 * width;
  Walls<Dim> w;
  Plane<Dim> bottom, top;
  bottom.normal[Dim - 1] = 1.0;
  top.normal[Dim - 1] = -1.0;
  top.point[Dim - 1] = height;
  const PlatenIds<Dim> platens{.bottom = w.add_plane(bottom), .top = w.add_plane(top)};
  const ServoSettings servo{.target_pa = 2e5, .relaxation = 0.8, .d50 = Dim == 2 ? 6.3e-4 : 2.0, .kn_wall = 1.2e7};
  std::unique_ptr<LateralBoundary<Dim>> b;
  if constexpr (Dim == 2)
    b = std::make_unique<FlexibleChain>(
        FlexibleChain::build(w, FlexibleChainSpec{.segments = 20, .x_left = -0.5 * width, .x_right = 0.5 * width},
                             platens, servo));
  else
    b = std::make_unique<FlexibleMesh>(FlexibleMesh::build(
        w, FlexibleMeshSpec{.layers = 20, .nodes_per_ring = 30, .radius_m = 0.5 * width,
                            .servo = wsa ? MeshServo::Triangle : MeshServo::Ring,
                            // WSA as the presets run it (test.wsa_stabilised, d50 2 m)
                            .project_normal = wsa, .overlap_guard = wsa ? 1.0 : 0.0, .stiffness_weights = wsa,
                            .node_offset = wsa ? 2.0 : 0.0, .radial_nodes = wsa, .vertex_slope = wsa ? 1.0 : 0.0,
                            .promote_gap = wsa ? 1.0 : 0.0},
        platens, servo));
  // Loads: 0.1% above sigma3 on every lateral piece, three contacts each.
  auto set_loads = [&] {
    for (PieceId p = 0; p < w.piece_count(); ++p) {
      const Piece<Dim>& pc = w.piece(p);
      if (pc.kind == PieceKind::Plane || !pc.active) continue;
      double area = 0.0;
      const Vec<Dim> a = w.node_position(pc.nodes[0]), c = w.node_position(pc.nodes[1]);
      if constexpr (Dim == 2) area = norm(c - a);
      else area = 0.5 * norm(cross(c - a, w.node_position(pc.nodes[2]) - a));
      PieceLoad<Dim>& L = w.load(p);
      L.normal_force = 1.001 * 2e5 * area;
      L.kn_sum = 3 * 1.2e7;
      L.contacts = 3;
    }
  };
  const double dt = Dim == 2 ? 4.8e-7 : 1e-3;
  std::uint64_t k = 0;
  for (auto _ : state) {
    set_loads();
    const StepContext ctx{.dt = dt, .index = k++};
    b->control(w, ctx);
    w.advance(dt);
    b->after_move(w, ctx);
    benchmark::DoNotOptimize(w.node_positions().data());
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["pieces"] = static_cast<double>(w.piece_count() - 2);
}

}  // namespace

/// Names without commas (CSV output): Part/2D|3D/variant/threads:N.
void register_all() {
  auto reg = [](const std::string& name, auto fn, std::vector<std::int64_t> args, benchmark::TimeUnit unit) {
    benchmark::RegisterBenchmark(name.c_str(), fn)->Args(args)->ArgNames({"threads"})->UseRealTime()->Unit(unit);
  };
  for (std::int64_t t : {1, 2}) {
    using benchmark::kMicrosecond;
    using benchmark::kMillisecond;
    for (std::int64_t sort : {0, 1}) {
      const std::string v = sort ? "/refresh" : "/update";
      benchmark::RegisterBenchmark(("NeighbourBuild/3D" + v).c_str(), NeighbourBuild<3>)
          ->Args({t, sort})->ArgNames({"threads", "sort"})->UseRealTime()->Unit(kMillisecond);
      benchmark::RegisterBenchmark(("NeighbourBuild/2D" + v).c_str(), NeighbourBuild<2>)
          ->Args({t, sort})->ArgNames({"threads", "sort"})->UseRealTime()->Unit(kMillisecond);
    }
    reg("ParticlePass/3D/linear", ParticlePass<3, false>, {t}, kMillisecond);
    reg("ParticlePass/3D/rrlinear", ParticlePass<3, true>, {t}, kMillisecond);
    reg("ParticlePass/2D/linear", ParticlePass<2, false>, {t}, kMillisecond);
    reg("ParticlePass/2D/rrlinear", ParticlePass<2, true>, {t}, kMillisecond);
    reg("Integrate/3D", Integrate<3>, {t}, kMicrosecond);
    reg("Integrate/2D", Integrate<2>, {t}, kMicrosecond);
    reg("SkinCheck/3D", SkinCheck<3>, {t}, kMicrosecond);
    reg("SkinCheck/2D", SkinCheck<2>, {t}, kMicrosecond);
    reg("WallPass/3D/plane", WallPassPlane<3>, {t}, kMicrosecond);
    reg("WallPass/2D/plane", WallPassPlane<2>, {t}, kMicrosecond);
    reg("WallPass/3D/triangle", WallPassMesh<3>, {t}, kMicrosecond);
    reg("WallPass/2D/segment", WallPassMesh<2>, {t}, kMicrosecond);
  }
  // Serial (the boundary update runs on one thread): N_l = 20.
  benchmark::RegisterBenchmark("BoundaryUpdate/2D/chain", BoundaryUpdate<2>)->Arg(0)->ArgName("wsa")->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark("BoundaryUpdate/3D/wra", BoundaryUpdate<3>)->Arg(0)->ArgName("wsa")->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark("BoundaryUpdate/3D/wsa", BoundaryUpdate<3>)->Arg(1)->ArgName("wsa")->Unit(benchmark::kMicrosecond);
}

int main(int argc, char** argv) {
  // Our own flag first, then Google Benchmark's.
  int out = 1;
  for (int a = 1; a < argc; ++a) {
    if (std::strncmp(argv[a], "--cache=", 8) == 0) g_cache = argv[a] + 8;
    else argv[out++] = argv[a];
  }
  argc = out;
  register_all();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
