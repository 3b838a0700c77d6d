// The 3D flexible boundary (WRA / WSA): mesh, servo, node velocities, protruding rings,
// closed-surface volume and containment.
#include "boundary/flexible_mesh.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <set>

#include "engine/simulation.hpp"

namespace flexdem {
namespace {

constexpr double kR = 25.0;    // [m] cylinder radius (paper scale)
constexpr double kH = 100.0;   // [m] specimen height
constexpr double kDt = 1e-4;   // [s]

ServoSettings servo_settings() {
  ServoSettings s;
  s.target_pa = 2e5;
  s.relaxation = 0.5;
  s.d50 = 2.0;
  s.kn_wall = 1.2e7;
  return s;
}

double no_contact_speed() {
  const ServoSettings s = servo_settings();
  return s.relaxation * s.d50 * s.d50 * s.target_pa / (s.kn_wall * kDt);
}

/// Volume of the closed surface of a freshly built mesh: every wall ring is an antiprism
/// between two regular N-gons turned by pi/N; prismatoid formula V = h/6 (A0 + A1 + 4 Am),
/// mid-section a regular 2N-gon of radius R cos(pi/2N): V = H N R^2 sin(pi/N) (1 + 2 cos(pi/N)) / 3.
double antiprism_volume(int np, double r, double h) {
  const double a = kPi / np;
  return h * np * r * r * std::sin(a) * (1.0 + 2.0 * std::cos(a)) / 3.0;
}
double prism_volume(int np, double r, double h) { return 0.5 * np * r * r * std::sin(2.0 * kPi / np) * h; }

struct Rig {
  Walls<3> walls;
  PlatenIds<3> platens;
  ParticleStore<3> particles;
  FlexibleMesh mesh;

  explicit Rig(FlexibleMeshSpec spec, double h = kH) : mesh(make(spec, h)) {}

  FlexibleMesh make(FlexibleMeshSpec spec, double h) {
    platens.bottom = walls.add_plane(Plane<3>{.point = Vec3{{0, 0, 0}}, .normal = Vec3{{0, 0, 1}}});
    platens.top = walls.add_plane(Plane<3>{.point = Vec3{{0, 0, h}}, .normal = Vec3{{0, 0, -1}}});
    if (spec.radius_m == 0.0) spec.radius_m = kR;
    return FlexibleMesh::build(walls, spec, platens, servo_settings());
  }
  void control(std::uint64_t step = 0) { mesh.control(walls, StepContext{.dt = kDt, .index = step}); }
  void after_move(std::uint64_t step = 0) { mesh.after_move(walls, StepContext{.dt = kDt, .index = step}); }
  std::size_t active_triangles() const {
    std::size_t n = 0;
    for (PieceId t : mesh.triangles()) n += walls.piece(t).active ? 1 : 0;
    return n;
  }
};

FlexibleMeshSpec paper_spec() {
  FlexibleMeshSpec s;
  s.layers = 15;
  s.nodes_per_ring = 30;
  s.radius_m = kR;
  return s;
}

TEST(FlexibleMesh, BuildGivesTheModeThreeMeshWithOutwardNormalsAndTheAreaLoss) {
  Rig rig(paper_spec());
  const auto& m = rig.mesh;
  EXPECT_EQ(m.nodes().size(), 30u * 16u);
  EXPECT_EQ(m.triangles().size(), 2u * 30u * 15u);
  EXPECT_EQ(rig.walls.node_count(), 480u);
  EXPECT_EQ(rig.walls.piece_count(), 2u + 900u);
  EXPECT_EQ(m.kind(), "wra");
  EXPECT_EQ(m.bottom_ring(), 0);
  EXPECT_EQ(m.top_ring(), 15);
  for (std::size_t t = 0; t < m.triangles().size(); ++t) {
    const Piece<3>& p = rig.walls.piece(m.triangles()[t]);
    EXPECT_EQ(p.kind, PieceKind::Triangle);
    EXPECT_EQ(p.group, 2);
    const Vec3& a = rig.walls.node_position(p.nodes[0]);
    const Vec3& b = rig.walls.node_position(p.nodes[1]);
    const Vec3& c = rig.walls.node_position(p.nodes[2]);
    const Vec3 n = cross(b - a, c - a);
    const Vec3 g = (a + b + c) / 3.0;
    EXPECT_GT(n[0] * g[0] + n[1] * g[1], 0.0) << "triangle " << t;
  }
  // Nodes on the cylinder, rings staggered by half a step, vertex rings on the platens.
  const Vec3& x10 = rig.walls.node_position(m.node(1, 0));
  EXPECT_NEAR(std::atan2(x10[1], x10[0]), kPi / 30.0, 1e-14);
  EXPECT_NEAR(std::hypot(x10[0], x10[1]), kR, 1e-12);
  EXPECT_NEAR(x10[2], kH / 15.0, 1e-12);
  EXPECT_DOUBLE_EQ(rig.walls.node_position(m.node(15, 7))[2], kH);
  EXPECT_DOUBLE_EQ(rig.walls.node_position(m.node(0, 7))[2], 0.0);

  EXPECT_NEAR(FlexibleMesh::area_loss(30), 0.00730, 1e-4);
  EXPECT_NEAR(FlexibleMesh::area_loss(20), 0.01640, 1e-4);
  EXPECT_NEAR(FlexibleMesh::area_loss(30), 1.0 - 30.0 / (2 * kPi) * std::sin(2 * kPi / 30.0), 1e-15);
  // The frustum area of a straight ring is the cylinder band 2 pi R h (Eq. 17); the triangles'
  // own area is smaller by the inscribed-polygon factor (0.998 at N_p = 30, SPEC).
  const double band = 2.0 * kPi * kR * kH / 15.0;
  EXPECT_NEAR(m.ring_area(rig.walls, 4), band, 1e-9 * band);
  EXPECT_NEAR(m.area(rig.walls), 2.0 * kPi * kR * kH, 1e-9 * kH * kR);
  double tri_area = 0.0;
  for (std::size_t t = 60; t < 120; ++t) tri_area += m.triangle_areas()[t];
  EXPECT_NEAR(tri_area / band, 0.998, 5e-4);
}

TEST(FlexibleMesh, EnclosedVolumeIsTheExactClosedSurfaceVolumeAndContainsSeesTheAxis) {
  Rig rig(paper_spec());
  const double v = rig.mesh.enclosed_volume(rig.walls);
  // Staggered rings make every wall ring an antiprism, not a prism: the exact value is the
  // prismatoid one, 0.18 % above the inscribed prism (N_p / 2) R^2 sin(2 pi / N_p) H at N_p = 30.
  EXPECT_NEAR(v, antiprism_volume(30, kR, kH), 1e-9 * v);
  const double prism = prism_volume(30, kR, kH);
  EXPECT_NEAR(v / prism - 1.0, (1.0 + 2.0 * std::cos(kPi / 30)) / (3.0 * std::cos(kPi / 30)) - 1.0, 1e-9);
  EXPECT_NEAR(v / prism, 1.00184, 1e-5);
  // A coarse mesh tells the prism from the antiprism clearly: 8-gon, 1.7 % apart.
  FlexibleMeshSpec coarse = paper_spec();
  coarse.nodes_per_ring = 8;
  coarse.layers = 3;
  Rig rc(coarse);
  EXPECT_NEAR(rc.mesh.enclosed_volume(rc.walls), antiprism_volume(8, kR, kH), 1e-9 * prism);

  EXPECT_TRUE(rig.mesh.contains(rig.walls, Vec3{{0, 0, 0.5 * kH}}));
  EXPECT_TRUE(rig.mesh.contains(rig.walls, Vec3{{0.9 * kR, 0.0, 0.3 * kH}}));
  EXPECT_FALSE(rig.mesh.contains(rig.walls, Vec3{{1.1 * kR, 0.0, 0.5 * kH}}));
  EXPECT_FALSE(rig.mesh.contains(rig.walls, Vec3{{0.0, 1.1 * kR, 0.5 * kH}}));
  // Outside the cap planes.
  EXPECT_FALSE(rig.mesh.contains(rig.walls, Vec3{{0, 0, kH + 0.01}}));
  EXPECT_FALSE(rig.mesh.contains(rig.walls, Vec3{{0, 0, -0.01}}));
}

TEST(FlexibleMesh, WithoutContactsInteriorNodesMoveInwardInTheirAxialPlaneAtTheEq19Speed) {
  Rig rig(paper_spec());
  rig.walls.plane_of(rig.platens.top).velocity = Vec3{{0, 0, -0.01}};
  rig.control();
  const double v0 = no_contact_speed();
  for (double v : rig.mesh.triangle_velocities()) EXPECT_DOUBLE_EQ(v, -v0);
  EXPECT_EQ(rig.mesh.inverted_pieces, 0u);
  EXPECT_EQ(rig.mesh.clamped_steps, 0u);

  // Exact: each normal is (h e_r -+ delta e_z)/L, delta = R (1 - cos(pi/N)) the chord sag, and
  // 4 of the 6 are turned by pi/N from the node's radial direction, so
  // |v| = v0 (h/L) (1 + 2 cos(pi/N)) / 3 = 0.9962 v0 here (not exactly v0: the 6 normals
  // average to a vector slightly shorter than 1).
  const double h = kH / 15.0, c = std::cos(kPi / 30.0), delta = kR * (1.0 - c);
  const double expect = v0 * h / std::hypot(h, delta) * (1.0 + 2.0 * c) / 3.0;
  for (int k : {1, 6, 7, 14}) {
    for (int j = 0; j < 30; ++j) {
      const Vec3& x = rig.walls.node_position(rig.mesh.node(k, j));
      const Vec3& v = rig.walls.node_velocity(rig.mesh.node(k, j));
      const double rx = x[0] / kR, ry = x[1] / kR;
      const double vr = v[0] * rx + v[1] * ry;       // radial component
      const double vt = -v[0] * ry + v[1] * rx;      // tangential component
      EXPECT_LT(vr, 0.0);
      EXPECT_NEAR(vt, 0.0, 1e-9 * v0) << k << "," << j;
      EXPECT_NEAR(v[2], 0.0, 1e-9 * v0) << k << "," << j;
      EXPECT_NEAR(norm(v), expect, 1e-9 * v0) << k << "," << j;
      EXPECT_NEAR(norm(v) / v0, 1.0, 0.01);
    }
  }
  // Vertex rings: the platen's axial velocity, the horizontal part of their 3 triangles (Eq. 23).
  for (int j = 0; j < 30; ++j) {
    const Vec3& vt = rig.walls.node_velocity(rig.mesh.node(15, j));
    const Vec3& vb = rig.walls.node_velocity(rig.mesh.node(0, j));
    EXPECT_DOUBLE_EQ(vt[2], -0.01);
    EXPECT_DOUBLE_EQ(vb[2], 0.0);
    EXPECT_NEAR(std::hypot(vt[0], vt[1]), expect, 1e-9 * v0);
    EXPECT_NEAR(std::hypot(vb[0], vb[1]), expect, 1e-9 * v0);
  }
}

TEST(FlexibleMesh, AreaWeightsOnAUniformMeshEqualTheConstantOnes) {
  FlexibleMeshSpec s = paper_spec();
  s.weights = NodeWeights::Area;
  Rig ra(s);
  Rig rc(paper_spec());
  ra.control();
  rc.control();
  for (std::size_t i = 0; i < ra.mesh.nodes().size(); ++i) {
    const Vec3 d = ra.walls.node_velocity(ra.mesh.nodes()[i]) - rc.walls.node_velocity(rc.mesh.nodes()[i]);
    EXPECT_NEAR(norm(d), 0.0, 1e-9 * no_contact_speed());
  }
}

TEST(FlexibleMesh, AnOverloadedRingMovesOutwardAtTheServoVelocity) {
  Rig rig(paper_spec());
  const ServoSettings s = servo_settings();
  const double a3 = rig.mesh.ring_area(rig.walls, 3);
  EXPECT_NEAR(a3, 2.0 * kPi * kR * kH / 15.0, 1e-9 * a3);
  const double per_fn = 1.5 * s.target_pa * a3 / 60.0, per_kn = 1e8;  // no clamp: kn_sum = 6e9 N/m
  for (int j = 0; j < 30; ++j) {
    for (PieceId t : {rig.mesh.up(3, j), rig.mesh.down(3, j)}) {
      rig.walls.load(t).normal_force = per_fn;
      rig.walls.load(t).kn_sum = per_kn;
    }
  }
  EXPECT_NEAR(rig.mesh.ring_pressure(rig.walls, 3), 1.5 * s.target_pa, 1e-9 * s.target_pa);
  rig.control();
  const ServoOutput want = servo_velocity<3>(s, 60.0 * per_fn / a3, a3, 60.0 * per_kn, kDt);
  EXPECT_FALSE(want.clamped);
  EXPECT_GT(want.velocity, 0.0);
  const double vr = 0.5 * a3 / (60.0 * per_kn * kDt) * 0.5 * s.target_pa;  // Eq. 16 by hand
  EXPECT_NEAR(want.velocity, vr, 1e-12 * vr);
  for (std::size_t t = 3 * 60; t < 4 * 60; ++t) EXPECT_NEAR(rig.mesh.triangle_velocities()[t], want.velocity, 1e-12 * vr);
  for (std::size_t t = 2 * 60; t < 3 * 60; ++t) EXPECT_DOUBLE_EQ(rig.mesh.triangle_velocities()[t], -no_contact_speed());
  EXPECT_EQ(rig.mesh.clamped_steps, 0u);

  const auto pieces = rig.mesh.pieces(rig.walls, ContactSystem<3>(ContactSettings{}), rig.particles);
  ASSERT_EQ(pieces.size(), 15u);
  EXPECT_EQ(pieces[3].piece, 3u);
  EXPECT_TRUE(pieces[3].in_contact);
  EXPECT_FALSE(pieces[2].in_contact);
  EXPECT_NEAR(pieces[3].pressure, 1.5 * s.target_pa, 1e-9 * s.target_pa);
  EXPECT_NEAR(pieces[3].z_center, 3.5 * kH / 15.0, 1e-12);
  // Total sigma3: all the force on ring 3 over the whole lateral area.
  EXPECT_NEAR(rig.mesh.pressure(rig.walls), 1.5 * s.target_pa / 15.0, 1e-9 * s.target_pa);

  // One weak contact: clamped at the no-contact speed, and counted.
  for (int j = 0; j < 30; ++j)
    for (PieceId t : {rig.mesh.up(3, j), rig.mesh.down(3, j)}) rig.walls.load(t).kn_sum = 1e5;
  rig.control();
  EXPECT_DOUBLE_EQ(rig.mesh.triangle_velocities()[3 * 60], no_contact_speed());
  EXPECT_EQ(rig.mesh.clamped_steps, 1u);
}

TEST(FlexibleMesh, AProtrudingNodePromotesItsWholeRingAndRetiresTheRingBeyond) {
  Rig rig(paper_spec());
  const double h = kH / 15.0;
  // One node of the ring below the top vertex ring lies just below the top; the platen comes down past it.
  {
    const NodeId n = rig.mesh.node(14, 5);
    Vec3 x = rig.walls.node_position(n);
    x[2] = kH - 0.5 * h;
    rig.walls.set_node_position(n, x);
  }
  rig.walls.plane_of(rig.platens.top).point[2] -= 0.6 * h;
  const double zt = kH - 0.6 * h;
  const std::uint64_t version = rig.walls.version();
  rig.after_move(1234);
  EXPECT_EQ(rig.mesh.eliminated_rings, 1u);
  ASSERT_EQ(rig.mesh.events.size(), 1u);
  EXPECT_NE(rig.mesh.events[0].find("1234"), std::string::npos) << rig.mesh.events[0];
  EXPECT_NE(rig.mesh.events[0].find("top"), std::string::npos) << rig.mesh.events[0];
  EXPECT_GT(rig.walls.version(), version);
  EXPECT_EQ(rig.mesh.top_ring(), 14);
  EXPECT_EQ(rig.mesh.active_wall_rings(), 14);
  EXPECT_EQ(rig.active_triangles(), 900u - 60u);
  EXPECT_EQ(rig.mesh.active_triangle_count(), 840u);
  for (int j = 0; j < 30; ++j) {
    EXPECT_FALSE(rig.walls.piece(rig.mesh.up(14, j)).active);
    EXPECT_FALSE(rig.walls.piece(rig.mesh.down(14, j)).active);
    const Vec3& x = rig.walls.node_position(rig.mesh.node(14, j));
    EXPECT_EQ(x[2], zt);
    EXPECT_NEAR(std::hypot(x[0], x[1]), kR, 1e-12);  // horizontal position kept
  }
  // Still a closed surface: its volume is the antiprism stack of the new height.
  const double v = rig.mesh.enclosed_volume(rig.walls);
  EXPECT_NEAR(v, antiprism_volume(30, kR, zt), 1e-9 * v);
  EXPECT_NEAR(v / prism_volume(30, kR, zt), 1.0, 0.02);
  EXPECT_EQ(rig.mesh.profile(rig.walls).size(), 15u);
  EXPECT_TRUE(rig.mesh.contains(rig.walls, Vec3{{0, 0, zt - 0.01}}));
  EXPECT_FALSE(rig.mesh.contains(rig.walls, Vec3{{0, 0, zt + 0.01}}));

  // The new vertex ring rides on the platen and has only its 3 triangles left.
  rig.walls.plane_of(rig.platens.top).velocity = Vec3{{0, 0, -0.01}};
  rig.control();
  for (int j = 0; j < 30; ++j) {
    EXPECT_DOUBLE_EQ(rig.walls.node_velocity(rig.mesh.node(14, j))[2], -0.01);
    EXPECT_EQ(norm(rig.walls.node_velocity(rig.mesh.node(15, j))), 0.0);  // retired ring at rest
  }
  rig.walls.advance(kDt);
  rig.after_move(1235);
  EXPECT_EQ(rig.mesh.eliminated_rings, 1u);
  for (int j = 0; j < 30; ++j) EXPECT_EQ(rig.walls.node_position(rig.mesh.node(14, j))[2], zt - 0.01 * kDt);
}

TEST(FlexibleMesh, WithAPromotionGapARingIsPromotedBeforeItCrossesThePlaten) {
  for (double gap : {0.0, 1.0}) {
    FlexibleMeshSpec s = paper_spec();
    s.promote_gap = gap;
    Rig rig(s);
    const double z14 = rig.walls.node_position(rig.mesh.node(14, 0))[2];
    rig.walls.plane_of(rig.platens.top).point[2] = z14 + 0.5;  // half a metre above node ring 14
    rig.after_move(3);
    EXPECT_EQ(rig.mesh.top_ring(), gap > 0.0 ? 14 : 15);
    if (gap > 0.0) {
      for (int j = 0; j < 30; ++j) EXPECT_EQ(rig.walls.node_position(rig.mesh.node(14, j))[2], z14 + 0.5);
    }
  }
}

TEST(FlexibleMesh, PromotionAtTheBottomAndNeverPastTheLastWallRing) {
  FlexibleMeshSpec s = paper_spec();
  s.layers = 3;
  Rig rig(s);
  const double h = kH / 3.0;
  rig.walls.plane_of(rig.platens.bottom).point[2] += 1.2 * h;  // past node ring 1 (z = h)
  rig.after_move(7);
  EXPECT_EQ(rig.mesh.bottom_ring(), 1);
  EXPECT_EQ(rig.mesh.eliminated_rings, 1u);
  EXPECT_NE(rig.mesh.events.back().find("bottom"), std::string::npos);
  for (int j = 0; j < 30; ++j) EXPECT_EQ(rig.walls.node_position(rig.mesh.node(1, j))[2], 1.2 * h);
  // Both platens past the two remaining interior rings: one wall ring is always kept.
  rig.walls.plane_of(rig.platens.bottom).point[2] = 2.5 * h;
  rig.walls.plane_of(rig.platens.top).point[2] = 2.6 * h;
  rig.after_move(8);
  EXPECT_EQ(rig.mesh.active_wall_rings(), 1);
  EXPECT_EQ(rig.active_triangles(), 60u);
  EXPECT_EQ(rig.mesh.eliminated_rings, 2u);
  EXPECT_EQ(rig.mesh.top_ring() - rig.mesh.bottom_ring(), 1);
}

TEST(FlexibleMesh, WsaServoesEveryTriangleWithItsHeronArea) {
  FlexibleMeshSpec s = paper_spec();
  s.servo = MeshServo::Triangle;
  Rig rig(s);
  EXPECT_EQ(rig.mesh.kind(), "wsa");
  EXPECT_DOUBLE_EQ(FlexibleMesh::heron_area(Vec3{{0, 0, 0}}, Vec3{{3, 0, 0}}, Vec3{{0, 4, 0}}), 6.0);
  EXPECT_NEAR(FlexibleMesh::heron_area(Vec3{{0, 0, 0}}, Vec3{{1, 0, 0}}, Vec3{{0.5, std::sqrt(3.0) / 2, 0}}),
              std::sqrt(3.0) / 4, 1e-15);
  // A mesh triangle: base chord 2 R sin(pi/N), height sqrt(h^2 + sag^2).
  const double h = kH / 15.0, sag = kR * (1 - std::cos(kPi / 30)), chord = 2 * kR * std::sin(kPi / 30);
  const std::size_t t = 4 * 60 + 7;  // Up(4, 7)
  const auto& tn = rig.mesh.triangle_nodes(t);
  const auto pos = [&](std::uint32_t ln) { return rig.walls.node_position(rig.mesh.nodes()[ln]); };
  const double s_heron = FlexibleMesh::heron_area(pos(tn[0]), pos(tn[1]), pos(tn[2]));
  EXPECT_NEAR(s_heron, 0.5 * chord * std::hypot(h, sag), 1e-9 * s_heron);

  const ServoSettings sv = servo_settings();
  const PieceId pid = rig.mesh.triangles()[t];
  rig.walls.load(pid).normal_force = 0.8 * sv.target_pa * s_heron;
  rig.walls.load(pid).kn_sum = 5e7;
  rig.control();
  const ServoOutput want = servo_velocity<3>(sv, 0.8 * sv.target_pa, s_heron, 5e7, kDt);
  EXPECT_LT(want.velocity, 0.0);
  EXPECT_FALSE(want.clamped);
  EXPECT_NEAR(rig.mesh.triangle_velocities()[t], want.velocity, 1e-12 * std::abs(want.velocity));
  EXPECT_DOUBLE_EQ(rig.mesh.triangle_velocities()[t + 1], -no_contact_speed());

  const auto pieces = rig.mesh.pieces(rig.walls, ContactSystem<3>(ContactSettings{}), rig.particles);
  ASSERT_EQ(pieces.size(), 900u);
  EXPECT_EQ(pieces[t].piece, t);
  EXPECT_TRUE(pieces[t].in_contact);
  EXPECT_NEAR(pieces[t].pressure, 0.8 * sv.target_pa, 1e-9 * sv.target_pa);
  EXPECT_NEAR(pieces[t].z_center, 4 * h + h / 3.0, 1e-9);
  EXPECT_FALSE(pieces[t + 1].in_contact);
  double tri_sum = 0.0;
  for (std::size_t q = 0; q < 900; ++q) tri_sum += rig.mesh.triangle_areas()[q];
  EXPECT_NEAR(rig.mesh.area(rig.walls), tri_sum, 1e-9 * tri_sum);
}

/// The local triangles that touch local node ln.
std::vector<std::size_t> triangles_at(const FlexibleMesh& m, std::uint32_t ln) {
  std::vector<std::size_t> out;
  for (std::size_t t = 0; t < m.triangles().size(); ++t)
    for (std::uint32_t q : m.triangle_nodes(t))
      if (q == ln) out.push_back(t);
  return out;
}

/// Velocity of interior node (7, 3) when its six triangles carry pressures whose plain mean
/// is sigma_tar but whose contact stiffnesses differ (the soft ones below the target).
Vec3 node_velocity_with_uneven_triangles(bool stabilised) {
  FlexibleMeshSpec s = paper_spec();
  s.servo = MeshServo::Triangle;
  s.project_normal = stabilised;
  s.stiffness_weights = stabilised;
  Rig rig(s);
  const ServoSettings sv = servo_settings();
  const auto ln = static_cast<std::uint32_t>(7 * 30 + 3);
  const auto tris = triangles_at(rig.mesh, ln);
  EXPECT_EQ(tris.size(), 6u);
  const double dp[6] = {-0.02, -0.02, -0.02, 0.02, 0.02, 0.02};    // of sigma_tar, mean 0
  const double kn[6] = {1.2e7, 1.2e7, 1.2e7, 6e7, 6e7, 6e7};      // 1 contact vs 5
  for (std::size_t q = 0; q < 6; ++q) {
    const auto& tn = rig.mesh.triangle_nodes(tris[q]);
    const auto pos = [&](std::uint32_t l) { return rig.walls.node_position(rig.mesh.nodes()[l]); };
    const double area = FlexibleMesh::heron_area(pos(tn[0]), pos(tn[1]), pos(tn[2]));
    PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[tris[q]]);
    l.normal_force = (1.0 + dp[q]) * sv.target_pa * area;
    l.kn_sum = kn[q];
  }
  rig.control();
  return rig.walls.node_velocity(rig.mesh.node(7, 3));
}

TEST(FlexibleMesh, WsaStiffnessWeightsPutANodeAtRestWhereThePlainMeanPressureIsTheTarget) {
  // Eq. A1 gains S / sum kn: with 1/6 weights the soft (under-pressured) triangles win and
  // the node moves inward although the mean pressure around it is sigma_tar.
  const Vec3 paper = node_velocity_with_uneven_triangles(false);
  const Vec3 stabilised = node_velocity_with_uneven_triangles(true);
  const Vec3 radial{{std::cos(2 * kPi * (3 + 0.5) / 30), std::sin(2 * kPi * (3 + 0.5) / 30), 0.0}};
  EXPECT_LT(dot(paper, radial), -0.1 * no_contact_speed() * 0.02);
  EXPECT_LT(norm(stabilised), 0.02 * norm(paper));
}

TEST(FlexibleMesh, WsaNodesMoveAlongTheirNormalOnly) {
  // Neighbouring triangles at different speeds: Eq. 20 has an in-surface part (it slides the
  // node along the membrane); the projection keeps the part along the node normal.
  for (bool project : {false, true}) {
    FlexibleMeshSpec s = paper_spec();
    s.servo = MeshServo::Triangle;
    s.project_normal = project;
    Rig rig(s);
    const auto ln = static_cast<std::uint32_t>(5 * 30 + 10);
    const auto tris = triangles_at(rig.mesh, ln);
    const ServoSettings sv = servo_settings();
    PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[tris[0]]);
    l.normal_force = 1.5 * sv.target_pa * rig.mesh.triangle_areas()[tris[0]];
    l.kn_sum = 1e9;  // one overloaded triangle, the other five without contact
    rig.control();
    const Vec3 v = rig.walls.node_velocity(rig.mesh.node(5, 10));
    const Vec3 radial{{std::cos(2 * kPi * (10 + 0.5) / 30), std::sin(2 * kPi * (10 + 0.5) / 30), 0.0}};
    const double in_surface = norm(v - dot(v, radial) * radial);
    if (project)
      EXPECT_LT(in_surface, 1e-12 * norm(v));
    else
      EXPECT_GT(in_surface, 1e-3 * norm(v));
  }
}

TEST(FlexibleMesh, TheOverlapGuardStopsANodeFromPushingAParticleThrough) {
  // A particle touching the mesh only at node (6, j): each of the six triangles carries 1/6 of
  // its load and reads a low pressure, so the node would keep moving inward. Node by node (the
  // vector area as the normal) and in lanes (the node's own radius), at j = 23 also where a
  // ring's last lanes overlap the ones before (nodes 22 and 23 found twice, counted once).
  for (const int j : {4, 23})
    for (const bool radial_nodes : {false, true})
      for (double overlap : {0.2, 0.6}) {
        FlexibleMeshSpec s = paper_spec();
        s.servo = MeshServo::Triangle;
        s.overlap_guard = 0.5;
        s.radial_nodes = radial_nodes;
        Rig rig(s);
        const ServoSettings sv = servo_settings();
        for (std::size_t t : triangles_at(rig.mesh, static_cast<std::uint32_t>(6 * 30 + j))) {
          PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[t]);
          l.normal_force = 0.1 * sv.target_pa * rig.mesh.triangle_areas()[t];
          l.kn_sum = 2e6;
          l.max_overlap = overlap;
        }
        rig.control();
        const Vec3 v = rig.walls.node_velocity(rig.mesh.node(6, j));
        const Vec3 radial{{std::cos(2 * kPi * j / 30), std::sin(2 * kPi * j / 30), 0.0}};
        SCOPED_TRACE(::testing::Message() << "node (6, " << j << "), radial nodes " << radial_nodes);
        if (overlap < 0.5) {
          EXPECT_LT(dot(v, radial), 0.0);
          EXPECT_EQ(rig.mesh.guarded_steps, 0u);
        } else {
          EXPECT_EQ(norm(v), 0.0);
          EXPECT_EQ(rig.mesh.guarded_steps, 7u);  // the node and its six neighbours (same triangles)
        }
      }
}

TEST(FlexibleMesh, ANodeStaysWithinTheOffsetLimitOfItsNeighboursAndNeverGoesInAgainstTheGuard) {
  // Node (5, 10) put `out` metres outside the mean radius of its six neighbours. Overloaded,
  // Eq. 20 drives it further out and a 2 m limit holds it at 2 m; unloaded it goes inward
  // untouched by the limit; past the limit but held by the guard (a deep contact), it stays.
  enum class Load { Over, None, HeldByGuard };
  for (double limit : {0.0, 2.0}) {
    for (Load load : {Load::Over, Load::None, Load::HeldByGuard}) {
      FlexibleMeshSpec s = paper_spec();
      s.servo = MeshServo::Triangle;
      s.project_normal = true;
      s.node_offset = limit;
      s.overlap_guard = 0.5;
      Rig rig(s);
      const auto ln = static_cast<std::uint32_t>(5 * 30 + 10);
      std::set<std::uint32_t> around;
      for (std::size_t t : triangles_at(rig.mesh, ln))
        for (std::uint32_t q : rig.mesh.triangle_nodes(t))
          if (q != ln) around.insert(q);
      ASSERT_EQ(around.size(), 6u);
      double r_mean = 0.0;
      for (std::uint32_t q : around) {
        const Vec3& x = rig.walls.node_position(rig.mesh.nodes()[q]);
        r_mean += std::hypot(x[0], x[1]) / 6.0;
      }
      const NodeId id = rig.mesh.node(5, 10);
      const Vec3 x0 = rig.walls.node_position(id);
      const Vec3 e = Vec3{{x0[0], x0[1], 0.0}} / std::hypot(x0[0], x0[1]);
      const double out = load == Load::HeldByGuard ? 3.0 : 2.0;
      rig.walls.set_node_position(id, Vec3{{0, 0, x0[2]}} + (r_mean + out) * e);
      const ServoSettings sv = servo_settings();
      for (std::size_t t : triangles_at(rig.mesh, ln)) {
        PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[t]);
        if (load == Load::None) continue;
        l.normal_force = (load == Load::Over ? 3.0 : 0.1) * sv.target_pa * rig.mesh.triangle_areas()[t];
        l.kn_sum = 1e8;
        l.max_overlap = load == Load::HeldByGuard ? 0.8 : 0.1;
      }
      rig.control();
      const double vr = dot(rig.walls.node_velocity(id), e);
      if (load == Load::None) {
        EXPECT_LT(vr, 0.0);
        EXPECT_EQ(rig.mesh.offset_limited_steps, 0u);
      } else if (load == Load::HeldByGuard) {
        EXPECT_EQ(vr, 0.0);  // the limit would pull it in by 1 m; the guard says no
      } else if (limit == 0.0) {
        EXPECT_GT(vr, 0.0);
      } else {
        EXPECT_NEAR(vr, 0.0, 1e-9);
        EXPECT_GE(rig.mesh.offset_limited_steps, 1u);
      }
    }
  }
}

TEST(FlexibleMesh, StabilisedWsaNodeVelocitiesAreTheNodeByNodeFormulasOnARoughLoadedMesh) {
  // Every interior node of a roughened mesh under random loads against the node-by-node
  // formulas written out here (the pass runs most nodes in lanes): Eq. 20 with stiffness
  // weights, along the node's own radius, the clamp at the no-contact speed, the overlap guard
  // and the offset limit. The loads and the roughness make each of those act on some nodes.
  FlexibleMeshSpec s = paper_spec();
  s.servo = MeshServo::Triangle;
  s.project_normal = true;
  s.stiffness_weights = true;
  s.radial_nodes = true;
  s.overlap_guard = 0.5;
  s.node_offset = 0.6;
  Rig rig(s);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (NodeId n : rig.mesh.nodes()) {  // radii within +-1 m (the limit is 0.6 m)
    const Vec3 x = rig.walls.node_position(n);
    const double r = std::hypot(x[0], x[1]);
    rig.walls.set_node_position(n, Vec3{{x[0], x[1], 0.0}} * ((r + 2.0 * u(rng) - 1.0) / r) + Vec3{{0, 0, x[2]}});
  }
  rig.control();  // (the areas of the roughened mesh)
  const ServoSettings sv = servo_settings();
  for (std::size_t t = 0; t < rig.mesh.triangles().size(); ++t) {
    PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[t]);
    const double pick = u(rng);
    l = PieceLoad<3>{};
    if (pick < 0.2) continue;  // no contact: inward at the no-contact speed
    l.normal_force = (0.5 + u(rng)) * sv.target_pa * rig.mesh.triangle_areas()[t];
    const int ring = rig.mesh.ring_of_triangle(t);
    l.kn_sum = (ring == 3 || ring == 4 ? 1e4 : 1e8) * (0.5 + u(rng));  // soft rings: node ring 4 fast, clamped
    l.max_overlap = pick > 0.9 ? 0.8 : 0.1;                // deep ones: the guard
  }
  rig.control();
  const std::uint64_t guarded = rig.mesh.guarded_steps, limited = rig.mesh.offset_limited_steps;
  const double v0 = no_contact_speed();
  std::size_t clamped = 0;
  for (int k = 1; k < 15; ++k)
    for (int j = 0; j < 30; ++j) {
      const auto ln = static_cast<std::uint32_t>(k * 30 + j);
      const auto tris = triangles_at(rig.mesh, ln);
      ASSERT_EQ(tris.size(), 6u);
      Vec3 v{};
      double weight = 0.0, deepest = 0.0;
      std::set<std::uint32_t> around;
      for (std::size_t t : tris) {
        const PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[t]);
        const double area = rig.mesh.triangle_areas()[t];
        const double w = l.kn_sum > 0.0 ? l.kn_sum / area : sv.kn_wall / (sv.d50 * sv.d50);
        v += (w * rig.mesh.triangle_velocities()[t]) * rig.mesh.triangle_normals()[t];
        weight += w;
        deepest = std::max(deepest, l.max_overlap);
        for (std::uint32_t q : rig.mesh.triangle_nodes(t))
          if (q != ln) around.insert(q);
      }
      v *= 1.0 / weight;
      const Vec3 x = rig.walls.node_position(rig.mesh.nodes()[ln]);
      const double r = std::hypot(x[0], x[1]);
      const Vec3 e{{x[0] / r, x[1] / r, 0.0}};
      v = dot(v, e) * e;
      if (norm(v) > v0) {
        v *= v0 / norm(v);
        ++clamped;
      }
      const bool held = deepest > s.overlap_guard;
      if (held && dot(v, e) < 0.0) v = Vec3{};
      double r_mean = 0.0;
      for (std::uint32_t q : around) {
        const Vec3& y = rig.walls.node_position(rig.mesh.nodes()[q]);
        r_mean += std::hypot(y[0], y[1]) / static_cast<double>(around.size());
      }
      const double vr = dot(v, e), lo = (r_mean - s.node_offset - r) / kDt, hi = (r_mean + s.node_offset - r) / kDt;
      double bounded = std::clamp(vr, lo, hi);
      const double cap = std::max(std::abs(vr), v0);
      bounded = std::clamp(bounded, held ? std::min(vr, 0.0) : -cap, cap);
      v += (bounded - vr) * e;
      const Vec3 got = rig.walls.node_velocity(rig.mesh.nodes()[ln]);
      for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(got[c], v[c], 1e-9 * v0) << "node (" << k << ", " << j << ") component " << c;
    }
  EXPECT_GT(clamped, 10u);
  EXPECT_GT(guarded, 10u);
  EXPECT_GT(limited, 10u);
}

/// Vertex node (k, j) put out from the mean radius of its two neighbours in node ring `next`
/// (over its active triangles) by their axial distance from it, one slope of 1, and its
/// triangles overloaded: Eq. 23 drives it further out. e: its outward radial direction.
void overload_vertex_past_the_slope(Rig& rig, int k, int j, int next, Vec3& e) {
  const auto ln = static_cast<std::uint32_t>(k * 30 + j);
  std::set<std::uint32_t> neighbours;
  for (std::size_t t : triangles_at(rig.mesh, ln))
    if (rig.walls.piece(rig.mesh.triangles()[t]).active)
      for (std::uint32_t q : rig.mesh.triangle_nodes(t))
        if (q / 30 == static_cast<std::uint32_t>(next)) neighbours.insert(q);
  ASSERT_EQ(neighbours.size(), 2u);
  double r_next = 0.0, z_next = 0.0;
  for (std::uint32_t q : neighbours) {
    const Vec3& x = rig.walls.node_position(rig.mesh.nodes()[q]);
    r_next += std::hypot(x[0], x[1]) / 2.0, z_next += x[2] / 2.0;
  }
  const NodeId id = rig.mesh.node(k, j);
  const Vec3 x0 = rig.walls.node_position(id);
  e = Vec3{{x0[0], x0[1], 0.0}} / std::hypot(x0[0], x0[1]);
  rig.walls.set_node_position(id, Vec3{{0, 0, x0[2]}} + (r_next + std::abs(z_next - x0[2])) * e);
  const ServoSettings sv = servo_settings();
  for (std::size_t t : triangles_at(rig.mesh, ln)) {
    PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[t]);
    l.normal_force = 3.0 * sv.target_pa * rig.mesh.triangle_areas()[t];
    l.kn_sum = 1e8;
  }
}

TEST(FlexibleMesh, AVertexNodeStaysWithinTheSlopeLimitOfTheNextRing) {
  // Vertex node (0, 3) one ring height (6.67 m) out from the mean of its two neighbours in node
  // ring 1, its triangles overloaded: Eq. 23 drives it further out, a slope of 1 holds it.
  for (double slope : {0.0, 1.0}) {
    FlexibleMeshSpec s = paper_spec();
    s.servo = MeshServo::Triangle;
    s.project_normal = true;
    s.vertex_slope = slope;
    Rig rig(s);
    Vec3 e;
    ASSERT_NO_FATAL_FAILURE(overload_vertex_past_the_slope(rig, 0, 3, 1, e));
    const NodeId id = rig.mesh.node(0, 3);
    rig.control();
    const double vr = dot(rig.walls.node_velocity(id), e);
    if (slope == 0.0) {
      EXPECT_GT(vr, 0.0);
    } else {
      EXPECT_NEAR(vr, 0.0, 1e-9);
      EXPECT_EQ(rig.mesh.offset_limited_steps, 1u);
    }
  }
}

TEST(FlexibleMesh, AfterAPromotionTheNewVertexRingIsHeldAgainstTheRingBelowIt) {
  // As above, at the top after the top wall ring was retired: node (14, 3), now a vertex node,
  // has its neighbours in node ring 13 only (a control step before the promotion found them
  // over ring 15 too: they must be found again).
  FlexibleMeshSpec s = paper_spec();
  s.servo = MeshServo::Triangle;
  s.project_normal = true;
  s.vertex_slope = 1.0;
  Rig rig(s);
  rig.control();
  const double h = kH / 15.0;
  {
    const NodeId n = rig.mesh.node(14, 5);
    Vec3 x = rig.walls.node_position(n);
    x[2] = kH - 0.5 * h;
    rig.walls.set_node_position(n, x);
  }
  rig.walls.plane_of(rig.platens.top).point[2] -= 0.6 * h;
  rig.after_move(1);
  ASSERT_EQ(rig.mesh.top_ring(), 14);
  Vec3 e;
  ASSERT_NO_FATAL_FAILURE(overload_vertex_past_the_slope(rig, 14, 3, 13, e));
  const NodeId id = rig.mesh.node(14, 3);
  const std::uint64_t limited = rig.mesh.offset_limited_steps;
  rig.control(2);
  EXPECT_NEAR(dot(rig.walls.node_velocity(id), e), 0.0, 1e-9);
  EXPECT_EQ(rig.mesh.offset_limited_steps, limited + 1);
}

TEST(FlexibleMesh, InnerRadiusIsTheRingChordsDistanceAndEveryPointWithinIsContained) {
  Rig rig(paper_spec());
  const double want = kR * std::cos(kPi / 30);  // the chords of a node ring; the slanted edges are farther
  EXPECT_NEAR(rig.mesh.inner_radius(rig.walls), want, 1e-8 * kR);
  EXPECT_LT(rig.mesh.inner_radius(rig.walls), want);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double r_in = rig.mesh.inner_radius(rig.walls);
  for (int k = 0; k < 200; ++k) {
    const double r = r_in * std::sqrt(u(rng)), a = 2 * kPi * u(rng), z = kH * (0.001 + 0.998 * u(rng));
    EXPECT_TRUE(rig.mesh.contains(rig.walls, Vec3{{r * std::cos(a), r * std::sin(a), z}}));
  }
  // Just outside a chord's midpoint the exact test says outside: the radius is tight.
  const double mid = 2 * kPi * 0.5 / 30;  // between nodes 0 and 1 of node ring 0 (angle 0, 2 pi / 30)
  EXPECT_FALSE(rig.mesh.contains(rig.walls, Vec3{{1.001 * want * std::cos(mid), 1.001 * want * std::sin(mid), 0.3}}));
}

// The ray's crossings decide inside and outside as the solid angle does, on a rough membrane
// (every node moved radially and axially at random, one pulled far in, one pushed far out so
// that its triangles fold) and for points anywhere around it, some at the nodes' heights and
// angles exactly (rays through edges and vertices: the solid angle decides those). Fails with
// a crossing counted with the wrong sign, or a face whose axial range is misjudged.
TEST(FlexibleMesh, RayCrossingsContainWhatTheSolidAngleContains) {
  Rig rig(paper_spec());
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double h = kH / 15.0;
  for (int k = 1; k < 15; ++k)
    for (int j = 0; j < 30; ++j) {
      const NodeId n = rig.mesh.node(k, j);
      Vec3 x = rig.walls.node_position(n);
      const double f = 1.0 + 0.3 * (u(rng) - 0.5);
      x[0] *= f;
      x[1] *= f;
      x[2] += 0.3 * h * (u(rng) - 0.5);
      rig.walls.set_node_position(n, x);
    }
  {
    Vec3 x = rig.walls.node_position(rig.mesh.node(7, 3));
    x[0] *= 0.4, x[1] *= 0.4;
    rig.walls.set_node_position(rig.mesh.node(7, 3), x);
    Vec3 y = rig.walls.node_position(rig.mesh.node(9, 20));
    y[0] *= 1.6, y[1] *= 1.6, y[2] += 0.9 * h;
    rig.walls.set_node_position(rig.mesh.node(9, 20), y);
  }
  std::size_t inside = 0, outside = 0;
  for (int k = 0; k < 4000; ++k) {
    Vec3 x;
    if (k % 4 == 3) {  // a node's height and angle, nearer or farther
      const Vec3 n = rig.walls.node_position(rig.mesh.node(1 + k % 14, k % 30));
      x = (0.5 + u(rng)) * n;
      x[2] = n[2];
    } else {
      const double r = 1.5 * kR * std::sqrt(u(rng)), a = 2 * kPi * u(rng);
      x = Vec3{{r * std::cos(a), r * std::sin(a), kH * (1.2 * u(rng) - 0.1)}};
    }
    const bool by_ray = rig.mesh.contains(rig.walls, x);
    ASSERT_EQ(by_ray, rig.mesh.contains_by_solid_angle(rig.walls, x)) << x[0] << " " << x[1] << " " << x[2];
    (by_ray ? inside : outside) += 1;
  }
  EXPECT_GT(inside, 1000u);
  EXPECT_GT(outside, 1000u);
}

TEST(FlexibleMesh, InnerRadiiByAngleAreLoweredOnlyAroundAPulledNodeAndEveryPointWithinIsContained) {
  // WSA's case: one node at mid-height pulled in to 0.6 R. By height alone, its heights' bins
  // fall to about 0.6 R all round; by height and angle, only the sectors around it do.
  Rig rig(paper_spec());
  const NodeId pulled = rig.mesh.nodes()[static_cast<std::size_t>(7 * 30 + 4)];  // node ring 7, node 4
  Vec3 xp = rig.walls.node_position(pulled);
  const double angle = std::atan2(xp[1], xp[0]);
  xp[0] *= 0.6, xp[1] *= 0.6;
  rig.walls.set_node_position(pulled, xp);
  constexpr std::size_t kHeights = 64, kSectors = 32;
  std::vector<double> by_height(kHeights), bins(kHeights * kSectors);
  rig.mesh.inner_radii(rig.walls, 0.0, kH, by_height);
  rig.mesh.inner_radii(rig.walls, 0.0, kH, bins, kSectors);
  const std::size_t b = static_cast<std::size_t>(xp[2] / kH * kHeights);
  EXPECT_LT(by_height[b], 0.61 * kR);
  const std::size_t near = sector_of(std::cos(angle), std::sin(angle), kSectors);
  const std::size_t far = sector_of(-std::cos(angle), -std::sin(angle), kSectors);
  EXPECT_LT(bins[b * kSectors + near], 0.61 * kR);
  EXPECT_GT(bins[b * kSectors + far], 0.95 * kR);
  for (std::size_t h = 0; h < kHeights; ++h) {  // the least over the sectors is the height's bin
    const auto row = bins.begin() + static_cast<std::ptrdiff_t>(h * kSectors);
    EXPECT_DOUBLE_EQ(*std::min_element(row, row + kSectors), by_height[h]) << "height bin " << h;
  }
  // Points within their bin's radius, many of them a hair within, are all inside.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k < 2000; ++k) {
    const double z = kH * (0.3 + 0.4 * u(rng));  // around the pulled node's heights
    const double a = angle + 0.6 * (u(rng) - 0.5);
    const std::size_t bin = std::min(kHeights - 1, static_cast<std::size_t>(z / kH * kHeights)) * kSectors +
                            sector_of(std::cos(a), std::sin(a), kSectors);
    const double r = bins[bin] * (k % 2 ? std::sqrt(u(rng)) : 1.0 - 1e-6 * u(rng));
    EXPECT_TRUE(rig.mesh.contains(rig.walls, Vec3{{r * std::cos(a), r * std::sin(a), z}}))
        << "z " << z << " angle " << a << " r " << r;
  }
}

TEST(FlexibleMesh, InnerRadiiByHeightAreTighterAndEveryPointWithinIsContained) {
  // An uneven mesh (WSA-like): node radii from 0.8 R at the bottom to 1.3 R at the top, with
  // a random 5% on each node.
  Rig rig(paper_spec());
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (NodeId n : rig.mesh.nodes()) {
    Vec3 x = rig.walls.node_position(n);
    const double f = (0.8 + 0.5 * x[2] / kH) * (0.95 + 0.1 * u(rng));
    x[0] *= f, x[1] *= f;
    rig.walls.set_node_position(n, x);
  }
  constexpr std::size_t kBins = 64;
  std::vector<double> bins(kBins);
  rig.mesh.inner_radii(rig.walls, 0.0, kH, bins);
  const double global = rig.mesh.inner_radius(rig.walls);
  double widest = 0.0;
  for (double r : bins) {
    EXPECT_GE(r, global);
    widest = std::max(widest, r);
  }
  EXPECT_GT(widest, 1.3 * global);  // the bins let more points skip the exact test
  for (int k = 0; k < 400; ++k) {
    const double z = kH * (0.001 + 0.998 * u(rng));
    const double r_in = bins[std::min(kBins - 1, static_cast<std::size_t>(z / kH * kBins))];
    const double r = r_in * std::sqrt(u(rng)), a = 2 * kPi * u(rng);
    EXPECT_TRUE(rig.mesh.contains(rig.walls, Vec3{{r * std::cos(a), r * std::sin(a), z}})) << "z " << z << " r " << r;
  }
}

TEST(FlexibleMesh, ACoarseMeshTellsPointsJustInsideAFaceFromPointsJustOutside) {
  FlexibleMeshSpec s;
  s.layers = 2;
  s.nodes_per_ring = 8;
  s.radius_m = 1.0;
  Rig rig(s, 2.0);
  const double eps = 1e-6;
  for (std::size_t t = 0; t < rig.mesh.triangles().size(); ++t) {
    const auto& tn = rig.mesh.triangle_nodes(t);
    const auto pos = [&](std::uint32_t ln) { return rig.walls.node_position(rig.mesh.nodes()[ln]); };
    const Vec3 a = pos(tn[0]), b = pos(tn[1]), c = pos(tn[2]);
    const Vec3 g = (a + b + c) / 3.0;
    Vec3 n = cross(b - a, c - a);
    n = n / norm(n);
    EXPECT_TRUE(rig.mesh.contains(rig.walls, g - eps * n)) << t;
    EXPECT_FALSE(rig.mesh.contains(rig.walls, g + eps * n)) << t;
  }
  // Beside a node (the polygon corner) the inscribed polygon is what counts: a point at
  // radius 0.95 between two nodes of a ring (chord midpoint at cos(pi/8) = 0.924) is outside.
  const Vec3& x0 = rig.walls.node_position(rig.mesh.node(1, 0));
  const Vec3& x1 = rig.walls.node_position(rig.mesh.node(1, 1));
  const Vec3 mid = 0.5 * (x0 + x1);
  const double rm = std::hypot(mid[0], mid[1]);
  EXPECT_NEAR(rm, std::cos(kPi / 8), 1e-12);
  EXPECT_TRUE(rig.mesh.contains(rig.walls, mid * ((rm - eps) / rm)));
  EXPECT_FALSE(rig.mesh.contains(rig.walls, mid * ((rm + 1e-3) / rm)));
  // A bulged mesh: nodes pushed out, the closed surface grows with them (and contains() sees
  // the nodes where they are now, not where its last call found them).
  const double v_before = rig.mesh.enclosed_volume(rig.walls);
  EXPECT_FALSE(rig.mesh.contains(rig.walls, Vec3{{1.05, 0.0, 1.0}}));
  for (int j = 0; j < 8; ++j) {
    const NodeId n = rig.mesh.node(1, j);
    Vec3 x = rig.walls.node_position(n);
    x[0] *= 1.2;
    x[1] *= 1.2;
    rig.walls.set_node_position(n, x);
  }
  EXPECT_GT(rig.mesh.enclosed_volume(rig.walls), v_before);
  EXPECT_NEAR(rig.mesh.max_min_radial_displacement(rig.walls), 0.2, 1e-12);
  EXPECT_TRUE(rig.mesh.contains(rig.walls, Vec3{{1.05, 0.0, 1.0}}));  // inside the bulged ring-1 polygon (chord at 1.2 cos(pi/8) = 1.109)
}

TEST(FlexibleMesh, AnInvertedTriangleIsCountedAndFlippedNotThrown) {
  Rig rig(paper_spec());
  // Node (5,0) dragged past its neighbour (5,1): Up(5,0) now winds clockwise seen from outside.
  const NodeId n = rig.mesh.node(5, 0);
  const double th = 2 * kPi * (2.5 + 0.5) / 30;  // ring 5 is odd (s = 1): between nodes 2 and 3
  rig.walls.set_node_position(n, Vec3{{kR * std::cos(th), kR * std::sin(th), 5 * kH / 15}});
  EXPECT_NO_THROW(rig.control());
  EXPECT_GE(rig.mesh.inverted_pieces, 1u);
  const std::size_t t = 5 * 60 + 0;
  const Vec3& nn = rig.mesh.triangle_normals()[t];
  const auto& tn = rig.mesh.triangle_nodes(t);
  Vec3 g{};
  for (auto ln : tn) g += rig.walls.node_position(rig.mesh.nodes()[ln]);
  EXPECT_GT(nn[0] * g[0] + nn[1] * g[1], 0.0);
}

TEST(FlexibleMesh, TheTriangleGeometryOfEachStepIsTheScalarFormulasToTheBit) {
  // control() takes the normals and areas (WSA: its S) from the walls' planes, which are found
  // several triangles at a time; each must be what the formulas give one by one, and S agree
  // with Heron's formula. 7 nodes per ring, 3 wall rings: 42 triangles, whole groups and a
  // remainder; the nodes jittered, one dragged so that a triangle inverts.
  FlexibleMeshSpec spec;
  spec.layers = 3;
  spec.nodes_per_ring = 7;
  spec.radius_m = kR;
  spec.servo = MeshServo::Triangle;
  Rig rig(spec);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (const NodeId n : rig.mesh.nodes()) {
    const Vec3 x = rig.walls.node_position(n);
    rig.walls.set_node_position(n, x + Vec3{{0.1 * kR * u(rng), 0.1 * kR * u(rng), 0.0}});
  }
  const NodeId dragged = rig.mesh.node(1, 0);  // past its neighbour (1, 1): Up(1, 0) winds clockwise
  const double th = 2 * kPi * 1.8 / 7;
  rig.walls.set_node_position(dragged, Vec3{{kR * std::cos(th), kR * std::sin(th), kH / 3}});
  const ServoSettings sv = servo_settings();
  for (std::size_t t = 0; t < rig.mesh.triangles().size(); ++t) {  // near the target: no clamp
    const auto& tn = rig.mesh.triangle_nodes(t);
    const auto pos = [&](int k) { return rig.walls.node_position(rig.mesh.nodes()[tn[static_cast<std::size_t>(k)]]); };
    PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[t]);
    l.normal_force = (0.95 + 0.003 * static_cast<double>(t)) * sv.target_pa * 0.5 * norm(cross(pos(1) - pos(0), pos(2) - pos(0)));
    l.kn_sum = 5e9;
  }
  rig.control();
  EXPECT_GE(rig.mesh.inverted_pieces, 1u);
  for (std::size_t t = 0; t < rig.mesh.triangles().size(); ++t) {
    const auto& tn = rig.mesh.triangle_nodes(t);
    const auto pos = [&](int k) { return rig.walls.node_position(rig.mesh.nodes()[tn[static_cast<std::size_t>(k)]]); };
    const Vec3 a = pos(0), b = pos(1), c = pos(2);
    const Vec3 cr = cross(b - a, c - a);
    const double len = norm(cr);
    Vec3 n = std::sqrt(1.0 / dot(cr, cr)) * cr;
    if (dot(n, Vec3{{a[0], a[1], 0.0}}) < 0.0) n = -n;  // (inverted: towards the axis at node a)
    EXPECT_EQ(rig.mesh.triangle_normals()[t], n) << "triangle " << t;
    EXPECT_EQ(rig.mesh.triangle_areas()[t], 0.5 * len) << "triangle " << t;
    const double s = 0.5 * len;
    EXPECT_NEAR(s, FlexibleMesh::heron_area(a, b, c), 1e-12 * s) << "triangle " << t;
    const PieceLoad<3>& l = rig.walls.load(rig.mesh.triangles()[t]);
    // (the pressure as the force times the inverse area, which also gives the stiffness weight)
    const ServoOutput want = servo_velocity<3>(sv, l.normal_force * (1.0 / s), s, l.kn_sum, kDt);
    EXPECT_FALSE(want.clamped);
    EXPECT_EQ(rig.mesh.triangle_velocities()[t], want.velocity) << "triangle " << t;
  }
}

TEST(FlexibleMesh, InASimulationTheRingServoBringsFixedParticlesToTheTargetPressure) {
  // 3 wall rings of an 8-gon around 3 x 8 fixed spheres (r = 0.1) that do not touch it at
  // first: the mesh closes in at the Eq. 19 speed, then every ring servoes to sigma_tar.
  SimulationSettings<3> st;
  st.contact.wall[0].kn = 1.2e7;
  Simulation<3> sim(st);
  auto& w = sim.walls();
  PlatenIds<3> pl;
  pl.bottom = w.add_plane(Plane<3>{.point = Vec3{{0, 0, 0}}, .normal = Vec3{{0, 0, 1}}});
  pl.top = w.add_plane(Plane<3>{.point = Vec3{{0, 0, 1}}, .normal = Vec3{{0, 0, -1}}});
  FlexibleMeshSpec spec;
  spec.layers = 3;
  spec.nodes_per_ring = 8;
  spec.radius_m = 1.0;
  ServoSettings sv = servo_settings();
  sv.target_pa = 5e4;
  sv.d50 = 0.2;
  auto owned = std::make_unique<FlexibleMesh>(FlexibleMesh::build(w, spec, pl, sv));
  FlexibleMesh& mesh = *owned;
  sim.add_controller(std::move(owned));
  const double r = 0.1, rho = std::cos(kPi / 8) - r - 1e-3;
  ParticleId id = 0;
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 8; ++j) {
      const double th = 2 * kPi * (j + 0.25) / 8;
      const std::size_t s = sim.particles().add(id++, Vec3{{rho * std::cos(th), rho * std::sin(th), (k + 0.5) / 3}}, r, 2650.0);
      sim.particles().fixed[s] = 1;
    }
  sim.initialize();
  sim.run(6000);
  EXPECT_NEAR(mesh.pressure(w) / sv.target_pa, 1.0, 1e-3);  // 1.00000 measured
  const auto rings = mesh.pieces(w, sim.contacts(), sim.particles());
  ASSERT_EQ(rings.size(), 3u);
  for (const auto& pp : rings) {
    EXPECT_TRUE(pp.in_contact) << pp.piece;
    EXPECT_NEAR(pp.pressure / sv.target_pa, 1.0, 2e-3) << pp.piece;
  }
  for (std::size_t i = 0; i < sim.particles().size(); ++i)
    EXPECT_TRUE(mesh.contains(w, sim.particles().position[i])) << i;
  EXPECT_EQ(mesh.inverted_pieces, 0u);
  EXPECT_EQ(mesh.eliminated_rings, 0u);
  for (int j = 0; j < 8; ++j) {
    EXPECT_DOUBLE_EQ(w.node_position(mesh.node(0, j))[2], 0.0);
    EXPECT_DOUBLE_EQ(w.node_position(mesh.node(3, j))[2], 1.0);
  }
}

TEST(FlexibleMesh, BadSpecsAreRefused) {
  FlexibleMeshSpec s = paper_spec();
  s.nodes_per_ring = 2;
  EXPECT_THROW(Rig{s}, InputError);
  s = paper_spec();
  s.layers = 0;
  EXPECT_THROW(Rig{s}, InputError);
}

}  // namespace
}  // namespace flexdem
