#ifndef ERPO_CORE_MODEL_FITNESS_H_
#define ERPO_CORE_MODEL_FITNESS_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "rollout/batch.h"

namespace erpo::core {

// The model fitness mode (ALGORITHM.md, "Fitness from an empirical model"): transition counts
// n(s, a, s') of every iteration of a job, kept here, and each visited pair's fitness taken as
// the return-to-go of the sampled policy on that empirical model (finite-horizon policy
// evaluation, the oracle's backward induction on the estimated table, with the environment's
// step-dependent rewards and the job's gamma) at the pair's mean first-visit step.
//
// The model holds only what was observed: the pairs tried, and their outcomes. A state none
// of whose actions was tried is worth 0; in a state with some actions tried, the policy is
// renormalised over those. With a prior (`prior_weight` k > 0 and the base environment's
// table), every pair of the base counts k pseudo-counts spread over its base outcomes, except
// where the level's own counts saw an outcome the base does not have (the shift changed it):
// there the counts alone decide. Where pairs x step cap exceeds kFullPriorWork (2e7, about
// 20-40 ms of induction an iteration), the prior covers only the states observed so far (acted
// in or reached), so the cost follows the explored region rather than the map.
//
// Deterministic: the same counts and policy give the same fitness bit for bit (sparse products
// in a fixed order, no reduction across threads). Thread-compatible.
class EmpiricalModel {
 public:
  // `mdp` gives the sizes, reward terms and step cap (never its transition table);
  // `prior_mdp` may be null when `prior_weight` is 0.
  EmpiricalModel(std::shared_ptr<const envs::TabularMdp> mdp, double gamma,
                 std::shared_ptr<const envs::TabularMdp> prior_mdp, double prior_weight);

  // Adds one batch's counts (sorted, as BatchStatistics::transitions).
  void Add(const std::vector<rollout::TransitionCount>& counts);

  // The batch's statistics with fitness inputs in place of first-visit steps: for each state
  // of `batch` (whose sums are of first-visit steps), at its mean first-visit step t, x(s) =
  // the model's value V_t(s) and, for every action the model has for s (tried in any
  // iteration), x(s, a) = Q_t(s, a), under the policy w * pi_old + (1 - w) * pi_new; counts 1;
  // min and max over the pairs' inputs. Returns and counts are copied.
  rollout::BatchStatistics Fitness(const rollout::BatchStatistics& batch, const envs::PolicyTable& pi_old,
                                   const envs::PolicyTable& pi_new, double w) const;

  static constexpr double kFullPriorWork = 2e7;
  // Whether the prior covers every pair of the base (pairs x step cap within kFullPriorWork).
  bool FullPrior() const;

  // Pairs and distinct transitions observed so far (for progress and benchmarks).
  int64_t observed_pairs() const;
  int64_t observed_transitions() const { return static_cast<int64_t>(counts_.size()); }
  const std::vector<rollout::TransitionCount>& counts() const { return counts_; }

  // The counts as bytes (for the job's snapshot), and back: Restore fails with
  // INVALID_ARGUMENT on bytes that are not a count list of this MDP's shape.
  void AppendTo(std::string* out) const;
  size_t AppendedBytes() const { return sizeof(uint64_t) + counts_.size() * kCountBytes; }
  absl::Status Restore(absl::string_view* in);

 private:
  std::shared_ptr<const envs::TabularMdp> mdp_;
  double gamma_;
  std::shared_ptr<const envs::TabularMdp> prior_mdp_;
  double prior_weight_;
  // A count as AppendTo writes it: pair, next state, outcome (reward id and terminal), count.
  static constexpr size_t kCountBytes = 4 + 4 + 4 + 8;

  std::vector<rollout::TransitionCount> counts_;  // sorted by TransitionCount::KeyLess
};

}  // namespace erpo::core

#endif  // ERPO_CORE_MODEL_FITNESS_H_
