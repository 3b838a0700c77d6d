// The cell grid with a Verlet skin finds exactly the pairs brute force finds.
#include <gtest/gtest.h>

#include <cstring>
#include <memory>
#include <random>

#include "contact/geometry.hpp"
#include "engine/simulation.hpp"

namespace flexdem {
namespace {

/// Random polydisperse cloud (radius ratio 2) in a cube/square of side `box`.
template <int Dim>
void random_cloud(ParticleStore<Dim>& p, std::size_t n, double rmin, double box, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (std::size_t i = 0; i < n; ++i) {
    Vec<Dim> x;
    for (int d = 0; d < Dim; ++d) x[d] = box * u(rng);
    p.add(i, x, rmin * (1.0 + u(rng)), 2650.0);
  }
}

template <int Dim>
std::pair<std::size_t, std::size_t> brute_force(const ParticleStore<Dim>& p, double skin) {
  std::size_t within = 0, touching = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      const double d = norm(p.position[i] - p.position[j]);
      within += d < p.radius[i] + p.radius[j] + skin ? 1 : 0;
      touching += d < p.radius[i] + p.radius[j] ? 1 : 0;
    }
  return {within, touching};
}

template <int Dim>
void grid_equals_brute_force(std::size_t n, double box) {
  SimulationSettings<Dim> s;
  s.contact.skin = 0.05;
  Simulation<Dim> sim(s);
  random_cloud(sim.particles(), n, 0.1, box, 42);
  sim.initialize();
  sim.contacts().update(sim.particles(), sim.walls());
  sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
  const auto [within, touching] = brute_force(sim.particles(), 0.05);
  ASSERT_GT(touching, 100u);
  EXPECT_EQ(sim.contacts().candidate_pairs(), within);
  EXPECT_EQ(sim.contacts().stats().particle_contacts, touching);
}

TEST(BroadPhase, CellGridFindsTheSamePairsAsBruteForce2D) { grid_equals_brute_force<2>(3000, 6.0); }
TEST(BroadPhase, CellGridFindsTheSamePairsAsBruteForce3D) { grid_equals_brute_force<3>(3000, 2.5); }

TEST(BroadPhase, RebuildsOnlyWhenTheSkinIsUsedUp) {
  SimulationSettings<3> s;
  s.contact.skin = 0.02;
  s.contact.patch_lists = false;  // (a patch would renew the lists instead: see ListsPatched...)
  s.motion.local_damping = 0.0;
  s.dt = 1e-5;
  Simulation<3> sim(s);
  sim.particles().add(0, Vec3{{0, 0, 0}}, 0.1, 2650.0);
  sim.particles().add(1, Vec3{{1, 0, 0}}, 0.1, 2650.0);
  sim.particles().velocity[0][0] = 1.0;  // 1e-5 m per step: half the skin in 1000 steps
  sim.initialize();
  sim.run(999);
  EXPECT_EQ(sim.contacts().stats().rebuilds, 1u);
  sim.run(3);
  EXPECT_EQ(sim.contacts().stats().rebuilds, 2u);
}

// The skin check takes the slots simd::kWidth at a time, then the rest one by one: a particle
// that uses up its skin, by moving or by growing, is caught in whatever slot it sits (fails with
// a lane left out of the maxima, or the tail's slots skipped).
template <int Dim>
void skin_used_up_in_every_slot() {
  for (const std::size_t k : {0, 3, 7, 8, 13, 31, 36}) {
    for (const bool grow : {false, true}) {
      SimulationSettings<Dim> s;
      s.contact.skin = 0.02;
      s.contact.own_skin_factor = 0.0;
      s.contact.patch_lists = false;
      s.motion.local_damping = 0.0;
      s.dt = 1e-5;
      Simulation<Dim> sim(s);
      for (std::size_t i = 0; i < 37; ++i) {  // a lattice 1 m apart: nothing touches
        Vec<Dim> x{};
        x[0] = static_cast<double>(i % 6);
        x[1] = static_cast<double>(i / 6);
        sim.particles().add(i, x, 0.1, 2650.0);
      }
      sim.initialize();
      sim.run(1);  // the first build (the slots in cell order)
      ASSERT_EQ(sim.contacts().stats().rebuilds, 1u);
      if (grow) {
        sim.particles().radius[k] += 0.0099;  // just below half the skin
        sim.run(10);
        EXPECT_EQ(sim.contacts().stats().rebuilds, 1u) << k;
        sim.particles().radius[k] += 0.0002;
        sim.run(1);
      } else {
        sim.particles().velocity[k][0] = 1.0;  // 1e-5 m per step: past half the skin after 1000
        sim.run(998);
        EXPECT_EQ(sim.contacts().stats().rebuilds, 1u) << k;
        sim.run(4);
      }
      EXPECT_EQ(sim.contacts().stats().rebuilds, 2u) << "slot " << k << (grow ? " grown" : " moved");
    }
  }
}
TEST(BroadPhase, ASkinUsedUpIsCaughtInEverySlot2D) { skin_used_up_in_every_slot<2>(); }
TEST(BroadPhase, ASkinUsedUpIsCaughtInEverySlot3D) { skin_used_up_in_every_slot<3>(); }

// Own skins: a particle that moved half the skin over the lists' life gets twice that as its own
// skin at the rebuild (room left by its radius below rmax), so the next lists last twice as long
// (fails with one skin for all: a rebuild every 1000 steps).
TEST(BroadPhase, AParticleThatMovedFarGetsASkinOfItsOwn) {
  for (const double factor : {0.0, 2.0}) {
    SimulationSettings<3> s;
    s.contact.skin = 0.02;
    s.contact.own_skin_factor = factor;
    s.contact.patch_lists = false;
    s.motion.local_damping = 0.0;
    s.dt = 1e-5;
    Simulation<3> sim(s);
    sim.particles().add(0, Vec3{{0, 0, 0}}, 0.05, 2650.0);  // rmax - r = 0.05 of room
    sim.particles().add(1, Vec3{{1, 0, 0}}, 0.1, 2650.0);
    sim.particles().velocity[0][0] = 1.0;  // 1e-5 m per step: half the skin in 1000 steps
    sim.initialize();
    sim.run(1002);
    ASSERT_EQ(sim.contacts().stats().rebuilds, 2u) << factor;  // the first, and at half the skin
    sim.run(1010);
    EXPECT_EQ(sim.contacts().stats().rebuilds, factor > 0.0 ? 2u : 3u) << factor;
    sim.run(1010);
    EXPECT_EQ(sim.contacts().stats().rebuilds, factor > 0.0 ? 3u : 4u) << factor;  // own skin 0.02 used up
  }
}

// With own skins, no touching pair and no touching wall contact is ever missing from the lists:
// every step's touching counts are those brute force finds. In 2D, small fast particles bounce
// through a lattice of fixed large ones (the small ones' own skins grow to their cap), and
// segments whose nodes move up at different speeds (own node skins) run into the lattice. The
// lists live longer than with one skin for all. (Fails with a reach that leaves out the own
// skin, or a wall check that credits the nodes more skin than their lists have.)
TEST(BroadPhase, OwnSkinsMissNoContact) {
  std::size_t rebuilds[3] = {0, 0, 0}, patches[3] = {0, 0, 0};
  for (const int own : {0, 1, 2}) {  // one skin; own skins; own skins and patches
    SimulationSettings<2> s;
    s.motion.local_damping = 0.0;
    s.contact.own_skin_factor = own ? 2.0 : 0.0;
    s.contact.patch_lists = own == 2;
    Simulation<2> sim(s);
    auto& p = sim.particles();
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> angle(0.0, 2.0 * 3.141592653589793);
    for (int a = 0; a < 10; ++a)
      for (int b = 0; b < 10; ++b) {
        const std::size_t big = p.add(p.size(), Vec2{{0.06 * a, 0.06 * b}}, 0.02, 2650.0);
        p.fixed[big] = 1;
        if (a == 9 || b == 9) continue;
        const std::size_t small = p.add(p.size(), Vec2{{0.06 * a + 0.03, 0.06 * b + 0.03}}, 0.01, 2650.0);
        const double t = angle(rng);
        p.velocity[small] = Vec2{{2.0 * std::cos(t), 2.0 * std::sin(t)}};
      }
    Walls<2>& w = sim.walls();
    for (int k = 0; k < 4; ++k) {  // separate segments below the lattice, their ends moving up at 2 to 16 m/s
      const NodeId a = w.add_node(Vec2{{0.14 * k, -0.06}}), b = w.add_node(Vec2{{0.14 * k + 0.1, -0.06}});
      w.add_piece({a, b});
      w.node_velocity(a)[1] = 4.0 * (k + 1);
      w.node_velocity(b)[1] = 2.0 * (k + 1);
    }
    sim.initialize();
    std::size_t pair_touches = 0, wall_touches = 0;
    for (int step = 0; step < 3000; ++step) {
      std::size_t pairs = 0, walls = 0;  // brute force, before the step's pass
      for (std::size_t i = 0; i < p.size(); ++i) {
        for (std::size_t j = i + 1; j < p.size(); ++j)
          pairs += norm(p.position[i] - p.position[j]) < p.radius[i] + p.radius[j] ? 1 : 0;
        for (PieceId q = 0; q < w.piece_count(); ++q) {
          const Piece<2>& pc = w.piece(q);
          const double d2 = closest_on_segment<2>(p.position[i], w.node_position(pc.nodes[0]),
                                                  w.node_position(pc.nodes[1]), pc.nodes[0], pc.nodes[1]).distance2;
          walls += d2 < p.radius[i] * p.radius[i] ? 1 : 0;
        }
      }
      sim.step();
      ASSERT_EQ(sim.contacts().stats().particle_contacts, pairs) << "step " << step;
      ASSERT_EQ(sim.contacts().stats().wall_contacts, walls) << "step " << step;
      pair_touches += pairs;
      wall_touches += walls;
    }
    EXPECT_GT(pair_touches, 1000u);
    EXPECT_GT(wall_touches, 1000u);
    rebuilds[own] = sim.contacts().stats().rebuilds;
    patches[own] = sim.contacts().stats().patches;
  }
  EXPECT_LT(rebuilds[1], rebuilds[0]);
  EXPECT_EQ(patches[1], 0u);
  EXPECT_GT(patches[2], 0u);
  EXPECT_LT(rebuilds[2], rebuilds[1]);
}

TEST(ContactHistory, SurvivesANeighbourRebuildAndReordering) {
  SimulationSettings<2> s;
  s.motion.local_damping = 0.0;
  Simulation<2> sim(s);
  auto& p = sim.particles();
  p.add(10, Vec2{{0, 0}}, 0.1, 2650.0);
  p.add(3, Vec2{{0.199, 0}}, 0.1, 2650.0);
  p.add(7, Vec2{{5, 5}}, 0.1, 2650.0);
  p.fixed = {1, 1, 1};
  p.velocity[1][1] = 0.01;  // fixed particles still carry velocity into the contact law
  sim.initialize();
  sim.run(5);
  const auto h = sim.contacts().find_history(p, 10, 3);
  ASSERT_TRUE(h.has_value());
  const Vec2 before = h->shear_force;
  ASSERT_GT(norm(before), 0.0);
  p.swap_slots(0, 2);  // particle 10 now lives in slot 2
  ASSERT_EQ(p.id[2], 10u);
  sim.contacts().request_rebuild();
  sim.contacts().update(p, sim.walls());
  const auto after = sim.contacts().find_history(p, 10, 3);
  ASSERT_TRUE(after.has_value());
  EXPECT_EQ(after->shear_force, before);
}

// A sphere of radius 0.1 held at x among the walls `add_walls` puts up, but sliding along x as
// far as the law sees.
template <class AddWalls>
Simulation<3> sliding_sphere(const Vec3& x, double skin, bool patch_lists, AddWalls&& add_walls) {
  SimulationSettings<3> s;
  s.contact.wall = {ContactParams{.kn = 1.0e6, .ks = 1.0e6, .friction = 0.5}};
  s.contact.skin = skin;
  s.contact.patch_lists = patch_lists;
  s.motion.local_damping = 0.0;
  s.dt = 1e-4;
  Simulation<3> sim(s);
  add_walls(sim.walls());
  const std::size_t slot = sim.particles().add(0, x, 0.1, 2650.0);
  sim.particles().fixed[slot] = 1;           // held where it is,
  sim.particles().velocity[slot][0] = 0.01;  // but sliding as far as the law sees
  sim.initialize();
  return sim;
}

// The wall histories' case: the sphere at (-0.3, -0.3, z) over a floor at z = 0 (a plane, or a
// triangle whose outward normal is -z: the particle inside, above it); skin 0.05.
Simulation<3> sphere_sliding_on_a_floor(bool triangle, double z, bool patch_lists = true) {
  return sliding_sphere(Vec3{{-0.3, -0.3, z}}, 0.05, patch_lists, [triangle](Walls<3>& w) {
    if (triangle) {
      w.add_piece({w.add_node(Vec3{{-1, -1, 0}}), w.add_node(Vec3{{-1, 1, 0}}), w.add_node(Vec3{{1, -1, 0}})});
    } else {
      Plane<3> floor;
      floor.normal = Vec3{{0, 0, 1}};
      w.add_plane(floor);
    }
  });
}

// A wall contact's history survives a rebuild while it touches, and is gone once it stops
// touching, even when the rebuild came between (the rebuild carries the normal force that marks
// a history; without it the history would outlive the contact): touching again starts afresh.
// On a plane, and on a triangle, whose row the pass skips whole while none of its entries can
// touch (WallRow::min_gap): there the rebuild clears the history of an entry clear of its piece
// (fails without it: the skipped row keeps the last contact's).
void a_wall_history_carried_by_a_rebuild_ends_with_its_contact(bool triangle) {
  auto make = [triangle] { return sphere_sliding_on_a_floor(triangle, 0.099); };  // 1 mm into the floor
  // Across a rebuild while it touches: the same forces as without one.
  Simulation<3> a = make(), b = make();
  a.run(10);
  b.run(5);
  b.contacts().request_rebuild();
  b.run(5);
  EXPECT_EQ(a.walls().load(0).force, b.walls().load(0).force);
  ASSERT_GT(std::abs(a.walls().load(0).force[0]), 0.0);

  // Lifted clear (within the skin: no rebuild of its own) in the step that rebuilds: that
  // pass finds it not touching, and the history ends; set down again, it starts afresh.
  b.contacts().request_rebuild();
  b.particles().position[0][2] = 0.12;
  b.step();
  EXPECT_EQ(b.contacts().stats().wall_contacts, 0u);
  b.particles().position[0][2] = 0.099;
  b.step();
  Simulation<3> fresh = make();
  fresh.step();
  EXPECT_EQ(b.contacts().stats().wall_contacts, 1u);
  EXPECT_EQ(b.walls().load(0).force, fresh.walls().load(0).force);
}
// A patch carries the histories as a rebuild does: a sphere sliding on a floor under gravity
// (its wall contact's history moved to a row of its own at every patch) into a fixed sphere (a
// pair a patch appends, and a rebuild then takes over) moves the same to the bit with patches
// as with a rebuild at every used-up skin (one contact of each kind at a time: the same sums).
// Fails if a patch drops the wall history or misses the new pair.
TEST(ContactHistory, CarriedThroughPatchesAsThroughRebuilds) {
  auto make = [](bool patches) {
    SimulationSettings<3> s;
    s.contact.skin = 0.02;
    s.contact.patch_lists = patches;
    s.contact.wall = {ContactParams{.kn = 1.0e6, .ks = 1.0e6, .friction = 0.3}};
    s.contact.particle = ContactParams{.kn = 1.0e6, .ks = 1.0e6, .friction = 0.3};
    s.motion.local_damping = 0.0;
    s.motion.gravity = Vec3{{0.0, 0.0, -10.0}};
    s.dt = 1e-5;
    auto sim = std::make_unique<Simulation<3>>(s);
    Plane<3> floor;
    floor.normal = Vec3{{0, 0, 1}};
    sim->walls().add_plane(floor);
    auto& p = sim->particles();
    p.add(0, Vec3{{0.0, 0.0, 0.0999}}, 0.1, 2650.0);
    p.velocity[0] = Vec3{{1.0, 0.0, 0.0}};  // half the skin in 1000 steps
    const std::size_t wall = p.add(1, Vec3{{0.45, 0.0, 0.1}}, 0.1, 2650.0);
    p.fixed[wall] = 1;
    p.add(2, Vec3{{-3.0, 0.0, 5.0}}, 0.1, 2650.0);  // far away, falling
    sim->initialize();
    return sim;
  };
  auto with = make(true), without = make(false);
  std::size_t floor_steps = 0, pair_steps = 0;
  for (int step = 0; step < 40000; ++step) {
    with->step();
    without->step();
    floor_steps += with->contacts().stats().wall_contacts;
    pair_steps += with->contacts().stats().particle_contacts;
    const auto slot = [](const Simulation<3>& sim) {  // (the slots are sorted at rebuilds)
      for (std::size_t k = 0; k < sim.particles().size(); ++k)
        if (sim.particles().id[k] == 0) return k;
      return std::size_t{0};
    };
    ASSERT_EQ(with->particles().position[slot(*with)], without->particles().position[slot(*without)]) << step;
    ASSERT_EQ(with->particles().omega[slot(*with)], without->particles().omega[slot(*without)]) << step;
  }
  EXPECT_GT(with->contacts().stats().patches, 5u);
  EXPECT_LT(with->contacts().stats().rebuilds, without->contacts().stats().rebuilds);
  EXPECT_GT(floor_steps, 30000u);
  EXPECT_GT(pair_steps, 10u);
}

TEST(ContactHistory, AWallHistoryCarriedByARebuildEndsWithItsContact) {
  a_wall_history_carried_by_a_rebuild_ends_with_its_contact(false);
}
TEST(ContactHistory, AMeshHistoryCarriedByARebuildEndsWithItsContact) {
  a_wall_history_carried_by_a_rebuild_ends_with_its_contact(true);
}

// A mesh row the pass skips whole (WallRow::min_gap) holds no history: a sphere listed clear
// of a triangle comes down onto it, slides, lifts back to where it was listed (the row's
// certificate holds again, and the pass skips the row), then comes down again with no rebuild
// between: that contact starts afresh, as a first one does. Fails if the skip keeps the history
// of the contact before it (the shear force then carries its earlier steps).
TEST(ContactHistory, AMeshRowSkippedWholeHoldsNoHistory) {
  auto make = [](double z) { return sphere_sliding_on_a_floor(true, z, false); };
  Simulation<3> b = make(0.11);  // listed 10 mm clear (within the skin)
  b.step();
  EXPECT_EQ(b.contacts().stats().wall_contacts, 0u);
  const auto rebuilds = b.contacts().stats().rebuilds;
  b.particles().position[0][2] = 0.099;  // down by 11 mm (less than half the skin)
  for (int k = 0; k < 5; ++k) b.step();
  EXPECT_EQ(b.contacts().stats().wall_contacts, 1u);
  ASSERT_GT(std::abs(b.walls().load(0).force[0]), 0.0);
  b.particles().position[0][2] = 0.11;  // back where it was listed
  b.step();
  EXPECT_EQ(b.contacts().stats().wall_contacts, 0u);
  b.particles().position[0][2] = 0.099;
  b.step();
  EXPECT_EQ(b.contacts().stats().rebuilds, rebuilds);
  EXPECT_EQ(b.contacts().stats().wall_contacts, 1u);
  Simulation<3> fresh = make(0.099);
  fresh.step();
  EXPECT_EQ(b.walls().load(0).force, fresh.walls().load(0).force);
}

// A contact on an edge that two triangles share is owned by the lower piece, whatever the order
// of the particle's row (a build puts the triangles whose face is closest first): a sphere
// listed over the face of the higher piece (its row: that piece first) is moved onto the ridge
// of a tent of two triangles, where both touch it at their common edge, and slides there; a
// rebuild then (its row now in piece order) keeps the contact's history. Fails if the first
// entry of the row owned the merged contact: the rebuild hands the contact to the other entry,
// without the shear force.
TEST(ContactHistory, ASharedEdgeContactKeepsItsHistoryWhenItsRowIsReordered) {
  auto make = [] {
    // The ridge along x at z = 0, falling to z = -0.2 at y = -2 (piece 0) and y = 2 (piece 1);
    // outward normals down, the particle above, over piece 1's face.
    auto sim = std::make_unique<Simulation<3>>(sliding_sphere(Vec3{{-0.3, 0.02, 0.099}}, 0.1, false, [](Walls<3>& w) {
      const NodeId n0 = w.add_node(Vec3{{-1, 0, 0}}), n1 = w.add_node(Vec3{{1, 0, 0}});
      w.add_piece({n1, w.add_node(Vec3{{0, -2, -0.2}}), n0});
      w.add_piece({n0, w.add_node(Vec3{{0, 2, -0.2}}), n1});
    }));
    sim->step();  // (listed here, touching neither)
    sim->particles().position[0][1] = 0.0;  // onto the ridge (within half the skin)
    return sim;
  };
  auto a = make(), b = make();
  ASSERT_EQ(b->contacts().stats().wall_contacts, 0u);
  a->run(10);
  b->run(5);
  ASSERT_EQ(b->contacts().stats().wall_contacts, 1u);  // one contact, split between the pieces
  ASSERT_GT(std::abs(b->walls().load(0).force[0]), 0.0);
  EXPECT_EQ(b->walls().load(0).normal_force, b->walls().load(1).normal_force);
  const auto rebuilds = b->contacts().stats().rebuilds;
  b->contacts().request_rebuild();
  b->run(5);
  ASSERT_EQ(b->contacts().stats().rebuilds, rebuilds + 1);
  ASSERT_EQ(a->contacts().stats().rebuilds, rebuilds);
  EXPECT_EQ(a->walls().load(0).force, b->walls().load(0).force);
  EXPECT_EQ(a->walls().load(1).force, b->walls().load(1).force);
}

// A sphere over the ridge of two triangles, its centre past the shared edge's line in both planes:
// each triangle's closest point is the one point of that edge (found once, for the first, and
// taken by the second), one contact of the analytic overlap r - |x - edge|, its load split evenly.
TEST(ContactHistory, ASphereOverARidgeTouchesItsEdgeOnceAtTheAnalyticOverlap) {
  const double y = 0.005, z = 0.09, r = 0.1;  // (past both lines: y < z * 0.2 / 2)
  Simulation<3> sim = sliding_sphere(Vec3{{0.3, y, z}}, 0.1, false, [](Walls<3>& w) {
    const NodeId n0 = w.add_node(Vec3{{-1, 0, 0}}), n1 = w.add_node(Vec3{{1, 0, 0}});
    w.add_piece({n1, w.add_node(Vec3{{0, -2, -0.2}}), n0});
    w.add_piece({n0, w.add_node(Vec3{{0, 2, -0.2}}), n1});
  });
  sim.step();
  ASSERT_EQ(sim.contacts().stats().wall_contacts, 1u);
  const double d = std::hypot(y, z), fn = 1.0e6 * (r - d);
  const auto& a = sim.walls().load(0);
  const auto& b = sim.walls().load(1);
  EXPECT_NEAR(a.normal_force + b.normal_force, fn, 1e-9 * fn);
  EXPECT_EQ(a.normal_force, b.normal_force);
  EXPECT_DOUBLE_EQ(a.contacts, 0.5);
  // The normal force on the pieces along the centre's offset from the edge (towards -y, -z).
  EXPECT_NEAR(a.force[2] + b.force[2], -fn * z / d, 1e-6 * fn);
  EXPECT_NEAR(a.force[1] + b.force[1], -fn * y / d, 1e-6 * fn);
}

/// A slab of overlapping spheres (cell layers of some 5,000), a few steps at `threads`; the
/// state by identity, and the pass's lead.
std::pair<std::vector<double>, std::size_t> slab_steps(int threads, bool lead) {
  SimulationSettings<3> s;
  s.contact.particle = ContactParams{.kn = 1e4, .ks = 8e3, .friction = 0.3};
  s.threads = threads;
  Simulation<3> sim(s);
  if (!lead) sim.contacts().disable_lead_for_testing();
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const std::size_t n = 20000;
  for (std::size_t i = 0; i < n; ++i)
    sim.particles().add(i, Vec3{{1.5 * u(rng), 1.5 * u(rng), 0.12 * u(rng)}}, 0.006 * (1.0 + u(rng)), 2650.0);
  sim.run(3);
  const auto& p = sim.particles();
  std::vector<double> state(n * 9);
  for (std::size_t k = 0; k < p.size(); ++k)
    for (int d = 0; d < 3; ++d) {
      state[p.id[k] * 9 + d] = p.position[k][d];
      state[p.id[k] * 9 + 3 + d] = p.velocity[k][d];
      state[p.id[k] * 9 + 6 + d] = p.omega[k][d];
    }
  return {state, sim.contacts().lead()};
}

// The pass prefetches the cell layer above its rows where a layer is large (ContactSystem::lead):
// a hint only, so the run is the same to the bit with it and without, at 1 and 2 threads.
TEST(BroadPhase, ThePassLeadChangesNoBit) {
  for (const int threads : {1, 2}) {
    const auto [with, lead] = slab_steps(threads, true);
    const auto [without, none] = slab_steps(threads, false);
    EXPECT_GE(lead, 4096u) << "the slab's layers are large enough for the lead";
    EXPECT_EQ(none, 0u);
    ASSERT_EQ(with.size(), without.size());
    EXPECT_EQ(0, std::memcmp(with.data(), without.data(), with.size() * sizeof(double))) << threads << " threads";
    double speed = 0.0;  // (the spheres start at rest: only the pass's forces move them)
    for (std::size_t k = 3; k < with.size(); k += 9)
      for (std::size_t d = 0; d < 3; ++d) speed = std::max(speed, std::abs(with[k + d]));
    EXPECT_GT(speed, 0.0);
  }
}

}  // namespace
}  // namespace flexdem
