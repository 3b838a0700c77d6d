#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>

namespace flexdem {

/// Particle identity, stable for the life of a run. Independent of the storage
/// index: sorting or (later) domain decomposition moves particles between slots.
using ParticleId = std::uint64_t;
/// Wall piece identity (plane, segment, triangle). Retired pieces keep their id.
using PieceId = std::uint32_t;
using NodeId = std::uint32_t;
using MaterialId = std::uint16_t;

inline constexpr double kPi = 3.14159265358979323846;

/// What one step needs to know about time.
struct StepContext {
  double dt = 0.0;          // [s]
  std::uint64_t index = 0;  // step number, counted from the start of the run
  double time = 0.0;        // [s]
};

/// An input the user got wrong: the message names the key and what is allowed.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The simulation became unstable (NaN, runaway particle, overlap, escape, servo diverging):
/// the message names the cause, the step and the particle or wall piece.
class SimulationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace flexdem
