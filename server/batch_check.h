#ifndef ERPO_SERVER_BATCH_CHECK_H_
#define ERPO_SERVER_BATCH_CHECK_H_

#include <cstdint>
#include <variant>

#include "absl/status/status.h"
#include "envs/tabular_mdp.h"
#include "rollout/batch.h"

namespace erpo::server {

// A worker's result for one shard: statistics or whole episodes.
using ShardBatch = std::variant<rollout::BatchStatistics, rollout::EpisodeBatch>;

// Checks a worker's batch for episodes [first, first + count) against the job's MDP (episode
// count, steps, keys sorted and in range, counts, arrays consistent, states, actions and
// reward ids in range, returns within the environment's bounds, and every statistics mean
// within the batch's own min and max; in the model fitness mode, first-visit steps within the
// step cap and every counted transition one the MDP has, the counts adding up to the steps),
// so nothing a worker sends can corrupt a job. JobManager::SubmitResult's check; a free
// function so tests and fuzzers drive it alone.
absl::Status CheckBatch(const ShardBatch& batch, int64_t first, int64_t count, const envs::TabularMdp& mdp,
                        rollout::FitnessMode mode);

}  // namespace erpo::server

#endif  // ERPO_SERVER_BATCH_CHECK_H_
