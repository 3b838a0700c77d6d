#include "lab/generate.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <unordered_map>

#include "core/types.hpp"

namespace flexdem {

template <int Dim>
double Region<Dim>::volume() const {
  if constexpr (Dim == 3) {
    if (cylinder_radius > 0.0) return kPi * cylinder_radius * cylinder_radius * (hi[2] - lo[2]);
  }
  double v = 1.0;
  for (int d = 0; d < Dim; ++d) v *= hi[d] - lo[d];
  return v;  // 2D: area times the unit thickness
}

template <int Dim>
bool Region<Dim>::contains(const Vec<Dim>& x, double margin) const {
  if constexpr (Dim == 3) {
    if (cylinder_radius > 0.0) {
      const double rr = cylinder_radius - margin;
      return rr > 0.0 && x[0] * x[0] + x[1] * x[1] <= rr * rr && x[2] >= lo[2] + margin && x[2] <= hi[2] - margin;
    }
  }
  for (int d = 0; d < Dim; ++d)
    if (x[d] < lo[d] + margin || x[d] > hi[d] - margin) return false;
  return true;
}

template <int Dim>
double mean_particle_volume(double rmin, double ratio) {
  // E[r^Dim] for r uniform in [a, b]: (b^(Dim+1) - a^(Dim+1)) / ((Dim+1)(b-a))
  const double a = rmin, b = ratio * rmin;
  if (b - a <= 1e-12 * a) return (Dim == 2 ? kPi : 4.0 / 3.0 * kPi) * std::pow(a, Dim);
  const double moment = (std::pow(b, Dim + 1) - std::pow(a, Dim + 1)) / ((Dim + 1) * (b - a));
  return Dim == 2 ? kPi * moment : 4.0 / 3.0 * kPi * moment;
}

template <int Dim>
double rmin_for_porosity(std::size_t count, double volume, double porosity, double ratio) {
  const double solid = (1.0 - porosity) * volume;
  const double unit = mean_particle_volume<Dim>(1.0, ratio);  // scales as rmin^Dim
  return std::pow(solid / (static_cast<double>(count) * unit), 1.0 / Dim);
}

template <int Dim>
std::vector<Sphere<Dim>> generate_cloud(const Region<Dim>& region, const GenerateSpec& spec) {
  std::mt19937_64 rng(spec.seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double rmax = spec.ratio * spec.rmin;
  const double cell = 2.0 * rmax;
  Vec<Dim> lo = region.lo, hi = region.hi;
  if constexpr (Dim == 3) {
    if (region.cylinder_radius > 0.0) {
      lo[0] = lo[1] = -region.cylinder_radius;
      hi[0] = hi[1] = region.cylinder_radius;
    }
  }
  std::array<long, Dim> dims{};
  for (int d = 0; d < Dim; ++d) dims[d] = std::max(1L, static_cast<long>(std::ceil((hi[d] - lo[d]) / cell)));
  auto key = [&](const std::array<long, Dim>& c) {
    long k = 0;
    for (int d = Dim - 1; d >= 0; --d) k = k * (dims[d] + 2) + (c[d] + 1);
    return k;
  };
  auto coords = [&](const Vec<Dim>& x) {
    std::array<long, Dim> c;
    for (int d = 0; d < Dim; ++d) c[d] = std::clamp(static_cast<long>((x[d] - lo[d]) / cell), 0L, dims[d] - 1);
    return c;
  };
  std::unordered_map<long, std::vector<std::uint32_t>> cells;
  std::vector<Sphere<Dim>> out;
  out.reserve(spec.count);
  // Large particles first: random addition jams later with the small ones, which fit in the gaps.
  std::vector<double> radii(spec.count);
  for (double& r : radii) r = spec.rmin * (1.0 + (spec.ratio - 1.0) * u(rng));
  std::sort(radii.begin(), radii.end(), std::greater<>());
  for (double r : radii) {
    bool placed = false;
    for (std::size_t attempt = 0; attempt < spec.max_attempts_per_particle && !placed; ++attempt) {
      Vec<Dim> x;
      for (int d = 0; d < Dim; ++d) x[d] = lo[d] + (hi[d] - lo[d]) * u(rng);
      if (!region.contains(x, r)) continue;
      const auto c = coords(x);
      bool free = true;
      std::array<long, Dim> o{};
      for (int k = 0; k < (Dim == 2 ? 9 : 27) && free; ++k) {
        int q = k;
        std::array<long, Dim> nc;
        for (int d = 0; d < Dim; ++d) {
          o[d] = q % 3 - 1;
          q /= 3;
          nc[d] = c[d] + o[d];
        }
        const auto it = cells.find(key(nc));
        if (it == cells.end()) continue;
        for (std::uint32_t j : it->second) {
          const double rs = r + out[j].radius;
          if (norm2(out[j].centre - x) < rs * rs) {
            free = false;
            break;
          }
        }
      }
      if (!free) continue;
      cells[key(c)].push_back(static_cast<std::uint32_t>(out.size()));
      out.push_back({x, r});
      placed = true;
    }
    if (!placed)
      throw InputError(fmt::format(
          "cannot place {} particles (rmin = {:.4g} m) without overlap: placed {} before jamming; "
          "lower the initial radius fraction (specimen.initial_radius_fraction) or the count",
          spec.count, spec.rmin, out.size()));
  }
  // Shuffle so that storage order carries no size bias.
  std::shuffle(out.begin(), out.end(), rng);
  return out;
}

template struct Region<2>;
template struct Region<3>;
template double mean_particle_volume<2>(double, double);
template double mean_particle_volume<3>(double, double);
template double rmin_for_porosity<2>(std::size_t, double, double, double);
template double rmin_for_porosity<3>(std::size_t, double, double, double);
template std::vector<Sphere<2>> generate_cloud<2>(const Region<2>&, const GenerateSpec&);
template std::vector<Sphere<3>> generate_cloud<3>(const Region<3>&, const GenerateSpec&);

}  // namespace flexdem
