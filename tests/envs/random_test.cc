#include "envs/random.h"

#include <set>
#include <vector>

#include "gtest/gtest.h"

namespace erpo::envs {
namespace {

TEST(RandomTest, DrawsAreAFunctionOfKeyAndCounter) {
  CounterRng a(StreamKey(1, 2, 3));
  CounterRng b(StreamKey(1, 2, 3));
  std::vector<uint64_t> draws;
  for (int i = 0; i < 5; ++i) {
    draws.push_back(a.NextU64());
    EXPECT_EQ(draws.back(), b.NextU64());
  }
  EXPECT_EQ(a.counter(), 5u);
  // Draw n is computable without the ones before it.
  CounterRng skip(StreamKey(1, 2, 3), 3);
  EXPECT_EQ(skip.NextU64(), draws[3]);
  // Draw n is Mix64(key + n * golden), as documented.
  const uint64_t key = StreamKey(1, 2, 3);
  EXPECT_EQ(draws[2], Mix64(key + 2 * 0x9E3779B97F4A7C15ULL));
}

TEST(RandomTest, DistinctTuplesGiveDistinctKeys) {
  std::set<uint64_t> keys;
  for (uint64_t a = 0; a < 4; ++a) {
    for (uint64_t b = 0; b < 4; ++b) {
      for (uint64_t c = 0; c < 4; ++c) keys.insert(StreamKey(a, b, c));
    }
  }
  EXPECT_EQ(keys.size(), 64u);
  EXPECT_NE(StreamKey(1, 2), StreamKey(2, 1));
}

TEST(RandomTest, RangesAndRoughUniformity) {
  CounterRng rng(StreamKey(42));
  constexpr int kDraws = 60000;
  int counts[6] = {};
  double sum = 0.0;
  for (int i = 0; i < kDraws; ++i) {
    const double u = rng.NextDouble();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
    const uint64_t k = rng.NextBelow(6);
    ASSERT_LT(k, 6u);
    ++counts[k];
  }
  // Mean of U(0,1): 0.5 with sd sqrt(1/12/60000) ~ 0.0012; allow 5 sd.
  EXPECT_NEAR(sum / kDraws, 0.5, 0.006);
  // Each face ~ Binomial(60000, 1/6): mean 10000, sd ~91; allow 5 sd.
  for (const int c : counts) EXPECT_NEAR(c, 10000, 460);
  EXPECT_EQ(rng.NextBelow(1), 0u);
}

TEST(RandomTest, UsableAtCompileTime) {
  constexpr uint64_t kFirst = CounterRng(7).NextU64();
  static_assert(kFirst == Mix64(7));
  EXPECT_EQ(kFirst, Mix64(7));
}

}  // namespace
}  // namespace erpo::envs
