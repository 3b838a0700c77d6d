// The checkpoint archive: what is saved loads back, and a corrupt count is refused.
#include "io/archive.hpp"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace flexdem {
namespace {

TEST(Archive, ManyShortStringsLoadBack) {
  // Snapshot names ("000012", 14 bytes each with the length) are shorter than a std::string
  // object: a bound on the count by sizeof(std::string) refused every checkpoint of a run with
  // two snapshots or more (found resuming the 3D paper preset).
  std::vector<std::string> names;
  for (int k = 0; k < 40; ++k) names.push_back(std::to_string(100000 + k));
  std::vector<bool> flags{true, false, true};
  std::vector<double> values{1.5, -2.0};
  Archive out = Archive::saver();
  out.vec(names), out.vec(flags), out.vec(values);

  std::vector<std::string> names_in;
  std::vector<bool> flags_in;
  std::vector<double> values_in;
  Archive in = Archive::loader(out.bytes());
  in.vec(names_in), in.vec(flags_in), in.vec(values_in);
  EXPECT_EQ(names_in, names);
  EXPECT_EQ(flags_in, flags);
  EXPECT_EQ(values_in, values);
}

TEST(Archive, ACountBeyondTheBytesLeftIsTruncation) {
  std::vector<double> values{1.0, 2.0, 3.0};
  Archive out = Archive::saver();
  out.vec(values);
  std::string bytes = out.bytes();
  bytes.resize(bytes.size() - 1);  // the last double cut short
  std::vector<double> got;
  Archive in = Archive::loader(bytes);
  EXPECT_THROW(in.vec(got), InputError);
  std::uint64_t huge = ~std::uint64_t{0};
  Archive counted = Archive::saver();
  counted.pod(huge);
  std::vector<std::string> strings;
  Archive in2 = Archive::loader(counted.bytes());
  EXPECT_THROW(in2.vec(strings), InputError);  // refused before any allocation
}

}  // namespace
}  // namespace flexdem
