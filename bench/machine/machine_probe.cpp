// What this machine allows a 2-thread run, measured: how long a cache line takes to pass from
// one core to another (two threads, pinned, handing a counter back and forth), and how long a
// dependent load takes as the working set grows (a random cycle through it: L1, L2, L3, memory).
//
//     build/bench/bench/machine_probe [--cores 0,1] [--handoff-only]
//
// A line that takes 200 ns to cross (two vCPUs on different L3 complexes) makes every particle
// read across the threads' seam cost what a miss to memory costs; see bench/README.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numeric>
#include <random>
#include <thread>
#include <vector>

#include <pthread.h>
#include <sched.h>

namespace {

bool pin(int core) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(core, &set);
  return pthread_setaffinity_np(pthread_self(), sizeof set, &set) == 0;
}

/// One-way time of a line handed between cores a and b [ns] (median of 5 runs).
double handoff_ns(int a, int b) {
  std::vector<double> runs;
  for (int r = 0; r < 5; ++r) {
    alignas(64) static std::atomic<long> turn;
    turn.store(0);
    const long n = 400000;
    std::thread other([&] {
      pin(b);
      for (long k = 1; k < n; k += 2) {
        while (turn.load(std::memory_order_acquire) != k) {
        }
        turn.store(k + 1, std::memory_order_release);
      }
    });
    pin(a);
    const auto t0 = std::chrono::steady_clock::now();
    for (long k = 0; k < n; k += 2) {
      while (turn.load(std::memory_order_acquire) != k) {
      }
      turn.store(k + 1, std::memory_order_release);
    }
    other.join();
    runs.push_back(std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() / n);
  }
  std::sort(runs.begin(), runs.end());
  return runs[2];
}

/// Time of one dependent load in a random cycle through `bytes` [ns].
double load_ns(std::size_t bytes) {
  const std::size_t lines = std::max<std::size_t>(bytes / 64, 2);
  std::vector<std::size_t> order(lines);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin() + 1, order.end(), std::mt19937_64(7));
  std::vector<std::size_t> next(lines * 8);
  for (std::size_t k = 0; k < lines; ++k) next[order[k] * 8] = order[(k + 1) % lines] * 8;
  std::size_t at = 0;
  for (std::size_t k = 0; k < lines; ++k) at = next[at];  // warm
  const long steps = 4000000;
  const auto t0 = std::chrono::steady_clock::now();
  for (long k = 0; k < steps; ++k) at = next[at];
  const double ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() / steps;
  if (at == 1) std::puts("");  // keeps the chain
  return ns;
}

}  // namespace

int main(int argc, char** argv) {
  int a = 0, b = 1;
  bool handoff_only = false;
  for (int k = 1; k < argc; ++k) {
    if (std::strcmp(argv[k], "--handoff-only") == 0) {
      handoff_only = true;
    } else if (std::strcmp(argv[k], "--cores") == 0 && k + 1 < argc) {
      if (std::sscanf(argv[++k], "%d,%d", &a, &b) != 2) {
        std::fprintf(stderr, "--cores: two core numbers, e.g. 0,1\n");
        return 2;
      }
    } else {
      std::fprintf(stderr, "unknown option %s (allowed: --cores A,B, --handoff-only)\n", argv[k]);
      return 2;
    }
  }
  if (std::thread::hardware_concurrency() < 2) {
    std::fprintf(stderr, "one core: no hand-off to measure\n");
  } else {
    std::printf("line handed from core %d to core %d: %.0f ns one way\n", a, b, handoff_ns(a, b));
  }
  if (handoff_only) return 0;
  std::printf("dependent load, random cycle through:\n");
  for (std::size_t kb : {32, 256, 1024, 4096, 16384, 65536, 262144})
    std::printf("  %7zu KB  %6.1f ns\n", kb, load_ns(kb * 1024));
  return 0;
}
