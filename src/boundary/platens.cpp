#include "boundary/platens.hpp"

#include "boundary/rigid_lateral.hpp"

namespace flexdem {

template <int Dim>
PlatenIds<Dim> Platens<Dim>::add(Walls<Dim>& walls, double height, std::uint16_t group, std::uint16_t material) {
  Plane<Dim> bottom, top;
  bottom.normal[Dim - 1] = 1.0;
  top.normal[Dim - 1] = -1.0;
  top.point[Dim - 1] = height;
  PlatenIds<Dim> ids;
  ids.bottom = walls.add_plane(bottom, group, material);
  ids.top = walls.add_plane(top, group, material);
  return ids;
}

template <int Dim>
double Platens<Dim>::cross_section(const Walls<Dim>& w) const {
  const double h = platen_gap(w, ids_);
  return h > 0.0 && lateral_ ? lateral_->enclosed_volume(w) / h : 0.0;
}

template <int Dim>
double Platens<Dim>::axial_stress(const Walls<Dim>& w) const {
  const double a = cross_section(w);
  return a > 0.0 ? 0.5 * (w.load(ids_.bottom).normal_force + w.load(ids_.top).normal_force) / a : 0.0;
}

template <int Dim>
void Platens<Dim>::control(Walls<Dim>& w, const StepContext& ctx) {
  Plane<Dim>& bottom = w.plane_of(ids_.bottom);
  Plane<Dim>& top = w.plane_of(ids_.top);
  switch (mode_) {
    case Mode::Hold:
      bottom.velocity = Vec<Dim>{};
      top.velocity = Vec<Dim>{};
      break;
    case Mode::Strain:
      bottom.velocity = Vec<Dim>{};
      top.velocity = Vec<Dim>{};
      bottom.velocity[Dim - 1] = speed_;
      top.velocity[Dim - 1] = -speed_;
      break;
    case Mode::Servo: {
      const double a = cross_section(w);
      bool clamped = false;
      for (int k = 0; k < 2; ++k) {
        const PieceId id = k == 0 ? ids_.bottom : ids_.top;
        const auto& load = w.load(id);
        const auto out = servo_velocity<Dim>(servo_, load.normal_force / a, a, load.kn_sum, ctx.dt, &state_[k]);
        // outward = -inward normal
        w.plane_of(id).velocity = -out.velocity * w.plane_of(id).normal;
        clamped = clamped || out.clamped;
      }
      clamped_steps += clamped ? 1 : 0;
      break;
    }
  }
}

template class Platens<2>;
template class Platens<3>;

}  // namespace flexdem
