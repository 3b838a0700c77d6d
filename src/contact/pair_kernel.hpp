#pragma once
// The particle-particle contact, for simd::kWidth contacts at once (T = simd::wide) or
// one (T = double): the kinematics of ContactSystem's particle pass and the law of
// evaluate_contact_as (contact_law.hpp), written out per component with the same IEEE
// operations in the same order, so that every lane is bit-identical to those.
// Keep the two in step: tests/contact/pair_kernel_test.cpp checks the kernel against them.
#include "contact/contact_law.hpp"
#include "core/simd.hpp"
#include "core/vec.hpp"

namespace flexdem::kernel {

template <class T, int D>
struct V {
  T c[D];
};

template <class T, int D>
[[gnu::always_inline]] inline T dot(const V<T, D>& a, const V<T, D>& b) {
  T s = simd::splat<T>(0.0);
  for (int d = 0; d < D; ++d) s += a.c[d] * b.c[d];
  return s;
}
/// a - (a . n) n
template <class T, int D>
[[gnu::always_inline]] inline V<T, D> tangential(const V<T, D>& a, const V<T, D>& n) {
  const T an = dot(a, n);
  V<T, D> t;
  for (int d = 0; d < D; ++d) t.c[d] = a.c[d] - an * n.c[d];
  return t;
}
template <class T>
[[gnu::always_inline]] inline V<T, 3> cross(const V<T, 3>& a, const V<T, 3>& b) {
  return {{a.c[1] * b.c[2] - a.c[2] * b.c[1], a.c[2] * b.c[0] - a.c[0] * b.c[2], a.c[0] * b.c[1] - a.c[1] * b.c[0]}};
}
/// r x F in 2D: the z component.
template <class T>
[[gnu::always_inline]] inline V<T, 1> cross(const V<T, 2>& a, const V<T, 2>& b) {
  return {{a.c[0] * b.c[1] - a.c[1] * b.c[0]}};
}
/// omega x r in 2D.
template <class T>
[[gnu::always_inline]] inline V<T, 2> cross(const V<T, 1>& w, const V<T, 2>& r) {
  return {{-(w.c[0] * r.c[1]), w.c[0] * r.c[0]}};
}

/// law_detail::rotate_into_plane, per lane. A zero history (before = 0) comes back as a
/// zero of possibly the other sign: the only difference to the scalar law, and one that
/// no sum with a non-zero term can see.
template <class T, int D>
[[gnu::always_inline]] inline V<T, D> rotate_into_plane(const V<T, D>& stored, const V<T, D>& n) {
  const T before = dot(stored, stored);
  const V<T, D> t = tangential(stored, n);
  const T after = dot(t, t);
  const T zero = simd::splat<T>(0.0);
  const T scale = simd::select(after > zero, simd::sqrt(before / after), zero);
  V<T, D> out;
  for (int d = 0; d < D; ++d) out.c[d] = t.c[d] * scale;
  return out;
}

/// law_detail::clamp_magnitude, per lane (limit >= 0: a clamped lane has m2 > 0); returns
/// the lanes that were clamped. Lanes within the limit are multiplied by 1: unchanged.
template <class T, int D>
[[gnu::always_inline]] inline auto clamp_magnitude(V<T, D>& v, const T& limit) {
  const T m2 = dot(v, v);
  const auto clamped = m2 > limit * limit;
  if (!simd::any(clamped)) return clamped;  // the common case: no lane slides
  const T scale = simd::select(clamped, limit / simd::sqrt(m2), simd::splat<T>(1.0));
  for (int d = 0; d < D; ++d) v.c[d] = v.c[d] * scale;
  return clamped;
}

/// One contact per lane between i and j (touching: 0 < |x_j - x_i| < Ri + Rj).
template <class T, int Dim>
struct Pair {
  static constexpr int RD = kRotDim<Dim>;
  // in
  V<T, Dim> xi, xj;
  T Ri, Rj, mi, mj;
  V<T, Dim> vi, vj;
  V<T, RD> wi, wj;
  // in and out: the history
  V<T, Dim> shear;
  V<T, RD> rolling;
  // out
  V<T, Dim> force;      // on i
  V<T, RD> moment_i, moment_j;
  T normal_force;       // >= 0
  decltype(T{} > T{}) sliding;
};

/// The contact of every lane: the particle pass's kinematics, then the law.
template <class T, int Dim, bool Rolling, bool Damping>
[[gnu::always_inline]] inline void evaluate(Pair<T, Dim>& q, const ContactParams& p, double dt) {
  constexpr int RD = kRotDim<Dim>;
  const T zero = simd::splat<T>(0.0);
  V<T, Dim> d;
  for (int k = 0; k < Dim; ++k) d.c[k] = q.xj.c[k] - q.xi.c[k];
  const T rsum = q.Ri + q.Rj;
  const T dist = simd::sqrt(dot(d, d));
  const T inv = simd::splat<T>(1.0) / dist;
  V<T, Dim> n;
  for (int k = 0; k < Dim; ++k) n.c[k] = d.c[k] * inv;
  const T overlap = rsum - dist;
  const T arm_i = q.Ri - 0.5 * overlap, arm_j = q.Rj - 0.5 * overlap;
  V<T, Dim> ri, rj;  // centres -> contact point
  for (int k = 0; k < Dim; ++k) {
    ri.c[k] = arm_i * n.c[k];
    rj.c[k] = -(arm_j * n.c[k]);
  }
  const auto wj_rj = cross(q.wj, rj), wi_ri = cross(q.wi, ri);
  V<T, Dim> vrel;
  for (int k = 0; k < Dim; ++k) vrel.c[k] = (q.vj.c[k] + wj_rj.c[k]) - (q.vi.c[k] + wi_ri.c[k]);

  // Normal: linear spring, optional dashpot, no tension.
  const T fn_spring = p.kn * overlap;
  T fn = fn_spring;
  if constexpr (Damping) {
    const T mass_eff = q.mi * q.mj / (q.mi + q.mj);
    const T vn = dot(vrel, n);
    fn -= 2.0 * p.normal_damping * simd::sqrt(p.kn * mass_eff) * vn;
  }
  fn = simd::select(fn > zero, fn, zero);
  q.normal_force = fn;

  // Shear: incremental spring in the current contact plane, Coulomb limit mu * Fn.
  const V<T, Dim> vt = tangential(vrel, n);
  V<T, Dim> fs = rotate_into_plane(q.shear, n);
  const double ksdt = p.ks * dt;
  for (int k = 0; k < Dim; ++k) fs.c[k] = fs.c[k] + ksdt * vt.c[k];
  q.sliding = clamp_magnitude(fs, p.friction * fn_spring);
  q.shear = fs;
  for (int k = 0; k < Dim; ++k) q.force.c[k] = fs.c[k] - fn * n.c[k];

  // Rolling: kr = ks Rbar^2 on the relative bending rotation, limit mu_r Rbar Fn.
  V<T, RD> mr;
  if constexpr (Rolling) {
    const T rbar = q.Ri * q.Rj / rsum;
    const T kr = p.ks * rbar * rbar;
    mr = q.rolling;
    V<T, RD> wrel;
    for (int k = 0; k < RD; ++k) wrel.c[k] = q.wj.c[k] - q.wi.c[k];
    if constexpr (Dim == 3) {
      mr = rotate_into_plane(mr, n);
      wrel = tangential(wrel, n);  // bending part
    }
    const T krdt = kr * dt;
    for (int k = 0; k < RD; ++k) mr.c[k] = mr.c[k] + krdt * wrel.c[k];
    clamp_magnitude(mr, p.rolling_friction * rbar * fn_spring);
    q.rolling = mr;
  } else {
    for (int k = 0; k < RD; ++k) mr.c[k] = zero;
  }

  // Moments on i and j (j gets the opposite force and rolling moment).
  V<T, Dim> minus_f;
  for (int k = 0; k < Dim; ++k) minus_f.c[k] = -q.force.c[k];
  const auto ci = cross(ri, q.force), cj = cross(rj, minus_f);
  for (int k = 0; k < RD; ++k) {
    q.moment_i.c[k] = ci.c[k] + mr.c[k];
    q.moment_j.c[k] = cj.c[k] - mr.c[k];
  }
}

}  // namespace flexdem::kernel
