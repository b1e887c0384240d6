#include "server/batch_check.h"

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace erpo::server {

absl::Status CheckBatch(const ShardBatch& batch, int64_t first, int64_t count,
                        const envs::TabularMdp& mdp) {
  const int64_t pairs = mdp.num_pairs();
  const int64_t max_steps = count * mdp.max_steps();
  // Every return and fitness input of an honest batch lies within the MDP's return bounds, and
  // within FixedSum's range (|x| < 2^30), as the worker summed them. Outside, or not finite, a
  // value would overflow the coordinator's fixed-point sums or turn pi_new into NaN. The
  // slack covers rounding in a worker's summed returns. (Rewards are not sent: the
  // accumulator computes them from the checked ids, so they are the environment's own.)
  const double slack = 1e-9 * (std::abs(mdp.return_lower_bound()) + std::abs(mdp.return_upper_bound()) + 1.0);
  const double lowest = mdp.return_lower_bound() - slack;
  const double highest = mdp.return_upper_bound() + slack;
  auto in_bounds = [&](double x) {  // false for NaN
    return x >= lowest && x <= highest && std::abs(x) < rollout::FixedSum::kMaxMagnitude;
  };
  if (const auto* stats = std::get_if<rollout::BatchStatistics>(&batch)) {
    if (stats->episodes != count) {
      return absl::InvalidArgumentError(absl::StrCat("batch has ", stats->episodes, " episodes; the lease has ", count));
    }
    if (stats->steps < count || stats->steps > max_steps) return absl::InvalidArgumentError("batch step count out of range");
    auto check = [&](const std::vector<rollout::VisitStat>& list, int64_t limit) {
      for (size_t i = 0; i < list.size(); ++i) {
        if (list[i].key < 0 || list[i].key >= limit || (i > 0 && list[i].key <= list[i - 1].key) ||
            list[i].count < 1 || list[i].count > count) {
          return false;
        }
      }
      return true;
    };
    if (!check(stats->pairs, pairs) || !check(stats->states, mdp.num_states()) || stats->pairs.empty()) {
      return absl::InvalidArgumentError("batch statistics keys or counts out of range");
    }
    if (!(stats->min_value <= stats->max_value)) return absl::InvalidArgumentError("batch min/max out of order");
    if (!in_bounds(stats->min_value) || !in_bounds(stats->max_value)) {
      return absl::InvalidArgumentError("batch min/max outside the environment's return bounds");
    }
    // Each key's mean is a mean of inputs in [min, max]; a sum beyond count * max (a worker can
    // send 2^100 for one pair) would pass every check above and dominate the update. The
    // margin is the inputs' rounding to 2^-32 and the division's.
    const double margin = 1e-9 * (std::abs(stats->min_value) + std::abs(stats->max_value)) + 1e-9;
    auto means_in_range = [&](const std::vector<rollout::VisitStat>& list) {
      for (const rollout::VisitStat& v : list) {
        const double mean = v.sum.Mean(v.count);
        if (!(mean >= stats->min_value - margin && mean <= stats->max_value + margin)) return false;
      }
      return true;
    };
    if (!means_in_range(stats->pairs) || !means_in_range(stats->states)) {
      return absl::InvalidArgumentError("batch statistics: a mean outside the batch's min and max");
    }
    return absl::OkStatus();
  }
  const auto& episodes = std::get<rollout::EpisodeBatch>(batch);
  if (episodes.first_episode != first || episodes.num_episodes() != count ||
      static_cast<int64_t>(episodes.episode_offsets.size()) != count + 1) {
    return absl::InvalidArgumentError("episode batch does not match its lease's episode range");
  }
  const size_t steps = episodes.states.size();
  if (episodes.actions.size() != steps || episodes.reward_ids.size() != steps ||
      episodes.episode_offsets[0] != 0 || episodes.episode_offsets.back() != static_cast<int64_t>(steps)) {
    return absl::InvalidArgumentError("episode batch arrays have inconsistent sizes");
  }
  for (int64_t e = 0; e < count; ++e) {
    const int64_t length = episodes.episode_offsets[e + 1] - episodes.episode_offsets[e];
    if (length < 1 || length > mdp.max_steps()) return absl::InvalidArgumentError("episode length out of range");
  }
  const auto terms = mdp.reward_terms();
  for (size_t j = 0; j < steps; ++j) {
    if (episodes.states[j] < 0 || episodes.states[j] >= mdp.num_states() || episodes.actions[j] < 0 ||
        episodes.actions[j] >= mdp.num_actions()) {
      return absl::InvalidArgumentError("episode batch has a state or action out of range");
    }
    if (episodes.reward_ids[j] >= terms.size()) {
      return absl::InvalidArgumentError(absl::StrCat("episode batch has reward id ", episodes.reward_ids[j],
                                                     "; the environment has ", terms.size(), " rewards"));
    }
  }
  for (const double g : episodes.returns) {
    if (!in_bounds(g)) return absl::InvalidArgumentError("episode batch has a return outside the environment's bounds");
  }
  return absl::OkStatus();
}

}  // namespace erpo::server
