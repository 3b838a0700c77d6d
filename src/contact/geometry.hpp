#pragma once
// Narrow-phase geometry: closest points of a sphere/disk centre on planes,
// segments and triangles, with the feature (face, edge, vertex) that holds it.
#include <array>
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

/// Closest point of segment [a, b] to p.
template <int Dim>
ClosestPoint<Dim> closest_on_segment(const Vec<Dim>& p, const Vec<Dim>& a, const Vec<Dim>& b,
                                     NodeId na, NodeId nb);

/// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection 5.1.5).
ClosestPoint<3> closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c,
                                    std::array<NodeId, 3> n);

/// Signed distance of p from a plane along its inward normal, and whether the
/// foot of p lies within the plane's bounded shape.
template <int Dim>
struct PlaneDistance {
  double distance = 0.0;
  bool inside = true;
};
template <int Dim>
PlaneDistance<Dim> plane_distance(const Plane<Dim>& plane, const Vec<Dim>& p);

/// Distance of p from the inner surface of a cylinder (> 0 inside) and the
/// unit outward radial direction (towards the wall).
template <int Dim>
struct CylinderDistance {
  double distance = 0.0;
  Vec<Dim> outward{};
};
template <int Dim>
CylinderDistance<Dim> cylinder_distance(const Cylinder& c, const Vec<Dim>& p);

/// The piece's closest point to p (planes: the foot of p).
template <int Dim>
ClosestPoint<Dim> closest_on_piece(const Walls<Dim>& walls, PieceId piece, const Vec<Dim>& p);

}  // namespace flexdem
