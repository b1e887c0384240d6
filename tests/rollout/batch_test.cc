#include "rollout/batch.h"

#include <cmath>
#include <cstdint>

#include "gtest/gtest.h"

namespace erpo::rollout {
namespace {

constexpr double kUnit = 1.0 / FixedSum::kScale;  // 2^-32, the sums' resolution

TEST(FixedSumTest, ValuesAtTheEdgesOfTheRangeAreExact) {
  const double largest = FixedSum::kMaxMagnitude - kUnit;  // the largest multiple of 2^-32 below 2^30
  FixedSum up;
  up.Add(largest);
  EXPECT_EQ(up.value(), largest);
  FixedSum down;
  down.Add(-largest);
  EXPECT_EQ(down.value(), -largest);
  // 2^30 itself is outside the range the callers keep to (CheckBatch, PrepareAdaptation), but
  // still below the 2^31 where x * 2^32 no longer fits the int64 it is rounded through.
  FixedSum edge;
  edge.Add(FixedSum::kMaxMagnitude);
  EXPECT_EQ(edge.value(), FixedSum::kMaxMagnitude);
}

TEST(FixedSumTest, RoundsHalfAwayFromZeroToTheResolution) {
  FixedSum half_up;
  half_up.Add(kUnit / 2);
  EXPECT_EQ(half_up.value(), kUnit);
  FixedSum half_down;
  half_down.Add(-kUnit / 2);
  EXPECT_EQ(half_down.value(), -kUnit);
  FixedSum below_half;
  below_half.Add(kUnit * 0.49);
  EXPECT_EQ(below_half.value(), 0.0);
}

// The 128-bit sum does not overflow where a 64-bit one would: 2^20 values of nearly 2^30 make
// a raw sum near 2^82.
TEST(FixedSumTest, ManyLargeValuesSumWithoutOverflowInAnyOrder) {
  const double largest = FixedSum::kMaxMagnitude - kUnit;
  FixedSum forward;
  FixedSum mixed;
  constexpr int kTimes = 1 << 20;
  for (int i = 0; i < kTimes; ++i) forward.Add(largest);
  for (int i = 0; i < kTimes; ++i) {
    mixed.Add(i % 2 == 0 ? largest : -largest);
    mixed.Add(i % 2 == 0 ? largest : largest);
  }
  EXPECT_NE(forward.high(), 0);  // the sum needs the high half
  EXPECT_EQ(forward.Mean(kTimes), largest);
  EXPECT_EQ(mixed, forward);  // same values, other order: the same bits
  EXPECT_EQ(FixedSum::FromHalves(forward.high(), forward.low()), forward);
}

}  // namespace
}  // namespace erpo::rollout
