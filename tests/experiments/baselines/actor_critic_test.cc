#include "experiments/baselines/actor_critic.h"

#include <cmath>
#include <memory>
#include <optional>
#include <vector>

#include "absl/types/span.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "experiments/baselines/table_optimizers.h"
#include "gtest/gtest.h"

namespace erpo::baselines {
namespace {

// A corridor 0 -> 1 -> 2 (terminal, reward 10) with action 0 "forward" and 1 "stay"; cap 4.
std::shared_ptr<const envs::TabularMdp> Corridor() {
  envs::MdpBuilder b(3, 2, 4);
  b.AddOutcome(0, 0, 1.0, 1, {0, 0}, false);
  b.AddOutcome(0, 1, 1.0, 0, {0, 0}, false);
  b.AddOutcome(1, 0, 1.0, 2, {10, 0}, true);
  b.AddOutcome(1, 1, 1.0, 1, {0, 0}, false);
  b.AddDeadState(2);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return std::make_shared<const envs::TabularMdp>(*std::move(mdp));
}

// Two states visited in turn with one action, never terminal; cap 3: every third step truncates.
std::shared_ptr<const envs::TabularMdp> Loop() {
  envs::MdpBuilder b(2, 1, 3);
  b.AddOutcome(0, 0, 1.0, 1, {1, 0}, false);
  b.AddOutcome(1, 0, 1.0, 0, {2, 0}, false);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return std::make_shared<const envs::TabularMdp>(*std::move(mdp));
}

TEST(ActorCriticTest, GaeMatchesAHandWorkedRollout) {
  // Env 0: rewards 1, 2, 3; values 0.5, 1, 1.5; the episode ends after step 1; V(last) = 2.
  // Env 1 is all zeros, interleaved to check the [n_steps x n_envs] layout.
  RolloutBuffer buffer;
  buffer.Resize(3, 2);
  const double rewards[3] = {1, 2, 3};
  const double values[3] = {0.5, 1.0, 1.5};
  for (int step = 0; step < 3; ++step) {
    buffer.rewards[step * 2] = rewards[step];
    buffer.values[step * 2] = values[step];
  }
  buffer.dones[1 * 2] = 1;
  buffer.last_values = {2.0, 0.0};
  ComputeGae(0.9, 0.8, buffer);
  // step 2: delta = 3 + 0.9 * 2 - 1.5 = 3.3.  step 1 (done): delta = 2 - 1 = 1, no carry.
  // step 0: delta = 1 + 0.9 * 1 - 0.5 = 1.4; A = 1.4 + 0.9 * 0.8 * 1 = 2.12.
  EXPECT_NEAR(buffer.advantages[4], 3.3, 1e-12);
  EXPECT_NEAR(buffer.advantages[2], 1.0, 1e-12);
  EXPECT_NEAR(buffer.advantages[0], 2.12, 1e-12);
  EXPECT_NEAR(buffer.returns[0], 2.62, 1e-12);
  EXPECT_NEAR(buffer.returns[2], 2.0, 1e-12);
  EXPECT_NEAR(buffer.returns[4], 4.8, 1e-12);
  for (int step = 0; step < 3; ++step) {
    EXPECT_EQ(buffer.advantages[step * 2 + 1], 0.0);
    EXPECT_EQ(buffer.returns[step * 2 + 1], 0.0);
  }
}

TEST(ActorCriticTest, RolloutBootstrapsTruncatedStepsWithTheNextStatesValue) {
  WarmStart warm;
  warm.policy = envs::PolicyTable(2, 1, 1.0);
  warm.values = {10.0, 20.0};
  auto ac = ActorCritic::Create({Loop()}, 1, 3, warm);
  ASSERT_TRUE(ac.ok()) << ac.status();
  RolloutBuffer buffer;
  buffer.Resize(4, 1);
  ac->CollectRollout(0.9, buffer);
  EXPECT_EQ(buffer.states, (std::vector<int>{0, 1, 0, 0}));  // reset to 0 after the truncation
  // Step 3 is truncated in state 1: reward 1 + 0.9 * V(1).
  EXPECT_EQ(buffer.rewards, (std::vector<double>{1.0, 2.0, 1.0 + 0.9 * 20.0, 1.0}));
  EXPECT_EQ(buffer.dones, (std::vector<uint8_t>{0, 0, 1, 0}));
  EXPECT_EQ(buffer.values, (std::vector<double>{10.0, 20.0, 10.0, 10.0}));
  EXPECT_EQ(buffer.log_probs, (std::vector<double>{0.0, 0.0, 0.0, 0.0}));
  EXPECT_EQ(buffer.last_values, (std::vector<double>{20.0}));
  EXPECT_EQ(ac->env_steps(), 4);
  ComputeGae(0.9, 1.0, buffer);
  // The truncated step's advantage does not look past the episode's end.
  EXPECT_NEAR(buffer.advantages[2], 1.0 + 0.9 * 20.0 - 10.0, 1e-12);
}

// A one-sample buffer in the corridor's state 0 with the given advantage and collection log-prob.
RolloutBuffer OneSample(int action, double advantage, double collection_log_prob,
                        double value_target) {
  RolloutBuffer buffer;
  buffer.Resize(1, 1);
  buffer.states[0] = 0;
  buffer.actions[0] = action;
  buffer.advantages[0] = advantage;
  buffer.log_probs[0] = collection_log_prob;
  buffer.returns[0] = value_target;
  return buffer;
}

TEST(ActorCriticTest, ClippedSurrogateHasNoGradientOnceTheRatioLeavesTheClipRangeTheAdvantagesWay) {
  auto ac = ActorCritic::Create({Corridor()}, 1, 1, std::nullopt);  // uniform: pi = 0.5 each
  ASSERT_TRUE(ac.ok()) << ac.status();
  LossSettings ppo;
  ppo.clipped_surrogate = true;
  ppo.clip_range = 0.2;
  ppo.ent_coef = 0.0;
  ppo.vf_coef = 0.5;
  auto policy_gradient = [&](double advantage, double ratio) {
    const RolloutBuffer buffer = OneSample(0, advantage, std::log(0.5 / ratio), 0.0);
    SparseGradient g(ac->num_params());
    const int sample = 0;
    ac->AddLossGradient(buffer, absl::MakeConstSpan(&sample, 1), ppo, g);
    return std::vector<double>{g.value(ac->logit_index(0, 0)), g.value(ac->logit_index(0, 1))};
  };
  // Outside the range in the advantage's direction: the clipped term is the min, gradient 0.
  EXPECT_EQ(policy_gradient(1.0, 1.5), (std::vector<double>{0.0, 0.0}));
  EXPECT_EQ(policy_gradient(-1.0, 0.5), (std::vector<double>{0.0, 0.0}));
  // Inside, or outside against the advantage: -A * r * (onehot(a) - pi).
  const auto inside = policy_gradient(1.0, 1.0);
  EXPECT_NEAR(inside[0], -0.5, 1e-12);
  EXPECT_NEAR(inside[1], 0.5, 1e-12);
  const auto against = policy_gradient(1.0, 0.5);
  EXPECT_NEAR(against[0], -0.25, 1e-12);
  EXPECT_NEAR(against[1], 0.25, 1e-12);
  const auto against_negative = policy_gradient(-2.0, 1.5);
  EXPECT_NEAR(against_negative[0], 1.5, 1e-12);
  EXPECT_NEAR(against_negative[1], -1.5, 1e-12);
}

TEST(ActorCriticTest, LossGradientMatchesFiniteDifferencesOfTheA2cLoss) {
  auto ac = ActorCritic::Create({Corridor()}, 1, 1, std::nullopt);
  ASSERT_TRUE(ac.ok()) << ac.status();
  ac->params()[ac->logit_index(0, 0)] = 0.3;
  ac->params()[ac->logit_index(0, 1)] = -0.4;
  ac->params()[ac->logit_index(1, 0)] = 1.1;
  ac->params()[ac->value_index(0)] = 2.0;
  ac->params()[ac->value_index(1)] = -1.0;
  RolloutBuffer buffer;
  buffer.Resize(3, 1);
  buffer.states = {0, 1, 0};
  buffer.actions = {1, 0, 0};
  buffer.advantages = {0.7, -1.3, 2.0};
  buffer.returns = {3.0, 0.5, 1.0};
  LossSettings a2c;
  a2c.ent_coef = 0.05;
  a2c.vf_coef = 0.5;
  // The loss written out directly: mean of -A log pi(a|s) - ent_coef H(s) + vf_coef (R - V)^2.
  auto loss = [&] {
    double total = 0.0;
    for (int i = 0; i < 3; ++i) {
      const int s = buffer.states[i];
      const double z0 = ac->logit(s, 0), z1 = ac->logit(s, 1);
      const double p0 = std::exp(z0) / (std::exp(z0) + std::exp(z1));
      const double p[2] = {p0, 1.0 - p0};
      const double entropy = -(p[0] * std::log(p[0]) + p[1] * std::log(p[1]));
      const double r = buffer.returns[i] - ac->value(s);
      total += -buffer.advantages[i] * std::log(p[buffer.actions[i]]) - a2c.ent_coef * entropy +
               a2c.vf_coef * r * r;
    }
    return total / 3.0;
  };
  SparseGradient g(ac->num_params());
  const std::vector<int> samples = {0, 1, 2};
  ac->AddLossGradient(buffer, samples, a2c, g);
  EXPECT_EQ(g.indices().size(), 6u);  // rows of states 0 and 1 and their values; not state 2
  for (int64_t i = 0; i < ac->num_params(); ++i) {
    const double saved = ac->params()[i];
    constexpr double kH = 1e-6;
    ac->params()[i] = saved + kH;
    const double up = loss();
    ac->params()[i] = saved - kH;
    const double down = loss();
    ac->params()[i] = saved;
    EXPECT_NEAR(g.value(i), (up - down) / (2 * kH), 1e-7) << "parameter " << i;
  }
}

TEST(ActorCriticTest, NormalisedAdvantagesUseTheUnbiasedStd) {
  // Two samples in one state with advantages 1 and 3: torch's (unbiased) std of {1, 3} is
  // sqrt(2), so they normalise to -1/sqrt(2) and +1/sqrt(2) (the biased std, 1, would give -1, 1).
  auto ac = ActorCritic::Create({Corridor()}, 1, 1, std::nullopt);
  ASSERT_TRUE(ac.ok()) << ac.status();
  RolloutBuffer buffer;
  buffer.Resize(2, 1);
  buffer.states = {0, 0};
  buffer.actions = {0, 1};
  buffer.advantages = {1.0, 3.0};
  LossSettings settings;
  settings.normalize_advantage = true;
  settings.vf_coef = 0.0;
  SparseGradient g(ac->num_params());
  const std::vector<int> samples = {0, 1};
  ac->AddLossGradient(buffer, samples, settings, g);
  const double a0 = -1.0 / (std::sqrt(2.0) + 1e-8), a1 = 1.0 / (std::sqrt(2.0) + 1e-8);
  // d/dz0: -(a0 * (1 - 0.5) + a1 * (0 - 0.5)) / 2.
  EXPECT_NEAR(g.value(ac->logit_index(0, 0)), -(a0 * 0.5 - a1 * 0.5) / 2.0, 1e-12);
  EXPECT_NEAR(g.value(ac->logit_index(0, 1)), -(-a0 * 0.5 + a1 * 0.5) / 2.0, 1e-12);
}

TEST(ActorCriticTest, WarmStartClampsZeroProbabilitiesAtTheFloor) {
  WarmStart warm;
  warm.policy = envs::PolicyTable(3, 2, 0.0);
  for (int s = 0; s < 3; ++s) warm.policy(s, 1) = 1.0;
  warm.values = {1.0, 2.0, 0.0};
  auto ac = ActorCritic::Create({Corridor()}, 1, 1, warm);
  ASSERT_TRUE(ac.ok()) << ac.status();
  EXPECT_EQ(ac->logit(0, 1), 0.0);
  EXPECT_EQ(ac->logit(0, 0), std::log(ActorCritic::kWarmStartFloor));
  EXPECT_EQ(ac->value(1), 2.0);
  EXPECT_EQ(ac->GreedyActions(), (std::vector<int>{1, 1, 1}));
  EXPECT_NEAR(ac->CurrentPolicy()(0, 0), ActorCritic::kWarmStartFloor, 1e-12);
  warm.values = {1.0, 2.0};
  EXPECT_FALSE(ActorCritic::Create({Corridor()}, 1, 1, warm).ok());
}

TEST(ActorCriticTest, GreedyActionsTakeTheLowestActionOnTies) {
  auto ac = ActorCritic::Create({Corridor()}, 1, 1, std::nullopt);
  ASSERT_TRUE(ac.ok()) << ac.status();
  ac->params()[ac->logit_index(1, 1)] = 0.5;
  EXPECT_EQ(ac->GreedyActions(), (std::vector<int>{0, 1, 0}));
}

}  // namespace
}  // namespace erpo::baselines
