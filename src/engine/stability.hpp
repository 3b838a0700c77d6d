#pragma once
// Instability detection: a run that has gone wrong (a NaN, a particle shot away, particles
// sunk into each other) must stop with a message, not run on and write nonsense.
//
// find_instability() reads the state between steps and names the first problem it finds,
// with the particle or wall piece: non-finite values first (particles, then wall nodes,
// planes and cylinders), then speeds, then overlaps of the touching contacts. What the
// bounds are is the caller's business (lab/compression_test derives them from the loading).
#include <limits>
#include <optional>
#include <string>

#include "engine/simulation.hpp"

namespace flexdem {

struct StabilityBounds {
  double max_speed = std::numeric_limits<double>::infinity();  // [m/s]
  double max_overlap = 1.0;       // particle-particle overlap / the smaller radius
  double max_wall_overlap = 4.0;  // particle-wall overlap / the radius
};

/// The largest values seen against the bounds (how much margin a healthy run has).
struct StabilityPeaks {
  double speed = 0.0;         // [m/s]
  double overlap = 0.0;       // of the smaller radius
  double wall_overlap = 0.0;  // of the radius
};

/// "particle 12 (r = 0.001 m): velocity is not finite", or nullopt when healthy. `peaks`, when
/// given, is raised to the largest values of this state.
template <int Dim>
std::optional<std::string> find_instability(const Simulation<Dim>& sim, const StabilityBounds& bounds,
                                            StabilityPeaks* peaks = nullptr);

extern template std::optional<std::string> find_instability<2>(const Simulation<2>&, const StabilityBounds&,
                                                                StabilityPeaks*);
extern template std::optional<std::string> find_instability<3>(const Simulation<3>&, const StabilityBounds&,
                                                                StabilityPeaks*);

}  // namespace flexdem
