#ifndef ERPO_CORE_REPLICATOR_H_
#define ERPO_CORE_REPLICATOR_H_

#include <cstdint>
#include <vector>

#include "core/erpo_params.h"
#include "envs/policy_table.h"
#include "rollout/batch.h"

namespace erpo::core {

// The fitness transform of one batch as an affine map phi(x) = (x - shift) * scale + offset.
// For the exponential transform phi was applied per visit already, so this is the identity.
struct AffineFitness {
  double shift = 0.0;
  double scale = 1.0;
  double offset = 0.0;
  bool no_op = false;  // min-max over a batch whose fitness inputs are all equal

  double operator()(double x) const { return (x - shift) * scale + offset; }
};

// phi for a batch: min-max from the batch's smallest and largest fitness input, fixed shift
// from `return_lower_bound`, identity for the exponential transform.
AffineFitness FitnessFor(const ErpoParams& params, const rollout::BatchStatistics& stats,
                         double return_lower_bound);

struct ReplicatorResult {
  std::vector<int32_t> updated_states;  // sorted; rows of pi_new that may have changed
  int64_t pairs_seen = 0;
};

// One replicator update of pi_new from a batch (ALGORITHM.md step 5). For each state s seen:
//   f(s,a) = mean of phi over the episodes that visited (s,a), or fbar_batch(s) (the mean
//            fitness of the episodes through s) for actions not seen in s;
//   fbar(s) = sum_a pi_new(s,a) f(s,a);
//   pi_new(s,a) <- pi_new(s,a) (f(s,a) / fbar(s))^alpha, renormalised, floored at p_floor,
//   renormalised.
// Rows of unseen states are untouched. Cost O(pairs seen + states seen x A), never O(S x A).
ReplicatorResult ReplicatorUpdate(const rollout::BatchStatistics& stats, const AffineFitness& phi,
                                  double alpha, double p_floor, envs::PolicyTable* pi_new);

}  // namespace erpo::core

#endif  // ERPO_CORE_REPLICATOR_H_
