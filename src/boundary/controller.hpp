#pragma once
// A wall controller sets wall velocities from the loads of the last contact
// pass (servo walls, flexible boundaries, strain-controlled platens). It sees the
// walls only: by the time it runs, the particles have already moved on to x(t + dt)
// (the force pass advances them in the same team of threads).
#include "contact/walls.hpp"
#include "core/types.hpp"
#include "io/archive.hpp"

namespace flexdem {

template <int Dim>
class WallController {
 public:
  virtual ~WallController() = default;
  /// Called after the force pass: read loads, set plane and node velocities.
  virtual void control(Walls<Dim>& walls, const StepContext& ctx) = 0;
  /// Called after the walls moved (e.g. the protruding-node check).
  virtual void after_move(Walls<Dim>& /*walls*/, const StepContext& /*ctx*/) {}
  /// Checkpoints: the state that changes during a run (the structure is rebuilt).
  virtual void archive(Archive& /*a*/) {}
};

}  // namespace flexdem
