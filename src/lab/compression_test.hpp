#pragma once
// The biaxial (2D) and conventional triaxial compression (3D) test: one
// protocol over the dimension (SPEC section 3).
//
//   prepare      random cloud with reduced radii, radius expansion to the target
//                porosity inside rigid walls (optionally with lower friction)
//   consolidate  all walls servo-controlled to sigma3 until every wall is within
//                the tolerance and the unbalanced force ratio is below its limit
//   replace      (flexible boundaries) lateral walls replaced by the chain / mesh
//                at their current position, re-equilibrated with servoed platens
//   shear        platens at strain_rate * H0 / 2 each towards the centre, the
//                lateral boundary holding sigma3, to the target axial strain
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "boundary/lateral.hpp"
#include "contact/contact_law.hpp"

namespace flexdem {

enum class BoundaryKind { Rigid, Flexible, Wra, Wsa };
std::string_view boundary_name(BoundaryKind b);

struct CompressionSpec {
  int dimension = 2;
  // specimen
  std::size_t count = 1000;
  double porosity = 0.16;              // target after radius expansion
  double radius_ratio = 2.0;           // radii uniform in [rmin, ratio rmin]
  double height = 0.1;                 // [m]
  double width = 0.05;                 // [m] 2D width, 3D diameter
  double density = 2650.0;             // [kg/m^3]
  std::uint64_t seed = 1;
  double initial_radius_fraction = 0.7;
  double prep_friction = 0.0;          // friction during radius expansion
  std::uint64_t expansion_steps = 4000;
  std::filesystem::path specimen_in;   // reuse a saved consolidated specimen
  // contacts and motion
  ContactParams particle{.law = LawKind::RollingResistanceLinear, .kn = 1.2e8, .ks = 1.0e8, .friction = 0.2,
                         .rolling_friction = 0.31};
  ContactParams wall{.law = LawKind::RollingResistanceLinear, .kn = 1.2e7, .ks = 1.0e7, .friction = 0.2,
                     .rolling_friction = 0.0};
  double local_damping = 0.7;
  double density_scaling = 1.0;
  double dt = 0.0;                     // 0: automatic
  double dt_safety = 0.5;
  double skin_fraction = 0.5;          // Verlet skin / rmin
  double own_skin_factor = 2.0;        // ContactSettings::own_skin_factor (0: one skin for all)
  bool patch_lists = true;             // ContactSettings::patch_lists (false: every used-up skin a rebuild)
  // stress control
  double sigma3 = 2e5;                 // [Pa]
  double relaxation = 0.5;             // alpha_r
  bool clamp = true;
  double integral = 0.0;               // servo integral action per step (0: the paper's P servo)
  double tolerance = 0.005;            // |sigma - sigma3| / sigma3 on every wall
  double unbalanced_max = 5e-3;
  std::uint64_t max_consolidation_steps = 400000;
  std::uint64_t check_every = 200;
  // boundary
  BoundaryKind boundary = BoundaryKind::Flexible;
  int layers = 15;                     // N_l
  int nodes_per_ring = 30;             // N_p (3D)
  NodeWeights weights = NodeWeights::Constant;
  bool wsa_stabilised = true;          // WSA: node-normal projection + overlap guard (not in the paper)
  double wsa_overlap_guard = 1.0;      // WSA: of the particle radius (0 = off)
  double wsa_node_offset = 1.0;        // WSA: node radius within this many d50 of its neighbours' (0 = off)
  std::uint64_t reequilibrate_steps = 20000;  // at most, after replacement
  // shearing
  double strain_rate = 0.0;            // [1/s]; 0: from the inertial number
  double inertial_number = 1e-4;       // I = rate d50 sqrt(rho / sigma3) when strain_rate = 0
  double target_strain = 0.1;
  // output
  std::uint64_t output_every = 500;    // steps between series rows
  double snapshot_every = 0.01;        // axial strain between VTK snapshots (0: start and end)
  bool vtk = true;
  double checkpoint_seconds = 120.0;   // wall-clock seconds between checkpoints in shear (0: never)
  std::uint64_t checkpoint_steps = 0;  // or every this many steps (0: by time only)
  std::uint64_t stop_after_steps = 0;  // stop (with a checkpoint) after this step (0: run to the end)
  // instability detection (engine/stability.hpp), every stability_every steps
  std::uint64_t stability_every = 100;
  double max_overlap = 1.0;            // particle-particle overlap / smaller radius (0.56 at 2 MPa, coarse test)
  double max_wall_overlap = 4.0;       // particle-wall overlap / radius (a soft wall lets centres sink past it)
  double speed_factor = 20.0;          // speed bound = factor x the loading's velocity scale
  double servo_error = 0.5;            // shear: lateral pressure off sigma3 by this fraction ...
  std::uint64_t servo_checks = 10;     // ... at this many records in a row: the servo diverges
};

struct CompressionSummary {
  double sigma3_mean_shear = 0.0;
  double sigma3_piece_mean_start = 0.0, sigma3_piece_std_start = 0.0;
  double sigma3_piece_mean_end = 0.0, sigma3_piece_std_end = 0.0;
  double peak_q = 0.0, axial_strain_at_peak = 0.0;
  double final_volumetric_strain = 0.0;
  std::size_t escaped_particles = 0;   // centre outside the boundary and touching no wall (max over the run)
  std::size_t beyond_wall_max = 0;     // centre past a wall plane but still pushed back by it
  std::uint64_t steps = 0, shear_steps = 0;
  double seconds_per_10k_steps = 0.0;
  double pair_seconds_per_10k_steps = 0.0;  // of which the particle pairs (ContactStats::pair_seconds)
  double wall_row_seconds_per_10k_steps = 0.0;  // and the particle-wall contacts (wall_row_seconds)
  double inertial_number_max = 0.0;
  double porosity_after_consolidation = 0.0;
  double bulge = 0.0;                  // max - min outward displacement of the boundary nodes [m]
  std::size_t folded_pieces_max = 0;   // 3D mesh: triangles folded over their neighbours (max over the run)
  bool consolidated = false;           // every wall reached the tolerance
  bool reequilibrated = true;          // flexible: the same after the replacement (rigid: nothing to do)
  std::size_t active_pieces = 0;       // 2D chain: segments left at the end
};

/// How a call of run_compression_test ended (not a failure: those throw).
enum class RunEnd {
  Finished,     // summary.json written, checkpoints removed
  Stopped,      // run.stop_after_steps reached: checkpoint written
  Interrupted,  // the interrupt flag was raised (SIGINT/SIGTERM): checkpoint written if shearing
};

struct RunOptions {
  bool resume = false;  // continue from the run folder's last good checkpoint
  bool force = false;   // write into a folder that holds an earlier run (its outputs are removed first)
  /// Polled every step; non-zero (the signal number) asks the run to write a checkpoint at the
  /// next list rebuild and return RunEnd::Interrupted. Set from a signal handler.
  const std::atomic<int>* interrupt = nullptr;
};

struct RunResult {
  CompressionSummary summary;
  RunEnd end = RunEnd::Finished;
  bool checkpointed = false;  // a checkpoint to resume from was written
  std::uint64_t step = 0;     // the last step done
};

/// Receives progress: stage, axial strain, steps per second, fraction done of the stage.
using ProgressFn = std::function<void(std::string_view stage, double axial_strain, std::uint64_t step, double fraction)>;

/// Runs the whole test and writes the run folder (SPEC section 7).
/// `resolved_config` is written as config.toml. With `resume`, continues from the last good
/// checkpoint of run_dir (io/checkpoint_file.hpp; written every checkpoint_seconds or
/// checkpoint_steps during shearing, always at a list rebuild so that checkpoints do not change
/// the trajectory). Throws InputError for bad input (before anything is written), and
/// SimulationError when the run becomes unstable (after a final snapshot).
RunResult run_compression_test(const CompressionSpec& spec, const std::filesystem::path& run_dir,
                               const std::string& resolved_config, const ProgressFn& progress,
                               const RunOptions& options);
inline CompressionSummary run_compression_test(const CompressionSpec& spec, const std::filesystem::path& run_dir,
                                               const std::string& resolved_config, const ProgressFn& progress = {},
                                               bool resume = false) {
  return run_compression_test(spec, run_dir, resolved_config, progress, RunOptions{.resume = resume}).summary;
}

/// Bad input found before anything is written: InputError naming the key (a user dt above
/// the stable step, a missing specimen.file, particles too large for the specimen).
void check_compression_spec(const CompressionSpec& spec);

}  // namespace flexdem
