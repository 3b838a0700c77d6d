// Walls::max_motion, the walls' share of the Verlet skin: the displacement since the lists
// were built, not the path length, so a servo that jitters does not force rebuilds, while
// steady motion and moves by hand are counted in full.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "contact/walls.hpp"

namespace flexdem {
namespace {

TEST(WallsMotion, AJitteringNodeUsesOneStepOfTheSkinNotThePathLength) {
  Walls<3> w;
  const NodeId n = w.add_node(Vec<3>{{{1.0, 0.0, 0.0}}});
  w.reset_motion();
  const double dt = 1e-3, speed = 2.0;
  for (int k = 0; k < 1000; ++k) {
    w.node_velocity(n) = Vec<3>{{{k % 2 == 0 ? speed : -speed, 0.0, 0.0}}};
    w.advance(dt);
  }
  // path length 2 m, displacement at most one step (2 mm)
  EXPECT_LE(w.max_motion(), speed * dt * (1.0 + 1e-9));
  EXPECT_GT(w.max_motion(), 0.0);
}

TEST(WallsMotion, SteadyMotionOfNodesPlanesAndCylindersIsCountedInFull) {
  Walls<3> w;
  const NodeId n = w.add_node(Vec<3>{{{0.0, 0.0, 0.0}}});
  Plane<3> pl;
  pl.point = Vec<3>{{{0.0, 0.0, -5.0}}};
  pl.normal = Vec<3>{{{0.0, 0.0, 1.0}}};
  const PieceId p = w.add_plane(pl);
  Cylinder c;
  c.radius = 10.0;
  const PieceId cy = w.add_cylinder(c);
  w.reset_motion();
  const double dt = 1e-3;
  w.node_velocity(n) = Vec<3>{{{0.3, 0.4, 0.0}}};  // 0.5 m/s
  for (int k = 0; k < 100; ++k) w.advance(dt);
  EXPECT_NEAR(w.max_motion(), 0.05, 1e-12);
  w.node_velocity(n) = Vec<3>{};
  w.plane_of(p).velocity = Vec<3>{{{0.0, 0.0, 1.0}}};  // 1 m/s
  for (int k = 0; k < 100; ++k) w.advance(dt);
  EXPECT_NEAR(w.max_motion(), 0.1, 1e-12);
  w.plane_of(p).velocity = Vec<3>{};
  w.cylinder_of(cy).radial_velocity = -3.0;
  for (int k = 0; k < 100; ++k) w.advance(dt);
  EXPECT_NEAR(w.max_motion(), 0.3, 1e-12);
  w.reset_motion();
  EXPECT_EQ(w.max_motion(), 0.0);
}

TEST(WallsMotion, AMoveByHandCountsAtOnce) {
  Walls<2> w;
  const NodeId a = w.add_node(Vec<2>{{{0.0, 0.0}}});
  w.add_node(Vec<2>{{{1.0, 0.0}}});
  w.reset_motion();
  w.set_node_position(a, Vec<2>{{{0.0, 0.25}}});
  EXPECT_DOUBLE_EQ(w.max_motion(), 0.25);
  w.advance(1e-3);  // at rest: the jump stays counted
  EXPECT_DOUBLE_EQ(w.max_motion(), 0.25);
}

TEST(WallsMotion, EachPieceIsBoundByItsOwnNodesAndIsUnknownUntilRefreshed) {
  Walls<3> w;
  const NodeId a = w.add_node(Vec<3>{{{0.0, 0.0, 0.0}}}), b = w.add_node(Vec<3>{{{1.0, 0.0, 0.0}}}),
               c = w.add_node(Vec<3>{{{0.0, 1.0, 0.0}}}), d = w.add_node(Vec<3>{{{5.0, 0.0, 0.0}}}),
               e = w.add_node(Vec<3>{{{6.0, 0.0, 0.0}}}), f = w.add_node(Vec<3>{{{5.0, 1.0, 0.0}}});
  const PieceId t1 = w.add_piece({a, b, c}), t2 = w.add_piece({d, e, f});
  Plane<3> pl;
  pl.normal = Vec<3>{{{0.0, 0.0, 1.0}}};
  const PieceId p = w.add_plane(pl);
  w.reset_motion();
  EXPECT_TRUE(w.piece_motion().empty());
  w.refresh_piece_motion();
  ASSERT_EQ(w.piece_motion().size(), 3u);
  EXPECT_EQ(w.piece_motion()[t1], 0.0);

  const double dt = 1e-3;
  w.node_velocity(b) = Vec<3>{{{0.3, 0.4, 0.0}}};      // 0.05 m in 100 steps
  w.plane_of(p).velocity = Vec<3>{{{0.0, 0.0, 0.2}}};  // 0.02 m
  for (int k = 0; k < 100; ++k) w.advance(dt);
  EXPECT_TRUE(w.piece_motion().empty());  // moved since the refresh
  w.refresh_piece_motion();
  EXPECT_NEAR(w.piece_motion()[t1], 0.05, 1e-12);  // its node b
  EXPECT_EQ(w.piece_motion()[t2], 0.0);            // nothing of it moved
  EXPECT_EQ(w.piece_motion()[p], w.max_motion());  // a plane: the whole boundary's bound
  EXPECT_NEAR(w.max_motion(), 0.05, 1e-12);

  w.set_node_position(f, w.node_position(f) + Vec<3>{{{0.0, 0.0, 0.25}}});
  EXPECT_TRUE(w.piece_motion().empty());
  w.refresh_piece_motion();
  EXPECT_DOUBLE_EQ(w.piece_motion()[t2], 0.25);
  EXPECT_NEAR(w.piece_motion()[t1], 0.05, 1e-12);
  w.touch();  // topology changed by hand
  EXPECT_TRUE(w.piece_motion().empty());
}

TEST(WallsMotion, TheTrianglesPlanesFollowEveryMoveOfTheirNodes) {
  // face_planes() is found once per position of the nodes and shared by the contact pass and
  // the servo: after advance(), a move by hand or a retired piece it must be found again, and
  // every lane of it must be the plane of that triangle alone (the triangles on consecutive
  // nodes are found simd::kWidth at a time as a run, their nodes read side by side, until a
  // retirement breaks it).
  Walls<3> w;
  std::vector<NodeId> n;
  for (int k = 0; k < 12; ++k)
    n.push_back(w.add_node(Vec<3>{{{std::cos(0.5 * k), std::sin(0.5 * k), 0.3 * (k % 3)}}}));
  std::vector<PieceId> tris;
  // First a degenerate one (three nodes on a line: no plane), among the first eight found together.
  const NodeId l0 = w.add_node(Vec<3>{{{0.0, 0.0, 0.0}}}), l1 = w.add_node(Vec<3>{{{1.0, 1.0, 1.0}}}),
               l2 = w.add_node(Vec<3>{{{2.0, 2.0, 2.0}}});
  tris.push_back(w.add_piece({l0, l1, l2}));
  for (int k = 0; k + 2 < 12; ++k) tris.push_back(w.add_piece({n[k], n[k + 1], n[k + 2]}));
  Plane<3> floor;
  floor.normal = Vec<3>{{{0.0, 0.0, 1.0}}};
  const PieceId plane = w.add_plane(floor);
  auto expect_current = [&](const char* when) {
    const std::vector<FacePlane<3>>& f = w.face_planes();
    ASSERT_EQ(f.size(), w.piece_count()) << when;
    EXPECT_FALSE(f[plane].valid()) << when;
    for (const PieceId p : tris) {
      FacePlane<3> one;
      w.face_plane(p, one);
      EXPECT_EQ(f[p].valid(), one.valid()) << when;
      if (!one.valid()) continue;
      EXPECT_EQ(f[p].normal, one.normal) << when << ", piece " << p;
      EXPECT_EQ(f[p].offset, one.offset) << when;
      EXPECT_EQ(f[p].area, one.area) << when;
      EXPECT_EQ(f[p].weight, one.weight) << when;
      EXPECT_EQ(f[p].weight_offset, one.weight_offset) << when;
      EXPECT_EQ(f[p].edge_scale, one.edge_scale) << when;
      const Piece<3>& pc = w.piece(p);
      const Vec<3> a = w.node_position(pc.nodes[0]), b = w.node_position(pc.nodes[1]), c = w.node_position(pc.nodes[2]);
      EXPECT_NEAR(f[p].area, 0.5 * norm(cross(b - a, c - a)), 1e-12) << when;
      EXPECT_NEAR(f[p].height(a), 0.0, 1e-12) << when;
      EXPECT_NEAR(f[p].height(a + f[p].normal), 1.0, 1e-12) << when;
    }
  };
  expect_current("at the start");
  EXPECT_FALSE(w.face_planes()[tris[0]].valid());
  for (const NodeId m : n) w.node_velocity(m) = Vec<3>{{{0.1 * m, -0.05, 0.2}}};
  w.advance(0.5);
  expect_current("after advance");
  w.set_node_position(n[4], Vec<3>{{{0.0, 0.0, 2.0}}});
  expect_current("after a move by hand");
  w.retire(tris[3]);
  expect_current("after a retirement");
  EXPECT_FALSE(w.face_planes()[tris[3]].valid());
}

}  // namespace
}  // namespace flexdem
