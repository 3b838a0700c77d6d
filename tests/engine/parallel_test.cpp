// Threads: a run depends on the thread count only (bit-identical reruns), and 1 and 2
// threads agree to roundoff. The packing is large enough for the passes to split
// (kParallelMin slots) and sees many rebuilds, hence spatial sorts.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <random>
#include <thread>

#include "core/parallel.hpp"
#include "engine/simulation.hpp"
#include "lab/generate.hpp"

namespace flexdem {
namespace {

struct Run {
  std::vector<ParticleId> id;
  std::vector<double> state;  // positions, velocities and spins by identity
  double side = 0.0;
  std::size_t rebuilds = 0, contacts = 0, shared_chunks = 0;
  double force_sum = 0.0;
};

/// A cloud squeezed between approaching platens inside a box, with rolling resistance and
/// local damping, so that every pass (pairs, walls, integrator, broad phase) has work.
/// delayed: this thread sleeps at the start of every force pass (-1: none), so that the other
/// takes its rows. separate: the step's parts called one by one (the forces, then
/// advance_particles), not Simulation::step (which moves the particles in the pass's team).
template <int Dim>
Run squeeze(int threads, std::size_t steps, int delayed = -1, bool separate = false) {
  SimulationSettings<Dim> s;
  s.contact.particle = ContactParams{.kn = 1e4, .ks = 8e3, .friction = 0.3, .rolling_friction = 0.31};
  s.contact.wall = {ContactParams{.kn = 1e4, .ks = 8e3, .friction = 0.3}};
  s.motion.local_damping = 0.3;
  s.threads = threads;
  Simulation<Dim> sim(s);
  if (delayed >= 0) sim.contacts().delay_thread_for_testing(delayed, std::chrono::microseconds(1500));
  const std::size_t n = kParallelMin + 200;
  const double side = Dim == 2 ? 1.9 : 0.47;
  Region<Dim> box;
  for (int d = 0; d < Dim; ++d) box.hi[d] = side;
  const auto cloud = generate_cloud(box, GenerateSpec{.count = n, .rmin = 0.01, .ratio = 2.0, .seed = 5});
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 0.5);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    sim.particles().add(i, cloud[i].centre, cloud[i].radius, 2650.0);
    for (int d = 0; d < Dim; ++d) sim.particles().velocity[i][d] = g(rng);
  }
  for (int d = 0; d < Dim; ++d) {
    Plane<Dim> a, b;
    a.normal[d] = 1.0;
    b.normal[d] = -1.0;
    b.point[d] = side;
    if (d == Dim - 1) {
      a.velocity[d] = 0.2;
      b.velocity[d] = -0.2;
    }
    sim.walls().add_plane(a);
    sim.walls().add_plane(b);
  }
  if (separate) {
    sim.initialize();
    for (std::size_t k = 0; k < steps; ++k) {
      const StepContext ctx{.dt = sim.dt(), .index = k, .time = static_cast<double>(k) * sim.dt()};
      sim.contacts().refresh(sim.particles(), sim.walls());
      sim.contacts().compute_fresh_forces(sim.particles(), sim.walls(), ctx);
      advance_particles(sim.particles(), s.motion, sim.dt(), threads);
      sim.walls().advance(sim.dt());
    }
  } else {
    sim.run(steps);
  }
  Run r;
  const auto& p = sim.particles();
  r.side = side;
  r.id.assign(p.id.begin(), p.id.end());
  r.state.assign(p.size() * (2 * Dim + kRotDim<Dim>), 0.0);
  const std::size_t stride = 2 * Dim + kRotDim<Dim>;
  for (std::size_t i = 0; i < p.size(); ++i) {
    double* out = &r.state[p.id[i] * stride];
    for (int d = 0; d < Dim; ++d) out[d] = p.position[i][d], out[Dim + d] = p.velocity[i][d];
    for (int d = 0; d < kRotDim<Dim>; ++d) out[2 * Dim + d] = p.omega[i][d];
  }
  r.rebuilds = sim.contacts().stats().rebuilds;
  r.contacts = sim.contacts().stats().particle_contacts + sim.contacts().stats().wall_contacts;
  r.force_sum = sim.contacts().stats().contact_force_sum;
  r.shared_chunks = sim.contacts().stats().shared_chunks;
  return r;
}

template <int Dim>
void two_threads_rerun_bit_identical() {
  const Run a = squeeze<Dim>(2, 150), b = squeeze<Dim>(2, 150);
  ASSERT_GT(a.rebuilds, 3u) << a.contacts;
  ASSERT_GT(a.contacts, 400u);
  ASSERT_EQ(a.state.size(), b.state.size());
  EXPECT_EQ(a.id, b.id);  // the same slot order (spatial sorting)
  EXPECT_EQ(std::memcmp(a.state.data(), b.state.data(), a.state.size() * sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(&a.force_sum, &b.force_sum, sizeof(double)), 0);
}
TEST(Threads, TwoThreadsRerunBitIdentical2D) { two_threads_rerun_bit_identical<2>(); }
TEST(Threads, TwoThreadsRerunBitIdentical3D) { two_threads_rerun_bit_identical<3>(); }

/// A thread done early evaluates chunks of the other's rows; the owner still applies their
/// forces in the order of its rows, so the run is the same to the bit whichever thread
/// evaluated what. One thread or the other is held back at every pass, so that the other
/// takes its chunks (fails if a taken chunk's forces are applied by the thread that
/// took it, out of the owner's order, or not at all). It is held back at every rebuild's
/// pair search too, so that the other finds the pairs of its cells: fails if a row's order
/// depends on which thread found which pair.
template <int Dim>
void chunks_taken_by_the_other_thread_change_no_bit() {
  const Run a = squeeze<Dim>(2, 120);
  for (int delayed : {0, 1}) {
    const Run b = squeeze<Dim>(2, 120, delayed);
    // Some chunks taken at least (how many depends on the scheduler: on a loaded machine the
    // other thread may not run while this one sleeps).
    EXPECT_GT(b.shared_chunks, 0u) << "delayed thread " << delayed;
    ASSERT_EQ(a.state.size(), b.state.size());
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(std::memcmp(a.state.data(), b.state.data(), a.state.size() * sizeof(double)), 0)
        << "delayed thread " << delayed;
    EXPECT_EQ(std::memcmp(&a.force_sum, &b.force_sum, sizeof(double)), 0);
  }
}
TEST(Threads, ChunksTakenByTheOtherThreadChangeNoBit2D) { chunks_taken_by_the_other_thread_change_no_bit<2>(); }
TEST(Threads, ChunksTakenByTheOtherThreadChangeNoBit3D) { chunks_taken_by_the_other_thread_change_no_bit<3>(); }

/// The step moves each thread's particles in the force pass's team, as soon as their forces
/// are final: the same bits as the forces and then advance_particles (fails if a slot moves
/// before the other threads' halo contributions reach it, or while a partner still reads it).
template <int Dim>
void forces_and_motion_in_one_team_match_the_two_calls() {
  for (int threads : {1, 2}) {
    const Run a = squeeze<Dim>(threads, 120), b = squeeze<Dim>(threads, 120, -1, true);
    ASSERT_GT(a.rebuilds, 3u);
    ASSERT_EQ(a.state.size(), b.state.size());
    EXPECT_EQ(a.id, b.id) << threads << " threads";
    EXPECT_EQ(std::memcmp(a.state.data(), b.state.data(), a.state.size() * sizeof(double)), 0) << threads << " threads";
    EXPECT_EQ(std::memcmp(&a.force_sum, &b.force_sum, sizeof(double)), 0) << threads << " threads";
  }
}
TEST(Threads, ForcesAndMotionInOneTeamMatchTheTwoCalls2D) { forces_and_motion_in_one_team_match_the_two_calls<2>(); }
TEST(Threads, ForcesAndMotionInOneTeamMatchTheTwoCalls3D) { forces_and_motion_in_one_team_match_the_two_calls<3>(); }

/// Work sharing. In a fixed order first: the owner of block 0 takes 5 chunks from the front,
/// another thread the rest from the back (last first), and then the owner gets none. Then with
/// the owners and the takers racing (one owner held back): every chunk of every block is taken
/// exactly once, and the chunks cover [0, n) without overlap; reset() makes all available again.
TEST(Threads, EveryChunkOfEveryBlockIsTakenExactlyOnce) {
  const std::size_t n = 100003;
  ChunkShares shares;
  shares.reset(n, 2, 97);
  ASSERT_GT(shares.chunks(0), 10u);
  std::size_t c = 0;
  for (std::size_t k = 0; k < 5; ++k) {
    ASSERT_TRUE(shares.take_front(0, c));
    EXPECT_EQ(c, k);
  }
  for (std::size_t k = shares.chunks(0); k-- > 5;) {
    ASSERT_TRUE(shares.take_back(0, c));
    EXPECT_EQ(c, k);
  }
  EXPECT_FALSE(shares.take_back(0, c));
  EXPECT_FALSE(shares.take_front(0, c));
  EXPECT_TRUE(shares.take_front(1, c));  // the other block untouched
  EXPECT_EQ(c, 0u);

  for (int round = 0; round < 3; ++round) {
    shares.reset(n, 2, 97);
    std::vector<int> taken(shares.total_chunks(), 0);
    FLEXDEM_OMP(parallel num_threads(2))
    {
      const int t = thread_index(), m = team_size();
      if (t == round % 2 && m == 2) std::this_thread::sleep_for(std::chrono::milliseconds(2));
      for (std::size_t k; shares.take_front(t, k);) taken[shares.index(t, k)] += 1;
      for (int d = 1; d < m; ++d)
        for (std::size_t k; shares.take_back((t + d) % m, k);) taken[shares.index((t + d) % m, k)] += 1;
      if (m == 1)  // no OpenMP: the second block by hand
        for (std::size_t k; shares.take_front(1, k);) taken[shares.index(1, k)] += 1;
    }
    for (std::size_t k = 0; k < taken.size(); ++k) ASSERT_EQ(taken[k], 1) << "chunk " << k;
    std::vector<int> covered(n, 0);
    for (int t = 0; t < 2; ++t)
      for (std::size_t k = 0; k < shares.chunks(t); ++k) {
        const SlotRange r = shares.items(t, k);
        ASSERT_LE(r.last - r.first, 97u);
        for (std::size_t i = r.first; i < r.last; ++i) covered[i] += 1;
      }
    for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(covered[i], 1) << "item " << i;
  }
}

template <int Dim>
void one_and_two_threads_agree() {
  const Run a = squeeze<Dim>(1, 150), b = squeeze<Dim>(2, 150);
  ASSERT_EQ(a.state.size(), b.state.size());
  EXPECT_EQ(a.rebuilds, b.rebuilds);
  EXPECT_EQ(a.contacts, b.contacts);
  const std::size_t stride = 2 * Dim + kRotDim<Dim>;
  double dx = 0.0, dv = 0.0, vmax = 0.0;
  for (std::size_t k = 0; k < a.state.size(); ++k) {
    const std::size_t c = k % stride;
    if (c < static_cast<std::size_t>(Dim)) {
      dx = std::max(dx, std::abs(a.state[k] - b.state[k]));
    } else if (c < static_cast<std::size_t>(2 * Dim)) {
      dv = std::max(dv, std::abs(a.state[k] - b.state[k]));
      vmax = std::max(vmax, std::abs(a.state[k]));
    }
  }
  EXPECT_LT(dx, 1e-9 * a.side) << "dv " << dv << " vmax " << vmax;
  EXPECT_LT(dv, 1e-9 * vmax);
  EXPECT_NEAR(a.force_sum, b.force_sum, 1e-9 * a.force_sum);
}
TEST(Threads, OneAndTwoThreadsAgreeToRoundoff2D) { one_and_two_threads_agree<2>(); }
TEST(Threads, OneAndTwoThreadsAgreeToRoundoff3D) { one_and_two_threads_agree<3>(); }

}  // namespace
}  // namespace flexdem
