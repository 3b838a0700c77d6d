#pragma once
// Small fixed-size vectors for positions, velocities, forces and spins.
//
// Vec<D> is the spatial vector; Rot<Dim> is the angular vector of a body in
// Dim dimensions: a scalar spin (Vec<1>) in 2D, a 3-vector in 3D. With the
// two cross products below, every rigid-body formula is written once for both
// dimensions (omega x r, r x F).
#include <array>
#include <cmath>
#include <cstddef>

// Every operation below is forced inline (FLEXDEM_INLINE): GCC's inlining budget for a large
// translation unit ran out on them once contact_system.cpp grew, and the wall pass's law then
// called operator-, operator* and tangential out of line per contact (rrlinear at 1 thread
// 10% slower).
#define FLEXDEM_INLINE [[gnu::always_inline]] inline

namespace flexdem {

template <int D>
struct Vec {
  std::array<double, D> c{};

  FLEXDEM_INLINE constexpr double& operator[](std::size_t i) { return c[i]; }
  FLEXDEM_INLINE constexpr double operator[](std::size_t i) const { return c[i]; }

  FLEXDEM_INLINE constexpr Vec& operator+=(const Vec& o) {
    for (int i = 0; i < D; ++i) c[i] += o.c[i];
    return *this;
  }
  FLEXDEM_INLINE constexpr Vec& operator-=(const Vec& o) {
    for (int i = 0; i < D; ++i) c[i] -= o.c[i];
    return *this;
  }
  FLEXDEM_INLINE constexpr Vec& operator*=(double s) {
    for (int i = 0; i < D; ++i) c[i] *= s;
    return *this;
  }
  FLEXDEM_INLINE friend constexpr Vec operator+(Vec a, const Vec& b) { return a += b; }
  FLEXDEM_INLINE friend constexpr Vec operator-(Vec a, const Vec& b) { return a -= b; }
  FLEXDEM_INLINE friend constexpr Vec operator*(Vec a, double s) { return a *= s; }
  FLEXDEM_INLINE friend constexpr Vec operator*(double s, Vec a) { return a *= s; }
  FLEXDEM_INLINE friend constexpr Vec operator/(Vec a, double s) { return a *= (1.0 / s); }
  FLEXDEM_INLINE friend constexpr Vec operator-(Vec a) { return a *= -1.0; }
  friend constexpr bool operator==(const Vec&, const Vec&) = default;

  FLEXDEM_INLINE static constexpr Vec zero() { return Vec{}; }
};

template <int D>
FLEXDEM_INLINE constexpr double dot(const Vec<D>& a, const Vec<D>& b) {
  double s = 0.0;
  for (int i = 0; i < D; ++i) s += a[i] * b[i];
  return s;
}
template <int D>
FLEXDEM_INLINE constexpr double norm2(const Vec<D>& a) { return dot(a, a); }
template <int D>
FLEXDEM_INLINE double norm(const Vec<D>& a) { return std::sqrt(dot(a, a)); }

/// Angular quantities: 1 component (about z) in 2D, 3 in 3D.
template <int Dim>
inline constexpr int kRotDim = Dim == 2 ? 1 : 3;
template <int Dim>
using Rot = Vec<kRotDim<Dim>>;

using Vec2 = Vec<2>;
using Vec3 = Vec<3>;

/// r x F: the moment of a force. 2D: the z component only.
FLEXDEM_INLINE constexpr Vec<1> cross(const Vec2& a, const Vec2& b) { return Vec<1>{{a[0] * b[1] - a[1] * b[0]}}; }
FLEXDEM_INLINE constexpr Vec3 cross(const Vec3& a, const Vec3& b) {
  return Vec3{{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}};
}
/// omega x r: the velocity of a point on a spinning body. 2D: spin about z.
FLEXDEM_INLINE constexpr Vec2 cross(const Vec<1>& w, const Vec2& r) { return Vec2{{-w[0] * r[1], w[0] * r[0]}}; }

/// Component of a along the unit vector n removed: the projection on the plane normal to n.
template <int D>
FLEXDEM_INLINE constexpr Vec<D> tangential(const Vec<D>& a, const Vec<D>& n) { return a - dot(a, n) * n; }

/// Angular part normal to the contact plane removed (3D bending part); 2D spin is all bending.
FLEXDEM_INLINE constexpr Vec<1> bending(const Vec<1>& w, const Vec2&) { return w; }
FLEXDEM_INLINE constexpr Vec3 bending(const Vec3& w, const Vec3& n) { return tangential(w, n); }

}  // namespace flexdem
