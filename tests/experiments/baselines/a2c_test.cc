#include "experiments/baselines/a2c.h"

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/experiments/baselines/learner_test_helpers.h"

namespace erpo::baselines {
namespace {

using ::testing::HasSubstr;

using testing_helpers::BaseWarmStart;
using testing_helpers::Catalogue;
using testing_helpers::Optimality;
using testing_helpers::SmallLake;

TEST(A2cTest, LearnsASmallLakeToNearItsOptimum) {
  const auto mdp = SmallLake();
  auto learner = CreateA2c({mdp}, DefaultA2cParams(envs::Family::kFrozenLake), std::nullopt);
  ASSERT_TRUE(learner.ok()) << learner.status();
  EXPECT_LT(Optimality(*mdp, (*learner)->CurrentPolicy()), 0.5);  // uniform start is far off
  (*learner)->Train(200'000);
  EXPECT_GE((*learner)->env_steps(), 200'000);
  EXPECT_GE(Optimality(*mdp, (*learner)->CurrentPolicy()), 0.95);
}

TEST(A2cTest, LearnsDistShiftLevel1ToNearItsOptimum) {
  const auto mdp = Catalogue("distshift/level1");
  auto learner = CreateA2c({mdp}, DefaultA2cParams(envs::Family::kMinigrid), std::nullopt);
  ASSERT_TRUE(learner.ok()) << learner.status();
  (*learner)->Train(300'000);
  EXPECT_GE(Optimality(*mdp, (*learner)->CurrentPolicy()), 0.95);
}

TEST(A2cTest, LearnsWithDomainRandomisationOverTwoVariants) {
  // The second lake has a hole where the first's bottom row is free, so a policy good in both
  // must take the route through the third row that both share.
  const auto a = SmallLake();
  const auto b = testing_helpers::BuildMdpFromText(
      "family: frozenlake\nslippery: false\nmap:\nSFFF\nFHFH\nFFFF\nHHFG\n");
  auto learner = CreateA2c({a, b}, DefaultA2cParams(envs::Family::kFrozenLake), std::nullopt);
  ASSERT_TRUE(learner.ok()) << learner.status();
  (*learner)->Train(200'000);
  EXPECT_GE(Optimality(*a, (*learner)->CurrentPolicy()), 0.95);
  EXPECT_GE(Optimality(*b, (*learner)->CurrentPolicy()), 0.95);
}

TEST(A2cTest, TrainStopsAtTotalTimestepsInWholeRollouts) {
  A2cParams params = DefaultA2cParams(envs::Family::kFrozenLake);
  params.n_steps = 5;
  params.n_envs = 3;
  params.total_timesteps = 100;
  auto learner = CreateA2c({SmallLake()}, params, std::nullopt);
  ASSERT_TRUE(learner.ok()) << learner.status();
  (*learner)->Train(16);  // rollouts of 15 steps: two of them
  EXPECT_EQ((*learner)->env_steps(), 30);
  (*learner)->Train(1'000'000);
  EXPECT_EQ((*learner)->env_steps(), 105);
}

TEST(A2cTest, WarmStartActsWithTheWarmPolicyBeforeTraining) {
  const auto base = Catalogue("taxi/base");
  const auto level = Catalogue("taxi/level1");
  const WarmStart warm = BaseWarmStart(*base);
  auto learner = CreateA2c({level}, DefaultA2cParams(envs::Family::kTaxi), warm);
  ASSERT_TRUE(learner.ok()) << learner.status();
  auto expected = envs::ExpectedReturn(*level, warm.policy);
  auto actual = envs::ExpectedReturn(*level, (*learner)->CurrentPolicy());
  ASSERT_TRUE(expected.ok() && actual.ok());
  EXPECT_NEAR(*actual, *expected, 1e-9 * std::abs(*expected));
  EXPECT_EQ((*learner)->GreedyActions(), warm.policy.GreedyActions());
}

TEST(A2cTest, WarmStartFromTheLevelsOwnOptimumStaysNearIt) {
  // Starting at the softened optimum with its exact values, training must not wreck the policy.
  const auto mdp = SmallLake();
  const WarmStart warm = BaseWarmStart(*mdp);
  const double start = Optimality(*mdp, warm.policy);
  auto learner = CreateA2c({mdp}, DefaultA2cParams(envs::Family::kFrozenLake), warm);
  ASSERT_TRUE(learner.ok()) << learner.status();
  (*learner)->Train(20'000);
  EXPECT_GE(Optimality(*mdp, (*learner)->CurrentPolicy()), start - 0.02);
}

TEST(A2cTest, SameSeedSamePolicyDifferentSeedDifferentPolicy) {
  const auto mdp = SmallLake();
  auto train = [&](uint64_t seed) {
    A2cParams params = DefaultA2cParams(envs::Family::kFrozenLake);
    params.seed = seed;
    auto learner = CreateA2c({mdp}, params, std::nullopt);
    EXPECT_TRUE(learner.ok()) << learner.status();
    (*learner)->Train(4000);
    const envs::PolicyTable policy = (*learner)->CurrentPolicy();
    return std::vector<double>(policy.data().begin(), policy.data().end());
  };
  const std::vector<double> a = train(7);
  EXPECT_EQ(a, train(7));
  EXPECT_NE(a, train(8));
}

TEST(A2cTest, ValidationNamesTheBadField) {
  const A2cParams good = DefaultA2cParams(envs::Family::kCliffWalking);
  EXPECT_TRUE(ValidateA2cParams(good).ok());
  auto expect_bad = [](A2cParams p, const std::string& field) {
    const absl::Status status = ValidateA2cParams(p);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_THAT(status.message(), HasSubstr(field));
  };
  A2cParams p = good;
  p.n_steps = 0;
  expect_bad(p, "n_steps = 0 is out of range; allowed:");
  p = good;
  p.n_steps = 2'000'000;
  expect_bad(p, "n_steps");
  p = good;
  p.rms_prop_eps = 0.0;
  expect_bad(p, "rms_prop_eps");
  p = good;
  p.gamma = 1.01;
  expect_bad(p, "gamma");
  p = good;
  p.ent_coef = -1.0;
  expect_bad(p, "ent_coef");
  p = good;
  p.total_timesteps = 0;
  expect_bad(p, "total_timesteps");
  p = good;
  p.n_steps = 1;
  p.n_envs = 1;
  p.normalize_advantage = true;
  expect_bad(p, "normalize_advantage");
  p.normalize_advantage = false;
  EXPECT_TRUE(ValidateA2cParams(p).ok());
  p.learning_rate = -1.0;
  EXPECT_FALSE(CreateA2c({SmallLake()}, p, std::nullopt).ok());
}

TEST(A2cTest, SetA2cParamParsesByNameAndRefusesUnknownKeysAndBadNumbers) {
  A2cParams p = DefaultA2cParams(envs::Family::kFrozenLake);
  ASSERT_TRUE(SetA2cParam(p, "rms_prop_eps", "1e-6").ok());
  EXPECT_EQ(p.rms_prop_eps, 1e-6);
  ASSERT_TRUE(SetA2cParam(p, "n_steps", "250").ok());
  EXPECT_EQ(p.n_steps, 250);
  const absl::Status unknown = SetA2cParam(p, "batch_size", "64");  // PPO's, not A2C's
  EXPECT_EQ(unknown.code(), absl::StatusCode::kInvalidArgument);
  for (const char* key :
       {"n_envs", "learning_rate", "n_steps", "gae_lambda", "rms_prop_eps", "seed"}) {
    EXPECT_THAT(unknown.message(), HasSubstr(key));
  }
  const A2cParams before = p;
  const absl::Status bad = SetA2cParam(p, "n_envs", "eight");
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.message(), HasSubstr("n_envs must be an integer; got 'eight'"));
  EXPECT_EQ(p.n_envs, before.n_envs);
  EXPECT_FALSE(SetA2cParam(p, "seed", "-1").ok());
  EXPECT_FALSE(SetA2cParam(p, "learning_rate", "nan").ok());
}

TEST(A2cTest, ParamListReadsBackToTheSameParams) {
  A2cParams p = DefaultA2cParams(envs::Family::kTaxi);
  p.learning_rate = 7e-4;
  p.gae_lambda = 1.0 / 3.0;
  p.normalize_advantage = true;
  p.seed = 42;
  A2cParams q = PaperA2cParams(envs::Family::kGridWorld);
  for (const auto& [key, value] : A2cParamList(p))
    ASSERT_TRUE(SetA2cParam(q, key, value).ok()) << key;
  EXPECT_EQ(A2cParamList(q), A2cParamList(p));
  EXPECT_EQ(q.gae_lambda, p.gae_lambda);
  EXPECT_TRUE(q.normalize_advantage);
  EXPECT_EQ(A2cParamList(p).size(), 12u);
}

TEST(A2cTest, PaperParamsFollowTheSupplementarySheet) {
  const A2cParams generic = PaperA2cParams(envs::Family::kTaxi);
  EXPECT_EQ(generic.n_envs, 8);
  EXPECT_EQ(generic.learning_rate, 5e-4);
  EXPECT_EQ(generic.n_steps, 5);
  EXPECT_EQ(generic.gae_lambda, 1.0);
  EXPECT_EQ(generic.vf_coef, 0.5);
  EXPECT_EQ(generic.max_grad_norm, 0.5);
  EXPECT_EQ(generic.rms_prop_eps, 1e-5);
  EXPECT_FALSE(generic.normalize_advantage);
  EXPECT_EQ(PaperA2cParams(envs::Family::kCliffWalking).n_steps, 100);
  EXPECT_EQ(PaperA2cParams(envs::Family::kMinigrid).n_steps, 500);
  EXPECT_EQ(PaperA2cParams(envs::Family::kFrozenLake).n_steps, 250);
  for (auto family : {envs::Family::kFrozenLake, envs::Family::kCliffWalking, envs::Family::kTaxi,
                      envs::Family::kMinigrid, envs::Family::kGridWorld}) {
    EXPECT_TRUE(ValidateA2cParams(PaperA2cParams(family)).ok());
    EXPECT_TRUE(ValidateA2cParams(DefaultA2cParams(family)).ok());
  }
}

}  // namespace
}  // namespace erpo::baselines
