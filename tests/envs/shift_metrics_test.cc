#include "envs/shift_metrics.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::envs {
namespace {

using ::testing::HasSubstr;
using testing_helpers::BuildFromText;
using testing_helpers::CatalogueEnvironment;

TabularMdp Lake(absl::string_view options, absl::string_view map) {
  auto env = BuildFromText(absl::StrCat("family: frozenlake\n", options, "map:\n", map));
  EXPECT_TRUE(env.ok()) << env.status();
  return env.ok() ? env->mdp : TabularMdp{};
}

TEST(ShiftMetricsTest, IdenticalDynamicsHaveNoShift) {
  const Environment* env = CatalogueEnvironment("frozenlake/level3");
  ASSERT_NE(env, nullptr);
  auto shift = MeasureShift(env->mdp, env->mdp);
  ASSERT_TRUE(shift.ok()) << shift.status();
  EXPECT_EQ(shift->mean_tv, 0.0);
  EXPECT_EQ(shift->max_tv, 0.0);
  EXPECT_EQ(shift->pairs_changed, 0);
  // Live states x actions.
  EXPECT_EQ(shift->pairs_compared, env->mdp.num_live_states() * 4);
}

// 3 x 3 lakes, states row * 3 + col; the shift makes the centre (4) a hole:
//   SFF      SFF
//   FFF  ->  FHF
//   FFG      FFG
// Compared pairs: the 8 states live in the base (all but the goal 8), x 4 actions = 32.
constexpr char kOpen[] = "SFF\nFFF\nFFG\n";
constexpr char kHole[] = "SFF\nFHF\nFFG\n";

TEST(ShiftMetricsTest, OneHoleOnANonSlipperyLake) {
  // Changed: the 4 actions of the new hole (moves -> terminal self-loop: TV 1), and the one
  // action of each of its 4 neighbours that steps into it (to 4 -> to 4 and terminal: TV 1).
  // Mean = 8 / 32 = 0.25, max 1.
  auto shift = MeasureShift(Lake("slippery: false\n", kOpen), Lake("slippery: false\n", kHole));
  ASSERT_TRUE(shift.ok()) << shift.status();
  EXPECT_EQ(shift->pairs_compared, 32);
  EXPECT_EQ(shift->pairs_changed, 8);
  EXPECT_DOUBLE_EQ(shift->mean_tv, 0.25);
  EXPECT_DOUBLE_EQ(shift->max_tv, 1.0);
}

TEST(ShiftMetricsTest, OneHoleOnASlipperyLake) {
  // The hole's 4 pairs: TV 1 each. A neighbour, e.g. state 1 (top middle), reaches 4 with
  // probability 1/3 under Left (slips Down), Down and Right (slips Down), and never under Up
  // (Right, Up, Left): 3 pairs with TV 1/3. The same for the neighbours 3, 5 and 7.
  // Total TV = 4 + 4 * 3 * (1/3) = 8 over 32 pairs: mean 0.25; 16 pairs changed; max 1.
  auto shift = MeasureShift(Lake("", kOpen), Lake("", kHole));
  ASSERT_TRUE(shift.ok()) << shift.status();
  EXPECT_EQ(shift->pairs_compared, 32);
  EXPECT_EQ(shift->pairs_changed, 16);
  EXPECT_NEAR(shift->mean_tv, 0.25, 1e-12);
  EXPECT_DOUBLE_EQ(shift->max_tv, 1.0);
}

TEST(ShiftMetricsTest, OneHoleInACorner) {
  // A hole in the top right corner (state 2) of a slippery lake: its own 4 pairs count 1 each;
  // its two neighbours 1 and 5 step into it with 1/3 under three actions each, as above:
  // total = 4 + 2 * 3 * (1/3) = 6 over 32 pairs, 10 of them changed.
  auto shift = MeasureShift(Lake("", kOpen), Lake("", "SFH\nFFF\nFFG\n"));
  ASSERT_TRUE(shift.ok()) << shift.status();
  EXPECT_EQ(shift->pairs_compared, 32);
  EXPECT_EQ(shift->pairs_changed, 10);
  EXPECT_NEAR(shift->mean_tv, 6.0 / 32.0, 1e-12);
}

TEST(ShiftMetricsTest, RewardChangesAreNotAShift) {
  // The Gymnasium cliff penalty changes rewards only; TV is over (next state, episode ends).
  const char kCliff[] = "map:\n....\nSCCG\n";
  auto paper = BuildFromText(absl::StrCat("family: cliffwalking\n", kCliff));
  auto gym = BuildFromText(absl::StrCat("family: cliffwalking\nreward: gymnasium\n", kCliff));
  ASSERT_TRUE(paper.ok() && gym.ok());
  auto shift = MeasureShift(paper->mdp, gym->mdp);
  ASSERT_TRUE(shift.ok()) << shift.status();
  EXPECT_EQ(shift->mean_tv, 0.0);
  EXPECT_EQ(shift->pairs_changed, 0);
}

TEST(ShiftMetricsTest, SymmetricInItsArguments) {
  auto forward = MeasureShift(Lake("", kOpen), Lake("", kHole));
  auto backward = MeasureShift(Lake("", kHole), Lake("", kOpen));
  ASSERT_TRUE(forward.ok() && backward.ok());
  EXPECT_DOUBLE_EQ(forward->mean_tv, backward->mean_tv);
  EXPECT_EQ(forward->pairs_compared, backward->pairs_compared);
}

TEST(ShiftMetricsTest, DifferentShapesAreAnError) {
  auto shift = MeasureShift(Lake("", kOpen), Lake("", "SFFF\nFFFG\n"));
  ASSERT_FALSE(shift.ok());
  EXPECT_THAT(shift.status().message(), HasSubstr("different shapes"));
}

}  // namespace
}  // namespace erpo::envs
