#ifndef ERPO_CLIENT_LOCAL_BATCH_SOURCE_H_
#define ERPO_CLIENT_LOCAL_BATCH_SOURCE_H_

#include <memory>

#include "absl/status/statusor.h"
#include "server/adaptation_job.h"
#include "worker/parallel_sampler.h"
#include "worker/rollout_engine.h"

namespace erpo::client {

// A BatchSource that samples on threads of this process: the embedded default behind
// `erpo run`. Keeps sampling tables of pi_old and pi_new and refreshes only the rows an update
// changed. Thread-compatible.
class LocalBatchSource final : public server::BatchSource {
 public:
  static absl::StatusOr<std::unique_ptr<LocalBatchSource>> Create(
      std::shared_ptr<const envs::TabularMdp> mdp, const worker::RolloutOptions& options,
      int num_threads);

  absl::StatusOr<envs::BatchStatistics> SampleStatistics(const server::SampleRequest& request) override;
  absl::StatusOr<std::vector<envs::EpisodeBatch>> SampleEpisodes(
      const server::SampleRequest& request) override;

 private:
  explicit LocalBatchSource(std::unique_ptr<worker::ParallelSampler> sampler)
      : sampler_(std::move(sampler)) {}
  worker::PolicyMixture Refresh(const server::SampleRequest& request);

  std::unique_ptr<worker::ParallelSampler> sampler_;
  worker::PolicyCdf old_cdf_;
  worker::PolicyCdf new_cdf_;
  bool have_old_ = false;
};

}  // namespace erpo::client

#endif  // ERPO_CLIENT_LOCAL_BATCH_SOURCE_H_
