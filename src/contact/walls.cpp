#include "contact/walls.hpp"

#include "contact/pair_kernel.hpp"
#include "core/simd.hpp"

#include <algorithm>
#include <cstddef>
#include <cmath>

namespace flexdem {

namespace {

/// The largest of x and 0, in lanes (exact: the same value as a running std::max from 0).
double largest(const std::vector<double>& x) {
  using T = simd::wide;
  constexpr std::size_t L = simd::kWidth;
  T m = simd::splat<T>(0.0);
  std::size_t i = 0;
  for (; i + L <= x.size(); i += L) {
    const T v = simd::load<T>(x.data() + i);
    m = simd::select(m < v, v, m);
  }
  double out = 0.0;
  for (std::size_t l = 0; l < L; ++l) out = std::max(out, simd::lane(m, static_cast<int>(l)));
  for (; i < x.size(); ++i) out = std::max(out, x[i]);
  return out;
}

}  // namespace

template <int Dim>
PieceId Walls<Dim>::push_piece(PieceKind kind, std::uint32_t index, std::uint16_t group, std::uint16_t material) {
  Piece<Dim> piece;
  piece.kind = kind;
  piece.plane = index;
  piece.group = group;
  piece.material = material;
  pieces_.push_back(piece);
  loads_.push_back({});
  touch();
  return static_cast<PieceId>(pieces_.size() - 1);
}

template <int Dim>
PieceId Walls<Dim>::add_plane(const Plane<Dim>& plane, std::uint16_t group, std::uint16_t material) {
  Plane<Dim> p = plane;
  p.normal = p.normal / norm(p.normal);
  planes_.push_back(p);
  return push_piece(PieceKind::Plane, static_cast<std::uint32_t>(planes_.size() - 1), group, material);
}

template <int Dim>
PieceId Walls<Dim>::add_cylinder(const Cylinder& c, std::uint16_t group, std::uint16_t material) {
  cylinders_.push_back(c);
  return push_piece(PieceKind::Cylinder, static_cast<std::uint32_t>(cylinders_.size() - 1), group, material);
}

template <int Dim>
NodeId Walls<Dim>::add_node(const V& position) {
  node_pos_.push_back(position);
  node_vel_.push_back(V{});
  touch();
  return static_cast<NodeId>(node_pos_.size() - 1);
}

template <int Dim>
PieceId Walls<Dim>::add_piece(std::array<NodeId, Dim> nodes, std::uint16_t group, std::uint16_t material) {
  const PieceId id = push_piece(Dim == 2 ? PieceKind::Segment : PieceKind::Triangle, 0, group, material);
  for (int i = 0; i < Dim; ++i) pieces_[id].nodes[i] = nodes[i];
  return id;
}

template <int Dim>
void Walls<Dim>::retire(PieceId p) {
  pieces_[p].active = false;
  loads_[p] = {};
  touch();
}

template <int Dim>
void Walls<Dim>::clear_loads() {
  std::fill(loads_.begin(), loads_.end(), PieceLoad<Dim>{});
}

template <int Dim>
void Walls<Dim>::advance(double dt) {
  ++geometry_epoch_;
  for (auto& pl : planes_) pl.point += pl.velocity * dt;
  for (auto& c : cylinders_) c.radius += c.radial_velocity * dt;
  if (plane_ref_.size() != planes_.size() || cylinder_ref_.size() != cylinders_.size() ||
      node_ref_.size() != node_pos_.size()) {
    // Pieces added since the last reset (no rebuild yet): the path-length bound, as a fallback.
    double m2 = 0.0;
    for (const auto& pl : planes_) m2 = std::max(m2, norm2(pl.velocity));
    for (const auto& c : cylinders_) m2 = std::max(m2, c.radial_velocity * c.radial_velocity);
    for (const auto& v : node_vel_) m2 = std::max(m2, norm2(v));
    max_motion_ += std::sqrt(m2) * dt;
    rigid_motion_ = max_motion_;
    for (std::size_t n = 0; n < node_pos_.size(); ++n) node_pos_[n] += node_vel_[n] * dt;
    node_disp_.clear();
    piece_motion_fresh_ = false;
    return;
  }
  double d2 = 0.0, dr = 0.0, dn = 0.0;
  for (std::size_t k = 0; k < planes_.size(); ++k) d2 = std::max(d2, norm2(planes_[k].point - plane_ref_[k]));
  for (std::size_t k = 0; k < cylinders_.size(); ++k) dr = std::max(dr, std::abs(cylinders_[k].radius - cylinder_ref_[k]));
  // (Loops the compiler runs in lanes; the largest by largest(), a reduction it does not.)
  for (std::size_t n = 0; n < node_pos_.size(); ++n) node_pos_[n] += node_vel_[n] * dt;
  node_disp_.resize(node_pos_.size());
  for (std::size_t n = 0; n < node_pos_.size(); ++n)
    node_disp_[n] = std::sqrt(norm2(node_pos_[n] - node_ref_[n]));  // node_displacement(n)
  dn = largest(node_disp_);
  // (the square root of the largest square is the largest root: max_motion_ as before)
  rigid_motion_ = std::max({rigid_motion_, std::sqrt(d2), dr});
  max_motion_ = std::max({max_motion_, rigid_motion_, dn});
  piece_motion_fresh_ = false;
}

template <int Dim>
void Walls<Dim>::reset_motion() {
  max_motion_ = 0.0;
  rigid_motion_ = 0.0;
  plane_ref_.resize(planes_.size());
  for (std::size_t k = 0; k < planes_.size(); ++k) plane_ref_[k] = planes_[k].point;
  cylinder_ref_.resize(cylinders_.size());
  for (std::size_t k = 0; k < cylinders_.size(); ++k) cylinder_ref_[k] = cylinders_[k].radius;
  node_ref_ = node_pos_;
  node_cert_ref_ = node_pos_;
  cert_own_ref_ = false;
  node_disp_.assign(node_pos_.size(), 0.0);
  piece_motion_fresh_ = false;
}

template <int Dim>
void Walls<Dim>::refresh_piece_motion() {
  if (piece_motion_fresh_ || node_disp_.size() != node_pos_.size()) return;
  // The nodes' displacements from the certificates' reference: node_disp_ where that is the
  // skin's (no reset_certificates() since reset_motion()).
  const bool own_ref = cert_own_ref_ && node_cert_ref_.size() == node_pos_.size();
  if (own_ref) {
    cert_disp_.resize(node_pos_.size());
    for (std::size_t n = 0; n < node_pos_.size(); ++n) cert_disp_[n] = std::sqrt(norm2(node_pos_[n] - node_cert_ref_[n]));
  }
  const std::vector<double>& disp = own_ref ? cert_disp_ : node_disp_;
  mesh_motion_ = largest(disp);
  constexpr int L = simd::kWidth;
  if (motion_version_ != version_ || piece_motion_.size() != pieces_.size()) {
    // Runs first (runs_first): their bounds found in lanes from consecutive displacements.
    piece_motion_.resize(pieces_.size());
    motion_mesh_.clear();
    motion_rigid_.clear();
    for (auto& column : motion_nodes_) column.clear();
    for (PieceId p = 0; p < pieces_.size(); ++p) (on_nodes(pieces_[p].kind) ? motion_mesh_ : motion_rigid_).push_back(p);
    motion_runs_ = runs_first(motion_mesh_);
    for (const PieceId p : motion_mesh_)
      for (int k = 0; k < Dim; ++k) motion_nodes_[static_cast<std::size_t>(k)].push_back(pieces_[p].nodes[k]);
    motion_version_ = version_;
  }
  for (const PieceId p : motion_rigid_) piece_motion_[p] = max_motion_;
  const std::size_t n_mesh = motion_mesh_.size();
  const PieceId* const mesh = motion_mesh_.data();
  const NodeId* const n0 = motion_nodes_[0].data();
  const NodeId* const n1 = motion_nodes_[1].data();
  const NodeId* const n2 = motion_nodes_[Dim - 1].data();  // (2D: node 1 again)
  const double* const d = disp.data();
  double* const out = piece_motion_.data();
  std::size_t i = 0;
  if constexpr (L > 1) {
    using T = simd::wide;
    for (; i < motion_runs_; i += L) {
      const T a = simd::load<T>(d + n0[i]), b = simd::load<T>(d + n1[i]), c = simd::load<T>(d + n2[i]);
      const T ab = simd::select(a < b, b, a);                  // std::max(a, b)
      simd::store(out + mesh[i], simd::select(ab < c, c, ab));  // std::max(that, c)
    }
  }
  for (; i < n_mesh; ++i) out[mesh[i]] = std::max(std::max(d[n0[i]], d[n1[i]]), d[n2[i]]);
  piece_motion_fresh_ = true;
}

template <int Dim>
typename Walls<Dim>::V Walls<Dim>::point_velocity(PieceId p, const V& x) const {
  const Piece<Dim>& pc = pieces_[p];
  if (pc.kind == PieceKind::Plane) return planes_[pc.plane].velocity;
  if (pc.kind == PieceKind::Cylinder) {
    V radial = x;
    radial[Dim - 1] = 0.0;
    const double rh = norm(radial);
    return rh > 0.0 ? radial * (cylinders_[pc.plane].radial_velocity / rh) : V{};
  }
  if constexpr (Dim == 2) {
    const V& a = node_pos_[pc.nodes[0]];
    const V& b = node_pos_[pc.nodes[1]];
    const double len2 = norm2(b - a);
    double t = len2 > 0.0 ? dot(x - a, b - a) / len2 : 0.0;
    t = std::clamp(t, 0.0, 1.0);
    return (1.0 - t) * node_vel_[pc.nodes[0]] + t * node_vel_[pc.nodes[1]];
  } else {
    // Barycentric weights of x projected on the triangle, clamped to it.
    const V& a = node_pos_[pc.nodes[0]];
    const V& b = node_pos_[pc.nodes[1]];
    const V& c = node_pos_[pc.nodes[2]];
    const V v0 = b - a, v1 = c - a, v2 = x - a;
    const double d00 = dot(v0, v0), d01 = dot(v0, v1), d11 = dot(v1, v1);
    const double d20 = dot(v2, v0), d21 = dot(v2, v1);
    const double den = d00 * d11 - d01 * d01;
    double wb = den != 0.0 ? (d11 * d20 - d01 * d21) / den : 0.0;
    double wc = den != 0.0 ? (d00 * d21 - d01 * d20) / den : 0.0;
    wb = std::clamp(wb, 0.0, 1.0);
    wc = std::clamp(wc, 0.0, 1.0 - wb);
    const double wa = 1.0 - wb - wc;
    return wa * node_vel_[pc.nodes[0]] + wb * node_vel_[pc.nodes[1]] + wc * node_vel_[pc.nodes[2]];
  }
}

/// The planes of simd::lanes<T> triangle pieces (active ones), lane l into *out[l]: the same
/// IEEE operations in every lane as for one (T = double), so a lane is bit-identical to it.
template <int Dim>
template <class T>
void Walls<Dim>::face_plane_lanes(const PieceId* p, FacePlane<Dim>* const* out, bool run) const {
  if constexpr (Dim == 3) {
    using W = kernel::V<T, 3>;
    constexpr int L = simd::lanes<T>;
    auto node = [&](int k) {  // node k of every lane's triangle
      W v;
      if (run) {  // node k of lane l is node k of lane 0 plus l: side by side in node_pos_
        simd::load3(node_pos_[pieces_[p[0]].nodes[k]].c.data(), v.c);
        return v;
      }
      for (int d = 0; d < 3; ++d)
        v.c[d] = simd::make<T>([&](int l) { return node_pos_[pieces_[p[l]].nodes[k]][d]; });
      return v;
    };
    auto minus = [](const W& u, const W& v) { return W{{u.c[0] - v.c[0], u.c[1] - v.c[1], u.c[2] - v.c[2]}}; };
    auto scaled = [](const T& s, const W& v) { return W{{s * v.c[0], s * v.c[1], s * v.c[2]}}; };
    const W a = node(0);
    const W ab = minus(node(1), a), ac = minus(node(2), a);
    const W n = kernel::cross(ab, ac);  // outward, twice the area
    const T length2 = kernel::dot(n, n);
    const T inv2 = simd::splat<T>(1.0) / length2;  // one division per triangle: this runs every step
    const W normal = scaled(simd::sqrt(inv2), n);
    const T area = simd::splat<T>(0.5) * simd::sqrt(length2);
    // Barycentric weight of b at x: ((x - a) x ac) . n / |n|^2 = (x - a) . (ac x n) / |n|^2.
    const W wb = scaled(inv2, kernel::cross(ac, n)), wc = scaled(inv2, kernel::cross(n, ab));
    // Node k's altitude squared over its weight squared: |n|^2 / |opposite edge|^2 (one
    // division for the three).
    const W bc = minus(ac, ab);
    const T ea = kernel::dot(bc, bc), eb = kernel::dot(ac, ac), ec = kernel::dot(ab, ab);
    const T s = length2 / (ea * eb * ec);
    const T offset = kernel::dot(normal, a), offset_b = kernel::dot(wb, a), offset_c = kernel::dot(wc, a);
    const T scale_a = s * eb * ec, scale_b = s * ea * ec, scale_c = s * ea * eb;
#if FLEXDEM_SIMD && defined(__AVX512F__)
    if constexpr (L == 8) {
      // Eight planes of 16 doubles, two cache lines each: the 16 fields of the eight lanes
      // transposed in registers, two 8 x 8 blocks (the lanes taken apart one double at a time
      // cost twice the arithmetic).
      static_assert(sizeof(FacePlane<Dim>) == 128 && offsetof(FacePlane<Dim>, weight) == 56 &&
                    offsetof(FacePlane<Dim>, edge_scale) == 104);
      const T valid = simd::select(length2 > simd::splat<T>(0.0), scale_a, simd::splat<T>(0.0));  // (invalidate())
      const T fields[16] = {normal.c[0], normal.c[1], normal.c[2], offset, area, offset_b, offset_c, wb.c[0],
                            wb.c[1],     wb.c[2],     wc.c[0],     wc.c[1], wc.c[2], valid,  scale_b, scale_c};
      for (int half = 0; half < 2; ++half) {
        __m512d r[8], a[4], b[4];
        for (int k = 0; k < 8; ++k) r[k] = reinterpret_cast<__m512d>(fields[8 * half + k]);
        for (int k = 0; k < 4; ++k) {
          // (the masked forms: GCC 12's plain ones pass an undefined operand it then flags)
          a[k] = _mm512_mask_unpacklo_pd(r[2 * k], 0xff, r[2 * k], r[2 * k + 1]);  // fields 2k, 2k+1 of lanes 0, 2, 4, 6
          b[k] = _mm512_mask_unpackhi_pd(r[2 * k], 0xff, r[2 * k], r[2 * k + 1]);  // of lanes 1, 3, 5, 7
        }
        // 128-bit blocks: [x.0, x.2, y.0, y.2] (0x88) and [x.1, x.3, y.1, y.3] (0xDD)
        auto even = [](__m512d x, __m512d y) { return _mm512_mask_shuffle_f64x2(x, 0xff, x, y, 0x88); };
        auto odd = [](__m512d x, __m512d y) { return _mm512_mask_shuffle_f64x2(x, 0xff, x, y, 0xDD); };
        auto columns = [&](const __m512d* x, int lane0) {  // lanes lane0, +2, +4, +6 from x[0..3]
          const __m512d lo0 = even(x[0], x[1]), lo1 = even(x[2], x[3]), hi0 = odd(x[0], x[1]), hi1 = odd(x[2], x[3]);
          _mm512_store_pd(reinterpret_cast<double*>(out[lane0]) + 8 * half, even(lo0, lo1));
          _mm512_store_pd(reinterpret_cast<double*>(out[lane0 + 4]) + 8 * half, odd(lo0, lo1));
          _mm512_store_pd(reinterpret_cast<double*>(out[lane0 + 2]) + 8 * half, even(hi0, hi1));
          _mm512_store_pd(reinterpret_cast<double*>(out[lane0 + 6]) + 8 * half, odd(hi0, hi1));
        };
        columns(a, 0);
        columns(b, 1);
      }
      return;
    }
#endif
    for (int l = 0; l < L; ++l) {
      FacePlane<Dim>& f = *out[l];
      auto at = [l](const W& v) { return V{{simd::lane(v.c[0], l), simd::lane(v.c[1], l), simd::lane(v.c[2], l)}}; };
      f.normal = at(normal);
      f.offset = simd::lane(offset, l);
      f.weight = {at(wb), at(wc)};
      f.weight_offset = {simd::lane(offset_b, l), simd::lane(offset_c, l)};
      f.edge_scale = {simd::lane(scale_a, l), simd::lane(scale_b, l), simd::lane(scale_c, l)};
      f.area = simd::lane(area, l);
      if (!(simd::lane(length2, l) > 0.0)) f.invalidate();
    }
  } else {
    (void)p, (void)out;
  }
}

template <int Dim>
void Walls<Dim>::face_plane(PieceId p, FacePlane<Dim>& f) const {
  f.invalidate();
  if constexpr (Dim == 3) {
    const Piece<Dim>& pc = pieces_[p];
    if (!pc.active || pc.kind != PieceKind::Triangle) return;
    FacePlane<Dim>* out = &f;
    face_plane_lanes<double>(&p, &out, false);
  }
}

template <int Dim>
std::size_t Walls<Dim>::runs_first(std::vector<PieceId>& pieces) const {
  constexpr std::size_t L = simd::kWidth;
  if (L == 1) return 0;
  std::vector<PieceId> runs, others, run;
  auto follows = [&](PieceId q, PieceId p) {
    if (q != p + 1) return false;
    for (int k = 0; k < Dim; ++k)
      if (pieces_[q].nodes[k] != pieces_[p].nodes[k] + 1) return false;
    return true;
  };
  for (const PieceId p : pieces) {
    if (!run.empty() && !follows(p, run.back())) {
      others.insert(others.end(), run.begin(), run.end());
      run.clear();
    }
    run.push_back(p);
    if (run.size() == L) {
      runs.insert(runs.end(), run.begin(), run.end());
      run.clear();
    }
  }
  others.insert(others.end(), run.begin(), run.end());
  const std::size_t n_runs = runs.size();
  runs.insert(runs.end(), others.begin(), others.end());
  pieces = std::move(runs);
  return n_runs;
}

template <int Dim>
const std::vector<FacePlane<Dim>>& Walls<Dim>::face_planes() {
  if (face_epoch_ == geometry_epoch_ && face_.size() == pieces_.size()) return face_;
  if constexpr (Dim == 3) {
    // The active triangles, simd::kWidth at a time (the rest one by one); other pieces invalid.
    // Which pieces those are changes only with the version.
    constexpr int L = simd::kWidth;
    if (face_.size() != pieces_.size() || face_version_ != version_) {
      // Runs first (runs_first): their nodes read as L consecutive nodes (a standalone loop of
      // the 3D WRA mesh's planes in cache -16%; in a run, where the planes' stores bound it, -2%).
      face_.resize(pieces_.size());
      face_pieces_.clear();
      for (PieceId p = 0; p < pieces_.size(); ++p) {
        const Piece<Dim>& pc = pieces_[p];
        if (pc.active && pc.kind == PieceKind::Triangle) face_pieces_.push_back(p);
        else face_[p].invalidate();
      }
      face_runs_ = runs_first(face_pieces_);
      face_version_ = version_;
      node_tri_start_.assign(node_pos_.size() + 1, 0);
      for (PieceId p : face_pieces_)
        for (NodeId n : pieces_[p].nodes) ++node_tri_start_[n + 1];
      for (std::size_t n = 0; n < node_pos_.size(); ++n) node_tri_start_[n + 1] += node_tri_start_[n];
      node_tri_.resize(node_tri_start_.back());
      std::vector<std::uint32_t> fill(node_tri_start_.begin(), node_tri_start_.end() - 1);
      for (PieceId p = 0; p < pieces_.size(); ++p)  // (in id order in every node's list)
        if (pieces_[p].active && pieces_[p].kind == PieceKind::Triangle)
          for (NodeId n : pieces_[p].nodes) node_tri_[fill[n]++] = p;
      tri_across_.assign(pieces_.size(), {kNoPiece, kNoPiece, kNoPiece});
      for (PieceId p : face_pieces_) {
        const auto& nodes = pieces_[p].nodes;
        for (int k = 0; k < 3; ++k) {
          const NodeId a = nodes[static_cast<std::size_t>((k + 1) % 3)], b = nodes[static_cast<std::size_t>((k + 2) % 3)];
          for (const PieceId t : triangles_at(a)) {
            const auto& tn = pieces_[t].nodes;
            if (t != p && (tn[0] == b || tn[1] == b || tn[2] == b)) {
              tri_across_[p][static_cast<std::size_t>(k)] = t;
              break;
            }
          }
        }
      }
    }
    std::size_t k = 0;
    for (; k + L <= face_pieces_.size(); k += L) {
      FacePlane<Dim>* out[L];
      for (int l = 0; l < L; ++l) out[l] = &face_[face_pieces_[k + static_cast<std::size_t>(l)]];
      face_plane_lanes<simd::wide>(&face_pieces_[k], out, k < face_runs_);
    }
    for (; k < face_pieces_.size(); ++k) {
      FacePlane<Dim>* out = &face_[face_pieces_[k]];
      face_plane_lanes<double>(&face_pieces_[k], &out, false);
    }
  } else {
    face_.assign(pieces_.size(), FacePlane<Dim>{});  // (no triangles in 2D: every plane invalid)
  }
  face_epoch_ = geometry_epoch_;
  return face_;
}

template class Walls<2>;
template class Walls<3>;

}  // namespace flexdem
