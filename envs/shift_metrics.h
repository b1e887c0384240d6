#ifndef ERPO_ENVS_SHIFT_METRICS_H_
#define ERPO_ENVS_SHIFT_METRICS_H_

#include "absl/status/statusor.h"
#include "envs/tabular_mdp.h"

namespace erpo::envs {

// How far the dynamics moved: total variation distance TV(D(.|s,a), D_new(.|s,a)) between the
// distributions over (next state, episode ends), over the pairs (s, a) whose state is live in
// either MDP. A state that became a hole has its terminal self-loop in the new MDP, so its
// pairs count as fully changed (TV 1).
struct ShiftDistance {
  double mean_tv = 0.0;
  double max_tv = 0.0;
  int pairs_compared = 0;
  int pairs_changed = 0;  // TV > 0
};

// Fails when the two MDPs have different numbers of states or actions.
absl::StatusOr<ShiftDistance> MeasureShift(const TabularMdp& base, const TabularMdp& shifted);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_SHIFT_METRICS_H_
