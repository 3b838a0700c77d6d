#include "contact/contact_law.hpp"

#include <array>
#include <cmath>

namespace flexdem {

namespace {

constexpr std::array<LawInfo, 2> kLaws{{
    {LawKind::Linear, "linear", "linear normal spring, incremental shear spring, Coulomb slip"},
    {LawKind::RollingResistanceLinear, "rrlinear",
     "linear + rolling spring kr = ks*Rbar^2 limited to mu_r*Rbar*Fn (PFC rolling resistance linear)"},
}};

/// Rotates a stored tangential vector into the current contact plane, keeping its magnitude
/// (the contact plane turns with the bodies; the spring does not stretch by it).
template <int D>
Vec<D> rotate_into_plane(const Vec<D>& stored, const Vec<D>& n) {
  const double before = norm2(stored);
  if (before == 0.0) return stored;
  Vec<D> t = tangential(stored, n);
  const double after = norm2(t);
  return after > 0.0 ? t * std::sqrt(before / after) : Vec<D>{};
}

template <int D>
Vec<D> clamp_magnitude(const Vec<D>& v, double limit, bool& clamped) {
  const double m2 = norm2(v);
  if (m2 > limit * limit) {
    clamped = true;
    return m2 > 0.0 ? v * (limit / std::sqrt(m2)) : v;
  }
  return v;
}

}  // namespace

std::span<const LawInfo> law_registry() { return kLaws; }

const LawInfo* find_law(std::string_view name) {
  for (const auto& l : kLaws)
    if (l.name == name) return &l;
  return nullptr;
}

std::string_view law_name(LawKind kind) {
  for (const auto& l : kLaws)
    if (l.kind == kind) return l.name;
  return "?";
}

template <int Dim>
ContactForce<Dim> evaluate_contact(const ContactParams& p, const ContactKinematics<Dim>& k,
                                   ContactHistory<Dim>& h, double dt) {
  ContactForce<Dim> out;
  const Vec<Dim>& n = k.normal;

  // Normal: linear spring, optional dashpot, no tension.
  const double fn_spring = p.kn * k.overlap;
  double fn = fn_spring;
  if (p.normal_damping > 0.0) {
    const double vn = dot(k.rel_velocity, n);  // < 0 while approaching
    fn -= 2.0 * p.normal_damping * std::sqrt(p.kn * k.mass_eff) * vn;
  }
  fn = fn > 0.0 ? fn : 0.0;
  out.normal_force = fn;

  // Shear: incremental spring in the current contact plane, Coulomb limit mu * Fn.
  const Vec<Dim> vt = tangential(k.rel_velocity, n);
  Vec<Dim> fs = rotate_into_plane(h.shear_force, n) + (p.ks * dt) * vt;
  fs = clamp_magnitude(fs, p.friction * fn_spring, out.sliding);
  h.shear_force = fs;
  out.force = fs - fn * n;

  // Rolling: kr = ks Rbar^2 on the relative bending rotation, limit mu_r Rbar Fn.
  if (p.law == LawKind::RollingResistanceLinear && p.rolling_friction > 0.0) {
    const double kr = p.ks * k.rbar * k.rbar;
    Rot<Dim> mr = h.rolling_moment;
    if constexpr (Dim == 3) mr = rotate_into_plane(mr, n);
    mr += (kr * dt) * bending(k.rel_omega, n);
    bool rolling_slip = false;
    mr = clamp_magnitude(mr, p.rolling_friction * k.rbar * fn_spring, rolling_slip);
    h.rolling_moment = mr;
    out.rolling_moment = mr;
  }
  return out;
}

template ContactForce<2> evaluate_contact<2>(const ContactParams&, const ContactKinematics<2>&,
                                             ContactHistory<2>&, double);
template ContactForce<3> evaluate_contact<3>(const ContactParams&, const ContactKinematics<3>&,
                                             ContactHistory<3>&, double);

}  // namespace flexdem
