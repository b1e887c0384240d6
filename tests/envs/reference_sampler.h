#ifndef ERPO_TESTS_ENVS_REFERENCE_SAMPLER_H_
#define ERPO_TESTS_ENVS_REFERENCE_SAMPLER_H_

#include "envs/policy_table.h"
#include "envs/random.h"
#include "envs/tabular_mdp.h"

namespace erpo::envs {

struct SampledEpisode {
  double total_return = 0.0;
  int steps = 0;
  bool terminated = false;  // ended by a terminal transition, not by the step cap
};

// Samples one episode the plain way: draw a start, then repeatedly an action from the policy
// row and an outcome from the pair's outcomes, until a terminal transition or the step cap.
// Written for clarity, not speed: it is the reference the oracle's Monte Carlo test and the
// fast rollout engine's tests compare against.
SampledEpisode SampleEpisode(const TabularMdp& mdp, const PolicyTable& policy, CounterRng& rng);

}  // namespace erpo::envs

#endif  // ERPO_TESTS_ENVS_REFERENCE_SAMPLER_H_
