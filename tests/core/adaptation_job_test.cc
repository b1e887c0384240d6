#include "core/adaptation_job.h"

#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "core/erpo_params.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rollout/batch.h"
#include "tests/core/job_helpers.h"

namespace erpo::core {
namespace {

using ::testing::DoubleEq;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using testing_jobs::OptimalPolicyOf;
using testing_jobs::BitIdentical;
using testing_jobs::CatalogueMdp;
using testing_jobs::RunJob;

// State 0 (start) and 1 live, 2 a dead goal; two actions; rewards of 1 and 10, so the return
// scale (largest reward constant) is 10.
std::shared_ptr<const envs::TabularMdp> TinyMdp() {
  envs::MdpBuilder b(3, 2, 10);
  b.AddOutcome(0, 0, 1.0, 1, envs::RewardTerm{1.0, 0.0}, false);
  b.AddOutcome(0, 1, 0.5, 2, envs::RewardTerm{10.0, 0.0}, true);
  b.AddOutcome(0, 1, 0.5, 0, envs::RewardTerm{1.0, 0.0}, false);
  b.AddOutcome(1, 0, 1.0, 2, envs::RewardTerm{10.0, 0.0}, true);
  b.AddOutcome(1, 1, 1.0, 0, envs::RewardTerm{1.0, 0.0}, false);
  b.AddDeadState(2);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return std::make_shared<const envs::TabularMdp>(mdp.ok() ? *std::move(mdp) : envs::TabularMdp{});
}

// What a ScriptedSource saw of one request.
struct SeenRequest {
  int64_t iteration;
  double w;
  uint64_t seed;
  int64_t batch_size;
  int64_t shard_size;
  std::vector<int32_t> changed_states;
  bool all_states_changed;
};

// A BatchSource that returns, for iteration i, statistics whose mean return is returns[i] (the
// last one repeated) and whose visits are `visits` (state 0 with actions 0 and 1, with returns
// 1 and 3, unless told otherwise; whole episodes are described below); can fail on chosen calls.
class ScriptedSource final : public rollout::BatchSource {
 public:
  explicit ScriptedSource(std::vector<double> returns) : returns_(std::move(returns)) {}

  absl::StatusOr<rollout::BatchStatistics> SampleStatistics(const rollout::SampleRequest& request) override {
    ++statistics_calls;
    return Respond(request);
  }
  absl::StatusOr<std::vector<rollout::EpisodeBatch>> SampleEpisodes(
      const rollout::SampleRequest& request) override {
    ++episode_calls;
    auto stats = Respond(request);
    if (!stats.ok()) return stats.status();
    // Whole episodes: one-step episodes in state 0, alternating actions 0 and 1, earning
    // TinyMdp's rewards 1 (id 0) and 10 (id 1): returns 1 and 10, not the scripted mean.
    rollout::EpisodeBatch batch;
    for (int64_t e = 0; e < request.batch_size; ++e) {
      batch.states.push_back(0);
      batch.actions.push_back(static_cast<int32_t>(e % 2));
      batch.reward_ids.push_back(static_cast<uint16_t>(e % 2));
      batch.episode_offsets.push_back(batch.num_steps());
      batch.returns.push_back(e % 2 == 0 ? 1.0 : 10.0);
    }
    return std::vector<rollout::EpisodeBatch>{batch};
  }

  std::vector<SeenRequest> requests;
  int statistics_calls = 0;
  int episode_calls = 0;
  std::function<bool(int call)> fail_call = [](int) { return false; };
  int64_t episodes_override = -1;  // return this many episodes instead of the batch size
  bool flat = false;                // every episode returns the mean: no signal

 private:
  absl::StatusOr<rollout::BatchStatistics> Respond(const rollout::SampleRequest& request) {
    const int call = calls_++;
    if (fail_call(call)) return absl::UnavailableError("scripted failure");
    requests.push_back(SeenRequest{
        request.iteration, request.w, request.seed, request.batch_size, request.shard_size,
        std::vector<int32_t>(request.changed_states.begin(), request.changed_states.end()),
        request.all_states_changed});
    const double mean =
        returns_[std::min<size_t>(static_cast<size_t>(request.iteration), returns_.size() - 1)];
    rollout::FirstVisitAccumulator accumulator(3, 2, rollout::FitnessMode::kEpisodeReturn, 1.0);
    const int64_t episodes = episodes_override >= 0 ? episodes_override : request.batch_size;
    for (int64_t e = 0; e < episodes; ++e) {
      // Two kinds of episode with returns mean - 1 (action 0) and mean + 1 (action 1), so the
      // batch mean is `mean` for an even batch.
      const int32_t action = static_cast<int32_t>(e % 2);
      const double g = episodes % 2 == 0 && !flat ? mean + (action == 0 ? -1.0 : 1.0) : mean;
      const int32_t state = 0;
      const double reward = g;
      accumulator.AddEpisode(absl::MakeConstSpan(&state, 1), absl::MakeConstSpan(&action, 1),
                             absl::MakeConstSpan(&reward, 1), g);
    }
    return accumulator.Take();
  }

  std::vector<double> returns_;
  int calls_ = 0;
};

AdaptationJob::Options TinyOptions(const ErpoParams& params) {
  AdaptationJob::Options options;
  options.params = params;
  options.mdp = TinyMdp();
  options.pi_old = envs::PolicyTable::Deterministic(2, std::vector<int>{1, 0, 0});
  return options;
}

ErpoParams SmallParams() {
  ErpoParams p;
  p.batch_size = 4;
  p.shard_size = 2;
  p.w0 = 0.3;
  p.nu = 0.1;
  p.w_floor = 0.01;
  p.alpha = 1.0;
  p.kappa = 0.5;
  p.transform = FitnessTransformKind::kMinMax;
  p.fitness_mode = rollout::FitnessMode::kEpisodeReturn;
  p.gamma = 1.0;
  p.p_floor = 0.0;
  p.eps_soft = 0.1;
  p.delta = 0.01;  // quiet when |eta_i - eta_{i-1}| <= 0.01 * 10 = 0.1
  p.patience = 2;
  p.max_iterations = 50;
  p.seed = 7;
  // The paper's schedule and no guard: what most tests here pin down.
  p.schedule = WeightSchedule::kFixed;
  p.guard = false;
  return p;
}

std::unique_ptr<AdaptationJob> MakeJob(AdaptationJob::Options options) {
  auto job = AdaptationJob::Create(std::move(options));
  EXPECT_TRUE(job.ok()) << job.status();
  return job.ok() ? *std::move(job) : nullptr;
}

TEST(SoftenOneHotRowsTest, SoftensOnlyOneHotRows) {
  envs::PolicyTable policy(3, 4);
  policy(0, 2) = 1.0;                 // one-hot
  policy(1, 0) = policy(1, 1) = 0.5;  // not one-hot
  policy(2, 3) = 1.0;
  const envs::PolicyTable soft = SoftenOneHotRows(policy, 0.2);
  EXPECT_THAT(soft.row(0),
              ElementsAre(DoubleEq(0.05), DoubleEq(0.05), DoubleEq(0.85), DoubleEq(0.05)));
  EXPECT_THAT(soft.row(1), ElementsAre(0.5, 0.5, 0.0, 0.0));  // untouched, bit for bit
  EXPECT_THAT(soft.row(2),
              ElementsAre(DoubleEq(0.05), DoubleEq(0.05), DoubleEq(0.05), DoubleEq(0.85)));
  const envs::PolicyTable hard = SoftenOneHotRows(policy, 0.0);
  EXPECT_THAT(hard.row(0), ElementsAre(0.0, 0.0, 1.0, 0.0));
}

TEST(AdaptationJobTest, CreateValidatesItsOptions) {
  AdaptationJob::Options no_mdp = TinyOptions(SmallParams());
  no_mdp.mdp = nullptr;
  EXPECT_EQ(AdaptationJob::Create(no_mdp).status().code(), absl::StatusCode::kInvalidArgument);

  AdaptationJob::Options bad_alpha = TinyOptions(SmallParams());
  bad_alpha.params.alpha = -1.0;
  auto job = AdaptationJob::Create(bad_alpha);
  EXPECT_EQ(job.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(job.status().message(), HasSubstr("alpha"));

  AdaptationJob::Options bad_floor = TinyOptions(SmallParams());
  bad_floor.params.p_floor = 0.5;  // p_floor * A = 1 with two actions
  EXPECT_THAT(AdaptationJob::Create(bad_floor).status().message(), HasSubstr("p_floor"));

  AdaptationJob::Options wrong_shape = TinyOptions(SmallParams());
  wrong_shape.pi_old = envs::PolicyTable::Uniform(3, 3);
  EXPECT_FALSE(AdaptationJob::Create(wrong_shape).ok());

  AdaptationJob::Options not_a_distribution = TinyOptions(SmallParams());
  not_a_distribution.pi_old(0, 0) = 0.7;  // row 0 sums to 1.7
  EXPECT_FALSE(AdaptationJob::Create(not_a_distribution).ok());

  AdaptationJob::Options zero_optimum = TinyOptions(SmallParams());
  zero_optimum.optimal_return = 0.0;
  // Not a bad command line (exit 2) but a property of the environment: optimality is undefined.
  EXPECT_EQ(AdaptationJob::Create(zero_optimum).status().code(),
            absl::StatusCode::kFailedPrecondition);
  AdaptationJob::Options negative_optimum = TinyOptions(SmallParams());
  negative_optimum.optimal_return = -13.0;  // costs only: the cost ratio (docs/ALGORITHM.md)
  EXPECT_TRUE(AdaptationJob::Create(negative_optimum).ok());
}

// pi_old is softened with eps_soft, pi_new starts uniform, pi_train mixes them with w0, and the
// greedy policy is pi_train's argmax.
TEST(AdaptationJobTest, StartsFromSoftenedPiOldAndUniformPiNew) {
  auto job = MakeJob(TinyOptions(SmallParams()));
  ASSERT_NE(job, nullptr);
  EXPECT_THAT(job->pi_old().row(0), ElementsAre(DoubleEq(0.05), DoubleEq(0.95)));
  EXPECT_THAT(job->pi_old().row(1), ElementsAre(DoubleEq(0.95), DoubleEq(0.05)));
  EXPECT_THAT(job->pi_new().row(0), ElementsAre(0.5, 0.5));
  EXPECT_EQ(job->CurrentWeight(), 0.3);
  const envs::PolicyTable train = job->TrainingPolicy();
  EXPECT_DOUBLE_EQ(train(0, 0), 0.3 * 0.05 + 0.7 * 0.5);
  EXPECT_DOUBLE_EQ(train(0, 1), 0.3 * 0.95 + 0.7 * 0.5);
  EXPECT_TRUE(train.Validate(3, 2).ok());
  const envs::PolicyTable greedy = job->GreedyPolicy();
  EXPECT_THAT(greedy.row(0), ElementsAre(0.0, 1.0));
  EXPECT_THAT(greedy.row(1), ElementsAre(1.0, 0.0));
  EXPECT_FALSE(job->done());
  EXPECT_EQ(job->iteration(), 0);
}

// Each request carries the iteration, the schedule's w, the job's seed and sizes; the first
// says every row changed, later ones list the rows the previous update touched.
TEST(AdaptationJobTest, RequestsCarryScheduleSeedAndChangedRows) {
  auto job = MakeJob(TinyOptions(SmallParams()));
  ASSERT_NE(job, nullptr);
  ScriptedSource source({5.0, 6.0, 7.0, 8.0, 9.0});
  for (int i = 0; i < 5; ++i) {
    auto record = job->RunIteration(source);
    ASSERT_TRUE(record.ok()) << record.status();
    EXPECT_EQ(record->iteration, i);
    EXPECT_EQ(record->w, job->params().WeightAt(i));
    EXPECT_EQ(record->episodes, 4);
    EXPECT_EQ(record->states_updated, 1);
    EXPECT_DOUBLE_EQ(record->mean_return, 5.0 + i);
    EXPECT_EQ(record->env_steps, 4);
    EXPECT_EQ(record->total_env_steps, 4 * (i + 1));
  }
  ASSERT_EQ(source.requests.size(), 5u);
  const double expected_w[] = {0.3, 0.2, 0.1, 0.01, 0.01};
  for (int i = 0; i < 5; ++i) {
    const SeenRequest& r = source.requests[i];
    EXPECT_EQ(r.iteration, i);
    EXPECT_NEAR(r.w, expected_w[i], 1e-15);
    EXPECT_EQ(r.seed, 7u);
    EXPECT_EQ(r.batch_size, 4);
    EXPECT_EQ(r.shard_size, 2);
    EXPECT_EQ(r.all_states_changed, i == 0);
    if (i > 0) {
      EXPECT_THAT(r.changed_states, ElementsAre(0));
    }
  }
  EXPECT_EQ(job->total_env_steps(), 20);
  EXPECT_EQ(source.statistics_calls, 5);
  EXPECT_EQ(source.episode_calls, 0);  // min-max is affine: sufficient statistics suffice
}

// After an iteration the update has moved pi_new towards the fitter action (the scripted batch
// gives action 1 the higher return) by the replicator rule, with kappa 0.5 and alpha 1:
// f = (0.5, 1.5) from (0.5, 0.5) gives (0.25, 0.75).
TEST(AdaptationJobTest, IterationAppliesTheReplicatorUpdate) {
  auto job = MakeJob(TinyOptions(SmallParams()));
  ASSERT_NE(job, nullptr);
  ScriptedSource source({5.0});
  ASSERT_TRUE(job->RunIteration(source).ok());
  EXPECT_NEAR(job->pi_new()(0, 0), 0.25, 1e-15);
  EXPECT_NEAR(job->pi_new()(0, 1), 0.75, 1e-15);
  EXPECT_THAT(job->pi_new().row(1), ElementsAre(0.5, 0.5));  // state 1 not visited
  const double w = job->CurrentWeight();                     // the next iteration's, 0.2
  EXPECT_NEAR(w, 0.2, 1e-15);
  EXPECT_DOUBLE_EQ(job->TrainingPolicy()(0, 1), w * 0.95 + (1 - w) * 0.75);
}

// Constant returns: every iteration is quiet, but quiet iterations count only once w is at its
// floor (iteration 3 here: max(0.3 - 3 * 0.1, 0.01)). The first at-floor iteration is compared
// with the one before it, so with patience p the job stops after iteration 3 + p - 1.
TEST(AdaptationJobTest, StopsOnlyOnceWIsAtItsFloor) {
  for (const int patience : {1, 2, 4}) {
    ErpoParams p = SmallParams();
    p.patience = patience;
    auto job = MakeJob(TinyOptions(p));
    ASSERT_NE(job, nullptr);
    ScriptedSource source({5.0});
    while (!job->done()) ASSERT_TRUE(job->RunIteration(source).ok());
    EXPECT_EQ(job->stop_reason(), "converged") << patience;
    EXPECT_EQ(job->iteration(), 3 + patience) << patience;
  }
}

TEST(AdaptationJobTest, NeverConvergesWhileWIsAboveItsFloor) {
  ErpoParams p = SmallParams();
  p.nu = 0.0;  // w stays at w0 = 0.3 > w_floor
  p.max_iterations = 12;
  auto job = MakeJob(TinyOptions(p));
  ASSERT_NE(job, nullptr);
  ScriptedSource source({5.0});
  while (!job->done()) ASSERT_TRUE(job->RunIteration(source).ok());
  EXPECT_EQ(job->stop_reason(), "max_iterations");
  EXPECT_EQ(job->iteration(), 12);
  auto after = job->RunIteration(source);
  EXPECT_EQ(after.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(job->iteration(), 12);
}

// Quiet means |eta_i - eta_{i-1}| <= delta * return_scale (0.01 * 10 = 0.1 here); a loud
// iteration restarts the count. Returns are multiples of 1/16 so batch means are exact.
TEST(AdaptationJobTest, QuietIterationsAreWithinDeltaTimesTheReturnScale) {
  ErpoParams p = SmallParams();
  p.w0 = 0.0;
  p.nu = 0.0;
  p.w_floor = 0.0;  // at the floor from the start
  p.patience = 3;
  {
    auto job = MakeJob(TinyOptions(p));
    ASSERT_NE(job, nullptr);
    ScriptedSource source({5.0, 5.0625, 5.0, 5.0625, 5.0, 5.0625});
    while (!job->done()) ASSERT_TRUE(job->RunIteration(source).ok());
    EXPECT_EQ(job->stop_reason(), "converged");
    EXPECT_EQ(job->iteration(), 4);  // iteration 0 has nothing to compare with
  }
  {
    auto job = MakeJob(TinyOptions(p));
    ASSERT_NE(job, nullptr);
    // Quiet at 1, loud at 2 (0.25 > 0.1), quiet at 3, 4, 5.
    ScriptedSource source({5.0, 5.0625, 5.3125, 5.25, 5.3125, 5.25, 9.0});
    while (!job->done()) ASSERT_TRUE(job->RunIteration(source).ok());
    EXPECT_EQ(job->stop_reason(), "converged");
    EXPECT_EQ(job->iteration(), 6);
  }
  {
    p.max_iterations = 9;
    auto job = MakeJob(TinyOptions(p));
    ASSERT_NE(job, nullptr);
    ScriptedSource source({5.0, 5.25, 5.0, 5.25, 5.0, 5.25, 5.0, 5.25, 5.0, 5.25});  // always loud
    while (!job->done()) ASSERT_TRUE(job->RunIteration(source).ok());
    EXPECT_EQ(job->stop_reason(), "max_iterations");
    EXPECT_EQ(job->iteration(), 9);
  }
}

// A failing source, or one returning the wrong number of episodes, fails the iteration and
// leaves the job as it was, so the same iteration can be retried.
TEST(AdaptationJobTest, FailedIterationLeavesTheJobUnchanged) {
  auto job = MakeJob(TinyOptions(SmallParams()));
  ASSERT_NE(job, nullptr);
  ScriptedSource source({5.0});
  source.fail_call = [](int call) { return call == 1; };
  ASSERT_TRUE(job->RunIteration(source).ok());
  const envs::PolicyTable pi_before = job->pi_new();
  auto failed = job->RunIteration(source);
  EXPECT_EQ(failed.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(job->iteration(), 1);
  EXPECT_EQ(job->total_env_steps(), 4);
  EXPECT_TRUE(BitIdentical(job->pi_new(), pi_before));

  source.episodes_override = 3;
  auto short_batch = job->RunIteration(source);
  EXPECT_EQ(short_batch.status().code(), absl::StatusCode::kInternal);
  EXPECT_EQ(job->iteration(), 1);
  EXPECT_TRUE(BitIdentical(job->pi_new(), pi_before));

  source.episodes_override = -1;
  auto retried = job->RunIteration(source);
  ASSERT_TRUE(retried.ok()) << retried.status();
  EXPECT_EQ(retried->iteration, 1);
  EXPECT_EQ(source.requests.back().iteration, 1);
  EXPECT_THAT(source.requests.back().changed_states, ElementsAre(0));
}

// The exponential transform is not affine, so the job asks for whole episodes.
TEST(AdaptationJobTest, ExponentialTransformAsksForWholeEpisodes) {
  ErpoParams p = SmallParams();
  p.transform = FitnessTransformKind::kExponential;
  auto job = MakeJob(TinyOptions(p));
  ASSERT_NE(job, nullptr);
  ScriptedSource source({5.0});
  auto record = job->RunIteration(source);
  ASSERT_TRUE(record.ok()) << record.status();
  EXPECT_EQ(source.episode_calls, 1);
  EXPECT_EQ(source.statistics_calls, 0);
  // eta_i is the mean return (of 1 and 10, alternately), not the mean of phi.
  EXPECT_DOUBLE_EQ(record->mean_return, 5.5);
  EXPECT_GT(job->pi_new()(0, 1), job->pi_new()(0, 0));
}

// Regression (found by tests/fuzz worker_message): with the exponential transform, returns
// more than 2^15 from the batch mean (within the MDP's bounds, so the coordinator accepts them)
// overflowed the fixed-point sum of squares: undefined behaviour, a NaN deviation and a NaN
// pi_new.
TEST(AdaptationJobTest, ExponentialTransformWithReturnsFarApartKeepsPiNewAPolicy) {
  // One decision in state 0: action 0 ends the episode with 1e5, action 1 with 0.
  envs::MdpBuilder b(2, 2, 10);
  b.AddOutcome(0, 0, 1.0, 1, envs::RewardTerm{1e5, 0.0}, true);
  b.AddOutcome(0, 1, 1.0, 1, envs::RewardTerm{0.0, 0.0}, true);
  b.AddDeadState(1);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  AdaptationJob::Options options;
  options.params = SmallParams();
  options.params.transform = FitnessTransformKind::kExponential;
  options.params.shard_size = 4;
  options.mdp = std::make_shared<const envs::TabularMdp>(*std::move(mdp));
  options.pi_old = envs::PolicyTable::Uniform(2, 2);
  auto job = MakeJob(options);
  ASSERT_NE(job, nullptr);

  class FarApartSource final : public rollout::BatchSource {
   public:
    absl::StatusOr<rollout::BatchStatistics> SampleStatistics(const rollout::SampleRequest&) override {
      return absl::InternalError("episodes only");
    }
    absl::StatusOr<std::vector<rollout::EpisodeBatch>> SampleEpisodes(const rollout::SampleRequest&) override {
      rollout::EpisodeBatch batch;  // 3 episodes returning 0, one returning 1e5: 75000 off the mean
      batch.states = {0, 0, 0, 0};
      batch.actions = {1, 1, 1, 0};
      batch.reward_ids = {1, 1, 1, 0};  // the MDP's rewards: 1e5 is term 0, 0 term 1
      batch.episode_offsets = {0, 1, 2, 3, 4};
      batch.returns = {0.0, 0.0, 0.0, 1e5};
      return std::vector<rollout::EpisodeBatch>{batch};
    }
  } source;
  auto record = job->RunIteration(source);
  ASSERT_TRUE(record.ok()) << record.status();
  EXPECT_TRUE(job->pi_new().Validate(2, 2).ok()) << job->pi_new().Validate(2, 2);
  EXPECT_GT(job->pi_new()(0, 0), job->pi_new()(0, 1));
}

// With evaluation on, each record holds the oracle's return of pi_train after the update (the
// policy the next iteration samples) and of its greedy policy, and their optimality.
TEST(AdaptationJobTest, RecordsExactReturnsWhenEvaluationIsOn) {
  AdaptationJob::Options options = TinyOptions(SmallParams());
  auto optimum = envs::SolveOptimal(*options.mdp);
  ASSERT_TRUE(optimum.ok()) << optimum.status();
  options.optimal_return = optimum->optimal_return;
  auto job = MakeJob(options);
  ASSERT_NE(job, nullptr);
  ScriptedSource source({5.0});
  auto record = job->RunIteration(source);
  ASSERT_TRUE(record.ok()) << record.status();
  const envs::PolicyTable train = job->TrainingPolicy();
  auto train_return = envs::ExpectedReturn(*options.mdp, train);
  auto greedy_return = envs::ExpectedReturn(*options.mdp, job->GreedyPolicy());
  ASSERT_TRUE(train_return.ok() && greedy_return.ok());
  ASSERT_TRUE(record->train_return.has_value());
  EXPECT_EQ(*record->train_return, *train_return);
  EXPECT_EQ(*record->greedy_return, *greedy_return);
  EXPECT_DOUBLE_EQ(*record->train_optimality, *train_return / optimum->optimal_return);
  EXPECT_DOUBLE_EQ(*record->greedy_optimality, *greedy_return / optimum->optimal_return);

  auto unevaluated = MakeJob(TinyOptions(SmallParams()));
  ASSERT_NE(unevaluated, nullptr);
  auto plain = unevaluated->RunIteration(source);
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->train_return.has_value());
  EXPECT_FALSE(plain->train_optimality.has_value());
}

// eval_every: every N-th iteration, or (0) the budget's schedule; the first and last always.
TEST(AdaptationJobTest, EvalEverySchedulesTheExactEvaluations) {
  auto mdp = testing_jobs::CatalogueMdp("frozenlake/level1");
  ASSERT_NE(mdp, nullptr);
  const envs::PolicyTable pi_old = testing_jobs::OptimalPolicyOf("frozenlake/base");
  auto optimum = envs::SolveOptimal(*mdp);
  ASSERT_TRUE(optimum.ok());
  auto params = ErpoPreset("mc-stochastic");
  ASSERT_TRUE(params.ok());
  params->max_iterations = 40;
  params->patience = 1000;
  for (const int64_t every : {int64_t{3}, int64_t{0}}) {
    SCOPED_TRACE(every);
    AdaptationJob::Options options;
    options.params = *params;
    options.mdp = mdp;
    options.pi_old = pi_old;
    options.optimal_return = optimum->optimal_return;
    options.eval_every = every;
    auto job = AdaptationJob::Create(options);
    ASSERT_TRUE(job.ok()) << job.status();
    auto source = rollout::LocalBatchSource::Create(mdp, {params->fitness_mode, params->gamma}, 1);
    ASSERT_TRUE(source.ok());
    std::vector<IterationRecord> records;
    while (!(*job)->done()) records.push_back(*(*job)->RunIteration(**source));
    ASSERT_EQ(records.size(), 40u);
    const double work = static_cast<double>(envs::OracleWork(*mdp));
    int evaluated = 0;
    for (const IterationRecord& r : records) {
      bool want = r.iteration == 0 || r.iteration == 39;
      if (every > 0) {
        want = want || r.iteration % every == 0;
      } else {
        const double per_step = AdaptationJob::kEvalShare * AdaptationJob::kOutcomesPerStep;
        want = want || std::floor(per_step * static_cast<double>(r.total_env_steps) / work) >
                           std::floor(per_step * static_cast<double>(r.total_env_steps - r.env_steps) / work);
      }
      EXPECT_EQ(r.train_return.has_value(), want) << r.iteration;
      evaluated += r.train_return.has_value();
    }
    if (every == 0) {
      // Within the budget, give or take the first and last.
      const double budget = AdaptationJob::kEvalShare * AdaptationJob::kOutcomesPerStep *
                            static_cast<double>(records.back().total_env_steps) / work;
      EXPECT_LE(evaluated, budget + 2);
      EXPECT_LT(evaluated, 40);
    }
  }
}

// Determinism with the real in-process sampler on a stochastic catalogue level.
class AdaptationDeterminismTest : public ::testing::TestWithParam<FitnessTransformKind> {
 protected:
  static constexpr int64_t kIterations = 12;
  ErpoParams Params() const {
    ErpoParams params;  // the project's defaults, whatever they are, with a short schedule
    params.batch_size = 64;
    params.transform = GetParam();
    params.w0 = 0.5;
    params.nu = 0.1;
    params.w_floor = 0.0;
    params.seed = 11;
    return params;
  }
  std::shared_ptr<const envs::TabularMdp> mdp_ = CatalogueMdp("frozenlake/level1");
  envs::PolicyTable pi_old_ = OptimalPolicyOf("frozenlake/base");
};

TEST_P(AdaptationDeterminismTest, SameSeedSamePolicyBitForBit) {
  ASSERT_NE(mdp_, nullptr);
  const auto a = RunJob(mdp_, pi_old_, Params(), 2, kIterations);
  const auto b = RunJob(mdp_, pi_old_, Params(), 2, kIterations);
  ASSERT_EQ(a.iterations, kIterations);
  EXPECT_TRUE(BitIdentical(a.pi_new, b.pi_new));
  EXPECT_TRUE(BitIdentical(a.pi_train, b.pi_train));
  EXPECT_EQ(a.env_steps, b.env_steps);
  // Not trivially: the policy moved away from uniform.
  EXPECT_FALSE(
      BitIdentical(a.pi_new, envs::PolicyTable::Uniform(mdp_->num_states(), mdp_->num_actions())));
}

TEST_P(AdaptationDeterminismTest, ThreadsAndShardSizeDoNotChangeThePolicy) {
  ASSERT_NE(mdp_, nullptr);
  const auto reference = RunJob(mdp_, pi_old_, Params(), 1, kIterations);
  for (const int threads : {1, 2, 3}) {
    for (const int64_t shard : {1, 7, 64}) {
      ErpoParams params = Params();
      params.shard_size = shard;
      const auto run = RunJob(mdp_, pi_old_, params, threads, kIterations);
      EXPECT_TRUE(BitIdentical(run.pi_new, reference.pi_new))
          << threads << " threads, shard " << shard;
      EXPECT_TRUE(BitIdentical(run.pi_train, reference.pi_train))
          << threads << " threads, shard " << shard;
      EXPECT_EQ(run.env_steps, reference.env_steps);
    }
  }
}

TEST_P(AdaptationDeterminismTest, DifferentSeedDifferentPolicy) {
  ASSERT_NE(mdp_, nullptr);
  ErpoParams other = Params();
  other.seed = 12;
  const auto a = RunJob(mdp_, pi_old_, Params(), 2, kIterations);
  const auto b = RunJob(mdp_, pi_old_, other, 2, kIterations);
  EXPECT_FALSE(BitIdentical(a.pi_new, b.pi_new));
  EXPECT_FALSE(BitIdentical(a.pi_train, b.pi_train));
}

// BatchSource's contract: "every source returns the same batch for the same request". A
// LocalBatchSource that served one job must serve the next job's request (a different pi_old)
// like a fresh source does.
// (This test found a reused source keeping the first job's pi_old.)
TEST(LocalBatchSourceContractTest, ReusedSourceSamplesTheNewJobsPiOld) {
  const auto mdp = CatalogueMdp("frozenlake/level1");
  ASSERT_NE(mdp, nullptr);
  ErpoParams params;
  params.batch_size = 64;
  params.w0 = 0.5;
  auto shared = rollout::LocalBatchSource::Create(
      mdp, rollout::RolloutOptions{params.fitness_mode, params.gamma}, 2);
  ASSERT_TRUE(shared.ok()) << shared.status();
  RunJob(mdp, OptimalPolicyOf("frozenlake/base"), params, 2, 3, std::nullopt, shared->get());
  const envs::PolicyTable uniform =
      envs::PolicyTable::Uniform(mdp->num_states(), mdp->num_actions());
  const auto on_shared = RunJob(mdp, uniform, params, 2, 3, std::nullopt, shared->get());
  const auto on_fresh = RunJob(mdp, uniform, params, 2, 3);
  EXPECT_TRUE(BitIdentical(on_shared.pi_new, on_fresh.pi_new));
}

INSTANTIATE_TEST_SUITE_P(Transforms, AdaptationDeterminismTest,
                         ::testing::Values(FitnessTransformKind::kMinMax,
                                           FitnessTransformKind::kFixedShift,
                                           FitnessTransformKind::kExponential),
                         [](const ::testing::TestParamInfo<FitnessTransformKind>& param_info) {
                           switch (param_info.param) {
                             case FitnessTransformKind::kMinMax:
                               return "MinMax";
                             case FitnessTransformKind::kFixedShift:
                               return "FixedShift";
                             case FitnessTransformKind::kExponential:
                               return "Exponential";
                           }
                           return "Unknown";
                         });


// The signal schedule: w moves only after a batch with signal, and a job whose batches never
// have any stops with no_signal at w = 1, returning pi_old, instead of handing pi_train to an
// uninformed pi_new.
TEST(AdaptationJobTest, SignalScheduleHoldsWWhileBatchesCarryNoSignal) {
  ErpoParams p = SmallParams();
  p.schedule = WeightSchedule::kSignal;
  p.w0 = 1.0;
  p.w_floor = 0.0;
  p.patience = 3;
  auto job = MakeJob(TinyOptions(p));
  ASSERT_NE(job, nullptr);
  ScriptedSource source({5.0});
  source.flat = true;
  while (!job->done()) {
    auto record = job->RunIteration(source);
    ASSERT_TRUE(record.ok()) << record.status();
    EXPECT_EQ(record->w, 1.0) << "w moved without signal at iteration " << record->iteration;
    EXPECT_FALSE(record->signal);
  }
  EXPECT_EQ(job->iteration(), 3);
  EXPECT_EQ(job->stop_reason(), "no_signal");
  EXPECT_TRUE(job->nothing_learnt());
  EXPECT_FALSE(job->warning().empty());
  EXPECT_TRUE(BitIdentical(job->ResultPolicy(), job->pi_old()));

  // With signal the same job steps w down by nu each iteration.
  auto moving = MakeJob(TinyOptions(p));
  ScriptedSource signalled({5.0});
  for (int i = 0; i < 3; ++i) {
    auto record = moving->RunIteration(signalled);
    ASSERT_TRUE(record.ok());
    EXPECT_TRUE(record->signal);
    EXPECT_DOUBLE_EQ(record->w, p.WeightAt(i));
  }
}

// The guard: iteration 0 samples pi_old alone; a final batch significantly below it (a drop
// of 4 with a standard deviation of about 1 over 4 episodes) makes the result the best policy
// sampled, here pi_old itself, with a warning; a final batch that is better keeps pi_train.
TEST(AdaptationJobTest, GuardReturnsTheBestPolicyWhenTheFinalOneIsSignificantlyWorse) {
  ErpoParams p = SmallParams();
  p.guard = true;
  p.max_iterations = 4;
  {
    auto job = MakeJob(TinyOptions(p));
    ASSERT_NE(job, nullptr);
    ScriptedSource source({9.0, 7.0, 6.0, 5.0});
    std::vector<double> weights;
    while (!job->done()) {
      auto record = job->RunIteration(source);
      ASSERT_TRUE(record.ok()) << record.status();
      weights.push_back(record->w);
    }
    EXPECT_THAT(weights, ElementsAre(1.0, p.WeightAt(0), p.WeightAt(1), p.WeightAt(2)));
    ASSERT_TRUE(job->start_estimate().has_value());
    EXPECT_DOUBLE_EQ(job->start_estimate()->mean, 9.0);
    EXPECT_EQ(job->result_source(), AdaptationJob::ResultSource::kBest);
    EXPECT_EQ(job->best_iteration(), 0);
    EXPECT_TRUE(job->nothing_learnt());
    EXPECT_THAT(job->warning(), HasSubstr("below the start"));
    EXPECT_TRUE(BitIdentical(job->ResultPolicy(), job->pi_old())) << "the reference batch sampled pi_old alone";
    // A snapshot keeps the choice, and is allocated once (a string grown by doubling would
    // hold twice a large job's bytes at the coordinator's peak).
    const std::string snapshot = job->Snapshot();
    EXPECT_LT(snapshot.capacity() - snapshot.size(), 256u) << snapshot.size() << " bytes";
    auto copy = MakeJob(TinyOptions(p));
    ASSERT_TRUE(copy->Restore(snapshot).ok());
    EXPECT_EQ(copy->result_source(), AdaptationJob::ResultSource::kBest);
    EXPECT_TRUE(BitIdentical(copy->ResultPolicy(), job->ResultPolicy()));
  }
  {
    auto job = MakeJob(TinyOptions(p));
    ScriptedSource source({5.0, 6.0, 7.0, 8.0});
    while (!job->done()) ASSERT_TRUE(job->RunIteration(source).ok());
    EXPECT_EQ(job->result_source(), AdaptationJob::ResultSource::kFinal);
    EXPECT_FALSE(job->nothing_learnt());
    EXPECT_TRUE(job->warning().empty());
    EXPECT_TRUE(BitIdentical(job->ResultPolicy(), job->TrainingPolicy()));
  }
}

TEST(AdaptationJobTest, SignificanceTestIsOneSidedWelchAt99Percent) {
  using E = AdaptationJob::ReturnEstimate;
  // se = sqrt(1/100 + 1/100) = 0.1414: a drop of 0.3 is z 2.12 (not significant), 0.4 is 2.83.
  EXPECT_FALSE(AdaptationJob::SignificantlyBelow(E{9.7, 1.0, 100}, E{10.0, 1.0, 100}, 10.0));
  EXPECT_TRUE(AdaptationJob::SignificantlyBelow(E{9.6, 1.0, 100}, E{10.0, 1.0, 100}, 10.0));
  EXPECT_FALSE(AdaptationJob::SignificantlyBelow(E{11.0, 1.0, 100}, E{10.0, 1.0, 100}, 10.0)) << "one-sided";
  // Constant batches: any real drop counts, rounding does not.
  EXPECT_TRUE(AdaptationJob::SignificantlyBelow(E{9.99, 0.0, 5}, E{10.0, 0.0, 5}, 10.0));
  EXPECT_FALSE(AdaptationJob::SignificantlyBelow(E{10.0 - 1e-12, 0.0, 5}, E{10.0, 0.0, 5}, 10.0));
}

}  // namespace
}  // namespace erpo::core
