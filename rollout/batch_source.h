#ifndef ERPO_ROLLOUT_BATCH_SOURCE_H_
#define ERPO_ROLLOUT_BATCH_SOURCE_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "envs/policy_table.h"
#include "rollout/batch.h"

namespace erpo::rollout {

// What a batch source is asked for: the batch of `iteration` under
// pi_train = w * pi_old + (1 - w) * pi_new. `changed_states` are the rows of pi_new changed
// since the previous request (every row on the first), so a source can refresh only those.
struct SampleRequest {
  int64_t iteration = 0;
  double w = 0.0;
  uint64_t seed = 0;
  int64_t batch_size = 0;
  int64_t shard_size = 0;
  const envs::PolicyTable* pi_old = nullptr;
  const envs::PolicyTable* pi_new = nullptr;
  absl::Span<const int32_t> changed_states;
  bool all_states_changed = false;
};

// Where batches come from: threads in this process, or workers over the network. A job's
// result depends only on what the source returns, and every source returns the same batch
// for the same request. Implementations say their own threading rules.
class BatchSource {
 public:
  virtual ~BatchSource() = default;
  virtual absl::StatusOr<BatchStatistics> SampleStatistics(const SampleRequest& request) = 0;
  // Whole episodes, one EpisodeBatch per shard in shard order.
  virtual absl::StatusOr<std::vector<EpisodeBatch>> SampleEpisodes(
      const SampleRequest& request) = 0;
};

}  // namespace erpo::rollout

#endif  // ERPO_ROLLOUT_BATCH_SOURCE_H_
