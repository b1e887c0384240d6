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
#include "core/adaptation_job.h"
#include "core/erpo_params.h"
#include "envs/environment.h"
#include "envs/random_maps.h"
#include "rollout/local_batch_source.h"
#include "tests/core/job_helpers.h"

namespace erpo::core {
namespace {

using testing_jobs::BitIdentical;
using testing_jobs::CatalogueMdp;
using testing_jobs::OptimalPolicyOf;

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


// A model-fitness job gives the same policy bit for bit for any thread count and shard size:
// the counts merge exactly, and the evaluation runs on the coordinator's side alone.
TEST(ModelFitnessJobTest, SamePolicyForAnyThreadsAndShards) {
  auto mdp = CatalogueMdp("frozenlake/level1");
  auto base = CatalogueMdp("frozenlake/base");
  ASSERT_NE(mdp, nullptr);
  ErpoParams params;
  params.fitness_mode = rollout::FitnessMode::kModel;
  params.model_prior = 2.0;
  params.batch_size = 40;
  params.max_iterations = 25;
  std::vector<envs::PolicyTable> results;
  for (const auto& [threads, shard] : std::vector<std::pair<int, int>>{{1, 40}, {2, 7}, {2, 13}}) {
    params.shard_size = shard;
    AdaptationJob::Options options;
    options.params = params;
    options.mdp = mdp;
    options.base_mdp = base;
    options.pi_old = OptimalPolicyOf("frozenlake/base");
    auto job = AdaptationJob::Create(std::move(options));
    ASSERT_TRUE(job.ok()) << job.status();
    auto source = rollout::LocalBatchSource::Create(mdp, {params.fitness_mode, params.gamma}, threads);
    ASSERT_TRUE(source.ok());
    while (!(*job)->done()) ASSERT_TRUE((*job)->RunIteration(**source).ok());
    results.push_back((*job)->ResultPolicy());
  }
  EXPECT_TRUE(BitIdentical(results[0], results[1]));
  EXPECT_TRUE(BitIdentical(results[0], results[2]));
}

// Never worse than the start, on maps nobody tuned for: random 16 x 16 lakes (Gymnasium's
// rules) shifted by 3 new holes on the base optimum's route, where a uniform policy almost
// never reaches the goal. With the defaults the exact return of the result is at least the
// start policy's on every map; the paper's preset (no guard, fixed schedule) is shown to end
// below it on at least one, so the guard is what holds.
TEST(GuardTest, DefaultsNeverEndBelowTheStartOnRandomLakes) {
  int paper_below = 0;
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    SCOPED_TRACE(testing::Message() << "map seed " << seed);
    auto base_spec = envs::RandomFrozenLakeSpec({16, envs::kGymnasiumFrozenProbability, seed});
    ASSERT_TRUE(base_spec.ok()) << base_spec.status();
    envs::ShiftOptions shift;
    shift.new_obstacles = 3;
    shift.seed = seed;
    shift.base_name = "base.env";
    auto shifted = envs::MakeShiftedSpec(*base_spec, shift);
    ASSERT_TRUE(shifted.ok()) << shifted.status();
    auto env = envs::BuildEnvironment(shifted->spec);
    ASSERT_TRUE(env.ok()) << env.status();
    auto mdp = std::make_shared<const envs::TabularMdp>(std::move(env->mdp));
    auto optimum = envs::SolveOptimal(*mdp);
    ASSERT_TRUE(optimum.ok());
    const envs::PolicyTable pi_old = envs::PolicyTable::Deterministic(mdp->num_actions(), shifted->base_optimum.greedy_actions);
    for (const bool defaults : {true, false}) {
      ErpoParams params = defaults ? ErpoParams{} : *ErpoPreset("paper-frozenlake");
      params.max_iterations = 150;
      params.seed = seed;
      AdaptationJob::Options options;
      options.params = params;
      options.mdp = mdp;
      options.pi_old = pi_old;
      options.optimal_return = optimum->optimal_return;
      auto job = AdaptationJob::Create(std::move(options));
      ASSERT_TRUE(job.ok()) << job.status();
      auto source = rollout::LocalBatchSource::Create(mdp, {params.fitness_mode, params.gamma}, 1);
      ASSERT_TRUE(source.ok());
      while (!(*job)->done()) ASSERT_TRUE((*job)->RunIteration(**source).ok());
      const double start = *envs::ExpectedReturn(*mdp, (*job)->pi_old());
      const double result = *envs::ExpectedReturn(*mdp, (*job)->ResultPolicy());
      if (defaults) {
        EXPECT_GE(result, start - 1e-9 * mdp->return_scale()) << (*job)->stop_reason() << "; " << (*job)->warning();
      } else {
        paper_below += result < start;
      }
    }
  }
  EXPECT_GT(paper_below, 0) << "the paper's preset never ended below the start here: the test shows nothing";
}

}  // namespace
}  // namespace erpo::core
