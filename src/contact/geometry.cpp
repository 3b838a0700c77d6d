#include "contact/geometry.hpp"

namespace flexdem {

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

template ClosestPoint<2> closest_on_piece<2>(const Walls<2>&, PieceId, const Vec2&);
template ClosestPoint<3> closest_on_piece<3>(const Walls<3>&, PieceId, const Vec3&);

}  // namespace flexdem
