#pragma once
// Shared-memory parallelism (OpenMP when the build has it, serial otherwise).
//
// The engine's loops are written so that their results depend on the number of
// threads only, never on timing: work is split into fixed contiguous blocks
// (block(k, n, t) below), each block writes only what it owns or into its own
// buffer, and buffers are combined in block order. A run is therefore
// bit-identical to a rerun with the same thread count.
#include <algorithm>
#include <cstddef>
#include <thread>

#if defined(_OPENMP)
#include <omp.h>
#define FLEXDEM_OMP(...) _Pragma(FLEXDEM_OMP_STR(omp __VA_ARGS__))
#define FLEXDEM_OMP_STR(...) #__VA_ARGS__
#else
#define FLEXDEM_OMP(...)
#endif

namespace flexdem {

/// Threads for `requested` (0: the OpenMP default, omp_get_max_threads()); 1 without OpenMP.
inline int resolve_threads(int requested) {
#if defined(_OPENMP)
  return requested > 0 ? requested : std::max(1, omp_get_max_threads());
#else
  (void)requested;
  return 1;
#endif
}

/// Index of the calling thread in the current team, and the team size.
inline int thread_index() {
#if defined(_OPENMP)
  return omp_get_thread_num();
#else
  return 0;
#endif
}
inline int team_size() {
#if defined(_OPENMP)
  return omp_get_num_threads();
#else
  return 1;
#endif
}

/// Block k of `blocks` equal contiguous blocks of [0, n): [first, last).
struct SlotRange {
  std::size_t first = 0, last = 0;
  std::size_t size() const { return last - first; }
};
inline SlotRange block(int k, std::size_t n, int blocks) {
  const auto b = static_cast<std::size_t>(blocks), kk = static_cast<std::size_t>(k);
  return {n * kk / b, n * (kk + 1) / b};
}

/// One turn of a wait for another thread: a pause, and after a while a yield (the thread
/// waited for may not be running).
inline void spin_wait(int spins) {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
  if (spins > 4096) std::this_thread::yield();
}

/// Below this many items a loop runs on one thread: a fork/join costs a few microseconds.
inline constexpr std::size_t kParallelMin = 2048;

}  // namespace flexdem
