#include "rollout/rollout_engine.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rollout/batch.h"
#include "tests/envs/test_helpers.h"
#include "tests/rollout/test_mdps.h"

namespace erpo::rollout {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using testing_mdps::ExpectSameEpisodes;
using testing_mdps::OneStepMdp;
using testing_mdps::SmallMdp;
using testing_mdps::TableOf;

// Builds compiled tables and an engine, failing the test on error.
std::unique_ptr<RolloutEngine> MakeEngine(std::shared_ptr<const envs::TabularMdp> mdp,
                                          RolloutOptions options = {}) {
  auto compiled = CompiledMdp::Create(std::move(mdp));
  EXPECT_TRUE(compiled.ok()) << compiled.status();
  if (!compiled.ok()) return nullptr;
  auto engine = RolloutEngine::Create(*std::move(compiled), options);
  EXPECT_TRUE(engine.ok()) << engine.status();
  return engine.ok() ? *std::move(engine) : nullptr;
}

// The two policies most tests sample: pi_old greedy-ish, pi_new uneven, both with every action
// possible, so that the mixture weight matters.
struct TwoPolicies {
  envs::PolicyTable old_table = TableOf({{0.8, 0.1, 0.1},
                                         {0.1, 0.1, 0.8},
                                         {0.2, 0.2, 0.6},
                                         {1.0 / 3, 1.0 / 3, 1.0 / 3},
                                         {1.0 / 3, 1.0 / 3, 1.0 / 3}});
  envs::PolicyTable new_table = TableOf({{0.3, 0.5, 0.2},
                                         {0.6, 0.3, 0.1},
                                         {0.4, 0.1, 0.5},
                                         {1.0 / 3, 1.0 / 3, 1.0 / 3},
                                         {1.0 / 3, 1.0 / 3, 1.0 / 3}});
  PolicyCdf old_cdf{old_table};
  PolicyCdf new_cdf{new_table};
  PolicyMixture Mixture(double w) const { return PolicyMixture{&old_cdf, &new_cdf, w}; }
};

// Episodes of a range, appended into one flat batch for comparison.
void Append(const EpisodeBatch& part, EpisodeBatch* all) {
  const int64_t base = all->num_steps();
  all->states.insert(all->states.end(), part.states.begin(), part.states.end());
  all->actions.insert(all->actions.end(), part.actions.begin(), part.actions.end());
  all->reward_ids.insert(all->reward_ids.end(), part.reward_ids.begin(), part.reward_ids.end());
  for (size_t e = 1; e < part.episode_offsets.size(); ++e) {
    all->episode_offsets.push_back(base + part.episode_offsets[e]);
  }
  all->returns.insert(all->returns.end(), part.returns.begin(), part.returns.end());
}

TEST(CompiledMdpTest, RejectsMissingOrEmptyMdp) {
  EXPECT_EQ(CompiledMdp::Create(nullptr).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CompiledMdp::Create(std::make_shared<const envs::TabularMdp>()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(RolloutEngineTest, CreateRejectsMissingTablesAndBadGamma) {
  EXPECT_EQ(RolloutEngine::Create(nullptr, {}).status().code(), absl::StatusCode::kInvalidArgument);
  auto compiled = CompiledMdp::Create(SmallMdp());
  ASSERT_TRUE(compiled.ok()) << compiled.status();
  for (const double gamma : {0.0, -0.5, 1.5, std::nan("")}) {
    RolloutOptions options;
    options.gamma = gamma;
    auto engine = RolloutEngine::Create(*compiled, options);
    EXPECT_EQ(engine.status().code(), absl::StatusCode::kInvalidArgument) << gamma;
    EXPECT_THAT(engine.status().message(), HasSubstr("gamma")) << gamma;
  }
}

TEST(RolloutEngineTest, RejectsMismatchedPoliciesAndBadWeights) {
  auto engine = MakeEngine(SmallMdp());
  ASSERT_NE(engine, nullptr);
  const TwoPolicies policies;
  const PolicyCdf wrong_shape{envs::PolicyTable::Uniform(5, 4)};
  EpisodeBatch out;
  const EpisodeRange range{1, 0, 0, 3};
  EXPECT_EQ(engine->SampleEpisodes(PolicyMixture{&policies.old_cdf, &wrong_shape, 0.5}, range, &out)
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(engine->SampleStatistics(PolicyMixture{&wrong_shape, &policies.new_cdf, 0.5}, range)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      engine->SampleEpisodes(PolicyMixture{nullptr, &policies.new_cdf, 0.5}, range, &out).code(),
      absl::StatusCode::kInvalidArgument);
  for (const double w : {-0.1, 1.1, std::nan("")}) {
    EXPECT_EQ(engine->SampleEpisodes(policies.Mixture(w), range, &out).code(),
              absl::StatusCode::kInvalidArgument)
        << w;
  }
  EXPECT_TRUE(engine->SampleEpisodes(policies.Mixture(0.0), range, &out).ok());
  EXPECT_TRUE(engine->SampleEpisodes(policies.Mixture(1.0), range, &out).ok());
}

// Every sampled step is a transition the MDP allows, with the reward of that transition at
// that step number; episodes end with a terminal transition or at the step cap; returns are
// the discounted sums of the rewards.
TEST(RolloutEngineTest, EpisodesAreTrajectoriesOfTheMdp) {
  const auto mdp = SmallMdp();
  const double gamma = 0.9;
  auto engine = MakeEngine(mdp, RolloutOptions{FitnessMode::kEpisodeReturn, gamma});
  ASSERT_NE(engine, nullptr);
  const TwoPolicies policies;
  EpisodeBatch batch;
  ASSERT_TRUE(
      engine->SampleEpisodes(policies.Mixture(0.3), EpisodeRange{7, 2, 100, 400}, &batch).ok());
  EXPECT_EQ(batch.first_episode, 100);
  ASSERT_EQ(batch.num_episodes(), 400);
  ASSERT_EQ(batch.episode_offsets.size(), 401u);
  EXPECT_EQ(batch.episode_offsets.back(), batch.num_steps());
  int truncated = 0;
  for (int64_t e = 0; e < batch.num_episodes(); ++e) {
    const int64_t begin = batch.episode_offsets[e];
    const int64_t end = batch.episode_offsets[e + 1];
    ASSERT_GT(end, begin);
    ASSERT_LE(end - begin, mdp->max_steps());
    const int first_state = batch.states[begin];
    EXPECT_TRUE(first_state == 0 || first_state == 1 || first_state == 2) << first_state;
    double expected_return = 0.0;
    double discount = 1.0;
    for (int64_t j = begin; j < end; ++j) {
      const int s = batch.states[j];
      const int a = batch.actions[j];
      ASSERT_TRUE(mdp->is_live(s)) << "episode " << e << " stands in dead state " << s;
      ASSERT_GE(a, 0);
      ASSERT_LT(a, mdp->num_actions());
      const int step = static_cast<int>(j - begin) + 1;
      const bool last = j + 1 == end;
      // Some outcome of (s, a) explains the reward and what follows.
      ASSERT_LT(batch.reward_ids[j], mdp->reward_terms().size());
      const double reward = mdp->reward_terms()[batch.reward_ids[j]].At(step);
      bool explained = false;
      for (const envs::Outcome& o : mdp->outcomes(s, a)) {
        if (o.reward_id != batch.reward_ids[j]) continue;
        if (last ? (o.terminal || step == mdp->max_steps())
                 : (!o.terminal && o.next_state == batch.states[j + 1])) {
          explained = true;
        }
      }
      EXPECT_TRUE(explained) << "episode " << e << " step " << step << ": (" << s << ", " << a
                             << ") reward " << reward;
      expected_return += discount * reward;
      discount *= gamma;
    }
    EXPECT_DOUBLE_EQ(batch.returns[e], expected_return) << "episode " << e;
    truncated += end - begin == mdp->max_steps();
  }
  // Not every episode ends in a goal or hole within 12 steps: both endings are exercised.
  EXPECT_GT(truncated, 0);
  EXPECT_LT(truncated, 400);
}

// Episode k of an iteration draws from its own stream, so the flat arrays of [0, 30) in one
// call equal the concatenation of shards [0,8), [8,16), [16,24), [24,30) drawn in any order,
// by any engine.
TEST(RolloutEngineTest, EpisodeKIsTheSameWhicheverShardDrawsIt) {
  const auto mdp = SmallMdp();
  auto whole_engine = MakeEngine(mdp);
  auto shard_engine = MakeEngine(mdp);
  ASSERT_NE(whole_engine, nullptr);
  ASSERT_NE(shard_engine, nullptr);
  const TwoPolicies policies;
  const PolicyMixture mixture = policies.Mixture(0.4);
  EpisodeBatch whole;
  ASSERT_TRUE(whole_engine->SampleEpisodes(mixture, EpisodeRange{42, 5, 0, 30}, &whole).ok());

  std::vector<EpisodeBatch> shards(4);
  const int64_t firsts[] = {0, 8, 16, 24};
  // Reverse order, and a throw-away range in between, so no state carries over.
  for (int i = 3; i >= 0; --i) {
    const int64_t count = i == 3 ? 6 : 8;
    ASSERT_TRUE(
        shard_engine->SampleEpisodes(mixture, EpisodeRange{42, 5, firsts[i], count}, &shards[i])
            .ok());
    EXPECT_EQ(shards[i].first_episode, firsts[i]);
    EpisodeBatch unrelated;
    ASSERT_TRUE(shard_engine->SampleEpisodes(mixture, EpisodeRange{43, 9, 3, 5}, &unrelated).ok());
  }
  EpisodeBatch joined;
  joined.Clear(0);
  for (const auto& shard : shards) Append(shard, &joined);
  ExpectSameEpisodes(whole, joined);

  // One episode at a time, too.
  EpisodeBatch single;
  ASSERT_TRUE(shard_engine->SampleEpisodes(mixture, EpisodeRange{42, 5, 17, 1}, &single).ok());
  const auto begin = static_cast<size_t>(whole.episode_offsets[17]);
  const auto end = static_cast<size_t>(whole.episode_offsets[18]);
  EXPECT_EQ(single.states,
            std::vector<int32_t>(whole.states.begin() + begin, whole.states.begin() + end));
  EXPECT_EQ(single.reward_ids,
            std::vector<uint16_t>(whole.reward_ids.begin() + begin, whole.reward_ids.begin() + end));
  EXPECT_THAT(single.returns, ElementsAre(whole.returns[17]));
}

TEST(RolloutEngineTest, SeedAndIterationSelectDifferentEpisodes) {
  auto engine = MakeEngine(SmallMdp());
  ASSERT_NE(engine, nullptr);
  const TwoPolicies policies;
  EpisodeBatch base, other_seed, other_iteration, again;
  ASSERT_TRUE(engine->SampleEpisodes(policies.Mixture(0.5), EpisodeRange{1, 0, 0, 30}, &base).ok());
  ASSERT_TRUE(
      engine->SampleEpisodes(policies.Mixture(0.5), EpisodeRange{2, 0, 0, 30}, &other_seed).ok());
  ASSERT_TRUE(
      engine->SampleEpisodes(policies.Mixture(0.5), EpisodeRange{1, 1, 0, 30}, &other_iteration)
          .ok());
  ASSERT_TRUE(
      engine->SampleEpisodes(policies.Mixture(0.5), EpisodeRange{1, 0, 0, 30}, &again).ok());
  EXPECT_NE(base.actions, other_seed.actions);
  EXPECT_NE(base.actions, other_iteration.actions);
  ExpectSameEpisodes(base, again);
}

// Streamed statistics equal those accumulated from the same episodes sampled whole, for both
// fitness modes and with discounting; statistics of shards merge to those of the whole range.
TEST(RolloutEngineTest, StatisticsEqualThoseOfWholeEpisodes) {
  const auto mdp = SmallMdp();
  const TwoPolicies policies;
  for (const auto mode : {FitnessMode::kEpisodeReturn, FitnessMode::kReturnToGo}) {
    for (const double gamma : {1.0, 0.9}) {
      SCOPED_TRACE(testing::Message()
                   << "to-go=" << (mode == FitnessMode::kReturnToGo) << " gamma=" << gamma);
      auto engine = MakeEngine(mdp, RolloutOptions{mode, gamma});
      ASSERT_NE(engine, nullptr);
      const EpisodeRange range{9, 3, 0, 50};
      auto streamed = engine->SampleStatistics(policies.Mixture(0.25), range);
      ASSERT_TRUE(streamed.ok()) << streamed.status();

      EpisodeBatch episodes;
      ASSERT_TRUE(engine->SampleEpisodes(policies.Mixture(0.25), range, &episodes).ok());
      FirstVisitAccumulator accumulator(mdp->num_states(), mdp->num_actions(), mode, gamma);
      accumulator.AddBatch(episodes, mdp->reward_terms());
      const BatchStatistics from_episodes = accumulator.Take();
      EXPECT_TRUE(*streamed == from_episodes);
      EXPECT_EQ(streamed->episodes, 50);
      EXPECT_EQ(streamed->steps, episodes.num_steps());
      EXPECT_FALSE(streamed->pairs.empty());

      BatchStatistics merged;
      for (const int64_t first : {40, 0, 17}) {  // [40,50), [0,17), [17,40) in that order
        const int64_t count = first == 40 ? 10 : first == 0 ? 17 : 23;
        auto part =
            engine->SampleStatistics(policies.Mixture(0.25), EpisodeRange{9, 3, first, count});
        ASSERT_TRUE(part.ok()) << part.status();
        merged.Merge(*part);
      }
      EXPECT_TRUE(merged == *streamed);
    }
  }
}

// Three live states, two actions, every pair with `branching` outcomes (next states cycling
// through the live states and a terminal goal), step cap 9: the compiled stride is 1, padded
// to 4, or read at run time (branching above 4).
std::shared_ptr<const envs::TabularMdp> BranchingMdp(int branching) {
  envs::MdpBuilder b(4, 2, 9);
  for (int s = 0; s < 3; ++s) {
    for (int a = 0; a < 2; ++a) {
      for (int o = 0; o < branching; ++o) {
        const int next = (s + a + o + 1) % 4;  // 3 is the goal
        b.AddOutcome(s, a, 1.0 / branching, next,
                     next == 3 ? testing_mdps::kGoal : envs::RewardTerm{-1.0 - o, 0.0}, next == 3);
      }
    }
  }
  b.AddDeadState(3);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return std::make_shared<const envs::TabularMdp>(mdp.ok() ? *std::move(mdp) : envs::TabularMdp{});
}

// Statistics interleave two episodes at a time; whatever the shard size (none, one, two, odd),
// the mixture kind (w = 0, 1, or between) and the compiled stride, they equal those of the
// same episodes sampled whole and accumulated one by one.
TEST(RolloutEngineTest, StatisticsEqualWholeEpisodesForEveryShardSizeMixtureAndStride) {
  for (const int branching : {1, 3, 6}) {
    const auto mdp = BranchingMdp(branching);
    const envs::PolicyTable old_table = TableOf({{0.7, 0.3}, {0.2, 0.8}, {0.5, 0.5}, {0.5, 0.5}});
    const envs::PolicyTable new_table = TableOf({{0.1, 0.9}, {0.6, 0.4}, {0.3, 0.7}, {0.5, 0.5}});
    const PolicyCdf old_cdf(old_table);
    const PolicyCdf new_cdf(new_table);
    auto engine = MakeEngine(mdp, RolloutOptions{FitnessMode::kReturnToGo, 0.9});
    ASSERT_NE(engine, nullptr);
    for (const double w : {0.0, 0.4, 1.0}) {
      for (int64_t count = 0; count <= 7; ++count) {
        SCOPED_TRACE(testing::Message()
                     << "branching=" << branching << " w=" << w << " count=" << count);
        const EpisodeRange range{5, 2, 3, count};
        const PolicyMixture mixture{&old_cdf, &new_cdf, w};
        auto streamed = engine->SampleStatistics(mixture, range);
        ASSERT_TRUE(streamed.ok()) << streamed.status();
        EpisodeBatch episodes;
        ASSERT_TRUE(engine->SampleEpisodes(mixture, range, &episodes).ok());
        FirstVisitAccumulator accumulator(mdp->num_states(), mdp->num_actions(),
                                                FitnessMode::kReturnToGo, 0.9);
        accumulator.AddBatch(episodes, mdp->reward_terms());
        EXPECT_TRUE(*streamed == accumulator.Take());
        EXPECT_EQ(streamed->episodes, count);
        EXPECT_EQ(streamed->steps, episodes.num_steps());
        for (int64_t j = 0; j + 1 < episodes.num_steps(); ++j) {  // the steps follow the MDP
          if (std::find(episodes.episode_offsets.begin(), episodes.episode_offsets.end(), j + 1) !=
              episodes.episode_offsets.end()) {
            continue;
          }
          bool reachable = false;
          for (const envs::Outcome& o : mdp->outcomes(episodes.states[j], episodes.actions[j])) {
            reachable |= o.next_state == episodes.states[j + 1];
          }
          EXPECT_TRUE(reachable) << "step " << j;
        }
      }
    }
  }
}

// The engine samples w * pi_old + (1 - w) * pi_new: action frequencies over many one-step
// episodes match the mixture within 5 standard errors.
TEST(RolloutEngineTest, SamplesTheMixtureOfPolicies) {
  const auto mdp = OneStepMdp(3);
  auto engine = MakeEngine(mdp);
  ASSERT_NE(engine, nullptr);
  const PolicyCdf old_cdf{TableOf({{1.0, 0.0, 0.0}, {1.0, 0.0, 0.0}})};
  const PolicyCdf new_cdf{TableOf({{0.2, 0.3, 0.5}, {1.0, 0.0, 0.0}})};
  constexpr int kEpisodes = 40000;
  struct Case {
    double w;
    std::vector<double> expected;
  };
  for (const Case& c :
       {Case{0.25, {0.4, 0.225, 0.375}}, Case{0.0, {0.2, 0.3, 0.5}}, Case{1.0, {1.0, 0.0, 0.0}}}) {
    SCOPED_TRACE(testing::Message() << "w=" << c.w);
    EpisodeBatch batch;
    ASSERT_TRUE(engine
                    ->SampleEpisodes(PolicyMixture{&old_cdf, &new_cdf, c.w},
                                     EpisodeRange{3, 0, 0, kEpisodes}, &batch)
                    .ok());
    ASSERT_EQ(batch.num_steps(), kEpisodes);  // every action ends the episode
    std::vector<int> counts(3, 0);
    for (const int32_t a : batch.actions) ++counts[a];
    for (int a = 0; a < 3; ++a) {
      const double p = c.expected[a];
      const double tolerance = 5.0 * std::sqrt(p * (1 - p) / kEpisodes);
      EXPECT_NEAR(counts[a] / static_cast<double>(kEpisodes), p, tolerance) << "action " << a;
      if (p == 0.0) {
        EXPECT_EQ(counts[a], 0) << "action " << a;
      }
    }
  }
}

// Outcomes are drawn with their probabilities: action 0 pays 1, 2 or 3 with 0.1, 0.2, 0.7.
TEST(RolloutEngineTest, SamplesOutcomesWithTheirProbabilities) {
  auto engine = MakeEngine(OneStepMdp(2));
  ASSERT_NE(engine, nullptr);
  const PolicyCdf only_zero{TableOf({{1.0, 0.0}, {1.0, 0.0}})};
  constexpr int kEpisodes = 40000;
  EpisodeBatch batch;
  ASSERT_TRUE(engine
                  ->SampleEpisodes(PolicyMixture{&only_zero, &only_zero, 0.5},
                                   EpisodeRange{11, 4, 0, kEpisodes}, &batch)
                  .ok());
  std::vector<int> counts(4, 0);
  for (const uint16_t id : batch.reward_ids) ++counts[static_cast<int>(engine->compiled().mdp().reward_terms()[id].At(1))];
  EXPECT_EQ(counts[0], 0);
  const double expected[] = {0.0, 0.1, 0.2, 0.7};
  for (int r = 1; r <= 3; ++r) {
    const double p = expected[r];
    EXPECT_NEAR(counts[r] / static_cast<double>(kEpisodes), p,
                5.0 * std::sqrt(p * (1 - p) / kEpisodes))
        << "reward " << r;
  }
}

// Independent check of dynamics, starts, step cap and time-dependent rewards together: the
// mean sampled return converges to the oracle's exact expected return of the mixture.
TEST(RolloutEngineTest, MeanReturnMatchesTheOracle) {
  const auto mdp = SmallMdp();
  auto engine = MakeEngine(mdp);
  ASSERT_NE(engine, nullptr);
  const TwoPolicies policies;
  const double w = 0.35;
  envs::PolicyTable mixture(mdp->num_states(), mdp->num_actions());
  for (int s = 0; s < mdp->num_states(); ++s) {
    for (int a = 0; a < mdp->num_actions(); ++a) {
      mixture(s, a) = w * policies.old_table(s, a) + (1 - w) * policies.new_table(s, a);
    }
  }
  auto exact = envs::ExpectedReturn(*mdp, mixture);
  ASSERT_TRUE(exact.ok()) << exact.status();
  constexpr int kEpisodes = 50000;
  EpisodeBatch batch;
  ASSERT_TRUE(
      engine->SampleEpisodes(policies.Mixture(w), EpisodeRange{5, 0, 0, kEpisodes}, &batch).ok());
  double sum = 0.0;
  double squares = 0.0;
  for (const double g : batch.returns) {
    sum += g;
    squares += g * g;
  }
  const double mean = sum / kEpisodes;
  const double stderr_of_mean = std::sqrt((squares / kEpisodes - mean * mean) / kEpisodes);
  EXPECT_NEAR(mean, *exact, 5.0 * stderr_of_mean);
  EXPECT_GT(stderr_of_mean, 0.0);
}

// Take lists keys in increasing order whichever way it finds them: by sorting the keys a
// shard touched (few of the MDP's) or by scanning the dense index (many).
TEST(FirstVisitAccumulatorTest, StatisticsAreInKeyOrderWhetherTheShardTouchedFewOrManyKeys) {
  for (const int num_states : {5000, 40}) {  // 3 of 20000 pairs touched; 3 of 160
    SCOPED_TRACE(testing::Message() << "states=" << num_states);
    const int far = num_states == 5000 ? 4000 : 30;
    FirstVisitAccumulator accumulator(num_states, 4, FitnessMode::kEpisodeReturn, 1.0);
    const std::vector<int32_t> states = {far, 7, far, 12};
    const std::vector<int32_t> actions = {3, 1, 3, 0};
    const std::vector<double> rewards = {1.0, 2.0, 3.0, 4.0};
    accumulator.AddEpisode(states, actions, rewards, 10.0);
    accumulator.AddEpisode(std::vector<int32_t>{12}, std::vector<int32_t>{0}, std::vector<double>{5.0}, 5.0);
    const BatchStatistics stats = accumulator.Take();
    std::vector<int32_t> pair_keys;
    std::vector<int32_t> pair_counts;
    std::vector<double> pair_sums;
    for (const VisitStat& v : stats.pairs) {
      pair_keys.push_back(v.key);
      pair_counts.push_back(v.count);
      pair_sums.push_back(v.sum.value());
    }
    EXPECT_THAT(pair_keys, ElementsAre(7 * 4 + 1, 12 * 4 + 0, far * 4 + 3));
    EXPECT_THAT(pair_counts, ElementsAre(1, 2, 1));
    EXPECT_THAT(pair_sums, ElementsAre(10.0, 15.0, 10.0));
    std::vector<int32_t> state_keys;
    for (const VisitStat& v : stats.states) state_keys.push_back(v.key);
    EXPECT_THAT(state_keys, ElementsAre(7, 12, far));
    EXPECT_EQ(stats.episodes, 2);
    EXPECT_EQ(stats.steps, 5);
    // Take forgot every key: the next shard starts empty.
    accumulator.AddEpisode(std::vector<int32_t>{7}, std::vector<int32_t>{1}, std::vector<double>{1.0}, 1.0);
    const BatchStatistics next = accumulator.Take();
    ASSERT_EQ(next.pairs.size(), 1u);
    EXPECT_EQ(next.pairs[0].key, 7 * 4 + 1);
    EXPECT_EQ(next.pairs[0].count, 1);
  }
}

TEST(PolicyCdfTest, RowsAreCumulativeAndEndAtExactlyOne) {
  const PolicyCdf cdf{TableOf({{0.1, 0.2, 0.7}, {0.0, 0.0, 1.0}, {2.0, 1.0, 1.0}})};
  EXPECT_EQ(cdf.num_states(), 3);
  EXPECT_EQ(cdf.num_actions(), 3);
  EXPECT_DOUBLE_EQ(cdf.row(0)[0], 0.1);
  EXPECT_DOUBLE_EQ(cdf.row(0)[1], 0.3);
  EXPECT_EQ(cdf.row(0)[2], 1.0);
  EXPECT_EQ(cdf.row(1)[0], 0.0);
  EXPECT_EQ(cdf.row(1)[1], 0.0);
  EXPECT_EQ(cdf.row(1)[2], 1.0);
  // A row that does not sum to 1 is normalised.
  EXPECT_DOUBLE_EQ(cdf.row(2)[0], 0.5);
  EXPECT_DOUBLE_EQ(cdf.row(2)[1], 0.75);
  EXPECT_EQ(cdf.row(2)[2], 1.0);
}

TEST(PolicyCdfTest, UpdateRowsRefreshesOnlyTheListedRows) {
  envs::PolicyTable table = TableOf({{0.5, 0.5}, {0.5, 0.5}, {0.5, 0.5}});
  PolicyCdf cdf{table};
  table(0, 0) = 0.9;
  table(0, 1) = 0.1;
  table(2, 0) = 0.2;
  table(2, 1) = 0.8;
  const int32_t changed[] = {2};
  cdf.UpdateRows(table, changed);
  EXPECT_EQ(cdf.row(0)[0], 0.5);  // stale on purpose: row 0 was not listed
  EXPECT_EQ(cdf.row(1)[0], 0.5);
  EXPECT_DOUBLE_EQ(cdf.row(2)[0], 0.2);
  EXPECT_EQ(cdf.row(2)[1], 1.0);
  cdf.Assign(table);
  EXPECT_DOUBLE_EQ(cdf.row(0)[0], 0.9);
}

}  // namespace
}  // namespace erpo::rollout
