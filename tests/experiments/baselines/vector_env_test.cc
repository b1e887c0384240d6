#include "experiments/baselines/vector_env.h"

#include <memory>
#include <vector>

#include "envs/tabular_mdp.h"
#include "gtest/gtest.h"

namespace erpo::baselines {
namespace {

// A corridor 0 -> 1 -> 2 (terminal, reward 10) with action 0 "forward" and 1 "stay"; cap 4.
std::shared_ptr<const envs::TabularMdp> Corridor(double goal_reward = 10.0) {
  envs::MdpBuilder b(3, 2, 4);
  b.AddOutcome(0, 0, 1.0, 1, {0, 0}, false);
  b.AddOutcome(0, 1, 1.0, 0, {0, 0}, false);
  b.AddOutcome(1, 0, 1.0, 2, {goal_reward, 0}, true);
  b.AddOutcome(1, 1, 1.0, 1, {0, 0}, false);
  b.AddDeadState(2);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return std::make_shared<const envs::TabularMdp>(*std::move(mdp));
}

TEST(VectorEnvTest, StepsResetsOnTerminalAndCountsSteps) {
  auto env = VectorEnv::Create({Corridor()}, 2, 7);
  ASSERT_TRUE(env.ok()) << env.status();
  EXPECT_EQ(env->state(0), 0);
  auto t = env->Step(0, 0);
  EXPECT_EQ(t.next_state, 1);
  EXPECT_FALSE(t.terminal);
  t = env->Step(0, 0);
  EXPECT_TRUE(t.terminal);
  EXPECT_DOUBLE_EQ(t.reward, 10.0);
  EXPECT_EQ(env->state(0), 0);  // reset to the start
  EXPECT_EQ(env->state(1), 0);  // the other env did not move
  EXPECT_EQ(env->env_steps(), 2);
  EXPECT_EQ(env->episodes_completed(), 1);
}

TEST(VectorEnvTest, TruncatesAtTheStepCap) {
  auto env = VectorEnv::Create({Corridor()}, 1, 7);
  ASSERT_TRUE(env.ok());
  for (int i = 0; i < 3; ++i) EXPECT_FALSE(env->Step(0, 1).truncated);
  const auto t = env->Step(0, 1);
  EXPECT_TRUE(t.truncated);
  EXPECT_FALSE(t.terminal);
  EXPECT_EQ(t.next_state, 0);
  EXPECT_EQ(env->episodes_completed(), 1);
}

TEST(VectorEnvTest, DrawsEachEpisodesVariant) {
  auto env = VectorEnv::Create({Corridor(10.0), Corridor(20.0)}, 1, 3);
  ASSERT_TRUE(env.ok());
  int seen[2] = {0, 0};
  for (int episode = 0; episode < 200; ++episode) {
    env->Step(0, 0);
    const double reward = env->Step(0, 0).reward;
    ++seen[reward == 20.0 ? 1 : 0];
  }
  EXPECT_GT(seen[0], 60);
  EXPECT_GT(seen[1], 60);
}

TEST(VectorEnvTest, RefusesBadShapes) {
  envs::MdpBuilder b(2, 2, 4);
  b.AddOutcome(0, 0, 1.0, 1, {1, 0}, true);
  b.AddOutcome(0, 1, 1.0, 0, {0, 0}, false);
  b.AddDeadState(1);
  b.AddStart(0, 1.0);
  auto other = std::make_shared<const envs::TabularMdp>(*std::move(b).Build());
  EXPECT_FALSE(VectorEnv::Create({Corridor(), other}, 1, 1).ok());
  EXPECT_FALSE(VectorEnv::Create({}, 1, 1).ok());
  EXPECT_FALSE(VectorEnv::Create({Corridor()}, 0, 1).ok());
}

}  // namespace
}  // namespace erpo::baselines
