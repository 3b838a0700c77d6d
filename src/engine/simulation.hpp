#pragma once
// The simulation: particles, walls, contacts, controllers and the step.
#include <cstdint>
#include <memory>
#include <vector>

#include "boundary/controller.hpp"
#include "contact/contact_system.hpp"
#include "contact/walls.hpp"
#include "core/profile.hpp"
#include "particles/integrator.hpp"
#include "particles/particle_store.hpp"

namespace flexdem {

template <int Dim>
struct SimulationSettings {
  ContactSettings contact;          // laws and the Verlet skin (0: half the smallest radius)
  IntegratorSettings<Dim> motion;   // local damping, gravity
  double dt = 0.0;                  // [s] 0: automatic, safety * stable
  double dt_safety = 0.3;           // (0, 1]
  int threads = 0;                  // OpenMP threads of the step (0: the OpenMP default). Results
                                    // depend on the count only: reruns with it are bit-identical
  PeriodicBox<Dim> periodic;        // periodic dimensions of the domain (none by default)
};

/// Time-step limits of a particle set under the given contact laws [s].
struct StableStep {
  double translational = 0.0;  // min sqrt(m / kn)
  double rotational = 0.0;     // min sqrt(I / k_rot), k_rot = ks R^2 (+ kr at most ks R^2)
  double value() const { return translational < rotational ? translational : rotational; }
};
template <int Dim>
StableStep stable_step(const ParticleStore<Dim>& p, const ContactSettings& c);

template <int Dim>
class Simulation {
 public:
  explicit Simulation(SimulationSettings<Dim> s);

  ParticleStore<Dim>& particles() { return particles_; }
  const ParticleStore<Dim>& particles() const { return particles_; }
  Walls<Dim>& walls() { return walls_; }
  const Walls<Dim>& walls() const { return walls_; }
  ContactSystem<Dim>& contacts() { return contacts_; }
  const ContactSystem<Dim>& contacts() const { return contacts_; }
  const SimulationSettings<Dim>& settings() const { return settings_; }
  IntegratorSettings<Dim>& motion() { return settings_.motion; }
  /// Threads of the step from now on (0: the OpenMP default), as SimulationSettings::threads.
  void set_threads(int threads) {
    settings_.threads = threads;
    contacts_.set_threads(threads);
  }

  /// Controllers run in the order added, every step after the force pass and the particles'
  /// motion (they see the walls only).
  WallController<Dim>& add_controller(std::unique_ptr<WallController<Dim>> c);
  void remove_controller(const WallController<Dim>* c);
  void clear_controllers() { controllers_.clear(); }

  /// Fixes dt and the skin once particles and walls exist. Throws InputError if the
  /// user's dt is above the stable one.
  void initialize();
  /// One step: the broad phase when the skin is used up; F(t) and the wall loads, then the
  /// particles moved to x(t + dt) (one team of threads); the controllers; the walls moved.
  void step();
  void run(std::uint64_t steps);
  /// The user's step [s] for the next initialize(); 0: automatic.
  void set_requested_dt(double dt) { settings_.dt = dt; }

  double dt() const { return dt_; }
  double time() const { return time_; }
  std::uint64_t step_index() const { return step_; }
  void set_clock(std::uint64_t step, double time) { step_ = step; time_ = time; }
  const Profile& profile() const { return profile_; }

  /// Mean |resultant force| on local particles / mean |contact force| (PFC's ratio).
  double unbalanced_force_ratio() const;
  double kinetic_energy() const;
  Vec<Dim> momentum() const;

 private:
  SimulationSettings<Dim> settings_;
  ParticleStore<Dim> particles_;
  Walls<Dim> walls_;
  ContactSystem<Dim> contacts_;
  std::vector<std::unique_ptr<WallController<Dim>>> controllers_;
  Profile profile_;
  double dt_ = 0.0;
  double time_ = 0.0;
  std::uint64_t step_ = 0;
  bool initialized_ = false;
};

extern template class Simulation<2>;
extern template class Simulation<3>;

}  // namespace flexdem
