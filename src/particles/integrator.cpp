#include "particles/integrator.hpp"

#include <algorithm>
#include <cmath>

#include "core/parallel.hpp"
#include "core/simd.hpp"

namespace flexdem {

namespace {
/// |x| with the sign bit cleared (as std::abs), per lane.
template <class T>
[[gnu::always_inline]] inline T magnitude(const T& x) {
  if constexpr (simd::lanes<T> == 1) {
    return std::abs(x);
  } else {
    typedef long long bits __attribute__((vector_size(sizeof(T))));
    return reinterpret_cast<T>(reinterpret_cast<bits>(x) & (bits{} + 0x7fffffffffffffffLL));
  }
}
/// Local damping of one component: -alpha |F| sign(v) (PFC; zero while v = 0). Branch-free.
template <class T>
[[gnu::always_inline]] inline T damped(const T& f, const T& v, double alpha) {
  const T zero = simd::splat<T>(0.0), one = simd::splat<T>(1.0);
  const T s = simd::select(v > zero, one, zero) - simd::select(v < zero, one, zero);
  return f - alpha * magnitude(f) * s;
}

/// Particles [i, i + lanes<T>), none fixed: every lane the IEEE operations of the one-lane case.
/// One component at a time, lanes = particles (gathers and scatters: the fallback and the tail).
template <class T, int Dim>
[[gnu::always_inline]] inline void advance_lanes(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s,
                                                 double dt, std::size_t i) {
  constexpr int RD = kRotDim<Dim>;
  constexpr int L = simd::lanes<T>;
  const double alpha = s.local_damping;
  auto gather = [&](auto value) { return simd::make<T>([&](int l) { return value(i + static_cast<std::size_t>(l)); }); };
  auto scatter = [&](const T& x, auto dest) {
    for (int l = 0; l < L; ++l) dest(i + static_cast<std::size_t>(l)) = simd::lane(x, l);
  };
  const T m = gather([&](std::size_t k) { return p.mass[k]; });
  const T inv_m = simd::splat<T>(1.0) / m;
  const T inv_i = simd::splat<T>(1.0) / gather([&](std::size_t k) { return p.inertia[k]; });
  for (int d = 0; d < Dim; ++d) {
    const T f = gather([&](std::size_t k) { return p.force[k][d]; }) + m * s.gravity[d];
    T v = gather([&](std::size_t k) { return p.velocity[k][d]; });
    v += damped(f, v, alpha) * inv_m * dt;
    const T x = gather([&](std::size_t k) { return p.position[k][d]; }) + v * dt;
    scatter(v, [&](std::size_t k) -> double& { return p.velocity[k][d]; });
    scatter(x, [&](std::size_t k) -> double& { return p.position[k][d]; });
  }
  for (int d = 0; d < RD; ++d) {
    T w = gather([&](std::size_t k) { return p.omega[k][d]; });
    w += damped(gather([&](std::size_t k) { return p.moment[k][d]; }), w, alpha) * inv_i * dt;
    const T a = gather([&](std::size_t k) { return p.rotation[k][d]; }) + w * dt;
    scatter(w, [&](std::size_t k) -> double& { return p.omega[k][d]; });
    scatter(a, [&](std::size_t k) -> double& { return p.rotation[k][d]; });
  }
}

/// One C-component quantity (C = Dim: velocity and position; kRotDim: spin and rotation) of the
/// L = lanes<T> particles at `rate`, `value` and `load_of`, the same IEEE operations as advance_lanes, on contiguous
/// memory: the C * L doubles of the block as C vectors, lane l of vector c being component
/// (c L + l) % C of particle (c L + l) / C. No gathers: the loop streams.
template <class T, int C>
[[gnu::always_inline]] inline void advance_block(double* rate, double* value, const double* load_of, const T& inv,
                                                 const T& mass, const double* gravity, double alpha, double dt) {
  constexpr int L = simd::lanes<T>;
  double inv_of[L], mass_of[L];
  simd::store(inv_of, inv);
  simd::store(mass_of, mass);
  for (int c = 0; c < C; ++c) {
    const T im = simd::make<T>([&](int l) { return inv_of[(c * L + l) / C]; });
    T f = simd::load<T>(load_of + c * L);
    if (gravity) {
      const T m = simd::make<T>([&](int l) { return mass_of[(c * L + l) / C]; });
      f = f + m * simd::make<T>([&](int l) { return gravity[(c * L + l) % C]; });
    }
    T v = simd::load<T>(rate + c * L);
    v += damped(f, v, alpha) * im * dt;
    simd::store(rate + c * L, v);
    simd::store(value + c * L, simd::load<T>(value + c * L) + v * dt);
  }
}

/// The components of vectors [i, ...) as one array of doubles.
template <int C, class A>
double* flat(std::vector<Vec<C>, A>& v, std::size_t i) {
  return reinterpret_cast<double*>(v.data()) + i * C;
}

template <int Dim>
void advance_range(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s, double dt, SlotRange r) {
  constexpr int L = simd::kWidth, RD = kRotDim<Dim>;
  static_assert(sizeof(Vec<Dim>) == Dim * sizeof(double) && sizeof(Rot<Dim>) == RD * sizeof(double),
                "advance_block reads the vectors as contiguous doubles");
  const double alpha = s.local_damping;
  const int* fixed = p.fixed.data();
  std::size_t i = r.first;
  // kWidth particles at a time; a block with a fixed particle one by one (fixed ones skipped).
  for (; i + L <= r.last; i += L) {
    int any_fixed = 0;
    for (int l = 0; l < L; ++l) any_fixed |= fixed[i + static_cast<std::size_t>(l)];
    if (!any_fixed) {
      using T = simd::wide;
      const T m = simd::load<T>(p.mass.data() + i);
      const T inv_m = simd::splat<T>(1.0) / m;
      const T inv_i = simd::splat<T>(1.0) / simd::load<T>(p.inertia.data() + i);
      advance_block<T, Dim>(flat(p.velocity, i), flat(p.position, i), flat(p.force, i), inv_m, m,
                            s.gravity.c.data(), alpha, dt);
      advance_block<T, RD>(flat(p.omega, i), flat(p.rotation, i), flat(p.moment, i), inv_i, m, nullptr, alpha, dt);
      continue;
    }
    for (int l = 0; l < L; ++l)
      if (!fixed[i + static_cast<std::size_t>(l)]) advance_lanes<double>(p, s, dt, i + static_cast<std::size_t>(l));
  }
  for (; i < r.last; ++i)
    if (!fixed[i]) advance_lanes<double>(p, s, dt, i);
}
}  // namespace

template <int Dim>
void advance_slots(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s, double dt, SlotRange slots) {
  const std::size_t last = std::min(slots.last, p.n_local);
  if (slots.first < last) advance_range(p, s, dt, SlotRange{slots.first, last});
}

template <int Dim>
void advance_particles(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s, double dt, int threads) {
  const std::size_t n = p.n_local;
  const int nt = n >= kParallelMin ? resolve_threads(threads) : 1;
  if (nt <= 1) {
    advance_range(p, s, dt, SlotRange{0, n});
    return;
  }
  // Each particle on its own: the result does not depend on the thread count, nor on which
  // thread moved which particle. So the blocks are shared out (ChunkShares): a thread done with
  // its own block early moves chunks from the back of another's (the vCPUs of the project's
  // machine run at unequal speeds at times: in a 2D run one moved its half in 0.13 s, the other
  // in 0.08 s).
  static thread_local ChunkShares mine;  // the calling thread's: simulations on other threads have theirs
  ChunkShares& shares = mine;            // (the team's threads use this one, not their own)
  shares.reset(n, nt, kAdvanceChunk);
  FLEXDEM_OMP(parallel num_threads(nt))
  shares.share(thread_index(), team_size(), [&](SlotRange items) { advance_range(p, s, dt, items); });
}

template void advance_slots<2>(ParticleStore<2>&, const IntegratorSettings<2>&, double, SlotRange);
template void advance_slots<3>(ParticleStore<3>&, const IntegratorSettings<3>&, double, SlotRange);
template void advance_particles<2>(ParticleStore<2>&, const IntegratorSettings<2>&, double, int);
template void advance_particles<3>(ParticleStore<3>&, const IntegratorSettings<3>&, double, int);

}  // namespace flexdem
