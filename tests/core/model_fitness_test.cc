// The model fitness mode: transition counts from the real rollout engine, the empirical model's
// backward induction against the oracle's exact returns.
#include "core/model_fitness.h"

#include <cmath>
#include <memory>
#include <string>

#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "gtest/gtest.h"
#include "rollout/rollout_engine.h"
#include "tests/core/job_helpers.h"

namespace erpo::core {
namespace {

using testing_jobs::CatalogueMdp;

// Samples `episodes` episodes of `policy` in model mode, in shards of 500, into `model`, and
// returns the last shard's statistics.
rollout::BatchStatistics SampleInto(std::shared_ptr<const envs::TabularMdp> mdp, const envs::PolicyTable& policy,
                                    int64_t episodes, EmpiricalModel* model) {
  auto compiled = rollout::CompiledMdp::Create(mdp);
  EXPECT_TRUE(compiled.ok());
  auto engine = rollout::RolloutEngine::Create(*compiled, {rollout::FitnessMode::kModel, 1.0});
  EXPECT_TRUE(engine.ok());
  rollout::PolicyCdf cdf(policy);
  rollout::BatchStatistics last;
  for (int64_t first = 0; first < episodes; first += 500) {
    auto stats = (*engine)->SampleStatistics({&cdf, &cdf, 1.0}, {7, 0, first, 500});
    EXPECT_TRUE(stats.ok());
    int64_t counted = 0;
    for (const rollout::TransitionCount& t : stats->transitions) counted += t.count;
    EXPECT_EQ(counted, stats->steps) << "every step is one counted transition";
    model->Add(stats->transitions);
    last = *std::move(stats);
  }
  return last;
}

// The start state's model value at step 0 (its mean first-visit step) is V_0(start) of the
// policy on the model; with one start state it estimates the policy's expected return.
double StartValue(const envs::TabularMdp& mdp, const rollout::BatchStatistics& fitness) {
  const int32_t start = mdp.start_states()[0];
  for (const rollout::VisitStat& s : fitness.states) {
    if (s.key == start) return s.sum.Mean(s.count);
  }
  ADD_FAILURE() << "start state not in the batch";
  return 0.0;
}

// On a deterministic level the model is exact once every reachable pair was tried: the start
// value equals the oracle's expected return of the same policy to rounding.
TEST(EmpiricalModelTest, DeterministicLevelGivesTheExactReturn) {
  auto mdp = CatalogueMdp("distshift/level1");
  ASSERT_NE(mdp, nullptr);
  ASSERT_EQ(mdp->max_branching(), 1);
  const envs::PolicyTable uniform = envs::PolicyTable::Uniform(mdp->num_states(), mdp->num_actions());
  EmpiricalModel model(mdp, 1.0, nullptr, 0.0);
  const rollout::BatchStatistics batch = SampleInto(mdp, uniform, 4000, &model);
  const rollout::BatchStatistics fitness = model.Fitness(batch, uniform, uniform, 1.0);
  auto exact = envs::ExpectedReturn(*mdp, uniform);
  ASSERT_TRUE(exact.ok());
  EXPECT_NEAR(StartValue(*mdp, fitness), *exact, 1e-6 * std::abs(*exact) + 1e-9);
}

// On slippery FrozenLake the estimated table converges: 40000 episodes of the uniform policy
// put the start value within 3% of the exact return (the sampling error of the transition
// frequencies; a wrong horizon, reward time or discount is off by far more).
TEST(EmpiricalModelTest, SlipperyLevelConvergesToTheExactReturn) {
  auto mdp = CatalogueMdp("frozenlake/level1");
  ASSERT_NE(mdp, nullptr);
  auto base = CatalogueMdp("frozenlake/base");
  ASSERT_NE(base, nullptr);
  auto solution = envs::SolveOptimal(*base);
  ASSERT_TRUE(solution.ok());
  // A policy that reaches the goal often: the base optimum, softened.
  envs::PolicyTable policy = envs::PolicyTable::Deterministic(mdp->num_actions(), solution->greedy_actions);
  for (int s = 0; s < policy.num_states(); ++s) {
    for (double& p : policy.row(s)) p = 0.8 * p + 0.05;
  }
  EmpiricalModel model(mdp, 1.0, nullptr, 0.0);
  const rollout::BatchStatistics batch = SampleInto(mdp, policy, 40000, &model);
  const rollout::BatchStatistics fitness = model.Fitness(batch, policy, policy, 1.0);
  auto exact = envs::ExpectedReturn(*mdp, policy);
  ASSERT_TRUE(exact.ok());
  ASSERT_GT(*exact, 10.0);
  EXPECT_NEAR(StartValue(*mdp, fitness), *exact, 0.03 * *exact);
}

// Counts survive a snapshot round trip; bytes that are not a count list are refused.
TEST(EmpiricalModelTest, CountsRoundTripAndBadBytesAreRefused) {
  auto mdp = CatalogueMdp("frozenlake/level1");
  ASSERT_NE(mdp, nullptr);
  const envs::PolicyTable uniform = envs::PolicyTable::Uniform(mdp->num_states(), mdp->num_actions());
  EmpiricalModel model(mdp, 1.0, nullptr, 0.0);
  SampleInto(mdp, uniform, 500, &model);
  ASSERT_GT(model.observed_transitions(), 0);
  std::string bytes;
  model.AppendTo(&bytes);
  EmpiricalModel restored(mdp, 1.0, nullptr, 0.0);
  absl::string_view in = bytes;
  ASSERT_TRUE(restored.Restore(&in).ok());
  EXPECT_TRUE(in.empty());
  EXPECT_EQ(restored.counts(), model.counts());
  std::string truncated = bytes.substr(0, bytes.size() - 3);
  absl::string_view bad = truncated;
  EmpiricalModel untouched(mdp, 1.0, nullptr, 0.0);
  EXPECT_FALSE(untouched.Restore(&bad).ok());
}

}  // namespace
}  // namespace erpo::core
