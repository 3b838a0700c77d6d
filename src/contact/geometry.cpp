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

EdgeLines edge_lines(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, double fraction) {
  // The edge opposite node k runs from s = node k+1 to t = node k+2 (anticlockwise), its
  // in-plane unit normal u = n x (t - s) / |t - s| (towards node k), d = u . (p - s).
  // With the nodes moved by at most delta and p by dx, u . (p - s) moves by at most
  // dx + delta + |u' - u| R, R the distance of p from the nearer of s and t (u . (p - s) =
  // u . (p - t)), and |u' - u| <= |n' - n| + |e' - e| for the unit normal n and edge e:
  //   |e' - e| <= 2 |(t' - s') - (t - s)| / |t - s| <= 4 delta / L (a unit vector's turn);
  //   |n' - n| <= 2 |N' - N| / |N|, N = (j - i) x (l - i) from the node i between the two
  //   shortest sides, |N' - N| <= 2 delta (S2 + 2 delta) (each side moves by 2 delta), S2
  //   those two sides' sum; with delta <= delta_max, 2 delta <= 2 delta_max.
  // A triangle whose plane could fold (|N' - N| up to |N| / 2) gets no bound.
  EdgeLines out;
  const std::array<Vec3, 3> node{a, b, c};
  std::array<double, 3> side{};  // side[k]: the edge opposite node k
  for (int k = 0; k < 3; ++k) side[k] = norm(node[(k + 2) % 3] - node[(k + 1) % 3]);
  const int longest = static_cast<int>(std::max_element(side.begin(), side.end()) - side.begin());
  const double shortest = *std::min_element(side.begin(), side.end());
  const double s2 = side[0] + side[1] + side[2] - side[longest];
  const Vec3 N = cross(b - a, c - a);
  const double n2 = norm(N);
  if (!(n2 > 0.0) || !(shortest > 0.0)) return out;
  out.delta_max = fraction * shortest;
  if (!(2.0 * out.delta_max * (s2 + 2.0 * out.delta_max) <= 0.5 * n2)) return out;
  const Vec3 n = N / n2;
  const double turn_n = 4.0 * (s2 + 2.0 * out.delta_max) / n2;  // |n' - n| per unit delta
  for (int k = 0; k < 3; ++k) {
    const Vec3& s = node[(k + 1) % 3];
    const Vec3& t = node[(k + 2) % 3];
    const Vec3 u = cross(n, t - s) / side[k];
    out.d[k] = dot(u, p - s);
    const double reach = std::sqrt(std::min(norm2(p - s), norm2(p - t)));
    out.k_node[k] = 1.0 + reach * (turn_n + 4.0 / side[k]);
  }
  out.longest = side[longest];
  out.valid = true;
  return out;
}

int lines_past(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, int& past) {
  const std::array<Vec3, 3> node{a, b, c};
  const Vec3 N = cross(b - a, c - a);
  int count = 0;
  for (int k = 0; k < 3; ++k) {
    const Vec3& s = node[(k + 1) % 3];
    if (dot(cross(node[(k + 2) % 3] - s, p - s), N) > 0.0) continue;  // on node k's side
    ++count;
    past = k;
  }
  return count;
}

template ClosestPoint<2> closest_on_piece<2>(const Walls<2>&, PieceId, const Vec2&);
template ClosestPoint<3> closest_on_piece<3>(const Walls<3>&, PieceId, const Vec3&);

}  // namespace flexdem
