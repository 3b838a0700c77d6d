#include "particles/integrator.hpp"

#include <cmath>

#include "core/parallel.hpp"
#include "core/simd.hpp"

namespace flexdem {

namespace {
/// Local damping of one component: -alpha |F| sign(v) (PFC; zero while v = 0). Branch-free.
inline double damped(double f, double v, double alpha) {
  const double s = static_cast<double>(v > 0.0) - static_cast<double>(v < 0.0);
  return f - alpha * std::abs(f) * s;
}

template <int Dim>
void advance_range(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s, double dt, SlotRange r) {
  constexpr int RD = kRotDim<Dim>;
  const double alpha = s.local_damping;
  const Vec<Dim> g = s.gravity;
  const int* fixed = p.fixed.data();
  const double* mass = p.mass.data();
  const double* inertia = p.inertia.data();
  const Vec<Dim>* force = p.force.data();
  const Rot<Dim>* moment = p.moment.data();
  Vec<Dim>* vel = p.velocity.data();
  Vec<Dim>* pos = p.position.data();
  Rot<Dim>* omega = p.omega.data();
  Rot<Dim>* rot = p.rotation.data();
  for (std::size_t i = r.first; i < r.last; ++i) {
    if (fixed[i]) continue;
#if FLEXDEM_SIMD
    // Both reciprocals in one (two-lane) division.
    typedef double two __attribute__((vector_size(16)));
    const two inv = two{1.0, 1.0} / two{mass[i], inertia[i]};
    const double inv_m = inv[0], inv_i = inv[1];
#else
    const double inv_m = 1.0 / mass[i];
    const double inv_i = 1.0 / inertia[i];
#endif
    for (int d = 0; d < Dim; ++d) {
      const double f = force[i][d] + mass[i] * g[d];
      vel[i][d] += damped(f, vel[i][d], alpha) * inv_m * dt;
      pos[i][d] += vel[i][d] * dt;
    }
    for (int d = 0; d < RD; ++d) {
      omega[i][d] += damped(moment[i][d], omega[i][d], alpha) * inv_i * dt;
      rot[i][d] += omega[i][d] * dt;
    }
  }
}
}  // namespace

template <int Dim>
void advance_particles(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s, double dt, int threads) {
  const std::size_t n = p.n_local;
  const int nt = n >= kParallelMin ? resolve_threads(threads) : 1;
  if (nt <= 1) {
    advance_range(p, s, dt, SlotRange{0, n});
    return;
  }
  // Each particle on its own: the result does not depend on the thread count.
  FLEXDEM_OMP(parallel num_threads(nt))
  advance_range(p, s, dt, block(thread_index(), n, team_size()));
}

template void advance_particles<2>(ParticleStore<2>&, const IntegratorSettings<2>&, double, int);
template void advance_particles<3>(ParticleStore<3>&, const IntegratorSettings<3>&, double, int);

}  // namespace flexdem
