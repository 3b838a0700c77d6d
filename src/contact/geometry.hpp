#pragma once
// Narrow-phase geometry: closest points of a sphere/disk centre on planes,
// segments and triangles, with the feature (face, edge, vertex) that holds it.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include "contact/walls.hpp"
#include "core/vec.hpp"

namespace flexdem {

enum class FeatureKind : std::uint8_t { Face, Edge, Vertex };

/// Where on a piece the closest point lies. Edge/vertex features are named by
/// node ids, so pieces that share them can be recognised.
struct Feature {
  FeatureKind kind = FeatureKind::Face;
  std::array<NodeId, 2> nodes{};  // Edge: sorted node pair; Vertex: nodes[0]
  friend bool operator==(const Feature&, const Feature&) = default;
};

template <int Dim>
struct ClosestPoint {
  Vec<Dim> point{};
  double distance2 = 0.0;  // squared distance from the query centre
  Feature feature;
  std::array<double, 3> weights{};  // barycentric weights of the nodes (segment: 2)
};



/// Signed distance of p from a plane along its inward normal, and whether the
/// foot of p lies within the plane's bounded shape.
template <int Dim>
struct PlaneDistance {
  double distance = 0.0;
  bool inside = true;
};

/// Distance of p from the inner surface of a cylinder (> 0 inside) and the
/// unit outward radial direction (towards the wall).
template <int Dim>
struct CylinderDistance {
  double distance = 0.0;
  Vec<Dim> outward{};
};

/// The piece's closest point to p (planes: the foot of p).
// Defined here, inline: the wall pass calls them per candidate (a result returned through
// memory by a call was read back before its stores had landed: a store-forwarding stall).
namespace detail {
inline Feature edge(NodeId a, NodeId b) {
  return Feature{FeatureKind::Edge, {std::min(a, b), std::max(a, b)}};
}
inline Feature vertex(NodeId a) { return Feature{FeatureKind::Vertex, {a, a}}; }
/// The closest point q of a triangle to p: feature f, node weights (wa, wb, wc).
[[gnu::always_inline]] inline ClosestPoint<3> closest_at(const Vec3& p, const Vec3& q, Feature f, double wa, double wb,
                                                        double wc) {
  ClosestPoint<3> out;
  out.point = q;
  out.feature = f;
  out.weights = {wa, wb, wc};
  out.distance2 = norm2(p - q);
  return out;
}
}  // namespace detail

/// Closest point of segment [a, b] to p.
template <int Dim>
[[gnu::always_inline]] inline ClosestPoint<Dim> closest_on_segment(const Vec<Dim>& p, const Vec<Dim>& a,
                                                                 const Vec<Dim>& b, NodeId na, NodeId nb) {
  ClosestPoint<Dim> out;
  const Vec<Dim> ab = b - a;
  const double len2 = norm2(ab);
  const double t = len2 > 0.0 ? dot(p - a, ab) / len2 : 0.0;
  if (t <= 0.0) {
    out.point = a;
    out.feature = detail::vertex(na);
    out.weights = {1.0, 0.0, 0.0};
  } else if (t >= 1.0) {
    out.point = b;
    out.feature = detail::vertex(nb);
    out.weights = {0.0, 1.0, 0.0};
  } else {
    out.point = a + t * ab;
    out.feature = Feature{FeatureKind::Face, {}};
    out.weights = {1.0 - t, t, 0.0};
  }
  out.distance2 = norm2(p - out.point);
  return out;
}

/// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection 5.1.5).
[[gnu::always_inline]] inline ClosestPoint<3> closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b,
                                                                 const Vec3& c, std::array<NodeId, 3> n) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0.0 && d2 <= 0.0) return detail::closest_at(p, a, detail::vertex(n[0]), 1, 0, 0);
  const Vec3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return detail::closest_at(p, b, detail::vertex(n[1]), 0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    return detail::closest_at(p, a + v * ab, detail::edge(n[0], n[1]), 1 - v, v, 0);
  }
  const Vec3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return detail::closest_at(p, c, detail::vertex(n[2]), 0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double w = d2 / (d2 - d6);
    return detail::closest_at(p, a + w * ac, detail::edge(n[0], n[2]), 1 - w, 0, w);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return detail::closest_at(p, b + w * (c - b), detail::edge(n[1], n[2]), 0, 1 - w, w);
  }
  const double den = 1.0 / (va + vb + vc);
  const double v = vb * den, w = vc * den;
  return detail::closest_at(p, a + v * ab + w * ac, Feature{FeatureKind::Face, {}}, 1 - v - w, v, w);
}

/// closest_on_triangle for a p whose projection on the plane lies past the line of the edge
/// opposite node k only (k = 0, 1, 2; the other two weights above zero). The closest point is
/// then on that edge, at a point of it or at one of its nodes: only Ericson's tests of those
/// three regions are made, in his order, which gives the same point, feature and weights from
/// four dot products instead of six. (The others fail past one edge in exact arithmetic, and the
/// wall pass's weights are clear of zero by far more than their roundoff but on a sliver.)
/// Roundoff that fails all three falls back to every test.
[[gnu::always_inline]] inline ClosestPoint<3> closest_past_edge(const Vec3& p, const Vec3& a, const Vec3& b,
                                                               const Vec3& c, std::array<NodeId, 3> n, int k) {
  if (k == 2) return closest_on_triangle(p, a, b, c, n);  // (edge ab: its tests are his first three)
  const Vec3 ab = b - a, ac = c - a, cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (k == 0) {  // edge bc
    const Vec3 bp = p - b;
    const double d3 = dot(ab, bp), d4 = dot(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) return detail::closest_at(p, b, detail::vertex(n[1]), 0, 1, 0);
    if (d6 >= 0.0 && d5 <= d6) return detail::closest_at(p, c, detail::vertex(n[2]), 0, 0, 1);
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
      const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
      return detail::closest_at(p, b + w * (c - b), detail::edge(n[1], n[2]), 0, 1 - w, w);
    }
  } else {  // edge ac
    const Vec3 ap = p - a;
    const double d1 = dot(ab, ap), d2 = dot(ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) return detail::closest_at(p, a, detail::vertex(n[0]), 1, 0, 0);
    if (d6 >= 0.0 && d5 <= d6) return detail::closest_at(p, c, detail::vertex(n[2]), 0, 0, 1);
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
      const double w = d2 / (d2 - d6);
      return detail::closest_at(p, a + w * ac, detail::edge(n[0], n[2]), 1 - w, 0, w);
    }
  }
  return closest_on_triangle(p, a, b, c, n);
}

// Inlined (FLEXDEM_INLINE): the wall rows called both out of line, for every platen and
// cylinder entry, the cylinder's result through memory.
template <int Dim>
FLEXDEM_INLINE PlaneDistance<Dim> plane_distance(const Plane<Dim>& plane, const Vec<Dim>& p) {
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
FLEXDEM_INLINE CylinderDistance<Dim> cylinder_distance(const Cylinder& c, const Vec<Dim>& p) {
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
ClosestPoint<Dim> closest_on_piece(const Walls<Dim>& walls, PieceId piece, const Vec<Dim>& p);

/// Where the projection of p on a triangle's plane lies against the lines of its three edges,
/// and how far the nodes may move before that can change. `d[k]`: the signed distance in the
/// plane from the line of the edge opposite node k (> 0 on node k's side). While each node
/// moves by at most delta <= `delta_max` and p by at most dx, each d[k] moves by at most
/// dx + k_node[k] * delta (its line turns with the plane and the edge: see geometry.cpp).
/// `valid`: false for a triangle too thin for such a bound (its plane could fold under
/// delta_max), whose d and k_node are then not set.
struct EdgeLines {
  std::array<double, 3> d{};
  std::array<double, 3> k_node{};
  double delta_max = 0.0;
  double longest = 0.0;  // the longest side
  bool valid = false;
};
/// `fraction`: delta_max as a share of the shortest side.
EdgeLines edge_lines(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, double fraction);
/// How many of the triangle's edge lines the projection of p on its plane is past or on (from
/// the signs alone: none, the interior); `past`: the node opposite the last such edge.
int lines_past(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, int& past);

}  // namespace flexdem
