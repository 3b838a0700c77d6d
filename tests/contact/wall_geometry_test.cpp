// Particle against triangles and segments: faces, edges, vertices, shared features.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <array>
#include <random>
#include <utility>
#include <vector>

#include "contact/geometry.hpp"
#include "engine/simulation.hpp"

namespace flexdem {
namespace {

const Vec3 A{{0, 0, 0}}, B{{1, 0, 0}}, C{{0, 1, 0}};

TEST(TriangleClosestPoint, AboveTheFaceIsTheFootOfThePerpendicular) {
  const auto cp = closest_on_triangle(Vec3{{0.2, 0.3, 0.5}}, A, B, C, {0, 1, 2});
  EXPECT_EQ(cp.feature.kind, FeatureKind::Face);
  EXPECT_NEAR(cp.point[0], 0.2, 1e-15);
  EXPECT_NEAR(cp.point[1], 0.3, 1e-15);
  EXPECT_NEAR(cp.distance2, 0.25, 1e-15);
  EXPECT_NEAR(cp.weights[0] + cp.weights[1] + cp.weights[2], 1.0, 1e-15);
}

TEST(TriangleClosestPoint, BesideAnEdgeIsOnThatEdge) {
  const auto cp = closest_on_triangle(Vec3{{0.5, -0.3, 0.4}}, A, B, C, {7, 8, 9});
  EXPECT_EQ(cp.feature.kind, FeatureKind::Edge);
  EXPECT_EQ(cp.feature.nodes[0], 7u);
  EXPECT_EQ(cp.feature.nodes[1], 8u);
  EXPECT_NEAR(cp.point[0], 0.5, 1e-15);
  EXPECT_NEAR(cp.point[1], 0.0, 1e-15);
  EXPECT_NEAR(cp.distance2, 0.09 + 0.16, 1e-15);
}

TEST(TriangleClosestPoint, PastACornerIsThatVertex) {
  const auto cp = closest_on_triangle(Vec3{{-0.2, 1.3, 0.1}}, A, B, C, {7, 8, 9});
  EXPECT_EQ(cp.feature.kind, FeatureKind::Vertex);
  EXPECT_EQ(cp.feature.nodes[0], 9u);
  EXPECT_NEAR(cp.distance2, 0.04 + 0.09 + 0.01, 1e-15);
}

TEST(TriangleClosestPoint, HypotenuseEdgeIsFound) {
  const auto cp = closest_on_triangle(Vec3{{0.8, 0.8, 0.0}}, A, B, C, {7, 8, 9});
  EXPECT_EQ(cp.feature.kind, FeatureKind::Edge);
  EXPECT_EQ(cp.feature.nodes[0], 8u);
  EXPECT_EQ(cp.feature.nodes[1], 9u);
  EXPECT_NEAR(cp.point[0], 0.5, 1e-15);
  EXPECT_NEAR(cp.distance2, 2 * 0.09, 1e-14);
}

TEST(TriangleClosestPoint, PastOneEdgeTheEdgesOwnTestsGiveTheSamePointFeatureAndWeights) {
  // Random triangles (many obtuse) and centres around them: wherever the projection lies past
  // one edge's line only, closest_past_edge is closest_on_triangle to the bit.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  auto draw = [&] { return Vec3{{u(rng), u(rng), 0.3 * u(rng)}}; };
  int compared = 0;
  std::array<int, 3> by_kind{};  // face (none expected), edge, vertex
  for (int trial = 0; trial < 20000; ++trial) {
    const Vec3 a = draw(), b = draw(), c = draw(), p = 2.0 * draw();
    const Vec3 n = cross(b - a, c - a);
    const double twice = norm2(n);
    if (twice < 1e-6) continue;
    const std::array<double, 3> w{dot(cross(c - b, p - b), n) / twice, dot(cross(a - c, p - c), n) / twice,
                                  dot(cross(b - a, p - a), n) / twice};
    int k = -1, below = 0, above = 0;
    for (int q = 0; q < 3; ++q) {
      if (w[static_cast<std::size_t>(q)] < -1e-9) ++below, k = q;
      if (w[static_cast<std::size_t>(q)] > 1e-9) ++above;
    }
    if (below != 1 || above != 2) continue;
    const std::array<NodeId, 3> nodes{3, 1, 2};
    const ClosestPoint<3> all = closest_on_triangle(p, a, b, c, nodes);
    const ClosestPoint<3> past = closest_past_edge(p, a, b, c, nodes, k);
    ASSERT_EQ(past.feature, all.feature) << "trial " << trial << ", past the edge opposite node " << k;
    ASSERT_EQ(past.point, all.point) << "trial " << trial;
    ASSERT_EQ(past.distance2, all.distance2) << "trial " << trial;
    ASSERT_EQ(past.weights, all.weights) << "trial " << trial;
    ASSERT_EQ(all.weights[static_cast<std::size_t>(k)], 0.0) << "on the edge opposite node " << k;
    ++compared;
    ++by_kind[static_cast<std::size_t>(all.feature.kind)];
  }
  EXPECT_GT(compared, 2000);
  EXPECT_EQ(by_kind[0], 0);
  EXPECT_GT(by_kind[1], 500);  // points of the edge
  EXPECT_GT(by_kind[2], 500);  // and its nodes
}

TEST(EdgeLines, EachLineMovesNoMoreThanItsBoundWhenTheNodesAndThePointMove) {
  // Random triangles (many obtuse, some thin) and points around them; each node moved by up to
  // delta (at most delta_max), most of it across the plane (which turns it most), and the point
  // by dx: every signed distance from an edge's line moves by at most dx + k_node delta. The
  // signs are those of lines_past. The largest share of its bound a move used is reported: the
  // bound is not loose by orders of magnitude.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  auto draw = [&] { return Vec3{{u(rng), u(rng), 0.3 * u(rng)}}; };
  auto unit = [&] {
    Vec3 v;
    do v = Vec3{{u(rng), u(rng), u(rng)}};
    while (norm2(v) > 1.0 || norm2(v) < 1e-4);
    return v / norm(v);
  };
  int checked = 0, thin = 0;
  double used_most = 0.0;
  for (int trial = 0; trial < 20000; ++trial) {
    const std::array<Vec3, 3> node{draw(), draw(), draw()};
    const Vec3 p = 2.0 * draw();
    const EdgeLines before = edge_lines(p, node[0], node[1], node[2], 0.1);
    if (!before.valid) {
      ++thin;
      continue;
    }
    int past = -1;
    const int count = lines_past(p, node[0], node[1], node[2], past);
    int expected = 0;
    for (int k = 0; k < 3; ++k) expected += before.d[static_cast<std::size_t>(k)] > 0.0 ? 0 : 1;
    ASSERT_EQ(count, expected) << "trial " << trial;
    if (count > 0) {
      ASSERT_LE(before.d[static_cast<std::size_t>(past)], 0.0);
    }
    const Vec3 normal = cross(node[1] - node[0], node[2] - node[0]) / norm(cross(node[1] - node[0], node[2] - node[0]));
    for (int move = 0; move < 4; ++move) {
      const double delta = before.delta_max * (move == 0 ? 1.0 : 0.5 * (1.0 + u(rng)));
      std::array<Vec3, 3> moved = node;
      for (Vec3& x : moved) {
        const Vec3 dir = move % 2 == 0 ? (u(rng) > 0.0 ? 1.0 : -1.0) * normal : unit();
        x += delta * dir;
      }
      const double dx = 0.05 * (1.0 + u(rng));
      const Vec3 q = p + dx * unit();
      // (the moved triangle's distances from their definition: the in-plane normal of each edge)
      const Vec3 n = cross(moved[1] - moved[0], moved[2] - moved[0]) / norm(cross(moved[1] - moved[0], moved[2] - moved[0]));
      for (std::size_t k = 0; k < 3; ++k) {
        const Vec3 &from = moved[(k + 1) % 3], &to = moved[(k + 2) % 3];
        const double after = dot(cross(n, to - from), q - from) / norm(to - from);
        const double change = std::abs(after - before.d[k]);
        const double bound = dx + before.k_node[k] * delta;
        ASSERT_LE(change, bound * (1.0 + 1e-12) + 1e-14) << "trial " << trial << " edge " << k;
        used_most = std::max(used_most, (change - dx) / (bound - dx));
      }
      ++checked;
    }
  }
  EXPECT_GT(checked, 40000);
  EXPECT_GT(thin, 10);  // (some triangles too thin for a bound)
  EXPECT_GT(used_most, 0.05);
  std::printf("largest share of the node term used: %.3f\n", used_most);
}

/// One sphere (r = 0.1) over a square of two triangles sharing the diagonal (0,0)-(1,1).
struct TwoTriangles {
  Simulation<3> sim{SimulationSettings<3>{}};
  explicit TwoTriangles(const Vec3& centre) {
    auto& w = sim.walls();
    const NodeId a = w.add_node(Vec3{{0, 0, 0}}), b = w.add_node(Vec3{{1, 0, 0}});
    const NodeId c = w.add_node(Vec3{{1, 1, 0}}), d = w.add_node(Vec3{{0, 1, 0}});
    w.add_piece({a, c, b});  // anticlockwise seen from outside (z < 0): the particles at z > 0
    w.add_piece({a, d, c});
    sim.particles().add(0, centre, 0.1, 2650.0);
    sim.initialize();
    sim.contacts().update(sim.particles(), sim.walls());
    sim.particles().clear_forces();
    sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
  }
};

TEST(SharedEdge, ParticleOnTheSharedEdgeGetsOneContactForceNotTwo) {
  TwoTriangles t(Vec3{{0.5, 0.5, 0.09}});  // over the diagonal: face of both... exactly on the edge
  const double kn = t.sim.contacts().settings().wall[0].kn;
  EXPECT_EQ(t.sim.contacts().stats().wall_contacts, 1u);
  EXPECT_NEAR(t.sim.particles().force[0][2], kn * 0.01, 1e-9 * kn);
  const double total = t.sim.walls().load(0).normal_force + t.sim.walls().load(1).normal_force;
  EXPECT_NEAR(total, kn * 0.01, 1e-9 * kn);
}

TEST(OneSidedTriangle, ACentrePushedBehindTheFaceIsPushedBackInAndOneFarBehindIsLeft) {
  // Centre 0.02 behind the plane of triangle 1 (outside): overlap r + 0.02, the force inward (+z);
  // inside at the same depth the overlap is r - 0.02. A two-sided face would push it out (-z).
  TwoTriangles behind(Vec3{{0.3, 0.6, -0.02}});
  const double kn = behind.sim.contacts().settings().wall[0].kn;
  EXPECT_EQ(behind.sim.contacts().stats().wall_contacts, 1u);
  EXPECT_NEAR(behind.sim.particles().force[0][2], kn * 0.12, 1e-9 * kn);
  EXPECT_NEAR(behind.sim.walls().load(1).normal_force, kn * 0.12, 1e-9 * kn);
  TwoTriangles inside(Vec3{{0.3, 0.6, 0.02}});
  EXPECT_NEAR(inside.sim.particles().force[0][2], kn * 0.08, 1e-9 * kn);
  TwoTriangles far(Vec3{{0.3, 0.6, -0.15}});  // more than a radius behind: not the particle's wall
  EXPECT_EQ(far.sim.contacts().stats().wall_contacts, 0u);
}

TEST(SharedEdge, ParticleJustOffTheSharedEdgeTouchesOneFaceOnly) {
  TwoTriangles t(Vec3{{0.5, 0.49, 0.09}});  // over triangle 0's face, within reach of the diagonal
  const double kn = t.sim.contacts().settings().wall[0].kn;
  EXPECT_EQ(t.sim.contacts().stats().wall_contacts, 1u);
  EXPECT_NEAR(t.sim.particles().force[0][2], kn * 0.01, 1e-9 * kn);
  EXPECT_NEAR(t.sim.walls().load(0).normal_force, kn * 0.01, 1e-9 * kn);
  EXPECT_DOUBLE_EQ(t.sim.walls().load(1).normal_force, 0.0);
}

TEST(SharedEdge, ParticleBeyondTheOuterEdgeTouchesTheEdgeOnce) {
  TwoTriangles t(Vec3{{0.5, -0.05, 0.05}});  // beside the edge y = 0 of triangle 0 only
  const double kn = t.sim.contacts().settings().wall[0].kn;
  const double dist = std::sqrt(0.05 * 0.05 * 2.0);
  EXPECT_EQ(t.sim.contacts().stats().wall_contacts, 1u);
  EXPECT_NEAR(norm(t.sim.particles().force[0]), kn * (0.1 - dist), 1e-9 * kn);
  EXPECT_DOUBLE_EQ(t.sim.walls().load(1).normal_force, 0.0);
}

TEST(SlantedEdge, ASphereBesideItTouchesWithinItsRadiusAndNotBeyond) {
  // Triangle (0,0) (2,0) (0,1): its hypotenuse is slanted, so the pass's cull by the distance
  // from the edge's line (weights scaled by the altitude) is tested off the axes. Centres
  // beside the hypotenuse's midpoint at 0.1 % inside and outside one radius (r = 0.1).
  auto wall_contacts = [](double reach, double* force) {
    Simulation<3> sim{SimulationSettings<3>{}};
    auto& w = sim.walls();
    const NodeId a = w.add_node(Vec3{{0, 0, 0}}), b = w.add_node(Vec3{{2, 0, 0}}), c = w.add_node(Vec3{{0, 1, 0}});
    w.add_piece({a, c, b});  // outward -z: the particles at z > 0
    const double h = 0.06, d = std::sqrt(reach * reach - h * h);
    const Vec3 out = Vec3{{1, 2, 0}} / std::sqrt(5.0);
    sim.particles().add(0, Vec3{{1, 0.5, h}} + d * out, 0.1, 2650.0);
    sim.initialize();
    sim.contacts().update(sim.particles(), sim.walls());
    sim.particles().clear_forces();
    sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
    *force = norm(sim.particles().force[0]);
    return sim.contacts().stats().wall_contacts;
  };
  const double kn = ContactSettings{}.wall[0].kn;
  double force = 0.0;
  EXPECT_EQ(wall_contacts(0.1 * (1 - 1e-3), &force), 1u);
  EXPECT_NEAR(force, kn * 0.1 * 1e-3, 1e-6 * kn * 1e-4);
  EXPECT_EQ(wall_contacts(0.1 * (1 + 1e-3), &force), 0u);
  EXPECT_EQ(force, 0.0);
}

TEST(SharedVertex, ParticleAtACornerSharedByBothTrianglesIsPushedOnceAndTheLoadSplit) {
  TwoTriangles t(Vec3{{-0.05, -0.05, 0.05}});  // nearest to node (0,0,0), shared by both
  const double kn = t.sim.contacts().settings().wall[0].kn;
  const double dist = std::sqrt(3.0) * 0.05;
  EXPECT_EQ(t.sim.contacts().stats().wall_contacts, 1u);
  EXPECT_NEAR(norm(t.sim.particles().force[0]), kn * (0.1 - dist), 1e-9 * kn);
  EXPECT_NEAR(t.sim.walls().load(0).normal_force, 0.5 * kn * (0.1 - dist), 1e-9 * kn);
  EXPECT_NEAR(t.sim.walls().load(1).normal_force, 0.5 * kn * (0.1 - dist), 1e-9 * kn);
  EXPECT_NEAR(t.sim.walls().load(0).kn_sum, 0.5 * kn, 1e-9 * kn);
}

/// The outward direction of a mesh at a feature of its triangle p: the face's normal, or the
/// feature's angle-weighted pseudonormal (every triangle holding it, its unit normal weighted by
/// its angle at the feature: pi for an edge, which both of its triangles hold whole).
Vec3 mesh_outward(const Walls<3>& w, PieceId p, const Feature& f) {
  auto unit_normal = [&](PieceId t) {
    const auto& n = w.piece(t).nodes;
    const Vec3 c = cross(w.node_position(n[1]) - w.node_position(n[0]), w.node_position(n[2]) - w.node_position(n[0]));
    return c / norm(c);
  };
  if (f.kind == FeatureKind::Face) return unit_normal(p);
  Vec3 sum{};
  for (PieceId t = 0; t < w.piece_count(); ++t) {
    const auto& n = w.piece(t).nodes;
    const auto at = [&](NodeId q) { return q == n[0] ? 0 : q == n[1] ? 1 : q == n[2] ? 2 : -1; };
    const int k = at(f.nodes[0]);
    if (k < 0) continue;
    if (f.kind == FeatureKind::Edge) {
      if (at(f.nodes[1]) >= 0) sum += unit_normal(t);
      continue;
    }
    const Vec3 u = w.node_position(n[static_cast<std::size_t>((k + 1) % 3)]) - w.node_position(f.nodes[0]);
    const Vec3 v = w.node_position(n[static_cast<std::size_t>((k + 2) % 3)]) - w.node_position(f.nodes[0]);
    sum += std::acos(dot(u, v) / (norm(u) * norm(v))) * unit_normal(t);
  }
  return sum;
}

/// The contact rule of a mesh, spelled out without the pass's shortcuts (its face planes,
/// barycentric culls, the edges it leaves unsolved when a face holds them): each triangle's
/// closest point, one-sided (a centre outside the mesh there: mesh_outward); an edge or vertex
/// contact dropped where a touching face contact's triangle holds the feature, else counted
/// once. Returns the contacts and their overlaps' sum.
std::pair<std::size_t, double> mesh_contacts_by_the_rule(const Walls<3>& w, const Vec3& x, double r) {
  struct Touch {
    PieceId piece;
    Feature feature;
    double overlap;
  };
  std::vector<Touch> touch;
  for (PieceId p = 0; p < w.piece_count(); ++p) {
    const auto& nodes = w.piece(p).nodes;
    const Vec3 &a = w.node_position(nodes[0]), &b = w.node_position(nodes[1]), &c = w.node_position(nodes[2]);
    const ClosestPoint<3> cp = closest_on_triangle(x, a, b, c, nodes);
    const double dist = std::sqrt(cp.distance2);
    const bool behind = dot(x - cp.point, mesh_outward(w, p, cp.feature)) > 0.0;  // the centre past the mesh
    if (dist < r) touch.push_back({p, cp.feature, behind ? r + dist : r - dist});
  }
  std::size_t count = 0;
  double overlaps = 0.0;
  for (std::size_t k = 0; k < touch.size(); ++k) {
    const Touch& t = touch[k];
    if (t.feature.kind != FeatureKind::Face) {
      const auto held = [&](const Touch& o) {
        if (o.feature.kind != FeatureKind::Face) return false;
        const auto& n = w.piece(o.piece).nodes;
        const auto has = [&](NodeId q) { return q == n[0] || q == n[1] || q == n[2]; };
        return has(t.feature.nodes[0]) && has(t.feature.nodes[1]);
      };
      if (std::any_of(touch.begin(), touch.end(), held)) continue;
      if (std::any_of(touch.begin(), touch.begin() + static_cast<std::ptrdiff_t>(k),
                      [&](const Touch& o) { return o.feature == t.feature; }))
        continue;  // counted with the first
    }
    ++count;
    overlaps += t.overlap;
  }
  return {count, overlaps};
}

TEST(OneSidedTriangle, ACentreInsideBesideARidgeIsNotTakenForOnePastTheSlopeBelowIt) {
  // A ridge along P-Q (x axis) where a flat part (z = 0: T1, and F beside it, holding P only)
  // meets a part sloping away below it (T2: outward (0, -1, -1) / sqrt 2); the particles are
  // above (z > 0). A centre over F, near the ridge, is inside the mesh but outside the plane of
  // T2, whose closest point to it is on the ridge edge (which no face contact holds). It
  // touches F (height 0.03) and the edge (distance d): overlaps r - 0.03 and r - d. Taken as
  // past T2, the edge's overlap would be r + d, and the force push it out and down.
  Simulation<3> sim{SimulationSettings<3>{}};
  auto& w = sim.walls();
  const NodeId P = w.add_node(Vec3{{0, 0, 0}}), Q = w.add_node(Vec3{{1, 0, 0}});
  const NodeId M = w.add_node(Vec3{{0.5, -1, 0}}), N = w.add_node(Vec3{{-1, -0.2, 0}});
  const NodeId R = w.add_node(Vec3{{0.5, 1, -1}});
  w.add_piece({P, Q, M});  // T1 (anticlockwise seen from outside: normals outward)
  w.add_piece({P, M, N});  // F
  w.add_piece({P, R, Q});  // T2
  const double r = 0.1;
  const Vec3 x{{0.01, -0.05, 0.03}};
  sim.particles().add(0, x, r, 2650.0);
  sim.initialize();
  sim.contacts().update(sim.particles(), sim.walls());
  sim.particles().clear_forces();
  sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
  const double kn = sim.contacts().settings().wall[0].kn;
  const double d = std::sqrt(0.05 * 0.05 + 0.03 * 0.03);
  EXPECT_EQ(sim.contacts().stats().wall_contacts, 2u);
  EXPECT_NEAR(w.load(1).normal_force, kn * (r - 0.03), 1e-9 * kn);
  EXPECT_NEAR(w.load(2).normal_force, kn * (r - d), 1e-9 * kn);
  EXPECT_DOUBLE_EQ(w.load(0).normal_force, 0.0);
  EXPECT_GT(sim.particles().force[0][2], 0.0);  // pushed up, into the specimen
  const auto [count, overlaps] = mesh_contacts_by_the_rule(w, x, r);
  EXPECT_EQ(count, 2u);
  EXPECT_NEAR(overlaps, (r - 0.03) + (r - d), 1e-12);
}

TEST(MeshContacts, MatchTheRuleAtRandomCentresNearAFoldedMeshOfObtuseTriangles) {
  // A 3 x 3 node patch, its nodes drawn anew for every centre: its eight triangles uneven
  // (many obtuse) and meeting at edges of both kinds (valleys and ridges). The centres of
  // r = 0.1 spheres are drawn around it on both sides, near its nodes and edges.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::size_t touching = 0, several = 0;
  for (int trial = 0; trial < 6000; ++trial) {
    Simulation<3> sim{SimulationSettings<3>{}};
    auto& w = sim.walls();
    NodeId id[3][3];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        id[i][j] = w.add_node(Vec3{{0.5 * i + 0.2 * (u(rng) - 0.5), 0.5 * j + 0.2 * (u(rng) - 0.5), 0.4 * (u(rng) - 0.5)}});
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j) {  // the particles on the +z side: outward normals towards -z
        const bool flip = (i + j) % 2 == 1;  // the quads split along alternating diagonals
        const NodeId a = id[i][j], b = id[i + 1][j], c = id[i + 1][j + 1], d = id[i][j + 1];
        if (flip) {
          w.add_piece({a, d, b});
          w.add_piece({b, d, c});
        } else {
          w.add_piece({a, c, b});
          w.add_piece({a, d, c});
        }
      }
    for (PieceId p = 0; p < w.piece_count(); ++p) {  // (nodes move at most 0.1 in x and y: no triangle turns over)
      const auto& n = w.piece(p).nodes;
      ASSERT_LT(cross(w.node_position(n[1]) - w.node_position(n[0]), w.node_position(n[2]) - w.node_position(n[0]))[2], 0.0);
    }
    // Near a node or an edge midpoint of the patch, within 0.12 of it in every direction.
    const int i = static_cast<int>(u(rng) * 5), j = static_cast<int>(u(rng) * 5);
    const Vec3 lo = w.node_position(id[i / 2][j / 2]), hi = w.node_position(id[(i + 1) / 2][(j + 1) / 2]);
    const Vec3 x = 0.5 * (lo + hi) + Vec3{{0.24 * u(rng) - 0.12, 0.24 * u(rng) - 0.12, 0.24 * u(rng) - 0.12}};
    const double r = 0.1;
    sim.particles().add(0, x, r, 2650.0);
    sim.initialize();
    sim.contacts().update(sim.particles(), sim.walls());
    sim.particles().clear_forces();
    sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
    const auto [count, overlaps] = mesh_contacts_by_the_rule(w, x, r);
    const double kn = sim.contacts().settings().wall[0].kn;
    double normal = 0.0;
    for (PieceId p = 0; p < w.piece_count(); ++p) normal += w.load(p).normal_force;
    ASSERT_EQ(sim.contacts().stats().wall_contacts, count) << "trial " << trial << " at " << x[0] << " " << x[1] << " " << x[2];
    ASSERT_NEAR(normal, kn * overlaps, 1e-9 * kn * r) << "trial " << trial;
    touching += count > 0;
    several += count > 1;
  }
  // The draws reach the cases that matter: contacts, and centres touching two pieces at once.
  EXPECT_GT(touching, 1000u);
  EXPECT_GT(several, 100u);
}

TEST(MeshContacts, MatchTheRuleWhileTheNodesAndTheCentreMoveUnderTheLists) {
  // The certificates that let the pass skip entries (gaps, held entries) over many steps: a
  // sphere (r = 0.1) pressed onto a square of two triangles sharing the diagonal, swinging
  // across and along it while the four nodes sway in and out of the plane, the lists patched
  // or rebuilt only when the skins require it. At every step the pass's contacts are the rule's.
  Simulation<3> sim{SimulationSettings<3>{}};
  auto& w = sim.walls();
  const std::array<Vec3, 4> base{Vec3{{0, 0, 0}}, Vec3{{1, 0, 0}}, Vec3{{1, 1, 0}}, Vec3{{0, 1, 0}}};
  std::array<NodeId, 4> id{};
  for (std::size_t k = 0; k < 4; ++k) id[k] = w.add_node(base[k]);
  w.add_piece({id[0], id[2], id[1]});  // outward -z: the particles at z > 0
  w.add_piece({id[0], id[3], id[2]});
  const double r = 0.1;
  sim.particles().add(0, Vec3{{0.5, 0.5, 0.09}}, r, 2650.0);
  sim.initialize();
  const double kn = sim.contacts().settings().wall[0].kn;
  std::size_t touching = 0, near_the_edge = 0;
  for (int step = 0; step < 8000; ++step) {
    const double t = 1e-3 * step;
    for (std::size_t k = 0; k < 4; ++k) {
      const double phase = static_cast<double>(k);
      w.set_node_position(id[k], base[k] + Vec3{{0.01 * std::sin(3.1 * t + phase), 0.01 * std::cos(2.3 * t + 2 * phase),
                                                 0.015 * std::sin(1.7 * t + 1.3 * phase)}});
    }
    const double across = 0.12 * std::sin(0.9 * t), along = 0.25 * std::sin(0.37 * t), h = 1.0 / std::sqrt(2.0);
    const Vec3 x{{0.5 + h * (along + across), 0.5 + h * (along - across), 0.088 + 0.01 * std::sin(2.9 * t)}};
    sim.particles().position[0] = x;
    sim.contacts().refresh(sim.particles(), w);
    sim.particles().clear_forces();
    sim.contacts().compute_forces(sim.particles(), w, StepContext{.dt = sim.dt()});
    const auto [count, overlaps] = mesh_contacts_by_the_rule(w, x, r);
    ASSERT_EQ(sim.contacts().stats().wall_contacts, count) << "step " << step;
    ASSERT_NEAR(w.load(0).normal_force + w.load(1).normal_force, kn * overlaps, 1e-9 * kn * r) << "step " << step;
    touching += count > 0;
    near_the_edge += count > 0 && std::abs(across) < 0.08;
  }
  EXPECT_GT(touching, 4000u);
  EXPECT_GT(near_the_edge, 2000u);
  EXPECT_GT(sim.contacts().stats().patches, 10u);  // the lists' life used up, again and again
}

TEST(MeshContacts, ACertificateCarriedByAPatchKeepsOnlyWhatIsLeftOfIt) {
  // Sphere B (r = 0.1) rests on triangle F of a square folded into a ridge, 3 mm from the edge
  // F shares with G: G's closest point is on that edge, held by F's face contact (certified).
  // B moves 1.8 mm towards the edge; sphere A, far away, moves past its skin and is patched,
  // which carries B's certificate over (B's own row is not patched: it moved less than its
  // patch threshold). B then moves 1.8 mm more, 0.6 mm past the edge's line: now the closest
  // point of both triangles is on the edge, one contact whose load they share. Fails if the
  // carried certificate kept its first margin (G then cleared: F takes the whole load).
  Simulation<3> sim{SimulationSettings<3>{}};
  auto& w = sim.walls();
  const NodeId a = w.add_node(Vec3{{0, 0, 0}}), b = w.add_node(Vec3{{1, 0, 0}});
  const NodeId c = w.add_node(Vec3{{1, 1, 0}}), d = w.add_node(Vec3{{0, 1, -0.05}});  // G falls away (a ridge)
  w.add_piece({a, c, b});  // F (y < x), outward -z: the particles at z > 0
  w.add_piece({a, d, c});  // G (y > x)
  const double r = 0.1, m0 = 0.003;
  const Vec3 across = Vec3{{1, -1, 0}} / std::sqrt(2.0);  // from the edge into F
  auto centre = [&](double from_edge) { return Vec3{{0.5, 0.5, 0.09}} + from_edge * across; };
  sim.particles().add(0, centre(m0), r, 2650.0);
  sim.particles().add(1, Vec3{{5, 5, 1}}, r, 2650.0);
  sim.initialize();
  const double kn = sim.contacts().settings().wall[0].kn;
  const std::size_t b_slot = sim.particles().position[0] == centre(m0) ? 0 : 1, a_slot = 1 - b_slot;
  auto pass = [&] {
    sim.contacts().refresh(sim.particles(), w);
    sim.particles().clear_forces();
    sim.contacts().compute_forces(sim.particles(), w, StepContext{.dt = sim.dt()});
    return mesh_contacts_by_the_rule(w, sim.particles().position[b_slot], r);
  };
  auto check = [&](const char* when) {
    const auto [count, overlaps] = pass();
    EXPECT_EQ(sim.contacts().stats().wall_contacts, count) << when;
    EXPECT_NEAR(w.load(0).normal_force + w.load(1).normal_force, kn * overlaps, 1e-9 * kn * r) << when;
    return count;
  };
  EXPECT_EQ(check("listed"), 1u);
  const std::size_t rebuilds = sim.contacts().stats().rebuilds, patches = sim.contacts().stats().patches;
  sim.particles().position[b_slot] = centre(0.4 * m0);
  check("towards the edge");
  sim.particles().position[a_slot][0] += 0.05;
  check("A patched");
  EXPECT_EQ(sim.contacts().stats().patches, patches + 1);
  sim.particles().position[b_slot] = centre(-0.2 * m0);
  EXPECT_EQ(check("past the edge's line"), 1u);
  EXPECT_GT(w.load(1).normal_force, 0.0);
  EXPECT_EQ(w.load(0).normal_force, w.load(1).normal_force);  // (split in halves)
  EXPECT_EQ(sim.contacts().stats().rebuilds, rebuilds);
  EXPECT_EQ(sim.contacts().stats().patches, patches + 1);
}

TEST(SharedEdge, AFaceContactDoesNotHideTheNeighboursOtherEdge) {
  // Triangles A = (c, d, a) and B = (c, a, b) share edge c-a; B's angle at c is 120 degrees and
  // A's 175. A centre 0.05 from c at 170 degrees, 0.05 above the plane, lies over A's face and
  // past both of B's edge lines at c: B's closest point is on its edge c-b, which A does not
  // hold. Both contacts count, whatever the order of B's nodes.
  const double deg = kPi / 180.0;
  const Vec3 c{{0, 0, 0}}, a{{1, 0, 0}}, b{{std::cos(-120 * deg), std::sin(-120 * deg), 0}};
  const Vec3 d{{std::cos(175 * deg), std::sin(175 * deg), 0}};
  const Vec3 x{{0.05 * std::cos(170 * deg), 0.05 * std::sin(170 * deg), 0.05}};
  for (int rotation = 0; rotation < 3; ++rotation) {
    Simulation<3> sim{SimulationSettings<3>{}};
    auto& w = sim.walls();
    const NodeId nc = w.add_node(c), na = w.add_node(a), nb = w.add_node(b), nd = w.add_node(d);
    w.add_piece({nc, nd, na});  // outward -z: the particles at z > 0
    const std::array<NodeId, 3> tri{nc, na, nb};
    w.add_piece({tri[static_cast<std::size_t>(rotation)], tri[static_cast<std::size_t>((rotation + 1) % 3)],
                 tri[static_cast<std::size_t>((rotation + 2) % 3)]});
    sim.particles().add(0, x, 0.1, 2650.0);
    sim.initialize();
    sim.contacts().update(sim.particles(), sim.walls());
    sim.particles().clear_forces();
    sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
    const double kn = sim.contacts().settings().wall[0].kn;
    EXPECT_EQ(sim.contacts().stats().wall_contacts, 2u) << "rotation " << rotation;
    EXPECT_NEAR(w.load(0).normal_force, kn * 0.05, 1e-9 * kn) << "rotation " << rotation;
    const auto [count, overlaps] = mesh_contacts_by_the_rule(w, x, 0.1);
    EXPECT_EQ(count, 2u);
    EXPECT_NEAR(w.load(1).normal_force, kn * (overlaps - 0.05), 1e-9 * kn) << "rotation " << rotation;
    EXPECT_GT(w.load(1).normal_force, 0.0);
  }
}

TEST(SharedVertex, TwoDimensionalChainNodePushesOnceAndSplitsTheLoad) {
  Simulation<2> sim{SimulationSettings<2>{}};
  auto& w = sim.walls();
  const NodeId a = w.add_node(Vec2{{0, 0}}), b = w.add_node(Vec2{{1, 0}}), c = w.add_node(Vec2{{1, 1}});
  w.add_piece({a, b});
  w.add_piece({b, c});
  sim.particles().add(0, Vec2{{1.05, -0.05}}, 0.1, 2650.0);  // outside the convex corner at b
  sim.initialize();
  sim.contacts().update(sim.particles(), sim.walls());
  sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
  const double kn = sim.contacts().settings().wall[0].kn, dist = std::sqrt(2.0) * 0.05;
  EXPECT_EQ(sim.contacts().stats().wall_contacts, 1u);
  EXPECT_NEAR(norm(sim.particles().force[0]), kn * (0.1 - dist), 1e-9 * kn);
  EXPECT_NEAR(sim.walls().load(0).normal_force, sim.walls().load(1).normal_force, 1e-12 * kn);
}

TEST(MovingTriangle, ContactVelocityIsInterpolatedFromTheNodes) {
  Walls<3> w;
  const NodeId a = w.add_node(A), b = w.add_node(B), c = w.add_node(C);
  const PieceId p = w.add_piece({a, b, c});
  w.node_velocity(b) = Vec3{{0, 0, 3.0}};
  const Vec3 v = w.point_velocity(p, Vec3{{0.5, 0.0, 0.0}});  // midpoint of edge a-b
  EXPECT_NEAR(v[2], 1.5, 1e-15);
  w.advance(0.1);
  EXPECT_NEAR(w.node_position(b)[2], 0.3, 1e-15);
  EXPECT_NEAR(w.max_motion(), 0.3, 1e-15);
}

TEST(BoundedPlane, DiscPlatenTouchesOnlyParticlesAboveIt) {
  Plane<3> pl;
  pl.normal = Vec3{{0, 0, 1}};
  pl.shape = PlaneShape::Disc;
  pl.half_u = 1.0;
  EXPECT_TRUE(plane_distance(pl, Vec3{{0.5, 0.5, 0.1}}).inside);
  EXPECT_FALSE(plane_distance(pl, Vec3{{0.9, 0.9, 0.1}}).inside);
  EXPECT_NEAR(plane_distance(pl, Vec3{{0.9, 0.9, 0.1}}).distance, 0.1, 1e-15);
}

TEST(MeshContacts, ASphereBroughtWithinReachBetweenRebuildsByTheNodesItsMotionOrItsGrowthTouches) {
  // The pass skips a mesh entry while the gap it had at the build is larger than the sphere's
  // displacement, its growth and the nodes' motion since then. Each of the three closes a gap
  // of 0.4 skin by 0.45 skin here, within the skin (no rebuild): the sphere must touch by
  // 0.05 skin, whichever of them moved. The nodes' motion is counted per piece: a triangle far
  // away, which does not move, comes first (a bound read for the wrong piece skips the entry).
  enum class Move { Nodes, Sphere, Growth };
  auto overlap_force = [](Move move) {
    Simulation<3> sim{SimulationSettings<3>{}};
    auto& w = sim.walls();
    w.add_piece({w.add_node(Vec3{{50, 0, 0}}), w.add_node(Vec3{{50, 2, 0}}), w.add_node(Vec3{{52, 0, 0}})});
    const NodeId a = w.add_node(Vec3{{0, 0, 0}}), b = w.add_node(Vec3{{2, 0, 0}}), c = w.add_node(Vec3{{0, 2, 0}});
    w.add_piece({a, c, b});  // outward -z: the particles at z > 0
    const double r = 0.1, skin = 0.05;
    sim.contacts().settings().skin = skin;
    sim.particles().add(0, Vec3{{0.5, 0.5, r + 0.4 * skin}}, r, 2650.0);
    sim.initialize();
    sim.contacts().update(sim.particles(), sim.walls());
    const double by = 0.45 * skin;
    if (move == Move::Nodes)
      for (NodeId n : {a, b, c}) w.set_node_position(n, w.node_position(n) + Vec3{{0, 0, by}});
    if (move == Move::Sphere) sim.particles().position[0][2] -= by;
    if (move == Move::Growth) sim.particles().radius[0] += by;
    EXPECT_FALSE(sim.contacts().needs_rebuild(sim.particles(), sim.walls()));
    sim.particles().clear_forces();
    sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
    EXPECT_EQ(sim.contacts().stats().wall_contacts, 1u);
    return sim.particles().force[0][2] / (sim.contacts().settings().wall[0].kn * skin);
  };
  EXPECT_NEAR(overlap_force(Move::Nodes), 0.05, 1e-9);
  EXPECT_NEAR(overlap_force(Move::Sphere), 0.05, 1e-9);
  EXPECT_NEAR(overlap_force(Move::Growth), 0.05, 1e-9);
}

TEST(MeshContacts, ARowInOrderOfGapsEndsOnlyWhereNoWallCanHaveClosedTheRest) {
  // A meshed row's entries are in order of their gaps, and the pass ends the row at the first
  // entry past the last one with a history that the mesh's largest motion cannot have closed.
  // Here the first entry touches (the floor, 0.2 skin deep) and the second had a gap of 0.4
  // skin at the build (a wall beside the sphere); the wall's nodes then close it by 0.45 skin,
  // within the skin: the row must go on to the wall, which touches by 0.05 skin.
  Simulation<3> sim{SimulationSettings<3>{}};
  auto& w = sim.walls();
  const double r = 0.1, skin = 0.05, x_wall = 0.5 + r + 0.4 * skin;
  w.add_piece({w.add_node(Vec3{{0, 0, 0}}), w.add_node(Vec3{{0, 2, 0}}), w.add_node(Vec3{{2, 0, 0}})});  // outward -z
  const NodeId p = w.add_node(Vec3{{x_wall, 0, -1}}), q = w.add_node(Vec3{{x_wall, 2, -1}}),
               t = w.add_node(Vec3{{x_wall, 0, 2}});
  w.add_piece({p, q, t});  // outward +x: the sphere at x < x_wall is inside
  sim.contacts().settings().skin = skin;
  sim.particles().add(0, Vec3{{0.5, 0.5, r - 0.2 * skin}}, r, 2650.0);
  sim.initialize();
  sim.contacts().update(sim.particles(), sim.walls());
  auto pass = [&] {
    sim.particles().clear_forces();
    sim.contacts().compute_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
    return sim.particles().force[0] / (sim.contacts().settings().wall[0].kn * skin);
  };
  Vec3 f = pass();
  EXPECT_EQ(sim.contacts().stats().wall_contacts, 1u);
  EXPECT_NEAR(f[2], 0.2, 1e-9);
  EXPECT_NEAR(f[0], 0.0, 1e-12);
  for (NodeId n : {p, q, t}) w.set_node_position(n, w.node_position(n) - Vec3{{0.45 * skin, 0, 0}});
  EXPECT_FALSE(sim.contacts().needs_rebuild(sim.particles(), sim.walls()));
  f = pass();
  EXPECT_EQ(sim.contacts().stats().wall_contacts, 2u);
  EXPECT_NEAR(f[2], 0.2, 1e-9);
  EXPECT_NEAR(f[0], -0.05, 1e-9);
}

}  // namespace
}  // namespace flexdem
