#include "core/replicator.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include "core/erpo_params.h"
#include "envs/policy_table.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rollout/batch.h"

namespace erpo::core {
namespace {

using ::testing::ElementsAre;

constexpr int kStates = 3;

// One step of an episode: (state, action).
struct Step {
  int32_t state;
  int32_t action;
};

// First-visit statistics of hand-written episodes, each given as its steps and its return.
rollout::BatchStatistics StatsOf(int num_actions,
                              const std::vector<std::pair<std::vector<Step>, double>>& episodes) {
  rollout::FirstVisitAccumulator accumulator(kStates, num_actions, rollout::FitnessMode::kEpisodeReturn,
                                          1.0);
  for (const auto& [steps, g] : episodes) {
    std::vector<int32_t> states, actions;
    std::vector<double> rewards;
    for (const Step& step : steps) {
      states.push_back(step.state);
      actions.push_back(step.action);
      rewards.push_back(0.0);
    }
    rewards.back() = g;
    accumulator.AddEpisode(states, actions, rewards, g);
  }
  return accumulator.Take();
}

ErpoParams MinMax(double kappa) {
  ErpoParams p;
  p.transform = FitnessTransformKind::kMinMax;
  p.kappa = kappa;
  return p;
}

std::vector<double> Row(const envs::PolicyTable& pi, int s) {
  const auto row = pi.row(s);
  return std::vector<double>(row.begin(), row.end());
}

TEST(FitnessForTest, MinMaxMapsTheBatchRangeOntoKappaToOnePlusKappa) {
  const rollout::BatchStatistics stats =
      StatsOf(2, {{{{0, 0}}, -4.0}, {{{0, 1}}, 6.0}, {{{1, 0}}, 1.0}});
  const AffineFitness phi = FitnessFor(MinMax(0.25), stats, -100.0);
  EXPECT_FALSE(phi.no_op);
  EXPECT_DOUBLE_EQ(phi(-4.0), 0.25);
  EXPECT_DOUBLE_EQ(phi(6.0), 1.25);
  EXPECT_DOUBLE_EQ(phi(1.0), 0.75);
}

TEST(FitnessForTest, FixedShiftUsesTheReturnLowerBound) {
  ErpoParams p;
  p.transform = FitnessTransformKind::kFixedShift;
  p.kappa = 0.5;
  const rollout::BatchStatistics stats = StatsOf(2, {{{{0, 0}}, -4.0}, {{{0, 1}}, 6.0}});
  const AffineFitness phi = FitnessFor(p, stats, -10.0);
  EXPECT_FALSE(phi.no_op);
  EXPECT_DOUBLE_EQ(phi(-10.0), 0.5);
  EXPECT_DOUBLE_EQ(phi(-4.0), 6.5);
  EXPECT_DOUBLE_EQ(phi(6.0), 16.5);
}

TEST(FitnessForTest, ExponentialIsAppliedPerVisitSoThisIsTheIdentity) {
  ErpoParams p;
  p.transform = FitnessTransformKind::kExponential;
  const AffineFitness phi = FitnessFor(p, StatsOf(2, {{{{0, 0}}, 2.0}}), -10.0);
  EXPECT_FALSE(phi.no_op);
  EXPECT_EQ(phi(0.3), 0.3);
  EXPECT_EQ(phi(7.0), 7.0);
}

TEST(FitnessForTest, MinMaxOfEqualOrNoReturnsIsANoOp) {
  EXPECT_TRUE(FitnessFor(MinMax(1e-3), StatsOf(2, {{{{0, 0}}, 5.0}, {{{0, 1}}, 5.0}}), 0.0).no_op);
  EXPECT_TRUE(FitnessFor(MinMax(1e-3), rollout::BatchStatistics{}, 0.0).no_op);
}

// Two episodes through state 0: action 0 returns 1, action 1 returns 3. Min-max with
// kappa = 0.5 gives f = (0.5, 1.5); from the uniform row, pi'(a) is proportional to f(a)^alpha:
//   alpha 1: (0.25, 0.75);  alpha 2: (0.25, 2.25) / 2.5 = (0.1, 0.9);
//   alpha 3: (0.125, 3.375) / 3.5 = (1/28, 27/28).
TEST(ReplicatorUpdateTest, AlphaIsTheExponentOfTheFitnessRatio) {
  const rollout::BatchStatistics stats = StatsOf(2, {{{{0, 0}}, 1.0}, {{{0, 1}}, 3.0}});
  const AffineFitness phi = FitnessFor(MinMax(0.5), stats, 0.0);
  const std::pair<double, double> cases[] = {{1.0, 0.25}, {2.0, 0.1}, {3.0, 1.0 / 28}};
  for (const auto& [alpha, expected0] : cases) {
    envs::PolicyTable pi = envs::PolicyTable::Uniform(kStates, 2);
    const ReplicatorResult result = ReplicatorUpdate(stats, phi, alpha, 0.0, &pi);
    EXPECT_NEAR(pi(0, 0), expected0, 1e-15) << "alpha " << alpha;
    EXPECT_NEAR(pi(0, 1), 1.0 - expected0, 1e-15) << "alpha " << alpha;
    EXPECT_THAT(result.updated_states, ElementsAre(0));
    EXPECT_EQ(result.pairs_seen, 2);
  }
}

// A non-uniform row: pi(0) = (0.5, 0.25, 0.25), action 2 never taken. Its fitness is the mean
// fitness of the episodes through state 0, fbar_batch = (0.5 + 1.5) / 2 = 1.0, not the
// pi-weighted fbar(0) = 0.5 * 0.5 + 0.25 * 1.5 + 0.25 * 1.0 = 0.875. With alpha 1:
//   pi' = (0.25, 0.375, 0.25) / 0.875 = (2/7, 3/7, 2/7)
// (a neutral fitness equal to fbar would have kept action 2 at 0.25; zero would remove it).
TEST(ReplicatorUpdateTest, UnseenActionGetsTheStatesBatchMeanFitness) {
  const rollout::BatchStatistics stats = StatsOf(3, {{{{0, 0}}, 1.0}, {{{0, 1}}, 3.0}});
  envs::PolicyTable pi(kStates, 3, 1.0 / 3);
  pi(0, 0) = 0.5;
  pi(0, 1) = 0.25;
  pi(0, 2) = 0.25;
  const ReplicatorResult result =
      ReplicatorUpdate(stats, FitnessFor(MinMax(0.5), stats, 0.0), 1.0, 0.0, &pi);
  EXPECT_NEAR(pi(0, 0), 2.0 / 7, 1e-15);
  EXPECT_NEAR(pi(0, 1), 3.0 / 7, 1e-15);
  EXPECT_NEAR(pi(0, 2), 2.0 / 7, 1e-15);
  EXPECT_EQ(result.pairs_seen, 2);
}

// fbar_batch(s) counts each episode once per state: an episode through state 0 twice (with
// both actions, return 3) and one with action 0 (return 1). f(0, 0) = mean(phi(3), phi(1)) =
// 1.0, f(0, 1) = phi(3) = 1.5, neutral f(0, 2) = mean over the two episodes = 1.0. Uniform row,
// alpha 1: pi' = (1, 1.5, 1) / 3.5.
TEST(ReplicatorUpdateTest, EachEpisodeCountsOncePerStateAndPair) {
  const rollout::BatchStatistics stats =
      StatsOf(3, {{{{0, 0}, {0, 1}, {0, 0}}, 3.0}, {{{0, 0}}, 1.0}});
  envs::PolicyTable pi = envs::PolicyTable::Uniform(kStates, 3);
  ReplicatorUpdate(stats, FitnessFor(MinMax(0.5), stats, 0.0), 1.0, 0.0, &pi);
  EXPECT_NEAR(pi(0, 0), 1.0 / 3.5, 1e-15);
  EXPECT_NEAR(pi(0, 1), 1.5 / 3.5, 1e-15);
  EXPECT_NEAR(pi(0, 2), 1.0 / 3.5, 1e-15);
}

TEST(ReplicatorUpdateTest, RowsOfUnseenStatesAreUntouched) {
  const rollout::BatchStatistics stats = StatsOf(2, {{{{1, 0}}, 1.0}, {{{1, 1}}, 3.0}});
  envs::PolicyTable pi(kStates, 2);
  pi(0, 0) = 0.3;
  pi(0, 1) = 0.7;
  pi(1, 0) = 0.5;
  pi(1, 1) = 0.5;
  pi(2, 0) = 0.9;
  pi(2, 1) = 0.1;
  const ReplicatorResult result =
      ReplicatorUpdate(stats, FitnessFor(MinMax(0.5), stats, 0.0), 2.0, 0.0, &pi);
  EXPECT_THAT(result.updated_states, ElementsAre(1));
  EXPECT_EQ(Row(pi, 0), (std::vector<double>{0.3, 0.7}));  // bit for bit
  EXPECT_EQ(Row(pi, 2), (std::vector<double>{0.9, 0.1}));
  EXPECT_NEAR(pi(1, 0), 0.1, 1e-15);
}

// The floor is applied to the normalised update, then the row is normalised again. From the
// alpha-3 case above, (1/28, 27/28) with p_floor 0.1 becomes (0.1, 27/28) / (0.1 + 27/28):
// below the floor again by the renormalisation, but never below p_floor / (1 + A p_floor).
// A floor that does not bind changes nothing.
TEST(ReplicatorUpdateTest, FloorIsAppliedThenTheRowRenormalised) {
  const rollout::BatchStatistics stats = StatsOf(2, {{{{0, 0}}, 1.0}, {{{0, 1}}, 3.0}});
  const AffineFitness phi = FitnessFor(MinMax(0.5), stats, 0.0);
  envs::PolicyTable floored = envs::PolicyTable::Uniform(kStates, 2);
  ReplicatorUpdate(stats, phi, 3.0, 0.1, &floored);
  const double total = 0.1 + 27.0 / 28;
  EXPECT_NEAR(floored(0, 0), 0.1 / total, 1e-15);
  EXPECT_NEAR(floored(0, 1), (27.0 / 28) / total, 1e-15);
  EXPECT_GE(floored(0, 0), 0.1 / (1 + 2 * 0.1));

  envs::PolicyTable loose = envs::PolicyTable::Uniform(kStates, 2);
  ReplicatorUpdate(stats, phi, 3.0, 0.01, &loose);
  EXPECT_NEAR(loose(0, 0), 1.0 / 28, 1e-15);

  // p_floor 0 lets an action die out (alpha 100 pushes it below 1e-40) and the default floor
  // keeps it alive.
  envs::PolicyTable unfloored = envs::PolicyTable::Uniform(kStates, 2);
  ReplicatorUpdate(stats, phi, 100.0, 0.0, &unfloored);
  EXPECT_LT(unfloored(0, 0), 1e-40);
  envs::PolicyTable kept = envs::PolicyTable::Uniform(kStates, 2);
  ReplicatorUpdate(stats, phi, 100.0, 1e-6, &kept);
  EXPECT_NEAR(kept(0, 0), 1e-6, 1e-11);
  EXPECT_NEAR(kept(0, 0) + kept(0, 1), 1.0, 1e-15);
}

TEST(ReplicatorUpdateTest, AllEqualReturnsUnderMinMaxAreANoOp) {
  const rollout::BatchStatistics stats = StatsOf(2, {{{{0, 0}}, 4.0}, {{{0, 1}, {1, 1}}, 4.0}});
  envs::PolicyTable pi(kStates, 2);
  pi(0, 0) = 0.2;
  pi(0, 1) = 0.8;
  pi(1, 0) = 0.6;
  pi(1, 1) = 0.4;
  pi(2, 0) = 1.0;
  const envs::PolicyTable before = pi;
  const ReplicatorResult result =
      ReplicatorUpdate(stats, FitnessFor(MinMax(1e-3), stats, 0.0), 3.0, 1e-6, &pi);
  EXPECT_TRUE(result.updated_states.empty());
  EXPECT_EQ(result.pairs_seen, 0);
  EXPECT_EQ(std::vector<double>(pi.data().begin(), pi.data().end()),
            std::vector<double>(before.data().begin(), before.data().end()));
}

// Min-max fitness only sees returns up to a positive affine map: 7 G + 3 updates exactly like G.
TEST(ReplicatorUpdateTest, MinMaxUpdateIgnoresAffineRescalingOfReturns) {
  const std::vector<std::pair<std::vector<Step>, double>> episodes = {
      {{{0, 0}, {1, 1}}, 2.0}, {{{0, 1}, {2, 0}}, 5.0}, {{{0, 0}, {2, 1}}, -1.0}, {{{1, 0}}, 0.5}};
  auto rescaled = episodes;
  for (auto& [steps, g] : rescaled) g = 7 * g + 3;
  const rollout::BatchStatistics a = StatsOf(2, episodes);
  const rollout::BatchStatistics b = StatsOf(2, rescaled);
  envs::PolicyTable pa = envs::PolicyTable::Uniform(kStates, 2);
  envs::PolicyTable pb = envs::PolicyTable::Uniform(kStates, 2);
  ReplicatorUpdate(a, FitnessFor(MinMax(0.1), a, 0.0), 2.0, 0.0, &pa);
  ReplicatorUpdate(b, FitnessFor(MinMax(0.1), b, 0.0), 2.0, 0.0, &pb);
  for (size_t i = 0; i < pa.data().size(); ++i) EXPECT_NEAR(pa.data()[i], pb.data()[i], 1e-12) << i;
  EXPECT_GT(pa(0, 1), 0.5);  // the best episode's action gained
}

}  // namespace
}  // namespace erpo::core
