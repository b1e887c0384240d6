#ifndef ERPO_ROLLOUT_PARALLEL_SAMPLER_H_
#define ERPO_ROLLOUT_PARALLEL_SAMPLER_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "base/mutex.h"
#include "rollout/batch.h"
#include "rollout/rollout_engine.h"

namespace erpo::rollout {

// A shard of an iteration's batch: episodes [first, first + count).
struct Shard {
  int64_t first = 0;
  int64_t count = 0;
};

// The shards of a batch of `batch_size` episodes: as few as hold at most `shard_size` each,
// their sizes as even as the count allows (the larger first), so that no worker's share of an
// iteration is a shard short of the others' (50 in shards of 7 was seven 7s and a 1). Boundaries
// depend only on these two numbers (the job spec), never on how many workers there are.
std::vector<Shard> CutShards(int64_t batch_size, int64_t shard_size);
// How many shards CutShards cuts (0 for a batch or shard size below 1).
int64_t ShardCount(int64_t batch_size, int64_t shard_size);

// Samples whole batches on a fixed set of threads, one RolloutEngine each. Shards are handed
// to whichever thread is free; their results are combined in shard order, and the statistics
// themselves are order-independent (FixedSum), so the result does not depend on the
// number of threads. Thread-compatible: one call at a time.
class ParallelSampler {
 public:
  static absl::StatusOr<std::unique_ptr<ParallelSampler>> Create(
      std::shared_ptr<const CompiledMdp> mdp, const RolloutOptions& options, int num_threads);
  ~ParallelSampler();

  absl::StatusOr<BatchStatistics> SampleStatistics(const PolicyMixture& policy,
                                                         uint64_t seed, int64_t iteration,
                                                         int64_t batch_size, int64_t shard_size);
  absl::StatusOr<std::vector<EpisodeBatch>> SampleEpisodes(const PolicyMixture& policy,
                                                                 uint64_t seed, int64_t iteration,
                                                                 int64_t batch_size,
                                                                 int64_t shard_size);
  int num_threads() const { return static_cast<int>(engines_.size()); }
  // How many of the threads the next batches use, clamped to [1, num_threads()] (all by
  // default): a caller that shares its cores lends fewer. Results do not depend on it.
  void set_threads_in_use(int threads);

 private:
  ParallelSampler() = default;
  // Runs task(engine, shard_index) for every shard index in [0, num_shards) across threads.
  absl::Status RunShards(int num_shards, const std::function<absl::Status(RolloutEngine&, int)>& task);
  void ThreadLoop(int thread_index);

  std::vector<std::unique_ptr<RolloutEngine>> engines_;  // engine i belongs to thread i
  std::vector<std::thread> threads_;                     // threads 1..n-1; the caller is 0

  // base::Mutex (base/mutex.h): checked by clang's analysis, and seen by ThreadSanitizer.
  base::Mutex mu_;
  base::CondVar work_ready_;
  base::CondVar work_done_;
  uint64_t generation_ ABSL_GUARDED_BY(mu_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  int running_ ABSL_GUARDED_BY(mu_) = 0;
  int threads_in_use_ ABSL_GUARDED_BY(mu_) = 0;  // 0: all
  int next_shard_ ABSL_GUARDED_BY(mu_) = 0;
  int num_shards_ ABSL_GUARDED_BY(mu_) = 0;
  const std::function<absl::Status(RolloutEngine&, int)>* task_ ABSL_GUARDED_BY(mu_) = nullptr;
  absl::Status first_error_ ABSL_GUARDED_BY(mu_);
};

}  // namespace erpo::rollout

#endif  // ERPO_ROLLOUT_PARALLEL_SAMPLER_H_
