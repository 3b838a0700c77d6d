#include "particles/integrator.hpp"

#include <cmath>

namespace flexdem {

namespace {
/// Local damping of one component: -alpha |F| sign(v) (PFC; zero while v = 0).
inline double damped(double f, double v, double alpha) {
  const double s = v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0);
  return f - alpha * std::abs(f) * s;
}
}  // namespace

template <int Dim>
void advance_particles(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s, double dt) {
  const double alpha = s.local_damping;
  for (std::size_t i = 0; i < p.n_local; ++i) {
    if (p.fixed[i]) continue;
    const double inv_m = 1.0 / p.mass[i];
    const double inv_i = 1.0 / p.inertia[i];
    for (int d = 0; d < Dim; ++d) {
      const double f = p.force[i][d] + p.mass[i] * s.gravity[d];
      p.velocity[i][d] += damped(f, p.velocity[i][d], alpha) * inv_m * dt;
      p.position[i][d] += p.velocity[i][d] * dt;
    }
    for (int d = 0; d < kRotDim<Dim>; ++d) {
      p.omega[i][d] += damped(p.moment[i][d], p.omega[i][d], alpha) * inv_i * dt;
      p.rotation[i][d] += p.omega[i][d] * dt;
    }
  }
}

template void advance_particles<2>(ParticleStore<2>&, const IntegratorSettings<2>&, double);
template void advance_particles<3>(ParticleStore<3>&, const IntegratorSettings<3>&, double);

}  // namespace flexdem
