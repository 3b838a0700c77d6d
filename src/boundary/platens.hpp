#pragma once
// The two loading platens (unbounded planes normal to the axis, so boundary
// vertices can slide on them): servo-controlled during consolidation, strain
// controlled (both moving towards the centre) during shearing.
#include "boundary/lateral.hpp"

namespace flexdem {

template <int Dim>
class Platens final : public WallController<Dim> {
 public:
  enum class Mode { Hold, Servo, Strain };

  /// Adds the bottom (at z = 0) and top (at z = height) planes.
  static PlatenIds<Dim> add(Walls<Dim>& walls, double height, std::uint16_t group = 0, std::uint16_t material = 0);

  Platens(PlatenIds<Dim> ids, const LateralBoundary<Dim>* lateral) : ids_(ids), lateral_(lateral) {}

  void control(Walls<Dim>& walls, const StepContext& ctx) override;
  void archive(Archive& a) override { a.pod(mode_), a.pod(servo_), a.pod(state_), a.pod(speed_), a.pod(clamped_steps); }

  void hold() { mode_ = Mode::Hold; }
  /// Each platen servoes sigma_axial = its normal force / current cross-section to `servo.target_pa`.
  void servo_to(const ServoSettings& s) {
    mode_ = Mode::Servo;
    servo_ = s;
  }
  /// Both platens move towards the centre at speed_m_s each (strain rate * H0 / 2).
  void strain(double speed_m_s) {
    mode_ = Mode::Strain;
    speed_ = speed_m_s;
  }
  Mode mode() const { return mode_; }
  void set_lateral(const LateralBoundary<Dim>* l) { lateral_ = l; }

  /// Cross-section V / H [m^2] (2D: width times the thickness).
  double cross_section(const Walls<Dim>& w) const;
  /// sigma1: mean of the two platen normal forces / cross-section [Pa].
  double axial_stress(const Walls<Dim>& w) const;
  double stress(const Walls<Dim>& w, PieceId platen) const { return w.load(platen).normal_force / cross_section(w); }
  const PlatenIds<Dim>& ids() const { return ids_; }
  std::uint64_t clamped_steps = 0;

 private:
  PlatenIds<Dim> ids_;
  const LateralBoundary<Dim>* lateral_;
  Mode mode_ = Mode::Hold;
  ServoSettings servo_;
  ServoState state_[2];
  double speed_ = 0.0;
};

extern template class Platens<2>;
extern template class Platens<3>;

}  // namespace flexdem
