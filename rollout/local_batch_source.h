#ifndef ERPO_ROLLOUT_LOCAL_BATCH_SOURCE_H_
#define ERPO_ROLLOUT_LOCAL_BATCH_SOURCE_H_

#include <memory>

#include "absl/status/statusor.h"
#include "rollout/batch_source.h"
#include "rollout/parallel_sampler.h"
#include "rollout/rollout_engine.h"

namespace erpo::rollout {

// A BatchSource that samples on threads of this process: the embedded default behind
// `erpo run`. Keeps sampling tables of pi_old and pi_new and refreshes only the rows an update
// changed. Thread-compatible.
class LocalBatchSource final : public BatchSource {
 public:
  static absl::StatusOr<std::unique_ptr<LocalBatchSource>> Create(
      std::shared_ptr<const envs::TabularMdp> mdp, const RolloutOptions& options,
      int num_threads);

  // How many of its threads the next batches use (ParallelSampler::set_threads_in_use).
  void set_threads_in_use(int threads) { sampler_->set_threads_in_use(threads); }

  absl::StatusOr<BatchStatistics> SampleStatistics(const SampleRequest& request) override;
  absl::StatusOr<std::vector<EpisodeBatch>> SampleEpisodes(
      const SampleRequest& request) override;

 private:
  explicit LocalBatchSource(std::unique_ptr<ParallelSampler> sampler)
      : sampler_(std::move(sampler)) {}
  PolicyMixture Refresh(const SampleRequest& request);

  std::unique_ptr<ParallelSampler> sampler_;
  PolicyCdf old_cdf_;
  PolicyCdf new_cdf_;
  bool have_old_ = false;
};

}  // namespace erpo::rollout

#endif  // ERPO_ROLLOUT_LOCAL_BATCH_SOURCE_H_
