#include "rollout/parallel_sampler.h"

#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "envs/policy_table.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rollout/batch.h"
#include "tests/rollout/test_mdps.h"

namespace erpo::rollout {
namespace {

using testing_mdps::SmallMdp;
using testing_mdps::TableOf;

// Shards as (first, count) pairs, which gMock can compare and print.
std::vector<std::pair<int64_t, int64_t>> Pairs(const std::vector<Shard>& shards) {
  std::vector<std::pair<int64_t, int64_t>> out;
  for (const Shard& s : shards) out.emplace_back(s.first, s.count);
  return out;
}
using Cut = std::vector<std::pair<int64_t, int64_t>>;

struct Fixture {
  std::shared_ptr<const envs::TabularMdp> mdp = SmallMdp();
  std::shared_ptr<const CompiledMdp> compiled = *CompiledMdp::Create(mdp);
  PolicyCdf old_cdf{
      TableOf({{0.8, 0.1, 0.1}, {0.1, 0.1, 0.8}, {0.2, 0.2, 0.6}, {1, 0, 0}, {1, 0, 0}})};
  PolicyCdf new_cdf{
      TableOf({{0.3, 0.5, 0.2}, {0.6, 0.3, 0.1}, {0.4, 0.1, 0.5}, {1, 0, 0}, {1, 0, 0}})};
  PolicyMixture mixture{&old_cdf, &new_cdf, 0.3};

  std::unique_ptr<ParallelSampler> Sampler(int threads, RolloutOptions options = {}) const {
    auto sampler = ParallelSampler::Create(compiled, options, threads);
    EXPECT_TRUE(sampler.ok()) << sampler.status();
    return sampler.ok() ? *std::move(sampler) : nullptr;
  }
  // The reference: one engine, the whole batch in one range.
  BatchStatistics Reference(uint64_t seed, int64_t iteration, int64_t batch,
                                  RolloutOptions options = {}) const {
    auto engine = RolloutEngine::Create(compiled, options);
    EXPECT_TRUE(engine.ok());
    auto stats = (*engine)->SampleStatistics(mixture, EpisodeRange{seed, iteration, 0, batch});
    EXPECT_TRUE(stats.ok()) << stats.status();
    return stats.ok() ? *std::move(stats) : BatchStatistics{};
  }
};

TEST(CutShardsTest, CutsTheFewestShardsOfAtMostShardSizeAsEvenlyAsTheyGo) {
  EXPECT_EQ(Pairs(CutShards(30, 8)), (Cut{{0, 8}, {8, 8}, {16, 7}, {23, 7}}));
  EXPECT_EQ(Pairs(CutShards(50, 7)), (Cut{{0, 7}, {7, 7}, {14, 6}, {20, 6}, {26, 6}, {32, 6}, {38, 6}, {44, 6}}));
  EXPECT_EQ(Pairs(CutShards(5, 1)), (Cut{{0, 1}, {1, 1}, {2, 1}, {3, 1}, {4, 1}}));
  EXPECT_EQ(Pairs(CutShards(8, 8)), (Cut{{0, 8}}));
  EXPECT_EQ(Pairs(CutShards(1, 100)), (Cut{{0, 1}}));
  EXPECT_EQ(Pairs(CutShards(3, 1)), (Cut{{0, 1}, {1, 1}, {2, 1}}));
}

// For any sizes, shards are contiguous, in order, cover [0, batch) exactly, hold at most
// shard_size episodes each and differ by at most one, the larger first.
TEST(CutShardsTest, ShardsTileTheBatch) {
  for (int64_t batch = 1; batch <= 40; ++batch) {
    for (int64_t shard = 1; shard <= 45; ++shard) {
      const std::vector<Shard> shards = CutShards(batch, shard);
      ASSERT_EQ(static_cast<int64_t>(shards.size()), (batch + shard - 1) / shard)
          << batch << "/" << shard;
      int64_t next = 0;
      for (size_t i = 0; i < shards.size(); ++i) {
        EXPECT_EQ(shards[i].first, next);
        if (i > 0) {
          EXPECT_LE(shards[i].count, shards[i - 1].count);
          EXPECT_GE(shards[i].count, shards[0].count - 1);
        }
        EXPECT_GE(shards[i].count, 1);
        EXPECT_LE(shards[i].count, shard);
        next += shards[i].count;
      }
      EXPECT_EQ(next, batch);
    }
  }
}

TEST(ParallelSamplerTest, CreateRejectsBadThreadCounts) {
  const Fixture f;
  for (const int threads : {0, -1, 257}) {
    EXPECT_EQ(ParallelSampler::Create(f.compiled, {}, threads).status().code(),
              absl::StatusCode::kInvalidArgument)
        << threads;
  }
  EXPECT_EQ(
      ParallelSampler::Create(f.compiled, RolloutOptions{FitnessMode::kEpisodeReturn, 0.0}, 2)
          .status()
          .code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(ParallelSamplerTest, RejectsNonPositiveSizes) {
  const Fixture f;
  auto sampler = f.Sampler(2);
  ASSERT_NE(sampler, nullptr);
  EXPECT_EQ(sampler->SampleStatistics(f.mixture, 1, 0, 0, 8).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(sampler->SampleStatistics(f.mixture, 1, 0, 8, 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(sampler->SampleEpisodes(f.mixture, 1, 0, -3, 8).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// The statistics of a batch are the same bit for bit for any number of threads and any shard
// size, and equal those of one engine drawing the whole batch.
TEST(ParallelSamplerTest, StatisticsDoNotDependOnThreadsOrShardSize) {
  const Fixture f;
  for (const auto mode : {FitnessMode::kEpisodeReturn, FitnessMode::kReturnToGo}) {
    const RolloutOptions options{mode, mode == FitnessMode::kReturnToGo ? 0.95 : 1.0};
    const BatchStatistics reference = f.Reference(77, 4, 30, options);
    ASSERT_EQ(reference.episodes, 30);
    for (const int threads : {1, 2, 4}) {
      auto sampler = f.Sampler(threads, options);
      ASSERT_NE(sampler, nullptr);
      EXPECT_EQ(sampler->num_threads(), threads);
      for (const int64_t shard : {1, 3, 8, 30, 100}) {
        auto stats = sampler->SampleStatistics(f.mixture, 77, 4, 30, shard);
        ASSERT_TRUE(stats.ok()) << stats.status();
        EXPECT_TRUE(*stats == reference) << "threads " << threads << " shard " << shard;
      }
      // Fewer of its threads in use (the coordinator lends the cores it has free), and all again.
      for (const int in_use : {1, threads, 0, threads + 5}) {
        sampler->set_threads_in_use(in_use);
        auto stats = sampler->SampleStatistics(f.mixture, 77, 4, 30, 3);
        ASSERT_TRUE(stats.ok()) << stats.status();
        EXPECT_TRUE(*stats == reference) << "threads " << threads << " in use " << in_use;
      }
    }
  }
}

// Whole episodes come back one batch per shard, in shard order, each equal to what one engine
// draws for that range.
TEST(ParallelSamplerTest, EpisodesComeBackInShardOrder) {
  const Fixture f;
  auto sampler = f.Sampler(3);
  ASSERT_NE(sampler, nullptr);
  auto batches = sampler->SampleEpisodes(f.mixture, 5, 2, 30, 4);
  ASSERT_TRUE(batches.ok()) << batches.status();
  const std::vector<Shard> shards = CutShards(30, 4);
  ASSERT_EQ(batches->size(), shards.size());
  auto engine = RolloutEngine::Create(f.compiled, {});
  ASSERT_TRUE(engine.ok());
  for (size_t i = 0; i < shards.size(); ++i) {
    EpisodeBatch expected;
    ASSERT_TRUE((*engine)
                    ->SampleEpisodes(
                        f.mixture, EpisodeRange{5, 2, shards[i].first, shards[i].count}, &expected)
                    .ok());
    const EpisodeBatch& got = (*batches)[i];
    EXPECT_EQ(got.first_episode, shards[i].first);
    EXPECT_EQ(got.num_episodes(), shards[i].count);
    EXPECT_EQ(got.states, expected.states) << "shard " << i;
    EXPECT_EQ(got.actions, expected.actions) << "shard " << i;
    EXPECT_EQ(got.reward_ids, expected.reward_ids) << "shard " << i;
    EXPECT_EQ(got.episode_offsets, expected.episode_offsets) << "shard " << i;
    EXPECT_EQ(got.returns, expected.returns) << "shard " << i;
  }
}

// A failing shard fails the call, and the pool is fine afterwards.
TEST(ParallelSamplerTest, ReportsErrorsAndStaysUsable) {
  const Fixture f;
  auto sampler = f.Sampler(3);
  ASSERT_NE(sampler, nullptr);
  const PolicyCdf wrong{envs::PolicyTable::Uniform(2, 3)};
  EXPECT_EQ(sampler->SampleStatistics(PolicyMixture{&wrong, &f.new_cdf, 0.3}, 1, 0, 30, 2)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      sampler->SampleEpisodes(PolicyMixture{&f.old_cdf, &wrong, 0.3}, 1, 0, 30, 2).status().code(),
      absl::StatusCode::kInvalidArgument);
  auto stats = sampler->SampleStatistics(f.mixture, 1, 0, 30, 2);
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_TRUE(*stats == f.Reference(1, 0, 30));
}

// Many calls in a row exercise the pool's hand-over between calls (generations, wake-ups):
// every call returns the batch of its own iteration.
TEST(ParallelSamplerTest, ManyConsecutiveCallsEachReturnTheirOwnBatch) {
  const Fixture f;
  auto sampler = f.Sampler(4);
  ASSERT_NE(sampler, nullptr);
  for (int64_t iteration = 0; iteration < 200; ++iteration) {
    auto stats = sampler->SampleStatistics(f.mixture, 3, iteration, 12, 1 + iteration % 5);
    ASSERT_TRUE(stats.ok()) << stats.status();
    ASSERT_TRUE(*stats == f.Reference(3, iteration, 12)) << "iteration " << iteration;
  }
}

}  // namespace
}  // namespace erpo::rollout
