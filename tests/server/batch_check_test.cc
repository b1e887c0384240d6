#include "server/batch_check.h"

#include <cstdint>
#include <limits>

#include "core/job_setup.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::server {
namespace {

using ::testing::HasSubstr;

// Regression (found by tests/fuzz worker_message): a worker's return outside the
// environment's return bounds (1e300, infinite, NaN) passed CheckBatch and overflowed the
// coordinator's fixed-point sums (undefined behaviour; a NaN pi_new served to every worker).
// Rewards no longer come from the worker: CheckBatch computes each from its reward id, which
// must name one of the environment's rewards.
TEST(CheckBatchTest, ReturnsOutsideTheBoundsAndUnknownRewardIdsAreRejected) {
  // Paper FrozenLake 8x8: returns in [0, 249500] (500 - t at the goal, cap 500).
  auto env = core::BuildEnvironmentFrom(core::EnvironmentSource{"frozenlake/base", ""});
  ASSERT_TRUE(env.ok()) << env.status();
  const envs::TabularMdp& mdp = (*env)->mdp;
  const auto terms = mdp.reward_terms();
  ASSERT_GE(terms.size(), 2u);
  rollout::EpisodeBatch good;
  good.states = {0, 1, 2};
  good.actions = {2, 2, 2};
  good.reward_ids = {1, 0, static_cast<uint16_t>(terms.size() - 1)};
  good.episode_offsets = {0, 1, 3};
  good.returns = {0.0, 0.0};
  ShardBatch checked = good;
  ASSERT_TRUE(CheckBatch(checked, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).ok());
  for (const uint16_t bad : {static_cast<uint16_t>(terms.size()), uint16_t{0xFFFF}}) {
    ShardBatch batch = good;
    std::get<rollout::EpisodeBatch>(batch).reward_ids[1] = bad;
    EXPECT_FALSE(CheckBatch(batch, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).ok()) << "reward id " << bad;
  }
  ShardBatch missing = good;
  std::get<rollout::EpisodeBatch>(missing).reward_ids.pop_back();
  EXPECT_FALSE(CheckBatch(missing, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).ok());
  for (const double bad : {1e300, -1e300, -1.0, 3e5, std::numeric_limits<double>::infinity(),
                           std::numeric_limits<double>::quiet_NaN()}) {
    ShardBatch batch = good;
    std::get<rollout::EpisodeBatch>(batch).returns[1] = bad;
    EXPECT_FALSE(CheckBatch(batch, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).ok()) << "return " << bad;
  }
}

// The same for sufficient statistics: an infinite min or max made the min-max fitness NaN.
TEST(CheckBatchTest, StatisticsMinMaxOutsideTheReturnBoundsAreRejected) {
  auto env = core::BuildEnvironmentFrom(core::EnvironmentSource{"frozenlake/base", ""});
  ASSERT_TRUE(env.ok()) << env.status();
  const envs::TabularMdp& mdp = (*env)->mdp;
  rollout::BatchStatistics good;
  good.pairs = {rollout::VisitStat{0, 1, {}}};
  good.states = {rollout::VisitStat{0, 1, {}}};
  good.episodes = 1;
  good.steps = 1;
  good.min_value = 0.0;
  good.max_value = 1.0;
  ShardBatch checked = good;
  ASSERT_TRUE(CheckBatch(checked, 0, 1, mdp, rollout::FitnessMode::kReturnToGo).ok());
  for (const double infinite : {std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}) {
    rollout::BatchStatistics stats = good;
    (infinite > 0 ? stats.max_value : stats.min_value) = infinite;
    ShardBatch batch = stats;
    EXPECT_FALSE(CheckBatch(batch, 0, 1, mdp, rollout::FitnessMode::kReturnToGo).ok()) << infinite;
  }
}

// Regression: a worker could send a sum of 2^100 for one pair; it passed every check (keys,
// counts, min and max) and dominated the update. A key's mean must lie within the batch's own
// min and max.
TEST(CheckBatchTest, StatisticsMeanOutsideTheBatchsMinAndMaxIsRejected) {
  auto env = core::BuildEnvironmentFrom(core::EnvironmentSource{"frozenlake/base", ""});
  ASSERT_TRUE(env.ok()) << env.status();
  const envs::TabularMdp& mdp = (*env)->mdp;
  rollout::BatchStatistics good;
  good.pairs = {rollout::VisitStat{0, 2, {}}, rollout::VisitStat{5, 1, {}}};
  good.pairs[0].sum.Add(0.5);
  good.pairs[0].sum.Add(1.0);
  good.pairs[1].sum.Add(0.5);
  good.states = {rollout::VisitStat{0, 2, good.pairs[0].sum}};
  good.episodes = 2;
  good.steps = 4;
  good.min_value = 0.5;
  good.max_value = 1.0;
  ShardBatch checked = good;
  ASSERT_TRUE(CheckBatch(checked, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).ok());
  const rollout::FixedSum huge = rollout::FixedSum::FromHalves(int64_t{1} << 4, 0);  // 2^68 / 2^32 = 2^36
  for (int which = 0; which < 3; ++which) {
    rollout::BatchStatistics stats = good;
    rollout::VisitStat& v = which == 0 ? stats.pairs[0] : which == 1 ? stats.pairs[1] : stats.states[0];
    v.sum = huge;
    ShardBatch batch = stats;
    const absl::Status st = CheckBatch(batch, 0, 2, mdp, rollout::FitnessMode::kReturnToGo);
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << which;
    EXPECT_THAT(st.message(), HasSubstr("mean outside the batch's min and max")) << which;
  }
  rollout::BatchStatistics below = good;
  below.pairs[1].sum = rollout::FixedSum();
  below.pairs[1].sum.Add(0.25);  // one visit at 0.25, under the batch's min of 0.5
  ShardBatch batch = below;
  EXPECT_FALSE(CheckBatch(batch, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).ok());
}


// Model mode: first-visit steps within the cap, and only transitions the environment can
// make, counted once per step; counts are refused outside the model mode.
TEST(CheckBatchTest, ModelModeTransitionsAreCheckedAgainstTheEnvironment) {
  auto env = core::BuildEnvironmentFrom(core::EnvironmentSource{"frozenlake/level1", ""});
  ASSERT_TRUE(env.ok()) << env.status();
  const envs::TabularMdp& mdp = (*env)->mdp;
  // Two steps of one episode: pair 1 (state 0, action 1) twice, its first outcome each time.
  const int32_t pair = 1;
  const envs::Transition& e = mdp.transitions()[mdp.outcome_begin(pair)];
  rollout::BatchStatistics good;
  good.pairs = {rollout::VisitStat{pair, 1, {}}};
  good.states = {rollout::VisitStat{0, 1, {}}};
  good.episodes = 1;
  good.steps = 2;
  good.min_value = 0.0;
  good.max_value = 0.0;
  good.transitions = {{pair, e.next_state, e.reward_id, e.terminal, 2}};
  ShardBatch checked = good;
  ASSERT_TRUE(CheckBatch(checked, 0, 1, mdp, rollout::FitnessMode::kModel).ok());
  EXPECT_FALSE(CheckBatch(checked, 0, 1, mdp, rollout::FitnessMode::kReturnToGo).ok())
      << "transition counts outside the model mode";

  rollout::BatchStatistics impossible = good;
  impossible.transitions[0].next_state = mdp.num_states() - 1;  // not a neighbour of state 0
  ShardBatch batch = impossible;
  EXPECT_THAT(CheckBatch(batch, 0, 1, mdp, rollout::FitnessMode::kModel).message(),
              HasSubstr("cannot make"));
  rollout::BatchStatistics miscounted = good;
  miscounted.transitions[0].count = 1;
  batch = miscounted;
  EXPECT_THAT(CheckBatch(batch, 0, 1, mdp, rollout::FitnessMode::kModel).message(), HasSubstr("add up"));
  rollout::BatchStatistics unvisited = good;  // counts for a pair the batch never visited
  const int32_t other = 2;
  const envs::Transition& f = mdp.transitions()[mdp.outcome_begin(other)];
  unvisited.transitions[0].count = 1;
  unvisited.transitions.push_back({other, f.next_state, f.reward_id, f.terminal, 1});
  batch = unvisited;
  EXPECT_THAT(CheckBatch(batch, 0, 1, mdp, rollout::FitnessMode::kModel).message(), HasSubstr("visited pairs"));
  rollout::BatchStatistics late = good;
  late.max_value = mdp.max_steps();  // a first visit at the cap cannot happen
  batch = late;
  EXPECT_FALSE(CheckBatch(batch, 0, 1, mdp, rollout::FitnessMode::kModel).ok());
}


// The guard's estimates come from the returns' sums: a mean return outside the bounds, or
// squared returns below the squared mean (a negative variance), is refused.
TEST(CheckBatchTest, ForgedReturnSumsAreRejected) {
  auto env = core::BuildEnvironmentFrom(core::EnvironmentSource{"frozenlake/base", ""});
  ASSERT_TRUE(env.ok()) << env.status();
  const envs::TabularMdp& mdp = (*env)->mdp;
  rollout::BatchStatistics good;
  good.pairs = {rollout::VisitStat{0, 2, {}}};
  good.pairs[0].sum.Add(200.0);
  good.states = {rollout::VisitStat{0, 2, good.pairs[0].sum}};
  good.episodes = 2;
  good.steps = 4;
  good.min_value = 100.0;
  good.max_value = 100.0;
  good.return_sum.Add(200.0);  // two episodes of 100
  good.return_square_sum.Add(2 * 100.0 * 100.0 * rollout::BatchStatistics::kSquareScale);
  ShardBatch batch = good;
  ASSERT_TRUE(CheckBatch(batch, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).ok());
  rollout::BatchStatistics huge = good;
  huge.return_sum.Add(1e8);
  batch = huge;
  EXPECT_THAT(CheckBatch(batch, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).message(), HasSubstr("mean return"));
  rollout::BatchStatistics no_squares = good;  // what a worker that sends no squares looks like
  no_squares.return_square_sum = rollout::FixedSum();
  batch = no_squares;
  EXPECT_THAT(CheckBatch(batch, 0, 2, mdp, rollout::FitnessMode::kReturnToGo).message(), HasSubstr("squared mean"));
}

}  // namespace
}  // namespace erpo::server
