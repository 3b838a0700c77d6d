#pragma once
// Broad phase (cell grid + Verlet skin), contact lists with their history, and
// the force pass for particle-particle and particle-wall contacts.
//
// Lists are rebuilt only when the skin is used up: some particle moved more
// than its own skin, or particle plus wall motion exceeds theirs, or the walls
// changed topology. Every particle and wall node has a skin of its own, at
// least half the skin (ContactSettings::own_skin_factor): a pair is listed
// within r_i + r_j + s_i + s_j, a particle-piece pair within r_i + s_i + s_p
// (s_p: the largest of the piece's nodes', half the skin for a plane or a
// cylinder). History is keyed by particle identity (and piece id), so
// it survives rebuilds and reordering of the particle store; refresh() sorts
// the store into cell order at each rebuild (near in space, near in memory).
//
// Threads: the slots are split into equal contiguous blocks, one per thread.
// A thread evaluates the pairs its rows own and the wall contacts of its rows;
// forces on its own slots are added directly, on other slots into its halo
// buffer, which the owner of those slots adds after a barrier, in thread order;
// wall loads go to per-thread buffers summed in thread order. A thread done with
// its block early takes chunks of rows from the end of another's and evaluates
// their pairs (the kernel, the history); the owner still applies every force to
// the slots, in the order of its rows. So whichever thread evaluated a pair, the
// sums are the same: a run depends on the thread count only (the lists themselves
// do not depend on it), and the faster core takes more of the work.
// The pair pass evaluates its touching pairs simd::kWidth at a time
// (pair_kernel.hpp), every lane bit-identical to the scalar law.
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <limits>
#include <memory>
#include <algorithm>
#include <optional>
#include <utility>
#include <vector>

#include "contact/cell_grid.hpp"
#include "contact/contact_law.hpp"
#include "contact/geometry.hpp"
#include "contact/walls.hpp"
#include "core/aligned.hpp"
#include "core/parallel.hpp"
#include "core/types.hpp"
#include "particles/integrator.hpp"
#include "particles/particle_store.hpp"

namespace flexdem {

/// Periodic dimensions of the domain [lo, hi) (none by default). A pair across the seam is
/// listed once, with the image of the partner nearest the owner (a shift by the period,
/// fixed at each rebuild: minimum image resolved in the broad phase); its history is kept
/// by identity like any other. refresh() wraps the local centres back into [lo, hi) at
/// each rebuild (`reference` moves with them, so displacements stay continuous).
template <int Dim>
struct PeriodicBox {
  std::array<bool, Dim> periodic{};  // per dimension
  Vec<Dim> lo, hi;                   // [m]
  bool any() const {
    for (bool p : periodic)
      if (p) return true;
    return false;
  }
};

struct ContactSettings {
  double skin = 0.0;                  // [m] Verlet skin; 0: derived (0.2 rmin... set by the engine)
  ContactParams particle;             // particle-particle
  std::vector<ContactParams> wall{ContactParams{}};  // particle-wall, indexed by Piece::material
  bool spatial_sort = true;           // refresh(): local slots put in cell order at each rebuild
  // Skins of their own (0: half the skin for every particle and every wall). At each rebuild, a
  // particle gets this many times its displacement over the last lists' life as its own skin,
  // and a wall node the same of its own, each at least half of `skin` (for a particle at most
  // what the cell size leaves: half the skin plus rmax - r; for a node 2 skin). The few that
  // move far (a rattler in a corner, a membrane triangle that lost its particles) then no
  // longer end the lists' life for the many that barely move (ContactSystem, lists).
  double own_skin_factor = 2.0;
  // Patches (refresh() and step(); ContactSystem, lists): when only a few particles have used
  // up their skins (those past kPatchFrom of it: at most max(4, n / 400)), those few get
  // lists of their own from where they are, and the others keep theirs; wall nodes past their
  // skins get wider ones, and the particles near them rows of their own. The next rebuild of
  // all comes when the patched particles, their pairs or rows would pass a share of the lists,
  // the planes use up their part, or the radii grow. false: every used-up skin is a rebuild.
  bool patch_lists = true;
};

/// What ContactSystem::step spent, on thread 0 when threaded [s].
struct StepWork {
  double detect = 0.0;  // the skin check, and the rebuild when there was one
  double moving = 0.0;  // the particles' motion
};

/// Counts and sums of the last force pass.
struct ContactStats {
  std::size_t particle_contacts = 0;   // touching particle-particle contacts
  std::size_t wall_contacts = 0;       // touching particle-wall contacts (shared features once)
  std::size_t sliding = 0;             // contacts at the Coulomb limit
  double contact_force_sum = 0.0;      // [N] sum of |F| over touching contacts
  std::size_t rebuilds = 0;            // broad-phase rebuilds since the start
  std::size_t patches = 0;             // lists patched instead (ContactSettings::patch_lists) since the start
  double rebuild_seconds = 0.0;        // [s] wall-clock time spent in them (sorting and patches included)
  double pair_seconds = 0.0;           // [s] wall-clock time of the particle pairs in the force passes
                                       //     since the start (thread 0's rows when threaded, and
                                       //     the pairs of the patches, which thread 0 evaluates)
  double wall_row_seconds = 0.0;       // [s] the same for the particle-wall contacts (the triangles'
                                       //     planes of each pass included)
  std::size_t shared_chunks = 0;       // chunks of rows whose pairs a thread other than their owner
                                       //     evaluated, since the start (threaded passes)
};

template <int Dim>
class ContactSystem {
 public:
  using V = Vec<Dim>;

  explicit ContactSystem(ContactSettings settings) : settings_(std::move(settings)) {}

  /// Rebuilds the lists if the skin is used up. Returns true when it rebuilt.
  bool update(const ParticleStore<Dim>& particles, Walls<Dim>& walls);
  /// update() for the engine: when it rebuilds and settings().spatial_sort is on, the local
  /// slots are first put in cell order, so that particles near in space are near in memory
  /// (slots change; identities, history and the wall lists follow the particles).
  bool refresh(ParticleStore<Dim>& particles, Walls<Dim>& walls);
  /// Whether the next update() rebuilds: stale, walls changed, or the skin is used up.
  bool needs_rebuild(const ParticleStore<Dim>& particles, const Walls<Dim>& walls) const;
  /// Whether the next refresh() (or step()) rebuilds all lists, not a patch of a few particles'
  /// (ContactSettings::patch_lists): a checkpoint waits for one, as a resumed run rebuilds first.
  bool needs_full_rebuild(const ParticleStore<Dim>& particles, const Walls<Dim>& walls) const;
  /// Forces and moments of all touching contacts added to the particles,
  /// and the per-piece loads of the walls (cleared first).
  void compute_forces(ParticleStore<Dim>& particles, Walls<Dim>& walls, const StepContext& ctx);
  /// The same, the particles' forces and moments set to zero first (ParticleStore::clear_forces,
  /// done by each thread for its own slots).
  void compute_fresh_forces(ParticleStore<Dim>& particles, Walls<Dim>& walls, const StepContext& ctx);
  /// The contacts' part of a step: refresh(), then compute_forces_and_advance(), with the skin
  /// check in the pass's team of threads (one fork for the step while the lists hold; the same
  /// decision, and so the same results to the bit, as the two calls).
  StepWork step(ParticleStore<Dim>& particles, Walls<Dim>& walls, const StepContext& ctx,
                const IntegratorSettings<Dim>& motion);
  /// compute_fresh_forces, then the particles moved on by ctx.dt (advance_slots with `motion`)
  /// in the same team of threads, after the halo merge: no second fork. The motion of a particle
  /// does not depend on which thread moves it: the result is the two calls' to the bit.
  /// Whatever reads the particles must run before or after, not between: the step's
  /// controllers read the wall loads only. Returns the seconds thread 0 spent moving particles.
  double compute_forces_and_advance(ParticleStore<Dim>& particles, Walls<Dim>& walls, const StepContext& ctx,
                                    const IntegratorSettings<Dim>& motion);

  void request_rebuild() { stale_ = true; }
  /// Periodic dimensions from now on (the lists are rebuilt on the next update).
  void set_periodic(const PeriodicBox<Dim>& box) {
    periodic_ = box;
    grid_.set_periodic(box.periodic, box.lo, box.hi);
    stale_ = true;
  }
  const PeriodicBox<Dim>& periodic() const { return periodic_; }
  /// Contact part of the stress times the volume, sum over touching particle pairs of
  /// f_ij (x) (x_i - x_j) (f_ij: the force on i; through the seam with the partner's image),
  /// row-major Dim x Dim [N m]. The mean stress (compression positive) is trace / (Dim V).
  /// Forces of the last pass, branch vectors from the current positions.
  std::array<double, Dim * Dim> particle_virial(const ParticleStore<Dim>& p) const;
  /// Threads of the force passes and the displacement check (0: the OpenMP default). The
  /// result depends on the count only: reruns with the same count are bit-identical.
  void set_threads(int threads) { threads_ = threads; }
  /// Tests: `thread` sleeps this long at the start of every threaded force pass and of every
  /// rebuild's pair search, so that the others take its chunks (a run must not change by a bit).
  void delay_thread_for_testing(int thread, std::chrono::microseconds delay) { test_delay_ = {thread, delay}; }
  /// How many slots ahead of its rows the pass prefetches the partners' velocities, spins,
  /// forces and moments (0: not at all), found at each spatial sort. Tests: off with
  /// `disable_lead_for_testing` (a run must not change by a bit).
  std::size_t lead() const { return lead_; }
  void disable_lead_for_testing() { lead_enabled_ = false, lead_ = 0; }
  int threads() const { return threads_; }
  /// The last pass's counts (contact_force_sum computed on first use after a pass).
  const ContactStats& stats() const;
  const ContactSettings& settings() const { return settings_; }
  ContactSettings& settings() { return settings_; }
  double skin() const { return settings_.skin; }

  /// Candidate particle pairs currently listed (touching or within the skin).
  std::size_t candidate_pairs() const { return pair_j_.size(); }

  /// Visits every touching particle-particle contact: f(slot_i, slot_j, normal_force, history).
  template <class F>
  void for_each_particle_contact(const ParticleStore<Dim>& p, F&& f) const {
    for (std::size_t e = 0; e < pair_j_.size(); ++e)  // (the rows in order, then the patches' pairs)
      if (pair_fn_[e] > 0.0) f(std::size_t{pair_i_[e]}, pair_j_[e], pair_fn_[e], pair_history(e));
    (void)p;
  }
  /// Visits every touching particle-wall contact: f(slot, piece, contact_point, normal_force).
  template <class F>
  void for_each_wall_contact(F&& f) const {
    for (const auto* rows : {&wall_rows_, &patched_rows_})  // (in slot order, then the patches' rows)
      for (const WallRow& row : *rows)
        for (std::uint32_t e = row.first; e < row.last; ++e)
          if (wall_fn_[e] > 0.0) f(std::size_t{row.slot}, wall_piece_[e], wall_point_[e], wall_fn_[e]);
  }
  /// Contact history of the particle pair with these ids, seen from a (the force on a), or
  /// nothing when not listed.
  std::optional<ContactHistory<Dim>> find_history(const ParticleStore<Dim>& p, ParticleId a, ParticleId b) const;

  /// Stored state for checkpoints: the lists with their history.
  struct Saved {
    // The last build's identity and position of each slot (the next build's own skins).
    std::vector<ParticleId> build_id;
    AlignedVector<V> build_position;  // (pos_at_build_'s storage: moved, not copied)
    std::vector<ParticleId> pair_a, pair_b;
    std::vector<ContactHistory<Dim>> pair_hist;
    std::vector<ParticleId> wall_particle;
    std::vector<PieceId> wall_piece;
    std::vector<ContactHistory<Dim>> wall_hist;
  };
  Saved save(const ParticleStore<Dim>& p) const;
  /// Restores history; the lists are rebuilt on the next update().
  void restore(Saved s) {
    row_id_ = std::move(s.build_id);
    pos_at_build_ = std::move(s.build_position);
    restored_ = std::move(s);
    has_restored_ = true;
    stale_ = true;
  }

 private:
  using R = Rot<Dim>;
  /// What one thread of a force pass counted.
  struct PassStats {
    std::size_t contacts = 0, sliding = 0;
    std::size_t shared_chunks = 0;  // chunks of another thread's rows evaluated
  };
  /// One thread's share of the particle pass: its rows, forces on its own slots written
  /// directly, on other slots into its buffer (halo, combined afterwards in thread order).
  struct Halo {
    static constexpr std::size_t kChunk = 64;  // slots per flag of `touched`
    // Written only in the chunks a pass touches (its pages resident only there).
    UntouchedArray<V> force;
    UntouchedArray<R> moment;
    std::vector<std::uint8_t> touched;  // per chunk of slots: written in this pass (only those are read)

    /// -f and m to slot j's entries. A chunk is zeroed by its first write of the pass, not by
    /// the thread that reads it: that one then only reads the lines the writer's core holds
    /// (zeroing them after the read sent every line across and back: 3D periodic peer case
    /// at 2 threads, the merge took 30-46 us of a 1.1 ms pass).
    FLEXDEM_INLINE void add(std::size_t j, const V& f, const R& m) {
      std::uint8_t& written = touched[j / kChunk];
      if (!written) {
        const std::size_t first = j - j % kChunk, last = std::min(force.size(), first + kChunk);
        std::fill(force.data() + first, force.data() + last, V{});
        std::fill(moment.data() + first, moment.data() + last, R{});
        written = 1;
      }
      force[j] -= f;
      moment[j] += m;
    }
  };

  /// Work sharing of a threaded pass (ChunkShares): chunks of kChunkRows rows (in-process A/B
  /// at 2 threads against 128: force pass -1.0% to -2.2% 3D periodic, -2.5% to -2.9% 2D, -3.6%
  /// on the 3D WRA preset; 1024 no different from 512).
  static constexpr std::size_t kChunkRows = 512;
  /// Touching pairs of a chunk evaluated by another thread than its owner: what the owner
  /// adds to the forces and moments (in pair order; history and counts are written by the
  /// thread that evaluated them).
  struct StolenBatch {
    static constexpr int B = 64;
    int count = 0;
    std::uint32_t i[B], j[B];
    alignas(64) double force[Dim][B];
    alignas(64) double moment_i[kRotDim<Dim>][B];
    alignas(64) double moment_j[kRotDim<Dim>][B];
    StolenBatch* next = nullptr;
  };
  /// One thread's batches for the chunks it took (reused from pass to pass; the objects
  /// never move, so the owner reads them through their pointers while more are added).
  struct alignas(64) StolenPool {  // (a line of its own: the threads take batches side by side)
    std::vector<std::unique_ptr<StolenBatch>> batches;
    std::size_t used = 0;
    StolenBatch* take() {
      if (used == batches.size()) batches.push_back(std::make_unique<StolenBatch>());
      StolenBatch* b = batches[used++].get();
      b->next = nullptr;
      return b;
    }
  };
  /// Where a taken chunk's batches go.
  struct StolenList {
    StolenPool* pool = nullptr;
    StolenBatch *head = nullptr, *tail = nullptr;
    StolenBatch* append() {
      StolenBatch* b = pool->take();
      (tail ? tail->next : head) = b;
      tail = b;
      return b;
    }
  };
  struct alignas(64) Chunk {
    std::atomic<std::uint64_t> ready{0};  // the pass (epoch) whose batches `head` holds
    StolenBatch* head = nullptr;
  };

  ContactHistory<Dim> pair_history(std::size_t e) const { return {pair_shear_[e], pair_roll_[e]}; }
  void rebuild(const ParticleStore<Dim>& particles, Walls<Dim>& walls, bool grid_built);
  /// refresh() once the check has said so: centres wrapped, slots sorted, lists rebuilt.
  void refresh_now(ParticleStore<Dim>& particles, Walls<Dim>& walls);
  /// The lists cannot be used whatever the displacements: stale, the walls' topology changed, slots added.
  bool lists_invalid(const ParticleStore<Dim>& particles, const Walls<Dim>& walls) const;
  /// The largest squared displacement since the build, over the own skin and times half the
  /// skin (skin_weight_), and the largest radius growth, over `items`, into d2 and grown.
  void skin_extent(const ParticleStore<Dim>& particles, SlotRange items, double& d2, double& grown) const;
  /// Whether those (over all slots) use up the skins, with the walls' motion.
  bool skin_used_up(double d2max, double grown, const Walls<Dim>& walls) const;
  /// The own skins of the next lists (reach_, skin_weight_, node_skin_), from the motion
  /// since the last build; old_of: each slot's row then (or old_rows).
  void own_skins(const ParticleStore<Dim>& particles, const Walls<Dim>& walls, const std::vector<std::uint32_t>& old_of,
                 std::size_t old_rows);
  struct PassTimes {
    double checking = 0.0, moving = 0.0;  // thread 0's [s]
    bool checked_stale = false;           // the check found the skin used up: nothing else done
  };
  /// The pass; with `motion`, the team then moves the particles. With `check` (step() only: a
  /// team of several threads and lists that are valid), the skin check first, in the team; if
  /// the skin is used up, nothing else is done.
  PassTimes force_pass(ParticleStore<Dim>& particles, Walls<Dim>& walls, const StepContext& ctx, bool clear,
                       const IntegratorSettings<Dim>* motion = nullptr, bool check = false);
  void sort_slots(ParticleStore<Dim>& particles);
  // Rows per block of the pair and wall passes (force_pass, one thread). In-process A/B against
  // 512, late 3D window (steps alternating in pairs): the step -0.75% rigid, -1.0% to -1.1% WRA,
  // -1.15% WSA (the membrane's rows -1.8% to -3.8%: its planes, loads and code are read again
  // after each block of pairs); 2D -0.2%. 2,048 and 8,192 gave less; 16,384 made the rigid
  // cylinder's rows 3% dearer (a block's particles no longer in the 1 MB L2).
  static constexpr std::size_t kFusedRows = 4096;
  /// Pairs of rows `rows`; a partner outside `own` (the thread's block) goes to the halo.
  /// Deferred: the forces and moments are not applied but stored in `out`, for the owner of
  /// the rows to apply with apply_stolen().
  /// (`entries`: the pairs [first, last), all of a range of rows or the patches'.)
  template <bool Rolling, bool Damping, bool Periodic, bool Deferred>
  void particle_rows(ParticleStore<Dim>& P, double dt, SlotRange entries, SlotRange own, Halo* halo, PassStats& st,
                     StolenList* out);
  /// The forces and moments of a chunk's stored batches, added as particle_rows would have.
  static void apply_stolen(ParticleStore<Dim>& P, const StolenBatch* b, SlotRange own, Halo* halo);
  struct WallRow;
  /// The wall contacts of the rows [first, last) (of wall_rows_ or patched_rows_).
  void wall_rows(ParticleStore<Dim>& P, Walls<Dim>& W, double dt, WallRow* first, WallRow* last,
                 PieceLoad<Dim>* loads, PassStats& st);
  /// What a patch does: the particles it gives lists of their own, the wall nodes whose own
  /// skins it widens (each with its new skin).
  struct PatchPlan {
    std::vector<std::uint32_t> slots;
    std::vector<std::pair<NodeId, double>> nodes;
    std::vector<std::uint32_t> rows;  // the others whose wall rows gain a piece of a widened node
  };
  /// The patch that would renew the lists now (ContactSettings::patch_lists), into `plan`;
  /// false: the lists must be rebuilt (or nothing is used up).
  bool plan_patch(const ParticleStore<Dim>& particles, const Walls<Dim>& walls, PatchPlan& plan) const;
  /// Gives the particles of the plan lists of their own from where they are (their pairs not
  /// listed yet appended after the rows, extra_begin_ on; their own skins and anchors new), and
  /// the nodes their new skins; the wall rows of those particles and of the plan's rows are
  /// replaced by rows of patched_rows_ (entries after the CSR's).
  void patch(const ParticleStore<Dim>& particles, const Walls<Dim>& walls, const PatchPlan& plan);
  /// Slot i's wall row: its patched row, or the build's (nullptr: none).
  const WallRow* row_of(std::uint32_t i) const;
  WallRow* row_of(std::uint32_t i) { return const_cast<WallRow*>(std::as_const(*this).row_of(i)); }
  /// A mesh piece's box, skin (the largest of its nodes' in `skins`, by node id) and motion since
  /// the build (its nodes' largest displacement): what a patch's searches read.
  struct MeshBox {
    PieceId piece;
    V lo, hi;
    double skin, moved;
  };
  static MeshBox mesh_box(const Walls<Dim>& walls, PieceId p, const std::vector<double>& skins);
  /// plan_patch(), patch() and recertify(), timed with the rebuilds; false: nothing patched.
  bool try_patch(const ParticleStore<Dim>& particles, Walls<Dim>& walls);
  /// The mesh entries' gaps and the meshed rows' least found again from where the particles and
  /// the pieces are now (Walls::reset_certificates): after a patch, as a long life of the lists
  /// would otherwise leave the certificate of wall_rows (gaps less the motion since the build)
  /// skipping less and less.
  void recertify(const ParticleStore<Dim>& particles, Walls<Dim>& walls);
  /// A meshed row's gaps from each entry's squared centre-piece distance and whether that is to
  /// its face, nearest(e) (a NearPiece; the centre row.x0, the radius row.r0), its least, and the
  /// histories of entries clear of their pieces.
  template <class Nearest>
  void certify(WallRow& row, const Walls<Dim>& walls, Nearest&& nearest);
  /// The row's HeldCertificates (3D), from row.x0 and the nodes where they are now; face[e -
  /// row.first]: entry e's closest point is in its face (then it holds no certificate).
  void certify_held(const WallRow& row, const Walls<Dim>& walls, const std::uint8_t* face);
  // A patch takes the particles past this share of their own skin (a used-up skin is 1)...
  static constexpr double kPatchFrom = 0.5;
  // The pass's lead (particle_rows): this many slots past the stencil's reach, and only where
  // that reach is at least kLeadFrom slots (3D: a cell layer of some 4,000 spheres, about 1 MB
  // of what the pass reads of them; below, they are still in L2 when the pass gets there).
  static constexpr std::size_t kLeadMargin = 128, kLeadFrom = 4096;

  ContactSettings settings_;
  mutable ContactStats stats_;
  mutable bool force_sum_stale_ = false;
  bool force_sum_of_previous_ = false;  // the stale sum is of previous_'s lists (see rebuild())
  CellGrid<Dim> grid_;
  // The slots from a row to the farthest partners its pass reads for the first time (the cell
  // layer above, as sorted at the last sort_slots; 0: not prefetched, see particle_rows).
  std::size_t lead_ = 0;
  bool lead_enabled_ = true;
  bool stale_ = true;
  int threads_ = 0;

  // Particle pairs, CSR by the slot of the owner (the lower slot of the two), rows by partner id.
  // On AlignedVector, as the particles' fields: in huge pages at a million particles (see
  // core/aligned.hpp for what that was measured to give).
  AlignedVector<std::uint32_t> pair_start_;
  AlignedVector<std::uint32_t> pair_j_;
  // The history of each pair in two arrays: a pass of a law without rolling resistance reads
  // and writes only the shear forces (half the history's bytes).
  AlignedVector<V> pair_shear_;
  AlignedVector<R> pair_roll_;
  AlignedVector<double> pair_fn_;             // normal force of the last pass, 0: not touching
                                            // (non-zero wherever the history is)
  AlignedVector<ParticleId> pair_jid_;        // partner identities, for the history transfer
  AlignedVector<std::uint32_t> pair_i_;       // owner slot of each pair (the pass runs flat)
  AlignedVector<std::uint8_t> pair_img_;      // periodic only: image code of the partner (CellGrid)
  PeriodicBox<Dim> periodic_;
  std::array<V, kImageCodes<Dim>> image_shift_{};  // [m] per image code

  // Particle-wall candidates, CSR by particle slot, each row in NearPiece::order (its faces first).
  std::vector<std::uint32_t> wall_start_;
  std::vector<PieceId> wall_piece_;
  std::vector<ContactHistory<Dim>> wall_hist_;
  std::vector<double> wall_fn_;    // normal force of the last pass, 0: not touching (non-zero
                                   // wherever the history is: the rebuild carries both)
  std::vector<V> wall_point_;      // contact point of the last pass
  // Per entry of a mesh piece (segment, triangle): how far the sphere was from touching it at
  // the build (distance of the centre minus the radius), -inf for other pieces. The distance
  // moves by no more than the centre's displacement plus the nodes' (the piece's points are
  // convex combinations of its nodes), so while those and the growth of the radius add up to
  // less, the entry cannot touch and the pass skips it.
  std::vector<double> wall_gap_;
  // Per entry of a triangle (3D): a certificate that the entry touches nothing the pass would
  // apply, found with the gaps (certify). The centre projected past the line of one edge only
  // of the entry's triangle, onto the interior of the triangle across that edge, itself an
  // entry of the row (`across`). Then the entry's closest point is on that edge, which the
  // other triangle holds: were it touching, a face contact there holds it (dropped), and
  // were that not touching, neither is this. Both projections keep their sides while the
  // centre's displacement plus `k` times the larger of the two pieces' motions is below
  // `margin` (-inf: no certificate).
  struct HeldCertificate {
    double margin = -std::numeric_limits<double>::infinity();
    float k = 0.0f;
    PieceId across = 0;
  };
  std::vector<HeldCertificate> wall_held_;
  struct WallRow {
    std::uint32_t slot, first, last;  // a slot with candidates and its entries [first, last)
    bool meshed;                      // some of them segments or triangles
    V x0{};                           // meshed: the centre and the radius at the build (wall_gap_),
    double r0 = 0.0;                  //   here to be read in row order, not gathered from the slot
    // Meshed: the least wall_gap_ of the row's entries (-inf with an entry of another kind):
    // while the centre, its growth and the walls' motion have not used it up, no entry touches.
    double min_gap = -std::numeric_limits<double>::infinity();
    // Meshed: past the last entry with a history (the entries are in order of their gaps,
    // certify()): from there on the first entry that the walls' largest motion cannot close
    // ends the row in the pass. Past `first`: some entry holds a history (it touched when the
    // pass last evaluated the row), and the row is not skipped whole however large its gaps.
    std::uint32_t live_end = 0;
  };
  std::vector<WallRow> wall_rows_;  // ascending slots (read in order: no miss on wall_start_)

  // Patches since the last build (plan_patch, patch). A patched particle's pairs not in the rows
  // are appended to the pair arrays from extra_begin_ on (owner pair_i_, the lower slot; found
  // by identities in extra_index_); its wall row is emptied (first = last, histories moved)
  // and a row of its own appended to patched_rows_, whose entries follow the CSR's. The pass
  // evaluates both after the rows, on one thread.
  std::uint32_t extra_begin_ = 0;
  using PairIds = std::pair<ParticleId, ParticleId>;  // (lower identity, higher)
  using ExtraIndex = std::vector<std::pair<PairIds, std::uint32_t>>;  // sorted: the appended pairs' entries
  ExtraIndex extra_index_;
  /// Where `key` is, or would go, in an ExtraIndex.
  static ExtraIndex::const_iterator extra_at(const ExtraIndex& index, const PairIds& key) {
    return std::lower_bound(index.begin(), index.end(), key, [](const auto& x, const PairIds& k) { return x.first < k; });
  }
  std::vector<WallRow> patched_rows_;
  std::vector<std::int32_t> patched_row_of_;  // per slot: its row in patched_rows_, -1: none
  std::vector<std::uint8_t> patched_;         // per slot: patched since the build
  std::vector<std::uint32_t> patched_slots_;  // those slots
  PatchPlan patch_plan_;                      // try_patch()'s

  AlignedVector<V> pos_at_build_;
  AlignedVector<double> radius_at_build_;
  // Own skins (ContactSettings::own_skin_factor), set at each build. A particle that has moved
  // d has used up d s_half / s_i of half the skin, so the check takes the largest of
  // |x - x_build|^2 (s_half / s_i)^2: one multiplication more per particle, and the rule of
  // one skin for all (skin_used_up) then holds for the pairs as it stands.
  std::vector<double> reach_;        // radius plus own skin, per slot (the build's)
  AlignedVector<double> skin_weight_;  // (s_half / s_i)^2, per slot
  std::vector<double> node_skin_;    // per node id: its own skin [m]
  std::vector<ParticleId> row_id_;          // identity of each row (slot) at the last build
  std::vector<std::uint32_t> moved_from_;   // refresh(): old slot of each slot, empty: unmoved
  std::uint64_t walls_version_ = ~std::uint64_t{0};

  // The lists before the last rebuild (rebuild() builds the next ones in their buffers), and the
  // scratch of the broad phase: kept to keep their capacity.
  struct Lists {
    AlignedVector<std::uint32_t> pair_start;
    std::vector<std::uint32_t> wall_start;
    AlignedVector<ParticleId> pair_jid;
    std::vector<ParticleId> row_id;
    std::vector<PieceId> wall_piece;
    AlignedVector<V> pair_shear;
    AlignedVector<R> pair_roll;
    std::vector<ContactHistory<Dim>> wall_hist;
    AlignedVector<double> pair_fn;
    std::vector<double> wall_fn;
    std::vector<V> wall_point;
    ExtraIndex extra_index;  // the patches' (see extra_begin_)
    std::vector<WallRow> patched_rows;
    std::vector<std::int32_t> patched_row_of;
  };
  Lists previous_;
  struct Found {
    std::uint32_t i, j;
    int image;  // of j, seen from i
  };
  std::vector<std::vector<Found>> found_;                    // per thread
  std::vector<std::vector<std::uint32_t>> row_count_;        // per thread: its pairs per row, then its place in each
  ChunkShares build_shares_;                                 // rebuild()'s
  // A particle's candidate piece and, for a mesh piece, the squared distance of its centre
  // from the piece at the build (the search finds it; the gap is its root less the radius).
  struct NearPiece {
    PieceId piece = 0;
    double distance2 = 0.0;
    bool face = false;  // a triangle (segment) whose closest point to the centre is in its face
    /// A row's order at the build: its face entries first, then the rest, each by piece; a
    /// meshed row is then put in order of its gaps (certify(), which keeps the face a particle
    /// rests on first: wall_rows clears an entry past an edge that a face contact applied before
    /// it holds at once, and ends the row where no wall can have closed the gaps that follow).
    std::uint64_t order() const { return (std::uint64_t{face ? 0u : 1u} << 32) | piece; }
  };
  std::vector<std::pair<std::uint32_t, NearPiece>> near_;      // particle-wall candidates
  std::vector<std::vector<std::pair<std::uint32_t, NearPiece>>> near_by_thread_;  // their parts, per thread
  std::vector<NearPiece> near_rows_;                           // the candidates row by row
  std::vector<std::uint8_t> row_face_;                         // certify(): its row's face flags
  std::vector<std::uint32_t> row_order_;                       // certify(): its row's entries by gap
  std::vector<double> sort_scratch_;                         // sort_slots(): one array before

  // The plane of each triangle piece in this force pass (Walls::face_planes(), by piece; 3D):
  // wall_rows culls the candidates farther from it than their radius, takes the one-sided test
  // from it, finds a centre above the face's interior from its barycentric weights without the
  // general closest-point routine, and culls one past an edge's line by more than its radius.
  using FacePlane = flexdem::FacePlane<Dim>;
  const FacePlane* face_ = nullptr;

  // Per-thread scratch of the force passes (a halo chunk holds data only where its flag is set).
  std::vector<Halo> halo_;
  std::vector<std::vector<PieceLoad<Dim>>> thread_loads_;
  ChunkShares shares_;
  mutable ChunkShares check_shares_;  // needs_rebuild()'s
  ChunkShares motion_shares_;        // compute_forces_and_advance()'s motion
  struct alignas(64) Extent {
    double d2 = 0.0, grown = 0.0;
  };
  std::vector<Extent> extent_;       // step()'s check in the pass: per thread
  std::vector<Chunk> chunks_;        // every thread's chunks, block after block (ChunkShares::index)
  std::vector<StolenPool> stolen_;   // per thread
  std::uint64_t epoch_ = 0;          // force passes so far (Chunk::ready)
  std::pair<int, std::chrono::microseconds> test_delay_{-1, {}};

  Saved restored_;
  bool has_restored_ = false;
};

extern template class ContactSystem<2>;
extern template class ContactSystem<3>;

}  // namespace flexdem
