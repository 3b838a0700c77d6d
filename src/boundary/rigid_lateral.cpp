#include "boundary/rigid_lateral.hpp"

#include <algorithm>
#include <cmath>

namespace flexdem {

template <int Dim>
RigidLateral<Dim> RigidLateral<Dim>::build(Walls<Dim>& walls, double half_width, PlatenIds<Dim> platens,
                                           ServoSettings servo, std::uint16_t group, std::uint16_t material,
                                           int bins) {
  RigidLateral b;
  b.servo = servo;
  b.platens = platens;
  b.bins_ = bins;
  b.state_.assign(Dim == 2 ? 2 : 1, ServoState{});
  if constexpr (Dim == 2) {
    for (int side : {-1, 1}) {
      Plane<2> pl;
      pl.point[0] = side * half_width;
      pl.normal[0] = -side;  // towards the particles
      b.ids_.push_back(walls.add_plane(pl, group, material));
    }
  } else {
    b.ids_.push_back(walls.add_cylinder(Cylinder{.radius = half_width, .radial_velocity = 0.0}, group, material));
  }
  return b;
}

template <int Dim>
double RigidLateral<Dim>::height(const Walls<Dim>& w) const {
  return platen_gap(w, this->platens);
}

template <int Dim>
double RigidLateral<Dim>::position(const Walls<Dim>& w, int side) const {
  if constexpr (Dim == 2) return w.plane_of(ids_[side > 0 ? 1 : 0]).point[0];
  else return w.cylinder_of(ids_[0]).radius;
}

template <int Dim>
std::vector<double> RigidLateral<Dim>::wall_pressures(const Walls<Dim>& w) const {
  const double a = area(w) / static_cast<double>(ids_.size());
  std::vector<double> out;
  for (PieceId id : ids_) out.push_back(w.load(id).normal_force / a);
  return out;
}

template <int Dim>
double RigidLateral<Dim>::area(const Walls<Dim>& w) const {
  const double h = height(w);
  if constexpr (Dim == 2) return 2.0 * h * this->servo.thickness;
  else return 2.0 * kPi * w.cylinder_of(ids_[0]).radius * h;
}

template <int Dim>
double RigidLateral<Dim>::pressure(const Walls<Dim>& w) const {
  double f = 0.0;
  for (PieceId id : ids_) f += w.load(id).normal_force;
  const double a = area(w);
  return a > 0.0 ? f / a : 0.0;
}

template <int Dim>
void RigidLateral<Dim>::control(Walls<Dim>& w, const StepContext& ctx) {
  const double h = height(w);
  bool clamped = false;
  if (!servo_on_) {
    if constexpr (Dim == 2) {
      for (PieceId id : ids_) w.plane_of(id).velocity = V{};
    } else {
      w.cylinder_of(ids_[0]).radial_velocity = 0.0;
    }
    return;
  }
  if constexpr (Dim == 2) {
    for (std::size_t k = 0; k < ids_.size(); ++k) {
      const double a = h * this->servo.thickness;
      const auto& load = w.load(ids_[k]);
      const auto out = servo_velocity<2>(this->servo, load.normal_force / a, a, load.kn_sum, ctx.dt, &state_[k]);
      // outward is -normal
      w.plane_of(ids_[k]).velocity = -out.velocity * w.plane_of(ids_[k]).normal;
      clamped = clamped || out.clamped;
    }
  } else {
    const double a = area(w);
    const auto& load = w.load(ids_[0]);
    const auto out = servo_velocity<3>(this->servo, load.normal_force / a, a, load.kn_sum, ctx.dt, &state_[0]);
    w.cylinder_of(ids_[0]).radial_velocity = out.velocity;
    clamped = out.clamped;
  }
  this->clamped_steps += clamped ? 1 : 0;
}

template <int Dim>
std::vector<PiecePressure> RigidLateral<Dim>::pieces(const Walls<Dim>& w, const ContactSystem<Dim>& c,
                                                     const ParticleStore<Dim>&) const {
  const double z0 = w.plane_of(this->platens.bottom).point[Dim - 1];
  const double h = height(w);
  const int sides = Dim == 2 ? 2 : 1;
  std::vector<double> force(static_cast<std::size_t>(bins_ * sides), 0.0);
  std::vector<int> count(force.size(), 0);
  c.for_each_wall_contact([&](std::size_t, PieceId piece, const V& point, double fn) {
    int side = -1;
    for (std::size_t k = 0; k < ids_.size(); ++k)
      if (ids_[k] == piece) side = static_cast<int>(k);
    if (side < 0) return;
    const int bin = std::clamp(static_cast<int>((point[Dim - 1] - z0) / h * bins_), 0, bins_ - 1);
    force[static_cast<std::size_t>(side * bins_ + bin)] += fn;
    ++count[static_cast<std::size_t>(side * bins_ + bin)];
  });
  const double bin_area = Dim == 2 ? h / bins_ * this->servo.thickness : area(w) / bins_;
  std::vector<PiecePressure> out;
  for (int s = 0; s < sides; ++s)
    for (int b = 0; b < bins_; ++b) {
      const auto k = static_cast<std::size_t>(s * bins_ + b);
      out.push_back(PiecePressure{.piece = static_cast<std::uint32_t>(k),
                                  .z_center = z0 + (b + 0.5) * h / bins_,
                                  .pressure = force[k] / bin_area,
                                  .in_contact = count[k] > 0,
                                  .side = Dim == 2 ? (s == 0 ? -1 : 1) : 0});
    }
  return out;
}

template <int Dim>
double RigidLateral<Dim>::enclosed_volume(const Walls<Dim>& w) const {
  const double h = height(w);
  if constexpr (Dim == 2) return (position(w, 1) - position(w, -1)) * h * this->servo.thickness;
  else {
    const double r = position(w);
    return kPi * r * r * h;
  }
}

template <int Dim>
bool RigidLateral<Dim>::contains(const Walls<Dim>& w, const V& x) const {
  if constexpr (Dim == 2) return x[0] > position(w, -1) && x[0] < position(w, 1);
  else return x[0] * x[0] + x[1] * x[1] < position(w) * position(w);
}

template <int Dim>
std::vector<std::pair<double, double>> RigidLateral<Dim>::profile(const Walls<Dim>& w) const {
  const double z0 = w.plane_of(this->platens.bottom).point[Dim - 1];
  const double h = height(w);
  std::vector<std::pair<double, double>> out;
  for (int b = 0; b <= bins_; ++b) out.push_back({z0 + b * h / bins_, position(w, 1)});
  return out;
}

template class RigidLateral<2>;
template class RigidLateral<3>;

}  // namespace flexdem
