#pragma once
// The 3D flexible lateral boundary of Liu & Yang (2020): a triangle mesh on
// the cylinder of the consolidated specimen, servo-controlled either per wall
// ring (WRA, section 3.3) or per triangle (WSA, Appendix A). SPEC section 4.
//
// Mesh (Mode III, hexagonal): node (k, j), k = 0..N_l bottom to top ring,
// j = 0..N_p-1, s_k = k mod 2, theta = 2 pi (j + s_k/2) / N_p. Wall ring k
// (between node rings k and k+1) holds, for every j (indices mod N_p),
//   Up(k,j)   = [(k,j), (k,j+1), (k+1,j+s_k)]          local triangle k*2N_p + j
//   Down(k,j) = [(k,j+1-s_k), (k+1,j+1), (k+1,j)]      local triangle k*2N_p + N_p + j
// all anticlockwise seen from outside (Eq. 21 normal outward).
//
// Each step: control() (after the force pass) sets the node velocities from
// the piece loads; the walls move; after_move() puts the vertex rings back on
// the platens and promotes a protruding node ring (the wall ring beyond it is
// retired, piece ids stay stable).
//
// The vertex (top and bottom) node rings are the current ones: bottom_ring()
// and top_ring(); wall rings bottom_ring()..top_ring()-1 are active.
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "boundary/lateral.hpp"

namespace flexdem {

enum class MeshServo : std::uint8_t { Ring /*WRA*/, Triangle /*WSA*/ };
// NodeWeights (Constant, Area) is declared in boundary/lateral.hpp, shared with the 2D chain.

struct FlexibleMeshSpec {
  int layers = 15;            // N_l wall rings
  int nodes_per_ring = 30;    // N_p
  double radius_m = 0.0;      // [m] rigid cylinder radius at the end of consolidation
  MeshServo servo = MeshServo::Ring;
  NodeWeights weights = NodeWeights::Constant;
  std::uint16_t group = 2;    // Piece::group of the triangles
  std::uint16_t material = 0; // Piece::material of the triangles
  // Not in the paper (on by default for WSA only): keep only the part of each node velocity
  // along the node normal (the normalised mean of its triangles' normals, horizontal for the
  // vertex rings). Under WSA the triangles around a node move at different speeds and the
  // Eq. 20 sum has an in-surface part that slides nodes along the membrane with nothing to
  // stop them; the mesh distorts, rings drift onto the platens and particles leak. With the
  // projection the membrane only moves perpendicular to itself.
  bool project_normal = false;
  // Not in the paper (on by default for WSA only): a node whose triangles' deepest contact
  // overlaps more than this fraction of the particle's radius does not move inward. A particle
  // that touches the mesh only at a node carries 1/6 of its force into each of the node's six
  // triangles, so Eq. A1 stops only at six times the load, an overlap beyond the radius: the
  // particle is pushed through the membrane. 0 = off.
  double overlap_guard = 0.0;
  // Not in the paper (on by default for WSA only): a node takes its triangles' velocities
  // weighted by their servo stiffness per area (sum kn / S, Eq. A4's virtual one without
  // contact) instead of 1/6, and the velocity clamp acts on the node, not on the triangles.
  // Eq. A1's gain is S / sum kn, so with equal weights a node rests where the gain-weighted
  // mean pressure of its triangles is sigma_tar: the triangles with few contacts (high gain,
  // low pressure) pull the mean above the target (+5% on the paper preset), and clamping
  // those triangles pushes it below. With these weights a node rests where the plain mean is.
  bool stiffness_weights = false;
  // Not in the paper (on by default for WSA only): a node's horizontal distance from the axis
  // stays within this distance [m] of the mean of its neighbours' (the other nodes of its
  // triangles): a bound on the membrane's roughness at the scale of one node. Each triangle's
  // servo is on its own, and nothing stops a node that gained a pocket of particles from going
  // further out while its neighbours go in (the paper preset at N_p = 20: node radii 22-31 m
  // on a 25.5 m specimen at 2% strain, a particle escaped past a node pulled in). A real
  // membrane resists this with its tension. The bound never moves a node inward against the
  // overlap guard. 0 = off.
  double node_offset = 0.0;
  // Not in the paper (on by default for WSA only): every node moves along its own horizontal
  // radius (the part of its velocity there), so that its angle and height never change: the
  // mesh stays a graph r(theta, z) over the cylinder, closed and free of folds by construction,
  // and every node ring at one height. Under WSA with Eq. 20 the nodes of one ring rise and
  // sink at their own speeds; a ring is promoted as soon as one of its nodes reaches the platen
  // and its other nodes jump to it (the paper preset: a jump of 5.3 m at 5% strain, two
  // particles left outside the new surface); moving along the horizontal normal instead still
  // let nodes pass their neighbours around the ring (13 folded triangles).
  bool radial_nodes = false;
  // Not in the paper (on by default for WSA only): a vertex node's distance from the axis stays
  // within this many times the height of its wall ring of its neighbours' in the next node ring
  // (1: the end triangles at least 45 degrees from the platen). As a platen nears the next
  // node ring, the end wall ring thins; under WSA its vertex nodes are free to stay out, the end
  // triangles become a roof over the corner, and a particle squeezed between platen and roof
  // is pressed out through it (the paper preset at 12% strain). 0 = off.
  double vertex_slope = 0.0;
  // Not in the paper (0 for WRA; half of d50 for stabilised WSA): a node ring is promoted when
  // a node comes within this distance [m] of its platen, not only when it crosses it. An end
  // wall ring thinner than a particle radius holds no particle; under WSA its vertex nodes are
  // then pinned to the next ring by `vertex_slope`, and the corner particles pressing on it
  // raised the mean lateral pressure by up to 4.8% (paper preset, 12-13% strain) until the ring
  // crossed.
  double promote_gap = 0.0;
};

class FlexibleMesh final : public LateralBoundary<3> {
 public:
  /// Adds N_p (N_l + 1) nodes and 2 N_p N_l triangles to `walls`, the rings
  /// equally spaced between the platens' current axial coordinates.
  /// Throws InputError on a bad spec, std::logic_error if a normal is not outward.
  static FlexibleMesh build(Walls<3>& walls, const FlexibleMeshSpec& spec, PlatenIds<3> platens,
                            ServoSettings servo);

  /// Relative area lost by inscribing the N_p-gon in the circle:
  /// 1 - N_p/(2 pi) sin(2 pi / N_p)  (30: 0.0073, 20: 0.0164).
  static double area_loss(int nodes_per_ring);
  /// Triangle area by Heron's formula, semi-perimeter p = (a + b + c) / 2.
  static double heron_area(const Vec3& a, const Vec3& b, const Vec3& c);

  // WallController
  void control(Walls<3>& walls, const StepContext& ctx) override;
  void after_move(Walls<3>& walls, const StepContext& ctx) override;
  void archive(Archive& a) override {
    a.pod(bottom_), a.pod(top_), a.pod(inverted_pieces), a.pod(eliminated_rings), a.pod(clamped_steps), a.pod(guarded_steps), a.pod(offset_limited_steps),
        a.vec(events);
  }

  // LateralBoundary
  std::string_view kind() const override { return spec_.servo == MeshServo::Ring ? "wra" : "wsa"; }
  double pressure(const Walls<3>& w) const override;
  double area(const Walls<3>& w) const override;
  /// WRA: one entry per active wall ring (piece = ring index k); WSA: one per
  /// active triangle (piece = local triangle index).
  std::vector<PiecePressure> pieces(const Walls<3>& w, const ContactSystem<3>& c,
                                    const ParticleStore<3>& p) const override;
  /// Divergence theorem over the active triangles plus the two platen caps
  /// (fans over the vertex rings from their centroids).
  double enclosed_volume(const Walls<3>& w) const override;
  /// Winding number test over the same closed surface: the signed crossings of a ray, or,
  /// where the ray passes within roundoff of an edge, contains_by_solid_angle().
  bool contains(const Walls<3>& w, const Vec3& x) const override;
  /// The same by the solid angle of every face (one atan2 each).
  bool contains_by_solid_angle(const Walls<3>& w, const Vec3& x) const;
  /// The least horizontal distance from the axis of the active triangles' edges (the closest
  /// point of a triangle's horizontal image to the axis lies on an edge, the axis being inside):
  /// nothing of the lateral surface is nearer the axis, so a point nearer lies inside.
  double inner_radius(const Walls<3>& w) const override;
  /// By height and angle: each triangle bounds the bins its nodes' axial range and angular
  /// range overlap (a non-uniform mesh, WSA's, has many points inside that the global radius
  /// leaves to the exact test; a node pulled in lowers only the bins around it).
  void inner_radii(const Walls<3>& w, double z0, double z1, std::span<double> bins,
                   std::size_t sectors = 1) const override;
  /// (mean axial coordinate, mean horizontal radius) of each active node ring, bottom to top.
  std::vector<std::pair<double, double>> profile(const Walls<3>& w) const override;
  /// Active triangles whose image in the (R theta, z) plane of the cylinder is not
  /// anticlockwise. With none, the mesh is a graph r(theta, z) over the cylinder: closed
  /// (with the caps) and free of self-intersections.
  std::size_t folded_pieces(const Walls<3>& w) const override;

  // Mesh inspection.
  const FlexibleMeshSpec& spec() const { return spec_; }
  int layers() const { return nl_; }                  // N_l wall rings at build
  int nodes_per_ring() const { return np_; }          // N_p
  int node_ring_count() const { return nl_ + 1; }     // at build (retired ones included)
  int bottom_ring() const { return bottom_; }         // current bottom vertex node ring
  int top_ring() const { return top_; }               // current top vertex node ring
  int active_wall_rings() const { return top_ - bottom_; }
  bool wall_ring_active(int k) const { return k >= bottom_ && k < top_; }
  std::size_t active_triangle_count() const { return static_cast<std::size_t>(2 * np_ * active_wall_rings()); }
  /// All node ids, local index k * N_p + j.
  const std::vector<NodeId>& nodes() const { return nodes_; }
  NodeId node(int k, int j) const { return nodes_[local_node(k, j)]; }
  /// All triangle piece ids (retired ones included), by local triangle index.
  const std::vector<PieceId>& triangles() const { return tris_; }
  PieceId up(int k, int j) const { return tris_[static_cast<std::size_t>(k * 2 * np_ + wrap(j))]; }
  PieceId down(int k, int j) const { return tris_[static_cast<std::size_t>(k * 2 * np_ + np_ + wrap(j))]; }
  /// Local node indices of local triangle t (anticlockwise seen from outside).
  const std::array<std::uint32_t, 3>& triangle_nodes(std::size_t t) const { return tri_nodes_[t]; }
  /// Wall ring of local triangle t.
  int ring_of_triangle(std::size_t t) const { return static_cast<int>(t) / (2 * np_); }

  /// Frustum area A_k = pi L_k (Ru_k + Rd_k) of wall ring k from the current node positions (Eq. 17).
  double ring_area(const Walls<3>& w, int k) const;
  /// sigma_k: normal force on the active triangles of wall ring k / A_k.
  double ring_pressure(const Walls<3>& w, int k) const;

  // Results of the last control() call, by local triangle index.
  const std::vector<double>& triangle_velocities() const { return tri_vel_; }  // v_s, > 0 outward
  const std::vector<Vec3>& triangle_normals() const { return tri_n_; }       // unit, outward
  const std::vector<double>& triangle_areas() const { return tri_area_; }

  /// Bulge: max minus min over the active nodes of (horizontal radius - build radius).
  double max_min_radial_displacement(const Walls<3>& w) const;

  std::uint64_t inverted_pieces = 0;   // normals that had to be flipped (Eq. 22 check), piece-steps
  std::uint64_t eliminated_rings = 0;  // node rings promoted to vertex rings
  std::uint64_t guarded_steps = 0;     // node-steps held by the overlap guard
  std::uint64_t offset_limited_steps = 0;  // node-steps bounded by spec().node_offset / vertex_slope
  std::vector<std::string> events;     // one line per elimination

 private:
  FlexibleMesh() = default;

  int wrap(int j) const { return ((j % np_) + np_) % np_; }
  std::size_t local_node(int k, int j) const { return static_cast<std::size_t>(k * np_ + wrap(j)); }
  // Wall ring k holds triangles [2 k np, 2 (k + 1) np): a range test, not a division per call.
  bool triangle_active(std::size_t t) const {
    const std::size_t per_ring = 2 * static_cast<std::size_t>(np_);
    return t >= static_cast<std::size_t>(bottom_) * per_ring && t < static_cast<std::size_t>(top_) * per_ring;
  }
  /// Mean height and horizontal radius of node ring k (the radii from `radii`, by local node, if given).
  void ring_stats(const Walls<3>& w, int k, double& z, double& r, const double* radii = nullptr) const;
  /// Squared least distance of the axis from triangle t's horizontal image (its edges).
  double triangle_axis_distance2(const Walls<3>& w, std::size_t t) const;
  double frustum(double zd, double rd, double zu, double ru) const;
  /// Signed volume / winding sum helpers over the closed surface: f(a, b, c) per outward face.
  /// (Only the triangles of the wall rings k with keep(k); the caps always.)
  struct EveryRing {
    bool operator()(int) const { return true; }
  };
  template <class F, class Keep = EveryRing>
  void for_each_closed_face(const Walls<3>& w, F&& f, Keep keep = {}) const;
  // contains(): the nodes' bounding cylinder and each active node ring's axial range, found
  // again when the walls' geometry changed (Walls::geometry_epoch).
  struct Bounds {
    std::uint64_t epoch = ~std::uint64_t{0};
    double rmax = 0.0, zmin = 0.0, zmax = 0.0;
    std::vector<double> ring_zmin, ring_zmax;  // by node ring
  };
  mutable Bounds bounds_;
  const Bounds& bounds(const Walls<3>& w) const;
  void promote(Walls<3>& walls, bool top, std::uint64_t step);
  /// Bounds the radial part of node i's (ring k) velocity v by spec_.node_offset and, for a
  /// vertex node, spec_.vertex_slope (inward only if `may_go_in`); true if it changed v.
  bool limit_node_offset(const Walls<3>& walls, int k, std::size_t i, Vec3& v, bool may_go_in, double v_max,
                         double dt) const;
  /// neighbours_ (active triangles and neighbour nodes), if a ring was retired since they were found.
  void find_neighbours();

  FlexibleMeshSpec spec_;
  int np_ = 0;
  int nl_ = 0;
  int bottom_ = 0;
  int top_ = 0;

  std::vector<NodeId> nodes_;                            // local node -> node id
  std::vector<PieceId> tris_;                            // local triangle -> piece id
  std::vector<std::array<std::uint32_t, 3>> tri_nodes_;  // local triangle -> local nodes

  std::vector<std::array<std::uint32_t, 6>> node_tris_;  // local node -> incident local triangles
  std::vector<std::uint8_t> node_tri_count_;

  // Per-step scratch (preallocated in build).
  std::vector<double> ring_z_, ring_r_;  // per node ring: mean height, mean horizontal radius
  std::vector<double> node_radius_;      // per node: horizontal radius this step (control)
  std::vector<double> node_inv_radius_;  // and its inverse (0 on the axis)
  // Per node: its active triangles (control's Eq. 20 sums, in node_tris_'s order) and, for
  // limit_node_offset, the other nodes of those triangles in the order met (its sums run in
  // that order) and which of them lie in another node ring. Found again when a wall ring is
  // retired (rings_found_: the bottom_ and top_ they were found for).
  struct NodeNeighbours {
    std::array<std::uint32_t, 6> tri{};
    std::array<std::uint32_t, 6> node{};
    std::uint8_t tri_count = 0;
    std::uint8_t count = 0;
    std::uint8_t other_ring = 0;  // bit q: node[q] lies in another node ring
  };
  std::vector<NodeNeighbours> neighbours_;
  // Runs of simd::kWidth nodes side by side in one node ring whose q-th triangles are as many
  // triangles side by side, from tri[q] on (the same count for each): their sums in lanes, each
  // lane in its node's order. Found with neighbours_; in_run_: a node's sums are a run's.
  struct NodeRun {
    std::uint32_t first = 0;  // local node of the first lane
    std::uint8_t count = 0;   // triangles per node
    std::array<std::uint32_t, 6> tri{};
  };
  std::vector<NodeRun> runs_;
  std::vector<std::uint8_t> in_run_;
  // side_[i]: the simd::kWidth nodes from local node i are side by side in the walls, and so
  // is each of their neighbours (node[q] of node i + l is node[q] of node i plus l).
  std::vector<std::uint8_t> side_;
  bool nodes_side_by_side_ = false;  // nodes_[i] is nodes_[0] + i (build() adds them so)
  std::array<int, 2> rings_found_{-1, -1};
  std::vector<Vec3> tri_n_;
  std::vector<double> tri_area_;
  std::vector<double> tri_vel_;
  std::vector<double> tri_push_;   // control: raw weight x servo velocity x normal, component c of t at c * tris + t
  std::vector<double> tri_stiff_;  // WSA stiffness weights: sum kn / S per triangle
  std::vector<double> tri_force_, tri_kn_;  // WSA servo: each triangle's normal force and sum of kn
  std::vector<double> tri_deep_;            // its deepest contact (PieceLoad::max_overlap), for the guard
  // control, per node: Eq. 20's sum over its triangles (before the normalisation; component c
  // of node i at c * nodes + i), the inverse of their raw weights' sum (0 if none), their
  // vector area, their deepest contact.
  std::vector<double> node_sum_;
  std::vector<Vec3> node_normal_;
  std::vector<double> node_weight_, node_deepest_;
  /// node_radius_ (and node_inv_radius_ if `inverses`) of the active nodes.
  void node_radii(const Walls<3>& walls, bool inverses);
  template <class T>
  void node_radius_lanes(const Walls<3>& walls, std::size_t i, bool inverses);
};

}  // namespace flexdem
