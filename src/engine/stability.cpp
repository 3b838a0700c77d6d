#include "engine/stability.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace flexdem {

namespace {

template <int D>
bool finite(const Vec<D>& v) {
  for (int d = 0; d < D; ++d)
    if (!std::isfinite(v[d])) return false;
  return true;
}

template <int D>
std::string text(const Vec<D>& v) {
  std::string s = "(";
  for (int d = 0; d < D; ++d) s += fmt::format("{}{:.6g}", d ? ", " : "", v[d]);
  return s + ")";
}

}  // namespace

template <int Dim>
std::optional<std::string> find_instability(const Simulation<Dim>& sim, const StabilityBounds& bounds,
                                            StabilityPeaks* peaks) {
  StabilityPeaks seen;
  const auto& p = sim.particles();
  const std::size_t n = p.n_local;
  const auto particle = [&](std::size_t i) { return fmt::format("particle {} (r = {:.4g} m)", p.id[i], p.radius[i]); };
  for (std::size_t i = 0; i < n; ++i) {
    const char* what = !finite(p.position[i])   ? "position"
                       : !finite(p.velocity[i]) ? "velocity"
                       : !finite(p.omega[i])    ? "angular velocity"
                       : !finite(p.force[i])    ? "force"
                       : !finite(p.moment[i])   ? "moment"
                                                : nullptr;
    if (what) return fmt::format("{}: {} is not finite", particle(i), what);
  }
  const auto& W = sim.walls();
  for (std::size_t k = 0; k < W.piece_count(); ++k) {
    const auto id = static_cast<PieceId>(k);
    const Piece<Dim>& pc = W.piece(id);
    if (!pc.active) continue;
    if (pc.kind == PieceKind::Plane) {
      const auto& pl = W.plane_of(id);
      if (!finite(pl.point) || !finite(pl.velocity))
        return fmt::format("wall piece {} (plane, group {}): position or velocity is not finite", id, pc.group);
    } else if (pc.kind == PieceKind::Cylinder) {
      const auto& c = W.cylinder_of(id);
      if (!std::isfinite(c.radius) || !std::isfinite(c.radial_velocity) || c.radius <= 0.0)
        return fmt::format("wall piece {} (cylinder): radius {:.6g} m, velocity {:.6g} m/s", id, c.radius,
                           c.radial_velocity);
    } else {
      for (int a = 0; a < Dim; ++a) {
        const NodeId nd = pc.nodes[static_cast<std::size_t>(a)];
        if (!finite(W.node_position(nd)) || !finite(W.node_velocity(nd)))
          return fmt::format("wall piece {} (group {}): node {} position {} or velocity {} is not finite", id,
                             pc.group, nd, text(W.node_position(nd)), text(W.node_velocity(nd)));
      }
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    const double v = norm(p.velocity[i]);
    seen.speed = std::max(seen.speed, v);
    if (v > bounds.max_speed)
      return fmt::format("{}: speed {:.4g} m/s is above the bound {:.4g} m/s at {}", particle(i), v,
                         bounds.max_speed, text(p.position[i]));
  }
  std::optional<std::string> found;
  sim.contacts().for_each_particle_contact(p, [&](std::size_t i, std::size_t j, double, const auto&) {
    if (found || i >= n || j >= n) return;
    const double rmin = std::min(p.radius[i], p.radius[j]);
    const double overlap = p.radius[i] + p.radius[j] - norm(p.position[i] - p.position[j]);
    seen.overlap = std::max(seen.overlap, overlap / rmin);
    if (overlap > bounds.max_overlap * rmin)
      found = fmt::format("particles {} and {} overlap by {:.3g} of the smaller radius (bound {:.3g}) at {}",
                          p.id[i], p.id[j], overlap / rmin, bounds.max_overlap, text(p.position[i]));
  });
  if (found) return found;
  // A wall contact's depth from its normal force (the linear normal law): the contact point
  // alone cannot tell a centre in front of the surface from one sunk past it.
  const auto& laws = sim.contacts().settings().wall;
  sim.contacts().for_each_wall_contact([&](std::size_t i, PieceId piece, const Vec<Dim>&, double fn) {
    if (found || i >= n) return;
    const std::size_t m = W.piece(piece).material;
    const double kn = laws[m < laws.size() ? m : 0].kn;
    const double depth = fn / kn;
    seen.wall_overlap = std::max(seen.wall_overlap, depth / p.radius[i]);
    if (depth > bounds.max_wall_overlap * p.radius[i])
      found = fmt::format("{} overlaps wall piece {} (group {}) by {:.3g} of its radius (bound {:.3g}) at {}",
                          particle(i), piece, W.piece(piece).group, depth / p.radius[i], bounds.max_wall_overlap,
                          text(p.position[i]));
  });
  if (peaks) {
    peaks->speed = std::max(peaks->speed, seen.speed);
    peaks->overlap = std::max(peaks->overlap, seen.overlap);
    peaks->wall_overlap = std::max(peaks->wall_overlap, seen.wall_overlap);
  }
  return found;
}

template std::optional<std::string> find_instability<2>(const Simulation<2>&, const StabilityBounds&,
                                                         StabilityPeaks*);
template std::optional<std::string> find_instability<3>(const Simulation<3>&, const StabilityBounds&,
                                                         StabilityPeaks*);

}  // namespace flexdem
