#include "experiments/baselines/dqn.h"

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "envs/environment.h"
#include "envs/oracle.h"
#include "experiments/baselines/vector_env.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::baselines {
namespace {

using ::testing::HasSubstr;

std::shared_ptr<const envs::TabularMdp> Shared(absl::StatusOr<envs::TabularMdp> mdp) {
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return std::make_shared<const envs::TabularMdp>(mdp.ok() ? *std::move(mdp) : envs::TabularMdp{});
}

std::shared_ptr<const envs::TabularMdp> MdpOf(const std::string& text) {
  auto env = envs::testing_helpers::BuildFromText(text);
  EXPECT_TRUE(env.ok()) << env.status();
  return Shared(env.ok() ? absl::StatusOr<envs::TabularMdp>(std::move(env->mdp))
                         : absl::StatusOr<envs::TabularMdp>(env.status()));
}

std::shared_ptr<const envs::TabularMdp> CatalogueMdp(const std::string& name) {
  const envs::Environment* env = envs::testing_helpers::CatalogueEnvironment(name);
  return env == nullptr ? nullptr : std::make_shared<const envs::TabularMdp>(env->mdp);
}

// Settings under which nothing random but the environment is left.
DqnParams Plain() {
  DqnParams p;
  p.n_envs = 1;
  p.learning_rate = 0.5;
  p.learning_starts = 0;
  p.exploration_initial_eps = 0.0;
  p.exploration_final_eps = 0.0;
  p.total_timesteps = 1'000'000;
  return p;
}

TEST(DqnParamsTest, ValidateNamesFieldAndRange) {
  DqnParams p;
  EXPECT_TRUE(ValidateDqnParams(p).ok());
  p.batch_size = 0;
  EXPECT_EQ(ValidateDqnParams(p).message(), "batch_size = 0 is out of range; allowed: [1, 65536]");
  p = DqnParams{};
  p.tau = 0.0;
  EXPECT_THAT(std::string(ValidateDqnParams(p).message()), HasSubstr("tau = 0 is out of range"));
  p = DqnParams{};
  p.gradient_steps = 0;
  EXPECT_THAT(std::string(ValidateDqnParams(p).message()), HasSubstr("gradient_steps"));
  p.gradient_steps = -1;  // SB3's "as many as collected"
  EXPECT_TRUE(ValidateDqnParams(p).ok());
  p = DqnParams{};
  p.exploration_final_eps = 1.5;
  EXPECT_EQ(ValidateDqnParams(p).code(), absl::StatusCode::kInvalidArgument);
  p = DqnParams{};
  p.learning_rate = 0.0;
  EXPECT_EQ(ValidateDqnParams(p).code(), absl::StatusCode::kInvalidArgument);
  p = DqnParams{};
  p.buffer_size = 0;
  EXPECT_EQ(ValidateDqnParams(p).code(), absl::StatusCode::kInvalidArgument);
}

TEST(DqnParamsTest, SetByNameAndListRoundTrip) {
  DqnParams p;
  ASSERT_TRUE(SetDqnParam(p, "learning_rate", "0.25").ok());
  ASSERT_TRUE(SetDqnParam(p, "buffer_size", "5000").ok());
  ASSERT_TRUE(SetDqnParam(p, "seed", "18446744073709551615").ok());
  EXPECT_EQ(p.learning_rate, 0.25);
  EXPECT_EQ(p.buffer_size, 5000);
  EXPECT_EQ(p.seed, 18446744073709551615ULL);

  const absl::Status unknown = SetDqnParam(p, "lr", "0.1");
  EXPECT_EQ(unknown.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(unknown.message()), HasSubstr("target_update_interval"));
  EXPECT_FALSE(SetDqnParam(p, "batch_size", "many").ok());
  EXPECT_FALSE(SetDqnParam(p, "batch_size", "99999999999").ok());  // does not fit an int
  EXPECT_EQ(p.batch_size, 32);

  p.exploration_fraction = 0.123456789012345;
  p.tau = 0.005;
  const auto list = DqnParamList(p);
  EXPECT_EQ(list.size(), 15u);
  DqnParams back = DefaultDqnParams(envs::Family::kTaxi);
  for (const auto& [key, value] : list) ASSERT_TRUE(SetDqnParam(back, key, value).ok()) << key;
  EXPECT_EQ(DqnParamList(back), list);
  EXPECT_EQ(back.exploration_fraction, p.exploration_fraction);
}

TEST(DqnParamsTest, PaperSettingsFollowAlgorithmMd) {
  // ALGORITHM.md: the generic row, and the per-environment exploration_fraction.
  const DqnParams p = PaperDqnParams(envs::Family::kGridWorld);
  EXPECT_EQ(p.n_envs, 8);
  EXPECT_EQ(p.learning_rate, 1e-4);
  EXPECT_EQ(p.buffer_size, 1'000'000);
  EXPECT_EQ(p.learning_starts, 1000);
  EXPECT_EQ(p.batch_size, 32);
  EXPECT_EQ(p.tau, 1.0);
  EXPECT_EQ(p.gamma, 0.99);
  EXPECT_EQ(p.train_freq, 4);
  EXPECT_EQ(p.gradient_steps, 1);
  EXPECT_EQ(p.target_update_interval, 10'000);
  EXPECT_EQ(p.exploration_fraction, 0.1);
  EXPECT_EQ(p.exploration_initial_eps, 1.0);
  EXPECT_EQ(p.exploration_final_eps, 0.01);
  EXPECT_EQ(PaperDqnParams(envs::Family::kCliffWalking).exploration_fraction, 0.8);
  EXPECT_EQ(PaperDqnParams(envs::Family::kTaxi).exploration_fraction, 0.8);
  EXPECT_EQ(PaperDqnParams(envs::Family::kFrozenLake).exploration_fraction, 0.8);
  EXPECT_EQ(PaperDqnParams(envs::Family::kMinigrid, "distshift/level2").exploration_fraction, 0.8);
  EXPECT_EQ(PaperDqnParams(envs::Family::kMinigrid, "wallslava/level1").exploration_fraction, 0.7);
  for (envs::Family f : {envs::Family::kFrozenLake, envs::Family::kCliffWalking,
                         envs::Family::kTaxi, envs::Family::kMinigrid, envs::Family::kGridWorld}) {
    EXPECT_TRUE(ValidateDqnParams(PaperDqnParams(f)).ok());
    EXPECT_TRUE(ValidateDqnParams(DefaultDqnParams(f)).ok());
  }
}

TEST(DqnTest, ReducesToQLearningWithUnitBufferBatchAndIntervals) {
  // buffer_size 1, batch_size 1, train_freq 1, target_update_interval 1 (tau 1): every step
  // trains on the transition just taken against a target table equal to Q, which is
  // Q-learning. Greedy (eps 0) so the only randomness is the environment's, which a reference
  // learner replays from the same VectorEnv seed. Slippery cliff with a short cap: stochastic
  // outcomes, -1 rewards, terminal goals and truncations all occur.
  auto mdp = MdpOf(
      "family: cliffwalking\nslippery: true\nmax_steps: 30\nmap:\n"
      "......\n"
      "......\n"
      "SCCCCG\n");
  DqnParams p = Plain();
  p.buffer_size = 1;
  p.batch_size = 1;
  p.train_freq = 1;
  p.gradient_steps = 1;
  p.target_update_interval = 1;
  p.learning_rate = 0.1;
  p.gamma = 0.9;
  p.seed = 5;
  auto dqn = DqnLearner::Create({mdp}, p, std::nullopt);
  ASSERT_TRUE(dqn.ok()) << dqn.status();
  constexpr int64_t kSteps = 20'000;
  (*dqn)->Train(kSteps);

  auto env = VectorEnv::Create({mdp}, 1, p.seed);
  ASSERT_TRUE(env.ok()) << env.status();
  const int num_actions = mdp->num_actions();
  std::vector<double> q(static_cast<size_t>(mdp->num_pairs()), 0.0);
  int terminals = 0;
  int truncations = 0;
  for (int64_t i = 0; i < kSteps; ++i) {
    const int s = env->state(0);
    const double* row = q.data() + s * num_actions;
    const int a = static_cast<int>(std::max_element(row, row + num_actions) - row);
    const VectorEnv::Transition t = env->Step(0, a);
    double target = t.reward;
    if (!t.terminal) {
      const double* next = q.data() + t.next_state * num_actions;
      target += p.gamma * *std::max_element(next, next + num_actions);
    }
    q[s * num_actions + a] += p.learning_rate * (target - q[s * num_actions + a]);
    terminals += t.terminal;
    truncations += t.truncated;
  }
  EXPECT_GT(terminals, 0);
  EXPECT_GT(truncations, 0);
  const auto learned = (*dqn)->q_values();
  ASSERT_EQ(learned.size(), q.size());
  for (size_t i = 0; i < q.size(); ++i) EXPECT_DOUBLE_EQ(learned[i], q[i]) << "pair " << i;
}

TEST(DqnTest, BootstrapsOnTruncationNotOnTerminal) {
  // State 1 loops on itself with reward 1 (cap 4: truncated, so it bootstraps: Q = 1 / (1 -
  // gamma) = 2); state 0 ends the episode with reward 1 into state 1 (terminal: Q = 1, not
  // 1 + gamma * 2). Each is a start with probability 1/2.
  envs::MdpBuilder b(2, 1, 4);
  b.AddOutcome(0, 0, 1.0, 1, {1, 0}, true);
  b.AddOutcome(1, 0, 1.0, 1, {1, 0}, false);
  b.AddStart(0, 0.5);
  b.AddStart(1, 0.5);
  auto mdp = Shared(std::move(b).Build());
  DqnParams p = Plain();
  p.gamma = 0.5;
  p.buffer_size = 100;
  p.batch_size = 4;
  p.target_update_interval = 10;
  auto dqn = DqnLearner::Create({mdp}, p, std::nullopt);
  ASSERT_TRUE(dqn.ok()) << dqn.status();
  (*dqn)->Train(5000);
  EXPECT_NEAR((*dqn)->q_values()[0], 1.0, 1e-6);
  EXPECT_NEAR((*dqn)->q_values()[1], 2.0, 1e-6);
}

TEST(DqnTest, TargetTableFollowsTheIntervalInEnvSteps) {
  // Reward 1 every step; interval 8 env steps with 2 envs: the target catches up every 4
  // vec steps and is stale in between.
  envs::MdpBuilder b(1, 1, 1000);
  b.AddOutcome(0, 0, 1.0, 0, {1, 0}, false);
  b.AddStart(0, 1.0);
  auto mdp = Shared(std::move(b).Build());
  DqnParams p = Plain();
  p.n_envs = 2;
  p.learning_rate = 0.5;
  p.train_freq = 1;
  p.target_update_interval = 8;
  auto dqn = DqnLearner::Create({mdp}, p, std::nullopt);
  ASSERT_TRUE(dqn.ok()) << dqn.status();
  (*dqn)->Train(6);  // 3 vec steps: trained, target still 0
  EXPECT_GT((*dqn)->q_values()[0], 0.0);
  EXPECT_EQ((*dqn)->target_q_values()[0], 0.0);
  const double before = (*dqn)->q_values()[0];
  (*dqn)->Train(2);  // vec step 4: target = Q as it was before this step's training
  EXPECT_EQ((*dqn)->target_q_values()[0], before);
  EXPECT_EQ((*dqn)->env_steps(), 8);
}

TEST(DqnTest, EpsilonScheduleAndCurrentPolicy) {
  auto mdp = CatalogueMdp("frozenlake/base");
  ASSERT_NE(mdp, nullptr);
  DqnParams p = DefaultDqnParams(envs::Family::kFrozenLake);
  p.n_envs = 1;
  p.exploration_initial_eps = 1.0;
  p.exploration_final_eps = 0.1;
  p.exploration_fraction = 0.5;
  p.total_timesteps = 1000;
  auto dqn = DqnLearner::Create({mdp}, p, std::nullopt);
  ASSERT_TRUE(dqn.ok()) << dqn.status();
  EXPECT_DOUBLE_EQ((*dqn)->epsilon(), 1.0);
  (*dqn)->Train(250);  // half of the 500-step decay
  EXPECT_EQ((*dqn)->env_steps(), 250);
  EXPECT_DOUBLE_EQ((*dqn)->epsilon(), 0.55);
  const envs::PolicyTable policy = (*dqn)->CurrentPolicy();
  EXPECT_TRUE(policy.Validate(mdp->num_states(), mdp->num_actions()).ok());
  const std::vector<int> greedy = (*dqn)->GreedyActions();
  for (int s = 0; s < mdp->num_states(); ++s) {
    for (int a = 0; a < 4; ++a) {
      EXPECT_DOUBLE_EQ(policy(s, a), a == greedy[s] ? 0.45 + 0.55 / 4 : 0.55 / 4);
    }
  }
  (*dqn)->Train(100'000);  // stops at total_timesteps
  EXPECT_EQ((*dqn)->env_steps(), 1000);
  EXPECT_DOUBLE_EQ((*dqn)->epsilon(), 0.1);
}

TEST(DqnTest, TrainOvershootsByLessThanOneVecStep) {
  auto mdp = CatalogueMdp("frozenlake/base");
  ASSERT_NE(mdp, nullptr);
  DqnParams p = DefaultDqnParams(envs::Family::kFrozenLake);
  p.n_envs = 3;
  p.total_timesteps = 20;
  auto dqn = CreateDqn({mdp}, p, std::nullopt);
  ASSERT_TRUE(dqn.ok()) << dqn.status();
  (*dqn)->Train(10);
  EXPECT_EQ((*dqn)->env_steps(), 12);
  (*dqn)->Train(100);
  EXPECT_EQ((*dqn)->env_steps(), 21);  // the last vec step started at 18 < 20
}

TEST(DqnTest, ReplayBufferIsARingOfBufferSize) {
  auto mdp = CatalogueMdp("frozenlake/base");
  ASSERT_NE(mdp, nullptr);
  DqnParams p = DefaultDqnParams(envs::Family::kFrozenLake);
  p.buffer_size = 10;
  auto dqn = DqnLearner::Create({mdp}, p, std::nullopt);
  ASSERT_TRUE(dqn.ok()) << dqn.status();
  (*dqn)->Train(4);
  EXPECT_EQ((*dqn)->replay_size(), p.n_envs);  // one vec step of n_envs transitions
  (*dqn)->Train(100);
  EXPECT_EQ((*dqn)->replay_size(), 10);
}

TEST(DqnTest, WarmStartSetsQAndTarget) {
  auto mdp = CatalogueMdp("frozenlake/base");
  ASSERT_NE(mdp, nullptr);
  auto optimum = envs::SolveOptimal(*mdp);
  ASSERT_TRUE(optimum.ok()) << optimum.status();
  WarmStart warm;
  warm.q_values = optimum->q_values;
  auto dqn = DqnLearner::Create({mdp}, DefaultDqnParams(envs::Family::kFrozenLake), warm);
  ASSERT_TRUE(dqn.ok()) << dqn.status();
  EXPECT_THAT(std::vector<double>((*dqn)->q_values().begin(), (*dqn)->q_values().end()),
              ::testing::ElementsAreArray(optimum->q_values));
  EXPECT_THAT(
      std::vector<double>((*dqn)->target_q_values().begin(), (*dqn)->target_q_values().end()),
      ::testing::ElementsAreArray(optimum->q_values));
  EXPECT_EQ((*dqn)->GreedyActions(), optimum->greedy_actions);
  warm.q_values.pop_back();
  auto bad = DqnLearner::Create({mdp}, DefaultDqnParams(envs::Family::kFrozenLake), warm);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(DqnTest, SameSeedSameRunOtherSeedOtherRun) {
  auto mdp = CatalogueMdp("frozenlake/level1");
  ASSERT_NE(mdp, nullptr);
  DqnParams p = DefaultDqnParams(envs::Family::kFrozenLake);
  auto run = [&](uint64_t seed) {
    p.seed = seed;
    auto dqn = DqnLearner::Create({mdp}, p, std::nullopt);
    EXPECT_TRUE(dqn.ok()) << dqn.status();
    (*dqn)->Train(20'000);
    return std::vector<double>((*dqn)->q_values().begin(), (*dqn)->q_values().end());
  };
  EXPECT_EQ(run(3), run(3));
  EXPECT_NE(run(3), run(4));
}

TEST(DqnTest, DefaultsLearnCliffWalkingLevel1) {
  auto mdp = CatalogueMdp("cliffwalking/level1");
  ASSERT_NE(mdp, nullptr);
  auto optimum = envs::SolveOptimal(*mdp);
  ASSERT_TRUE(optimum.ok()) << optimum.status();
  DqnParams p = DefaultDqnParams(envs::Family::kCliffWalking);
  p.total_timesteps = 200'000;
  auto dqn = CreateDqn({mdp}, p, std::nullopt);
  ASSERT_TRUE(dqn.ok()) << dqn.status();
  (*dqn)->Train(p.total_timesteps);
  auto greedy = envs::ExpectedReturn(*mdp, (*dqn)->GreedyActions());
  ASSERT_TRUE(greedy.ok()) << greedy.status();
  EXPECT_GE(*greedy, 0.95 * optimum->optimal_return);
}

TEST(DqnTest, RejectsBadInputs) {
  auto mdp = CatalogueMdp("frozenlake/base");
  ASSERT_NE(mdp, nullptr);
  DqnParams p;
  p.batch_size = 0;
  EXPECT_EQ(CreateDqn({mdp}, p, std::nullopt).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CreateDqn({}, DqnParams{}, std::nullopt).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace erpo::baselines
