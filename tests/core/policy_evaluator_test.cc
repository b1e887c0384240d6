#include "core/policy_evaluator.h"

#include <memory>
#include <vector>

#include "core/adaptation_job.h"
#include "core/erpo_params.h"
#include "envs/oracle.h"
#include "gtest/gtest.h"
#include "rollout/local_batch_source.h"
#include "tests/core/job_helpers.h"

namespace erpo::core {
namespace {

struct Level {
  std::shared_ptr<const envs::TabularMdp> mdp;
  envs::PolicyTable pi_old;
  double optimal_return = 0.0;
};

Level LevelOf(const std::string& name, const std::string& base) {
  Level level;
  level.mdp = testing_jobs::CatalogueMdp(name);
  level.pi_old = SoftenOneHotRows(testing_jobs::OptimalPolicyOf(base), 0.01);
  auto optimum = envs::SolveOptimal(*level.mdp);
  EXPECT_TRUE(optimum.ok()) << optimum.status();
  if (optimum.ok()) level.optimal_return = optimum->optimal_return;
  return level;
}

TEST(PolicyEvaluatorTest, InlineEvaluationIsTheOracles) {
  const Level level = LevelOf("frozenlake/level1", "frozenlake/base");
  ASSERT_NE(level.mdp, nullptr);
  PolicyEvaluator evaluator(level.mdp, level.optimal_return, {});
  EXPECT_EQ(evaluator.cpu_seconds(), 0.0);
  const PolicyEvaluation e = evaluator.Evaluate(7, level.pi_old, /*train=*/true);
  const double after_one = evaluator.cpu_seconds();
  EXPECT_GT(after_one, 0.0) << "its CPU time is counted";
  EXPECT_EQ(e.iteration, 7);
  auto train = envs::ExpectedReturn(*level.mdp, level.pi_old, {});
  auto greedy = envs::ExpectedReturn(*level.mdp, level.pi_old.GreedyActions(), {});
  ASSERT_TRUE(train.ok() && greedy.ok());
  EXPECT_EQ(e.train_return, *train);
  EXPECT_EQ(e.greedy_return, *greedy);
  EXPECT_EQ(e.train_optimality, envs::Optimality(*train, level.optimal_return));
  EXPECT_FALSE(evaluator.Evaluate(8, level.pi_old, /*train=*/false).train_return.has_value());
  EXPECT_GT(evaluator.cpu_seconds(), after_one);
}

// Offers faster than it evaluates: the newest offered is always evaluated, and Finish reports it.
TEST(PolicyEvaluatorTest, FinishReportsTheNewestOffered) {
  const Level level = LevelOf("frozenlake/level1", "frozenlake/base");
  ASSERT_NE(level.mdp, nullptr);
  PolicyEvaluator evaluator(level.mdp, level.optimal_return, {});
  for (int i = 0; i < 20; ++i) evaluator.Offer(i, level.pi_old, /*train=*/true);
  const auto last = evaluator.Finish();
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(last->iteration, 19);
  EXPECT_TRUE(last->train_return.has_value());
  EXPECT_FALSE(evaluator.Take().has_value());  // taken once
  EXPECT_FALSE(evaluator.Finish().has_value());
}

// A greedy-only request does not push out pi_train's evaluation, waiting or finished.
TEST(PolicyEvaluatorTest, GreedyOnlyRequestsDoNotDisplacePiTrains) {
  const Level level = LevelOf("frozenlake/level1", "frozenlake/base");
  ASSERT_NE(level.mdp, nullptr);
  PolicyEvaluator evaluator(level.mdp, level.optimal_return, {});
  evaluator.Offer(1, level.pi_old, /*train=*/true);
  evaluator.Offer(2, level.pi_old, /*train=*/false);
  const auto last = evaluator.Finish();
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(last->iteration, 1);
  EXPECT_TRUE(last->train_return.has_value());
}

// Background evaluation changes nothing the job computes; every evaluation it reports is the
// inline job's of the same iteration, no later than the record it comes with; the last record
// carries the last iteration's.
TEST(PolicyEvaluatorTest, BackgroundEvaluationReportsTheInlineFiguresOfEarlierIterations) {
  for (const auto& [name, base, preset] :
       std::vector<std::tuple<std::string, std::string, std::string>>{
           {"taxi/level3", "taxi/base", "default-deterministic"}, {"frozenlake/level1", "frozenlake/base", "mc-stochastic"}}) {
    SCOPED_TRACE(name);
    const Level level = LevelOf(name, base);
    ASSERT_NE(level.mdp, nullptr);
    ASSERT_GT(static_cast<double>(envs::OracleWork(*level.mdp)), AdaptationJob::kInlineEvalWork);
    auto params = ErpoPreset(preset);
    ASSERT_TRUE(params.ok()) << params.status();
    params->max_iterations = 60;
    params->patience = 1000;
    std::vector<std::vector<IterationRecord>> runs;
    for (const bool background : {false, true}) {
      AdaptationJob::Options options;
      options.params = *params;
      options.mdp = level.mdp;
      options.pi_old = level.pi_old;
      options.optimal_return = level.optimal_return;
      options.eval_every = 2;
      options.background_evaluation = background;
      auto job = AdaptationJob::Create(options);
      ASSERT_TRUE(job.ok()) << job.status();
      auto source = rollout::LocalBatchSource::Create(level.mdp, {params->fitness_mode, params->gamma}, 1);
      ASSERT_TRUE(source.ok());
      std::vector<IterationRecord> records;
      while (!(*job)->done()) records.push_back(*(*job)->RunIteration(**source));
      runs.push_back(std::move(records));
      // Counted on whichever thread evaluated; a job without the oracle counts none.
      EXPECT_GT((*job)->evaluation_cpu_seconds(), 0.0) << "background " << background;
      options.optimal_return.reset();
      auto plain = AdaptationJob::Create(options);
      ASSERT_TRUE(plain.ok());
      ASSERT_TRUE((*plain)->RunIteration(**source).ok());
      EXPECT_EQ((*plain)->evaluation_cpu_seconds(), 0.0);
    }
    const auto& inline_run = runs[0];
    const auto& background_run = runs[1];
    ASSERT_EQ(inline_run.size(), background_run.size());
    int64_t previous = -1;
    int reported = 0;
    for (size_t i = 0; i < inline_run.size(); ++i) {
      EXPECT_EQ(background_run[i].mean_return, inline_run[i].mean_return) << i;
      EXPECT_EQ(background_run[i].total_env_steps, inline_run[i].total_env_steps) << i;
      EXPECT_EQ(inline_run[i].evaluated_iteration.has_value(), inline_run[i].train_return.has_value()) << i;
      if (inline_run[i].evaluated_iteration) {
        EXPECT_EQ(*inline_run[i].evaluated_iteration, inline_run[i].iteration);
      }
      const IterationRecord& b = background_run[i];
      if (!b.evaluated_iteration) continue;
      ++reported;
      const int64_t k = *b.evaluated_iteration;
      EXPECT_LE(k, b.iteration);
      EXPECT_GT(k, previous);
      previous = k;
      const IterationRecord& same = inline_run[static_cast<size_t>(k)];
      ASSERT_TRUE(same.train_return.has_value()) << k;  // only scheduled iterations are evaluated
      EXPECT_EQ(b.train_return, same.train_return) << k;
      EXPECT_EQ(b.greedy_return, same.greedy_return) << k;
    }
    EXPECT_GT(reported, 1);
    ASSERT_TRUE(background_run.back().evaluated_iteration.has_value());
    EXPECT_EQ(*background_run.back().evaluated_iteration, background_run.back().iteration);
    EXPECT_GT(background_run.back().return_ci95, 0.0);
  }
}

}  // namespace
}  // namespace erpo::core
