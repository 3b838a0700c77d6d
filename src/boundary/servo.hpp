#pragma once
// The servo of Liu & Yang (2020) section 3.1 (SPEC section 2).
//
//   v = G (sigma_cur - sigma_tar),  G = alpha_r A / (sum kn dt)
//
// v > 0 moves the piece outward (along its outward normal): pressure too high.
// A piece without contact gets the virtual stiffness (A / d50^(Dim-1)) kn_wall
// (Eqs. 7-8, 18-19), so it moves inward at
//   v0 = -alpha_r d50^(Dim-1) t sigma_tar / (kn_wall dt)     (t: 2D thickness, 1 m).
// The clamp |v| <= |v0| (not in the paper, on by default) stops a single weak
// contact from producing an overlap spike (Eq. 6 would give l/d50 times v0).
#include <cmath>

namespace flexdem {

struct ServoSettings {
  double target_pa = 0.0;    // [Pa] sigma_tar
  double relaxation = 0.5;   // [-] alpha_r in (0, 1)
  double d50 = 0.0;          // [m] mean particle diameter
  double kn_wall = 0.0;      // [N/m] particle-wall normal stiffness
  double thickness = 1.0;    // [m] 2D out-of-plane thickness
  bool clamp = true;
  // Integral action (not in the paper, 0 = off): v = G (e + integral * sum of past e).
  // A proportional servo lags a boundary that must keep moving (dilation during shear)
  // by e = v / G; the sum removes that steady error. Frozen while clamped (anti-windup),
  // reset while the piece has no contact.
  double integral = 0.0;     // [-] per step
};

/// Per-piece memory of the integral action.
struct ServoState {
  double error_sum = 0.0;  // [Pa] sum over steps of sigma_cur - sigma_tar
};

struct ServoOutput {
  double velocity = 0.0;  // [m/s] along the outward normal
  bool clamped = false;
  bool virtual_stiffness = false;  // no contact: Eq. 8 / 19
};

/// The inward speed of a piece without contact, v0 (also the clamp).
template <int Dim>
double no_contact_speed(const ServoSettings& s, double dt) {
  const double d = Dim == 2 ? s.d50 * s.thickness : s.d50 * s.d50;
  return s.relaxation * d * s.target_pa / (s.kn_wall * dt);
}

/// The servo velocity of a piece, v0 = no_contact_speed<Dim>(s, dt) given (a loop over many
/// pieces finds it once).
inline ServoOutput servo_velocity_at(const ServoSettings& s, double v0, double sigma_cur_pa, double area,
                                     double kn_sum, double dt, ServoState* state = nullptr) {
  ServoOutput out;
  if (kn_sum <= 0.0) {
    out.velocity = -v0;
    out.virtual_stiffness = true;
    if (state) state->error_sum = 0.0;
    return out;
  }
  const double error = sigma_cur_pa - s.target_pa;
  const double gain = s.relaxation * area / (kn_sum * dt);
  const bool integrate = state && s.integral > 0.0;
  if (integrate) state->error_sum += error;
  out.velocity = gain * (error + (integrate ? s.integral * state->error_sum : 0.0));
  if (s.clamp && std::abs(out.velocity) > v0) {
    out.velocity = std::copysign(v0, out.velocity);
    out.clamped = true;
    if (integrate) state->error_sum -= error;  // anti-windup
  }
  return out;
}

template <int Dim>
ServoOutput servo_velocity(const ServoSettings& s, double sigma_cur_pa, double area, double kn_sum, double dt,
                           ServoState* state = nullptr) {
  return servo_velocity_at(s, no_contact_speed<Dim>(s, dt), sigma_cur_pa, area, kn_sum, dt, state);
}

}  // namespace flexdem
