#pragma once
// Random non-overlapping particle clouds (random sequential addition on a grid).
#include <cstdint>
#include <vector>

#include "core/vec.hpp"

namespace flexdem {

template <int Dim>
struct Sphere {
  Vec<Dim> centre{};
  double radius = 0.0;
};

/// Where the particles go: an axis-aligned box, or (3D) a cylinder about z.
template <int Dim>
struct Region {
  Vec<Dim> lo{}, hi{};          // box corners; the cylinder uses lo/hi for its z range
  double cylinder_radius = 0.0; // [m] > 0: cylinder of this radius about the z axis (3D)
  double volume() const;
  bool contains(const Vec<Dim>& x, double margin) const;
};

struct GenerateSpec {
  std::size_t count = 0;
  double rmin = 0.0;        // [m] radii uniform in [rmin, ratio * rmin]
  double ratio = 2.0;
  std::uint64_t seed = 1;
  std::size_t max_attempts_per_particle = 2000;
};

/// Places `count` particles without overlap, fully inside the region. Throws
/// InputError when the region is too full for random addition to finish.
template <int Dim>
std::vector<Sphere<Dim>> generate_cloud(const Region<Dim>& region, const GenerateSpec& spec);

/// Expected volume of one particle for radii uniform in [rmin, ratio rmin].
template <int Dim>
double mean_particle_volume(double rmin, double ratio);

/// rmin that gives the target porosity for `count` particles in volume V.
template <int Dim>
double rmin_for_porosity(std::size_t count, double volume, double porosity, double ratio);

}  // namespace flexdem
