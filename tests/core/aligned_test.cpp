// The particles' storage: where its blocks start does not depend on what the heap held.
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "core/aligned.hpp"
#include "core/vec.hpp"
#include "particles/particle_store.hpp"

namespace flexdem {
namespace {

std::uintptr_t page_offset(const void* p) { return reinterpret_cast<std::uintptr_t>(p) % 4096; }

TEST(AlignedVector, LargeBlocksStartAtStaggeredCacheLinesWhateverTheHeapHeld) {
  // Small blocks in between, of odd sizes: with std::allocator they move the large ones about.
  std::vector<std::vector<char>> litter;
  std::set<std::uintptr_t> offsets;
  std::vector<AlignedVector<Vec3>> blocks;
  for (int k = 0; k < 8; ++k) {
    litter.emplace_back(static_cast<std::size_t>(17 + 31 * k));
    blocks.emplace_back(27588);  // (the paper's triaxial specimen)
    const Vec3* p = blocks.back().data();
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(p) % 64, 0u);
    EXPECT_EQ(page_offset(p) % 448, 64u % 448);  // 64 + 448 k
    offsets.insert(page_offset(p));
  }
  EXPECT_EQ(offsets.size(), 8u);  // eight blocks, eight offsets: no two fields at the same one
  AlignedVector<double> small(100);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(small.data()) % 64, 0u);
}

TEST(AlignedVector, GrowsCopiesAndFreesLikeAVector) {
  AlignedVector<double> v;
  for (int i = 0; i < 100000; ++i) v.push_back(i);  // small to large, reallocated on the way
  AlignedVector<double> w = v;
  w.resize(10);
  w.shrink_to_fit();
  double sum = 0.0;
  for (double x : v) sum += x;
  EXPECT_EQ(sum, 99999.0 * 100000.0 / 2.0);
  EXPECT_EQ(w.back(), 9.0);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(v.data()) % 64, 0u);
}

TEST(AlignedVector, TheParticlesFieldsAreOnIt) {
  ParticleStore<3> p;
  for (std::size_t i = 0; i < 5000; ++i) p.add(i, Vec3{{double(i), 0.0, 0.0}}, 0.5, 2650.0);
  for (const void* field : {static_cast<const void*>(p.position.data()), static_cast<const void*>(p.velocity.data()),
                            static_cast<const void*>(p.force.data()), static_cast<const void*>(p.mass.data())})
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(field) % 64, 0u);
}

/// The VmFlags of the mapping of this process that holds `p` (/proc/self/smaps), "" if none.
std::string mapping_flags(const void* p) {
  std::ifstream smaps("/proc/self/smaps");
  const auto at = reinterpret_cast<std::uintptr_t>(p);
  bool inside = false;
  for (std::string line; std::getline(smaps, line);) {
    std::uintptr_t lo = 0, hi = 0;
    char dash = 0;
    std::istringstream head(line);
    if (head >> std::hex >> lo >> dash >> hi && dash == '-') {
      inside = lo <= at && at < hi;
      continue;
    }
    if (inside && line.rfind("VmFlags:", 0) == 0) return line;
  }
  return "";
}

TEST(AlignedVector, LargeBlocksAskForHugePages) {
  if (!std::filesystem::exists("/sys/kernel/mm/transparent_hugepage/enabled"))
    GTEST_SKIP() << "no transparent huge pages in this kernel";
  AlignedVector<Vec3> big(1u << 20);  // 24 MiB: the pages of a million particles' positions
  const std::string flags = mapping_flags(big.data() + big.size() / 2);
  ASSERT_FALSE(flags.empty());
  EXPECT_NE(flags.find(" hg"), std::string::npos) << flags;  // MADV_HUGEPAGE on its mapping
}

}  // namespace
}  // namespace flexdem
