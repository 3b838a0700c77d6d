#include "contact/contact_system.hpp"

#include <algorithm>
#include <cmath>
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

/// Builds CSR rows from (row, value) pairs, rows sorted by `less` on the values.
template <class T, class Less>
void to_csr(std::size_t rows, std::vector<std::pair<std::uint32_t, T>>& items, std::vector<std::uint32_t>& start,
            std::vector<T>& values, Less less) {
  std::sort(items.begin(), items.end(), [&](const auto& a, const auto& b) {
    return a.first != b.first ? a.first < b.first : less(a.second, b.second);
  });
  start.assign(rows + 1, 0);
  for (const auto& it : items) ++start[it.first + 1];
  for (std::size_t r = 0; r < rows; ++r) start[r + 1] += start[r];
  values.resize(items.size());
  for (std::size_t k = 0; k < items.size(); ++k) values[k] = items[k].second;
}

bool piece_has_feature(const std::array<NodeId, 3>& nodes, int count, const Feature& f) {
  auto has = [&](NodeId n) {
    for (int k = 0; k < count; ++k)
      if (nodes[k] == n) return true;
    return false;
  };
  if (f.kind == FeatureKind::Vertex) return has(f.nodes[0]);
  if (f.kind == FeatureKind::Edge) return has(f.nodes[0]) && has(f.nodes[1]);
  return false;
}

}  // namespace

template <int Dim>
typename ContactSystem<Dim>::Saved ContactSystem<Dim>::save(const ParticleStore<Dim>& p) const {
  Saved s;
  for (std::size_t i = 0; i + 1 < pair_start_.size(); ++i)
    for (std::uint32_t e = pair_start_[i]; e < pair_start_[i + 1]; ++e) {
      if (is_zero(pair_hist_[e])) continue;
      s.pair_a.push_back(p.id[i]);
      s.pair_b.push_back(p.id[pair_j_[e]]);
      s.pair_hist.push_back(pair_hist_[e]);
    }
  for (std::size_t i = 0; i + 1 < wall_start_.size(); ++i)
    for (std::uint32_t e = wall_start_[i]; e < wall_start_[i + 1]; ++e) {
      if (is_zero(wall_hist_[e])) continue;
      s.wall_particle.push_back(p.id[i]);
      s.wall_piece.push_back(wall_piece_[e]);
      s.wall_hist.push_back(wall_hist_[e]);
    }
  return s;
}

template <int Dim>
const ContactHistory<Dim>* ContactSystem<Dim>::find_history(const ParticleStore<Dim>& p, ParticleId a,
                                                            ParticleId b) const {
  for (std::size_t i = 0; i + 1 < pair_start_.size(); ++i)
    for (std::uint32_t e = pair_start_[i]; e < pair_start_[i + 1]; ++e) {
      const ParticleId x = p.id[i], y = p.id[pair_j_[e]];
      if ((x == a && y == b) || (x == b && y == a)) return &pair_hist_[e];
    }
  return nullptr;
}

template <int Dim>
bool ContactSystem<Dim>::update(const ParticleStore<Dim>& particles, Walls<Dim>& walls) {
  bool need = stale_ || walls.version() != walls_version_ || pos_at_build_.size() != particles.size();
  if (!need) {
    // Displacement plus radius growth (radius expansion) since the lists were built.
    double d2max = 0.0, grown = 0.0;
    for (std::size_t i = 0; i < particles.size(); ++i) {
      d2max = std::max(d2max, norm2(particles.position[i] - pos_at_build_[i]));
      grown = std::max(grown, particles.radius[i] - radius_at_build_[i]);
    }
    const double dmax = std::sqrt(d2max) + grown;
    need = 2.0 * dmax > settings_.skin || dmax + walls.max_motion() > settings_.skin;
  }
  if (need) rebuild(particles, walls);
  return need;
}

template <int Dim>
void ContactSystem<Dim>::rebuild(const ParticleStore<Dim>& particles, Walls<Dim>& walls) {
  const std::size_t n = particles.size();
  const double skin = settings_.skin;
  const double rmax = particles.max_radius();

  // Old history, keyed by identity.
  using PairKey = std::pair<ParticleId, ParticleId>;
  using WallKey = std::pair<ParticleId, PieceId>;
  HistoryIndex<PairKey, ContactHistory<Dim>> old_pairs;
  HistoryIndex<WallKey, ContactHistory<Dim>> old_walls;
  if (has_restored_) {
    for (std::size_t k = 0; k < restored_.pair_a.size(); ++k) {
      const auto a = restored_.pair_a[k], b = restored_.pair_b[k];
      old_pairs.entries.push_back({{std::min(a, b), std::max(a, b)}, restored_.pair_hist[k]});
    }
    for (std::size_t k = 0; k < restored_.wall_particle.size(); ++k)
      old_walls.entries.push_back({{restored_.wall_particle[k], restored_.wall_piece[k]}, restored_.wall_hist[k]});
    has_restored_ = false;
    restored_ = {};
  } else {
    for (std::size_t i = 0; i + 1 < pair_start_.size(); ++i)
      for (std::uint32_t e = pair_start_[i]; e < pair_start_[i + 1]; ++e)
        if (!is_zero(pair_hist_[e])) {
          const ParticleId a = pair_ids_[e].first, b = pair_ids_[e].second;
          old_pairs.entries.push_back({{a, b}, pair_hist_[e]});
        }
    for (std::size_t i = 0; i + 1 < wall_start_.size(); ++i)
      for (std::uint32_t e = wall_start_[i]; e < wall_start_[i + 1]; ++e)
        if (!is_zero(wall_hist_[e])) old_walls.entries.push_back({{wall_ids_[e], wall_piece_[e]}, wall_hist_[e]});
  }
  old_pairs.sort();
  old_walls.sort();

  // Particle pairs within r_i + r_j + skin, owned by the lower id.
  grid_.build(std::span<const V>(particles.position), 2.0 * rmax + skin, std::max<std::size_t>(8 * n, 64));
  std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
  pairs.reserve(n * (Dim == 2 ? 4 : 8));
  grid_.for_each_candidate_pair([&](std::uint32_t i, std::uint32_t j) {
    const double reach = particles.radius[i] + particles.radius[j] + skin;
    if (norm2(particles.position[j] - particles.position[i]) >= reach * reach) return;
    if (particles.id[j] < particles.id[i]) std::swap(i, j);
    pairs.push_back({i, j});
  });
  to_csr(n, pairs, pair_start_, pair_j_,
         [&](std::uint32_t a, std::uint32_t b) { return particles.id[a] < particles.id[b]; });
  pair_hist_.assign(pair_j_.size(), ContactHistory<Dim>{});
  pair_fn_.assign(pair_j_.size(), 0.0);
  pair_ids_.resize(pair_j_.size());
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t e = pair_start_[i]; e < pair_start_[i + 1]; ++e) {
      pair_ids_[e] = {particles.id[i], particles.id[pair_j_[e]]};
      if (const auto* h = old_pairs.find(pair_ids_[e])) pair_hist_[e] = *h;
    }

  // Particle-wall candidates within r + skin of an active piece.
  std::vector<std::pair<std::uint32_t, PieceId>> near;
  for (PieceId p = 0; p < walls.piece_count(); ++p) {
    const Piece<Dim>& pc = walls.piece(p);
    if (!pc.active) continue;
    if (pc.kind == PieceKind::Plane) {
      const Plane<Dim>& pl = walls.plane_of(p);
      for (std::uint32_t i = 0; i < n; ++i) {
        if (plane_distance(pl, particles.position[i]).distance < particles.radius[i] + skin) near.push_back({i, p});
      }
      continue;
    }
    if (pc.kind == PieceKind::Cylinder) {
      const Cylinder& cyl = walls.cylinder_of(p);
      for (std::uint32_t i = 0; i < n; ++i)
        if (cylinder_distance(cyl, particles.position[i]).distance < particles.radius[i] + skin) near.push_back({i, p});
      continue;
    }
    V lo = walls.node_position(pc.nodes[0]), hi = lo;
    for (int k = 1; k < Dim; ++k)
      for (int d = 0; d < Dim; ++d) {
        lo[d] = std::min(lo[d], walls.node_position(pc.nodes[k])[d]);
        hi[d] = std::max(hi[d], walls.node_position(pc.nodes[k])[d]);
      }
    const double reach = rmax + skin;
    for (int d = 0; d < Dim; ++d) {
      lo[d] -= reach;
      hi[d] += reach;
    }
    grid_.for_each_in_box(lo, hi, [&](std::uint32_t i) {
      const double r = particles.radius[i] + skin;
      if (closest_on_piece(walls, p, particles.position[i]).distance2 < r * r) near.push_back({i, p});
    });
  }
  to_csr(n, near, wall_start_, wall_piece_, [](PieceId a, PieceId b) { return a < b; });
  wall_hist_.assign(wall_piece_.size(), ContactHistory<Dim>{});
  wall_fn_.assign(wall_piece_.size(), 0.0);
  wall_point_.assign(wall_piece_.size(), V{});
  wall_ids_.resize(wall_piece_.size());
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t e = wall_start_[i]; e < wall_start_[i + 1]; ++e) {
      wall_ids_[e] = particles.id[i];
      if (const auto* h = old_walls.find({particles.id[i], wall_piece_[e]})) wall_hist_[e] = *h;
    }

  pos_at_build_ = particles.position;
  radius_at_build_ = particles.radius;
  walls.reset_motion();
  walls_version_ = walls.version();
  stale_ = false;
  ++stats_.rebuilds;
}

template <int Dim>
void ContactSystem<Dim>::compute_forces(ParticleStore<Dim>& particles, Walls<Dim>& walls, const StepContext& ctx) {
  const std::size_t rebuilds = stats_.rebuilds;
  stats_ = ContactStats{};
  stats_.rebuilds = rebuilds;
  particle_pass(particles, ctx.dt);
  wall_pass(particles, walls, ctx.dt);
}

template <int Dim>
void ContactSystem<Dim>::particle_pass(ParticleStore<Dim>& P, double dt) {
  const ContactParams& law = settings_.particle;
  const std::size_t n = P.size();
  for (std::size_t i = 0; i < n; ++i) {
    for (std::uint32_t e = pair_start_[i]; e < pair_start_[i + 1]; ++e) {
      const std::uint32_t j = pair_j_[e];
      const V d = P.position[j] - P.position[i];
      const double rsum = P.radius[i] + P.radius[j];
      const double dist2 = norm2(d);
      if (dist2 >= rsum * rsum || dist2 == 0.0) {
        pair_hist_[e] = ContactHistory<Dim>{};
        pair_fn_[e] = 0.0;
        continue;
      }
      const double dist = std::sqrt(dist2);
      const V nrm = d / dist;
      const double overlap = rsum - dist;
      const V ri = (P.radius[i] - 0.5 * overlap) * nrm;   // centre of i -> contact point
      const V rj = -(P.radius[j] - 0.5 * overlap) * nrm;  // centre of j -> contact point
      ContactKinematics<Dim> k;
      k.normal = nrm;
      k.overlap = overlap;
      k.rel_velocity = (P.velocity[j] + cross(P.omega[j], rj)) - (P.velocity[i] + cross(P.omega[i], ri));
      k.rel_omega = P.omega[j] - P.omega[i];
      k.rbar = P.radius[i] * P.radius[j] / rsum;
      k.mass_eff = P.mass[i] * P.mass[j] / (P.mass[i] + P.mass[j]);
      const ContactForce<Dim> f = evaluate_contact(law, k, pair_hist_[e], dt);
      P.force[i] += f.force;
      P.force[j] -= f.force;
      P.moment[i] += cross(ri, f.force) + f.rolling_moment;
      P.moment[j] += cross(rj, -f.force) - f.rolling_moment;
      pair_fn_[e] = f.normal_force > 0.0 ? f.normal_force : 1e-300;
      ++stats_.particle_contacts;
      stats_.sliding += f.sliding ? 1 : 0;
      stats_.contact_force_sum += norm(f.force);
    }
  }
}

template <int Dim>
void ContactSystem<Dim>::wall_pass(ParticleStore<Dim>& P, Walls<Dim>& W, double dt) {
  W.clear_loads();
  struct Candidate {
    std::uint32_t entry;
    ClosestPoint<Dim> cp;
    double distance;
    bool touching;
    int owner;   // -1: kept (owns its contact); >= 0: merged into that candidate; -2: dropped
    int shares;  // pieces the owned contact is split among
  };
  std::vector<Candidate> cand;
  const std::size_t n = P.size();
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t b = wall_start_[i], e_end = wall_start_[i + 1];
    if (b == e_end) continue;
    const double r = P.radius[i];
    const V& x = P.position[i];
    cand.clear();
    for (std::uint32_t e = b; e < e_end; ++e) {
      const PieceId p = wall_piece_[e];
      Candidate c{e, {}, 0.0, false, -1, 1};
      if (W.piece(p).kind == PieceKind::Plane) {
        const Plane<Dim>& pl = W.plane_of(p);
        const auto pd = plane_distance(pl, x);
        c.cp.point = x - pd.distance * pl.normal;
        c.distance = pd.distance;  // signed: a centre behind the plane is pushed back out
        c.touching = pd.inside && pd.distance < r;
      } else if (W.piece(p).kind == PieceKind::Cylinder) {
        const auto cd = cylinder_distance(W.cylinder_of(p), x);
        c.cp.point = x + cd.distance * cd.outward;
        c.distance = cd.distance;  // signed, like a plane
        c.touching = cd.distance < r;
      } else {
        c.cp = closest_on_piece(W, p, x);
        c.distance = std::sqrt(c.cp.distance2);
        c.touching = c.distance < r && c.distance > 1e-12 * r;
      }
      cand.push_back(c);
    }
    // Shared edges and vertices: a face contact on a piece that holds the
    // feature wins; otherwise the feature's contact counts once, its load split.
    auto holds = [&](const Candidate& c, const Feature& f) {
      const Piece<Dim>& pc = W.piece(wall_piece_[c.entry]);
      const bool meshed = pc.kind == PieceKind::Segment || pc.kind == PieceKind::Triangle;
      return meshed && piece_has_feature(pc.nodes, Dim, f);
    };
    for (Candidate& ca : cand) {
      if (!ca.touching || ca.cp.feature.kind == FeatureKind::Face) continue;
      for (const Candidate& co : cand)
        if (co.touching && co.cp.feature.kind == FeatureKind::Face && holds(co, ca.cp.feature)) ca.owner = -2;
    }
    for (std::size_t a = 0; a < cand.size(); ++a) {
      Candidate& ca = cand[a];
      if (!ca.touching || ca.owner != -1 || ca.cp.feature.kind == FeatureKind::Face) continue;
      for (std::size_t o = 0; o < a; ++o) {
        Candidate& co = cand[o];
        if (co.touching && co.owner == -1 && co.cp.feature == ca.cp.feature) {
          ca.owner = static_cast<int>(o);
          ++co.shares;
          break;
        }
      }
    }
    for (std::size_t a = 0; a < cand.size(); ++a) {
      Candidate& c = cand[a];
      const std::uint32_t e = c.entry;
      if (!c.touching || c.owner != -1) {
        wall_hist_[e] = ContactHistory<Dim>{};
        wall_fn_[e] = 0.0;
        continue;
      }
      const PieceId p = wall_piece_[e];
      const Piece<Dim>& pc = W.piece(p);
      const ContactParams& law = settings_.wall[pc.material];
      V nrm;
      V vwall;
      if (pc.kind == PieceKind::Plane) {
        nrm = -W.plane_of(p).normal;
        vwall = W.plane_of(p).velocity;
      } else if (pc.kind == PieceKind::Cylinder) {
        nrm = cylinder_distance(W.cylinder_of(p), x).outward;
        vwall = W.cylinder_of(p).radial_velocity * nrm;
      } else {
        nrm = (c.cp.point - x) / c.distance;
        vwall = V{};
        for (int k = 0; k < Dim; ++k) vwall += c.cp.weights[k] * W.node_velocity(pc.nodes[k]);
      }
      const double overlap = r - c.distance;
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
      ++stats_.wall_contacts;
      stats_.sliding += f.sliding ? 1 : 0;
      stats_.contact_force_sum += norm(f.force);
      // Loads on the wall: split among the pieces that share the feature.
      const double share = 1.0 / c.shares;
      auto add_load = [&](PieceId piece) {
        PieceLoad<Dim>& L = W.load(piece);
        L.force -= share * f.force;
        L.normal_force += share * f.normal_force;
        L.kn_sum += share * law.kn;
        L.contacts += share;
      };
      add_load(p);
      for (std::size_t o = 0; o < cand.size(); ++o)
        if (cand[o].owner == static_cast<int>(a)) add_load(wall_piece_[cand[o].entry]);
    }
  }
}

template class ContactSystem<2>;
template class ContactSystem<3>;

}  // namespace flexdem
