#include "envs/tabular_mdp.h"

#include <utility>

#include "absl/status/status.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::envs {
namespace {

using ::testing::HasSubstr;
using ::testing::UnorderedElementsAre;
using testing_helpers::IsOutcome;
using testing_helpers::OutcomesOf;

constexpr RewardTerm kStep{-1.0, 0.0};
constexpr RewardTerm kGoal{500.0, -1.0};

// A valid 2-state, 2-action MDP: state 0 live, state 1 a dead goal.
MdpBuilder ValidBuilder() {
  MdpBuilder b(2, 2, 10);
  b.AddOutcome(0, 0, 0.5, 0, kStep, false);
  b.AddOutcome(0, 0, 0.5, 1, kGoal, true);
  b.AddOutcome(0, 1, 1.0, 0, kStep, false);
  b.AddDeadState(1);
  b.AddStart(0, 1.0);
  return b;
}

TEST(MdpBuilderTest, BuildsAValidMdp) {
  auto mdp = ValidBuilder().Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  EXPECT_EQ(mdp->num_states(), 2);
  EXPECT_EQ(mdp->num_actions(), 2);
  EXPECT_EQ(mdp->num_pairs(), 4);
  EXPECT_EQ(mdp->max_steps(), 10);
  EXPECT_FALSE(mdp->deterministic());
  EXPECT_FALSE(mdp->certain());
  EXPECT_THAT(OutcomesOf(*mdp, 0, 0), UnorderedElementsAre(IsOutcome(0, 0.5, false),
                                                           IsOutcome(1, 0.5, true)));
  EXPECT_THAT(OutcomesOf(*mdp, 0, 1), UnorderedElementsAre(IsOutcome(0, 1.0, false)));
  EXPECT_THAT(mdp->start_states(), ::testing::ElementsAre(0));
  EXPECT_THAT(mdp->start_probabilities(), ::testing::ElementsAre(1.0));
}

TEST(MdpBuilderTest, DeadStateHasTerminalSelfLoopWithZeroReward) {
  auto mdp = ValidBuilder().Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  EXPECT_TRUE(mdp->is_live(0));
  EXPECT_FALSE(mdp->is_live(1));
  EXPECT_EQ(mdp->num_live_states(), 1);
  for (int a = 0; a < 2; ++a) {
    const auto outcomes = OutcomesOf(*mdp, 1, a);
    ASSERT_THAT(outcomes, UnorderedElementsAre(IsOutcome(1, 1.0, true)));
    EXPECT_EQ(mdp->Reward(outcomes[0], 1), 0.0);
    EXPECT_EQ(mdp->Reward(outcomes[0], 7), 0.0);
  }
}

TEST(MdpBuilderTest, RewardIsConstantPlusPerStepTimesT) {
  auto mdp = ValidBuilder().Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  for (const Outcome& o : OutcomesOf(*mdp, 0, 0)) {
    if (o.terminal) {
      // kGoal = {500, -1}: 500 - t.
      EXPECT_EQ(mdp->Reward(o, 1), 499.0);
      EXPECT_EQ(mdp->Reward(o, 10), 490.0);
    } else {
      EXPECT_EQ(mdp->Reward(o, 1), -1.0);
      EXPECT_EQ(mdp->Reward(o, 10), -1.0);
    }
  }
}

TEST(MdpBuilderTest, MergesOutcomesWithSameNextStateRewardAndTermination) {
  MdpBuilder b(3, 1, 5);
  // Three quarters of the way to state 1 in two pieces: merged into one outcome of 0.75.
  b.AddOutcome(0, 0, 0.25, 1, kStep, false);
  b.AddOutcome(0, 0, 0.5, 1, kStep, false);
  // Same next state, but terminal: a separate outcome.
  b.AddOutcome(0, 0, 0.125, 1, kStep, true);
  // Same next state, not terminal, different reward: a separate outcome.
  b.AddOutcome(0, 0, 0.125, 1, kGoal, false);
  b.AddOutcome(1, 0, 1.0 / 3.0, 2, kStep, false);
  b.AddOutcome(1, 0, 1.0 / 3.0, 2, kStep, false);
  b.AddOutcome(1, 0, 1.0 / 3.0, 2, kStep, false);
  b.AddOutcome(2, 0, 1.0, 2, kStep, false);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  EXPECT_THAT(OutcomesOf(*mdp, 0, 0),
              UnorderedElementsAre(IsOutcome(1, 0.75, false), IsOutcome(1, 0.125, true),
                                   IsOutcome(1, 0.125, false)));
  EXPECT_THAT(OutcomesOf(*mdp, 1, 0), UnorderedElementsAre(IsOutcome(2, 1.0, false)));
  // Two distinct rewards in the palette, each stored once.
  EXPECT_EQ(mdp->reward_terms().size(), 2u);
  EXPECT_EQ(mdp->max_branching(), 3);
}

TEST(MdpBuilderTest, ADeterministicMdpKeepsNeitherOffsetsNorProbabilities) {
  // Every pair one outcome of probability 1 (GridWorld's shape): pair p's outcome is
  // transition p, and every outcome reads as certain.
  MdpBuilder b(3, 2, 10);
  b.AddOutcome(0, 0, 1.0, 1, kStep, false);
  b.AddOutcome(0, 1, 1.0, 0, kStep, false);
  b.AddOutcome(1, 0, 1.0, 2, kGoal, true);
  b.AddOutcome(1, 1, 1.0, 0, kStep, false);
  b.AddDeadState(2);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  EXPECT_TRUE(mdp->deterministic());
  EXPECT_TRUE(mdp->certain());
  EXPECT_EQ(mdp->transitions().size(), 6u);
  EXPECT_TRUE(mdp->probabilities().empty());
  EXPECT_EQ(mdp->max_branching(), 1);
  EXPECT_THAT(OutcomesOf(*mdp, 0, 0), UnorderedElementsAre(IsOutcome(1, 1.0, false)));
  EXPECT_THAT(OutcomesOf(*mdp, 1, 0), UnorderedElementsAre(IsOutcome(2, 1.0, true)));
  EXPECT_THAT(OutcomesOf(*mdp, 2, 1), UnorderedElementsAre(IsOutcome(2, 1.0, true)));
  EXPECT_EQ(mdp->Reward(mdp->outcomes(1, 0)[0], 3), 497.0);
  for (int p = 0; p < mdp->num_pairs(); ++p) {
    EXPECT_EQ(mdp->outcome_begin(p), static_cast<uint32_t>(p));
    EXPECT_EQ(mdp->outcome_end(p), static_cast<uint32_t>(p) + 1);
  }
}

TEST(MdpBuilderTest, OneOutcomeAPairWithAProbabilityShortOfOneKeepsItsProbabilities) {
  // Within the row-sum tolerance of 1 but not 1: still one outcome a pair (no offsets), and
  // the probability read back is the one given.
  constexpr double kAlmostOne = 1.0 - 1e-12;
  MdpBuilder b(2, 1, 10);
  b.AddOutcome(0, 0, kAlmostOne, 1, kGoal, true);
  b.AddDeadState(1);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  EXPECT_TRUE(mdp->deterministic());
  EXPECT_FALSE(mdp->certain());
  EXPECT_EQ(mdp->outcomes(0, 0)[0].probability, kAlmostOne);
  EXPECT_EQ(mdp->outcomes(1, 0)[0].probability, 1.0);
}

TEST(MdpBuilderTest, ProbabilitiesNotSummingToOneAreAnError) {
  MdpBuilder b(1, 1, 5);
  b.AddOutcome(0, 0, 0.6, 0, kStep, false);
  b.AddOutcome(0, 0, 0.3, 0, kGoal, true);  // 0.9 in all
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_FALSE(mdp.ok());
  EXPECT_THAT(mdp.status().message(), HasSubstr("state 0 action 0"));
  EXPECT_THAT(mdp.status().message(), HasSubstr("sum to 0.9"));
}

TEST(MdpBuilderTest, PairWithoutOutcomesIsAnError) {
  MdpBuilder b(1, 2, 5);
  b.AddOutcome(0, 0, 1.0, 0, kStep, false);  // action 1 has none
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_FALSE(mdp.ok());
  EXPECT_THAT(mdp.status().message(), HasSubstr("state 0 action 1"));
}

TEST(MdpBuilderTest, StartOnADeadStateIsAnError) {
  MdpBuilder b(2, 1, 5);
  b.AddOutcome(0, 0, 1.0, 1, kGoal, true);
  b.AddDeadState(1);
  b.AddStart(1, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_FALSE(mdp.ok());
  EXPECT_EQ(mdp.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(mdp.status().message(), HasSubstr("start state 1 is not a live state"));
}

TEST(MdpBuilderTest, StartDistributionMustSumToOne) {
  MdpBuilder b(2, 1, 5);
  b.AddOutcome(0, 0, 1.0, 1, kStep, false);
  b.AddOutcome(1, 0, 1.0, 0, kStep, false);
  b.AddStart(0, 0.5);
  b.AddStart(1, 0.25);
  auto mdp = std::move(b).Build();
  ASSERT_FALSE(mdp.ok());
  EXPECT_THAT(mdp.status().message(), HasSubstr("start probabilities sum to 0.75"));
}

TEST(MdpBuilderTest, NoStartIsAnError) {
  MdpBuilder b(1, 1, 5);
  b.AddOutcome(0, 0, 1.0, 0, kStep, false);
  auto mdp = std::move(b).Build();
  ASSERT_FALSE(mdp.ok());
  EXPECT_THAT(mdp.status().message(), HasSubstr("no start"));
}

TEST(MdpBuilderTest, StartOutOfRangeIsAnError) {
  MdpBuilder b(1, 1, 5);
  b.AddOutcome(0, 0, 1.0, 0, kStep, false);
  b.AddStart(3, 1.0);
  EXPECT_FALSE(std::move(b).Build().ok());
}

TEST(MdpBuilderTest, NextStateOutOfRangeIsAnError) {
  MdpBuilder b(2, 1, 5);
  b.AddOutcome(0, 0, 1.0, 2, kStep, false);  // there is no state 2
  b.AddOutcome(1, 0, 1.0, 1, kStep, false);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_FALSE(mdp.ok());
  EXPECT_THAT(mdp.status().message(), HasSubstr("bad outcome"));
}

TEST(MdpBuilderTest, NonPositiveProbabilityIsAnError) {
  MdpBuilder b(2, 1, 5);
  b.AddOutcome(0, 0, 1.0, 1, kStep, false);
  b.AddOutcome(0, 0, 0.0, 0, kGoal, true);
  b.AddOutcome(1, 0, 1.0, 1, kStep, false);
  b.AddStart(0, 1.0);
  EXPECT_FALSE(std::move(b).Build().ok());
}

TEST(MdpBuilderTest, OutOfOrderOutcomesAreAnError) {
  MdpBuilder b(2, 1, 5);
  b.AddOutcome(1, 0, 1.0, 1, kStep, false);
  b.AddOutcome(0, 0, 1.0, 0, kStep, false);  // pair 0 after pair 1
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_FALSE(mdp.ok());
  EXPECT_THAT(mdp.status().message(), HasSubstr("out of (state, action) order"));
}

TEST(MdpBuilderTest, OutcomeForAStateOutOfRangeIsAnError) {
  MdpBuilder b(1, 1, 5);
  b.AddOutcome(0, 0, 1.0, 0, kStep, false);
  b.AddOutcome(0, 1, 1.0, 0, kStep, false);  // there is no action 1
  b.AddStart(0, 1.0);
  EXPECT_FALSE(std::move(b).Build().ok());
}

TEST(MdpBuilderTest, EmptyOrCaplessMdpIsAnError) {
  EXPECT_FALSE(MdpBuilder(0, 1, 5).Build().ok());
  EXPECT_FALSE(MdpBuilder(1, 0, 5).Build().ok());
  MdpBuilder b(1, 1, 0);
  b.AddOutcome(0, 0, 1.0, 0, kStep, false);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_FALSE(mdp.ok());
  EXPECT_THAT(mdp.status().message(), HasSubstr("max_steps must be positive"));
}

TEST(TabularMdpTest, ReturnScaleAndBounds) {
  auto mdp = ValidBuilder().Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  // Rewards: {-1, 0} a step, {500, -1} at the goal, {0, 0} in the dead state; cap 10.
  // Scale: the largest |constant| = 500.
  EXPECT_EQ(mdp->return_scale(), 500.0);
  // Worst reward at any step is -1 (goal: 500 - 10 = 490 at worst): 10 x -1.
  EXPECT_EQ(mdp->return_lower_bound(), -10.0);
  // Best reward at any step is 500 - 1 = 499: 10 x 499.
  EXPECT_EQ(mdp->return_upper_bound(), 4990.0);
  EXPECT_EQ(mdp->max_branching(), 2);
}

TEST(TabularMdpTest, DefaultConstructedIsEmpty) {
  const TabularMdp mdp;
  EXPECT_EQ(mdp.num_states(), 0);
  EXPECT_EQ(mdp.num_pairs(), 0);
}

}  // namespace
}  // namespace erpo::envs
