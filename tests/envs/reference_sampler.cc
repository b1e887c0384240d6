#include "tests/envs/reference_sampler.h"

namespace erpo::envs {
namespace {

// Index drawn from a discrete distribution given by `weight(i)`, i in [0, n).
template <typename Weight>
int Draw(int n, Weight weight, CounterRng& rng) {
  const double u = rng.NextDouble();
  double cumulative = 0.0;
  for (int i = 0; i < n; ++i) {
    cumulative += weight(i);
    if (u < cumulative) return i;
  }
  return n - 1;  // u beyond the rounded total: the last entry with weight
}

}  // namespace

SampledEpisode SampleEpisode(const TabularMdp& mdp, const PolicyTable& policy, CounterRng& rng) {
  SampledEpisode episode;
  const auto starts = mdp.start_states();
  const auto start_p = mdp.start_probabilities();
  int state = starts[Draw(static_cast<int>(starts.size()), [&](int i) { return start_p[i]; }, rng)];
  while (episode.steps < mdp.max_steps()) {
    const auto pi = policy.row(state);
    const int action = Draw(mdp.num_actions(), [&](int a) { return pi[a]; }, rng);
    const auto outcomes = mdp.outcomes(state, action);
    const Outcome& o =
        outcomes[Draw(static_cast<int>(outcomes.size()), [&](int i) { return outcomes[i].probability; }, rng)];
    ++episode.steps;
    episode.total_return += mdp.Reward(o, episode.steps);
    if (o.terminal) {
      episode.terminated = true;
      break;
    }
    state = o.next_state;
  }
  return episode;
}

}  // namespace erpo::envs
