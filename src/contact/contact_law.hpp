#pragma once
// Contact laws: explicit kinematics in, force out, history updated in place.
//
// The law is chosen at run time, per material pair, from one registry table
// (LAMMPS granular style); it is never a template parameter of the engine.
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

/// Evaluates the law for one touching contact and updates its history.
template <int Dim>
ContactForce<Dim> evaluate_contact(const ContactParams& p, const ContactKinematics<Dim>& k,
                                   ContactHistory<Dim>& h, double dt);

extern template ContactForce<2> evaluate_contact<2>(const ContactParams&, const ContactKinematics<2>&,
                                                    ContactHistory<2>&, double);
extern template ContactForce<3> evaluate_contact<3>(const ContactParams&, const ContactKinematics<3>&,
                                                    ContactHistory<3>&, double);

}  // namespace flexdem
