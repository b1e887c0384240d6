#ifndef ERPO_TESTS_ROLLOUT_TEST_MDPS_H_
#define ERPO_TESTS_ROLLOUT_TEST_MDPS_H_

// Tiny MDPs for the rollout-engine tests, built with MdpBuilder so every probability and
// reward is known by hand.

#include <memory>
#include <utility>
#include <vector>

#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "gtest/gtest.h"
#include "rollout/batch.h"

namespace erpo::rollout::testing_mdps {

inline constexpr envs::RewardTerm kStep{-1.0, 0.0};
inline constexpr envs::RewardTerm kGoal{20.0, -1.0};  // time-dependent: 20 - t
inline constexpr envs::RewardTerm kNothing{0.0, 0.0};
inline constexpr int kGoalState = 3;
inline constexpr int kHoleState = 4;

// Three live states (0, 1, 2), a dead goal (3) and a dead hole (4); three actions; every live
// pair has one to two outcomes; three start states; step cap 12. Exercises stochastic outcomes,
// several starts, time-dependent rewards, terminal transitions and truncation.
inline std::shared_ptr<const envs::TabularMdp> SmallMdp(int max_steps = 12) {
  envs::MdpBuilder b(5, 3, max_steps);
  b.AddOutcome(0, 0, 0.6, 1, kStep, false);
  b.AddOutcome(0, 0, 0.4, 0, kStep, false);
  b.AddOutcome(0, 1, 1.0, 2, kStep, false);
  b.AddOutcome(0, 2, 0.5, kHoleState, kNothing, true);
  b.AddOutcome(0, 2, 0.5, 0, kStep, false);
  b.AddOutcome(1, 0, 0.7, kGoalState, kGoal, true);
  b.AddOutcome(1, 0, 0.3, 2, kStep, false);
  b.AddOutcome(1, 1, 1.0, 0, kStep, false);
  b.AddOutcome(1, 2, 0.2, kHoleState, kNothing, true);
  b.AddOutcome(1, 2, 0.8, 1, kStep, false);
  b.AddOutcome(2, 0, 0.5, kGoalState, kGoal, true);
  b.AddOutcome(2, 0, 0.5, 0, kStep, false);
  b.AddOutcome(2, 1, 1.0, 2, kStep, false);
  b.AddOutcome(2, 2, 0.9, 1, kStep, false);
  b.AddOutcome(2, 2, 0.1, kHoleState, kNothing, true);
  b.AddDeadState(kGoalState);
  b.AddDeadState(kHoleState);
  b.AddStart(0, 0.5);
  b.AddStart(1, 0.3);
  b.AddStart(2, 0.2);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return std::make_shared<const envs::TabularMdp>(mdp.ok() ? *std::move(mdp) : envs::TabularMdp{});
}

// One live state whose every action ends the episode at once: action a pays reward a + 1 and
// action 0 has three outcomes with probabilities 0.1, 0.2, 0.7 (rewards 1, 2, 3), to check the
// sampled frequencies of actions and outcomes.
inline std::shared_ptr<const envs::TabularMdp> OneStepMdp(int num_actions) {
  envs::MdpBuilder b(2, num_actions, 5);
  b.AddOutcome(0, 0, 0.1, 1, envs::RewardTerm{1.0, 0.0}, true);
  b.AddOutcome(0, 0, 0.2, 1, envs::RewardTerm{2.0, 0.0}, true);
  b.AddOutcome(0, 0, 0.7, 1, envs::RewardTerm{3.0, 0.0}, true);
  for (int a = 1; a < num_actions; ++a) {
    b.AddOutcome(0, a, 1.0, 1, envs::RewardTerm{static_cast<double>(a + 1), 0.0}, true);
  }
  b.AddDeadState(1);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return std::make_shared<const envs::TabularMdp>(mdp.ok() ? *std::move(mdp) : envs::TabularMdp{});
}

// A policy table from rows given by hand.
inline envs::PolicyTable TableOf(const std::vector<std::vector<double>>& rows) {
  envs::PolicyTable table(static_cast<int>(rows.size()), static_cast<int>(rows[0].size()));
  for (size_t s = 0; s < rows.size(); ++s) {
    for (size_t a = 0; a < rows[s].size(); ++a) {
      table(static_cast<int>(s), static_cast<int>(a)) = rows[s][a];
    }
  }
  return table;
}

// Two batches hold the same episodes, bit for bit.
inline void ExpectSameEpisodes(const EpisodeBatch& a, const EpisodeBatch& b) {
  EXPECT_EQ(a.first_episode, b.first_episode);
  EXPECT_EQ(a.states, b.states);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.reward_ids, b.reward_ids);
  EXPECT_EQ(a.episode_offsets, b.episode_offsets);
  EXPECT_EQ(a.returns, b.returns);  // doubles compared with ==: bit for bit
}


}  // namespace erpo::rollout::testing_mdps

#endif  // ERPO_TESTS_ROLLOUT_TEST_MDPS_H_
