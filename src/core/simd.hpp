#pragma once
// A few lanes of doubles computed together (GCC/Clang vector extensions): the contact
// kernel evaluates kWidth contacts at once. Every lane does exactly the IEEE operations
// of the scalar formula, so a lane's result is bit-identical to the scalar one; only
// throughput changes. `double` is the one-lane case of the same code.
//
// Lanes: 2 with SSE2 (every x86-64), 4 with AVX (the `native` preset); 1 without vector
// extensions.
#include <cmath>
#include <cstddef>
#include <cstring>
#include <utility>

#if (defined(__GNUC__) || defined(__clang__)) && defined(__SSE2__)
#include <immintrin.h>
#define FLEXDEM_SIMD 1
#else
#define FLEXDEM_SIMD 0
#endif

namespace flexdem::simd {

#if FLEXDEM_SIMD
#if defined(__AVX512F__) && !defined(FLEXDEM_SIMD_256)
typedef double pack __attribute__((vector_size(64)));
// _mm512_sqrt_pd passes GCC 12 an undefined pass-through operand, which it flags as uninitialised.
[[gnu::always_inline]] inline pack sqrt(pack x) {
  const __m512d v = reinterpret_cast<__m512d>(x);
  return reinterpret_cast<pack>(_mm512_mask_sqrt_pd(v, static_cast<__mmask8>(0xff), v));
}
#elif defined(__AVX__)
typedef double pack __attribute__((vector_size(32)));
[[gnu::always_inline]] inline pack sqrt(pack x) { return reinterpret_cast<pack>(_mm256_sqrt_pd(reinterpret_cast<__m256d>(x))); }
#else
typedef double pack __attribute__((vector_size(16)));
[[gnu::always_inline]] inline pack sqrt(pack x) { return reinterpret_cast<pack>(_mm_sqrt_pd(reinterpret_cast<__m128d>(x))); }
#endif
#else
using pack = double;
#endif

/// Correctly rounded like std::sqrt, without the errno branch.
[[gnu::always_inline]] inline double sqrt(double x) {
#if FLEXDEM_SIMD
  return _mm_cvtsd_f64(_mm_sqrt_sd(_mm_setzero_pd(), _mm_set_sd(x)));
#else
  return std::sqrt(x);
#endif
}

/// The kernel's lane type: kWidth contacts at once. (Two vectors side by side, for two
/// dependency chains, measured slower: more spills than the overlap gains.)
using wide = pack;

/// Lanes per value of type T (1 for double).
template <class T>
inline constexpr int lanes = sizeof(T) / sizeof(double);
inline constexpr int kWidth = lanes<wide>;

/// x in every lane.
template <class T>
[[gnu::always_inline]] inline T splat(double x) {
  if constexpr (lanes<T> == 1) {
    return x;
  } else {
    T v{};
    for (int k = 0; k < lanes<T>; ++k) v[k] = x;
    return v;
  }
}

/// lanes<T> doubles from memory (any alignment), and back.
template <class T>
[[gnu::always_inline]] inline T load(const double* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}
template <class T>
[[gnu::always_inline]] inline void store(double* p, const T& v) {
  std::memcpy(p, &v, sizeof(T));
}

namespace detail {
// load3's shuffles: lane l of component d is double 3 l + d of the three vectors (of L lanes)
// side by side; the first takes those of the first two, the second the rest from the third.
template <class Index, int L, int D, std::size_t... K>
constexpr Index first_two(std::index_sequence<K...>) {
  return Index{(3 * static_cast<int>(K) + D < 2 * L ? 3 * static_cast<int>(K) + D : static_cast<int>(K))...};
}
template <class Index, int L, int D, std::size_t... K>
constexpr Index with_third(std::index_sequence<K...>) {
  return Index{(3 * static_cast<int>(K) + D < 2 * L ? static_cast<int>(K) : 3 * static_cast<int>(K) + D - L)...};
}
// store3's: double k of vector m is double M L + k of the 3-vectors side by side, component
// (M L + k) % 3 of lane (M L + k) / 3; the first takes components 0 and 1 (of x and y), the
// second component 2 from z.
template <class Index, int L, int M, std::size_t... K>
constexpr Index from_xy(std::index_sequence<K...>) {
  return Index{((M * L + static_cast<int>(K)) % 3 == 2 ? 0
                                                        : (M * L + static_cast<int>(K)) / 3 +
                                                              L * ((M * L + static_cast<int>(K)) % 3))...};
}
template <class Index, int L, int M, std::size_t... K>
constexpr Index with_z(std::index_sequence<K...>) {
  return Index{((M * L + static_cast<int>(K)) % 3 == 2 ? L + (M * L + static_cast<int>(K)) / 3
                                                        : static_cast<int>(K))...};
}
template <class Index, int D, std::size_t... K>
constexpr Index every_second(std::index_sequence<K...>) {
  return Index{(2 * static_cast<int>(K) + D)...};
}
}  // namespace detail

/// lanes<T> consecutive 3-vectors from memory (x0 y0 z0 x1 y1 z1 ...), by component: lane l of
/// out[d] is q[3 l + d]. Three loads and two shuffles a component (GCC), where building the
/// lanes costs a load and an insert a double.
template <class T>
[[gnu::always_inline]] inline void load3(const double* q, T (&out)[3]) {
  constexpr int L = lanes<T>;
  if constexpr (L == 1) {
    for (int d = 0; d < 3; ++d) out[d] = q[d];
  } else {
#if defined(__GNUC__) && !defined(__clang__)
    typedef long long Index __attribute__((vector_size(sizeof(T))));
    constexpr auto seq = std::make_index_sequence<static_cast<std::size_t>(L)>{};
    const T v0 = load<T>(q), v1 = load<T>(q + L), v2 = load<T>(q + 2 * L);
    out[0] = __builtin_shuffle(__builtin_shuffle(v0, v1, detail::first_two<Index, L, 0>(seq)), v2,
                               detail::with_third<Index, L, 0>(seq));
    out[1] = __builtin_shuffle(__builtin_shuffle(v0, v1, detail::first_two<Index, L, 1>(seq)), v2,
                               detail::with_third<Index, L, 1>(seq));
    out[2] = __builtin_shuffle(__builtin_shuffle(v0, v1, detail::first_two<Index, L, 2>(seq)), v2,
                               detail::with_third<Index, L, 2>(seq));
#else
    for (int d = 0; d < 3; ++d)
      for (int l = 0; l < L; ++l) out[d][l] = q[3 * l + d];
#endif
  }
}

/// The 2-vectors q[0, 2 lanes<T>) as their components: out[d] lane l = q[2 l + d].
template <class T>
[[gnu::always_inline]] inline void load2(const double* q, T (&out)[2]) {
  constexpr int L = lanes<T>;
  if constexpr (L == 1) {
    out[0] = q[0];
    out[1] = q[1];
  } else {
#if defined(__GNUC__) && !defined(__clang__)
    typedef long long Index __attribute__((vector_size(sizeof(T))));
    constexpr auto seq = std::make_index_sequence<static_cast<std::size_t>(L)>{};
    const T v0 = load<T>(q), v1 = load<T>(q + L);
    out[0] = __builtin_shuffle(v0, v1, detail::every_second<Index, 0>(seq));
    out[1] = __builtin_shuffle(v0, v1, detail::every_second<Index, 1>(seq));
#else
    for (int d = 0; d < 2; ++d)
      for (int l = 0; l < L; ++l) out[d][l] = q[2 * l + d];
#endif
  }
}

/// load3 the other way: lane l of v[d] to q[3 l + d].
template <class T>
[[gnu::always_inline]] inline void store3(double* q, const T (&v)[3]) {
  constexpr int L = lanes<T>;
  if constexpr (L == 1) {
    for (int d = 0; d < 3; ++d) q[d] = v[d];
  } else {
#if defined(__GNUC__) && !defined(__clang__)
    typedef long long Index __attribute__((vector_size(sizeof(T))));
    constexpr auto seq = std::make_index_sequence<static_cast<std::size_t>(L)>{};
    store<T>(q, __builtin_shuffle(__builtin_shuffle(v[0], v[1], detail::from_xy<Index, L, 0>(seq)), v[2],
                                  detail::with_z<Index, L, 0>(seq)));
    store<T>(q + L, __builtin_shuffle(__builtin_shuffle(v[0], v[1], detail::from_xy<Index, L, 1>(seq)), v[2],
                                      detail::with_z<Index, L, 1>(seq)));
    store<T>(q + 2 * L, __builtin_shuffle(__builtin_shuffle(v[0], v[1], detail::from_xy<Index, L, 2>(seq)), v[2],
                                          detail::with_z<Index, L, 2>(seq)));
#else
    for (int d = 0; d < 3; ++d)
      for (int l = 0; l < L; ++l) q[3 * l + d] = v[d][l];
#endif
  }
}

/// Lane k of v (v itself for double).
template <class T>
[[gnu::always_inline]] inline double lane(const T& v, int k) {
  if constexpr (lanes<T> == 1) {
    (void)k;
    return v;
  } else {
    return v[k];
  }
}

/// {f(0), f(1), ...}: lane k from f(k).
template <class T, class F, std::size_t... K>
[[gnu::always_inline]] inline T make_lanes(F&& f, std::index_sequence<K...>) {
  if constexpr (lanes<T> == 1) return f(0);
  else return T{f(static_cast<int>(K))...};
}
template <class T, class F>
[[gnu::always_inline]] inline T make(F&& f) {
  return make_lanes<T>(f, std::make_index_sequence<static_cast<std::size_t>(lanes<T>)>{});
}

/// Per-lane m ? a : b (m: a comparison of two T).
template <class M, class T>
[[gnu::always_inline]] inline T select(const M& m, const T& a, const T& b) {
  return m ? a : b;
}
/// Whether lane k of a comparison is true.
template <class M>
[[gnu::always_inline]] inline bool test(const M& m, int k) {
  if constexpr (sizeof(M) == sizeof(bool)) {
    (void)k;
    return m;
  } else {
    return m[k] != 0;
  }
}
/// Whether any lane of a comparison is true.
template <class M>
[[gnu::always_inline]] inline bool any(const M& m) {
  if constexpr (sizeof(M) == sizeof(bool)) {
    return m;
  } else {
    bool out = false;
    for (std::size_t k = 0; k < sizeof(M) / sizeof(m[0]); ++k) out = out | (m[k] != 0);
    return out;
  }
}

}  // namespace flexdem::simd
