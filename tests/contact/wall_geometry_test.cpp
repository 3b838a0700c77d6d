// Particle against triangles and segments: faces, edges, vertices, shared features.
#include <gtest/gtest.h>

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

}  // namespace
}  // namespace flexdem
