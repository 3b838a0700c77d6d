#include "contact/geometry.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

namespace flexdem {

namespace {
Feature edge(NodeId a, NodeId b) {
  return Feature{FeatureKind::Edge, {std::min(a, b), std::max(a, b)}};
}
Feature vertex(NodeId a) { return Feature{FeatureKind::Vertex, {a, a}}; }
}  // namespace

template <int Dim>
ClosestPoint<Dim> closest_on_segment(const Vec<Dim>& p, const Vec<Dim>& a, const Vec<Dim>& b,
                                     NodeId na, NodeId nb) {
  ClosestPoint<Dim> out;
  const Vec<Dim> ab = b - a;
  const double len2 = norm2(ab);
  const double t = len2 > 0.0 ? dot(p - a, ab) / len2 : 0.0;
  if (t <= 0.0) {
    out.point = a;
    out.feature = vertex(na);
    out.weights = {1.0, 0.0, 0.0};
  } else if (t >= 1.0) {
    out.point = b;
    out.feature = vertex(nb);
    out.weights = {0.0, 1.0, 0.0};
  } else {
    out.point = a + t * ab;
    out.feature = Feature{FeatureKind::Face, {}};
    out.weights = {1.0 - t, t, 0.0};
  }
  out.distance2 = norm2(p - out.point);
  return out;
}

ClosestPoint<3> closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c,
                                    std::array<NodeId, 3> n) {
  ClosestPoint<3> out;
  auto finish = [&](const Vec3& q, Feature f, double wa, double wb, double wc) {
    out.point = q;
    out.feature = f;
    out.weights = {wa, wb, wc};
    out.distance2 = norm2(p - q);
    return out;
  };
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0.0 && d2 <= 0.0) return finish(a, vertex(n[0]), 1, 0, 0);
  const Vec3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return finish(b, vertex(n[1]), 0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    return finish(a + v * ab, edge(n[0], n[1]), 1 - v, v, 0);
  }
  const Vec3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return finish(c, vertex(n[2]), 0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double w = d2 / (d2 - d6);
    return finish(a + w * ac, edge(n[0], n[2]), 1 - w, 0, w);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return finish(b + w * (c - b), edge(n[1], n[2]), 0, 1 - w, w);
  }
  const double den = 1.0 / (va + vb + vc);
  const double v = vb * den, w = vc * den;
  return finish(a + v * ab + w * ac, Feature{FeatureKind::Face, {}}, 1 - v - w, v, w);
}

template <int Dim>
PlaneDistance<Dim> plane_distance(const Plane<Dim>& plane, const Vec<Dim>& p) {
  PlaneDistance<Dim> out;
  const Vec<Dim> d = p - plane.point;
  out.distance = dot(d, plane.normal);
  if (plane.shape == PlaneShape::Unbounded) return out;
  const Vec<Dim> in_plane = d - out.distance * plane.normal;
  if (plane.shape == PlaneShape::Disc) {
    out.inside = norm2(in_plane) <= plane.half_u * plane.half_u;
    return out;
  }
  const double u = dot(in_plane, plane.axis_u);
  bool inside = std::abs(u) <= plane.half_u;
  if constexpr (Dim == 3) {
    const Vec3 axis_v = cross(plane.normal, plane.axis_u);
    inside = inside && std::abs(dot(in_plane, axis_v)) <= plane.half_v;
  }
  out.inside = inside;
  return out;
}

template <int Dim>
CylinderDistance<Dim> cylinder_distance(const Cylinder& c, const Vec<Dim>& p) {
  CylinderDistance<Dim> out;
  Vec<Dim> radial = p;
  radial[Dim - 1] = 0.0;
  const double rh = norm(radial);
  out.distance = c.radius - rh;
  if (rh > 0.0) out.outward = radial / rh;
  else out.outward[0] = 1.0;
  return out;
}

template <int Dim>
ClosestPoint<Dim> closest_on_piece(const Walls<Dim>& walls, PieceId id, const Vec<Dim>& p) {
  const Piece<Dim>& pc = walls.piece(id);
  if (pc.kind == PieceKind::Plane) {
    const Plane<Dim>& pl = walls.plane_of(id);
    const auto pd = plane_distance(pl, p);
    ClosestPoint<Dim> out;
    out.point = p - pd.distance * pl.normal;
    out.distance2 = pd.distance * pd.distance;
    return out;
  }
  if (pc.kind == PieceKind::Cylinder) {
    const auto cd = cylinder_distance(walls.cylinder_of(id), p);
    ClosestPoint<Dim> out;
    out.point = p + cd.distance * cd.outward;
    out.distance2 = cd.distance * cd.distance;
    return out;
  }
  if constexpr (Dim == 2) {
    return closest_on_segment<2>(p, walls.node_position(pc.nodes[0]), walls.node_position(pc.nodes[1]),
                                 pc.nodes[0], pc.nodes[1]);
  } else {
    return closest_on_triangle(p, walls.node_position(pc.nodes[0]), walls.node_position(pc.nodes[1]),
                               walls.node_position(pc.nodes[2]), pc.nodes);
  }
}

template ClosestPoint<2> closest_on_segment<2>(const Vec2&, const Vec2&, const Vec2&, NodeId, NodeId);
template ClosestPoint<3> closest_on_segment<3>(const Vec3&, const Vec3&, const Vec3&, NodeId, NodeId);
template PlaneDistance<2> plane_distance<2>(const Plane<2>&, const Vec2&);
template PlaneDistance<3> plane_distance<3>(const Plane<3>&, const Vec3&);
template CylinderDistance<2> cylinder_distance<2>(const Cylinder&, const Vec2&);
template CylinderDistance<3> cylinder_distance<3>(const Cylinder&, const Vec3&);
template ClosestPoint<2> closest_on_piece<2>(const Walls<2>&, PieceId, const Vec2&);
template ClosestPoint<3> closest_on_piece<3>(const Walls<3>&, PieceId, const Vec3&);

}  // namespace flexdem
