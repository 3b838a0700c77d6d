#pragma once
// Shared-memory parallelism (OpenMP when the build has it, serial otherwise).
//
// The engine's loops are written so that their results depend on the number of
// threads only, never on timing: work is split into fixed contiguous blocks
// (block(k, n, t) below), each block writes only what it owns or into its own
// buffer, and buffers are combined in block order. A run is therefore
// bit-identical to a rerun with the same thread count.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <thread>
#include <vector>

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

/// Work sharing among a team's blocks that changes nothing computed: block t of `blocks`
/// equal blocks of [0, n) is cut into chunks of `chunk` items; its owner takes them from the
/// front (take_front), a thread done with its own from the back of another's (take_back).
/// Every chunk is taken exactly once (one atomic word per block: front and back). For loops
/// whose items are independent, or whose results the caller puts together in a fixed order.
class ChunkShares {
 public:
  /// Serial, before the team starts.
  void reset(std::size_t n, int blocks, std::size_t chunk) {
    if (shares_.size() != static_cast<std::size_t>(blocks)) shares_ = std::vector<Share>(static_cast<std::size_t>(blocks));
    n_ = n;
    chunk_ = chunk;
    std::size_t first = 0;
    for (int t = 0; t < blocks; ++t) {
      Share& s = shares_[static_cast<std::size_t>(t)];
      s.count = (block(t, n, blocks).size() + chunk - 1) / chunk;
      s.first_chunk = first;
      first += s.count;
      s.range.store(std::uint64_t{s.count} << 32, std::memory_order_relaxed);
    }
    total_ = first;
  }
  int blocks() const { return static_cast<int>(shares_.size()); }
  std::size_t chunks(int t) const { return shares_[static_cast<std::size_t>(t)].count; }
  std::size_t total_chunks() const { return total_; }
  /// Index of chunk c of block t among all blocks' chunks (block after block).
  std::size_t index(int t, std::size_t c) const { return shares_[static_cast<std::size_t>(t)].first_chunk + c; }
  /// The items of chunk c of block t.
  SlotRange items(int t, std::size_t c) const {
    const SlotRange b = block(t, n_, blocks());
    return {b.first + c * chunk_, std::min(b.last, b.first + (c + 1) * chunk_)};
  }
  /// For loops whose items are independent (no order to keep), inside a team of m threads:
  /// thread t calls f(items) for its own chunks, then for chunks from the back of the others'
  /// blocks. A team smaller than blocks() takes its blocks as they fall (block t of m).
  template <class F>
  void share(int t, int m, F&& f) {
    if (m != blocks()) {
      f(block(t, n_, m));
      return;
    }
    for (std::size_t c; take_front(t, c);) f(items(t, c));
    for (int d = 1; d < m; ++d)
      for (std::size_t c; take_back((t + d) % m, c);) f(items((t + d) % m, c));
  }
  /// The next chunk of block t from the front; false once the rest has been taken.
  bool take_front(int t, std::size_t& c) { return take(t, c, true); }
  /// A chunk of block t from the back; false once none is left.
  bool take_back(int t, std::size_t& c) { return take(t, c, false); }

 private:
  struct alignas(64) Share {
    std::atomic<std::uint64_t> range{0};  // front in the low 32 bits, back in the high 32
    std::size_t first_chunk = 0, count = 0;
  };
  bool take(int t, std::size_t& c, bool front) {
    std::atomic<std::uint64_t>& range = shares_[static_cast<std::size_t>(t)].range;
    std::uint64_t r = range.load(std::memory_order_relaxed);
    for (;;) {
      const std::uint64_t f = r & 0xffffffffu, b = r >> 32;
      if (f >= b) return false;
      const std::uint64_t next = front ? r + 1 : r - (std::uint64_t{1} << 32);
      if (range.compare_exchange_weak(r, next, std::memory_order_acq_rel, std::memory_order_relaxed)) {
        c = static_cast<std::size_t>(front ? f : b - 1);
        return true;
      }
    }
  }
  std::vector<Share> shares_;
  std::size_t n_ = 0, chunk_ = 1, total_ = 0;
};

/// Below this many items a loop runs on one thread: a fork/join costs a few microseconds.
inline constexpr std::size_t kParallelMin = 2048;

}  // namespace flexdem
