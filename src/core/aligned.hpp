#pragma once
// Storage for the arrays the hot loops stream through (the particles' fields, the contact
// system's pair lists), placed so that their layout does not depend on what the heap held
// before, and in huge pages where they are large.
//
// A std::vector's buffer lands wherever malloc puts it: after glibc's allocator has freed a
// large block it raises its mmap threshold, and the next arrays of that size come from the
// heap at any 16-byte offset. Two arrays a pass reads and writes side by side then sit at
// unrelated offsets in their pages, and a load can wait on an unrelated store whose address
// agrees in its low 12 bits (4K aliasing). On the project's machine the particles' update,
// one stream of loads and stores per field, took 0.52 s in one layout and 0.64 s in another
// (3D paper preset, 1 thread, 7,611 steps), decided by nothing more than the length of the
// run's paths; on this storage 0.39-0.42 s in every layout tried (engine_bench 3D +1%).
//
// Large blocks (64 KiB and more) start on a page plus an offset that steps by seven cache
// lines from one block to the next (no two fields at the same offset, nor in the same cache
// set); smaller ones on a cache line.
//
// Blocks of 4 MiB and more ask the kernel for transparent huge pages (madvise MADV_HUGEPAGE:
// Debian's THP mode is "madvise", without the call every array is in 4 KiB pages). A million
// particles hold some 500 MB of fields and pair lists, 120,000 small pages, far more than a
// TLB holds. With 2 MiB pages for the particles' fields and the pair lists, the 994k case of
// bench/scaling ran 74 -> 67-69 ns a particle-step in one hour of interleaved runs on the
// project's machine, and no faster than without them in the next (bench/README.md,
// thirty-second session); the 10k case is below the size. The blocks stay on a 4 KiB page plus
// their offset: the huge pages are the 2 MiB-aligned stretches inside each block.
#include <cstddef>
#include <limits>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace flexdem {

namespace detail {
/// Large blocks: a page plus an offset that differs from one block to the next (the k-th
/// large block at 64 + 448 (k mod 8) bytes: seven cache lines apart), the block's own
/// address kept just before the pointer handed out. Small ones: a cache line.
inline std::size_t& large_blocks() {
  static thread_local std::size_t k = 0;
  return k;
}
inline constexpr std::size_t kHugeBlock = std::size_t{4} << 20;  // from here on: huge pages asked for
inline void* allocate_aligned(std::size_t bytes, bool large) {
  if (!large) return ::operator new(bytes, std::align_val_t(64));
  const std::size_t offset = 64 + 448 * (large_blocks()++ % 8);
  if (bytes > static_cast<std::size_t>(std::numeric_limits<std::ptrdiff_t>::max()) - 4096) throw std::bad_alloc();
  char* base = static_cast<char*>(::operator new(bytes + offset, std::align_val_t(4096)));
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  // Advice only: a kernel without THP, or with none free, leaves ordinary pages.
  if (bytes >= kHugeBlock) (void)madvise(base, (bytes + offset) & ~std::size_t{4095}, MADV_HUGEPAGE);
#endif
  char* p = base + offset;
  reinterpret_cast<void**>(p)[-1] = base;
  return p;
}
inline void free_aligned(void* p, bool large) noexcept {
  if (!large) return ::operator delete(p, std::align_val_t(64));
  ::operator delete(reinterpret_cast<void**>(p)[-1], std::align_val_t(4096));
}
}  // namespace detail

template <class T>
struct PageAligned {
  using value_type = T;
  static constexpr std::size_t kLarge = 64 * 1024;

  PageAligned() = default;
  template <class U>
  constexpr PageAligned(const PageAligned<U>&) noexcept {}

  T* allocate(std::size_t n) { return static_cast<T*>(detail::allocate_aligned(n * sizeof(T), n * sizeof(T) >= kLarge)); }
  void deallocate(T* p, std::size_t n) noexcept { detail::free_aligned(p, n * sizeof(T) >= kLarge); }

  template <class U>
  friend constexpr bool operator==(const PageAligned&, const PageAligned<U>&) noexcept {
    return true;
  }
};

/// A std::vector on PageAligned storage.
template <class T>
using AlignedVector = std::vector<T, PageAligned<T>>;

/// A fixed-size array of a trivial type whose elements are not written when it is made: its
/// pages become resident only where it is written (fresh anonymous pages, mmap on Linux), so
/// a large array of which a pass writes a few stretches costs the memory of those only. Its
/// values are unspecified until written. (The force pass's per-thread halo: one array of n
/// forces per thread, of which a thread writes the slots its rows' partners hold outside its
/// own block, a few percent of them; zero-filled, the halos of 2 threads were 96 of the
/// 1,080 peak bytes per particle at 994k, bench/scaling.)
template <class T>
class UntouchedArray {
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);

 public:
  UntouchedArray() = default;
  explicit UntouchedArray(std::size_t n) : size_(n) {
    if (n == 0) return;
    bytes_ = n * sizeof(T);
#if defined(__linux__)
    void* p = mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) throw std::bad_alloc();
    data_ = static_cast<T*>(p);
#else
    data_ = static_cast<T*>(::operator new(bytes_, std::align_val_t(64)));
#endif
  }
  UntouchedArray(UntouchedArray&& o) noexcept
      : data_(std::exchange(o.data_, nullptr)), size_(std::exchange(o.size_, 0)), bytes_(std::exchange(o.bytes_, 0)) {}
  UntouchedArray& operator=(UntouchedArray&& o) noexcept {
    if (this != &o) {
      release();
      data_ = std::exchange(o.data_, nullptr);
      size_ = std::exchange(o.size_, 0);
      bytes_ = std::exchange(o.bytes_, 0);
    }
    return *this;
  }
  UntouchedArray(const UntouchedArray&) = delete;
  UntouchedArray& operator=(const UntouchedArray&) = delete;
  ~UntouchedArray() { release(); }

  std::size_t size() const { return size_; }
  T* data() { return data_; }
  T& operator[](std::size_t i) { return data_[i]; }
  const T& operator[](std::size_t i) const { return data_[i]; }

 private:
  void release() noexcept {
    if (!data_) return;
#if defined(__linux__)
    munmap(data_, bytes_);
#else
    ::operator delete(data_, std::align_val_t(64));
#endif
    data_ = nullptr;
  }
  T* data_ = nullptr;
  std::size_t size_ = 0, bytes_ = 0;
};

}  // namespace flexdem
