// The lanes helpers: what the kernels read side by side must be what they would read one by one.
#include <gtest/gtest.h>

#include <vector>

#include "core/simd.hpp"

namespace flexdem {
namespace {

template <class T>
void expect_load3_reads_each_component_of_each_vector() {
  constexpr int L = simd::lanes<T>;
  std::vector<double> q(3 * L);
  for (std::size_t k = 0; k < q.size(); ++k) q[k] = 1.0 + 0.5 * static_cast<double>(k);  // all distinct
  T out[3];
  simd::load3(q.data(), out);
  for (int d = 0; d < 3; ++d)
    for (int l = 0; l < L; ++l)
      EXPECT_EQ(simd::lane(out[d], l), q[static_cast<std::size_t>(3 * l + d)]) << "component " << d << ", lane " << l;
}

TEST(Simd, Load3TakesConsecutiveThreeVectorsApartByComponent) {
  expect_load3_reads_each_component_of_each_vector<simd::wide>();
  expect_load3_reads_each_component_of_each_vector<double>();
}

}  // namespace
}  // namespace flexdem
