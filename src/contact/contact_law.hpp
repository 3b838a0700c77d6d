#pragma once
// Contact laws: explicit kinematics in, force out, history updated in place.
//
// The law is chosen at run time, per material pair, from one registry table
// (LAMMPS granular style); it is never a template parameter of the engine.
#include <cmath>
#include <span>
#include <string_view>

#include "core/vec.hpp"

namespace flexdem {

enum class LawKind : unsigned char {
  Linear,                  // normal spring + incremental shear + Coulomb slip
  RollingResistanceLinear  // Linear + rolling spring kr = ks Rbar^2, limit mu_r Rbar Fn (PFC)
};

/// Parameters of one interaction (particle-particle or particle-wall).
struct ContactParams {
  LawKind law = LawKind::RollingResistanceLinear;
  double kn = 1.2e8;             // [N/m] normal stiffness
  double ks = 1.0e8;             // [N/m] shear stiffness
  double friction = 0.2;         // [-] Coulomb coefficient mu
  double rolling_friction = 0.0; // [-] rolling resistance coefficient mu_r
  double normal_damping = 0.0;   // [-] viscous normal damping, fraction of critical
};

/// Relative motion at one contact, seen from body i (j is the other particle or the wall).
template <int Dim>
struct ContactKinematics {
  Vec<Dim> normal{};        // unit vector from the centre of i towards the contact
  double overlap = 0.0;   // [m], > 0 when touching
  Vec<Dim> rel_velocity{};  // [m/s] velocity of j's contact point minus i's
  Rot<Dim> rel_omega{};     // [rad/s] omega_j - omega_i (wall: -omega_i)
  double rbar = 0.0;      // [m] R1 R2/(R1+R2); particle-wall: R
  double mass_eff = 0.0;  // [kg] m1 m2/(m1+m2); particle-wall: m
};

/// What persists between steps for one contact: both stored as acting on i.
template <int Dim>
struct ContactHistory {
  Vec<Dim> shear_force{};     // [N]
  Rot<Dim> rolling_moment{};  // [N m]
};

/// The history of a pair seen from its other particle (j: both act on it reversed).
template <int Dim>
ContactHistory<Dim> reversed(const ContactHistory<Dim>& h) {
  return {-h.shear_force, -h.rolling_moment};
}

template <int Dim>
struct ContactForce {
  Vec<Dim> force{};           // [N] total force on i (normal + shear)
  Rot<Dim> rolling_moment{};  // [N m] rolling resistance moment on i (j gets the opposite)
  double normal_force = 0;  // [N] magnitude of the normal force, >= 0
  bool sliding = false;     // Coulomb limit reached this step
};

/// One entry of the law registry.
struct LawInfo {
  LawKind kind;
  std::string_view name;         // config spelling
  std::string_view description;
};
std::span<const LawInfo> law_registry();
/// Looks a law up by its config name; nullptr when unknown.
const LawInfo* find_law(std::string_view name);
std::string_view law_name(LawKind kind);

namespace law_detail {

/// Rotates a stored tangential vector into the current contact plane, keeping its magnitude
/// (the contact plane turns with the bodies; the spring does not stretch by it).
template <int D>
[[gnu::always_inline]] inline Vec<D> rotate_into_plane(const Vec<D>& stored, const Vec<D>& n) {
  const double before = norm2(stored);
  if (before == 0.0) return stored;
  Vec<D> t = tangential(stored, n);
  const double after = norm2(t);
  return after > 0.0 ? t * std::sqrt(before / after) : Vec<D>{};
}

template <int D>
[[gnu::always_inline]] inline Vec<D> clamp_magnitude(const Vec<D>& v, double limit, bool& clamped) {
  const double m2 = norm2(v);
  if (m2 > limit * limit) {
    clamped = true;
    return m2 > 0.0 ? v * (limit / std::sqrt(m2)) : v;
  }
  return v;
}

}  // namespace law_detail

/// The law with its options fixed at compile time, so that the force passes can hoist them
/// out of their loops: Rolling = rrlinear with mu_r > 0, Damping = normal_damping > 0.
/// Inline: the passes call it per contact. k.rbar is read only when Rolling, k.mass_eff only
/// when Damping.
template <int Dim, bool Rolling, bool Damping>
[[gnu::always_inline]] inline ContactForce<Dim> evaluate_contact_as(const ContactParams& p,
                                                                    const ContactKinematics<Dim>& k,
                                                                    ContactHistory<Dim>& h, double dt) {
  ContactForce<Dim> out;
  const Vec<Dim>& n = k.normal;

  // Normal: linear spring, optional dashpot, no tension.
  const double fn_spring = p.kn * k.overlap;
  double fn = fn_spring;
  if constexpr (Damping) {
    const double vn = dot(k.rel_velocity, n);  // < 0 while approaching
    fn -= 2.0 * p.normal_damping * std::sqrt(p.kn * k.mass_eff) * vn;
  }
  fn = fn > 0.0 ? fn : 0.0;
  out.normal_force = fn;

  // Shear: incremental spring in the current contact plane, Coulomb limit mu * Fn.
  const Vec<Dim> vt = tangential(k.rel_velocity, n);
  Vec<Dim> fs = law_detail::rotate_into_plane(h.shear_force, n) + (p.ks * dt) * vt;
  fs = law_detail::clamp_magnitude(fs, p.friction * fn_spring, out.sliding);
  h.shear_force = fs;
  out.force = fs - fn * n;

  // Rolling: kr = ks Rbar^2 on the relative bending rotation, limit mu_r Rbar Fn.
  if constexpr (Rolling) {
    const double kr = p.ks * k.rbar * k.rbar;
    Rot<Dim> mr = h.rolling_moment;
    if constexpr (Dim == 3) mr = law_detail::rotate_into_plane(mr, n);
    mr += (kr * dt) * bending(k.rel_omega, n);
    bool rolling_slip = false;
    mr = law_detail::clamp_magnitude(mr, p.rolling_friction * k.rbar * fn_spring, rolling_slip);
    h.rolling_moment = mr;
    out.rolling_moment = mr;
  }
  return out;
}

/// Whether the rolling part of the law is active for these parameters.
inline bool has_rolling(const ContactParams& p) {
  return p.law == LawKind::RollingResistanceLinear && p.rolling_friction > 0.0;
}

/// Evaluates the law for one touching contact and updates its history. Always inlined: the
/// wall pass calls it per contact, and called its result came back through memory (in-process
/// A/B, 3D presets: wall rows -9%).
template <int Dim>
[[gnu::always_inline]] inline ContactForce<Dim> evaluate_contact(const ContactParams& p, const ContactKinematics<Dim>& k,
                                          ContactHistory<Dim>& h, double dt) {
  const bool rolling = has_rolling(p), damping = p.normal_damping > 0.0;
  if (rolling) {
    return damping ? evaluate_contact_as<Dim, true, true>(p, k, h, dt) : evaluate_contact_as<Dim, true, false>(p, k, h, dt);
  }
  return damping ? evaluate_contact_as<Dim, false, true>(p, k, h, dt) : evaluate_contact_as<Dim, false, false>(p, k, h, dt);
}

}  // namespace flexdem
