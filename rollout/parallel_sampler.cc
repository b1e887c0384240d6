#include "rollout/parallel_sampler.h"

#include <algorithm>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace erpo::rollout {

int64_t ShardCount(int64_t batch_size, int64_t shard_size) {
  if (batch_size < 1 || shard_size < 1) return 0;
  return (batch_size + shard_size - 1) / shard_size;
}

std::vector<Shard> CutShards(int64_t batch_size, int64_t shard_size) {
  std::vector<Shard> shards;
  const int64_t count = ShardCount(batch_size, shard_size);
  if (count == 0) return shards;
  const int64_t size = batch_size / count, larger = batch_size % count;
  int64_t first = 0;
  for (int64_t i = 0; i < count; ++i) {
    const int64_t n = size + (i < larger ? 1 : 0);
    shards.push_back(Shard{first, n});
    first += n;
  }
  return shards;
}

absl::StatusOr<std::unique_ptr<ParallelSampler>> ParallelSampler::Create(
    std::shared_ptr<const CompiledMdp> mdp, const RolloutOptions& options, int num_threads) {
  if (num_threads < 1 || num_threads > 256) {
    return absl::InvalidArgumentError(absl::StrCat("threads must be in [1, 256]; got ", num_threads));
  }
  std::unique_ptr<ParallelSampler> sampler(new ParallelSampler());
  for (int i = 0; i < num_threads; ++i) {
    auto engine = RolloutEngine::Create(mdp, options);
    if (!engine.ok()) return engine.status();
    sampler->engines_.push_back(*std::move(engine));
  }
  for (int i = 1; i < num_threads; ++i) {
    sampler->threads_.emplace_back([s = sampler.get(), i] { s->ThreadLoop(i); });
  }
  return sampler;
}

ParallelSampler::~ParallelSampler() {
  {
    base::MutexLock lock(mu_);
    stopping_ = true;
    work_ready_.NotifyAll();
  }
  for (std::thread& t : threads_) t.join();
}

void ParallelSampler::ThreadLoop(int thread_index) {
  uint64_t seen = 0;
  base::MutexLock lock(mu_);
  while (true) {
    work_ready_.Wait(lock, [&] {
      mu_.AssertHeld();
      return stopping_ || generation_ != seen;
    });
    if (stopping_) return;
    seen = generation_;
    if (threads_in_use_ > 0 && thread_index >= threads_in_use_) continue;
    ++running_;
    while (next_shard_ < num_shards_) {
      const int shard = next_shard_++;
      const auto* task = task_;
      lock.Unlock();
      absl::Status st = (*task)(*engines_[thread_index], shard);
      lock.Lock();
      if (!st.ok() && first_error_.ok()) first_error_ = st;
    }
    if (--running_ == 0) work_done_.NotifyAll();
  }
}

void ParallelSampler::set_threads_in_use(int threads) {
  base::MutexLock lock(mu_);
  threads_in_use_ = std::clamp(threads, 1, num_threads());
}

absl::Status ParallelSampler::RunShards(int num_shards,
                                        const std::function<absl::Status(RolloutEngine&, int)>& task) {
  base::MutexLock lock(mu_);
  task_ = &task;
  num_shards_ = num_shards;
  next_shard_ = 0;
  first_error_ = absl::OkStatus();
  ++generation_;
  ++running_;  // the calling thread works too, as thread 0
  work_ready_.NotifyAll();
  while (next_shard_ < num_shards_) {
    const int shard = next_shard_++;
    lock.Unlock();
    absl::Status st = task(*engines_[0], shard);
    lock.Lock();
    if (!st.ok() && first_error_.ok()) first_error_ = st;
  }
  --running_;
  work_done_.Wait(lock, [&] {
    mu_.AssertHeld();
    return running_ == 0;
  });
  task_ = nullptr;
  return first_error_;
}

absl::StatusOr<BatchStatistics> ParallelSampler::SampleStatistics(
    const PolicyMixture& policy, uint64_t seed, int64_t iteration, int64_t batch_size,
    int64_t shard_size) {
  if (batch_size < 1 || shard_size < 1) {
    return absl::InvalidArgumentError("batch and shard sizes must be positive");
  }
  const std::vector<Shard> shards = CutShards(batch_size, shard_size);
  std::vector<BatchStatistics> results(shards.size());
  const std::function<absl::Status(RolloutEngine&, int)> task = [&](RolloutEngine& engine, int i) {
    auto stats = engine.SampleStatistics(policy, EpisodeRange{seed, iteration, shards[i].first,
                                                              shards[i].count});
    if (!stats.ok()) return stats.status();
    results[i] = *std::move(stats);
    return absl::OkStatus();
  };
  if (absl::Status st = RunShards(static_cast<int>(shards.size()), task); !st.ok()) return st;
  BatchStatistics total;
  for (const BatchStatistics& r : results) total.Merge(r);
  return total;
}

absl::StatusOr<std::vector<EpisodeBatch>> ParallelSampler::SampleEpisodes(
    const PolicyMixture& policy, uint64_t seed, int64_t iteration, int64_t batch_size,
    int64_t shard_size) {
  if (batch_size < 1 || shard_size < 1) {
    return absl::InvalidArgumentError("batch and shard sizes must be positive");
  }
  const std::vector<Shard> shards = CutShards(batch_size, shard_size);
  std::vector<EpisodeBatch> results(shards.size());
  const std::function<absl::Status(RolloutEngine&, int)> task = [&](RolloutEngine& engine, int i) {
    return engine.SampleEpisodes(policy, EpisodeRange{seed, iteration, shards[i].first, shards[i].count},
                                 &results[i]);
  };
  if (absl::Status st = RunShards(static_cast<int>(shards.size()), task); !st.ok()) return st;
  return results;
}

}  // namespace erpo::rollout
