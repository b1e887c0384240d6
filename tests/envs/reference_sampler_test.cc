#include "tests/envs/reference_sampler.h"

#include <utility>

#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::envs {
namespace {

// A corridor 0 -> 1 -> 2 (goal, dead) with action 0 "forward" (reward -1 a step, the goal
// step earns 10 - t) and action 1 "stay" (reward 2); cap 4.
TabularMdp Corridor() {
  MdpBuilder b(3, 2, 4);
  b.AddOutcome(0, 0, 1.0, 1, RewardTerm{-1.0, 0.0}, false);
  b.AddOutcome(0, 1, 1.0, 0, RewardTerm{2.0, 0.0}, false);
  b.AddOutcome(1, 0, 1.0, 2, RewardTerm{10.0, -1.0}, true);
  b.AddOutcome(1, 1, 1.0, 1, RewardTerm{2.0, 0.0}, false);
  b.AddDeadState(2);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return mdp.ok() ? *std::move(mdp) : TabularMdp{};
}

TEST(ReferenceSamplerTest, TerminalTransitionEndsTheEpisode) {
  const TabularMdp mdp = Corridor();
  CounterRng rng(1);
  // Forward twice: -1, then the goal at step 2: 10 - 2 = 8. Return 7.
  const SampledEpisode e =
      SampleEpisode(mdp, PolicyTable::Deterministic(2, std::vector<int>{0, 0, 0}), rng);
  EXPECT_EQ(e.steps, 2);
  EXPECT_TRUE(e.terminated);
  EXPECT_DOUBLE_EQ(e.total_return, 7.0);
}

TEST(ReferenceSamplerTest, StepCapTruncates) {
  const TabularMdp mdp = Corridor();
  CounterRng rng(1);
  // Stay for the whole cap: 4 x 2.
  const SampledEpisode e =
      SampleEpisode(mdp, PolicyTable::Deterministic(2, std::vector<int>{1, 1, 0}), rng);
  EXPECT_EQ(e.steps, 4);
  EXPECT_FALSE(e.terminated);
  EXPECT_DOUBLE_EQ(e.total_return, 8.0);
}

TEST(ReferenceSamplerTest, RandomPolicyIsReproducibleAndCoversBothActions) {
  const TabularMdp mdp = Corridor();
  const PolicyTable uniform = PolicyTable::Uniform(3, 2);
  CounterRng a(StreamKey(9));
  CounterRng b(StreamKey(9));
  bool saw_goal = false;
  bool saw_cap = false;
  for (int i = 0; i < 200; ++i) {
    const SampledEpisode x = SampleEpisode(mdp, uniform, a);
    const SampledEpisode y = SampleEpisode(mdp, uniform, b);
    EXPECT_EQ(x.steps, y.steps);
    EXPECT_EQ(x.total_return, y.total_return);
    saw_goal |= x.terminated;
    saw_cap |= !x.terminated;
    EXPECT_LE(x.steps, 4);
  }
  EXPECT_TRUE(saw_goal);
  EXPECT_TRUE(saw_cap);
}

}  // namespace
}  // namespace erpo::envs
