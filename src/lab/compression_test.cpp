#include "lab/compression_test.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>

#include "boundary/flexible_chain.hpp"
#include "boundary/flexible_mesh.hpp"
#include "boundary/platens.hpp"
#include "boundary/rigid_lateral.hpp"
#include "core/parallel.hpp"
#include "engine/simulation.hpp"
#include "engine/stability.hpp"
#include "io/archive.hpp"
#include "io/atomic_file.hpp"
#include "io/checkpoint_file.hpp"
#include "io/csv.hpp"
#include "io/json.hpp"
#include "io/packing.hpp"
#include "io/vtk.hpp"
#include "lab/generate.hpp"
#include "lab/run_folder.hpp"
#include "particles/particle_store.hpp"

namespace flexdem {

std::string_view boundary_name(BoundaryKind b) {
  switch (b) {
    case BoundaryKind::Rigid: return "rigid";
    case BoundaryKind::Flexible: return "flexible";
    case BoundaryKind::Wra: return "wra";
    case BoundaryKind::Wsa: return "wsa";
  }
  return "?";
}

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Fewer particle diameters squared per triangle than this draws a warning.
constexpr double kWsaMinPerTriangle = 4.0;

struct PieceStats {
  double mean = 0.0, std = 0.0;
  std::size_t count = 0;
};

/// Table 2: mean and standard deviation across pieces in contact (2D: right-hand side).
PieceStats piece_stats(const std::vector<PiecePressure>& pieces) {
  PieceStats s;
  for (const auto& p : pieces)
    if (p.in_contact && p.side >= 0) {
      s.mean += p.pressure;
      ++s.count;
    }
  if (s.count == 0) return s;
  s.mean /= static_cast<double>(s.count);
  for (const auto& p : pieces)
    if (p.in_contact && p.side >= 0) s.std += (p.pressure - s.mean) * (p.pressure - s.mean);
  s.std = std::sqrt(s.std / static_cast<double>(s.count));
  return s;
}

/// Bad input that only the whole spec shows, found before anything is written.
template <int Dim>
void check_spec(const CompressionSpec& spec) {
  using V = Vec<Dim>;
  const double rho = spec.density * spec.density_scaling;
  double rmin = 0.0, rmax = 0.0;
  if (!spec.specimen_in.empty()) {
    const fs::path walls = fs::path(spec.specimen_in).replace_extension(".walls.csv");
    for (const fs::path& f : {fs::path(spec.specimen_in), walls})
      if (!fs::is_regular_file(f))
        throw InputError(fmt::format("specimen.file = \"{}\": '{}' does not exist (a saved specimen is "
                                     "specimen.csv with specimen.walls.csv beside it)",
                                     spec.specimen_in.string(), f.string()));
    rmin = 1e300;
    for (const auto& r : read_packing<Dim>(spec.specimen_in)) {
      rmin = std::min(rmin, r.r);
      rmax = std::max(rmax, r.r);
    }
  } else {
    const double volume = Dim == 2 ? spec.height * spec.width : kPi * 0.25 * spec.width * spec.width * spec.height;
    // the exact-porosity rescaling moves rmin by a few percent at most: stay on the safe side
    rmin = 0.95 * rmin_for_porosity<Dim>(spec.count, volume, spec.porosity, spec.radius_ratio);
    rmax = rmin / 0.95 * spec.radius_ratio;
    if (2.0 * rmax > 0.5 * std::min(spec.width, spec.height))
      throw InputError(fmt::format("specimen.count = {} is too small for the specimen: the largest particle "
                                   "(d = {:.4g} m) is wider than half of specimen.width / height ({:.4g} m, "
                                   "{:.4g} m); use more particles",
                                   spec.count, 2.0 * rmax, spec.width, spec.height));
  }
  if (spec.dt <= 0.0) return;
  ParticleStore<Dim> one;
  one.add(0, V{}, rmin, rho);
  ContactSettings c;
  c.particle = spec.particle;
  c.wall = {spec.wall};
  const double stable = stable_step(one, c).value();
  if (spec.dt > stable)
    throw InputError(fmt::format("run.dt = {:.6g} s is above the stable time step {:.6g} s of the smallest "
                                 "particle (r = {:.4g} m): must be in (0, {:.6g}] s",
                                 spec.dt, stable, rmin, stable));
}

/// Thrown by Runner::step() when the interrupt flag is raised before shearing (no checkpoint).
struct Interrupted {};

template <int Dim>
class Runner {
 public:
  using V = Vec<Dim>;

  Runner(const CompressionSpec& spec, fs::path dir, ProgressFn progress, RunOptions options)
      : spec_(spec), dir_(std::move(dir)), progress_(std::move(progress)), sim_(settings(spec)), opt_(options) {}

  RunResult run(const std::string& resolved_config) {
    check_spec<Dim>(spec_);  // bad input fails before anything is written
    t_start_ = Clock::now();
    last_checkpoint_ = Clock::now();
    if (opt_.resume) {
      if (!has_checkpoint(dir_))
        throw InputError(fmt::format("resume: no checkpoint in '{}' (finished runs delete theirs)", dir_.string()));
      resume();
    } else {
      claim_folder();
      write_file_atomic(dir_ / "config.toml", resolved_config);
      try {
        if (spec_.specimen_in.empty()) {
          prepare();
          consolidate();
          save_specimen();
        } else {
          load_specimen();
          consolidate();
        }
        summary_.porosity_after_consolidation = porosity();
        summary_.consolidated = consolidated_;
        replace_boundary();
        begin_shear();
      } catch (const Interrupted&) {
        log(fmt::format("interrupted (signal {}) at step {} during {}: no checkpoint before shearing, "
                        "resume starts the run again", interrupt_signal(), sim_.step_index(), stage_));
        flush();
        return result(RunEnd::Interrupted);
      }
    }
    const RunEnd end = shear();
    if (end == RunEnd::Finished) finish();
    return result(end);
  }

 private:
  static SimulationSettings<Dim> settings(const CompressionSpec& s) {
    SimulationSettings<Dim> out;
    out.contact.particle = s.particle;
    out.contact.wall = {s.wall};
    out.motion.local_damping = s.local_damping;
    out.dt = s.dt;
    out.dt_safety = s.dt_safety;
    return out;
  }

  RunResult result(RunEnd end) const {
    return RunResult{.summary = summary_, .end = end, .checkpointed = end != RunEnd::Finished && checkpointed_,
                     .step = sim_.step_index()};
  }

  int interrupt_signal() const { return opt_.interrupt ? opt_.interrupt->load(std::memory_order_relaxed) : 0; }

  /// An earlier run in the folder is kept unless --force, which clears its outputs first.
  void claim_folder() {
    const auto present = run_outputs_present(dir_);
    if (!present.empty()) {
      if (!opt_.force)
        throw InputError(fmt::format("output folder '{}' holds an earlier run ({}): add --force to overwrite it, "
                                     "or choose another folder with -o",
                                     dir_.string(), present.front().filename().string()));
      std::vector<fs::path> keep;
      if (!spec_.specimen_in.empty())
        keep = {spec_.specimen_in, fs::path(spec_.specimen_in).replace_extension(".walls.csv")};
      clear_run_outputs(dir_, keep);
    }
    fs::create_directories(dir_);
  }

  // ---- stages -------------------------------------------------------------

  void build_walls(double height, double half_width) {
    wall_height_ = height;
    platen_ids_ = Platens<Dim>::add(sim_.walls(), height);
    auto rigid = std::make_unique<RigidLateral<Dim>>(
        RigidLateral<Dim>::build(sim_.walls(), half_width, platen_ids_, servo_settings()));
    rigid_ = rigid.get();
    lateral_ = rigid_;
    auto platens = std::make_unique<Platens<Dim>>(platen_ids_, lateral_);
    platens_ = platens.get();
    sim_.add_controller(std::move(platens));  // platens first: the lateral vertices read their velocity
    sim_.add_controller(std::move(rigid));
  }

  ServoSettings servo_settings() const {
    return ServoSettings{.target_pa = spec_.sigma3, .relaxation = spec_.relaxation, .d50 = d50_,
                         .kn_wall = spec_.wall.kn, .thickness = 1.0, .clamp = spec_.clamp,
                         .integral = spec_.integral};
  }

  void add_particles(const std::vector<Sphere<Dim>>& cloud) {
    auto& p = sim_.particles();
    for (std::size_t i = 0; i < cloud.size(); ++i) p.add(i, cloud[i].centre, cloud[i].radius, density());
  }
  double density() const { return spec_.density * spec_.density_scaling; }

  void set_friction(double particle_mu, double wall_mu) {
    sim_.contacts().settings().particle.friction = particle_mu;
    sim_.contacts().settings().wall[0].friction = wall_mu;
  }

  void prepare() {
    stage_ = "prepare";
    Region<Dim> region;
    region.hi[Dim - 1] = spec_.height;
    if constexpr (Dim == 2) {
      region.lo[0] = -0.5 * spec_.width;
      region.hi[0] = 0.5 * spec_.width;
    } else {
      region.cylinder_radius = 0.5 * spec_.width;
    }
    rmin_ = rmin_for_porosity<Dim>(spec_.count, region.volume(), spec_.porosity, spec_.radius_ratio);
    d50_ = (1.0 + spec_.radius_ratio) * rmin_;  // mean diameter
    const auto cloud = generate_cloud(region, GenerateSpec{.count = spec_.count,
                                                           .rmin = spec_.initial_radius_fraction * rmin_,
                                                           .ratio = spec_.radius_ratio,
                                                           .seed = spec_.seed});
    add_particles(cloud);
    // The sampled radii miss the expected mean: scale the final radii so that the
    // expansion lands exactly on the target porosity.
    double solid = 0.0;
    for (const auto& c : cloud) solid += ParticleStore<Dim>::particle_volume(c.radius / spec_.initial_radius_fraction);
    const double exact = std::pow((1.0 - spec_.porosity) * region.volume() / solid, 1.0 / Dim);
    rmin_ *= exact;
    d50_ *= exact;
    build_walls(spec_.height, 0.5 * spec_.width);
    rigid_->set_servo(false);
    platens_->hold();
    set_friction(spec_.prep_friction, spec_.prep_friction);
    set_skins();
    sim_.set_requested_dt(0.0);  // automatic while the particles are small and light
    sim_.initialize();
    // Radius expansion: a geometric growth to the target radii, then relaxation.
    const double growth =
        std::pow(exact / spec_.initial_radius_fraction, 1.0 / static_cast<double>(spec_.expansion_steps));
    auto& p = sim_.particles();
    for (std::uint64_t k = 0; k < spec_.expansion_steps; ++k) {
      for (std::size_t i = 0; i < p.size(); ++i) {
        p.radius[i] *= growth;
        p.mass[i] = ParticleStore<Dim>::particle_mass(p.radius[i], density());
        p.inertia[i] = ParticleStore<Dim>::particle_inertia(p.mass[i], p.radius[i]);
      }
      step();
      if (k % spec_.check_every == 0) report(static_cast<double>(k) / spec_.expansion_steps);
    }
    sim_.set_requested_dt(spec_.dt);
    sim_.initialize();  // dt for the grown particles (their mass is larger now)
    log(fmt::format("prepare: {} particles, rmin {:.6g} m, d50 {:.6g} m, porosity {:.4f}, dt {:.4g} s", p.size(),
                    rmin_, d50_, porosity(), sim_.dt()));
  }

  /// The contact lists' skins from the spec (rmin_ known).
  void set_skins() {
    sim_.contacts().settings().skin = spec_.skin_fraction * rmin_;
    sim_.contacts().settings().own_skin_factor = spec_.own_skin_factor;
    sim_.contacts().settings().patch_lists = spec_.patch_lists;
  }

  void load_specimen() {
    stage_ = "prepare";
    const auto rows = read_packing<Dim>(spec_.specimen_in);
    std::vector<Sphere<Dim>> cloud;
    for (const auto& r : rows) cloud.push_back({r.x, r.r});
    const auto walls_file = fs::path(spec_.specimen_in).replace_extension(".walls.csv");
    const CsvData w = read_csv(walls_file);
    const double bottom = w.number(0, w.column("bottom")), top = w.number(0, w.column("top"));
    const double half = w.number(0, w.column("half_width"));
    rmin_ = 1e300;
    for (const auto& s : cloud) rmin_ = std::min(rmin_, s.radius);
    d50_ = (1.0 + spec_.radius_ratio) * rmin_;
    add_particles(cloud);
    build_walls(top - bottom, half);
    auto& pl = sim_.walls();
    pl.plane_of(platen_ids_.bottom).point[Dim - 1] = bottom;
    pl.plane_of(platen_ids_.top).point[Dim - 1] = top;
    pl.touch();
    set_skins();
    sim_.initialize();
    log(fmt::format("specimen: {} particles from {}", cloud.size(), spec_.specimen_in.string()));
  }

  void save_specimen() {
    write_packing(dir_ / "specimen.csv", sim_.particles());
    CsvTable w({"bottom", "top", "half_width"});
    const auto& W = sim_.walls();
    w.add_row({W.plane_of(platen_ids_.bottom).point[Dim - 1], W.plane_of(platen_ids_.top).point[Dim - 1],
               rigid_->position(W, 1)});
    w.write(dir_ / "specimen.walls.csv");
  }

  /// Runs until every wall is within the tolerance of sigma3 and the force ratio is small.
  bool equilibrate(std::uint64_t max_steps, bool rigid_walls) {
    for (std::uint64_t k = 0; k < max_steps; k += spec_.check_every) {
      for (std::uint64_t s = 0; s < spec_.check_every; ++s) step();
      double worst = 0.0;
      const auto& W = sim_.walls();
      for (PieceId id : {platen_ids_.bottom, platen_ids_.top})
        worst = std::max(worst, std::abs(platens_->stress(W, id) / spec_.sigma3 - 1.0));
      if (rigid_walls) {
        for (double p : rigid_->wall_pressures(W)) worst = std::max(worst, std::abs(p / spec_.sigma3 - 1.0));
      } else {
        // a flexible boundary is settled when its pieces agree too, not just their mean
        // (Table 2 reads their spread at 0% strain): half the tolerance on the spread. Not
        // WSA's: its pieces are triangles, each pressed by one to three particles, whose
        // spread (~70 kPa of 200 on the paper preset) is the packing's, not the servo's; it
        // never came below the tolerance, and every WSA run did the most steps allowed.
        worst = std::max(worst, std::abs(lateral_->pressure(W) / spec_.sigma3 - 1.0));
        if (spec_.boundary != BoundaryKind::Wsa) {
          const PieceStats ps = piece_stats(lateral_->pieces(W, sim_.contacts(), sim_.particles()));
          worst = std::max(worst, 2.0 * ps.std / spec_.sigma3);
        }
      }
      const double ratio = sim_.unbalanced_force_ratio();
      report(static_cast<double>(k) / static_cast<double>(max_steps));
      if (worst < spec_.tolerance && ratio < spec_.unbalanced_max) {
        log(fmt::format("{}: converged after {} steps: worst wall error {:.3g}%, unbalanced force ratio {:.3g}",
                        stage_, k + spec_.check_every, 100.0 * worst, ratio));
        return true;
      }
      last_worst_ = worst;
    }
    log(fmt::format("{}: NOT converged within {} steps: worst wall error {:.3g}%, unbalanced force ratio {:.3g}",
                    stage_, max_steps, 100.0 * last_worst_, sim_.unbalanced_force_ratio()));
    return false;
  }

  void consolidate() {
    stage_ = "consolidate";
    set_friction(spec_.particle.friction, spec_.wall.friction);
    rigid_->set_servo(true);
    platens_->servo_to(servo_settings());
    consolidated_ = equilibrate(spec_.max_consolidation_steps, true);
  }

  /// Replaces the rigid lateral walls by the flexible boundary at replace_position_
  /// (the rigid walls' position at the end of consolidation).
  void install_flexible(bool announce) {
    if (spec_.boundary == BoundaryKind::Rigid) return;
    auto& W = sim_.walls();
    std::unique_ptr<LateralBoundary<Dim>> flex;
    if constexpr (Dim == 2) {
      if (spec_.boundary != BoundaryKind::Flexible)
        throw InputError("test.boundary = \"wra\"/\"wsa\" needs run.dimension = 3: in 2D choose rigid or flexible");
      flex = std::make_unique<FlexibleChain>(FlexibleChain::build(
          W, FlexibleChainSpec{.segments = spec_.layers, .x_left = replace_left_, .x_right = replace_position_,
                               .weights = spec_.weights},
          platen_ids_, servo_settings()));
    } else {
      if (spec_.boundary == BoundaryKind::Flexible)
        throw InputError("test.boundary = \"flexible\" is the 2D chain: in 3D choose rigid, wra or wsa");
      const bool wsa_stable = spec_.boundary == BoundaryKind::Wsa && spec_.wsa_stabilised;
      flex = std::make_unique<FlexibleMesh>(FlexibleMesh::build(
          W,
          FlexibleMeshSpec{.layers = spec_.layers, .nodes_per_ring = spec_.nodes_per_ring,
                           .radius_m = replace_position_,
                           .servo = spec_.boundary == BoundaryKind::Wra ? MeshServo::Ring : MeshServo::Triangle,
                           .weights = spec_.weights,
                           .project_normal = wsa_stable,
                           .overlap_guard = wsa_stable ? spec_.wsa_overlap_guard : 0.0,
                           .stiffness_weights = wsa_stable,
                           .node_offset = wsa_stable ? spec_.wsa_node_offset * d50_ : 0.0,
                           .radial_nodes = wsa_stable,
                           .vertex_slope = wsa_stable ? 1.0 : 0.0,
                           .promote_gap = wsa_stable ? 0.5 * d50_ : 0.0},
          platen_ids_, servo_settings()));
      if (announce)
        log(fmt::format("replace: mesh on the circumscribed circle R = {:.6g} m, area loss dS = {:.4f}%",
                        replace_position_, 100.0 * FlexibleMesh::area_loss(spec_.nodes_per_ring)));
      if (announce && spec_.boundary == BoundaryKind::Wsa) {
        // Appendix A: WSA needs enough particles per triangle, or triangles without contact
        // fold the membrane between the particles.
        const auto* mesh = static_cast<const FlexibleMesh*>(flex.get());
        const double per_triangle = mesh->area(W) / static_cast<double>(mesh->active_triangle_count()) /
                                    (d50_ * d50_);
        log(fmt::format("replace: WSA with {:.1f} particle diameters squared per triangle{}", per_triangle,
                        per_triangle < kWsaMinPerTriangle
                            ? fmt::format(" (below {}: the membrane may fold between particles; the paper uses "
                                          "WSA only with many particles: use wra or fewer nodes)",
                                          kWsaMinPerTriangle)
                            : ""));
      }
    }
    for (PieceId id : rigid_->walls_ids()) W.retire(id);
    sim_.remove_controller(rigid_);
    rigid_ = nullptr;
    lateral_ = flex.get();
    // cppcheck-suppress danglingLifetime ; flex is moved into sim_ below, which keeps it alive
    platens_->set_lateral(lateral_);
    sim_.add_controller(std::move(flex));
  }

  void replace_boundary() {
    if (spec_.boundary == BoundaryKind::Rigid) return;
    replace_position_ = rigid_->position(sim_.walls(), 1);
    replace_left_ = rigid_->position(sim_.walls(), -1);
    install_flexible(true);
    stage_ = "consolidate";
    summary_.reequilibrated = equilibrate(spec_.reequilibrate_steps, false);
  }

  void begin_shear() {
    stage_ = "shear";
    const auto& W = sim_.walls();
    h0_ = platen_gap(W, platen_ids_);
    v0_ = lateral_->enclosed_volume(W);
    strain_rate_ = spec_.strain_rate > 0.0
                       ? spec_.strain_rate
                       : spec_.inertial_number / (d50_ * std::sqrt(density() / spec_.sigma3));
    log(fmt::format("shear: strain rate {:.4g} /s (inertial number {:.3g} at p = sigma3), H0 = {:.6g} m",
                    strain_rate_, strain_rate_ * d50_ * std::sqrt(density() / spec_.sigma3), h0_));
    platens_->strain(0.5 * strain_rate_ * h0_);
    shear_first_step_ = sim_.step_index();
    // displacement and rotation fields (Figs. 20-22) count from the start of shearing
    auto& p = sim_.particles();
    for (std::size_t i = 0; i < p.size(); ++i) {
      p.reference[i] = p.position[i];
      p.rotation[i] = Rot<Dim>{};
    }
    table2_start_ = piece_stats(lateral_->pieces(W, sim_.contacts(), sim_.particles()));
    record(true);
    snapshot();
    next_snapshot_ = spec_.snapshot_every;
  }

  /// Shears to the target strain (Finished), or stops after a checkpoint: run.stop_after_steps
  /// reached (Stopped) or the interrupt flag raised (Interrupted).
  ///
  /// Checkpoints are written only where the contact lists are due for a rebuild anyway (a
  /// resumed run rebuilds them first thing): a checkpoint, wherever the clock puts it, does not
  /// change the trajectory, so a run is the same with or without them and a resumed run
  /// continues bit for bit. Lists are rebuilt every few hundred steps in shear; a checkpoint
  /// still waiting after kCheckpointWait steps is written anyway with a forced rebuild.
  RunEnd shear() {
    auto start = Clock::now();
    double pairs_before = sim_.contacts().stats().pair_seconds;
    double walls_before = sim_.contacts().stats().wall_row_seconds;
    // The shear's clocks so far, into the totals (before a checkpoint, which saves them: a
    // resumed run adds its own time to the time up to its checkpoint).
    auto add_times = [&] {
      const auto now = Clock::now();
      shear_seconds_ += std::chrono::duration<double>(now - start).count();
      shear_pair_seconds_ += sim_.contacts().stats().pair_seconds - pairs_before;
      shear_wall_row_seconds_ += sim_.contacts().stats().wall_row_seconds - walls_before;
      start = now;
      pairs_before = sim_.contacts().stats().pair_seconds;
      walls_before = sim_.contacts().stats().wall_row_seconds;
    };
    const std::uint64_t first = sim_.step_index();
    constexpr std::uint64_t kCheckpointWait = 20000;
    std::uint64_t due_since = 0;
    RunEnd stop = RunEnd::Finished;
    while (axial_strain() < spec_.target_strain) {
      if (stop == RunEnd::Finished && interrupt_signal() != 0) {
        stop = RunEnd::Interrupted;
        checkpoint_due_ = true;
      }
      step();
      const std::uint64_t k = sim_.step_index();
      if (k % spec_.output_every == 0) {
        const Row r = record(true);
        sigma3_sum_ += r.sigma3;
        ++sigma3_rows_;
        report(axial_strain() / spec_.target_strain);
      }
      if (spec_.snapshot_every > 0.0 && axial_strain() >= next_snapshot_) {
        snapshot();
        next_snapshot_ += spec_.snapshot_every;
      }
      const bool by_steps = spec_.checkpoint_steps > 0 && k % spec_.checkpoint_steps == 0;
      const bool by_time = spec_.checkpoint_seconds > 0.0 &&
                           Clock::now() - last_checkpoint_ > std::chrono::duration<double>(spec_.checkpoint_seconds);
      if (stop == RunEnd::Finished && spec_.stop_after_steps > 0 && k >= spec_.stop_after_steps) {
        stop = RunEnd::Stopped;
        checkpoint_due_ = true;
      }
      if ((by_steps || by_time) && !checkpoint_due_) checkpoint_due_ = true;
      if (!checkpoint_due_) continue;
      if (due_since == 0) due_since = k;
      const bool rebuild_due = sim_.contacts().needs_full_rebuild(sim_.particles(), sim_.walls());
      if (!rebuild_due && k - due_since < kCheckpointWait) continue;
      add_times();
      checkpoint();
      if (!rebuild_due) sim_.contacts().request_rebuild();  // as the resumed run will
      due_since = 0;
      if (stop == RunEnd::Stopped) {
        log(fmt::format("stopped at step {} (run.stop_after_steps = {}): continue with flexdem resume {}", k,
                        spec_.stop_after_steps, dir_.string()));
        flush();
        return stop;
      }
      if (stop == RunEnd::Interrupted) {
        log(fmt::format("interrupted (signal {}) at step {}: checkpoint written, continue with flexdem resume {}",
                        interrupt_signal(), k, dir_.string()));
        flush();
        return stop;
      }
    }
    const Row last = record(true);
    sigma3_sum_ += last.sigma3;
    ++sigma3_rows_;
    snapshot();
    const auto& W = sim_.walls();
    table2_end_ = piece_stats(lateral_->pieces(W, sim_.contacts(), sim_.particles()));
    summary_.shear_steps = sim_.step_index() - shear_first_step_;
    add_times();
    const std::uint64_t timed = sim_.step_index() - first;
    const double per_10k = timed ? 1e4 / static_cast<double>(summary_.shear_steps) : 0.0;
    summary_.seconds_per_10k_steps = shear_seconds_ * per_10k;
    summary_.pair_seconds_per_10k_steps = shear_pair_seconds_ * per_10k;
    summary_.wall_row_seconds_per_10k_steps = shear_wall_row_seconds_ * per_10k;
    summary_.sigma3_mean_shear = sigma3_rows_ ? sigma3_sum_ / static_cast<double>(sigma3_rows_) : 0.0;
    summary_.final_volumetric_strain = last.volumetric_strain;
    remove_checkpoints(dir_);  // finished: nothing to resume
    return RunEnd::Finished;
  }

  // ---- checkpoints --------------------------------------------------------

  /// Everything that changes during shearing, listed once for saving and loading.
  /// What shapes the structure (read first on resume: the flexible boundary is rebuilt from it).
  void archive_header(Archive& a) {
    a.tag("flexdem-checkpoint-2");
    int dim = Dim;
    a.pod(dim);
    if (dim != Dim) throw InputError("checkpoint is of another dimension");
    a.pod(replace_position_), a.pod(replace_left_), a.pod(rmin_), a.pod(d50_);  // d50 sets the servo
  }

  void archive_state(Archive& a) {
    auto& p = sim_.particles();
    p.for_each_array([&](auto& v) { a.vec(v); });
    a.pod(p.n_local);
    a.tag("walls");
    sim_.walls().archive(a);
    a.tag("contacts");
    auto& cs = sim_.contacts().settings();
    a.pod(cs.particle), a.vec(cs.wall), a.pod(cs.skin);
    using Saved = typename ContactSystem<Dim>::Saved;
    Saved h = a.loading() ? Saved{} : sim_.contacts().save(p);
    a.vec(h.build_id), a.vec(h.build_position);
    a.vec(h.pair_a), a.vec(h.pair_b), a.vec(h.pair_hist), a.vec(h.wall_particle), a.vec(h.wall_piece),
        a.vec(h.wall_hist);
    if (a.loading()) sim_.contacts().restore(std::move(h));
    a.tag("controllers");
    platens_->archive(a);
    lateral_->archive(a);
    a.tag("runner");
    std::uint64_t step = sim_.step_index();
    double time = sim_.time(), dt = sim_.dt();
    a.pod(step), a.pod(time), a.pod(dt);
    if (a.loading()) {
      sim_.set_clock(step, time);
      sim_.set_requested_dt(dt);
    }
    a.pod(h0_), a.pod(v0_), a.pod(strain_rate_);
    a.pod(consolidated_), a.pod(summary_), a.pod(table2_start_);
    a.pod(sigma3_sum_), a.pod(sigma3_rows_), a.pod(next_snapshot_), a.pod(snapshots_), a.pod(shear_first_step_);
    a.pod(shear_seconds_), a.pod(shear_pair_seconds_), a.pod(shear_wall_row_seconds_);
    // The run's wall clock so far: a resumed run's clock (series.csv's wall_seconds, the
    // summary's) goes on from it, not from zero.
    double elapsed = std::chrono::duration<double>(Clock::now() - t_start_).count();
    a.pod(elapsed);
    if (a.loading())
      t_start_ = Clock::now() - std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(elapsed));
    a.pod(servo_bad_), a.pod(peaks_), a.pod(peak_bound_);
    a.str(peaks_stage_);
    a.str(log_);
    a.vec(snapshot_times_), a.vec(snapshot_files_);
    // output cursors: the rows of series.csv and pieces.csv that belong to this state
    std::uint64_t series_rows = series_.rows(), piece_rows = pieces_.rows();
    a.pod(series_rows), a.pod(piece_rows);
    series_cursor_ = series_rows;
    pieces_cursor_ = piece_rows;
  }

  void checkpoint() {
    flush();  // the CSV files on disk hold at least the rows of the checkpoint
    Archive a = Archive::saver();
    archive_header(a);
    archive_state(a);
    write_checkpoint(dir_, a.bytes());
    checkpoint_due_ = false;
    checkpointed_ = true;
    last_checkpoint_ = Clock::now();
  }

  /// The first `rows` rows of a CSV file written before the checkpoint (a killed run may have
  /// flushed more: those are done again).
  static void reload_rows(CsvTable& table, const fs::path& file, std::uint64_t rows) {
    const CsvData d = read_csv(file);
    if (d.rows.size() < rows)
      throw InputError(fmt::format("resume: '{}' has {} rows, the checkpoint expects at least {}", file.string(),
                                   d.rows.size(), rows));
    for (std::uint64_t k = 0; k < rows; ++k) table.add_row(d.rows[k]);
  }

  void resume() {
    const auto loaded = read_checkpoint(dir_);
    Archive a = Archive::loader(loaded->payload);
    archive_header(a);
    // the structure of the interrupted run: the same walls, controllers and piece ids
    build_walls(spec_.height, 0.5 * spec_.width);
    install_flexible(false);
    archive_state(a);  // then its state
    sim_.initialize();
    stage_ = "shear";
    reload_rows(series_, dir_ / "series.csv", series_cursor_);
    reload_rows(pieces_, dir_ / "pieces.csv", pieces_cursor_);
    for (std::size_t k = 0; k < snapshot_times_.size(); ++k) {
      pvd_particles_.add(snapshot_times_[k], "particles_" + snapshot_files_[k] + ".vtp");
      pvd_walls_.add(snapshot_times_[k], "walls_" + snapshot_files_[k] + ".vtp");
    }
    for (const auto& r : loaded->rejected) log("checkpoint rejected: " + r);
    log(fmt::format("resumed at step {} (axial strain {:.5f}) from {}", sim_.step_index(), axial_strain(),
                    loaded->file.string()));
  }

  // ---- measurements -------------------------------------------------------

  struct Row {
    double sigma1 = 0, sigma3 = 0, q = 0, volumetric_strain = 0;
  };

  double axial_strain() const {
    return h0_ > 0.0 ? (h0_ - platen_gap(sim_.walls(), platen_ids_)) / h0_ : 0.0;
  }
  double porosity() const {
    double solid = 0.0;
    const auto& p = sim_.particles();
    for (std::size_t i = 0; i < p.n_local; ++i) solid += ParticleStore<Dim>::particle_volume(p.radius[i]);
    return 1.0 - solid / lateral_->enclosed_volume(sim_.walls());
  }
  /// Particles whose centre is outside the boundary (beyond a platen or outside the lateral
  /// boundary, SPEC section 4). One still held by the wall it sank into (the particle-wall
  /// stiffness of Table 1 lets a force chain push a centre past a platen plane at the x1000 3D
  /// scale) is counted in beyond_wall_; one outside and touching nothing has escaped.
  std::size_t escaped() {
    const auto& W = sim_.walls();
    const auto& p = sim_.particles();
    const double z0 = W.plane_of(platen_ids_.bottom).point[Dim - 1];
    const double z1 = W.plane_of(platen_ids_.top).point[Dim - 1];
    std::vector<char> held(p.n_local, 0);
    sim_.contacts().for_each_wall_contact([&](std::size_t slot, PieceId, const V&, double) {
      if (slot < held.size()) held[slot] = 1;
    });
    std::size_t n = 0, beyond = 0;
    // Centres nearer the axis than every point of the lateral boundary at their height are
    // inside without the exact test (the winding number over the mesh: most of the check's cost).
    // By height, then (3D) by height and angle for the centres the first leaves: one atan2
    // each instead of one per triangle.
    constexpr std::size_t kBins = 64, kSectors = Dim == 3 ? 32 : 1;
    std::array<double, kBins * kSectors> r_in{};
    lateral_->inner_radii(W, z0, z1, r_in, kSectors);
    std::array<double, kBins> r_height{};
    for (std::size_t b = 0; b < kBins; ++b)
      r_height[b] = *std::min_element(r_in.begin() + static_cast<std::ptrdiff_t>(b * kSectors),
                                      r_in.begin() + static_cast<std::ptrdiff_t>((b + 1) * kSectors));
    const double per_bin = static_cast<double>(kBins) / (z1 - z0);
    for (std::size_t i = 0; i < p.n_local; ++i) {
      const V& x = p.position[i];
      if (x[Dim - 1] > z0 && x[Dim - 1] < z1) {
        const std::size_t b = std::min(kBins - 1, static_cast<std::size_t>((x[Dim - 1] - z0) * per_bin));
        double rh2 = 0.0;
        for (int d = 0; d < Dim - 1; ++d) rh2 += x[d] * x[d];
        const double r = r_height[b];
        if (r > 0.0 && rh2 < r * r) continue;
        if constexpr (Dim == 3) {
          const double rs = r_in[b * kSectors + sector_of(x[0], x[1], kSectors)];
          if (rs > 0.0 && rh2 < rs * rs) continue;
        }
      }
      if (!(x[Dim - 1] < z0 || x[Dim - 1] > z1 || !lateral_->contains(W, x))) continue;
      if (held[i]) {
        ++beyond;
        continue;
      }
      if (n == 0) {
        double rh2 = 0.0;
        for (int d = 0; d < Dim - 1; ++d) rh2 += x[d] * x[d];
        escape_note_ = fmt::format("particle {} (r = {:.4g} m) is outside the boundary, touching no wall: at "
                                   "horizontal distance {:.6g} m from the axis, axial {:.6g} m (platens {:.6g} .. "
                                   "{:.6g} m)",
                                   p.id[i], p.radius[i], std::sqrt(rh2), x[Dim - 1], z0, z1);
      }
      ++n;
    }
    beyond_wall_ = beyond;
    summary_.beyond_wall_max = std::max(summary_.beyond_wall_max, beyond);
    return n;
  }

  Row record(bool with_pieces) {
    const auto& W = sim_.walls();
    Row r;
    r.sigma1 = platens_->axial_stress(W);
    r.sigma3 = lateral_->pressure(W);
    r.q = r.sigma1 - r.sigma3;
    const double vol = lateral_->enclosed_volume(W);
    r.volumetric_strain = v0_ > 0.0 ? (v0_ - vol) / v0_ : 0.0;
    const double eps = axial_strain();
    const auto& st = sim_.contacts().stats();
    const double n = static_cast<double>(sim_.particles().n_local);
    const double coordination = n > 0 ? 2.0 * static_cast<double>(st.particle_contacts) / n : 0.0;
    const double mean_p = (r.sigma1 + (Dim - 1) * r.sigma3) / Dim;
    const double inertial =
        stage_ == "shear" && mean_p > 0.0 ? strain_rate_ * d50_ * std::sqrt(density() / mean_p) : 0.0;
    const std::size_t esc = escaped();
    summary_.escaped_particles = std::max(summary_.escaped_particles, esc);
    summary_.folded_pieces_max = std::max(summary_.folded_pieces_max, lateral_->folded_pieces(W));
    if (esc > 0) fail(fmt::format("{} escaped particle(s); {}", esc, escape_note_));
    if (stage_ == "shear") check_servo(r.sigma3);
    summary_.inertial_number_max = std::max(summary_.inertial_number_max, inertial);
    if (stage_ == "shear" && r.q > summary_.peak_q) {
      summary_.peak_q = r.q;
      summary_.axial_strain_at_peak = eps;
    }
    const double wall_s = std::chrono::duration<double>(Clock::now() - t_start_).count();
    series_.add_row({std::to_string(sim_.step_index()), CsvTable::num(sim_.time()), stage_, CsvTable::num(eps),
                     CsvTable::num(r.volumetric_strain), CsvTable::num(r.sigma1), CsvTable::num(r.sigma3),
                     CsvTable::num(r.q), CsvTable::num(coordination), CsvTable::num(sim_.unbalanced_force_ratio()),
                     CsvTable::num(inertial), std::to_string(esc), CsvTable::num(wall_s),
                     CsvTable::num(platen_gap(W, platen_ids_)), CsvTable::num(vol), CsvTable::num(porosity()),
                     std::to_string(st.particle_contacts), std::to_string(st.wall_contacts),
                     std::to_string(beyond_wall_)});
    if (with_pieces) {
      // (Each row formatted into one buffer: a WSA mesh has 1,200 pieces, a string per cell
      // took 0.6 ms a record.)
      fmt::memory_buffer line;
      for (const auto& pc : lateral_->pieces(W, sim_.contacts(), sim_.particles())) {
        line.clear();
        fmt::format_to(std::back_inserter(line), "{},{:.10g},{},{:.10g},{:.10g},{},{}", sim_.step_index(), eps,
                       pc.piece, pc.z_center, pc.pressure, pc.side, pc.in_contact ? 1 : 0);
        pieces_.add_joined_row(std::string_view(line.data(), line.size()));
      }
    }
    if (Clock::now() - last_flush_ > flush_every_) flush();
    return r;
  }

  void snapshot(bool always = false) {
    if (!spec_.vtk && !always) return;
    const auto& p = sim_.particles();
    std::vector<double> contacts(p.n_local, 0.0);
    sim_.contacts().for_each_particle_contact(p, [&](std::size_t i, std::size_t j, double, const auto&) {
      if (i < contacts.size()) contacts[i] += 1.0;
      if (j < contacts.size()) contacts[j] += 1.0;
    });
    const std::vector<ScalarArray> extra{{"contacts", contacts}};
    const std::string name = fmt::format("{:06d}", snapshots_++);
    fs::create_directories(dir_ / "vtk");
    write_particles_vtp(dir_ / "vtk" / ("particles_" + name + ".vtp"), p, extra);
    write_walls_vtp(dir_ / "vtk" / ("walls_" + name + ".vtp"), sim_.walls(), spec_.width);
    snapshot_times_.push_back(sim_.time());
    snapshot_files_.push_back(name);
    pvd_particles_.add(sim_.time(), "particles_" + name + ".vtp");
    pvd_walls_.add(sim_.time(), "walls_" + name + ".vtp");
    pvd_particles_.write(dir_ / "vtk" / "particles.pvd");
    pvd_walls_.write(dir_ / "vtk" / "walls.pvd");
  }

  void step() {
    if (stage_ != "shear" && interrupt_signal() != 0) throw Interrupted{};
    sim_.step();
    const std::uint64_t k = sim_.step_index();
    if (k % spec_.stability_every == 0) check_stability();
    if (k % spec_.output_every == 0 && stage_ != "shear") record(false);
  }

  // ---- instability --------------------------------------------------------

  /// The bounds of engine/stability.hpp from the loading. Velocity scale: sqrt(sigma3 / rho),
  /// the one of the inertial number (a quasi-static test stays far below it), or the platen
  /// speed if that is larger; a particle that crosses half the Verlet skin in one step is
  /// caught too (its contacts would be missed).
  StabilityBounds stability_bounds() const {
    const double v_load = std::max(std::sqrt(spec_.sigma3 / density()), 0.5 * strain_rate_ * h0_);
    const double v_skin = 0.5 * sim_.contacts().skin() / sim_.dt();
    return StabilityBounds{.max_speed = std::min(spec_.speed_factor * v_load, v_skin),
                           .max_overlap = spec_.max_overlap, .max_wall_overlap = spec_.max_wall_overlap};
  }

  void check_stability() {
    if (stage_ != peaks_stage_) log_peaks();
    const StabilityBounds b = stability_bounds();
    if (auto why = find_instability(sim_, b, &peaks_)) fail(*why);
    peak_bound_ = b;
    // walls run away: the platens crossed or left the specimen far behind
    const double gap = platen_gap(sim_.walls(), platen_ids_);
    if (!(gap > 0.0 && gap < 4.0 * wall_height_))
      fail(fmt::format("servo diverging: the platens (wall pieces {} and {}) are {:.6g} m apart, the specimen "
                       "was {:.6g} m high",
                       platen_ids_.bottom, platen_ids_.top, gap, wall_height_));
  }

  /// Shear: the lateral boundary must hold sigma3; far off at servo_checks records in a row
  /// (a boundary that lost its particles or oscillates) is a diverging servo.
  void check_servo(double sigma3) {
    if (std::abs(sigma3 / spec_.sigma3 - 1.0) <= spec_.servo_error) {
      servo_bad_ = 0;
      return;
    }
    if (++servo_bad_ < spec_.servo_checks) return;
    const auto pieces = lateral_->pieces(sim_.walls(), sim_.contacts(), sim_.particles());
    const PiecePressure* worst = nullptr;
    for (const auto& pc : pieces)
      if (!worst || std::abs(pc.pressure - spec_.sigma3) > std::abs(worst->pressure - spec_.sigma3)) worst = &pc;
    fail(fmt::format("servo diverging: lateral pressure {:.6g} kPa against sigma3 = {:.6g} kPa (off by more than "
                     "{:.0f}%) at {} records in a row{}",
                     sigma3 / 1e3, spec_.sigma3 / 1e3, 100.0 * spec_.servo_error, servo_bad_,
                     worst ? fmt::format("; worst lateral piece {} at {:.6g} kPa (z = {:.6g} m)", worst->piece,
                                         worst->pressure / 1e3, worst->z_center)
                           : std::string()));
  }

  /// The margins of the stage that ended: the largest speed and overlaps against their bounds.
  void log_peaks() {
    if (!peaks_stage_.empty())
      log(fmt::format("stability ({}): largest speed {:.3g} m/s (bound {:.3g}), overlap {:.3g} of the radius "
                      "(bound {:.3g}), wall overlap {:.3g} (bound {:.3g})",
                      peaks_stage_, peaks_.speed, peak_bound_.max_speed, peaks_.overlap, peak_bound_.max_overlap,
                      peaks_.wall_overlap, peak_bound_.max_wall_overlap));
    peaks_ = {};
    peaks_stage_ = stage_;
  }

  /// Stops the run: the cause in log.txt and error.txt, a final snapshot for ParaView.
  [[noreturn]] void fail(const std::string& why) {
    const std::string msg = fmt::format("unstable at step {} ({}): {}", sim_.step_index(), stage_, why);
    log("UNSTABLE: " + msg);
    std::string where;
    try {
      snapshot(true);
      where = fmt::format("; final snapshot {}", (dir_ / "vtk" / "particles.pvd").string());
    } catch (const std::exception& e) {
      where = fmt::format("; no final snapshot ({})", e.what());
    }
    flush();
    write_file_atomic(dir_ / "error.txt", msg + where + "\n");
    throw SimulationError(msg + where);
  }

  void report(double fraction) {
    if (progress_) progress_(stage_, axial_strain(), sim_.step_index(), fraction);
  }

  void log(const std::string& line) {
    log_ += line + "\n";
    if (progress_) progress_("log:" + line, 0.0, sim_.step_index(), 0.0);
  }

  /// The tables and the log on disk, whole (each file replaced in one step). While running, every
  /// 10 s, or less often once rewriting them takes more than 0.2% of that: a WSA mesh's pieces.csv
  /// grows by 1,200 rows a record, to 15 MB over the paper's shear (measured at 10 MB: 19 ms a
  /// flush, against 2 ms for the rigid boundary's), and a longer run's tables grow without bound.
  void flush() {
    const auto t0 = Clock::now();
    series_.write(dir_ / "series.csv");
    pieces_.write(dir_ / "pieces.csv");
    write_file_atomic(dir_ / "log.txt", log_);
    last_flush_ = Clock::now();
    flush_every_ = std::max<Clock::duration>(std::chrono::seconds(10), 500 * (last_flush_ - t0));
  }

  void finish() {
    log_peaks();
    const auto& W = sim_.walls();
    summary_.steps = sim_.step_index();
    summary_.sigma3_piece_mean_start = table2_start_.mean;
    summary_.sigma3_piece_std_start = table2_start_.std;
    summary_.sigma3_piece_mean_end = table2_end_.mean;
    summary_.sigma3_piece_std_end = table2_end_.std;
    std::vector<std::string> events;
    if constexpr (Dim == 2) {
      if (const auto* chain = dynamic_cast<const FlexibleChain*>(lateral_)) {
        summary_.bulge = chain->bulge(W);
        summary_.active_pieces = static_cast<std::size_t>(chain->active_segments());
        events = chain->events;
      }
    } else {
      if (const auto* mesh = dynamic_cast<const FlexibleMesh*>(lateral_)) {
        summary_.bulge = mesh->max_min_radial_displacement(W);
        events = mesh->events;
      }
    }
    for (const auto& e : events) log_ += "boundary: " + e + "\n";
    log_ += fmt::format("servo clamp active on {} steps (lateral), {} steps (platens)\n", lateral_->clamped_steps,
                        platens_->clamped_steps);
    if constexpr (Dim == 3) {
      if (const auto* mesh = dynamic_cast<const FlexibleMesh*>(lateral_)) {
        if (mesh->guarded_steps > 0) log_ += fmt::format("overlap guard held {} node-steps\n", mesh->guarded_steps);
        if (mesh->offset_limited_steps > 0)
          log_ += fmt::format("node offset limit held {} node-steps\n", mesh->offset_limited_steps);
      }
    }
    const auto& pr = sim_.profile();
    for (std::size_t s = 0; s < static_cast<std::size_t>(Stage::Count); ++s)
      log_ += fmt::format("profile: {:<10} {:.3f} s\n", kStageNames[s], pr.seconds(static_cast<Stage>(s)));
    log_ += fmt::format("profile: of forces, particle pairs {:.3f} s, particle-wall {:.3f} s{}\n",
                        sim_.contacts().stats().pair_seconds, sim_.contacts().stats().wall_row_seconds,
                        resolve_threads(sim_.settings().threads) > 1 ? " (thread 0's rows)" : "");
    log_ += fmt::format("profile: of detect, {} neighbour list rebuilds and {} patches {:.3f} s\n",
                        sim_.contacts().stats().rebuilds, sim_.contacts().stats().patches,
                        sim_.contacts().stats().rebuild_seconds);
    JsonObject j;
    j.set("flexdem_version", FLEXDEM_VERSION)
        .set("dimension", Dim)
        .set("boundary", boundary_name(spec_.boundary))
        .set("n_particles", sim_.particles().n_local)
        .set("sigma3_target", spec_.sigma3)
        .set("sigma3_mean_shear", summary_.sigma3_mean_shear)
        .set("sigma3_mean_error", summary_.sigma3_mean_shear / spec_.sigma3 - 1.0)
        .set("sigma3_piece_mean_start", summary_.sigma3_piece_mean_start)
        .set("sigma3_piece_std_start", summary_.sigma3_piece_std_start)
        .set("sigma3_piece_mean_end", summary_.sigma3_piece_mean_end)
        .set("sigma3_piece_std_end", summary_.sigma3_piece_std_end)
        .set("peak_q", summary_.peak_q)
        .set("axial_strain_at_peak", summary_.axial_strain_at_peak)
        .set("final_axial_strain", axial_strain())
        .set("final_volumetric_strain", summary_.final_volumetric_strain)
        .set("escaped_particles", summary_.escaped_particles)
        .set("folded_pieces_max", summary_.folded_pieces_max)
        .set("beyond_wall_max", summary_.beyond_wall_max)
        .set("steps", summary_.steps)
        .set("shear_steps", summary_.shear_steps)
        .set("seconds_per_10k_steps", summary_.seconds_per_10k_steps)
        .set("pair_seconds_per_10k_steps", summary_.pair_seconds_per_10k_steps)
        .set("wall_row_seconds_per_10k_steps", summary_.wall_row_seconds_per_10k_steps)
        .set("inertial_number_max", summary_.inertial_number_max)
        .set("porosity_after_consolidation", summary_.porosity_after_consolidation)
        .set("consolidation_converged", consolidated_)
        .set("reequilibration_converged", summary_.reequilibrated)
        .set("boundary_bulge", summary_.bulge)
        .set("layers", spec_.layers)
        .set("nodes_per_ring", spec_.nodes_per_ring)
        .set("wsa_stabilised", spec_.wsa_stabilised)
        .set("wsa_node_offset", spec_.wsa_node_offset)
        .set("dt", sim_.dt())
        .set("rmin", rmin_)
        .set("d50", d50_)
        .set("strain_rate", strain_rate_)
        .set("servo_clamped_steps", lateral_->clamped_steps)
        .set("wall_seconds", std::chrono::duration<double>(Clock::now() - t_start_).count());
    write_file_atomic(dir_ / "summary.json", j.str());
    write_file_atomic(dir_ / "summary.txt",
                      fmt::format("flexdem {} {}D {} boundary, {} particles, sigma3 = {:.6g} kPa\n"
                                  "  sigma3 during shear      {:10.4f} kPa  (error {:+.4f} %)\n"
                                  "  pieces at  0% strain     {:10.4f} +- {:.4f} kPa\n"
                                  "  pieces at end            {:10.4f} +- {:.4f} kPa\n"
                                  "  peak q                   {:10.4f} kPa at axial strain {:.4f}\n"
                                  "  final volumetric strain  {:10.6f}\n"
                                  "  escaped particles        {:10d}  (centres past a wall but held by it: {})\n"
                                  "  boundary bulge           {:10.4g} m  (folded pieces, most at once: {})\n"
                                  "  steps                    {:10d}  ({:.3f} s per 10,000 steps in shear)\n"
                                  "  max inertial number      {:10.3g}\n",
                                  FLEXDEM_VERSION, Dim, boundary_name(spec_.boundary), sim_.particles().n_local,
                                  spec_.sigma3 / 1e3, summary_.sigma3_mean_shear / 1e3,
                                  100.0 * (summary_.sigma3_mean_shear / spec_.sigma3 - 1.0),
                                  summary_.sigma3_piece_mean_start / 1e3, summary_.sigma3_piece_std_start / 1e3,
                                  summary_.sigma3_piece_mean_end / 1e3, summary_.sigma3_piece_std_end / 1e3,
                                  summary_.peak_q / 1e3, summary_.axial_strain_at_peak,
                                  summary_.final_volumetric_strain, summary_.escaped_particles, summary_.beyond_wall_max,
                                  summary_.bulge, summary_.folded_pieces_max, summary_.steps,
                                  summary_.seconds_per_10k_steps, summary_.inertial_number_max));
    flush();
  }

  const CompressionSpec& spec_;
  fs::path dir_;
  ProgressFn progress_;
  Simulation<Dim> sim_;
  PlatenIds<Dim> platen_ids_;
  Platens<Dim>* platens_ = nullptr;
  RigidLateral<Dim>* rigid_ = nullptr;
  LateralBoundary<Dim>* lateral_ = nullptr;
  double strain_rate_ = 0.0;
  double rmin_ = 0.0, d50_ = 0.0, h0_ = 0.0, v0_ = 0.0, last_worst_ = 0.0;
  bool consolidated_ = false;
  RunOptions opt_;
  std::string escape_note_;
  std::uint64_t servo_bad_ = 0;
  double wall_height_ = 0.0;  // [m] platen gap when the walls were built
  StabilityPeaks peaks_;       // of the stage peaks_stage_
  StabilityBounds peak_bound_;
  std::string peaks_stage_;
  std::uint64_t series_cursor_ = 0, pieces_cursor_ = 0;
  bool checkpoint_due_ = false, checkpointed_ = false;
  double replace_position_ = 0.0, replace_left_ = 0.0;  // lateral walls at replacement [m]
  double sigma3_sum_ = 0.0, next_snapshot_ = 0.0, shear_seconds_ = 0.0, shear_pair_seconds_ = 0.0,
         shear_wall_row_seconds_ = 0.0;
  std::size_t sigma3_rows_ = 0;
  std::uint64_t shear_first_step_ = 0;
  std::vector<double> snapshot_times_;
  std::vector<std::string> snapshot_files_;
  std::size_t beyond_wall_ = 0;
  std::string stage_ = "prepare";
  std::string log_;
  CompressionSummary summary_;
  PieceStats table2_start_, table2_end_;
  CsvTable series_{{"step", "time", "stage", "axial_strain", "volumetric_strain", "sigma1", "sigma3", "q",
                    "coordination_number", "unbalanced_force_ratio", "inertial_number", "escaped",
                    "wall_seconds", "height", "volume", "porosity", "particle_contacts", "wall_contacts",
                    "beyond_wall"}};
  CsvTable pieces_{{"step", "axial_strain", "piece", "z_center", "pressure", "side", "in_contact"}};
  PvdCollection pvd_particles_, pvd_walls_;
  int snapshots_ = 0;
  Clock::time_point t_start_, last_flush_, last_checkpoint_;
  Clock::duration flush_every_ = std::chrono::seconds(10);  // (flush())
};

}  // namespace

RunResult run_compression_test(const CompressionSpec& spec, const fs::path& run_dir, const std::string& resolved_config,
                               const ProgressFn& progress, const RunOptions& options) {
  if (spec.dimension == 2) return Runner<2>(spec, run_dir, progress, options).run(resolved_config);
  if (spec.dimension == 3) return Runner<3>(spec, run_dir, progress, options).run(resolved_config);
  throw InputError(fmt::format("run.dimension = {} is not allowed: choose 2 or 3", spec.dimension));
}

void check_compression_spec(const CompressionSpec& spec) {
  if (spec.dimension == 2) return check_spec<2>(spec);
  if (spec.dimension == 3) return check_spec<3>(spec);
  throw InputError(fmt::format("run.dimension = {} is not allowed: choose 2 or 3", spec.dimension));
}

}  // namespace flexdem
