#include <gtest/gtest.h>
TEST(Dummy, X) { EXPECT_EQ(1, 1); }
