#include "engine/simulation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <limits>

namespace flexdem {

template <int Dim>
StableStep stable_step(const ParticleStore<Dim>& p, const ContactSettings& c) {
  double kn = c.particle.kn, ks = c.particle.ks;
  bool rolling = c.particle.law == LawKind::RollingResistanceLinear && c.particle.rolling_friction > 0.0;
  for (const auto& w : c.wall) {
    kn = std::max(kn, w.kn);
    ks = std::max(ks, w.ks);
    rolling = rolling || (w.law == LawKind::RollingResistanceLinear && w.rolling_friction > 0.0);
  }
  StableStep s{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
  for (std::size_t i = 0; i < p.n_local; ++i) {
    const double r2 = p.radius[i] * p.radius[i];
    const double k_rot = ks * r2 * (rolling ? 2.0 : 1.0);  // shear arm R, rolling kr <= ks R^2
    s.translational = std::min(s.translational, std::sqrt(p.mass[i] / kn));
    s.rotational = std::min(s.rotational, std::sqrt(p.inertia[i] / k_rot));
  }
  return s;
}

template <int Dim>
Simulation<Dim>::Simulation(SimulationSettings<Dim> s) : settings_(std::move(s)), contacts_(settings_.contact) {
  contacts_.set_threads(settings_.threads);
  if (settings_.periodic.any()) contacts_.set_periodic(settings_.periodic);
}

template <int Dim>
WallController<Dim>& Simulation<Dim>::add_controller(std::unique_ptr<WallController<Dim>> c) {
  controllers_.push_back(std::move(c));
  return *controllers_.back();
}

template <int Dim>
void Simulation<Dim>::remove_controller(const WallController<Dim>* c) {
  std::erase_if(controllers_, [c](const auto& p) { return p.get() == c; });
}

template <int Dim>
void Simulation<Dim>::initialize() {
  if (settings_.dt_safety <= 0.0 || settings_.dt_safety > 1.0)
    throw InputError(fmt::format("run.dt_safety = {} is out of range: must be in (0, 1]", settings_.dt_safety));
  const double stable = stable_step(particles_, settings_.contact).value();
  if (settings_.dt > 0.0) {
    if (settings_.dt > stable)
      throw InputError(fmt::format("run.dt = {:.6g} s is above the stable time step {:.6g} s "
                                   "(min of sqrt(m/kn) and sqrt(I/k_rot)): must be in (0, {:.6g}]",
                                   settings_.dt, stable, stable));
    dt_ = settings_.dt;
  } else {
    dt_ = settings_.dt_safety * stable;
  }
  if (contacts_.settings().skin <= 0.0) contacts_.settings().skin = 0.5 * particles_.min_radius();
  contacts_.request_rebuild();
  initialized_ = true;
}

template <int Dim>
void Simulation<Dim>::step() {
  if (!initialized_) initialize();
  const StepContext ctx{.dt = dt_, .index = step_, .time = time_};
  {
    // The broad phase (and spatial sort) only when the skin is used up; F(t) from zero and the
    // per-piece loads; then v(t+dt/2) with damping and x(t+dt): one team of threads for all.
    const auto t0 = Profile::Clock::now();
    const StepWork w = contacts_.step(particles_, walls_, ctx, settings_.motion);
    auto span = [](double s) { return std::chrono::duration_cast<Profile::Clock::duration>(std::chrono::duration<double>(s)); };
    profile_.add(Stage::Detect, span(w.detect));
    profile_.add(Stage::Forces, Profile::Clock::now() - t0 - span(w.detect) - span(w.moving));
    profile_.add(Stage::Integrate, span(w.moving));
  }
  {
    ScopedStage t(profile_, Stage::Control);
    for (auto& c : controllers_) c->control(walls_, ctx);  // servo from this step's loads (walls only)
  }
  {
    ScopedStage t(profile_, Stage::Walls);
    walls_.advance(dt_);  // planes and nodes move with their velocities
    for (auto& c : controllers_) c->after_move(walls_, ctx);
  }
  ++step_;
  time_ += dt_;
}

template <int Dim>
void Simulation<Dim>::run(std::uint64_t steps) {
  for (std::uint64_t k = 0; k < steps; ++k) step();
}

template <int Dim>
double Simulation<Dim>::unbalanced_force_ratio() const {
  const auto& st = contacts_.stats();
  const std::size_t nc = st.particle_contacts + st.wall_contacts;
  if (nc == 0 || particles_.n_local == 0) return 0.0;
  double sum = 0.0;
  for (std::size_t i = 0; i < particles_.n_local; ++i) sum += norm(particles_.force[i]);
  const double mean_contact = st.contact_force_sum / static_cast<double>(nc);
  return mean_contact > 0.0 ? (sum / static_cast<double>(particles_.n_local)) / mean_contact : 0.0;
}

template <int Dim>
double Simulation<Dim>::kinetic_energy() const {
  double e = 0.0;
  for (std::size_t i = 0; i < particles_.n_local; ++i)
    e += 0.5 * particles_.mass[i] * norm2(particles_.velocity[i]) +
         0.5 * particles_.inertia[i] * norm2(particles_.omega[i]);
  return e;
}

template <int Dim>
Vec<Dim> Simulation<Dim>::momentum() const {
  Vec<Dim> m{};
  for (std::size_t i = 0; i < particles_.n_local; ++i) m += particles_.mass[i] * particles_.velocity[i];
  return m;
}

template StableStep stable_step<2>(const ParticleStore<2>&, const ContactSettings&);
template StableStep stable_step<3>(const ParticleStore<3>&, const ContactSettings&);
template class Simulation<2>;
template class Simulation<3>;

}  // namespace flexdem
