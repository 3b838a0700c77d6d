#pragma once
// The control group: rigid lateral walls whose position is servo-controlled.
// 2D: two straight walls (planes) at x = -W/2 and +W/2, each with its own servo.
// 3D: a rigid cylinder whose radius is servo-controlled.
// Local stress is reported in 15 equal axial bins from the wall contact points.
#include "boundary/lateral.hpp"

namespace flexdem {

template <int Dim>
class RigidLateral final : public LateralBoundary<Dim> {
 public:
  using V = Vec<Dim>;
  /// 2D: half_width is the wall distance from the axis; 3D: the cylinder radius.
  static RigidLateral build(Walls<Dim>& walls, double half_width, PlatenIds<Dim> platens, ServoSettings servo,
                            std::uint16_t group = 1, std::uint16_t material = 0, int bins = 15);

  std::string_view kind() const override { return "rigid"; }
  void control(Walls<Dim>& walls, const StepContext& ctx) override;
  void archive(Archive& a) override { a.vec(state_), a.pod(servo_on_), a.pod(this->clamped_steps); }
  double pressure(const Walls<Dim>& w) const override;
  double area(const Walls<Dim>& w) const override;
  std::vector<PiecePressure> pieces(const Walls<Dim>& w, const ContactSystem<Dim>& c,
                                    const ParticleStore<Dim>& p) const override;
  double enclosed_volume(const Walls<Dim>& w) const override;
  bool contains(const Walls<Dim>& w, const V& x) const override;
  std::vector<std::pair<double, double>> profile(const Walls<Dim>& w) const override;

  /// The lateral pieces: 2D {left, right} planes, 3D {cylinder}.
  const std::vector<PieceId>& walls_ids() const { return ids_; }
  /// Horizontal position of a wall: 2D x of the right wall (sign = +1) or left (-1); 3D radius.
  double position(const Walls<Dim>& w, int side = 1) const;
  /// Servo on (default) or walls held still.
  void set_servo(bool on) { servo_on_ = on; }
  /// Pressure on each wall separately: 2D {left, right}, 3D {cylinder} [Pa].
  std::vector<double> wall_pressures(const Walls<Dim>& w) const;

 private:
  double height(const Walls<Dim>& w) const;
  std::vector<PieceId> ids_;
  std::vector<ServoState> state_;
  int bins_ = 15;
  bool servo_on_ = true;
};

extern template class RigidLateral<2>;
extern template class RigidLateral<3>;

/// Height between the platens [m].
template <int Dim>
double platen_gap(const Walls<Dim>& w, const PlatenIds<Dim>& p) {
  return w.plane_of(p.top).point[Dim - 1] - w.plane_of(p.bottom).point[Dim - 1];
}

}  // namespace flexdem
