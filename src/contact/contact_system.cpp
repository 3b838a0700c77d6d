#include "contact/contact_system.hpp"

#include "contact/pair_kernel.hpp"
#include "core/profile.hpp"
#include "core/simd.hpp"

#include <algorithm>
#include <numeric>
#include <thread>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

namespace flexdem {

namespace {

/// History carried across a rebuild, looked up by a sorted key.
template <class Key, class H>
struct HistoryIndex {
  std::vector<std::pair<Key, H>> entries;
  void sort() {
    std::sort(entries.begin(), entries.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
  }
  const H* find(const Key& k) const {
    auto it = std::lower_bound(entries.begin(), entries.end(), k,
                               [](const auto& e, const Key& key) { return e.first < key; });
    return it != entries.end() && it->first == k ? &it->second : nullptr;
  }
};

template <int Dim>
bool is_zero(const ContactHistory<Dim>& h) {
  return norm2(h.shear_force) == 0.0 && norm2(h.rolling_moment) == 0.0;
}

// An edge's nodes are sorted, a vertex's is its node twice: a piece holds either when it has
// both (no branch on the kind).
bool piece_has_feature(const std::array<NodeId, 3>& nodes, int count, const Feature& f) {
  bool h0 = false, h1 = false;
  for (int k = 0; k < count; ++k) {
    h0 = h0 || nodes[static_cast<std::size_t>(k)] == f.nodes[0];
    h1 = h1 || nodes[static_cast<std::size_t>(k)] == f.nodes[1];
  }
  return f.kind != FeatureKind::Face && h0 && h1;
}

}  // namespace

template <int Dim>
typename ContactSystem<Dim>::Saved ContactSystem<Dim>::save(const ParticleStore<Dim>& p) const {
  Saved s;
  s.build_id = row_id_;
  s.build_position = pos_at_build_;
  for (std::size_t e = 0; e < pair_j_.size(); ++e) {  // (the rows, then the patches' pairs)
    const ContactHistory<Dim> h = pair_history(e);
    if (is_zero(h)) continue;
    s.pair_a.push_back(p.id[pair_i_[e]]);
    s.pair_b.push_back(p.id[pair_j_[e]]);
    s.pair_hist.push_back(h);
  }
  for (const auto* rows : {&wall_rows_, &patched_rows_})
    for (const WallRow& row : *rows)
      for (std::uint32_t e = row.first; e < row.last; ++e) {
        if (is_zero(wall_hist_[e])) continue;
        s.wall_particle.push_back(p.id[row.slot]);
        s.wall_piece.push_back(wall_piece_[e]);
        s.wall_hist.push_back(wall_hist_[e]);
      }
  return s;
}

template <int Dim>
std::optional<ContactHistory<Dim>> ContactSystem<Dim>::find_history(const ParticleStore<Dim>& p, ParticleId a,
                                                                    ParticleId b) const {
  for (std::size_t e = 0; e < pair_j_.size(); ++e) {
    const ParticleId x = p.id[pair_i_[e]], y = p.id[pair_j_[e]];
    if (x == a && y == b) return pair_history(e);
    if (x == b && y == a) return reversed(pair_history(e));
  }
  return std::nullopt;
}

template <int Dim>
const ContactStats& ContactSystem<Dim>::stats() const {
  if (force_sum_stale_) {
    // |F| = |F_s - F_n n| = sqrt(F_n^2 + |F_s|^2): the stored shear force lies in the contact
    // plane. In list order, whatever the thread count.
    // The lists of the last pass: the current ones, or those a rebuild since has put aside.
    const bool before = force_sum_of_previous_;
    const auto& pair_fn = before ? previous_.pair_fn : pair_fn_;
    const auto& pair_shear = before ? previous_.pair_shear : pair_shear_;
    const auto& wall_fn = before ? previous_.wall_fn : wall_fn_;
    const auto& wall_hist = before ? previous_.wall_hist : wall_hist_;
    double sum = 0.0;
    for (std::size_t e = 0; e < pair_fn.size(); ++e)
      if (pair_fn[e] > 0.0) sum += std::sqrt(pair_fn[e] * pair_fn[e] + norm2(pair_shear[e]));
    for (std::size_t e = 0; e < wall_fn.size(); ++e)
      if (wall_fn[e] > 0.0) sum += std::sqrt(wall_fn[e] * wall_fn[e] + norm2(wall_hist[e].shear_force));
    stats_.contact_force_sum = sum;
    force_sum_stale_ = false;
  }
  return stats_;
}

template <int Dim>
std::array<double, Dim * Dim> ContactSystem<Dim>::particle_virial(const ParticleStore<Dim>& p) const {
  std::array<double, Dim * Dim> w{};
  if (pair_start_.size() != p.size() + 1) return w;
  for (std::size_t e = 0; e < pair_j_.size(); ++e) {  // (the rows in order, then the patches' pairs)
    if (pair_fn_[e] == 0.0) continue;  // not touching
    const std::uint32_t i = pair_i_[e];
    V xj = p.position[pair_j_[e]];
    if (!pair_img_.empty()) xj += image_shift_[pair_img_[e]];
    const V d = xj - p.position[i];  // from i to j
    const double dist = norm(d);
    if (dist == 0.0) continue;
    // The force on i: the stored shear force (in the contact plane) minus the normal force along n.
    const V f = pair_shear_[e] - (pair_fn_[e] / dist) * d;
    for (int a = 0; a < Dim; ++a)
      for (int b = 0; b < Dim; ++b) w[static_cast<std::size_t>(a * Dim + b)] -= f[a] * d[b];
  }
  return w;
}

template <int Dim>
bool ContactSystem<Dim>::lists_invalid(const ParticleStore<Dim>& particles, const Walls<Dim>& walls) const {
  return stale_ || walls.version() != walls_version_ || pos_at_build_.size() != particles.size();
}

template <int Dim>
void ContactSystem<Dim>::skin_extent(const ParticleStore<Dim>& particles, SlotRange items, double& d2,
                                     double& grown) const {
  const V* x = particles.position.data();
  const V* x0 = pos_at_build_.data();
  const double* r = particles.radius.data();
  const double* r0 = radius_at_build_.data();
  const double* w = skin_weight_.data();
  // simd::kWidth slots at a time, each lane the scalar loop's operations (norm2's: the squares
  // summed from x, then y, then z, no fused multiply-add), the components taken apart from
  // the vectors' rows in registers (simd::load3); a maximum is the same whatever the grouping.
  // (Four scalar maxima, 2.2% of the 3D paper preset's samples: the loop was not vectorised.)
  std::size_t i = items.first;
  if constexpr (simd::kWidth > 1) {
    using T = simd::wide;
    constexpr int L = simd::kWidth;
    T m = simd::splat<T>(d2), g = simd::splat<T>(grown);
    const double* xf = reinterpret_cast<const double*>(x);
    const double* x0f = reinterpret_cast<const double*>(x0);
    for (; i + L <= items.last; i += L) {
      T a[Dim], b[Dim];
      if constexpr (Dim == 3) {
        simd::load3(xf + 3 * i, a);
        simd::load3(x0f + 3 * i, b);
      } else {
        simd::load2(xf + 2 * i, a);
        simd::load2(x0f + 2 * i, b);
      }
      T sum = (a[0] - b[0]) * (a[0] - b[0]);
      for (int d = 1; d < Dim; ++d) sum = sum + (a[d] - b[d]) * (a[d] - b[d]);
      const T v = sum * simd::load<T>(w + i);
      m = m < v ? v : m;  // std::max's choice, lane by lane
      const T gr = simd::load<T>(r + i) - simd::load<T>(r0 + i);
      g = g < gr ? gr : g;
    }
    for (int l = 0; l < L; ++l) {
      d2 = std::max(d2, m[l]);
      grown = std::max(grown, g[l]);
    }
  }
  for (; i < items.last; ++i) {
    d2 = std::max(d2, norm2(x[i] - x0[i]) * w[i]);
    grown = std::max(grown, r[i] - r0[i]);
  }
}

template <int Dim>
bool ContactSystem<Dim>::skin_used_up(double d2max, double grown, const Walls<Dim>& walls) const {
  // Particle i has moved at most a s_i (a = dmax / s_half, with the growth), its own skin at
  // least s_half: a pair listed neither way had a gap of s_i + s_j at the build, still open
  // while a <= 1. A piece p has moved at most m_p, with a gap of s_i + s_p: still open while
  // m_p - s_p <= (1 - a) s_i, at worst s_i = s_half. For a mesh piece m_p - s_p is at most the
  // largest of its nodes' displacement less their own skin (s_p is the largest own skin).
  const double half = 0.5 * settings_.skin;
  const double dmax = std::sqrt(d2max) + grown;
  if (dmax > half) return true;
  const double open = half - dmax;  // (1 - a) s_half
  if (walls.max_motion() - half <= open) return false;  // every own skin at least s_half
  const std::span<const double> disp = walls.node_displacements();
  if (disp.size() != node_skin_.size()) return true;  // not known
  double excess = walls.rigid_motion() - half;
  for (std::size_t k = 0; k < disp.size(); ++k) excess = std::max(excess, disp[k] - node_skin_[k]);
  return excess > open;
}

template <int Dim>
bool ContactSystem<Dim>::needs_rebuild(const ParticleStore<Dim>& particles, const Walls<Dim>& walls) const {
  if (lists_invalid(particles, walls)) return true;
  // Displacement plus radius growth (radius expansion) since the lists were built.
  const std::size_t n = particles.size();
  double d2max = 0.0, grown = 0.0;
  auto check = [&](SlotRange items, double& d2, double& g) { skin_extent(particles, items, d2, g); };
  const int nt = n >= kParallelMin ? resolve_threads(threads_) : 1;
  if (nt <= 1) {
    check(SlotRange{0, n}, d2max, grown);
  } else {
    // Maxima: the same whichever thread checked which slots, so the blocks are shared out.
    ChunkShares& shares = check_shares_;
    shares.reset(n, nt, 2048);
    FLEXDEM_OMP(parallel num_threads(nt) reduction(max : d2max, grown))
    shares.share(thread_index(), team_size(), [&](SlotRange items) { check(items, d2max, grown); });
  }
  return skin_used_up(d2max, grown, walls);
}

template <int Dim>
bool ContactSystem<Dim>::update(const ParticleStore<Dim>& particles, Walls<Dim>& walls) {
  if (!needs_rebuild(particles, walls)) return false;
  rebuild(particles, walls, false);
  return true;
}

template <int Dim>
bool ContactSystem<Dim>::needs_full_rebuild(const ParticleStore<Dim>& particles, const Walls<Dim>& walls) const {
  if (!needs_rebuild(particles, walls)) return false;
  PatchPlan plan;
  return !plan_patch(particles, walls, plan);
}

template <int Dim>
bool ContactSystem<Dim>::refresh(ParticleStore<Dim>& particles, Walls<Dim>& walls) {
  if (!needs_rebuild(particles, walls)) return false;
  if (try_patch(particles, walls)) return false;
  refresh_now(particles, walls);
  return true;
}

template <int Dim>
StepWork ContactSystem<Dim>::step(ParticleStore<Dim>& particles, Walls<Dim>& walls, const StepContext& ctx,
                                  const IntegratorSettings<Dim>& motion) {
  const std::size_t n = particles.size();
  const int nt = n >= kParallelMin ? resolve_threads(threads_) : 1;
  StepWork w;
  const double rebuilt0 = stats_.rebuild_seconds;
  if (nt <= 1 || lists_invalid(particles, walls)) {  // the check on its own (one thread: no fork to save)
    const auto t0 = std::chrono::steady_clock::now();
    refresh(particles, walls);
    w.detect = seconds_since(t0);
    w.moving = force_pass(particles, walls, ctx, true, &motion).moving;
    return w;
  }
  const PassTimes t = force_pass(particles, walls, ctx, true, &motion, true);
  w.detect = t.checking;
  w.moving = t.moving;
  if (t.checked_stale) {  // the skin is used up: patch or rebuild, then the pass (the check done)
    if (!try_patch(particles, walls)) refresh_now(particles, walls);
    w.detect += stats_.rebuild_seconds - rebuilt0;
    w.moving = force_pass(particles, walls, ctx, true, &motion).moving;
  }
  return w;
}

template <int Dim>
void ContactSystem<Dim>::refresh_now(ParticleStore<Dim>& particles, Walls<Dim>& walls) {
  const auto t0 = std::chrono::steady_clock::now();
  if (periodic_.any()) {
    // Centres back into the box (history is by identity: the image code changes, not the pair).
    for (int d = 0; d < Dim; ++d) {
      if (!periodic_.periodic[d]) continue;
      const double lo = periodic_.lo[d], hi = periodic_.hi[d], L = hi - lo;
      for (std::size_t i = 0; i < particles.n_local; ++i) {
        double& x = particles.position[i][d];
        if (x >= lo && x < hi) continue;
        const double k = std::floor((x - lo) / L);
        x -= k * L;
        if (x >= hi) x -= L;  // roundoff of a centre just below hi
        if (x < lo) x = lo;
        particles.reference[i][d] -= k * L;
      }
    }
  }
  const bool sorted = settings_.spatial_sort && particles.n_local > 1;
  if (sorted) sort_slots(particles);
  rebuild(particles, walls, sorted);
  stats_.rebuild_seconds += seconds_since(t0);
}

template <int Dim>
bool ContactSystem<Dim>::plan_patch(const ParticleStore<Dim>& particles, const Walls<Dim>& walls,
                                    PatchPlan& plan) const {
  // A patch keeps the lists of everyone else: it pays while the particles past kPatchFrom of
  // their skins are few (the lists' end then waits for the others, at most kPatchFrom of theirs),
  // the walls' term holds for the others' displacements once the nodes past kPatchFrom of what
  // those leave open have wider skins, and the patches since the build stay a small share
  // (their pairs and rows run on one thread).
  plan.slots.clear();
  plan.nodes.clear();
  plan.rows.clear();
  if (!settings_.patch_lists || periodic_.any() || lists_invalid(particles, walls)) return false;
  const std::size_t n = particles.size();
  // (At n / 1000 and n / 200, the 3D WSA preset rebuilt 18 times, 13 at these; no fewer at n / 200 and n / 50.)
  const std::size_t at_once = std::max<std::size_t>(4, n / 400), in_all = std::max<std::size_t>(8, n / 100);
  if (patched_slots_.size() >= in_all || pair_j_.size() - extra_begin_ > pair_start_[n] / 50 ||
      patched_rows_.size() > std::max<std::size_t>(16, n / 50))
    return false;
  const double half = 0.5 * settings_.skin;
  const double from2 = kPatchFrom * kPatchFrom * half * half;  // (skin_extent's measure)
  double rest = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (particles.radius[i] != radius_at_build_[i]) return false;  // grown: a rebuild
    const double d2 = norm2(particles.position[i] - pos_at_build_[i]) * skin_weight_[i];
    if (d2 > from2) {
      if (plan.slots.size() == at_once) return false;
      plan.slots.push_back(static_cast<std::uint32_t>(i));
    } else {
      rest = std::max(rest, d2);
    }
  }
  if (patched_slots_.size() + plan.slots.size() > in_all) return false;
  // The walls' term (skin_used_up) with the others' displacement: what it leaves open.
  const double open = half - std::sqrt(rest);
  if (walls.rigid_motion() - half > open) return false;
  if (walls.max_motion() - half > kPatchFrom * open) {
    const std::span<const double> disp = walls.node_displacements();
    if (disp.size() != node_skin_.size()) return false;  // not known
    const double factor = std::max(settings_.own_skin_factor, 1.0), cap = 2.0 * settings_.skin;
    for (std::size_t k = 0; k < disp.size(); ++k) {
      if (disp[k] - node_skin_[k] <= kPatchFrom * open) continue;
      const double wider = std::min(std::max(node_skin_[k], factor * disp[k]), cap);
      if (disp[k] - wider > kPatchFrom * open || plan.nodes.size() == at_once) return false;
      plan.nodes.push_back({static_cast<NodeId>(k), wider});
    }
  }
  if (plan.nodes.empty()) return !plan.slots.empty();
  // The particles (not patched now) within r_i + s_i + s_p + m_p of a widened node's piece p
  // (from their anchors, with its wider skin), whose rows do not hold it yet.
  std::vector<double> skin(node_skin_);
  std::vector<std::uint8_t> widened(skin.size(), 0);
  for (const auto& [node, wider] : plan.nodes) skin[node] = wider, widened[node] = 1;
  std::vector<std::uint8_t> taken(n, 0);
  for (const std::uint32_t i : plan.slots) taken[i] = 1;
  const double wide = particles.max_radius() + half;  // no reach_ is longer
  for (PieceId p = 0; p < walls.piece_count(); ++p) {
    const Piece<Dim>& pc = walls.piece(p);
    if (!pc.active || !on_nodes(pc.kind)) continue;
    bool touched = false;
    for (int k = 0; k < Dim; ++k) touched = touched || widened[pc.nodes[k]];
    if (!touched) continue;
    const MeshBox b = mesh_box(walls, p, skin);
    V lo = b.lo, hi = b.hi;
    for (int d = 0; d < Dim; ++d) {
      lo[d] -= wide + b.skin + b.moved;
      hi[d] += wide + b.skin + b.moved;
    }
    auto consider = [&](std::uint32_t i) {
      if (taken[i]) return;
      const double reach = reach_[i] + b.skin + b.moved;
      if (!(closest_on_piece(walls, p, pos_at_build_[i]).distance2 < reach * reach)) return;
      if (const WallRow* row = row_of(i);
          row && std::find(wall_piece_.begin() + row->first, wall_piece_.begin() + row->last, p) !=
                     wall_piece_.begin() + row->last)
        return;  // (rows are short, and not in piece order: NearPiece::order)
      taken[i] = 1;
      plan.rows.push_back(i);
    };
    grid_.for_each_in_box(lo, hi, [&](std::uint32_t i) {
      if (patched_.empty() || !patched_[i]) consider(i);
    });
    for (const std::uint32_t i : patched_slots_) consider(i);
  }
  std::sort(plan.rows.begin(), plan.rows.end());
  return patched_rows_.size() + plan.slots.size() + plan.rows.size() <= std::max<std::size_t>(16, n / 50);
}

template <int Dim>
const typename ContactSystem<Dim>::WallRow* ContactSystem<Dim>::row_of(std::uint32_t i) const {
  if (!patched_row_of_.empty() && patched_row_of_[i] >= 0) return &patched_rows_[static_cast<std::size_t>(patched_row_of_[i])];
  const auto it = std::lower_bound(wall_rows_.begin(), wall_rows_.end(), i,
                                   [](const WallRow& w, std::uint32_t slot) { return w.slot < slot; });
  return it != wall_rows_.end() && it->slot == i ? &*it : nullptr;
}

template <int Dim>
typename ContactSystem<Dim>::MeshBox ContactSystem<Dim>::mesh_box(const Walls<Dim>& walls, PieceId p,
                                                                  const std::vector<double>& skins) {
  const Piece<Dim>& pc = walls.piece(p);
  MeshBox m{p, walls.node_position(pc.nodes[0]), walls.node_position(pc.nodes[0]), 0.0, 0.0};
  for (int k = 0; k < Dim; ++k) {
    m.skin = std::max(m.skin, skins[pc.nodes[k]]);
    m.moved = std::max(m.moved, walls.node_displacement(pc.nodes[k]));
    for (int d = 0; d < Dim; ++d) {
      m.lo[d] = std::min(m.lo[d], walls.node_position(pc.nodes[k])[d]);
      m.hi[d] = std::max(m.hi[d], walls.node_position(pc.nodes[k])[d]);
    }
  }
  return m;
}

template <int Dim>
void ContactSystem<Dim>::patch(const ParticleStore<Dim>& particles, const Walls<Dim>& walls, const PatchPlan& plan) {
  const std::size_t n = particles.size();
  const double half = 0.5 * settings_.skin, rmax = particles.max_radius();
  const double factor = settings_.own_skin_factor;
  if (patched_.size() != n) patched_.assign(n, 0);
  if (patched_row_of_.size() != n) patched_row_of_.assign(n, -1);
  // (1) Each particle's anchor is where it is now, its own skin as a rebuild would give it (from
  // its displacement since the last anchor): the check measures it from there on. The nodes'
  // wider skins.
  for (const std::uint32_t i : plan.slots) {
    const double r = particles.radius[i];
    double own = half;
    if (factor > 0.0) {
      const double cap = (half + (rmax - r)) * (1.0 - 1e-12);  // (as own_skins)
      own = std::max(half, std::min(factor * std::sqrt(norm2(particles.position[i] - pos_at_build_[i])), cap));
    }
    reach_[i] = r + own;
    skin_weight_[i] = (half / own) * (half / own);
    pos_at_build_[i] = particles.position[i];
    if (!patched_[i]) {
      patched_[i] = 1;
      patched_slots_.push_back(i);
    }
  }
  for (const auto& [node, skin] : plan.nodes) node_skin_[node] = skin;
  // (2) Pairs within r_i + s_i + r_j + s_j of the others' anchors (the rule of a build: a pair
  // listed neither way keeps its gap while each stays within its own skin of its anchor). The
  // grid holds the anchors of the build; those patched since are looked at apart.
  const auto key_of = [&](std::uint32_t a, std::uint32_t b) {
    return PairIds{std::min(particles.id[a], particles.id[b]), std::max(particles.id[a], particles.id[b])};
  };
  auto listed = [&](std::uint32_t a, std::uint32_t b) {  // slots a < b
    const auto row_first = pair_jid_.begin() + pair_start_[a], row_last = pair_jid_.begin() + pair_start_[a + 1];
    if (std::binary_search(row_first, row_last, particles.id[b])) return true;  // (rows by partner id)
    const PairIds key = key_of(a, b);
    const auto it = extra_at(extra_index_, key);
    return it != extra_index_.end() && it->first == key;
  };
  auto consider = [&](std::uint32_t i, std::uint32_t j) {
    if (j == i) return;
    const double reach = reach_[i] + reach_[j];
    if (!(norm2(pos_at_build_[j] - pos_at_build_[i]) < reach * reach)) return;
    const std::uint32_t a = std::min(i, j), b = std::max(i, j);
    if (listed(a, b)) return;
    const PairIds key = key_of(a, b);
    extra_index_.insert(extra_at(extra_index_, key), {key, static_cast<std::uint32_t>(pair_j_.size())});
    pair_i_.push_back(a);
    pair_j_.push_back(b);
    pair_jid_.push_back(particles.id[b]);
    pair_shear_.push_back(V{});
    pair_roll_.push_back(R{});
    pair_fn_.push_back(0.0);
  };
  const double wide = rmax + half;  // no reach_ is longer
  for (const std::uint32_t i : plan.slots) {
    const V& x = pos_at_build_[i];
    V lo = x, hi = x;
    for (int d = 0; d < Dim; ++d) {
      lo[d] -= reach_[i] + wide;
      hi[d] += reach_[i] + wide;
    }
    grid_.for_each_in_box(lo, hi, [&](std::uint32_t j) {
      if (!patched_[j]) consider(i, j);
    });
    for (const std::uint32_t j : patched_slots_) consider(i, j);
  }
  // (3) Wall rows, from each one's anchor: every active piece within r_i + s_i + s_p of it, the
  // piece's motion since the build added (the rule of a build, for the piece where it was
  // then). Their gaps are left to recertify(), which follows (and clears the histories of
  // entries clear of their pieces). The mesh pieces' boxes, skins and motions once.
  const double rigid = walls.rigid_motion(), inf = std::numeric_limits<double>::infinity();
  std::vector<MeshBox> mesh;
  std::vector<PieceId> solid;  // the planes and cylinders
  for (PieceId p = 0; p < walls.piece_count(); ++p) {
    const Piece<Dim>& pc = walls.piece(p);
    if (!pc.active) continue;
    if (on_nodes(pc.kind)) mesh.push_back(mesh_box(walls, p, node_skin_));
    else solid.push_back(p);
  }
  // The boxes kBlock at a time (a membrane's pieces lie in piece order around its rings), each
  // block's the union of its boxes widened by their skins and motions, and by a little more
  // than the roundoff of the sums (of the coordinates and of the longest reach, rmax + half and
  // the widest skin and motion): a centre farther than its own reach from a block's is clear
  // of every piece in it. (One box after another, a patch spent 0.35 ms of its 1.1 on the 3D
  // WSA preset's 1,600 triangles.)
  constexpr std::size_t kBlock = 16;
  std::vector<std::pair<V, V>> blocks((mesh.size() + kBlock - 1) / kBlock);
  auto block_end = [&](std::size_t k) { return std::min(mesh.size(), (k + 1) * kBlock); };
  for (std::size_t k = 0; k < blocks.size(); ++k) {
    auto& [lo, hi] = blocks[k];
    for (int d = 0; d < Dim; ++d) lo[d] = inf, hi[d] = -inf;
    double widest = 0.0;
    for (std::size_t m = k * kBlock; m < block_end(k); ++m) {
      const MeshBox& b = mesh[m];
      widest = std::max(widest, b.skin + b.moved);
      for (int d = 0; d < Dim; ++d) {
        lo[d] = std::min(lo[d], b.lo[d] - (b.skin + b.moved));
        hi[d] = std::max(hi[d], b.hi[d] + (b.skin + b.moved));
      }
    }
    for (int d = 0; d < Dim; ++d) {
      const double slack = 1e-9 * (std::abs(lo[d]) + std::abs(hi[d]) + widest + rmax + half);
      lo[d] -= slack, hi[d] += slack;
    }
  }
  // The particles whose rows change: the patched ones and the plan's.
  std::vector<std::uint32_t> rows = plan.slots;
  rows.insert(rows.end(), plan.rows.begin(), plan.rows.end());
  std::vector<NearPiece> near;
  for (const std::uint32_t i : rows) {
    const V x = pos_at_build_[i];
    near.clear();
    for (const PieceId p : solid) {
      const Piece<Dim>& pc = walls.piece(p);
      if (pc.kind == PieceKind::Plane) {
        if (plane_distance(walls.plane_of(p), x).distance < reach_[i] + half + rigid) near.push_back({p});
      } else if (pc.kind == PieceKind::Cylinder) {
        if (cylinder_distance(walls.cylinder_of(p), x).distance < reach_[i] + half + rigid) near.push_back({p});
      }
    }
    for (std::size_t k = 0; k < blocks.size(); ++k) {
      const auto& [lo, hi] = blocks[k];
      bool clear = false;
      for (int d = 0; d < Dim; ++d) clear = clear || x[d] < lo[d] - reach_[i] || x[d] > hi[d] + reach_[i];
      if (clear) continue;
      for (std::size_t m = k * kBlock; m < block_end(k); ++m) {
        const MeshBox& b = mesh[m];
        const double reach = reach_[i] + b.skin + b.moved;
        bool apart = false;
        for (int d = 0; d < Dim; ++d) apart = apart || x[d] < b.lo[d] - reach || x[d] > b.hi[d] + reach;
        if (apart) continue;
        if (const ClosestPoint<Dim> cp = closest_on_piece(walls, b.piece, x); cp.distance2 < reach * reach)
          near.push_back({b.piece, cp.distance2, cp.feature.kind == FeatureKind::Face});
      }
    }
    std::sort(near.begin(), near.end(), [](const NearPiece& a, const NearPiece& b) { return a.order() < b.order(); });
    WallRow* old = row_of(i);  // of its last patch, or of the build
    const auto first = static_cast<std::uint32_t>(wall_piece_.size());
    bool meshed = false;
    const std::uint32_t q = old ? old->first : 0, q_end = old ? old->last : 0;
    for (const NearPiece& c : near) {  // (as a build orders a row: NearPiece::order)
      const PieceId p = c.piece;
      const auto at = static_cast<std::uint32_t>(
          std::find(wall_piece_.begin() + q, wall_piece_.begin() + q_end, p) - wall_piece_.begin());
      wall_piece_.push_back(p);
      wall_hist_.push_back(ContactHistory<Dim>{});
      wall_fn_.push_back(0.0);
      wall_point_.push_back(V{});
      wall_gap_.push_back(-inf);
      wall_held_.emplace_back();
      meshed = meshed || on_nodes(walls.piece(p).kind);
      if (at < q_end) {
        wall_hist_.back() = wall_hist_[at];
        wall_fn_.back() = wall_fn_[at];
        wall_point_.back() = wall_point_[at];
      }
    }
    if (old) {  // emptied: its entries hold no history, and no pass reads them
      for (std::uint32_t e = old->first; e < old->last; ++e) {
        wall_hist_[e] = ContactHistory<Dim>{};
        wall_fn_[e] = 0.0;
      }
      old->first = old->last;
      old->meshed = false;
      old->min_gap = -inf;
    }
    const auto last = static_cast<std::uint32_t>(wall_piece_.size());
    if (last == first) {
      patched_row_of_[i] = -1;
      continue;
    }
    patched_row_of_[i] = static_cast<std::int32_t>(patched_rows_.size());
    patched_rows_.push_back({i, first, last, meshed, particles.position[i], particles.radius[i]});
  }
  ++stats_.patches;
}

template <int Dim>
bool ContactSystem<Dim>::try_patch(const ParticleStore<Dim>& particles, Walls<Dim>& walls) {
  const auto t0 = std::chrono::steady_clock::now();
  const bool planned = plan_patch(particles, walls, patch_plan_);
  if (planned) {
    patch(particles, walls, patch_plan_);
    recertify(particles, walls);
  }
  stats_.rebuild_seconds += seconds_since(t0);
  return planned;
}

template <int Dim>
void ContactSystem<Dim>::recertify(const ParticleStore<Dim>& particles, Walls<Dim>& walls) {
  // A held certificate still standing is carried over, less what its centre and pieces used
  // of it since it was found (its margin to the new reference: the motions add); certify_held
  // finds only the others again.
  walls.refresh_piece_motion();
  const std::span<const double> moved = walls.piece_motion();
  for (auto* rows : {&wall_rows_, &patched_rows_})
    for (WallRow& row : *rows) {
      if (!row.meshed || row.first == row.last) continue;
      if constexpr (Dim == 3) {
        const double dx = std::sqrt(norm2(particles.position[row.slot] - row.x0));
        for (std::uint32_t e = row.first; e < row.last; ++e) {
          HeldCertificate& h = wall_held_[e];
          if (!(h.margin > 0.0)) continue;
          h.margin = moved.empty() ? -std::numeric_limits<double>::infinity()
                     : h.margin - dx - static_cast<double>(h.k) * std::max(moved[wall_piece_[e]], moved[h.across]);
        }
      }
      row.x0 = particles.position[row.slot];
      row.r0 = particles.radius[row.slot];
      certify(row, walls, [&](std::uint32_t e) {
        const ClosestPoint<Dim> cp = closest_on_piece(walls, wall_piece_[e], row.x0);
        return NearPiece{wall_piece_[e], cp.distance2, cp.feature.kind == FeatureKind::Face};
      });
    }
  walls.reset_certificates();
}

namespace {
/// v[base + k] = v[base + order[k]] for k < order.size() (a row's entries reordered).
template <class Vector>
void permute_row(Vector& v, std::size_t base, const std::vector<std::uint32_t>& order) {
  thread_local std::vector<typename Vector::value_type> moved;
  moved.clear();
  for (const std::uint32_t k : order) moved.push_back(v[base + k]);
  std::copy(moved.begin(), moved.end(), v.begin() + static_cast<std::ptrdiff_t>(base));
}
}  // namespace

template <int Dim>
template <class Nearest>
void ContactSystem<Dim>::certify(WallRow& row, const Walls<Dim>& walls, Nearest&& nearest) {
  // An entry clear of its piece (a gap > 0) does not touch in the next pass, which would clear
  // its history: cleared here, so that a row skipped whole holds none (the same bits). Only
  // mesh entries have a gap; the others keep -inf. (Written only where there is a history,
  // which the normal force marks, as the pass's clear(): most entries hold none.)
  double least = std::numeric_limits<double>::infinity();
  row_face_.assign(row.last - row.first, 0);
  for (std::uint32_t e = row.first; e < row.last; ++e) {
    if (on_nodes(walls.piece(wall_piece_[e]).kind)) {
      const NearPiece near = nearest(e);
      wall_gap_[e] = std::sqrt(near.distance2) - row.r0;
      row_face_[e - row.first] = near.face;
    }
    if (wall_gap_[e] > 0.0 && wall_fn_[e] != 0.0) {
      wall_hist_[e] = ContactHistory<Dim>{};
      wall_fn_[e] = 0.0;
    }
    least = std::min(least, wall_gap_[e]);
  }
  row.min_gap = least;
  // The entries in order of their gaps (the others', -inf, first; ties as they were), so that
  // the pass can end the row at the first entry the walls' motion cannot close (wall_rows).
  const std::uint32_t m = row.last - row.first;
  const double* gap = wall_gap_.data() + row.first;
  if (!std::is_sorted(gap, gap + m)) {
    row_order_.resize(m);
    std::iota(row_order_.begin(), row_order_.end(), 0u);
    std::stable_sort(row_order_.begin(), row_order_.end(), [&](std::uint32_t a, std::uint32_t b) { return gap[a] < gap[b]; });
    permute_row(wall_piece_, row.first, row_order_);
    permute_row(wall_hist_, row.first, row_order_);
    permute_row(wall_fn_, row.first, row_order_);
    permute_row(wall_point_, row.first, row_order_);
    permute_row(wall_gap_, row.first, row_order_);
    permute_row(wall_held_, row.first, row_order_);
    permute_row(row_face_, 0, row_order_);
  }
  row.live_end = row.first;
  for (std::uint32_t e = row.first; e < row.last; ++e)
    if (wall_fn_[e] != 0.0) row.live_end = e + 1;
  certify_held(row, walls, row_face_.data());
}

template <int Dim>
void ContactSystem<Dim>::certify_held(const WallRow& row, const Walls<Dim>& walls, const std::uint8_t* face) {
  if constexpr (Dim == 3) {
    // A node moving up to a tenth of the shortest side (of either triangle) keeps the bound's
    // planes from folding. What is left of the margin keeps both projections' weights clear of
    // the pass's 1e-9 (their roundoff far below), and the projection a millionth of the radius
    // from the shared edge's line: were the face across not touching, this entry's distance
    // (at least that of the face's plane and that in-plane distance, squared and summed) is
    // then above the radius by far more than roundoff. Entries farther than a quarter radius
    // from their triangle are left to their gaps (counted on the 3D presets: a held
    // certificate clears no more of them; half the certificates found).
    constexpr double kFraction = 0.1, kWeightMargin = 4e-9, kEdgeMargin = 1e-6, kFarGap = 0.25;
    auto triangle = [&](PieceId p) {
      const Piece<Dim>& pc = walls.piece(p);
      return pc.active && pc.kind == PieceKind::Triangle;
    };
    auto node = [&](PieceId p, int k) -> const Vec3& {
      return walls.node_position(walls.piece(p).nodes[static_cast<std::size_t>(k)]);
    };
    auto past_lines = [&](PieceId p, int& past) { return lines_past(row.x0, node(p, 0), node(p, 1), node(p, 2), past); };
    auto lines = [&](PieceId p) { return edge_lines(row.x0, node(p, 0), node(p, 1), node(p, 2), kFraction); };
    if (row.min_gap > kFarGap * row.r0) return;  // every entry left to its gap (those carried stand)
    for (std::uint32_t e = row.first; e < row.last; ++e) {
      HeldCertificate& cert = wall_held_[e];
      if (cert.margin > 0.0) continue;  // carried over (recertify)
      cert = HeldCertificate{};
      const PieceId g = wall_piece_[e];
      int past = -1;  // the node of g opposite the one edge whose line the projection is past
      if (face[e - row.first] || !triangle(g) || !(wall_gap_[e] <= kFarGap * row.r0) || past_lines(g, past) != 1)
        continue;
      const auto& gn = walls.piece(g).nodes;
      const Feature edge = detail::edge(gn[static_cast<std::size_t>((past + 1) % 3)], gn[static_cast<std::size_t>((past + 2) % 3)]);
      for (std::uint32_t f = row.first; f < row.last; ++f) {  // the triangle across that edge
        const PieceId q = wall_piece_[f];
        if (q == g || !triangle(q) || !piece_has_feature(walls.piece(q).nodes, 3, edge)) continue;
        if (!face[f - row.first]) break;  // not onto its interior (the margin below checks it)
        const EdgeLines lg = lines(g), lq = lines(q);
        if (!lg.valid || !lq.valid) break;
        double margin = -lg.d[static_cast<std::size_t>(past)], k = 0.0;
        for (int j = 0; j < 3; ++j) {
          const auto u = static_cast<std::size_t>(j);
          if (j != past) margin = std::min(margin, lg.d[u]);
          margin = std::min(margin, lq.d[u]);
          k = std::max({k, lg.k_node[u], lq.k_node[u]});
        }
        margin -= kWeightMargin * std::max(lg.longest, lq.longest) + kEdgeMargin * row.r0;
        // (k times the motion below the margin: the motion below delta_max)
        margin = std::min(margin, k * std::min(lg.delta_max, lq.delta_max));
        if (!(k < 1e30)) break;  // (a sliver's: kept in a float below)
        float kf = static_cast<float>(k);  // (rounded up)
        if (static_cast<double>(kf) < k) kf = std::nextafter(kf, std::numeric_limits<float>::infinity());
        if (margin > 0.0) cert = {margin, kf, q};
        break;
      }
    }
  }
}

template <int Dim>
void ContactSystem<Dim>::sort_slots(ParticleStore<Dim>& particles) {
  const std::size_t n = particles.size();
  grid_.build(std::span<const V>(particles.position), 2.0 * particles.max_radius() + settings_.skin,
              std::max<std::size_t>(8 * n, 64));
  // Local slots in cell order (within a cell by slot: stable); ghosts keep theirs. Row-major cell
  // order, not Morton: measured on the tiled dense packing, Morton was as fast at 27,600 spheres
  // and 10-25% slower at 220,800 (the neighbours of a row-major sweep lie in nine sequential
  // streams, which the hardware prefetcher follows; Z-order jumps at every block boundary).
  // How far ahead of its rows the pass meets partners first: the average count of slots in a
  // stencil's reach of cells, a little more (kLeadMargin). Where a cell layer fits in L2, the
  // partners there are still in cache, and the pass does not prefetch (kLeadFrom).
  const std::size_t cells = grid_.cell_count();
  const std::size_t lead = cells > 0 ? n * grid_.stencil_reach() / cells + kLeadMargin : 0;
  lead_ = lead_enabled_ && lead >= kLeadFrom ? lead : 0;
  std::vector<std::uint32_t> order;
  order.reserve(n);
  for (std::uint32_t s : grid_.cell_order())
    if (s < particles.n_local) order.push_back(s);
  for (std::size_t s = particles.n_local; s < n; ++s) order.push_back(static_cast<std::uint32_t>(s));
  bool identity = true;
  for (std::size_t k = 0; k < n && identity; ++k) identity = order[k] == k;
  if (identity) return;
  particles.permute(order, sort_scratch_);
  std::vector<std::uint32_t> new_of_old(n);
  for (std::size_t k = 0; k < n; ++k) new_of_old[order[k]] = static_cast<std::uint32_t>(k);
  grid_.renumber(new_of_old);
  moved_from_ = std::move(order);
}

namespace {

/// Room for n elements and a quarter more: a list that grows a little at each rebuild is
/// not reallocated (and its fresh pages faulted in) every time.
template <class T, class A>
void reserve_for(std::vector<T, A>& v, std::size_t n) {
  if (v.capacity() < n) v.reserve(n + n / 4);
}

/// Sorts each CSR row of `values` by key(value) (rows are short: insertion sort).
template <class T, class Key>
void sort_rows(const std::vector<std::uint32_t>& start, std::vector<T>& values, Key key) {
  for (std::size_t r = 0; r + 1 < start.size(); ++r) {
    for (std::uint32_t a = start[r] + 1; a < start[r + 1]; ++a) {
      const T v = values[a];
      const auto kv = key(v);
      std::uint32_t b = a;
      for (; b > start[r] && key(values[b - 1]) > kv; --b) values[b] = values[b - 1];
      values[b] = v;
    }
  }
}

/// CSR rows from (row, value) items by a counting sort (order within a row: as found).
template <class T>
void counting_csr(std::size_t rows, const std::vector<std::pair<std::uint32_t, T>>& items,
                  std::vector<std::uint32_t>& start, std::vector<T>& values) {
  start.assign(rows + 1, 0);
  for (const auto& it : items) ++start[it.first + 1];
  for (std::size_t r = 0; r < rows; ++r) start[r + 1] += start[r];
  values.resize(items.size());
  std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
  for (const auto& it : items) values[fill[it.first]++] = it.second;
}

}  // namespace

template <int Dim>
void ContactSystem<Dim>::own_skins(const ParticleStore<Dim>& particles, const Walls<Dim>& walls,
                                   const std::vector<std::uint32_t>& old_of, std::size_t old_rows) {
  const std::size_t n = particles.size();
  const double half = 0.5 * settings_.skin;
  const double factor = settings_.own_skin_factor;
  const double rmax = particles.max_radius();
  // Particles: `factor` times the displacement over the last lists' life (through a periodic
  // seam, the nearest image's), at most half the skin plus rmax - r_i (so that r_i + s_i
  // stays within rmax + s_half, and every pair's reach within the cells' size).
  reach_.resize(n);
  skin_weight_.resize(n);
  const bool known = factor > 0.0 && pos_at_build_.size() == old_rows;
  for (std::size_t k = 0; k < n; ++k) {
    const double r = particles.radius[k];
    double own = half;
    if (const std::size_t o = old_of[k]; known && o < old_rows) {
      V dx = particles.position[k] - pos_at_build_[o];
      for (int d = 0; d < Dim; ++d)
        if (periodic_.periodic[d]) {
          const double period = periodic_.hi[d] - periodic_.lo[d];
          dx[d] -= period * std::round(dx[d] / period);
        }
      const double cap = (half + (rmax - r)) * (1.0 - 1e-12);  // (a margin above the roundoff of the reaches)
      own = std::max(half, std::min(factor * std::sqrt(norm2(dx)), cap));
    }
    reach_[k] = r + own;
    skin_weight_[k] = (half / own) * (half / own);
  }
  // Nodes: `factor` times their displacement since the last build, at most 2 skin.
  const std::size_t nodes = walls.node_count();
  node_skin_.resize(nodes);
  for (std::size_t k = 0; k < nodes; ++k) {
    const double moved = factor > 0.0 ? walls.node_displacement(static_cast<NodeId>(k)) : 0.0;
    node_skin_[k] = std::max(half, std::min(factor * moved, 2.0 * settings_.skin));
  }
}

template <int Dim>
void ContactSystem<Dim>::rebuild(const ParticleStore<Dim>& particles, Walls<Dim>& walls, bool grid_built) {
  // The sum of the last pass is found on first use, from its lists: once this rebuild has put
  // them aside (previous_), those; unless they are the ones it reuses (a second rebuild
  // without a pass between), then now. (Found at every rebuild, it cost a pass over the pairs
  // each time: 0.9 ms of WSA's 8 ms rebuilds on the 3D preset.)
  if (force_sum_stale_ && force_sum_of_previous_) (void)stats();
  force_sum_of_previous_ = true;
  const std::size_t n = particles.size();
  const double skin = settings_.skin;
  const double half = 0.5 * skin;
  const double rmax = particles.max_radius();

  // The old lists, for the history transfer. Swapped, not moved: the new lists are built in
  // the buffers of the lists before (their capacity kept: fresh pages cost a fault each, and
  // in a virtual machine the faults took more time than the rest of the rebuild).
  Lists& old = previous_;
  old.pair_start.swap(pair_start_);
  old.pair_jid.swap(pair_jid_);
  old.pair_shear.swap(pair_shear_);
  old.pair_roll.swap(pair_roll_);
  old.pair_fn.swap(pair_fn_);
  old.wall_start.swap(wall_start_);
  old.wall_piece.swap(wall_piece_);
  old.wall_hist.swap(wall_hist_);
  old.wall_fn.swap(wall_fn_);
  old.wall_point.swap(wall_point_);
  old.row_id.swap(row_id_);
  // The patches' state since the last build (with the lists it refers to), for the history.
  old.extra_index.swap(extra_index_);
  old.patched_rows.swap(patched_rows_);
  old.patched_row_of.swap(patched_row_of_);
  extra_index_.clear();
  patched_rows_.clear();
  patched_row_of_.clear();
  patched_.clear();
  patched_slots_.clear();
  const auto& old_pair_start = old.pair_start;
  const auto& old_pair_jid = old.pair_jid;
  const auto& old_pair_shear = old.pair_shear;
  const auto& old_pair_roll = old.pair_roll;
  const auto& old_pair_fn = old.pair_fn;
  const auto& old_wall_start = old.wall_start;
  const auto& old_wall_piece = old.wall_piece;
  const auto& old_wall_hist = old.wall_hist;
  const auto& old_wall_fn = old.wall_fn;
  const auto& old_wall_point = old.wall_point;
  const auto& old_row_id = old.row_id;
  std::vector<std::uint32_t> moved_from;
  moved_from.swap(moved_from_);

  // Restored history (checkpoint), keyed by identity.
  using PairKey = std::pair<ParticleId, ParticleId>;
  using WallKey = std::pair<ParticleId, PieceId>;
  HistoryIndex<PairKey, ContactHistory<Dim>> restored_pairs;
  HistoryIndex<WallKey, ContactHistory<Dim>> restored_walls;
  const bool from_restored = has_restored_;
  if (from_restored) {
    for (std::size_t k = 0; k < restored_.pair_a.size(); ++k) {  // seen from the lower identity
      const auto a = restored_.pair_a[k], b = restored_.pair_b[k];
      const auto& h = restored_.pair_hist[k];
      restored_pairs.entries.push_back({{std::min(a, b), std::max(a, b)}, a < b ? h : reversed(h)});
    }
    for (std::size_t k = 0; k < restored_.wall_particle.size(); ++k)
      restored_walls.entries.push_back({{restored_.wall_particle[k], restored_.wall_piece[k]}, restored_.wall_hist[k]});
    restored_pairs.sort();
    restored_walls.sort();
    has_restored_ = false;
    restored_ = {};
  }

  // The old row of each slot: where refresh() moved it from, checked by identity; a slot
  // whose particle came from elsewhere (slots exchanged by hand) is looked up by identity.
  const std::size_t old_rows = old_row_id.size();
  std::vector<std::uint32_t> old_of(n, static_cast<std::uint32_t>(old_rows));
  if (old_rows > 0) {  // (restored: the checkpoint's build, for the own skins only)
    std::vector<std::pair<ParticleId, std::uint32_t>> old_by_id;
    for (std::size_t k = 0; k < n; ++k) {
      const ParticleId id = particles.id[k];
      const std::size_t guess = moved_from.size() == n ? moved_from[k] : k;
      if (guess < old_rows && old_row_id[guess] == id) {
        old_of[k] = static_cast<std::uint32_t>(guess);
        continue;
      }
      if (old_by_id.empty()) {
        old_by_id.reserve(old_rows);
        for (std::size_t s = 0; s < old_rows; ++s) old_by_id.push_back({old_row_id[s], static_cast<std::uint32_t>(s)});
        std::sort(old_by_id.begin(), old_by_id.end());
      }
      const auto it = std::lower_bound(old_by_id.begin(), old_by_id.end(), std::pair<ParticleId, std::uint32_t>{id, 0});
      if (it != old_by_id.end() && it->first == id) old_of[k] = it->second;
    }
  }

  if (!grid_built)
    grid_.build(std::span<const V>(particles.position), 2.0 * rmax + skin, std::max<std::size_t>(8 * n, 64));
  own_skins(particles, walls, old_of, old_rows);

  // Particle pairs within r_i + r_j + s_i + s_j, owned by the lower slot, rows sorted by partner id
  // (so the lists do not depend on the thread count). In cell order a row's partners then lie
  // ahead of it (but through a periodic seam): what a sweep reads of a particle it reads before
  // the particle's own row or in it, and a thread reads the next block's particles, not the
  // previous one's. (Cells of 2 rmax + skin: no reach is longer, see own_skins.)
  const int nt = n >= kParallelMin ? resolve_threads(threads_) : 1;
  auto& found = found_;
  if (found.size() < static_cast<std::size_t>(nt)) found.resize(static_cast<std::size_t>(nt));
  for (auto& f : found) f.clear();
  const std::size_t cells = grid_.cell_count();
  const bool periodic = periodic_.any();
  for (int c = 0; c < kImageCodes<Dim>; ++c) image_shift_[static_cast<std::size_t>(c)] = grid_.image_shift(c);
  if (row_count_.size() < static_cast<std::size_t>(nt)) row_count_.resize(static_cast<std::size_t>(nt));
  // Each thread finds the pairs of the cell chunks it takes and counts them per row; then the
  // rows' starts, each thread's place in every row, and each thread writes its own pairs. The
  // order within a row depends on who found what; the sort by partner below removes it.
  build_shares_.reset(cells, nt, 64);
  pair_start_.resize(n + 1);
  pair_start_[0] = 0;
  std::size_t np = 0;
  FLEXDEM_OMP(parallel num_threads(nt) if (nt > 1))
  {
    const int t = thread_index(), m = team_size();
    // Filled in a local (its buffer the thread's list of the last build, given back below):
    // the threads' lists lie side by side, and each push through one stored its end into the
    // cache line the other thread pushes into.
    std::vector<Found> pairs = std::move(found[static_cast<std::size_t>(t)]);
    pairs.reserve(n * (Dim == 2 ? 4 : 8) / static_cast<std::size_t>(m) + 16);
    if (t == test_delay_.first) std::this_thread::sleep_for(test_delay_.second);
    // A cell's neighbourhood gathered once for its particles: its own slots, then its runs',
    // as columns, each position as seen from the cell (the image's shift added) and its reach
    // (radius plus own skin). Each particle
    // is then tested against those after it in one flat loop, its hits noted branch-free.
    const auto order = grid_.cell_order();
    std::array<std::vector<double>, Dim> nx;
    std::vector<double> nr;
    std::vector<std::uint32_t> nslot, hits;
    std::vector<std::uint8_t> ncode;
    build_shares_.share(t, m, [&](SlotRange mine) {
      grid_.for_each_neighbourhood(mine.first, mine.last, [&](std::uint32_t b0, std::uint32_t e0,
                                                              const typename CellGrid<Dim>::Run* runs, int count) {
        std::size_t total = e0 - b0;
        for (int r = 0; r < count; ++r) total += runs[r].end - runs[r].begin;
        if (nr.size() < total) {
          for (auto& col : nx) col.resize(total);
          nr.resize(total);
          nslot.resize(total);
          ncode.resize(total);
          hits.resize(total);
        }
        std::size_t at = 0;
        auto gather = [&](std::uint32_t first, std::uint32_t last, int code) {
          const bool shifted = code != kNoImage<Dim>;
          const V shift = shifted ? image_shift_[static_cast<std::size_t>(code)] : V{};
          for (std::uint32_t k = first; k < last; ++k, ++at) {
            const std::uint32_t s = order[k];
            const V x = shifted ? particles.position[s] + shift : particles.position[s];
            for (int d = 0; d < Dim; ++d) nx[static_cast<std::size_t>(d)][at] = x[d];
            nr[at] = reach_[s];
            nslot[at] = s;
            ncode[at] = static_cast<std::uint8_t>(code);
          }
        };
        gather(b0, e0, kNoImage<Dim>);
        for (int r = 0; r < count; ++r) gather(runs[r].begin, runs[r].end, runs[r].code);
        for (std::size_t a = 0; a < e0 - b0; ++a) {
          const std::uint32_t i = nslot[a];
          const V xi = particles.position[i];
          const double ri = nr[a];
          // The same operations as norm2(x_j - x_i) < (reach_i + reach_j)^2. (In vectors of 8 with
          // AVX-512's compress: 3D -5%, 2D +5%; this loop is portable.)
          std::size_t found = 0;
          for (std::size_t k = a + 1; k < total; ++k) {
            double d2 = 0.0;
            for (int d = 0; d < Dim; ++d) {
              const double dd = nx[static_cast<std::size_t>(d)][k] - xi[d];
              d2 += dd * dd;
            }
            const double reach = ri + nr[k];
            hits[found] = static_cast<std::uint32_t>(k);
            found += d2 < reach * reach ? 1 : 0;
          }
          for (std::size_t h = 0; h < found; ++h) {
            const std::size_t k = hits[h];
            std::uint32_t p = i, q = nslot[k];
            int image = ncode[k];
            if (q < p) {
              std::swap(p, q);
              image = opposite_image<Dim>(image);
            }
            pairs.push_back({p, q, image});
          }
        }
      });
    });
    auto& count = row_count_[static_cast<std::size_t>(t)];
    count.assign(n, 0);
    for (const auto& pr : pairs) ++count[pr.i];
    FLEXDEM_OMP(barrier)
    const SlotRange rows = block(t, n, m);
    for (std::size_t r = rows.first; r < rows.last; ++r) {
      std::uint32_t sum = 0;
      for (int u = 0; u < m; ++u) sum += row_count_[static_cast<std::size_t>(u)][r];
      pair_start_[r + 1] = sum;
    }
    FLEXDEM_OMP(barrier)
    FLEXDEM_OMP(single)
    {
      for (std::size_t r = 0; r < n; ++r) pair_start_[r + 1] += pair_start_[r];
      np = pair_start_[n];
      reserve_for(pair_j_, np);
      reserve_for(pair_jid_, np);
      reserve_for(pair_shear_, np);
      reserve_for(pair_roll_, np);
      reserve_for(pair_fn_, np);
      if (periodic) reserve_for(pair_img_, np);
      reserve_for(pair_i_, np);
      pair_j_.resize(np);
      pair_img_.resize(periodic ? np : 0);
    }
    for (std::size_t r = rows.first; r < rows.last; ++r) {  // count -> this thread's next place in row r
      std::uint32_t at = pair_start_[r];
      for (int u = 0; u < m; ++u) {
        std::uint32_t& c = row_count_[static_cast<std::size_t>(u)][r];
        const std::uint32_t k = c;
        c = at;
        at += k;
      }
    }
    FLEXDEM_OMP(barrier)
    for (const auto& pr : pairs) {
      const std::uint32_t e = count[pr.i]++;
      if (periodic) pair_img_[e] = static_cast<std::uint8_t>(pr.image);
      pair_j_[e] = pr.j;
    }
    pairs.clear();
    found[static_cast<std::size_t>(t)] = std::move(pairs);
  }
  pair_shear_.resize(np);
  pair_roll_.resize(np);
  pair_fn_.resize(np);  // with the history: the last pass's normal force (see particle_rows)
  pair_jid_.resize(np);
  pair_i_.resize(np);
  // Per row: sorted by partner id, then the history of the old row (a merge: both sorted).
  // The rows cover every entry, and each row writes each of its entries' history once: the old
  // one or none (in parallel, not a serial assign; cleared first and then copied over, the
  // history's 56 bytes per pair were written twice: with the sort below, 3D WSA preset, 38
  // rebuilds 0.370 -> 0.356 s).
  auto one_row = [&](std::size_t k) {
    const std::uint32_t b = pair_start_[k], e_end = pair_start_[k + 1];
    if (b == e_end) return;
    // (The partners' identities gathered once, then sorted with them: a gather per comparison
    // before.)
    for (std::uint32_t e = b; e < e_end; ++e) {
      pair_jid_[e] = particles.id[pair_j_[e]];
      pair_i_[e] = static_cast<std::uint32_t>(k);
    }
    for (std::uint32_t a = b + 1; a < e_end; ++a) {
      const std::uint32_t v = pair_j_[a];
      const std::uint8_t img = periodic ? pair_img_[a] : 0;
      const ParticleId kv = pair_jid_[a];
      std::uint32_t c = a;
      for (; c > b && pair_jid_[c - 1] > kv; --c) {
        pair_j_[c] = pair_j_[c - 1];
        pair_jid_[c] = pair_jid_[c - 1];
        if (periodic) pair_img_[c] = pair_img_[c - 1];
      }
      pair_j_[c] = v;
      pair_jid_[c] = kv;
      if (periodic) pair_img_[c] = img;
    }
    const ParticleId id_k = particles.id[k];
    auto none = [&](std::uint32_t e) {
      pair_shear_[e] = V{};
      pair_roll_[e] = R{};
      pair_fn_[e] = 0.0;
    };
    if (from_restored) {
      for (std::uint32_t e = b; e < e_end; ++e) {
        const ParticleId jid = pair_jid_[e];
        if (const auto* h = restored_pairs.find({std::min(id_k, jid), std::max(id_k, jid)})) {
          const ContactHistory<Dim> mine = id_k < jid ? *h : reversed(*h);
          pair_shear_[e] = mine.shear_force;
          pair_roll_[e] = mine.rolling_moment;
          pair_fn_[e] = 1e-300;  // touching at the checkpoint
        } else {
          none(e);
        }
      }
      return;
    }
    // The old row's history (a merge: both rows sorted by partner id); a pair the old lists
    // gave to its partner (the two changed order at the sort) from the partner's old row,
    // reversed.
    const std::size_t o = old_of[k];
    std::uint32_t q = o < old_rows ? old_pair_start[o] : 0;
    const std::uint32_t q_end = o < old_rows ? old_pair_start[o + 1] : 0;
    for (std::uint32_t e = b; e < e_end; ++e) {
      while (q < q_end && old_pair_jid[q] < pair_jid_[e]) ++q;
      if (q < q_end && old_pair_jid[q] == pair_jid_[e]) {
        pair_shear_[e] = old_pair_shear[q];
        pair_roll_[e] = old_pair_roll[q];
        pair_fn_[e] = old_pair_fn[q++];
        continue;
      }
      none(e);
      const std::size_t o2 = old_of[pair_j_[e]];
      if (o2 >= old_rows) continue;
      bool found = false;
      for (std::uint32_t r = old_pair_start[o2]; r < old_pair_start[o2 + 1]; ++r) {
        if (old_pair_jid[r] > id_k) break;
        if (old_pair_jid[r] == id_k) {
          pair_shear_[e] = -old_pair_shear[r];
          pair_roll_[e] = -old_pair_roll[r];
          pair_fn_[e] = old_pair_fn[r];
          found = true;
          break;
        }
      }
      if (found || old.extra_index.empty()) continue;
      // A pair a patch appended: seen from its owner then (the same partner: the same way round).
      const ParticleId jid = pair_jid_[e];
      const PairIds key{std::min(id_k, jid), std::max(id_k, jid)};
      const auto it = extra_at(old.extra_index, key);
      if (it == old.extra_index.end() || it->first != key) continue;
      const std::uint32_t r = it->second;
      const double sign = old_pair_jid[r] == jid ? 1.0 : -1.0;
      pair_shear_[e] = sign * old_pair_shear[r];
      pair_roll_[e] = sign * old_pair_roll[r];
      pair_fn_[e] = old_pair_fn[r];
    }
  };
  build_shares_.reset(n, nt, 512);
  FLEXDEM_OMP(parallel num_threads(nt) if (nt > 1))
  build_shares_.share(thread_index(), team_size(), [&](SlotRange rows) {
    for (std::size_t k = rows.first; k < rows.last; ++k) one_row(k);
  });

  // Particle-wall candidates within r + s_i + s_p of an active piece: planes and cylinders split by
  // particles, mesh pieces by piece, each thread into its own list (each row is ordered
  // below, so the lists do not depend on the thread count).
  if (near_by_thread_.size() < static_cast<std::size_t>(nt)) near_by_thread_.resize(static_cast<std::size_t>(nt));
  const std::vector<FacePlane>& faces = walls.face_planes();  // (where the nodes are now: the pass then reuses them)
  FLEXDEM_OMP(parallel num_threads(nt) if (nt > 1))
  {
    const int t = thread_index(), m = team_size();
    std::vector<std::pair<std::uint32_t, NearPiece>> mine = std::move(near_by_thread_[static_cast<std::size_t>(t)]);
    mine.clear();  // (a local, as the pairs' lists above)
    const SlotRange own = block(t, n, m);
    for (PieceId p = 0; p < walls.piece_count(); ++p) {
      const Piece<Dim>& pc = walls.piece(p);
      if (!pc.active) continue;
      if (pc.kind == PieceKind::Plane) {
        const Plane<Dim>& pl = walls.plane_of(p);
        for (auto i = static_cast<std::uint32_t>(own.first); i < own.last; ++i)
          if (plane_distance(pl, particles.position[i]).distance < reach_[i] + half) mine.push_back({i, {p}});
        continue;
      }
      if (pc.kind == PieceKind::Cylinder) {
        const Cylinder& cyl = walls.cylinder_of(p);
        for (auto i = static_cast<std::uint32_t>(own.first); i < own.last; ++i)
          if (cylinder_distance(cyl, particles.position[i]).distance < reach_[i] + half)
            mine.push_back({i, {p}});
        continue;
      }
      if (static_cast<int>(p % static_cast<PieceId>(m)) != t) continue;
      V lo = walls.node_position(pc.nodes[0]), hi = lo;
      for (int k = 1; k < Dim; ++k)
        for (int d = 0; d < Dim; ++d) {
          lo[d] = std::min(lo[d], walls.node_position(pc.nodes[k])[d]);
          hi[d] = std::max(hi[d], walls.node_position(pc.nodes[k])[d]);
        }
      double piece_skin = node_skin_[pc.nodes[0]];
      for (int k = 1; k < Dim; ++k) piece_skin = std::max(piece_skin, node_skin_[pc.nodes[k]]);
      const double reach = rmax + half + piece_skin;  // (no reach_ is longer than rmax + s_half)
      for (int d = 0; d < Dim; ++d) {
        lo[d] -= reach;
        hi[d] += reach;
      }
      // A triangle's plane first: a centre farther from it than r + s_i + s_p (with a margin above
      // roundoff) is farther still from the triangle (most of the box lies deep inside the specimen).
      const FacePlane& f = faces[p];
      grid_.for_each_in_box(lo, hi, [&](std::uint32_t i) {
        const double r = reach_[i] + piece_skin;
        if (f.beyond(f.height(particles.position[i]), r)) return;
        if (const ClosestPoint<Dim> cp = closest_on_piece(walls, p, particles.position[i]); cp.distance2 < r * r)
          mine.push_back({i, {p, cp.distance2, cp.feature.kind == FeatureKind::Face}});
      });
    }
    near_by_thread_[static_cast<std::size_t>(t)] = std::move(mine);
  }
  auto& near = near_;
  near.clear();
  for (const auto& mine : near_by_thread_) near.insert(near.end(), mine.begin(), mine.end());
  reserve_for(wall_piece_, near.size());
  reserve_for(wall_hist_, near.size());
  reserve_for(wall_fn_, near.size());
  reserve_for(wall_point_, near.size());
  reserve_for(wall_gap_, near.size());
  reserve_for(wall_held_, near.size());
  counting_csr(n, near, wall_start_, near_rows_);
  sort_rows(wall_start_, near_rows_, [](const NearPiece& c) { return c.order(); });
  const std::size_t nw = near_rows_.size();
  wall_piece_.resize(nw);
  for (std::size_t e = 0; e < nw; ++e) wall_piece_[e] = near_rows_[e].piece;
  wall_rows_.clear();
  for (std::size_t k = 0; k < n; ++k) {
    if (wall_start_[k + 1] == wall_start_[k]) continue;
    bool meshed = false;
    for (std::uint32_t e = wall_start_[k]; e < wall_start_[k + 1]; ++e)
      meshed = meshed || on_nodes(walls.piece(wall_piece_[e]).kind);
    wall_rows_.push_back(
        {static_cast<std::uint32_t>(k), wall_start_[k], wall_start_[k + 1], meshed, particles.position[k],
         particles.radius[k]});
  }
  wall_hist_.assign(nw, ContactHistory<Dim>{});
  wall_fn_.assign(nw, 0.0);
  wall_point_.assign(nw, V{});
  wall_gap_.assign(nw, -std::numeric_limits<double>::infinity());
  wall_held_.assign(nw, HeldCertificate{});
  for (std::size_t k = 0; k < n; ++k) {
    const std::uint32_t b = wall_start_[k], e_end = wall_start_[k + 1];
    if (b == e_end) continue;
    if (from_restored) {
      for (std::uint32_t e = b; e < e_end; ++e)
        if (const auto* h = restored_walls.find({particles.id[k], wall_piece_[e]})) {
          wall_hist_[e] = *h;
          wall_fn_[e] = 1e-300;  // touching at the checkpoint
        }
      continue;
    }
    const std::size_t o = old_of[k];
    if (o >= old_rows) continue;
    std::uint32_t q = old_wall_start[o], q_end = old_wall_start[o + 1];
    if (!old.patched_row_of.empty() && old.patched_row_of[o] >= 0) {  // a patched particle's row of its own
      const WallRow& row = old.patched_rows[static_cast<std::size_t>(old.patched_row_of[o])];
      q = row.first;
      q_end = row.last;
    }
    for (std::uint32_t e = b; e < e_end; ++e)  // (rows are short, and not in piece order: NearPiece::order)
      if (const auto at = std::find(old_wall_piece.begin() + q, old_wall_piece.begin() + q_end, wall_piece_[e]);
          at != old_wall_piece.begin() + q_end) {
        const auto o_e = static_cast<std::size_t>(at - old_wall_piece.begin());
        wall_hist_[e] = old_wall_hist[o_e];
        wall_fn_[e] = old_wall_fn[o_e];
        wall_point_[e] = old_wall_point[o_e];
      }
  }

  // The mesh entries' gaps and each meshed row's least (after the histories came over), from the
  // distances the search found (row.x0: the centre it saw).
  for (WallRow& row : wall_rows_)
    if (row.meshed) certify(row, walls, [&](std::uint32_t e) { return near_rows_[e]; });
  row_id_.assign(particles.id.begin(), particles.id.end());
  pos_at_build_ = particles.position;
  radius_at_build_ = particles.radius;
  extra_begin_ = pair_start_[n];
  walls.reset_motion();
  walls_version_ = walls.version();
  stale_ = false;
  ++stats_.rebuilds;
}

template <int Dim>
void ContactSystem<Dim>::compute_forces(ParticleStore<Dim>& particles, Walls<Dim>& walls, const StepContext& ctx) {
  force_pass(particles, walls, ctx, false);
}

template <int Dim>
void ContactSystem<Dim>::compute_fresh_forces(ParticleStore<Dim>& particles, Walls<Dim>& walls,
                                              const StepContext& ctx) {
  force_pass(particles, walls, ctx, true);
}

template <int Dim>
double ContactSystem<Dim>::compute_forces_and_advance(ParticleStore<Dim>& particles, Walls<Dim>& walls,
                                                      const StepContext& ctx, const IntegratorSettings<Dim>& motion) {
  return force_pass(particles, walls, ctx, true, &motion).moving;
}

namespace {
template <int Dim>
void clear_forces(ParticleStore<Dim>& p, SlotRange r) {
  std::fill(p.force.begin() + static_cast<std::ptrdiff_t>(r.first), p.force.begin() + static_cast<std::ptrdiff_t>(r.last),
            Vec<Dim>{});
  std::fill(p.moment.begin() + static_cast<std::ptrdiff_t>(r.first),
            p.moment.begin() + static_cast<std::ptrdiff_t>(r.last), Rot<Dim>{});
}
}  // namespace

template <int Dim>
typename ContactSystem<Dim>::PassTimes ContactSystem<Dim>::force_pass(ParticleStore<Dim>& particles,
                                                                      Walls<Dim>& walls, const StepContext& ctx,
                                                                      bool clear, const IntegratorSettings<Dim>* motion,
                                                                      bool check) {
  PassTimes times;
  const std::size_t rebuilds = stats_.rebuilds, patches = stats_.patches;
  const double rebuild_seconds = stats_.rebuild_seconds, pair_seconds = stats_.pair_seconds;
  const double wall_row_seconds = stats_.wall_row_seconds;
  const std::size_t shared_chunks = stats_.shared_chunks;
  stats_ = ContactStats{};
  stats_.shared_chunks = shared_chunks;
  stats_.rebuilds = rebuilds;
  stats_.patches = patches;
  stats_.rebuild_seconds = rebuild_seconds;
  stats_.pair_seconds = pair_seconds;
  stats_.wall_row_seconds = wall_row_seconds;
  force_sum_stale_ = true;
  force_sum_of_previous_ = false;
  walls.clear_loads();
  walls.refresh_piece_motion();  // the certificate of the mesh entries (wall_rows)

  const std::size_t n = particles.size();
  // Slots moved on by dt once their forces are final (thread t; thread 0 timed).
  double moving = 0.0;
  auto advance = [&](int t, SlotRange slots) {
    if (!motion) return;
    const auto t0 = t == 0 ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
    advance_slots(particles, *motion, ctx.dt, slots);
    if (t == 0) moving += seconds_since(t0);
  };
  if (pair_start_.size() != n + 1 || wall_start_.size() != n + 1) {  // no lists for these particles yet
    if (clear) clear_forces(particles, SlotRange{0, n});
    advance(0, SlotRange{0, n});
    times.moving = moving;
    return times;
  }
  if constexpr (Dim == 3) {
    const auto t0 = std::chrono::steady_clock::now();
    face_ = walls.face_planes().data();
    stats_.wall_row_seconds += seconds_since(t0);
  }
  const ContactParams& law = settings_.particle;
  const bool rolling = has_rolling(law), damping = law.normal_damping > 0.0;
  const bool periodic = !pair_img_.empty();
  // out: the pairs of a chunk taken from another thread, evaluated into `out` (not applied).
  auto pair_entries = [&](SlotRange entries, SlotRange own, Halo* halo, PassStats& st, StolenList* out = nullptr) {
    auto with = [&]<bool Periodic, bool Deferred>() {
      if (rolling) {
        if (damping) particle_rows<true, true, Periodic, Deferred>(particles, ctx.dt, entries, own, halo, st, out);
        else particle_rows<true, false, Periodic, Deferred>(particles, ctx.dt, entries, own, halo, st, out);
      } else {
        if (damping) particle_rows<false, true, Periodic, Deferred>(particles, ctx.dt, entries, own, halo, st, out);
        else particle_rows<false, false, Periodic, Deferred>(particles, ctx.dt, entries, own, halo, st, out);
      }
    };
    if (out) {
      if (periodic) with.template operator()<true, true>();
      else with.template operator()<false, true>();
    } else {
      if (periodic) with.template operator()<true, false>();
      else with.template operator()<false, false>();
    }
  };
  auto pair_rows = [&](SlotRange rows, SlotRange own, Halo* halo, PassStats& st, StolenList* out = nullptr) {
    pair_entries(SlotRange{pair_start_[rows.first], pair_start_[rows.last]}, own, halo, st, out);
  };
  // The patches' pairs and rows (after all rows: their particles are anyone's), applied
  // directly by one thread (thread 0), timed as the pairs' and the rows' (they are the pairs
  // and wall contacts the next rebuild will list in rows).
  const bool has_patches = pair_j_.size() > extra_begin_ || !patched_rows_.empty();
  auto patched_pass = [&](PassStats& pp, PassStats& wp) {
    if (pair_j_.size() > extra_begin_) {
      const auto t0 = std::chrono::steady_clock::now();
      pair_entries(SlotRange{extra_begin_, pair_j_.size()}, SlotRange{0, n}, nullptr, pp);
      stats_.pair_seconds += seconds_since(t0);
    }
    if (!patched_rows_.empty()) {
      const auto t0 = std::chrono::steady_clock::now();
      wall_rows(particles, walls, ctx.dt, patched_rows_.data(), patched_rows_.data() + patched_rows_.size(), nullptr,
                wp);
      stats_.wall_row_seconds += seconds_since(t0);
    }
  };
  // The rows of `own`, a block of kFusedRows at a time: its pairs, then its wall contacts, while
  // the block's particles are still in cache (after the whole particle pass they were not: the
  // wall pass missed the cache on every row it touched). Thread 0 times its pairs: what a
  // boundary costs is then measured against the particles' work of the same run.
  auto all_rows = [&](SlotRange own, Halo* halo, PieceLoad<Dim>* loads, PassStats& pp, PassStats& wp, bool timed) {
    const bool walls_touch = !wall_rows_.empty();
    const std::size_t step = walls_touch ? kFusedRows : own.last - own.first;
    std::size_t w = static_cast<std::size_t>(
        std::lower_bound(wall_rows_.begin(), wall_rows_.end(), own.first,
                         [](const WallRow& r, std::size_t slot) { return r.slot < slot; }) -
        wall_rows_.begin());
    for (std::size_t first = own.first; first < own.last; first += step) {
      const SlotRange rows{first, std::min(own.last, first + step)};
      const auto t0 = timed ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
      pair_rows(rows, own, halo, pp);
      if (timed) stats_.pair_seconds += seconds_since(t0);
      std::size_t w_end = w;
      while (w_end < wall_rows_.size() && wall_rows_[w_end].slot < rows.last) ++w_end;
      if (w_end > w) {
        const auto t1 = timed ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
        wall_rows(particles, walls, ctx.dt, wall_rows_.data() + w, wall_rows_.data() + w_end, loads, wp);
        if (timed) stats_.wall_row_seconds += seconds_since(t1);
      }
      w = w_end;
    }
  };

  const int nt = n >= kParallelMin ? resolve_threads(threads_) : 1;
  if (nt <= 1) {
    PassStats pp, wp;
    if (clear) clear_forces(particles, SlotRange{0, n});
    all_rows(SlotRange{0, n}, nullptr, nullptr, pp, wp, true);
    if (has_patches) patched_pass(pp, wp);
    advance(0, SlotRange{0, n});
    stats_.particle_contacts = pp.contacts;
    stats_.wall_contacts = wp.contacts;
    stats_.sliding = pp.sliding + wp.sliding;
    times.moving = moving;
    return times;
  }

  if (halo_.size() < static_cast<std::size_t>(nt)) halo_.resize(static_cast<std::size_t>(nt));
  if (thread_loads_.size() < static_cast<std::size_t>(nt)) thread_loads_.resize(static_cast<std::size_t>(nt));
  for (auto& h : halo_) {
    if (h.force.size() != n) {
      h.force = UntouchedArray<V>(n);
      h.moment = UntouchedArray<R>(n);
    }
    h.touched.assign(n / Halo::kChunk + 1, 0);
  }
  std::vector<PassStats> pp(static_cast<std::size_t>(nt)), wp(static_cast<std::size_t>(nt));
  // The chunks of each thread's block, all still its own.
  shares_.reset(n, nt, kChunkRows);
  if (stolen_.size() < static_cast<std::size_t>(nt)) stolen_.resize(static_cast<std::size_t>(nt));
  if (chunks_.size() < shares_.total_chunks()) chunks_ = std::vector<Chunk>(shares_.total_chunks());
  const std::uint64_t epoch = ++epoch_;
  int team = 1;
  if (motion) motion_shares_.reset(n, nt, kAdvanceChunk);
  if (check) {
    check_shares_.reset(n, nt, 2048);
    if (extent_.size() < static_cast<std::size_t>(nt)) extent_.resize(static_cast<std::size_t>(nt));
  }
  FLEXDEM_OMP(parallel num_threads(nt))
  {
    const int t = thread_index(), m = team_size();
    // The skin check first, in this team (when the step asks): every thread reads the maxima of
    // all, in thread order, and so takes the same decision; a used-up skin ends the pass here.
    bool skip = false;
    if (check) {
      const auto c0 = t == 0 ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
      Extent& mine = extent_[static_cast<std::size_t>(t)];
      mine = Extent{};
      check_shares_.share(t, m, [&](SlotRange items) { skin_extent(particles, items, mine.d2, mine.grown); });
      FLEXDEM_OMP(barrier)
      double d2 = 0.0, grown = 0.0;
      for (int u = 0; u < m; ++u) {
        d2 = std::max(d2, extent_[static_cast<std::size_t>(u)].d2);
        grown = std::max(grown, extent_[static_cast<std::size_t>(u)].grown);
      }
      skip = skin_used_up(d2, grown, walls);
      if (t == 0) {
        times.checking = seconds_since(c0);
        times.checked_stale = skip;
      }
    }
    if (!skip) {
      if (t == 0) team = m;
      const SlotRange own = block(t, n, m);
      // Other threads write my slots only through their halos: no barrier needed here. Walls:
      // each thread its own rows, loads into its own buffer (thread 0: the walls').
      if (clear) clear_forces(particles, own);
      PieceLoad<Dim>* loads = nullptr;
      if (t > 0) {
        auto& buf = thread_loads_[static_cast<std::size_t>(t)];
        buf.assign(walls.piece_count(), PieceLoad<Dim>{});
        loads = buf.data();
      }
      Halo* halo = &halo_[static_cast<std::size_t>(t)];
      PassStats& my_pp = pp[static_cast<std::size_t>(t)];
      PassStats& my_wp = wp[static_cast<std::size_t>(t)];
      if (m != nt) {  // a smaller team than asked for: the blocks as they fall
        all_rows(own, halo, loads, my_pp, my_wp, t == 0);
      } else {
        std::size_t w = static_cast<std::size_t>(
            std::lower_bound(wall_rows_.begin(), wall_rows_.end(), own.first,
                             [](const WallRow& r, std::size_t slot) { return r.slot < slot; }) -
            wall_rows_.begin());
        auto walls_of = [&](SlotRange rows) {  // a chunk's wall contacts, after its pairs
          std::size_t w_end = w;
          while (w_end < wall_rows_.size() && wall_rows_[w_end].slot < rows.last) ++w_end;
          if (w_end > w) {
            const auto t1 = t == 0 ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
            wall_rows(particles, walls, ctx.dt, wall_rows_.data() + w, wall_rows_.data() + w_end, loads, my_wp);
            if (t == 0) stats_.wall_row_seconds += seconds_since(t1);
          }
          w = w_end;
        };
        // My chunks from the front, while no other thread has taken them from the back.
        if (t == test_delay_.first) std::this_thread::sleep_for(test_delay_.second);
        std::size_t c = 0;  // my chunks are taken in order: the c-th from the front is chunk c
        for (std::size_t taken; shares_.take_front(t, taken); ++c) {
          const SlotRange rows = shares_.items(t, c);
          const auto t0 = t == 0 ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
          pair_rows(rows, own, halo, my_pp);
          if (t == 0) stats_.pair_seconds += seconds_since(t0);
          walls_of(rows);
        }
        // The rest were taken: their forces applied here, in order, as they become ready.
        for (; c < shares_.chunks(t); ++c) {
          Chunk& ch = chunks_[shares_.index(t, c)];
          for (int spins = 0; ch.ready.load(std::memory_order_acquire) != epoch; ++spins) spin_wait(spins);
          apply_stolen(particles, ch.head, own, halo);
          walls_of(shares_.items(t, c));
        }
        // Then the others' chunks, from the back of their blocks.
        StolenPool& pool = stolen_[static_cast<std::size_t>(t)];
        pool.used = 0;
        for (int d = 1; d < m; ++d) {
          const int u = (t + d) % m;
          for (std::size_t taken; shares_.take_back(u, taken);) {
            StolenList list{&pool};
            pair_rows(shares_.items(u, taken), block(u, n, m), nullptr, my_pp, &list);
            Chunk& ch = chunks_[shares_.index(u, taken)];
            ch.head = list.head;
            ch.ready.store(epoch, std::memory_order_release);
            ++my_pp.shared_chunks;
          }
        }
      }
      FLEXDEM_OMP(barrier)
      // Halo contributions to my slots, in thread order (the chunks written this pass).
      for (int u = 0; u < m; ++u) {
        if (u == t) continue;
        Halo& h = halo_[static_cast<std::size_t>(u)];
        if (own.first >= own.last) continue;
        for (std::size_t c = own.first / Halo::kChunk; c <= (own.last - 1) / Halo::kChunk; ++c) {
          if (!h.touched[c]) continue;
          const std::size_t first = std::max(own.first, c * Halo::kChunk);
          const std::size_t last = std::min(own.last, (c + 1) * Halo::kChunk);
          for (std::size_t k = first; k < last; ++k) {
            particles.force[k] += h.force[k];
            particles.moment[k] += h.moment[k];
          }
        }
      }
      if (has_patches) {  // once every thread has merged
        FLEXDEM_OMP(barrier)
        if (t == 0) patched_pass(my_pp, my_wp);
      }
      // Once every thread has merged, all forces are final and no thread reads a particle any more
      // (pairs across blocks are read before the first barrier): the slots move on, each thread
      // its own block and then chunks of the others' (a thread done early takes them: the motion
      // of a particle does not depend on who moves it).
      if (motion) {
        FLEXDEM_OMP(barrier)
        motion_shares_.share(t, m, [&](SlotRange slots) { advance(t, slots); });
      }
    }
  }
  if (times.checked_stale) return times;
  for (int u = 1; u < team; ++u) {
    const auto& buf = thread_loads_[static_cast<std::size_t>(u)];
    for (PieceId p = 0; p < buf.size(); ++p) walls.load(p).merge(buf[p]);
  }
  for (int u = 0; u < team; ++u) {
    const auto& a = pp[static_cast<std::size_t>(u)];
    const auto& b = wp[static_cast<std::size_t>(u)];
    stats_.particle_contacts += a.contacts;
    stats_.wall_contacts += b.contacts;
    stats_.sliding += a.sliding + b.sliding;
    stats_.shared_chunks += a.shared_chunks;
  }
  times.moving = moving;
  return times;
}

namespace {

/// Touching pairs of the particle pass on their way through the kernel: found by a
/// branch-free filter, evaluated kWidth at a time (results as columns: structure of
/// arrays), then applied in pair order.
template <int Dim, int B>
struct PairBatch {
  static constexpr int RD = kRotDim<Dim>;
  std::uint32_t e[B], i[B], j[B];  // touching pairs (i, j: filled by evaluate)
  std::uint32_t gone[B];           // pairs no longer touching: history cleared
  alignas(64) double force[Dim][B];
  alignas(64) double moment_i[RD][B];
  alignas(64) double moment_j[RD][B];
  alignas(64) double shear[Dim][B];
  alignas(64) double rolling[RD][B];
  alignas(64) double normal_force[B];
  bool sliding[B];
};

#if FLEXDEM_SIMD && defined(__AVX512F__) && defined(__AVX512VL__) && !defined(FLEXDEM_SIMD_256)
#define FLEXDEM_ROWS_512 1
/// The 3-vectors at base[at[0]], ..., base[at[7]] as three 8-lane columns (x, y, z): one
/// masked load per vector and a transpose, in place of 24 loads and as many inserts.
template <class T>
[[gnu::always_inline]] inline void columns(const Vec<3>* base, const std::uint32_t* at, kernel::V<T, 3>& out) {
  static_assert(sizeof(Vec<3>) == 3 * sizeof(double) && simd::lanes<T> == 8);
  // (The lambdas inlined too: out of line, GCC 12 called `two` four times per column.)
  auto row = [&](int l) __attribute__((always_inline)) { return _mm256_maskz_loadu_pd(0x7, base[at[l]].c.data()); };  // x y z 0
  // (The masked forms, every lane set: the plain ones pass GCC 12 an undefined operand, as for sqrt.)
  const __m512d none = _mm512_setzero_pd();
  auto two = [&](int l) __attribute__((always_inline)) {
    return _mm512_mask_insertf64x4(none, 0xff, _mm512_mask_insertf64x4(none, 0xff, none, row(l), 0), row(l + 1), 1);
  };
  const __m512d a0 = two(0), a1 = two(2), a2 = two(4), a3 = two(6);
  const __m512i xy = _mm512_setr_epi64(0, 4, 8, 12, 1, 5, 9, 13), z = _mm512_setr_epi64(2, 6, 10, 14, 3, 7, 11, 15);
  const __m512d xy03 = _mm512_permutex2var_pd(a0, xy, a1), xy47 = _mm512_permutex2var_pd(a2, xy, a3);
  const __m512d z03 = _mm512_permutex2var_pd(a0, z, a1), z47 = _mm512_permutex2var_pd(a2, z, a3);
  out.c[0] = reinterpret_cast<T>(_mm512_mask_shuffle_f64x2(none, 0xff, xy03, xy47, 0x44));  // low halves: x
  out.c[1] = reinterpret_cast<T>(_mm512_mask_shuffle_f64x2(none, 0xff, xy03, xy47, 0xee));  // high halves: y
  out.c[2] = reinterpret_cast<T>(_mm512_mask_shuffle_f64x2(none, 0xff, z03, z47, 0x44));
}
/// The same for 2-vectors (x, y).
template <class T>
[[gnu::always_inline]] inline void columns(const Vec<2>* base, const std::uint32_t* at, kernel::V<T, 2>& out) {
  static_assert(sizeof(Vec<2>) == 2 * sizeof(double) && simd::lanes<T> == 8);
  const __m512d none = _mm512_setzero_pd();
  auto row = [&](int l) __attribute__((always_inline)) { return _mm_loadu_pd(base[at[l]].c.data()); };  // x y
  auto four = [&](int l) __attribute__((always_inline)) {
    const __m256d lo = _mm256_set_m128d(row(l + 1), row(l)), hi = _mm256_set_m128d(row(l + 3), row(l + 2));
    return _mm512_mask_insertf64x4(none, 0xff, _mm512_mask_insertf64x4(none, 0xff, none, lo, 0), hi, 1);
  };
  const __m512d a0 = four(0), a1 = four(4);
  out.c[0] = reinterpret_cast<T>(_mm512_permutex2var_pd(a0, _mm512_setr_epi64(0, 2, 4, 6, 8, 10, 12, 14), a1));
  out.c[1] = reinterpret_cast<T>(_mm512_permutex2var_pd(a0, _mm512_setr_epi64(1, 3, 5, 7, 9, 11, 13, 15), a1));
}
#else
#define FLEXDEM_ROWS_512 0
#endif

/// Evaluates batch entries [k, k + lanes<T>) in the lanes of T.
template <class T, int Dim, bool Rolling, bool Damping, bool Periodic, int B>
[[gnu::always_inline]] inline void evaluate_lanes(PairBatch<Dim, B>& b, int k, const ParticleStore<Dim>& P,
                                                  const std::uint32_t* pi, const std::uint32_t* pj,
                                                  const std::uint8_t* img, const Vec<Dim>* shift,
                                                  const Vec<Dim>* shear, const Rot<Dim>* roll, const ContactParams& law,
                                                  double dt) {
  constexpr int RD = kRotDim<Dim>;
  kernel::Pair<T, Dim> q;
  for (int l = 0; l < simd::lanes<T>; ++l) {
    b.i[k + l] = pi[b.e[k + l]];
    b.j[k + l] = pj[b.e[k + l]];
  }
  auto gather = [&](auto value) { return simd::make<T>([&](int l) { return value(k + l); }); };
#if FLEXDEM_ROWS_512
  if constexpr (simd::lanes<T> == 8) {
    columns<T>(P.position.data(), b.i + k, q.xi);
    columns<T>(P.position.data(), b.j + k, q.xj);
    if constexpr (Periodic) {  // the partner's image nearest i (a zero shift inside the box)
      for (int c = 0; c < Dim; ++c) q.xj.c[c] += gather([&](int m) { return shift[img[b.e[m]]][c]; });
    }
    columns<T>(P.velocity.data(), b.i + k, q.vi);
    columns<T>(P.velocity.data(), b.j + k, q.vj);
    columns<T>(shear, b.e + k, q.shear);
    if constexpr (RD == Dim) {  // 3D: the spins are 3-vectors too
      columns<T>(P.omega.data(), b.i + k, q.wi);
      columns<T>(P.omega.data(), b.j + k, q.wj);
      if constexpr (Rolling) columns<T>(roll, b.e + k, q.rolling);
    } else {
      for (int c = 0; c < RD; ++c) {
        q.wi.c[c] = gather([&](int m) { return P.omega[b.i[m]][c]; });
        q.wj.c[c] = gather([&](int m) { return P.omega[b.j[m]][c]; });
        if constexpr (Rolling) q.rolling.c[c] = gather([&](int m) { return roll[b.e[m]][c]; });
      }
    }
  } else
#endif
  {
  for (int c = 0; c < Dim; ++c) {
    q.xi.c[c] = gather([&](int m) { return P.position[b.i[m]][c]; });
    if constexpr (Periodic)  // the partner's image nearest i (a zero shift inside the box)
      q.xj.c[c] = gather([&](int m) { return P.position[b.j[m]][c] + shift[img[b.e[m]]][c]; });
    else
      q.xj.c[c] = gather([&](int m) { return P.position[b.j[m]][c]; });
    q.vi.c[c] = gather([&](int m) { return P.velocity[b.i[m]][c]; });
    q.vj.c[c] = gather([&](int m) { return P.velocity[b.j[m]][c]; });
    q.shear.c[c] = gather([&](int m) { return shear[b.e[m]][c]; });
  }
  for (int c = 0; c < RD; ++c) {
    q.wi.c[c] = gather([&](int m) { return P.omega[b.i[m]][c]; });
    q.wj.c[c] = gather([&](int m) { return P.omega[b.j[m]][c]; });
    if constexpr (Rolling) q.rolling.c[c] = gather([&](int m) { return roll[b.e[m]][c]; });
  }
  }
  q.Ri = gather([&](int m) { return P.radius[b.i[m]]; });
  q.Rj = gather([&](int m) { return P.radius[b.j[m]]; });
  if constexpr (Damping) {
    q.mi = gather([&](int m) { return P.mass[b.i[m]]; });
    q.mj = gather([&](int m) { return P.mass[b.j[m]]; });
  }
  kernel::evaluate<T, Dim, Rolling, Damping>(q, law, dt);
  for (int c = 0; c < Dim; ++c) {
    simd::store(&b.force[c][k], q.force.c[c]);
    simd::store(&b.shear[c][k], q.shear.c[c]);
  }
  for (int c = 0; c < RD; ++c) {
    simd::store(&b.moment_i[c][k], q.moment_i.c[c]);
    simd::store(&b.moment_j[c][k], q.moment_j.c[c]);
    if constexpr (Rolling) simd::store(&b.rolling[c][k], q.rolling.c[c]);
  }
  simd::store(&b.normal_force[k], q.normal_force);
  for (int l = 0; l < simd::lanes<T>; ++l) b.sliding[k + l] = simd::test(q.sliding, l);
}

}  // namespace

template <int Dim>
template <bool Rolling, bool Damping, bool Periodic, bool Deferred>
void ContactSystem<Dim>::particle_rows(ParticleStore<Dim>& P, double dt, SlotRange entries, SlotRange own,
                                       Halo* halo, PassStats& st, StolenList* out) {
  constexpr int W = simd::kWidth, RD = kRotDim<Dim>, B = 64;
  constexpr std::uint32_t kLookahead = 32;
  constexpr int kWideTail = 2;  // a batch's last pairs from this many on in one more vector
  static_assert(B % W == 0 && B == StolenBatch::B);
  const ContactParams law = settings_.particle;
  const V* x = P.position.data();
  const V* v = P.velocity.data();
  const R* w = P.omega.data();
  const double* rad = P.radius.data();
  V* F = P.force.data();
  R* M = P.moment.data();
  const std::uint32_t* pi = pair_i_.data();
  const std::uint32_t* pj = pair_j_.data();
  const std::uint8_t* img = pair_img_.data();
  const V* shift = image_shift_.data();
  V* shear = pair_shear_.data();
  R* roll = pair_roll_.data();
  double* fn_out = pair_fn_.data();
  PassStats s = st;
  PairBatch<Dim, B> b;

  // The batch: pairs that stopped touching cleared; touching ones evaluated, then applied in
  // pair order (forces, moments, history, statistics): every sum in the scalar pass's order.
  // Whether the partner j is this thread's to write (one thread: every slot); the others' go
  // to the halo.
  auto writes_own = [&](std::uint32_t j) __attribute__((always_inline)) {
    return !halo || (j >= own.first && j < own.last);
  };
  // The lead (lead_ slots ahead of the rows): at a million spheres the partners in the cell
  // layer above are met first in this pass, their velocity, spin, force and moment gathered
  // from memory (each slot's lines once a pass, in nine streams the hardware prefetcher does
  // not keep up with). Each flush fetches the lines of the slots up to lead_ past its row, in
  // slot order, before the pairs reach them. In-process A/B (1 thread, force pass, steps
  // alternating; the same A/B with both ways off: +0.2%): 994k -3.5% to -5.1% in three runs,
  // 745k -4.6%, 221k -1.5%; at 27.6k, all in cache, +0.6% (kLeadFrom: not done there). The
  // positions and radii, which the filter's look-ahead fetches, gave nothing more (alone
  // -0.9%). A force or moment line is taken only in the thread's own block (another's it
  // writes through its halo), and not at all for taken chunks (Deferred: their owner applies
  // them).
  const std::size_t n_slots = P.position.size();
  std::size_t lead_next = lead_ > 0 && entries.last > entries.first ? pi[entries.first] + lead_ : n_slots;
  std::uint32_t row_now = 0;  // the row of the entry that filled the batch
  auto lead = [&]() {
    constexpr std::size_t kLine = 64, kSlots = 8;  // 8 slots of a vector array: 3 lines (2D: 2), aligned
    const std::size_t target = std::min<std::size_t>(std::size_t{row_now} + lead_, n_slots);
    const std::size_t writes_to = halo ? std::min<std::size_t>(own.last, target) : target;
    auto fetch = [&](const auto* array, std::size_t s, bool write) {
      const auto* bytes = reinterpret_cast<const char*>(array + s);
      const std::size_t span = sizeof(*array) * std::min(kSlots, n_slots - s);
      for (std::size_t q = 0; q < span; q += kLine) {
        if (write) __builtin_prefetch(bytes + q, 1);
        else __builtin_prefetch(bytes + q);
      }
    };
    for (std::size_t s = lead_next & ~(kSlots - 1); s < target; s += kSlots) {
      fetch(v, s, false);
      fetch(w, s, false);
      if (!Deferred && s < writes_to) {
        fetch(F, s, true);
        fetch(M, s, true);
      }
    }
    lead_next = std::max(lead_next, target);
  };
  auto flush = [&](int count, int gone) {
    if (lead_next < n_slots) lead();
    for (int k = 0; k < gone; ++k) {
      shear[b.gone[k]] = V{};
      roll[b.gone[k]] = R{};
      fn_out[b.gone[k]] = 0.0;
    }
    // 3D: the partners' force and moment lines, read and written after the kernel, fetched
    // while it runs (at 221k spheres they came from memory: the step took 14% less with this
    // loop; in 2D at 13k disks, all in cache, it cost 2%).
    // A partner of another thread's block: its entries in this thread's halo instead (a
    // prefetch to write its own lines would take them from the core that owns and writes them).
    if constexpr (Dim == 3 && !Deferred)
      for (int k = 0; k < count; ++k) {
        const std::uint32_t j = pj[b.e[k]];
        const bool mine = writes_own(j);
        __builtin_prefetch(mine ? static_cast<const void*>(&F[j]) : &halo->force[j], 1);
        __builtin_prefetch(mine ? static_cast<const void*>(&M[j]) : &halo->moment[j], 1);
      }
    int k = 0;
    for (; k + W <= count; k += W)
      evaluate_lanes<simd::wide, Dim, Rolling, Damping, Periodic>(b, k, P, pi, pj, img, shift, shear, roll, law, dt);
    if (W > 1 && count - k >= kWideTail) {
      // The last pairs of a partial batch (one per call of a chunked pass) in one more vector,
      // its spare lanes repeating the last pair (their results, past `count`, are not read).
      // In-process, 1 thread, 3D: a pass in 128-row chunks against one call for all rows
      // +3.5% with the scalar tail, +2.8% with this one.
      for (int l = count; l < k + W; ++l) b.e[l] = b.e[count - 1];
      evaluate_lanes<simd::wide, Dim, Rolling, Damping, Periodic>(b, k, P, pi, pj, img, shift, shear, roll, law, dt);
      k = count;
    }
    for (; k < count; ++k)
      evaluate_lanes<double, Dim, Rolling, Damping, Periodic>(b, k, P, pi, pj, img, shift, shear, roll, law, dt);
    if constexpr (Deferred) {
      if (count > 0) {
        StolenBatch* sb = out->append();
        sb->count = count;
        const auto n = static_cast<std::size_t>(count);
        std::copy_n(b.i, n, sb->i);
        std::copy_n(b.j, n, sb->j);
        for (int c = 0; c < Dim; ++c) std::copy_n(b.force[c], n, sb->force[c]);
        for (int c = 0; c < RD; ++c) {
          std::copy_n(b.moment_i[c], n, sb->moment_i[c]);
          std::copy_n(b.moment_j[c], n, sb->moment_j[c]);
        }
      }
    }
    // A pair whose partner is another thread's goes to the halo after the loop (its place in
    // the batch noted in `gone`, read already): with the halo's add in the loop, GCC 12 compiled
    // the whole loop worse, not only that branch (1 thread, 3D peer case, a halo passed that
    // is never written: pair rows +13%; noted for after: +3%; 2 threads: step -4% 3D, -7% 2D).
    int away = 0;
    for (k = 0; k < count; ++k) {
      const std::uint32_t e = b.e[k];
      if constexpr (!Deferred) {  // (apply_stolen does the same; a shared helper cost rrlinear 8%)
        const std::uint32_t i = b.i[k], j = b.j[k];
        V f;
        R mi, mj;
        for (int c = 0; c < Dim; ++c) f[c] = b.force[c][k];
        for (int c = 0; c < RD; ++c) mi[c] = b.moment_i[c][k], mj[c] = b.moment_j[c][k];
        F[i] += f;
        M[i] += mi;
        if (writes_own(j)) {
          F[j] -= f;
          M[j] += mj;
        } else {
          b.gone[away++] = static_cast<std::uint32_t>(k);
        }
      }
      for (int c = 0; c < Dim; ++c) shear[e][c] = b.shear[c][k];
      if constexpr (Rolling)
        for (int c = 0; c < RD; ++c) roll[e][c] = b.rolling[c][k];
      const double fn = b.normal_force[k];
      fn_out[e] = fn > 0.0 ? fn : 1e-300;
      ++s.contacts;
      s.sliding += b.sliding[k] ? 1 : 0;
    }
    if constexpr (!Deferred)  // in pair order, as they were: the halo's sums are the same
      for (int a = 0; a < away; ++a) {
        const auto q = static_cast<std::size_t>(b.gone[a]);
        V f;
        R mj;
        for (int c = 0; c < Dim; ++c) f[c] = b.force[c][q];
        for (int c = 0; c < RD; ++c) mj[c] = b.moment_j[c][q];
        halo->add(b.j[q], f, mj);
      }
  };

  // Filter, branch-free: a touching pair goes to the batch, one that touched on the last
  // pass but no longer does to the gone list. (A history is non-zero only while the
  // normal force stored with it is: the rebuild carries both.)
  int count = 0, gone = 0;
  const auto e_end = static_cast<std::uint32_t>(entries.last);
  for (auto e = static_cast<std::uint32_t>(entries.first); e < e_end; ++e) {
    const std::uint32_t i = pi[e], j = pj[e];
    V xj = x[j];
    if constexpr (Periodic) xj += shift[img[e]];
    const V d = xj - x[i];
    const double rsum = rad[i] + rad[j];
    const double dist2 = norm2(d);
    const bool touching = !(dist2 >= rsum * rsum) & (dist2 != 0.0);
    // What the kernel gathers next: in cache by the time the batch is evaluated.
    __builtin_prefetch(&v[j]);
    __builtin_prefetch(&w[j]);
    // And what this filter reads kLookahead entries on: the partners' addresses are known
    // from the list, which the hardware prefetcher cannot follow (measured 2% at 27,600
    // spheres, 11% at 221k).
    const std::uint32_t ahead = pj[std::min(e + kLookahead, e_end - 1)];
    __builtin_prefetch(&x[ahead]);
    __builtin_prefetch(&rad[ahead]);
    __builtin_prefetch(&shear[e + 8]);
    if constexpr (Rolling) __builtin_prefetch(&roll[e + 8]);
    b.e[count] = e;
    b.gone[gone] = e;
    count += touching ? 1 : 0;
    gone += !touching & (fn_out[e] != 0.0) ? 1 : 0;
    if (count == B || gone == B) {
      row_now = i;
      flush(count, gone);
      count = gone = 0;
    }
  }
  flush(count, gone);
  st = s;
}

template <int Dim>
void ContactSystem<Dim>::apply_stolen(ParticleStore<Dim>& P, const StolenBatch* b, SlotRange own, Halo* halo) {
  V* F = P.force.data();
  R* M = P.moment.data();
  for (; b; b = b->next) {
    // What the loop writes and reads next: the partners' lines, the next batch (written by
    // the thread that evaluated it).
    for (int k = 0; k < b->count; ++k) {
      __builtin_prefetch(&F[b->j[k]], 1);
      __builtin_prefetch(&M[b->j[k]], 1);
    }
    if (b->next)
      for (std::size_t off = 0; off < sizeof(StolenBatch); off += 64)
        __builtin_prefetch(reinterpret_cast<const char*>(b->next) + off);
    for (int k = 0; k < b->count; ++k) {  // particle_rows's order and operations
      const std::uint32_t i = b->i[k], j = b->j[k];
      V f;
      R mi, mj;
      for (int c = 0; c < Dim; ++c) f[c] = b->force[c][k];
      for (int c = 0; c < kRotDim<Dim>; ++c) mi[c] = b->moment_i[c][k], mj[c] = b->moment_j[c][k];
      F[i] += f;
      M[i] += mi;
      if (j >= own.first && j < own.last) {
        F[j] -= f;
        M[j] += mj;
      } else {
        halo->add(j, f, mj);
      }
    }
  }
}

namespace {
/// Whether a centre offset by d from its closest point on an edge or a vertex of triangle p is
/// outside the mesh (on the face, the plane decides: wall_rows' `closest`): outside by the
/// feature's pseudonormal, the normals of the triangles that hold it summed (at a vertex
/// weighted by their angles there: Baerentzen and Aanaes 2005), which is right on both sides
/// of a valley and of a ridge. The plane of the one triangle is not: past a ridge the membrane
/// makes where a wider ring meets a narrower one, a centre inside is outside the plane of the
/// sloping triangle below the ridge
/// (3D WRA shear at 13%: such a particle's edge contact flipped between overlaps of 0.2 and 1.8
/// radii from step to step, which kept it rattling at 2-17 m/s). An edge's triangles are two
/// (a manifold mesh: the one across, Walls::triangle_across); a vertex's angles are found only
/// where its triangles' planes disagree. Out of line: some 300 contacts a step ask, of 3,500.
[[gnu::noinline]] bool outside_mesh(const Walls<3>& W, const FacePlane<3>* face, const ClosestPoint<3>& cp, PieceId p,
                                    const Vec3& d) {
  const auto& nodes = W.piece(p).nodes;
  const NodeId a = cp.feature.nodes[0], b = cp.feature.nodes[1];
  if (cp.feature.kind == FeatureKind::Edge) {
    const int k = nodes[0] != a && nodes[0] != b ? 0 : nodes[1] != a && nodes[1] != b ? 1 : 2;  // opposite the edge
    Vec3 n = face[p].normal;
    if (const PieceId t = W.triangle_across(p, k); t != Walls<3>::kNoPiece && face[t].valid()) n += face[t].normal;
    return dot(d, n) > 0.0;
  }
  bool in = false, out = false;
  for (const PieceId t : W.triangles_at(a)) {
    if (!face[t].valid()) continue;
    (dot(d, face[t].normal) > 0.0 ? out : in) = true;
  }
  if (!(in && out)) return out;
  Vec3 n{};
  for (const PieceId t : W.triangles_at(a)) {
    const FacePlane<3>& f = face[t];
    if (!f.valid()) continue;
    const auto& tn = W.piece(t).nodes;
    const int k = tn[0] == a ? 0 : tn[1] == a ? 1 : 2;
    const Vec3 u = W.node_position(tn[static_cast<std::size_t>((k + 1) % 3)]) - W.node_position(a);
    const Vec3 v = W.node_position(tn[static_cast<std::size_t>((k + 2) % 3)]) - W.node_position(a);
    n += std::atan2(norm(cross(u, v)), dot(u, v)) * f.normal;
  }
  return dot(d, n) > 0.0;
}
}  // namespace

template <int Dim>
void ContactSystem<Dim>::wall_rows(ParticleStore<Dim>& P, Walls<Dim>& W, double dt, WallRow* first, WallRow* last,
                                   PieceLoad<Dim>* loads, PassStats& st) {
  // A row's pieces that may touch it. Built in place (a candidate built on the stack and
  // copied in was read back in 64-byte words before its narrower stores had landed: a
  // store-forwarding stall per candidate, a quarter of the mesh pass).
  struct Candidate {
    std::uint32_t entry = 0;
    ClosestPoint<Dim> cp{};
    double distance = 0.0;  // signed: < 0 for a centre behind a one-sided piece
    V normal{};             // unit, from the centre towards the piece (mesh pieces)
    bool touching = false;
    bool pending = false;  // a triangle whose closest point is an edge or a vertex: found after the others
    bool side_pending = false;  // touching at an edge or a vertex: which side of the mesh, not yet known
    // A pending triangle's past_one_edge (-1: none) and that edge, and the face contacts
    // applied before it (none of which holds the edge).
    int past = -1;
    Feature edge{};
    std::uint32_t faces_before = 0;
    int owner = -1;   // -1: kept (owns its contact); >= 0: merged into that candidate; -2: dropped
    int shares = 1;   // pieces the owned contact is split among
    bool found = false;  // a pending one: its closest point found (not cleared as held by a face)
  };
  // Per thread (the threads run wall_rows side by side), kept between calls: a force pass calls
  // it once per block of rows, and two allocations per call cost more than a block's rows.
  thread_local std::vector<Candidate> cand;
  thread_local std::vector<std::array<NodeId, 3>> faces_now;  // the nodes of a row's face contacts applied as found (3D), see below
  PassStats s = st;
  std::uint32_t touch_end = 0;  // past the row's last entry that touches (WallRow::live_end)
  // The contact of row i with entry e: force, moment, history, loads (split `shares` ways
  // among p and the pieces that merged into it). Inlined: called, its arguments went through
  // memory (in-process A/B, 3D presets: wall rows -6%, rigid and WRA alike).
  auto apply = [&](std::size_t i, std::uint32_t e, const V& x, double r, double distance, const V& nrm,
                   const V& vwall, const ContactParams& law, double share,
                   auto&& more_loads) __attribute__((always_inline)) {
    const double overlap = r - distance;
    const V ri = (r - 0.5 * overlap) * nrm;
    ContactKinematics<Dim> k;
    k.normal = nrm;
    k.overlap = overlap;
    k.rel_velocity = vwall - (P.velocity[i] + cross(P.omega[i], ri));
    k.rel_omega = -P.omega[i];
    k.rbar = r;
    k.mass_eff = P.mass[i];
    const ContactForce<Dim> f = evaluate_contact(law, k, wall_hist_[e], dt);
    P.force[i] += f.force;
    P.moment[i] += cross(ri, f.force) + f.rolling_moment;
    wall_fn_[e] = f.normal_force > 0.0 ? f.normal_force : 1e-300;
    wall_point_[e] = x + ri;
    touch_end = std::max(touch_end, e + 1);
    ++s.contacts;
    s.sliding += f.sliding ? 1 : 0;
    auto add_load = [&](PieceId piece) __attribute__((always_inline)) {
      PieceLoad<Dim>& L = loads ? loads[piece] : W.load(piece);
      L.force -= share * f.force;
      L.normal_force += share * f.normal_force;
      L.kn_sum += share * law.kn;
      L.contacts += share;
      L.max_overlap = std::max(L.max_overlap, overlap / r);
    };
    add_load(wall_piece_[e]);
    more_loads(add_load);
  };
  auto no_more = [](auto&&) {};
  // The velocity of a mesh piece's point of these node weights (barycentric).
  auto mesh_velocity = [&](const Piece<Dim>& pc, const std::array<double, 3>& w) __attribute__((always_inline)) {
    V v{};
    for (int k = 0; k < Dim; ++k) v += w[static_cast<std::size_t>(k)] * W.node_velocity(pc.nodes[k]);
    return v;
  };
  // Inlined, as is add_load (out of line, each was a call).
  // Written only where there is a history, which the normal force marks (an entry that does
  // not touch reads 8 bytes, not the history's 48: 3D WRA preset, wall rows -4%).
  auto clear = [&](std::uint32_t e) __attribute__((always_inline)) {
    if (wall_fn_[e] != 0.0) {
      wall_hist_[e] = ContactHistory<Dim>{};
      wall_fn_[e] = 0.0;
    }
  };

  const std::uint32_t e_last = last[-1].last - 1;  // the call's last entry (a row emptied by a patch keeps its last)
  // How far each piece can have moved since its gaps were found (the build, or the last patch:
  // recertify): its nodes' largest displacement, or the whole boundary's when that is not known (WSA's nodes move unevenly: there the
  // certificate skips 47% of the mesh entries with it, 35% with the whole boundary's).
  const std::span<const double> piece_motion = W.piece_motion();
  const double* piece_moved = piece_motion.empty() ? nullptr : piece_motion.data();
  // The motion of the pieces that moved most since the gaps were found: of the mesh's nodes
  // (the only rows skipped whole are the mesh's); not known, max_motion() while the gaps are the
  // build's, none after a patch found them again (recertify).
  const double inf = std::numeric_limits<double>::infinity();
  const double moved_most = piece_moved ? W.mesh_motion() : W.certificates_reset() ? inf : W.max_motion();
  constexpr double kClear = 1e-9;  // a barycentric weight this far from zero is clear of roundoff
  for (WallRow* it = first; it != last; ++it) {
    const std::size_t i = it->slot;
    const std::uint32_t b = it->first, e_end = it->last;
    // The row 4 on: its mass (the pair pass without damping never reads it, so it is not in
    // cache: in-process A/B, 3D presets, wall rows -2 to -8%, rigid and WRA alike), what the
    // contact law reads and writes of its particle, and its first history (wall rows -2 to -3%
    // more, WRA).
    {
      const WallRow& ahead = it[std::min<std::ptrdiff_t>(4, last - it - 1)];
      __builtin_prefetch(&P.mass[ahead.slot]);
      __builtin_prefetch(&P.velocity[ahead.slot]);
      __builtin_prefetch(&P.omega[ahead.slot]);
      __builtin_prefetch(&P.force[ahead.slot], 1);
      __builtin_prefetch(&P.moment[ahead.slot], 1);
      __builtin_prefetch(wall_hist_.data() + ahead.first, 1);  // (a row a patch emptied may end the arrays)
    }
    const double r = P.radius[i];
    const V x = P.position[i];
    if (!it->meshed) {
      // Planes and cylinders only: face contacts, nothing shared.
      for (std::uint32_t e = b; e < e_end; ++e) {
        const PieceId p = wall_piece_[e];
        const Piece<Dim>& pc = W.piece(p);
        const ContactParams& law = settings_.wall[pc.material];
        if (pc.kind == PieceKind::Plane) {
          const Plane<Dim>& pl = W.plane_of(p);
          const auto pd = plane_distance(pl, x);  // signed: a centre behind the plane is pushed back out
          if (!(pd.inside && pd.distance < r)) {
            clear(e);
            continue;
          }
          apply(i, e, x, r, pd.distance, -pl.normal, pl.velocity, law, 1.0, no_more);
        } else {
          const Cylinder& cyl = W.cylinder_of(p);
          const auto cd = cylinder_distance(cyl, x);  // signed, like a plane
          if (!(cd.distance < r)) {
            clear(e);
            continue;
          }
          apply(i, e, x, r, cd.distance, cd.outward, cyl.radial_velocity * cd.outward, law, 1.0, no_more);
        }
      }
      continue;
    }
    // How far the row's mesh pieces can have come since the build (wall_gap_), less the centre's
    // displacement (compared squared), the growth, the piece's motion and a margin above the
    // roundoff of the distances: an entry with a larger gap does not touch, and nothing else of
    // it is read. A row whose least gap is larger, with the motion of the walls that moved
    // most, touches nothing: skipped whole (a quarter of the rows of a membrane; its entries'
    // histories were cleared when the gaps were found, certify(), or when the row was last
    // evaluated: a row that touched then is evaluated once more, which clears them).
    const double moved2 = norm2(x - it->x0), slack = (r - it->r0) + 1e-9 * r;
    if (const double g = it->min_gap - slack - moved_most; it->live_end == b && g > 0.0 && g * g > moved2) continue;
    touch_end = b;
    cand.clear();
    faces_now.clear();
    // A touching candidate whose centre is outside the mesh: pushed back in.
    auto past_the_mesh = [&](Candidate& c) __attribute__((always_inline)) {
      c.normal = -c.normal;
      c.distance = -c.distance;
    };
    // The closest point of a mesh piece and what it gives the candidate: distance, normal,
    // whether it touches (one-sided for triangles: outside the mesh, see outside_mesh).
    // `past`: the node whose weight alone is below zero (past_one_edge), -1 if not known.
    // Inlined: called from two places it was a call, with a vzeroupper before it and a third
    // of its samples at the return (3D WSA preset: wall rows -0.0015 to -0.003 pair times).
    auto closest = [&](Candidate& c, int past) __attribute__((always_inline)) {
      const PieceId p = wall_piece_[c.entry];
      const Piece<Dim>& pc = W.piece(p);
      if constexpr (Dim == 3) {
        const Vec3 &a = W.node_position(pc.nodes[0]), &nb = W.node_position(pc.nodes[1]),
                   &nc = W.node_position(pc.nodes[2]);
        c.cp = past < 0 ? closest_on_triangle(x, a, nb, nc, pc.nodes) : closest_past_edge(x, a, nb, nc, pc.nodes, past);
      } else
        c.cp = closest_on_segment<2>(x, W.node_position(pc.nodes[0]), W.node_position(pc.nodes[1]), pc.nodes[0],
                                     pc.nodes[1]);
      const double dist = std::sqrt(c.cp.distance2);
      c.distance = dist;
      c.touching = dist < r && dist > 1e-12 * r;
      if (c.touching) c.normal = (c.cp.point - x) / dist;
      if constexpr (Dim == 3) {
        // Triangles are one-sided (anticlockwise seen from outside, the particles inside): a
        // centre pushed past the mesh, up to one radius, is still pushed back in, so that a
        // soft membrane under a strong force chain holds its particle instead of passing it.
        // The side of a closest point on the face is the plane's; of one on an edge or a
        // vertex, found once the contact is kept (outside_mesh, at its force: most are dropped,
        // held by a face).
        const FacePlane& f = face_[p];
        if (!f.valid()) return;
        if (c.touching) {
          if (c.cp.feature.kind != FeatureKind::Face) c.side_pending = true;
          else if (dot(x - c.cp.point, f.normal) > 0.0) past_the_mesh(c);
        } else if (dist <= 1e-12 * r) {  // on the face
          c.normal = f.normal;
          c.touching = true;
        }
      }
    };
    // Shared edges and vertices: a face contact on a piece that holds the
    // feature wins; otherwise the feature's contact counts once, its load split.
    auto holds = [&](const Candidate& c, const Feature& f) {
      const Piece<Dim>& pc = W.piece(wall_piece_[c.entry]);
      return on_nodes(pc.kind) && piece_has_feature(pc.nodes, Dim, f);
    };
    // A touching face contact of the row (one applied already or a candidate) holds f.
    auto a_face_holds = [&](const Feature& f, const Candidate* except, std::size_t faces_from = 0,
                            bool candidates = true) {
      for (std::size_t k = faces_from; k < faces_now.size(); ++k)
        if (piece_has_feature(faces_now[k], Dim, f)) return true;
      if (candidates)
        for (const Candidate& o : cand)
          if (&o != except && o.touching && o.cp.feature.kind == FeatureKind::Face && holds(o, f)) return true;
      return false;
    };
    // The edge of a triangle whose plane the centre projects past that edge's line only (one
    // weight below zero by more than roundoff, two above): into `edge`; the node opposite it,
    // -1 if there is none.
    auto past_one_edge = [&](const std::array<double, 3>& w, const std::array<NodeId, 3>& nodes, Feature& edge) {
      int k = -1;  // the node of the weight below zero
      for (int q = 0; q < 3; ++q) {
        const double wq = w[static_cast<std::size_t>(q)];
        if (wq < -kClear) {
          if (k >= 0) return -1;
          k = q;
        } else if (!(wq > kClear)) {
          return -1;
        }
      }
      if (k >= 0)
        edge = detail::edge(nodes[static_cast<std::size_t>((k + 1) % 3)], nodes[static_cast<std::size_t>((k + 2) % 3)]);
      return k;
    };
    for (std::uint32_t e = b; e < e_end; ++e) {
      const PieceId p = wall_piece_[e];
      if constexpr (Dim == 3) {
        // The plane 8 entries on (gathers the hardware cannot follow; the pieces, 24 KB for a
        // 1,200-triangle mesh, stay in cache: prefetched too, in-process A/B wall rows +2.1% WRA,
        // +1.7% WSA).
        const PieceId pa = wall_piece_[std::min(e + 8, e_last)];
        const char* ahead = reinterpret_cast<const char*>(&face_[pa]);
        __builtin_prefetch(ahead);
        __builtin_prefetch(ahead + 64);
      }
      const double gap = wall_gap_[e];
      // The entries are in order of their gaps (certify): past the last with a history, the
      // first that the walls that moved most cannot have closed ends the row.
      if (const double g = gap - slack - moved_most; e >= it->live_end && g > 0.0 && g * g > moved2) break;
      if (const double g = gap - slack - (piece_moved ? piece_moved[p] : moved_most); g > 0.0 && g * g > moved2) {
        clear(e);
        continue;
      }
      if constexpr (Dim == 3) {
        // Held by the triangle across an edge while the last classification stands (see
        // HeldCertificate): nothing of it is read.
        if (const HeldCertificate& h = wall_held_[e]; h.margin > 0.0) {
          const double moved = piece_moved ? std::max(piece_moved[p], piece_moved[h.across]) : moved_most;
          if (const double g = h.margin - static_cast<double>(h.k) * moved; g > 0.0 && g * g > moved2) {
            clear(e);
            continue;
          }
        }
      }
      if constexpr (Dim == 3) {
        // A valid plane is an active triangle's (Walls::face_planes): the piece's kind is not read
        // first (one load less ahead of the branch; in-process A/B, late 3D window: wall rows
        // -1.1% WRA, -1.2% WSA, against -0.1% with both ways the same).
        if (face_[p].valid()) {
          const FacePlane& f = face_[p];  // this pass's plane of the triangle
          const double height = f.height(x);  // of the centre above it, > 0 outside
          if (f.beyond(height, r)) {
            clear(e);
            continue;
          }
          const double wb = dot(f.weight[0], x) - f.weight_offset[0];
          const double wc = dot(f.weight[1], x) - f.weight_offset[1];
          const double wa = 1.0 - wb - wc;
          if (wa > kClear && wb > kClear && wc > kClear) {
            // A centre above the face's interior (every weight clear of zero) is closest to its
            // projection: the plane and the weights give all the contact needs. Inside or
            // (one-sided) outside, the normal is the face's and the signed distance the
            // height's negative. A face contact is never merged nor dropped: it is applied
            // now, and noted for the edges it holds (the row's face contacts come first).
            if (!(std::abs(height) < r)) {
              clear(e);
              continue;
            }
            const Piece<Dim>& pc = W.piece(p);
            apply(i, e, x, r, -height, f.normal, mesh_velocity(pc, {wa, wb, wc}), settings_.wall[pc.material], 1.0,
                  no_more);
            faces_now.push_back(pc.nodes);
            continue;
          }
          if (f.clear_of(height, {wa, wb, wc}, r)) {  // past an edge's line by more than the radius allows
            clear(e);
            continue;
          }
          // Past one edge's line only, an edge a touching face contact found before it in the
          // row holds: it would be dropped below whatever its closest point (held_by_a_face),
          // so it is cleared now, without a candidate (the membrane's usual case; the faces
          // after it in the row are asked once they are all known).
          Feature edge;
          const int past = past_one_edge({wa, wb, wc}, W.piece(p).nodes, edge);
          if (past >= 0 && a_face_holds(edge, nullptr)) {
            clear(e);
            continue;
          }
          Candidate& c = cand.emplace_back();
          c.entry = e;
          c.cp.weights = {wa, wb, wc};  // (the closest point's, once found)
          c.pending = true;
          c.past = past;
          c.edge = edge;
          c.faces_before = static_cast<std::uint32_t>(faces_now.size());
          continue;
        }
      }
      const PieceKind kind = W.piece(p).kind;
      Candidate& c = cand.emplace_back();
      c.entry = e;
      if (kind == PieceKind::Plane) {
        const Plane<Dim>& pl = W.plane_of(p);
        const auto pd = plane_distance(pl, x);
        c.distance = pd.distance;  // signed: a centre behind the plane is pushed back out
        c.touching = pd.inside && pd.distance < r;
      } else if (kind == PieceKind::Cylinder) {
        const auto cd = cylinder_distance(W.cylinder_of(p), x);
        c.distance = cd.distance;  // signed, like a plane
        c.touching = cd.distance < r;
      } else {
        closest(c, -1);  // a segment, or a triangle without a plane (degenerate)
      }
    }
    if constexpr (Dim == 3) {
      // Two triangles past the line of the edge they share (a particle over the edge, beside both
      // faces): the closest point of each is that edge's to the centre, one point. Found for the
      // first, taken by the second (its weights by node; the side is each one's, outside_mesh).
      auto same_edge = [&](Candidate& c) __attribute__((always_inline)) {
        for (const Candidate& o : cand) {
          if (&o == &c) return false;
          if (!o.found || o.past < 0 || !(o.edge == c.edge)) continue;
          if (o.cp.feature.kind == FeatureKind::Face || !(o.distance > 1e-12 * r)) return false;
          const auto& on = W.piece(wall_piece_[o.entry]).nodes;
          const auto& cn = W.piece(wall_piece_[c.entry]).nodes;
          c.cp.point = o.cp.point;
          c.cp.distance2 = o.cp.distance2;
          c.cp.feature = o.cp.feature;
          for (std::size_t q = 0; q < 3; ++q)
            c.cp.weights[q] = cn[q] == on[0] ? o.cp.weights[0] : cn[q] == on[1] ? o.cp.weights[1]
                              : cn[q] == on[2] ? o.cp.weights[2] : 0.0;
          c.distance = o.distance;
          c.touching = o.touching;
          c.normal = o.normal;
          c.side_pending = o.side_pending;
          return true;
        }
        return false;
      };
      // A triangle whose plane the centre projects past one edge's line only (one weight below
      // zero by more than roundoff, two above) is closest to that edge, at a point of it or at
      // one of its two nodes. If a touching face contact's triangle holds the edge, the
      // contact would be dropped below whatever the point: its closest point is not needed
      // (the membrane's usual case: a particle on one face near its neighbour's edge). One that
      // is not held is closest to that edge: its closest point from that edge's tests only.
      // (Only the faces applied after it and the face candidates can hold its edge.) Of two
      // past the same edge, the second takes the first's point (same_edge).
      for (Candidate& c : cand) {
        if (!c.pending) continue;
        if (c.past >= 0 && a_face_holds(c.edge, &c, c.faces_before)) continue;  // not touching: cleared below, as it would be dropped
        c.found = true;
        if (c.past >= 0 && same_edge(c)) continue;
        closest(c, c.past);
      }
    }
    bool on_feature = false;  // some touching candidate's closest point is an edge or a vertex
    for (const Candidate& c : cand) on_feature = on_feature || (c.touching && c.cp.feature.kind != FeatureKind::Face);
    // (Both passes look only at touching edge and vertex candidates.)
    if (on_feature) {
      // The touching edge and vertex candidates side by side, each with its feature and its
      // piece; a face candidate can hold one too (rare: a triangle without a plane).
      struct Touch {
        Feature feature;
        PieceId piece;
        int at;
        bool kept;
      };
      thread_local std::vector<Touch> touch;
      touch.clear();
      bool face_candidates = false;
      for (std::size_t a = 0; a < cand.size(); ++a) {
        const Candidate& c = cand[a];
        if (!c.touching) continue;
        if (c.cp.feature.kind == FeatureKind::Face) {
          face_candidates = face_candidates || on_nodes(W.piece(wall_piece_[c.entry]).kind);
          continue;
        }
        touch.push_back({c.cp.feature, wall_piece_[c.entry], static_cast<int>(a), true});
      }
      for (Touch& t : touch) {
        if (a_face_holds(t.feature, nullptr, 0, face_candidates)) {
          t.kept = false;
          cand[static_cast<std::size_t>(t.at)].owner = -2;
        }
      }
      // A shared feature's contact is owned by its lowest piece (whatever the row's order, so
      // that its history stays with one entry across rebuilds).
      for (const Touch& t : touch) {
        if (!t.kept) continue;
        const Touch* low = &t;
        for (const Touch& o : touch)
          if (o.kept && o.feature == t.feature && o.piece < low->piece) low = &o;
        if (low == &t) continue;
        cand[static_cast<std::size_t>(t.at)].owner = low->at;
        ++cand[static_cast<std::size_t>(low->at)].shares;
      }
    }
    for (std::size_t a = 0; a < cand.size(); ++a) {
      Candidate& c = cand[a];
      const std::uint32_t e = c.entry;
      if (!c.touching || c.owner != -1) {
        clear(e);
        continue;
      }
      const PieceId p = wall_piece_[e];
      const Piece<Dim>& pc = W.piece(p);
      V nrm;
      V vwall;
      if (pc.kind == PieceKind::Plane) {
        nrm = -W.plane_of(p).normal;
        vwall = W.plane_of(p).velocity;
      } else if (pc.kind == PieceKind::Cylinder) {
        nrm = cylinder_distance(W.cylinder_of(p), x).outward;
        vwall = W.cylinder_of(p).radial_velocity * nrm;
      } else {
        if constexpr (Dim == 3)
          if (c.side_pending && outside_mesh(W, face_, c.cp, p, x - c.cp.point)) past_the_mesh(c);
        nrm = c.normal;
        vwall = mesh_velocity(pc, c.cp.weights);
      }
      const ContactParams& law = settings_.wall[pc.material];
      if (c.shares == 1) {  // nothing merged into it
        apply(i, e, x, r, c.distance, nrm, vwall, law, 1.0, no_more);
        continue;
      }
      apply(i, e, x, r, c.distance, nrm, vwall, law, 1.0 / c.shares, [&](auto& add_load) {
        for (std::size_t o = 0; o < cand.size(); ++o)
          if (cand[o].owner == static_cast<int>(a)) add_load(wall_piece_[cand[o].entry]);
      });
    }
    it->live_end = touch_end;  // (every entry that does not touch was cleared)
  }
  st = s;
}

template class ContactSystem<2>;
template class ContactSystem<3>;

}  // namespace flexdem
