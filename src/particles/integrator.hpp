#pragma once
// Central difference (leapfrog / velocity Verlet) with PFC local damping.
#include "core/parallel.hpp"
#include "particles/particle_store.hpp"

namespace flexdem {

template <int Dim>
struct IntegratorSettings {
  double local_damping = 0.7;  // [-] alpha: F_d = -alpha |F| sign(v), per component
  Vec<Dim> gravity{};          // [m/s^2]
};

/// v(t+dt/2) = v(t-dt/2) + (F + F_d)/m dt, x(t+dt) = x(t) + v(t+dt/2) dt; the same
/// for spins with the moment and the inertia. Local slots only; fixed ones skip.
/// `threads`: 0 the OpenMP default; the result does not depend on it (particles are independent).
template <int Dim>
void advance_particles(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s, double dt, int threads = 0);

/// Particles per chunk when a team shares out their motion (ChunkShares).
inline constexpr std::size_t kAdvanceChunk = 512;

/// The same for the local slots among `slots`, on the calling thread: what the force pass's
/// threads call for their own blocks once the forces there are final.
template <int Dim>
void advance_slots(ParticleStore<Dim>& p, const IntegratorSettings<Dim>& s, double dt, SlotRange slots);

extern template void advance_slots<2>(ParticleStore<2>&, const IntegratorSettings<2>&, double, SlotRange);
extern template void advance_slots<3>(ParticleStore<3>&, const IntegratorSettings<3>&, double, SlotRange);
extern template void advance_particles<2>(ParticleStore<2>&, const IntegratorSettings<2>&, double, int);
extern template void advance_particles<3>(ParticleStore<3>&, const IntegratorSettings<3>&, double, int);

}  // namespace flexdem
