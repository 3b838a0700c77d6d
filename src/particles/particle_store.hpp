#pragma once
// Structure-of-arrays store of the particles of one (sub)domain.
//
// Slots [0, n_local) hold the particles this domain integrates; slots
// [n_local, size) are reserved for ghosts (periodic images or, later, copies
// owned by a neighbouring MPI rank). The neighbour search runs over all slots;
// the integrator over the local ones only. Particles are addressed by slot in
// the hot loops and by ParticleId everywhere that must survive reordering.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/aligned.hpp"
#include "core/types.hpp"
#include "core/vec.hpp"

namespace flexdem {

template <int Dim>
struct ParticleStore {
  using V = Vec<Dim>;
  using R = Rot<Dim>;

  AlignedVector<ParticleId> id;
  AlignedVector<MaterialId> material;
  AlignedVector<double> radius;       // [m]
  AlignedVector<double> mass;         // [kg] (2D: disk of unit thickness)
  AlignedVector<double> inertia;      // [kg m^2] about the centre
  AlignedVector<V> position;          // [m]
  AlignedVector<V> velocity;          // [m/s], at t - dt/2 between steps
  AlignedVector<R> omega;             // [rad/s]
  AlignedVector<R> rotation;          // [rad], integrated omega (Figs. 20/24)
  AlignedVector<V> reference;         // [m], position at the last displacement reset
  AlignedVector<V> force;             // [N]
  AlignedVector<R> moment;            // [N m]
  AlignedVector<int> fixed;           // 1: not integrated (e.g. held during a test)

  std::size_t n_local = 0;

  std::size_t size() const { return id.size(); }

  /// Appends a local particle at rest; mass and inertia from density.
  std::size_t add(ParticleId pid, const V& x, double r, double density, MaterialId mat = 0) {
    const std::size_t slot = size();
    id.push_back(pid);
    material.push_back(mat);
    radius.push_back(r);
    const double m = particle_mass(r, density);
    mass.push_back(m);
    inertia.push_back(particle_inertia(m, r));
    position.push_back(x);
    velocity.push_back(V{});
    omega.push_back(R{});
    rotation.push_back(R{});
    reference.push_back(x);
    force.push_back(V{});
    moment.push_back(R{});
    fixed.push_back(0);
    n_local = size();
    return slot;
  }

  /// Disk of unit thickness (1 m) in 2D, solid sphere in 3D.
  static double particle_mass(double r, double density) {
    if constexpr (Dim == 2) return density * kPi * r * r;
    else return density * 4.0 / 3.0 * kPi * r * r * r;
  }
  static double particle_inertia(double m, double r) {
    if constexpr (Dim == 2) return 0.5 * m * r * r;
    else return 0.4 * m * r * r;
  }
  /// Volume (2D: area times the unit thickness) of one particle.
  static double particle_volume(double r) { return particle_mass(r, 1.0); }

  void clear_forces() {
    for (std::size_t i = 0; i < size(); ++i) {
      force[i] = V{};
      moment[i] = R{};
    }
  }

  double max_radius() const {
    double r = 0.0;
    for (double ri : radius) r = ri > r ? ri : r;
    return r;
  }
  double min_radius() const {
    double r = radius.empty() ? 0.0 : radius[0];
    for (double ri : radius) r = ri < r ? ri : r;
    return r;
  }

  /// Calls f on every per-particle array.
  template <class F>
  void for_each_array(F&& f) {
    std::apply([&](auto... m) { (f(this->*m), ...); }, arrays());
  }

  /// Exchanges two slots (spatial sorting); identities travel with the particles.
  void swap_slots(std::size_t a, std::size_t b) {
    for_each_array([&](auto& v) { std::swap(v[a], v[b]); });
  }
  /// Copies slot `from` into slot `to` (sorting, removal).
  void copy_slot(std::size_t to, std::size_t from) {
    for_each_array([&](auto& v) { v[to] = v[from]; });
  }
  /// Reorders all slots: slot k receives what slot order[k] held (order: a permutation of
  /// [0, size())). Spatial sorting; identities travel with the particles. Each array is
  /// copied to `scratch` first (one array at a time, so it grows to the largest array only):
  /// a store sorted again and again with the same scratch allocates nothing after the first.
  void permute(std::span<const std::uint32_t> order, std::vector<double>& scratch) {
    for_each_array([&](auto& v) {
      using T = typename std::decay_t<decltype(v)>::value_type;
      static_assert(std::is_trivially_copyable_v<T> && alignof(T) <= alignof(double));
      const std::size_t bytes = v.size() * sizeof(T);
      if (scratch.size() * sizeof(double) < bytes) scratch.resize((bytes + sizeof(double) - 1) / sizeof(double));
      if (bytes > 0) std::memcpy(scratch.data(), v.data(), bytes);
      const T* old = reinterpret_cast<const T*>(scratch.data());
      for (std::size_t k = 0; k < order.size(); ++k) v[k] = old[order[k]];
    });
  }

 private:
  /// The per-particle arrays (the one place that lists them all).
  static constexpr auto arrays() {
    return std::make_tuple(&ParticleStore::id, &ParticleStore::material, &ParticleStore::radius, &ParticleStore::mass,
                           &ParticleStore::inertia, &ParticleStore::position, &ParticleStore::velocity,
                           &ParticleStore::omega, &ParticleStore::rotation, &ParticleStore::reference,
                           &ParticleStore::force, &ParticleStore::moment, &ParticleStore::fixed);
  }
};

extern template struct ParticleStore<2>;
extern template struct ParticleStore<3>;

}  // namespace flexdem
