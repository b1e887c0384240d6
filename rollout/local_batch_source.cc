#include "rollout/local_batch_source.h"

namespace erpo::rollout {

absl::StatusOr<std::unique_ptr<LocalBatchSource>> LocalBatchSource::Create(
    std::shared_ptr<const envs::TabularMdp> mdp, const RolloutOptions& options,
    int num_threads) {
  auto compiled = CompiledMdp::Create(std::move(mdp));
  if (!compiled.ok()) return compiled.status();
  auto sampler = ParallelSampler::Create(*std::move(compiled), options, num_threads);
  if (!sampler.ok()) return sampler.status();
  return std::unique_ptr<LocalBatchSource>(new LocalBatchSource(*std::move(sampler)));
}

PolicyMixture LocalBatchSource::Refresh(const SampleRequest& request) {
  // pi_old is fixed within a job; a job's first request (every row changed) may be another
  // job's, so it is taken again then.
  if (!have_old_ || request.all_states_changed) {
    old_cdf_.Assign(*request.pi_old);
    have_old_ = true;
  }
  if (request.all_states_changed || new_cdf_.num_states() != request.pi_new->num_states()) {
    new_cdf_.Assign(*request.pi_new);
  } else {
    new_cdf_.UpdateRows(*request.pi_new, request.changed_states);
  }
  return PolicyMixture{&old_cdf_, &new_cdf_, request.w};
}

absl::StatusOr<BatchStatistics> LocalBatchSource::SampleStatistics(
    const SampleRequest& request) {
  const PolicyMixture mixture = Refresh(request);
  return sampler_->SampleStatistics(mixture, request.seed, request.iteration, request.batch_size,
                                    request.shard_size);
}

absl::StatusOr<std::vector<EpisodeBatch>> LocalBatchSource::SampleEpisodes(
    const SampleRequest& request) {
  const PolicyMixture mixture = Refresh(request);
  return sampler_->SampleEpisodes(mixture, request.seed, request.iteration, request.batch_size,
                                  request.shard_size);
}

}  // namespace erpo::rollout
