#include "experiments/baselines/ppo.h"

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

TEST(PpoTest, LearnsASmallLakeToNearItsOptimum) {
  const auto mdp = SmallLake();
  PpoParams params = DefaultPpoParams(envs::Family::kFrozenLake);
  auto learner = CreatePpo({mdp}, params, std::nullopt);
  ASSERT_TRUE(learner.ok()) << learner.status();
  EXPECT_LT(Optimality(*mdp, (*learner)->CurrentPolicy()), 0.5);  // uniform start is far off
  (*learner)->Train(200'000);
  EXPECT_GE((*learner)->env_steps(), 200'000);
  EXPECT_GE(Optimality(*mdp, (*learner)->CurrentPolicy()), 0.95);
}

TEST(PpoTest, LearnsCliffWalkingLevel1ToNearItsOptimum) {
  const auto mdp = Catalogue("cliffwalking/level1");
  auto learner = CreatePpo({mdp}, DefaultPpoParams(envs::Family::kCliffWalking), std::nullopt);
  ASSERT_TRUE(learner.ok()) << learner.status();
  (*learner)->Train(200'000);
  EXPECT_GE(Optimality(*mdp, (*learner)->CurrentPolicy()), 0.95);
}

TEST(PpoTest, TrainOvershootsByLessThanOneRolloutAndStopsAtTotalTimesteps) {
  PpoParams params = DefaultPpoParams(envs::Family::kFrozenLake);
  params.n_steps = 16;
  params.n_envs = 4;
  params.batch_size = 16;
  params.total_timesteps = 200;
  auto learner = CreatePpo({SmallLake()}, params, std::nullopt);
  ASSERT_TRUE(learner.ok()) << learner.status();
  (*learner)->Train(65);  // rollouts of 64 steps: two of them
  EXPECT_EQ((*learner)->env_steps(), 128);
  (*learner)->Train(1'000'000);  // capped by total_timesteps, in whole rollouts
  EXPECT_EQ((*learner)->env_steps(), 256);
}

TEST(PpoTest, WarmStartActsWithTheWarmPolicyBeforeTraining) {
  const auto base = Catalogue("frozenlake/base");
  const auto level = Catalogue("frozenlake/level1");
  const WarmStart warm = BaseWarmStart(*base);
  auto learner = CreatePpo({level}, DefaultPpoParams(envs::Family::kFrozenLake), warm);
  ASSERT_TRUE(learner.ok()) << learner.status();
  auto expected = envs::ExpectedReturn(*level, warm.policy);
  auto actual = envs::ExpectedReturn(*level, (*learner)->CurrentPolicy());
  ASSERT_TRUE(expected.ok() && actual.ok());
  EXPECT_NEAR(*actual, *expected, 1e-9 * std::abs(*expected));
  EXPECT_EQ((*learner)->GreedyActions(), warm.policy.GreedyActions());
}

TEST(PpoTest, RefusesAWarmStartOfTheWrongShape) {
  const auto mdp = SmallLake();
  WarmStart warm = BaseWarmStart(*mdp);
  warm.values.pop_back();
  auto learner = CreatePpo({mdp}, DefaultPpoParams(envs::Family::kFrozenLake), warm);
  EXPECT_EQ(learner.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(learner.status().message(), HasSubstr("values"));
  warm = BaseWarmStart(*mdp);
  warm.policy = envs::PolicyTable::Uniform(mdp->num_states() + 1, mdp->num_actions());
  EXPECT_FALSE(CreatePpo({mdp}, DefaultPpoParams(envs::Family::kFrozenLake), warm).ok());
}

TEST(PpoTest, SameSeedSamePolicyDifferentSeedDifferentPolicy) {
  const auto mdp = SmallLake();
  auto train = [&](uint64_t seed) {
    PpoParams params = DefaultPpoParams(envs::Family::kFrozenLake);
    params.seed = seed;
    auto learner = CreatePpo({mdp}, params, std::nullopt);
    EXPECT_TRUE(learner.ok()) << learner.status();
    (*learner)->Train(8192);
    const envs::PolicyTable policy = (*learner)->CurrentPolicy();
    return std::vector<double>(policy.data().begin(), policy.data().end());
  };
  const std::vector<double> a = train(7);
  EXPECT_EQ(a, train(7));
  EXPECT_NE(a, train(8));
}

TEST(PpoTest, ValidationNamesTheBadField) {
  const PpoParams good = DefaultPpoParams(envs::Family::kTaxi);
  EXPECT_TRUE(ValidatePpoParams(good).ok());
  auto expect_bad = [](PpoParams p, const std::string& field) {
    const absl::Status status = ValidatePpoParams(p);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_THAT(status.message(), HasSubstr(field));
  };
  PpoParams p = good;
  p.n_steps = 0;
  expect_bad(p, "n_steps = 0 is out of range; allowed:");
  p = good;
  p.batch_size = good.n_steps * good.n_envs + 1;
  expect_bad(p, "batch_size");
  p = good;
  p.batch_size = 1;  // normalize_advantage needs two samples
  expect_bad(p, "batch_size");
  p.normalize_advantage = false;
  EXPECT_TRUE(ValidatePpoParams(p).ok());
  p = good;
  p.batch_size = 100;  // need not divide n_steps * n_envs
  EXPECT_TRUE(ValidatePpoParams(p).ok());
  p = good;
  p.learning_rate = 0.0;
  expect_bad(p, "learning_rate");
  p = good;
  p.gae_lambda = 1.5;
  expect_bad(p, "gae_lambda");
  p = good;
  p.clip_range = -0.1;
  expect_bad(p, "clip_range");
  p = good;
  p.n_envs = 0;
  expect_bad(p, "n_envs");
  p = good;
  p.max_grad_norm = 0.0;
  expect_bad(p, "max_grad_norm");
  EXPECT_FALSE(CreatePpo({SmallLake()}, p, std::nullopt).ok());
}

TEST(PpoTest, SetPpoParamParsesByNameAndRefusesUnknownKeysAndBadNumbers) {
  PpoParams p = DefaultPpoParams(envs::Family::kFrozenLake);
  ASSERT_TRUE(SetPpoParam(p, "clip_range", "0.3").ok());
  EXPECT_EQ(p.clip_range, 0.3);
  ASSERT_TRUE(SetPpoParam(p, "normalize_advantage", "false").ok());
  EXPECT_FALSE(p.normalize_advantage);
  ASSERT_TRUE(SetPpoParam(p, "total_timesteps", "1e6").ok());
  EXPECT_EQ(p.total_timesteps, 1'000'000);

  const absl::Status unknown = SetPpoParam(p, "lr", "0.1");
  EXPECT_EQ(unknown.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(unknown.message(), HasSubstr("'lr'"));
  for (const char* key :
       {"n_envs", "learning_rate", "batch_size", "clip_range", "adam_eps", "seed"}) {
    EXPECT_THAT(unknown.message(), HasSubstr(key));
  }

  const PpoParams before = p;
  const absl::Status bad = SetPpoParam(p, "gamma", "0.9x");
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.message(), HasSubstr("gamma must be a number; got '0.9x'"));
  EXPECT_EQ(p.gamma, before.gamma);
  EXPECT_FALSE(SetPpoParam(p, "n_steps", "12.5").ok());
  EXPECT_FALSE(SetPpoParam(p, "normalize_advantage", "maybe").ok());
}

TEST(PpoTest, ParamListReadsBackToTheSameParams) {
  PpoParams p = DefaultPpoParams(envs::Family::kTaxi);
  p.learning_rate = 3e-4;
  p.gamma = 0.1 + 0.2;  // not a short decimal
  p.seed = 18'446'744'073'709'551'615ULL;
  p.normalize_advantage = false;
  PpoParams q = PaperPpoParams(envs::Family::kGridWorld);
  q.normalize_advantage = true;
  for (const auto& [key, value] : PpoParamList(p))
    ASSERT_TRUE(SetPpoParam(q, key, value).ok()) << key;
  EXPECT_EQ(PpoParamList(q), PpoParamList(p));
  EXPECT_EQ(q.gamma, p.gamma);
  EXPECT_EQ(q.seed, p.seed);
  EXPECT_EQ(q.learning_rate, 3e-4);
  EXPECT_EQ(PpoParamList(p).size(), 15u);
}

TEST(PpoTest, PaperParamsFollowTheSupplementarySheet) {
  const PpoParams generic = PaperPpoParams(envs::Family::kGridWorld);
  EXPECT_EQ(generic.n_envs, 8);
  EXPECT_EQ(generic.learning_rate, 3e-4);
  EXPECT_EQ(generic.n_steps, 2048);
  EXPECT_EQ(generic.batch_size, 64);
  EXPECT_EQ(generic.n_epochs, 10);
  EXPECT_EQ(generic.gae_lambda, 0.95);
  EXPECT_EQ(generic.clip_range, 0.2);
  EXPECT_TRUE(generic.normalize_advantage);
  EXPECT_EQ(generic.max_grad_norm, 0.5);
  EXPECT_EQ(PaperPpoParams(envs::Family::kTaxi).n_steps, 4096);
  EXPECT_EQ(PaperPpoParams(envs::Family::kTaxi).learning_rate, 2.5e-4);
  EXPECT_EQ(PaperPpoParams(envs::Family::kFrozenLake).n_steps, 512);
  EXPECT_EQ(PaperPpoParams(envs::Family::kMinigrid).learning_rate, 2.5e-4);
  for (auto family : {envs::Family::kFrozenLake, envs::Family::kCliffWalking, envs::Family::kTaxi,
                      envs::Family::kMinigrid, envs::Family::kGridWorld}) {
    EXPECT_TRUE(ValidatePpoParams(PaperPpoParams(family)).ok());
    EXPECT_TRUE(ValidatePpoParams(DefaultPpoParams(family)).ok());
  }
}

}  // namespace
}  // namespace erpo::baselines
