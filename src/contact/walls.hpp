#pragma once
// The surfaces particles touch: massless walls made of pieces.
//
// - Plane: a point, an inward unit normal (towards the particles) and a
//   translational velocity; unbounded, or bounded to a rectangle or disc
//   (platens). One-sided: a centre behind the plane is still pushed out.
// - Segment (2D) and triangle (3D): pieces over shared nodes. Nodes carry a
//   velocity set by a boundary controller; a point on a piece moves with the
//   velocity interpolated from its nodes. Segments are two-sided; triangles
//   one-sided (anticlockwise seen from outside): a centre up to one radius
//   behind a triangle's plane is pushed back in.
//
// Every step the contact pass sums, per piece, the force the particles exert
// on it, its normal part and the normal stiffness of its contacts: exactly
// what servo controllers and flexible boundary algorithms read.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/types.hpp"
#include "core/vec.hpp"

namespace flexdem {

enum class PieceKind : std::uint8_t { Plane, Segment, Triangle, Cylinder };
/// A piece over shared nodes (a segment or a triangle): its edges and vertices can be shared.
constexpr bool on_nodes(PieceKind k) { return k == PieceKind::Segment || k == PieceKind::Triangle; }
enum class PlaneShape : std::uint8_t { Unbounded, Rectangle, Disc };

template <int Dim>
struct Plane {
  Vec<Dim> point{};
  Vec<Dim> normal{};        // unit, pointing to the side where the particles are
  Vec<Dim> velocity{};      // [m/s]
  PlaneShape shape = PlaneShape::Unbounded;
  Vec<Dim> axis_u{};        // Rectangle: first in-plane axis (unit); the second is normal x axis_u
  double half_u = 0.0;    // [m] Rectangle half size along axis_u; Disc: radius
  double half_v = 0.0;    // [m] Rectangle half size along the second axis
};

/// Inner surface of a rigid cylinder about the axial direction (the last
/// coordinate) through the origin; particles inside. 3D: the rigid lateral
/// boundary of the triaxial test; its radius is servo-controlled.
struct Cylinder {
  double radius = 0.0;           // [m]
  double radial_velocity = 0.0;  // [m/s] > 0 expands
};

/// Force the particles exert on one piece during the last contact pass.
template <int Dim>
struct PieceLoad {
  Vec<Dim> force{};           // [N] total (normal + shear), on the wall
  double normal_force = 0;  // [N] sum of contact normal force magnitudes
  double kn_sum = 0;        // [N/m] sum of kn over touching contacts (shared ones split)
  double contacts = 0;      // number of touching contacts (shared ones split)
  double max_overlap = 0;   // [-] largest overlap / particle radius among its contacts

  void merge(const PieceLoad& o) {
    force += o.force;
    normal_force += o.normal_force;
    kn_sum += o.kn_sum;
    contacts += o.contacts;
    max_overlap = max_overlap > o.max_overlap ? max_overlap : o.max_overlap;
  }
};

template <int Dim>
struct Piece {
  PieceKind kind = PieceKind::Plane;
  std::array<NodeId, 3> nodes{};  // Segment: 2 used, Triangle: 3 (anticlockwise seen from outside)
  std::uint32_t plane = 0;        // index into planes (Plane) or cylinders (Cylinder)
  std::uint16_t material = 0;     // index of the particle-wall contact parameters
  std::uint16_t group = 0;        // which wall/boundary the piece belongs to (user tag)
  bool active = true;             // retired pieces keep their id but take no contacts
};

/// The plane of a triangle piece where its nodes are now (3D): what the contact pass reads to
/// cull, classify and place a centre's contact with it, and the boundary's servo its normal
/// and area. 128 bytes: two cache lines, read together by the wall pass.
template <int Dim>
struct alignas(64) FacePlane {
  using V = Vec<Dim>;
  // (The normal, the offset and the area first: the one cache line a servo reads.)
  V normal{};                       // outward unit normal: (b - a) x (c - a) normalised
  double offset = 0.0;              // normal . a
  double area = 0.0;                // [m^2] |(b - a) x (c - a)| / 2
  std::array<double, 2> weight_offset{};
  std::array<V, 2> weight{};        // weight of node b (c) at x: dot(weight[0] ([1]), x) - weight_offset[0] ([1])
  // Per unit weight squared, the squared distance in the plane from the line of the edge
  // opposite node a (b, c): a point of weight w < 0 lies w^2 edge_scale[k] from that line.
  // All > 0 for an active triangle of non-zero area (0 for any other piece).
  std::array<double, 3> edge_scale{};

  /// An active triangle of non-zero area (read from the first cache line: the servo's).
  bool valid() const { return area > 0.0; }
  void invalidate() { area = 0.0, edge_scale[0] = 0.0; }
  /// Signed distance of x from the plane (> 0 outside).
  double height(const V& x) const { return dot(normal, x) - offset; }
  /// A sphere of radius r at height h cannot touch the triangle: farther from its plane than
  /// r (a margin above roundoff), so farther still from the triangle, on either side.
  bool beyond(double h, double r) const { return valid() && std::abs(h) > r * (1.0 + 1e-9); }
  /// The same for a centre at height h whose projection has weights w (a, b, c), some of
  /// them negative: outside an edge's line, the triangle is at least that line's distance
  /// away in the plane (valid triangles only).
  bool clear_of(double h, const std::array<double, 3>& w, double r) const {
    double d2 = 0.0;  // the largest squared distance from an edge line the projection is past
    for (int k = 0; k < 3; ++k) d2 = std::max(d2, w[k] < 0.0 ? w[k] * w[k] * edge_scale[k] : 0.0);
    return h * h + d2 > r * r * (1.0 + 1e-8);
  }
};

template <int Dim>
class Walls {
 public:
  using V = Vec<Dim>;

  PieceId add_plane(const Plane<Dim>& plane, std::uint16_t group = 0, std::uint16_t material = 0);
  PieceId add_cylinder(const Cylinder& c, std::uint16_t group = 0, std::uint16_t material = 0);
  NodeId add_node(const V& position);
  /// Segment (2D) over two nodes, triangle (3D) over three.
  PieceId add_piece(std::array<NodeId, Dim> nodes, std::uint16_t group = 0, std::uint16_t material = 0);
  void retire(PieceId p);

  std::size_t piece_count() const { return pieces_.size(); }
  std::size_t node_count() const { return node_pos_.size(); }
  const Piece<Dim>& piece(PieceId p) const { return pieces_[p]; }
  Plane<Dim>& plane_of(PieceId p) { return planes_[pieces_[p].plane]; }
  const Plane<Dim>& plane_of(PieceId p) const { return planes_[pieces_[p].plane]; }

  Cylinder& cylinder_of(PieceId p) { return cylinders_[pieces_[p].plane]; }
  const Cylinder& cylinder_of(PieceId p) const { return cylinders_[pieces_[p].plane]; }

  /// Moves a node by hand (vertex reset, protruding node): counted for the skin.
  void set_node_position(NodeId n, const V& x) {
    node_pos_[n] = x;
    ++geometry_epoch_;
    if (n < node_ref_.size()) {
      const double d = norm(x - node_ref_[n]);
      max_motion_ = max_motion_ > d ? max_motion_ : d;
      if (n < node_disp_.size()) node_disp_[n] = d;
    }
    piece_motion_fresh_ = false;
  }
  const V& node_position(NodeId n) const { return node_pos_[n]; }
  V& node_velocity(NodeId n) { return node_vel_[n]; }
  const V& node_velocity(NodeId n) const { return node_vel_[n]; }
  const std::vector<V>& node_positions() const { return node_pos_; }

  const PieceLoad<Dim>& load(PieceId p) const { return loads_[p]; }
  PieceLoad<Dim>& load(PieceId p) { return loads_[p]; }
  void clear_loads();

  /// Moves planes and nodes with their velocities; remembers how far (for the Verlet skin).
  void advance(double dt);
  /// Bound on how far any point of any piece is from where it was at the last reset_motion():
  /// the largest displacement of a plane's point, a cylinder's radius or a node since then (a
  /// triangle's or segment's points are convex combinations of its nodes'). Displacements, not
  /// path lengths: a servo that jitters back and forth does not use up the skin.
  double max_motion() const { return max_motion_; }
  /// The same bound for each piece alone, by id: for a segment or triangle its nodes' largest
  /// displacement (its points are convex combinations of theirs), for a plane or cylinder
  /// max_motion(). A mesh whose nodes move unevenly (WSA) gets a much tighter bound per piece
  /// than the whole boundary's. Empty when not known: until refresh_piece_motion() after the
  /// walls last moved (the caller then takes max_motion()).
  /// Segments and triangles: since the last reset_certificates() (or reset_motion()).
  std::span<const double> piece_motion() const {
    return piece_motion_fresh_ ? std::span<const double>(piece_motion_) : std::span<const double>{};
  }
  /// The largest of the nodes' displacements since the last reset_certificates(): a bound for
  /// every segment and triangle (fresh with piece_motion()).
  double mesh_motion() const { return mesh_motion_; }
  void refresh_piece_motion();
  /// From now on piece_motion() and mesh_motion() count the nodes' displacements from here (the
  /// contact lists' certificates, when their gaps were found again; the skin's motion,
  /// max_motion() and node_displacements(), still counts from reset_motion()).
  void reset_certificates() {
    node_cert_ref_ = node_pos_;
    cert_own_ref_ = true;
    piece_motion_fresh_ = false;
  }
  /// Whether reset_certificates() was called since reset_motion() (max_motion() then bounds
  /// no piece's motion since the certificates' reference).
  bool certificates_reset() const { return cert_own_ref_; }
  /// The part of max_motion() that is the planes' and cylinders' (nodes apart).
  double rigid_motion() const { return rigid_motion_; }
  /// Each node's displacement since the last reset_motion(), by id (kept by advance() and
  /// set_node_position()); empty when not known (nodes added since the reset).
  std::span<const double> node_displacements() const {
    return node_disp_.size() == node_pos_.size() ? std::span<const double>(node_disp_) : std::span<const double>{};
  }
  /// Node n's displacement since the last reset_motion(), from the positions then (0 for a
  /// node added since): the same value as node_displacements()[n] where that is kept.
  double node_displacement(NodeId n) const {
    return n < node_ref_.size() ? std::sqrt(norm2(node_pos_[n] - node_ref_[n])) : 0.0;
  }
  void reset_motion();
  /// Marks the contact lists stale: topology or a position changed by hand.
  void touch() {
    ++version_;
    ++geometry_epoch_;
    piece_motion_fresh_ = false;
  }
  /// The plane of every active triangle piece where the nodes are now, by piece id (3D; any
  /// other piece's invalid): found again only when the nodes moved (advance(),
  /// set_node_position()) or the pieces changed since the last call, so that the contact pass
  /// and a boundary's servo in one step share one computation.
  const std::vector<FacePlane<Dim>>& face_planes();
  /// The plane of piece p alone, as face_planes() finds it (invalid for another kind or a
  /// degenerate triangle).
  void face_plane(PieceId p, FacePlane<Dim>& f) const;
  /// The active triangles that hold node n, by id (3D; listed by face_planes() with the
  /// triangles themselves, so as fresh as its planes): the faces around an edge or a vertex.
  std::span<const PieceId> triangles_at(NodeId n) const {
    if (static_cast<std::size_t>(n) + 1 >= node_tri_start_.size()) return {};
    return {node_tri_.data() + node_tri_start_[n], node_tri_.data() + node_tri_start_[n + 1]};
  }
  /// The active triangle across the edge of triangle p opposite its node k (k = 0, 1, 2), the
  /// first other one in id order that holds both of that edge's nodes; kNoPiece for none (the
  /// mesh's border). Listed with triangles_at().
  static constexpr PieceId kNoPiece = ~PieceId{0};
  PieceId triangle_across(PieceId p, int k) const {
    return p < tri_across_.size() ? tri_across_[p][static_cast<std::size_t>(k)] : kNoPiece;
  }
  std::uint64_t version() const { return version_; }
  /// Changes whenever a node, plane or piece may have moved or changed (what is derived from
  /// the geometry, such as face_planes(), is found again when it differs).
  std::uint64_t geometry_epoch() const { return geometry_epoch_; }

  /// Velocity of the point `x` of piece p (interpolated from the nodes).
  V point_velocity(PieceId p, const V& x) const;

  /// Checkpoints: the whole state, saved or loaded by one list (see io/archive.hpp).
  template <class Archive>
  void archive(Archive& a) {
    ++geometry_epoch_;
    a.vec(planes_), a.vec(cylinders_), a.vec(pieces_), a.vec(loads_), a.vec(node_pos_), a.vec(node_vel_);
    a.pod(max_motion_), a.pod(version_);
    a.vec(plane_ref_), a.vec(cylinder_ref_), a.vec(node_ref_);
    face_version_ = motion_version_ = ~std::uint64_t{0};  // (the pieces' lists found again: the version came with them)
  }

 private:
  PieceId push_piece(PieceKind kind, std::uint32_t index, std::uint16_t group, std::uint16_t material);

  std::vector<Plane<Dim>> planes_;
  std::vector<Cylinder> cylinders_;
  std::vector<Piece<Dim>> pieces_;
  std::vector<PieceLoad<Dim>> loads_;
  std::vector<V> node_pos_;
  std::vector<V> node_vel_;
  double max_motion_ = 0.0;
  double rigid_motion_ = 0.0;  // (not checkpointed: the lists are rebuilt, and the motion reset, first thing on resume)
  std::uint64_t version_ = 0;
  // Where the planes' points, the cylinders' radii and the nodes were at the last reset_motion().
  std::vector<V> plane_ref_;
  std::vector<double> cylinder_ref_;
  std::vector<V> node_ref_;
  // Each node's displacement from node_ref_ (advance(), set_node_position(); empty: unknown),
  // and from it the bound per piece (refresh_piece_motion(); not checkpointed: advance()
  // recomputes the first from node_ref_, and the second is refreshed before it is read).
  std::vector<double> node_disp_;
  std::vector<double> piece_motion_;
  double mesh_motion_ = 0.0;
  bool piece_motion_fresh_ = false;
  // Where the nodes were at the last reset_certificates() (or reset_motion(); not checkpointed:
  // a resumed run rebuilds, and so resets it, first thing).
  std::vector<V> node_cert_ref_;
  std::vector<double> cert_disp_;  // refresh_piece_motion()'s scratch
  bool cert_own_ref_ = false;
  // refresh_piece_motion()'s pieces, listed at motion_version_: those on nodes, with node k of
  // the i-th at motion_nodes_[k][i] (one loop over them, no branch on the kind), and the others.
  std::vector<PieceId> motion_mesh_, motion_rigid_;
  std::array<std::vector<NodeId>, Dim> motion_nodes_;
  std::size_t motion_runs_ = 0;  // the first motion_runs_ of motion_mesh_: runs of simd::kWidth side by side
  std::uint64_t motion_version_ = ~std::uint64_t{0};
  // face_planes(): the planes, the active triangles they are found for (with the version
  // they were listed at), and the geometry's epoch (bumped by whatever moves a node or changes
  // the pieces) they were found at.
  std::vector<FacePlane<Dim>> face_;
  std::vector<PieceId> face_pieces_;
  std::vector<std::uint32_t> node_tri_start_;  // triangles_at(): CSR by node, listed with face_pieces_
  std::vector<PieceId> node_tri_;
  std::vector<std::array<PieceId, 3>> tri_across_;  // triangle_across(), by piece id
  std::size_t face_runs_ = 0;  // the first face_runs_ of face_pieces_: runs of simd::kWidth (face_planes())
  std::uint64_t face_version_ = ~std::uint64_t{0};
  std::uint64_t geometry_epoch_ = 0, face_epoch_ = ~std::uint64_t{0};
  template <class T>
  void face_plane_lanes(const PieceId* p, FacePlane<Dim>* const* out, bool run) const;
  /// Reorders `pieces` (on nodes, in id order) runs first: simd::kWidth in a row whose ids, and
  /// each one's node k, are the one before plus 1 (a mesh's triangles along a ring), so that
  /// their nodes can be read side by side; returns how many lead (0 with one lane).
  std::size_t runs_first(std::vector<PieceId>& pieces) const;
};

extern template class Walls<2>;
extern template class Walls<3>;

}  // namespace flexdem
