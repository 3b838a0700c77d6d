// The particle pass's kernel (several contacts per vector) against the scalar law: the
// same numbers, bit for bit, in every lane.
#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "contact/contact_law.hpp"
#include "contact/pair_kernel.hpp"
#include "engine/simulation.hpp"

namespace flexdem {
namespace {

template <int Dim>
struct Body {
  Vec<Dim> x, v;
  Rot<Dim> w;
  double r = 0.0;
};

template <int Dim>
struct Result {
  Vec<Dim> force;
  Rot<Dim> moment_i, moment_j;
  ContactHistory<Dim> history;
  double normal_force = 0.0;
  bool sliding = false;
};

/// The scalar reference: the kinematics of the particle pass, then evaluate_contact.
template <int Dim>
Result<Dim> scalar(const ContactParams& p, const Body<Dim>& a, const Body<Dim>& b, ContactHistory<Dim> h,
                   double dt) {
  const Vec<Dim> d = b.x - a.x;
  const double rsum = a.r + b.r, dist = std::sqrt(norm2(d));
  const Vec<Dim> n = d / dist;
  const double overlap = rsum - dist;
  const Vec<Dim> ri = (a.r - 0.5 * overlap) * n, rj = -((b.r - 0.5 * overlap) * n);
  ContactKinematics<Dim> k;
  k.normal = n;
  k.overlap = overlap;
  k.rel_velocity = (b.v + cross(b.w, rj)) - (a.v + cross(a.w, ri));
  k.rel_omega = b.w - a.w;
  k.rbar = a.r * b.r / rsum;
  k.mass_eff = 1.5;
  const ContactForce<Dim> f = evaluate_contact(p, k, h, dt);
  return {f.force, cross(ri, f.force) + f.rolling_moment, cross(rj, -f.force) - f.rolling_moment, h,
          f.normal_force, f.sliding};
}

template <class T, int Dim, bool Rolling, bool Damping>
void kernel_lanes(const ContactParams& p, const Body<Dim>* a, const Body<Dim>* b, const ContactHistory<Dim>* h,
                  double dt, Result<Dim>* out) {
  constexpr int W = simd::lanes<T>, RD = kRotDim<Dim>;
  kernel::Pair<T, Dim> q;
  for (int c = 0; c < Dim; ++c) {
    q.xi.c[c] = simd::make<T>([&](int l) { return a[l].x[c]; });
    q.xj.c[c] = simd::make<T>([&](int l) { return b[l].x[c]; });
    q.vi.c[c] = simd::make<T>([&](int l) { return a[l].v[c]; });
    q.vj.c[c] = simd::make<T>([&](int l) { return b[l].v[c]; });
    q.shear.c[c] = simd::make<T>([&](int l) { return h[l].shear_force[c]; });
  }
  for (int c = 0; c < RD; ++c) {
    q.wi.c[c] = simd::make<T>([&](int l) { return a[l].w[c]; });
    q.wj.c[c] = simd::make<T>([&](int l) { return b[l].w[c]; });
    q.rolling.c[c] = simd::make<T>([&](int l) { return h[l].rolling_moment[c]; });
  }
  q.Ri = simd::make<T>([&](int l) { return a[l].r; });
  q.Rj = simd::make<T>([&](int l) { return b[l].r; });
  q.mi = simd::splat<T>(3.0);
  q.mj = simd::splat<T>(3.0);  // mass_eff 1.5, as in scalar()
  kernel::evaluate<T, Dim, Rolling, Damping>(q, p, dt);
  for (int l = 0; l < W; ++l) {
    Result<Dim>& r = out[l];
    r.history = h[l];
    for (int c = 0; c < Dim; ++c) {
      r.force[c] = simd::lane(q.force.c[c], l);
      r.history.shear_force[c] = simd::lane(q.shear.c[c], l);
    }
    for (int c = 0; c < RD; ++c) {
      r.moment_i[c] = simd::lane(q.moment_i.c[c], l);
      r.moment_j[c] = simd::lane(q.moment_j.c[c], l);
      if (Rolling) r.history.rolling_moment[c] = simd::lane(q.rolling.c[c], l);
    }
    r.normal_force = simd::lane(q.normal_force, l);
    r.sliding = simd::test(q.sliding, l);
  }
}

/// Equal, a zero of either sign counting as one value (the kernel may flip the sign of an
/// exactly zero history: no sum with a non-zero term can tell).
template <class V>
bool same(const V& a, const V& b) {
  for (std::size_t k = 0; k < sizeof(V) / sizeof(double); ++k) {
    const double x = a[k], y = b[k];
    if (!(x == 0.0 && y == 0.0) && std::memcmp(&x, &y, sizeof x) != 0) return false;
  }
  return true;
}

template <int Dim, bool Rolling, bool Damping>
void kernel_matches_scalar_law() {
  ContactParams p{.law = Rolling ? LawKind::RollingResistanceLinear : LawKind::Linear, .kn = 1.2e8, .ks = 1e8,
                  .friction = 0.2, .rolling_friction = Rolling ? 0.31 : 0.0, .normal_damping = Damping ? 0.3 : 0.0};
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  constexpr int W = simd::kWidth;
  const double dt = 1e-3;
  int checked = 0, slid = 0;
  for (int round = 0; round < 400; ++round) {
    Body<Dim> a[W], b[W];
    ContactHistory<Dim> h[W];
    for (int l = 0; l < W; ++l) {
      for (int c = 0; c < Dim; ++c) {
        a[l].x[c] = 10.0 * u(rng);
        a[l].v[c] = u(rng);
        b[l].v[c] = u(rng);
        // every fourth contact starts without history, the others with a large or a small one
        h[l].shear_force[c] = (round + l) % 4 == 0 ? 0.0 : ((round % 3 == 0) ? 3e6 : 3e3) * u(rng);
      }
      for (int c = 0; c < kRotDim<Dim>; ++c) {
        a[l].w[c] = u(rng);
        b[l].w[c] = u(rng);
        h[l].rolling_moment[c] = (round + l) % 4 == 0 ? 0.0 : 1e3 * u(rng);
      }
      a[l].r = 1.0 + 0.3 * u(rng);
      b[l].r = 1.0 + 0.3 * u(rng);
      Vec<Dim> dir;
      for (int c = 0; c < Dim; ++c) dir[c] = u(rng);
      dir = dir / std::sqrt(norm2(dir));
      b[l].x = a[l].x + (a[l].r + b[l].r) * (1.0 - 0.02 * (1.0 + u(rng))) * dir;  // overlap up to 4%
    }
    Result<Dim> lanes[W], one[W];
    kernel_lanes<simd::wide, Dim, Rolling, Damping>(p, a, b, h, dt, lanes);
    for (int l = 0; l < W; ++l) kernel_lanes<double, Dim, Rolling, Damping>(p, &a[l], &b[l], &h[l], dt, &one[l]);
    for (int l = 0; l < W; ++l) {
      const Result<Dim> ref = scalar<Dim>(p, a[l], b[l], h[l], dt);
      for (const Result<Dim>* got : {&lanes[l], &one[l]}) {
        ASSERT_TRUE(same(got->force, ref.force)) << round << " " << l;
        ASSERT_TRUE(same(got->moment_i, ref.moment_i)) << round << " " << l;
        ASSERT_TRUE(same(got->moment_j, ref.moment_j)) << round << " " << l;
        ASSERT_TRUE(same(got->history.shear_force, ref.history.shear_force)) << round << " " << l;
        ASSERT_TRUE(same(got->history.rolling_moment, ref.history.rolling_moment)) << round << " " << l;
        ASSERT_EQ(got->normal_force, ref.normal_force);
        ASSERT_EQ(got->sliding, ref.sliding);
      }
      ++checked;
      slid += ref.sliding ? 1 : 0;
    }
  }
  EXPECT_GT(slid, checked / 10);       // both branches of the Coulomb limit
  EXPECT_LT(slid, checked - checked / 10);
}

TEST(PairKernel, MatchesTheScalarLawBitForBitLinear2D) { kernel_matches_scalar_law<2, false, false>(); }
TEST(PairKernel, MatchesTheScalarLawBitForBitLinear3D) { kernel_matches_scalar_law<3, false, false>(); }
TEST(PairKernel, MatchesTheScalarLawBitForBitRolling2D) { kernel_matches_scalar_law<2, true, false>(); }
TEST(PairKernel, MatchesTheScalarLawBitForBitRolling3D) { kernel_matches_scalar_law<3, true, false>(); }
TEST(PairKernel, MatchesTheScalarLawBitForBitDamped3D) { kernel_matches_scalar_law<3, true, true>(); }

/// The whole pass (filter, batches, kernel, scatter) on a lattice of overlapping particles at
/// rest: every touching pair found once, each particle's force the brute-force sum of
/// kn * overlap along the centre line. Many batches fill to the brim (the vector filter
/// stores eight candidates at a time and must flush before a batch overflows).
template <int Dim>
void pass_matches_brute_force() {
  SimulationSettings<Dim> s;
  s.contact.particle = ContactParams{.kn = 1e6, .ks = 8e5, .friction = 0.3};
  s.contact.wall = {s.contact.particle};
  Simulation<Dim> sim(s);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int side = Dim == 2 ? 40 : 12;
  std::vector<Vec<Dim>> x;
  std::vector<double> r;
  for (int k = 0; k < (Dim == 2 ? side * side : side * side * side); ++k) {
    Vec<Dim> p;
    int q = k;
    for (int c = 0; c < Dim; ++c, q /= side) p[c] = 1.0 * (q % side) + 0.05 * u(rng);
    x.push_back(p);
    r.push_back(0.74 + 0.05 * u(rng));  // the face-diagonal neighbours touch too
    sim.particles().add(static_cast<ParticleId>(k), p, r.back(), 1000.0);
  }
  sim.initialize();
  sim.contacts().update(sim.particles(), sim.walls());
  sim.contacts().compute_fresh_forces(sim.particles(), sim.walls(), StepContext{.dt = sim.dt()});
  std::vector<Vec<Dim>> want(x.size());
  std::size_t touching = 0;
  for (std::size_t a = 0; a < x.size(); ++a)
    for (std::size_t b = a + 1; b < x.size(); ++b) {
      const Vec<Dim> d = x[b] - x[a];
      const double dist = std::sqrt(norm2(d)), overlap = r[a] + r[b] - dist;
      if (!(overlap > 0.0)) continue;
      ++touching;
      const Vec<Dim> f = (s.contact.particle.kn * overlap / dist) * d;  // on b, away from a
      want[b] += f;
      want[a] -= f;
    }
  ASSERT_GT(touching, 3 * x.size());  // dense: the batches fill many times over
  EXPECT_EQ(sim.contacts().stats().particle_contacts, touching);
  const auto& P = sim.particles();
  for (std::size_t k = 0; k < P.size(); ++k) {
    const Vec<Dim>& w = want[P.id[k]];
    ASSERT_LT(norm(P.force[k] - w), 1e-9 * (1.0 + norm(w))) << "particle " << P.id[k];
  }
}
TEST(ParticlePass, MatchesABruteForceSum2D) { pass_matches_brute_force<2>(); }
TEST(ParticlePass, MatchesABruteForceSum3D) { pass_matches_brute_force<3>(); }

}  // namespace
}  // namespace flexdem
