#include "boundary/flexible_mesh.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <type_traits>

#include <fmt/format.h>

#include "core/simd.hpp"

namespace flexdem {

namespace {

Vec3 horizontal(const Vec3& x) { return Vec3{{x[0], x[1], 0.0}}; }
double horizontal_radius(const Vec3& x) { return std::sqrt(x[0] * x[0] + x[1] * x[1]); }

}  // namespace

double FlexibleMesh::area_loss(int nodes_per_ring) {
  const double n = nodes_per_ring;
  return 1.0 - n / (2.0 * kPi) * std::sin(2.0 * kPi / n);
}

double FlexibleMesh::heron_area(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double la = norm(b - c), lb = norm(c - a), lc = norm(a - b);
  const double p = 0.5 * (la + lb + lc);
  const double s2 = p * (p - la) * (p - lb) * (p - lc);
  return s2 > 0.0 ? std::sqrt(s2) : 0.0;
}

FlexibleMesh FlexibleMesh::build(Walls<3>& walls, const FlexibleMeshSpec& spec, PlatenIds<3> platens,
                                 ServoSettings servo) {
  if (spec.layers < 1) throw InputError(fmt::format("flexible mesh: layers = {} must be >= 1", spec.layers));
  if (spec.nodes_per_ring < 3)
    throw InputError(fmt::format("flexible mesh: nodes_per_ring = {} must be >= 3", spec.nodes_per_ring));
  if (!(spec.radius_m > 0.0))
    throw InputError(fmt::format("flexible mesh: radius = {} m must be > 0", spec.radius_m));
  const double z0 = walls.plane_of(platens.bottom).point[2];
  const double z1 = walls.plane_of(platens.top).point[2];
  if (!(z1 > z0))
    throw InputError(fmt::format("flexible mesh: top platen (z = {}) must lie above the bottom one (z = {})", z1, z0));

  FlexibleMesh m;
  m.spec_ = spec;
  m.servo = servo;
  m.platens = platens;
  m.np_ = spec.nodes_per_ring;
  m.nl_ = spec.layers;
  m.bottom_ = 0;
  m.top_ = m.nl_;
  const int np = m.np_, nl = m.nl_;
  const std::size_t n_nodes = static_cast<std::size_t>(np) * static_cast<std::size_t>(nl + 1);
  const std::size_t n_tris = 2 * static_cast<std::size_t>(np) * static_cast<std::size_t>(nl);

  m.nodes_.reserve(n_nodes);
  const double h = (z1 - z0) / nl;
  for (int k = 0; k <= nl; ++k) {
    const int s = k % 2;
    const double z = k == nl ? z1 : z0 + k * h;
    for (int j = 0; j < np; ++j) {
      const double th = 2.0 * kPi * (j + 0.5 * s) / np;
      m.nodes_.push_back(walls.add_node(Vec3{{spec.radius_m * std::cos(th), spec.radius_m * std::sin(th), z}}));
    }
  }

  m.nodes_side_by_side_ = true;
  for (std::size_t i = 1; i < m.nodes_.size(); ++i)
    m.nodes_side_by_side_ = m.nodes_side_by_side_ && m.nodes_[i] == m.nodes_[0] + static_cast<NodeId>(i);
  m.tris_.resize(n_tris);
  m.tri_nodes_.resize(n_tris);
  for (int k = 0; k < nl; ++k) {
    const int s = k % 2;
    for (int j = 0; j < np; ++j) {
      const auto li = [&](int kk, int jj) { return static_cast<std::uint32_t>(m.local_node(kk, jj)); };
      const std::size_t tu = static_cast<std::size_t>(k * 2 * np + j);
      const std::size_t td = tu + static_cast<std::size_t>(np);
      m.tri_nodes_[tu] = {li(k, j), li(k, j + 1), li(k + 1, j + s)};
      m.tri_nodes_[td] = {li(k, j + 1 - s), li(k + 1, j + 1), li(k + 1, j)};
    }
  }
  for (std::size_t t = 0; t < n_tris; ++t) {
    const auto& tn = m.tri_nodes_[t];
    m.tris_[t] = walls.add_piece({m.nodes_[tn[0]], m.nodes_[tn[1]], m.nodes_[tn[2]]}, spec.group, spec.material);
  }

  // Node-triangle incidence from the triangle list (SPEC: 6 for interior nodes, 3 for vertices).
  m.node_tris_.assign(n_nodes, {});
  m.node_tri_count_.assign(n_nodes, 0);
  for (std::size_t t = 0; t < n_tris; ++t)
    for (std::uint32_t ln : m.tri_nodes_[t]) {
      if (m.node_tri_count_[ln] >= 6) throw std::logic_error("flexible mesh: a node touches more than 6 triangles");
      m.node_tris_[ln][m.node_tri_count_[ln]++] = static_cast<std::uint32_t>(t);
    }
  for (std::size_t i = 0; i < n_nodes; ++i) {
    const int k = static_cast<int>(i) / np;
    const int expect = (k == 0 || k == nl) ? 3 : 6;
    if (m.node_tri_count_[i] != expect)
      throw std::logic_error(fmt::format("flexible mesh: node ring {} touches {} triangles, expected {}", k,
                                         m.node_tri_count_[i], expect));
  }

  m.ring_z_.assign(static_cast<std::size_t>(nl + 1), 0.0);
  m.ring_r_.assign(static_cast<std::size_t>(nl + 1), 0.0);
  m.tri_n_.assign(n_tris, Vec3{});
  m.tri_area_.assign(n_tris, 0.0);
  m.tri_vel_.assign(n_tris, 0.0);
  m.tri_push_.assign(3 * n_tris, 0.0);
  m.tri_stiff_.assign(n_tris, 0.0);
  m.tri_force_.assign(n_tris, 0.0);
  m.tri_kn_.assign(n_tris, 0.0);
  m.tri_deep_.assign(n_tris, 0.0);

  // Eq. 21 normals must point outward (Eq. 10/22 only a check).
  for (std::size_t t = 0; t < n_tris; ++t) {
    const auto& tn = m.tri_nodes_[t];
    const Vec3& a = walls.node_position(m.nodes_[tn[0]]);
    const Vec3& b = walls.node_position(m.nodes_[tn[1]]);
    const Vec3& c = walls.node_position(m.nodes_[tn[2]]);
    const Vec3 cr = cross(b - a, c - a);
    const Vec3 g = (a + b + c) / 3.0;
    if (!(dot(cr, horizontal(g)) > 0.0))
      throw std::logic_error(fmt::format("flexible mesh: triangle {} (wall ring {}) has an inward normal", t,
                                         m.ring_of_triangle(t)));
    m.tri_n_[t] = cr / norm(cr);
    m.tri_area_[t] = 0.5 * norm(cr);
  }
  return m;
}

void FlexibleMesh::ring_stats(const Walls<3>& w, int k, double& z, double& r, const double* radii) const {
  double sz = 0.0, sr = 0.0;
  const std::size_t base = static_cast<std::size_t>(k * np_);
  for (std::size_t i = base; i < base + static_cast<std::size_t>(np_); ++i) {
    const Vec3& x = w.node_position(nodes_[i]);
    sz += x[2];
    sr += radii ? radii[i] : horizontal_radius(x);
  }
  z = sz / np_;
  r = sr / np_;
}

double FlexibleMesh::frustum(double zd, double rd, double zu, double ru) const {
  const double l = std::hypot(ru - rd, zu - zd);
  return kPi * l * (ru + rd);
}

double FlexibleMesh::ring_area(const Walls<3>& w, int k) const {
  double zd, rd, zu, ru;
  ring_stats(w, k, zd, rd);
  ring_stats(w, k + 1, zu, ru);
  return frustum(zd, rd, zu, ru);
}

double FlexibleMesh::ring_pressure(const Walls<3>& w, int k) const {
  double fn = 0.0;
  const std::size_t t0 = static_cast<std::size_t>(k * 2 * np_);
  for (std::size_t t = t0; t < t0 + static_cast<std::size_t>(2 * np_); ++t)
    if (w.piece(tris_[t]).active) fn += w.load(tris_[t]).normal_force;
  const double a = ring_area(w, k);
  return a > 0.0 ? fn / a : 0.0;
}

template <class T>
void FlexibleMesh::node_radius_lanes(const Walls<3>& walls, std::size_t i, bool inverses) {
  // Each lane horizontal_radius(x) and its inverse (0 on the axis), in their operations.
  constexpr int L = simd::lanes<T>;
  const bool side = L > 1 && nodes_side_by_side_;  // (read as such)
  T p[3];
  if (side) simd::load3(walls.node_position(nodes_[i]).c.data(), p);
  const auto at = [&](int d) {
    return side ? p[d] : simd::make<T>([&](int l) { return walls.node_position(nodes_[i + static_cast<std::size_t>(l)])[d]; });
  };
  const T x = at(0), y = at(1);
  const T r = simd::sqrt(x * x + y * y);
  const T zero = simd::splat<T>(0.0);
  const auto off_axis = r > zero;
  const T inv = simd::select(off_axis, simd::splat<T>(1.0) / simd::select(off_axis, r, simd::splat<T>(1.0)), zero);
  for (int l = 0; l < L; ++l) {
    node_radius_[i + static_cast<std::size_t>(l)] = simd::lane(r, l);
    if (inverses) node_inv_radius_[i + static_cast<std::size_t>(l)] = simd::lane(inv, l);
  }
}

void FlexibleMesh::node_radii(const Walls<3>& walls, bool inverses) {
  node_radius_.resize(nodes_.size());
  if (inverses) node_inv_radius_.resize(nodes_.size());
  std::size_t i = local_node(bottom_, 0);
  const std::size_t end = local_node(top_, np_ - 1) + 1;
  for (; i + simd::kWidth <= end; i += simd::kWidth) node_radius_lanes<simd::wide>(walls, i, inverses);
  for (; i < end; ++i) node_radius_lanes<double>(walls, i, inverses);
}

void FlexibleMesh::control(Walls<3>& walls, const StepContext& ctx) {
  const std::size_t per_ring = static_cast<std::size_t>(2 * np_);
  const std::size_t t_begin = static_cast<std::size_t>(bottom_) * per_ring;
  const std::size_t t_end = static_cast<std::size_t>(top_) * per_ring;

  // The nodes' horizontal radii (and, where read, their inverses), once, side by side (no
  // chain of square roots and divisions through a node's velocity): the ring means read them,
  // limit_node_offset reads each node's for its six neighbours, and a node's radial direction is
  // its horizontal position times the inverse (the nodes do not move until the walls advance).
  const bool ring = spec_.servo == MeshServo::Ring;
  const bool limit = spec_.node_offset > 0.0 || spec_.vertex_slope > 0.0;
  const bool inverses = limit || spec_.radial_nodes;
  if (ring || inverses) node_radii(walls, inverses);
  // Ring means (heights, radii) of the active node rings: the frustum areas of WRA.
  if (ring)
    for (int k = bottom_; k <= top_; ++k)
      ring_stats(walls, k, ring_z_[static_cast<std::size_t>(k)], ring_r_[static_cast<std::size_t>(k)],
                 node_radius_.data());

  // (2) Eq. 21 normals and areas, oriented away from the axis (Eq. 22): a flip is an inverted
  // piece. From the walls' planes of this step, which the contact pass found where the nodes
  // are now (found here only where it did not run). The area is also WSA's S: Heron's area
  // (SPEC, p = (a + b + c) / 2) is the same number, found as |(b - a) x (c - a)| / 2.
  const std::vector<FacePlane<3>>& faces = walls.face_planes();
  std::uint64_t inverted = 0;  // (summed here, not in the member: no store in the loop)
  for (std::size_t t = t_begin; t < t_end; ++t) {
    // (The planes 24 on: the contact pass has read them since they were found, and most are
    // no longer in cache; fetched as met, the loop waited on each, 3D WRA preset 7,000 cycles
    // a step, 6,000 with this.)
    if (t + 24 < t_end) __builtin_prefetch(&faces[tris_[t + 24]]);
    const FacePlane<3>& f = faces[tris_[t]];
    // Inverted: the outward normal points towards the axis (at node a; every point of the
    // plane has normal . x = offset, so the horizontal part is offset - n_z a_z).
    const double a_z = walls.node_position(nodes_[tri_nodes_[t][0]])[2];
    const bool has_area = f.valid();
    const bool flip = has_area && f.offset - f.normal[2] * a_z < 0.0;
    tri_n_[t] = has_area ? (flip ? -f.normal : f.normal) : Vec3{};
    tri_area_[t] = has_area ? f.area : 0.0;
    inverted += flip ? 1 : 0;
  }
  inverted_pieces += inverted;

  // (1) Piece servo velocities. Stiffness-weighted WSA clamps the node speeds instead: a
  // clamp per triangle would cut the pull of the soft triangles and bias the mean.
  const bool stiff_w = spec_.servo == MeshServo::Triangle && spec_.stiffness_weights;
  const bool guard = spec_.overlap_guard > 0.0;  // (the guard reads each triangle's deepest contact: tri_deep_)
  ServoSettings piece_servo = servo;
  if (stiff_w) piece_servo.clamp = false;
  bool clamped = false;
  if (spec_.servo == MeshServo::Ring) {
    for (int k = bottom_; k < top_; ++k) {
      const std::size_t ku = static_cast<std::size_t>(k);
      const double a = frustum(ring_z_[ku], ring_r_[ku], ring_z_[ku + 1], ring_r_[ku + 1]);
      double fn = 0.0, kn = 0.0;
      const std::size_t t0 = ku * per_ring;
      for (std::size_t t = t0; t < t0 + per_ring; ++t) {
        const PieceLoad<3>& l = walls.load(tris_[t]);
        fn += l.normal_force;
        kn += l.kn_sum;
        if (guard) tri_deep_[t] = l.max_overlap;
      }
      const ServoOutput out = servo_velocity<3>(piece_servo, a > 0.0 ? fn / a : 0.0, a, kn, ctx.dt);
      clamped = clamped || out.clamped;
      for (std::size_t t = t0; t < t0 + per_ring; ++t) tri_vel_[t] = out.velocity;
    }
  } else {
    const double v0 = no_contact_speed<3>(piece_servo, ctx.dt);
    const double virtual_stiffness = servo.kn_wall / (servo.d50 * servo.d50);  // per area
    // servo_velocity_at (no integral action) of every triangle, in lanes: the loads side by
    // side first, then the arithmetic without branches (two divisions per triangle).
    for (std::size_t t = t_begin; t < t_end; ++t) {
      const PieceLoad<3>& l = walls.load(tris_[t]);
      tri_force_[t] = l.normal_force;
      tri_kn_[t] = l.kn_sum;
      tri_deep_[t] = l.max_overlap;
    }
    const double target = piece_servo.target_pa, relaxation = piece_servo.relaxation, dt = ctx.dt;
    const bool clamp = piece_servo.clamp;
    bool over_any = false;
    for (std::size_t t = t_begin; t < t_end; ++t) {
      const double s = tri_area_[t], kn = tri_kn_[t];
      const double per_area = s > 0.0 ? 1.0 / s : 0.0;  // (one division for the pressure and the weight)
      const bool touching = kn > 0.0;  // else the virtual stiffness: inward at v0
      const double error = tri_force_[t] * per_area - target;
      const double gain = relaxation * s / ((touching ? kn : 1.0) * dt);
      double v = touching ? gain * (error + 0.0) : -v0;
      const bool over = clamp && std::abs(v) > v0;
      v = over ? std::copysign(v0, v) : v;
      over_any |= over;
      tri_vel_[t] = v;
      tri_stiff_[t] = s > 0.0 ? (touching ? kn * per_area : virtual_stiffness) : 0.0;
    }
    clamped = clamped || over_any;
  }

  // (3) Node velocities: Eq. 20 (interior, full normal) and Eq. 23 (vertex rings).
  const double vb = walls.plane_of(platens.bottom).velocity[2];
  const double vt = walls.plane_of(platens.top).velocity[2];
  const bool area_w = spec_.weights == NodeWeights::Area;
  // Each triangle's raw weight, from one array chosen once (none: every weight 1). A choice per
  // read kept the loops below from running several triangles at a time.
  const double* weights = stiff_w ? tri_stiff_.data() : area_w ? tri_area_.data() : nullptr;
  const double v_max = no_contact_speed<3>(servo, ctx.dt);
  // The node's vector area (its direction only) is read by the projection and the guard,
  // unless the node's own horizontal radius stands in for it.
  const bool need_normal = (spec_.project_normal || guard) && !spec_.radial_nodes;
  find_neighbours();  // (and the active triangles of each node)
  const std::size_t n_node = nodes_.size();
  node_sum_.resize(3 * n_node);
  node_weight_.resize(n_node);
  if (need_normal) node_normal_.resize(n_node);
  if (guard) node_deepest_.resize(n_node);
  // Eq. 20's terms before a node's normalisation: each triangle's servo velocity along its
  // normal, times its raw weight (a node's velocity is their sum over its triangles divided by
  // the sum of its raw weights). By component, so that a run of nodes reads a run of them.
  const std::size_t n_tri = tris_.size();
  tri_push_.resize(3 * n_tri);
  double* const push = tri_push_.data();
  auto push_terms = [&](auto weighted) {  // (a choice per triangle kept the loop from running in lanes)
    for (std::size_t t = t_begin; t < t_end; ++t) {
      const Vec3 p = decltype(weighted)::value ? (weights[t] * tri_vel_[t]) * tri_n_[t]
                                               : tri_vel_[t] * tri_n_[t];  // (1 x: the same bits)
      for (std::size_t c = 0; c < 3; ++c) push[c * n_tri + t] = p[c];
    }
  };
  if (weights) push_terms(std::true_type{});
  else push_terms(std::false_type{});
  // The node loop for each choice of weights, normals and guard (their tests out of the loop
  // over a node's triangles: the compiler did not take them out).
  auto node_pass = [&](auto weighted, auto normals, auto guarded) {
    using Weighted = decltype(weighted);
    using Normals = decltype(normals);
    using Guarded = decltype(guarded);
    const std::size_t i_begin = local_node(bottom_, 0), i_end = local_node(top_, np_ - 1) + 1;
    double* const sum = node_sum_.data();
    // The sums of every node first (Eq. 20 before the normalisation, the raw weights, the
    // vector area, the deepest contact), each in its node's order of triangles: the runs' in
    // lanes (not with the vector area), the others one by one; then the inverses of the weight
    // sums side by side; then the rest node by node.
    constexpr bool kRuns = !Normals::value && simd::kWidth > 1;
    if constexpr (kRuns) {
      using T = simd::wide;
      for (const NodeRun& run : runs_) {
        T s[3] = {simd::splat<T>(0.0), simd::splat<T>(0.0), simd::splat<T>(0.0)};
        T weight = simd::splat<T>(Weighted::value ? 0.0 : static_cast<double>(run.count));  // (a sum of ones, exact)
        T deepest = simd::splat<T>(0.0);
        for (int q = 0; q < run.count; ++q) {
          const std::size_t t = run.tri[static_cast<std::size_t>(q)];
          for (std::size_t c = 0; c < 3; ++c) s[c] += simd::load<T>(push + c * n_tri + t);
          if constexpr (Weighted::value) weight += simd::load<T>(weights + t);
          if constexpr (Guarded::value) {
            const T d = simd::load<T>(tri_deep_.data() + t);
            deepest = simd::select(deepest < d, d, deepest);  // std::max(deepest, d)
          }
        }
        for (std::size_t c = 0; c < 3; ++c) simd::store(sum + c * n_node + run.first, s[c]);
        simd::store(node_weight_.data() + run.first, weight);
        if constexpr (Guarded::value) simd::store(node_deepest_.data() + run.first, deepest);
      }
    }
    for (std::size_t i = i_begin; i < i_end; ++i) {
      if (kRuns && in_run_[i]) continue;
      const NodeNeighbours& nb = neighbours_[i];
      double weight_sum = Weighted::value ? 0.0 : static_cast<double>(nb.tri_count), deepest = 0.0;
      Vec3 v{}, normal{};
      for (int q = 0; q < nb.tri_count; ++q) {
        const std::uint32_t t = nb.tri[static_cast<std::size_t>(q)];
        if constexpr (Weighted::value) weight_sum += weights[t];
        for (std::size_t c = 0; c < 3; ++c) v[c] += push[c * n_tri + t];
        if constexpr (Normals::value) normal += tri_area_[t] * tri_n_[t];
        if constexpr (Guarded::value) deepest = std::max(deepest, tri_deep_[t]);
      }
      for (std::size_t c = 0; c < 3; ++c) sum[c * n_node + i] = v[c];
      node_weight_[i] = weight_sum;
      if constexpr (Normals::value) node_normal_[i] = normal;
      if constexpr (Guarded::value) node_deepest_[i] = deepest;
    }
    for (std::size_t i = i_begin; i < i_end; ++i) {
      const double w = node_weight_[i];
      node_weight_[i] = w > 0.0 ? 1.0 / w : 0.0;
    }
    // Interior nodes simd::kWidth at a time where every lane is an ordinary case (a radial
    // normal or none, every raw weight sum above zero, as many neighbours in each lane): each
    // lane the IEEE operations of the node's own pass below, so the same bits; false where a
    // lane is not such a case (the pass below then takes those nodes one by one). Lanes below
    // `first` are nodes found already (a ring's last lanes, which overlap the ones before):
    // found again, the same bits, and not counted again.
    const bool lanes_apply = simd::kWidth > 1 && !Normals::value && (spec_.radial_nodes || !spec_.project_normal);
    auto node_lanes = [&](std::size_t i0, int first) __attribute__((always_inline)) {
      using T = simd::wide;
      constexpr int L = simd::kWidth;
      const T zero = simd::splat<T>(0.0);
      const T inv_weight = simd::load<T>(node_weight_.data() + i0);
      if (simd::any(inv_weight <= zero)) return false;
      const int n_nb = neighbours_[i0].count;
      for (int l = 1; l < L; ++l)
        if (neighbours_[i0 + static_cast<std::size_t>(l)].count != n_nb) return false;
      if (n_nb == 0 && limit && spec_.node_offset > 0.0) return false;
      T v[3];
      for (std::size_t c = 0; c < 3; ++c) v[c] = simd::load<T>(sum + c * n_node + i0) * inv_weight;
      auto dot3 = [&](const T* a, const T* b) __attribute__((always_inline)) {
        T d = zero;
        for (int c = 0; c < 3; ++c) d += a[c] * b[c];
        return d;
      };
      // The node's horizontal radius direction (node_inv_radius_ x horizontal(x)), once: the
      // radial normal and the offset limit's direction.
      const bool offset_limit = limit && spec_.node_offset > 0.0;
      T radial[3] = {zero, zero, zero};
      const bool side = side_[i0];
      if (spec_.radial_nodes || offset_limit) {
        const T inv_r = simd::load<T>(node_inv_radius_.data() + i0);
        T x[3];
        if (side) simd::load3(walls.node_position(nodes_[i0]).c.data(), x);
        for (int c = 0; c < 2; ++c)
          radial[c] = inv_r * (side ? x[c] : simd::make<T>([&](int l) {
            return walls.node_position(nodes_[i0 + static_cast<std::size_t>(l)])[c];
          }));
        radial[2] = inv_r * zero;
      }
      T normal[3] = {zero, zero, zero};
      if (spec_.radial_nodes) {
        for (int c = 0; c < 3; ++c) normal[c] = radial[c];
        if (spec_.project_normal) {
          const T d = dot3(v, normal);
          for (int c = 0; c < 3; ++c) v[c] = d * normal[c];
        }
      }
      if (stiff_w && servo.clamp) {
        const T s2 = dot3(v, v);
        const auto over = s2 > simd::splat<T>(v_max * v_max);
        if (simd::any(over)) {
          const T scale = simd::splat<T>(v_max) / simd::sqrt(s2);
          for (int c = 0; c < 3; ++c) v[c] = simd::select(over, v[c] * scale, v[c]);
          clamped = true;
        }
      }
      auto held = zero < zero;  // (all false)
      if constexpr (Guarded::value) {
        held = simd::load<T>(node_deepest_.data() + i0) > simd::splat<T>(spec_.overlap_guard);
        const auto stop = held & (dot3(v, normal) < zero);
        for (int c = 0; c < 3; ++c) v[c] = simd::select(stop, zero, v[c]);
        for (int l = first; l < L; ++l) guarded_steps += simd::test(stop, l) ? 1 : 0;
      }
      if (offset_limit) {  // limit_node_offset of an interior node, in lanes
        T r_mean = zero;
        for (int q = 0; q < n_nb; ++q)
          r_mean += side ? simd::load<T>(node_radius_.data() + neighbours_[i0].node[static_cast<std::size_t>(q)])
                         : simd::make<T>([&](int l) {
                             return node_radius_[neighbours_[i0 + static_cast<std::size_t>(l)].node[static_cast<std::size_t>(q)]];
                           });
        r_mean *= simd::splat<T>(1.0 / n_nb);
        const T r = simd::load<T>(node_radius_.data() + i0);
        const T r_lo = r_mean - simd::splat<T>(spec_.node_offset), r_hi = r_mean + simd::splat<T>(spec_.node_offset);
        const T* e = radial;
        const T vr = dot3(v, e);
        const T inv_dt = simd::splat<T>(1.0 / ctx.dt);
        const T lo = (r_lo - r) * inv_dt, hi = (r_hi - r) * inv_dt;
        const T bounded = simd::select(vr < lo, lo, simd::select(hi < vr, hi, vr));  // std::clamp(vr, lo, hi)
        const T abs_vr = simd::select(vr < zero, -vr, vr);
        const T vm = simd::splat<T>(v_max);
        const T cap = simd::select(abs_vr < vm, vm, abs_vr);                           // std::max(|vr|, v_max)
        const T floor = simd::select(held, simd::select(zero < vr, zero, vr), -cap);  // not held: -cap, else min(vr, 0)
        const T b2 = simd::select(bounded < floor, floor, simd::select(cap < bounded, cap, bounded));
        const auto changed = (r > zero) & (bounded != vr) & (b2 != vr);
        const T dv = b2 - vr;
        for (int c = 0; c < 3; ++c) v[c] = simd::select(changed, v[c] + e[c] * dv, v[c]);
        for (int l = first; l < L; ++l) offset_limited_steps += simd::test(changed, l) ? 1 : 0;
      }
      if (side) {
        simd::store3(walls.node_velocity(nodes_[i0]).c.data(), v);
      } else {
        for (int l = 0; l < L; ++l)
          walls.node_velocity(nodes_[i0 + static_cast<std::size_t>(l)]) =
              Vec3{{simd::lane(v[0], l), simd::lane(v[1], l), simd::lane(v[2], l)}};
      }
      return true;
    };
    for (int k = bottom_; k <= top_; ++k) {
      const bool vertex = k == bottom_ || k == top_;
      const std::size_t ring_begin = static_cast<std::size_t>(k) * static_cast<std::size_t>(np_);
      const std::size_t ring_end = ring_begin + static_cast<std::size_t>(np_);
      for (std::size_t i = ring_begin; i < ring_end; ++i) {  // (local_node(k, j) without its wrap)
        if (lanes_apply && !vertex && i + simd::kWidth <= ring_end && node_lanes(i, 0)) {
          i += simd::kWidth - 1;
          continue;
        }
        // The ring's last nodes, fewer than a vector: the last simd::kWidth of the ring in lanes
        // (3D WSA preset: 6 of a ring's 30 nodes, which one by one took a third of the pass).
        if (lanes_apply && !vertex && i + simd::kWidth > ring_end && ring_end - ring_begin >= simd::kWidth &&
            node_lanes(ring_end - simd::kWidth, static_cast<int>(i + simd::kWidth - ring_end))) {
          break;
        }
        const NodeNeighbours& nb = neighbours_[i];
        Vec3 v{{sum[i], sum[n_node + i], sum[2 * n_node + i]}};
        Vec3 normal = Normals::value ? node_normal_[i] : Vec3{};
        const double inv_weight = node_weight_[i];
        const double deepest = Guarded::value ? node_deepest_[i] : 0.0;
        if (inv_weight > 0.0) {
          v *= inv_weight;
        } else if (nb.tri_count > 0) {  // every raw weight zero (stiffness weights): the plain mean
          v = Vec3{};
          for (int q = 0; q < nb.tri_count; ++q) {
            const std::uint32_t t = nb.tri[static_cast<std::size_t>(q)];
            v += tri_vel_[t] * tri_n_[t];
          }
          v *= 1.0 / nb.tri_count;
        }
        if (vertex) {
          v[2] = 0.0;
          normal[2] = 0.0;
        }
        if (spec_.radial_nodes) {  // along the node's own horizontal radius: theta and z stay
          normal = node_inv_radius_[i] * horizontal(walls.node_position(nodes_[i]));
          if (spec_.project_normal) v = dot(v, normal) * normal;  // (a unit normal, or zero)
        } else if (spec_.project_normal) {
          const double l2 = dot(normal, normal);
          v = l2 > 0.0 ? (dot(v, normal) / l2) * normal : Vec3{};
        }
        if (stiff_w && servo.clamp) {
          if (const double s2 = dot(v, v); s2 > v_max * v_max) {  // (a root only when clamped)
            v *= v_max / std::sqrt(s2);
            clamped = true;
          }
        }
        const bool held = Guarded::value && deepest > spec_.overlap_guard;
        if (held && dot(v, normal) < 0.0) {
          v = Vec3{};  // would push its deepest particle further in
          ++guarded_steps;
        }
        if (limit && (spec_.node_offset > 0.0 || vertex)) {
          Vec3 bounded = v;  // (a copy: v itself stays out of memory)
          if (limit_node_offset(walls, k, i, bounded, !held, v_max, ctx.dt)) {
            v = bounded;
            ++offset_limited_steps;
          }
        }
        if (vertex) v[2] = k == bottom_ ? vb : vt;
        walls.node_velocity(nodes_[i]) = v;
      }
    }
  };
  auto with_guard = [&](auto w, auto nn) {
    if (guard) node_pass(w, nn, std::true_type{});
    else node_pass(w, nn, std::false_type{});
  };
  auto with_normals = [&](auto w) {
    if (need_normal) with_guard(w, std::true_type{});
    else with_guard(w, std::false_type{});
  };
  if (weights) with_normals(std::true_type{});
  else with_normals(std::false_type{});
  if (clamped) ++clamped_steps;
}

void FlexibleMesh::find_neighbours() {
  if (rings_found_ == std::array<int, 2>{bottom_, top_} && neighbours_.size() == nodes_.size()) return;
  neighbours_.assign(nodes_.size(), NodeNeighbours{});
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    NodeNeighbours& nb = neighbours_[i];
    const std::size_t ring_begin = i - i % static_cast<std::size_t>(np_);
    for (int q = 0; q < node_tri_count_[i]; ++q) {
      const std::uint32_t t = node_tris_[i][static_cast<std::size_t>(q)];
      if (!triangle_active(t)) continue;
      nb.tri[nb.tri_count++] = t;
      for (const std::uint32_t m : tri_nodes_[t]) {
        const auto seen = nb.node.begin() + nb.count;
        if (m == i || nb.count == 6 || std::find(nb.node.begin(), seen, m) != seen) continue;
        if (m < ring_begin || m >= ring_begin + static_cast<std::size_t>(np_)) nb.other_ring |= std::uint8_t(1u << nb.count);
        nb.node[nb.count++] = m;
      }
    }
  }
  // The runs (lanes of simd::kWidth nodes of one node ring, their q-th triangles side by side).
  constexpr int L = simd::kWidth;
  runs_.clear();
  in_run_.assign(nodes_.size(), 0);
  for (int k = bottom_; L > 1 && k <= top_; ++k)
    for (int j = 0; j + L <= np_;) {
      const std::size_t i = local_node(k, j);
      const NodeNeighbours& n0 = neighbours_[i];
      bool side_by_side = n0.tri_count > 0;
      for (int l = 1; l < L && side_by_side; ++l) {
        const NodeNeighbours& nl = neighbours_[i + static_cast<std::size_t>(l)];
        side_by_side = nl.tri_count == n0.tri_count;
        for (int q = 0; q < n0.tri_count && side_by_side; ++q)
          side_by_side = nl.tri[static_cast<std::size_t>(q)] ==
                         n0.tri[static_cast<std::size_t>(q)] + static_cast<std::uint32_t>(l);
      }
      if (!side_by_side) {
        ++j;
        continue;
      }
      NodeRun run;
      run.first = static_cast<std::uint32_t>(i);
      run.count = n0.tri_count;
      run.tri = n0.tri;
      runs_.push_back(run);
      for (int l = 0; l < L; ++l) in_run_[i + static_cast<std::size_t>(l)] = 1;
      j += L;
    }
  // Lanes from node i whose nodes, and whose q-th neighbours, are each the one before plus 1
  // (interior nodes along a ring): their positions, their neighbours' radii and their
  // velocities read and written side by side, not gathered one by one.
  side_.assign(nodes_.size(), 0);
  for (std::size_t i = 0; L > 1 && i + L <= nodes_.size(); ++i) {
    const NodeNeighbours& n0 = neighbours_[i];
    bool side = true;
    for (int l = 1; l < L && side; ++l) {
      const std::size_t il = i + static_cast<std::size_t>(l);
      const NodeNeighbours& nl = neighbours_[il];
      side = nodes_[il] == nodes_[i] + static_cast<NodeId>(l) && nl.count == n0.count;
      for (int q = 0; q < n0.count && side; ++q)
        side = nl.node[static_cast<std::size_t>(q)] == n0.node[static_cast<std::size_t>(q)] + static_cast<std::uint32_t>(l);
    }
    side_[i] = side ? 1 : 0;
  }
  rings_found_ = {bottom_, top_};
}

inline bool FlexibleMesh::limit_node_offset(const Walls<3>& walls, int k, std::size_t i, Vec3& v, bool may_go_in,
                                     double v_max, double dt) const {
  // The neighbours of node i: the other nodes of its active triangles; those of a vertex node
  // in the next node ring apart.
  const bool vertex = k == bottom_ || k == top_;
  const NodeNeighbours& nb = neighbours_[i];
  double r_mean = 0.0, r_next = 0.0, z_next = 0.0;
  const int n = nb.count;
  int n_next = 0;
  for (int q = 0; q < n; ++q) {
    const std::uint32_t m = nb.node[static_cast<std::size_t>(q)];
    const double rm = node_radius_[m];
    r_mean += rm;
    if (nb.other_ring >> q & 1u) {
      r_next += rm;
      z_next += walls.node_position(nodes_[m])[2];
      ++n_next;
    }
  }
  if (n == 0) return false;
  r_mean *= 1.0 / n;  // (a multiplication: n is one of a few counts, its inverse folded)
  const Vec3 x = walls.node_position(nodes_[i]);
  const double r = node_radius_[i];
  if (r <= 0.0) return false;
  // The radii allowed: r_mean +- node_offset; for a vertex node also r_next +- slope * height
  // of its wall ring (where the two disagree, the slope: the end triangles matter more).
  double r_lo = spec_.node_offset > 0.0 ? r_mean - spec_.node_offset : 0.0;
  double r_hi = spec_.node_offset > 0.0 ? r_mean + spec_.node_offset : std::numeric_limits<double>::infinity();
  if (vertex && spec_.vertex_slope > 0.0 && n_next > 0) {
    r_next /= n_next;
    const double reach = spec_.vertex_slope * std::abs(z_next / n_next - x[2]);
    r_lo = std::max(r_lo, r_next - reach);
    r_hi = std::min(r_hi, r_next + reach);
    if (r_lo > r_hi) r_lo = r_hi = std::clamp(r, r_next - reach, r_next + reach);
  }
  const Vec3 e = node_inv_radius_[i] * horizontal(x);
  const double vr = dot(v, e);
  // The radial speed that keeps r + vr dt within [r_lo, r_hi], no faster than the larger of
  // the servo's own speed and the clamp speed (a node outside is brought back, not snapped),
  // and not inward while the guard holds the node.
  const double inv_dt = 1.0 / dt;  // (hoisted by the inlined caller: one division per pass)
  const double lo = (r_lo - r) * inv_dt, hi = (r_hi - r) * inv_dt;
  double bounded = std::clamp(vr, lo, hi);  // r_lo <= r_hi
  if (bounded == vr) return false;
  const double cap = std::max(std::abs(vr), v_max);
  bounded = std::clamp(bounded, may_go_in ? -cap : std::min(vr, 0.0), cap);
  if (bounded == vr) return false;
  v += (bounded - vr) * e;
  return true;
}

void FlexibleMesh::promote(Walls<3>& walls, bool top, std::uint64_t step) {
  // The wall ring between the old vertex ring and the promoted one is retired.
  const int wall_ring = top ? top_ - 1 : bottom_;
  const int old_vertex = top ? top_ : bottom_;
  const std::size_t t0 = static_cast<std::size_t>(wall_ring * 2 * np_);
  for (std::size_t t = t0; t < t0 + static_cast<std::size_t>(2 * np_); ++t) {
    walls.retire(tris_[t]);
    tri_vel_[t] = 0.0;
  }
  for (int j = 0; j < np_; ++j) walls.node_velocity(nodes_[local_node(old_vertex, j)]) = Vec3{};
  if (top)
    --top_;
  else
    ++bottom_;
  const int nv = top ? top_ : bottom_;
  const double zp = walls.plane_of(top ? platens.top : platens.bottom).point[2];
  for (int j = 0; j < np_; ++j) {
    const NodeId n = nodes_[local_node(nv, j)];
    Vec3 x = walls.node_position(n);
    x[2] = zp;
    walls.set_node_position(n, x);
  }
  ++eliminated_rings;
  events.push_back(fmt::format("step {}: {} node ring {} protruded past the platen: wall ring {} retired, node ring {} "
                               "is the new {} vertex ring ({} wall rings left)",
                               step, top ? "top" : "bottom", nv, wall_ring, nv, top ? "top" : "bottom",
                               active_wall_rings()));
  walls.touch();
}

void FlexibleMesh::after_move(Walls<3>& walls, const StepContext& ctx) {
  const double zb = walls.plane_of(platens.bottom).point[2];
  const double zt = walls.plane_of(platens.top).point[2];
  // Vertex rings ride on the platens.
  for (int k : {bottom_, top_})
    for (std::size_t i = static_cast<std::size_t>(k * np_); i < static_cast<std::size_t>((k + 1) * np_); ++i) {
      const NodeId n = nodes_[i];
      Vec3 x = walls.node_position(n);
      if (x[2] != (k == bottom_ ? zb : zt)) {
        x[2] = k == bottom_ ? zb : zt;
        walls.set_node_position(n, x);
      }
    }
  // Protruding nodes: a whole node ring is promoted if one of its nodes reached its platen.
  const auto crossed = [&](int k, bool top) {
    for (std::size_t i = static_cast<std::size_t>(k * np_); i < static_cast<std::size_t>((k + 1) * np_); ++i) {
      const double z = walls.node_position(nodes_[i])[2];
      if (top ? z >= zt - spec_.promote_gap : z <= zb + spec_.promote_gap) return true;
    }
    return false;
  };
  while (top_ - bottom_ >= 2 && crossed(top_ - 1, true)) promote(walls, true, ctx.index);
  while (top_ - bottom_ >= 2 && crossed(bottom_ + 1, false)) promote(walls, false, ctx.index);
}

double FlexibleMesh::area(const Walls<3>& w) const {
  double a = 0.0;
  if (spec_.servo == MeshServo::Ring) {
    for (int k = bottom_; k < top_; ++k) a += ring_area(w, k);
  } else {
    const std::size_t per_ring = static_cast<std::size_t>(2 * np_);
    for (std::size_t t = static_cast<std::size_t>(bottom_) * per_ring; t < static_cast<std::size_t>(top_) * per_ring;
         ++t) {
      const auto& tn = tri_nodes_[t];
      a += heron_area(w.node_position(nodes_[tn[0]]), w.node_position(nodes_[tn[1]]), w.node_position(nodes_[tn[2]]));
    }
  }
  return a;
}

double FlexibleMesh::pressure(const Walls<3>& w) const {
  const std::size_t per_ring = static_cast<std::size_t>(2 * np_);
  double fn = 0.0;
  for (std::size_t t = static_cast<std::size_t>(bottom_) * per_ring; t < static_cast<std::size_t>(top_) * per_ring; ++t)
    fn += w.load(tris_[t]).normal_force;
  const double a = area(w);
  return a > 0.0 ? fn / a : 0.0;
}

std::vector<PiecePressure> FlexibleMesh::pieces(const Walls<3>& w, const ContactSystem<3>& /*c*/,
                                                const ParticleStore<3>& /*p*/) const {
  std::vector<PiecePressure> out;
  const std::size_t per_ring = static_cast<std::size_t>(2 * np_);
  if (spec_.servo == MeshServo::Ring) {
    out.reserve(static_cast<std::size_t>(active_wall_rings()));
    for (int k = bottom_; k < top_; ++k) {
      double zd, rd, zu, ru;
      ring_stats(w, k, zd, rd);
      ring_stats(w, k + 1, zu, ru);
      const double a = frustum(zd, rd, zu, ru);
      double fn = 0.0, kn = 0.0;
      const std::size_t t0 = static_cast<std::size_t>(k) * per_ring;
      for (std::size_t t = t0; t < t0 + per_ring; ++t) {
        fn += w.load(tris_[t]).normal_force;
        kn += w.load(tris_[t]).kn_sum;
      }
      out.push_back(PiecePressure{static_cast<std::uint32_t>(k), 0.5 * (zd + zu), a > 0.0 ? fn / a : 0.0, kn > 0.0, 0});
    }
  } else {
    out.reserve(active_triangle_count());
    for (std::size_t t = static_cast<std::size_t>(bottom_) * per_ring; t < static_cast<std::size_t>(top_) * per_ring;
         ++t) {
      const auto& tn = tri_nodes_[t];
      const Vec3& a = w.node_position(nodes_[tn[0]]);
      const Vec3& b = w.node_position(nodes_[tn[1]]);
      const Vec3& c = w.node_position(nodes_[tn[2]]);
      const double s = heron_area(a, b, c);
      const PieceLoad<3>& l = w.load(tris_[t]);
      out.push_back(PiecePressure{static_cast<std::uint32_t>(t), (a[2] + b[2] + c[2]) / 3.0,
                                  s > 0.0 ? l.normal_force / s : 0.0, l.kn_sum > 0.0, 0});
    }
  }
  return out;
}

template <class F, class Keep>
void FlexibleMesh::for_each_closed_face(const Walls<3>& w, F&& f, Keep keep) const {
  const std::size_t per_ring = static_cast<std::size_t>(2 * np_);
  for (int k = bottom_; k < top_; ++k) {
    if (!keep(k)) continue;
    for (std::size_t t = static_cast<std::size_t>(k) * per_ring; t < static_cast<std::size_t>(k + 1) * per_ring; ++t) {
      const auto& tn = tri_nodes_[t];
      f(w.node_position(nodes_[tn[0]]), w.node_position(nodes_[tn[1]]), w.node_position(nodes_[tn[2]]));
    }
  }
  // Caps: fans over the vertex rings (at their actual positions, so the surface is closed
  // exactly), from the ring centroid; bottom outward is -z, top +z. Ring nodes run
  // anticlockwise seen from +z.
  for (int k : {bottom_, top_}) {
    Vec3 g{};
    for (int j = 0; j < np_; ++j) g += w.node_position(nodes_[local_node(k, j)]);
    g = g / np_;
    for (int j = 0; j < np_; ++j) {
      const Vec3& p0 = w.node_position(nodes_[local_node(k, j)]);
      const Vec3& p1 = w.node_position(nodes_[local_node(k, j + 1)]);
      if (k == top_)
        f(g, p0, p1);
      else
        f(g, p1, p0);
    }
  }
}

double FlexibleMesh::enclosed_volume(const Walls<3>& w) const {
  // Signed tetrahedra from a reference point on the axis (mid-height), for round-off.
  double zb, rb, zt, rt;
  ring_stats(w, bottom_, zb, rb);
  ring_stats(w, top_, zt, rt);
  const Vec3 o{{0.0, 0.0, 0.5 * (zb + zt)}};
  double v6 = 0.0;
  for_each_closed_face(w, [&](const Vec3& a, const Vec3& b, const Vec3& c) { v6 += dot(a - o, cross(b - o, c - o)); });
  return v6 / 6.0;
}

const FlexibleMesh::Bounds& FlexibleMesh::bounds(const Walls<3>& w) const {
  Bounds& b = bounds_;
  if (b.epoch == w.geometry_epoch()) return b;
  const double inf = std::numeric_limits<double>::infinity();
  b.rmax = 0.0;
  b.ring_zmin.assign(static_cast<std::size_t>(nl_ + 1), inf);
  b.ring_zmax.assign(static_cast<std::size_t>(nl_ + 1), -inf);
  for (int k = bottom_; k <= top_; ++k) {
    double& lo = b.ring_zmin[static_cast<std::size_t>(k)];
    double& hi = b.ring_zmax[static_cast<std::size_t>(k)];
    for (int j = 0; j < np_; ++j) {
      const Vec3& p = w.node_position(nodes_[local_node(k, j)]);
      b.rmax = std::max(b.rmax, horizontal_radius(p));
      lo = std::min(lo, p[2]);
      hi = std::max(hi, p[2]);
    }
  }
  b.zmin = *std::min_element(b.ring_zmin.begin(), b.ring_zmin.end());
  b.zmax = *std::max_element(b.ring_zmax.begin(), b.ring_zmax.end());
  b.epoch = w.geometry_epoch();
  return b;
}

bool FlexibleMesh::contains(const Walls<3>& w, const Vec3& x) const {
  // Quick reject: the surface lies inside the bounding cylinder of its nodes (the horizontal
  // radius is convex, so its maximum over a triangle is at a vertex).
  const Bounds& bd = bounds(w);
  if (horizontal_radius(x) > bd.rmax || x[2] < bd.zmin || x[2] > bd.zmax) return false;
  // The winding number of the closed surface about x is the signed count of the faces a ray
  // from x crosses (+1 leaving through an outward face, -1 entering), for a ray that passes
  // through no edge or vertex: x is inside where it is not 0, as where the solid angle below
  // is 4 pi (or more, folded). The ray goes out horizontally, away from the axis; only a face
  // whose axial range holds x is tested (Moller-Trumbore). A crossing within roundoff of an
  // edge, a vertex or x itself leaves it to the solid angle (one atan2 per face: the escape
  // check's cost under WSA, where some 250 centres per output row come this far).
  Vec3 ray = horizontal(x);
  if (const double l = norm(ray); l > 0.0) ray = ray / l;
  else ray = Vec3{{1.0, 0.0, 0.0}};
  constexpr double kEdge = 1e-9;  // of the barycentric weights and the ray parameter, relative
  int crossings = 0;
  bool unsure = false;
  // (A wall ring whose nodes' axial range, node rings k and k + 1, leaves out x holds no such face.)
  const auto holds_height = [&](int k) {
    const auto lo = static_cast<std::size_t>(k), hi = lo + 1;
    return std::min(bd.ring_zmin[lo], bd.ring_zmin[hi]) <= x[2] && x[2] <= std::max(bd.ring_zmax[lo], bd.ring_zmax[hi]);
  };
  for_each_closed_face(w, [&](const Vec3& a, const Vec3& b, const Vec3& c) {
    if (unsure) return;
    if (std::min({a[2], b[2], c[2]}) > x[2] || std::max({a[2], b[2], c[2]}) < x[2]) return;
    const Vec3 e1 = b - a, e2 = c - a;
    const Vec3 pv = cross(ray, e2);
    const double det = dot(e1, pv);  // -ray . (e1 x e2): < 0 where the ray leaves through the face
    const Vec3 s = x - a;
    const double scale = norm(e1) * norm(e2);
    if (!(std::abs(det) > kEdge * scale)) {  // the ray (nearly) parallel to the face
      if (std::abs(dot(cross(e1, e2), s)) <= kEdge * scale * (norm(s) + norm(e1) + norm(e2))) unsure = true;
      return;  // off its plane: no crossing
    }
    const double inv = 1.0 / det;
    const double u = dot(s, pv) * inv;
    if (u < -kEdge || u > 1.0 + kEdge) return;
    const Vec3 q = cross(s, e1);
    const double v = dot(ray, q) * inv;
    if (v < -kEdge || u + v > 1.0 + kEdge) return;
    const double t = dot(e2, q) * inv;  // along the ray (unit): its distance from x
    const double size = std::sqrt(scale);
    if (t < -kEdge * size) return;  // behind x
    if (t <= kEdge * size || u <= kEdge || v <= kEdge || u + v >= 1.0 - kEdge) {
      unsure = true;  // through an edge or a vertex, or x on the face
      return;
    }
    crossings += det < 0.0 ? 1 : -1;
  }, holds_height);
  if (!unsure) return crossings != 0;
  return contains_by_solid_angle(w, x);
}

bool FlexibleMesh::contains_by_solid_angle(const Walls<3>& w, const Vec3& x) const {
  // Van Oosterom-Strackee solid angle of each outward face seen from x: 4 pi inside, 0 outside.
  double omega = 0.0;
  for_each_closed_face(w, [&](const Vec3& a, const Vec3& b, const Vec3& c) {
    const Vec3 r1 = a - x, r2 = b - x, r3 = c - x;
    const double l1 = norm(r1), l2 = norm(r2), l3 = norm(r3);
    const double num = dot(r1, cross(r2, r3));
    const double den = l1 * l2 * l3 + dot(r1, r2) * l3 + dot(r1, r3) * l2 + dot(r2, r3) * l1;
    omega += 2.0 * std::atan2(num, den);
  });
  return std::abs(omega) > 2.0 * kPi;
}

double FlexibleMesh::triangle_axis_distance2(const Walls<3>& w, std::size_t t) const {
  const auto& tn = tri_nodes_[t];
  double r2 = std::numeric_limits<double>::infinity();
  for (int e = 0; e < 3; ++e) {  // squared distance of the axis from the edge's horizontal image
    const Vec3 a = horizontal(w.node_position(nodes_[tn[static_cast<std::size_t>(e)]]));
    const Vec3 b = horizontal(w.node_position(nodes_[tn[static_cast<std::size_t>((e + 1) % 3)]]));
    const Vec3 ab = b - a;
    const double l2 = dot(ab, ab);
    const double s = l2 > 0.0 ? std::clamp(-dot(a, ab) / l2, 0.0, 1.0) : 0.0;
    r2 = std::min(r2, norm2(a + s * ab));
  }
  return r2;
}

double FlexibleMesh::inner_radius(const Walls<3>& w) const {
  double r2 = std::numeric_limits<double>::infinity();
  const std::size_t per_ring = static_cast<std::size_t>(2 * np_);
  for (std::size_t t = static_cast<std::size_t>(bottom_) * per_ring; t < static_cast<std::size_t>(top_) * per_ring; ++t)
    r2 = std::min(r2, triangle_axis_distance2(w, t));
  // A hair inside, so that roundoff in the test cannot admit a point on the surface.
  return std::isfinite(r2) ? std::sqrt(r2) * (1.0 - 1e-9) : 0.0;
}

void FlexibleMesh::inner_radii(const Walls<3>& w, double z0, double z1, std::span<double> bins,
                               std::size_t sectors) const {
  const double inf = std::numeric_limits<double>::infinity();
  std::fill(bins.begin(), bins.end(), inf);
  sectors = std::max<std::size_t>(sectors, 1);
  const std::size_t heights = bins.size() / sectors;
  if (heights == 0 || !(z1 > z0)) return;
  const double per_bin = static_cast<double>(heights) / (z1 - z0);
  const auto bin = [&](double z) {
    return static_cast<std::size_t>(std::clamp(std::floor((z - z0) * per_bin), 0.0, static_cast<double>(heights - 1)));
  };
  const double per_sector = static_cast<double>(sectors) / (2.0 * kPi);
  const std::size_t per_ring = static_cast<std::size_t>(2 * np_);
  double global2 = inf;
  for (std::size_t t = static_cast<std::size_t>(bottom_) * per_ring; t < static_cast<std::size_t>(top_) * per_ring; ++t) {
    const auto& tn = tri_nodes_[t];
    double lo = inf, hi = -inf;
    for (std::uint32_t n : tn) {
      lo = std::min(lo, w.node_position(nodes_[n])[2]);
      hi = std::max(hi, w.node_position(nodes_[n])[2]);
    }
    double r2 = triangle_axis_distance2(w, t);
    global2 = std::min(global2, r2);
    // The sectors of the nodes' angles (a triangle whose horizontal image misses the axis spans
    // the angles of its corners, less than pi), a hair wider for roundoff; one that may pass
    // over the axis bounds every sector at its heights by zero.
    long s_lo = 0, s_hi = static_cast<long>(sectors) - 1;
    if (sectors > 1) {
      const Vec3& a = w.node_position(nodes_[tn[0]]);
      const double ta = std::atan2(a[1], a[0]);
      double lo_t = 0.0, hi_t = 0.0;
      for (int k = 1; k < 3; ++k) {
        const Vec3& p = w.node_position(nodes_[tn[static_cast<std::size_t>(k)]]);
        const double d = std::remainder(std::atan2(p[1], p[0]) - ta, 2.0 * kPi);
        lo_t = std::min(lo_t, d);
        hi_t = std::max(hi_t, d);
      }
      if (hi_t - lo_t < 0.9 * kPi) {
        s_lo = static_cast<long>(std::floor((ta + lo_t - 1e-9 + kPi) * per_sector));
        s_hi = static_cast<long>(std::floor((ta + hi_t + 1e-9 + kPi) * per_sector));
      } else {
        r2 = 0.0;
      }
    }
    const long n_s = static_cast<long>(sectors);
    for (std::size_t b = bin(lo), last = bin(hi); b <= last; ++b)
      for (long s = s_lo; s <= s_hi; ++s) {
        double& r = bins[b * sectors + static_cast<std::size_t>(((s % n_s) + n_s) % n_s)];
        r = std::min(r, r2);
      }
  }
  // Bins no triangle reaches (none, for a mesh between the platens) take the global radius,
  // inner_radius(); a hair inside, as there.
  for (double& r : bins) {
    const double r2 = std::isfinite(r) ? r : global2;
    r = std::isfinite(r2) ? std::sqrt(r2) * (1.0 - 1e-9) : 0.0;
  }
}

std::vector<std::pair<double, double>> FlexibleMesh::profile(const Walls<3>& w) const {
  std::vector<std::pair<double, double>> out;
  out.reserve(static_cast<std::size_t>(top_ - bottom_ + 1));
  for (int k = bottom_; k <= top_; ++k) {
    double z, r;
    ring_stats(w, k, z, r);
    out.emplace_back(z, r);
  }
  return out;
}

std::size_t FlexibleMesh::folded_pieces(const Walls<3>& w) const {
  const std::size_t per_ring = static_cast<std::size_t>(2 * np_);
  std::size_t folded = 0;
  for (std::size_t t = static_cast<std::size_t>(bottom_) * per_ring; t < static_cast<std::size_t>(top_) * per_ring; ++t) {
    const auto& tn = tri_nodes_[t];
    const Vec3& a = w.node_position(nodes_[tn[0]]);
    const Vec3& b = w.node_position(nodes_[tn[1]]);
    const Vec3& c = w.node_position(nodes_[tn[2]]);
    const double ta = std::atan2(a[1], a[0]);
    const auto dtheta = [&](const Vec3& p) { return std::remainder(std::atan2(p[1], p[0]) - ta, 2.0 * kPi); };
    const double tb = dtheta(b), tc = dtheta(c);
    if (!(tb * (c[2] - a[2]) - tc * (b[2] - a[2]) > 0.0)) ++folded;
  }
  return folded;
}

double FlexibleMesh::max_min_radial_displacement(const Walls<3>& w) const {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (int k = bottom_; k <= top_; ++k)
    for (int j = 0; j < np_; ++j) {
      const double d = horizontal_radius(w.node_position(nodes_[local_node(k, j)])) - spec_.radius_m;
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  return hi - lo;
}

}  // namespace flexdem
