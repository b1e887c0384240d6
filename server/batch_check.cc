#include "server/batch_check.h"

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/status_macros.h"

namespace erpo::server {

namespace {

// Model mode: every transition one the MDP can make from its pair, keys sorted and unique,
// counts adding up to the batch's steps, and the counted pairs exactly the batch's visited
// pairs, each counted at least as often as episodes first visited it (counts stay in the job's
// model for good, so a skewed shard would bias every later iteration).
absl::Status CheckTransitions(const rollout::BatchStatistics& stats, const envs::TabularMdp& mdp) {
  int64_t total = 0;
  size_t visited = 0;  // position in stats.pairs
  int64_t pair_total = 0;
  auto pair_done = [&](int32_t pair) {
    if (visited >= stats.pairs.size() || stats.pairs[visited].key != pair || pair_total < stats.pairs[visited].count) {
      return false;
    }
    ++visited;
    pair_total = 0;
    return true;
  };
  for (size_t i = 0; i < stats.transitions.size(); ++i) {
    const rollout::TransitionCount& t = stats.transitions[i];
    if (i > 0 && stats.transitions[i - 1].pair != t.pair && !pair_done(stats.transitions[i - 1].pair)) {
      return absl::InvalidArgumentError("batch transition counts do not match the batch's visited pairs");
    }
    if (t.pair < 0 || t.pair >= mdp.num_pairs() || t.count < 1 || t.count > stats.steps ||
        (i > 0 && !rollout::TransitionCount::KeyLess(stats.transitions[i - 1], t))) {
      return absl::InvalidArgumentError("batch transition counts: a pair or count out of range, or keys out of order");
    }
    bool known = false;
    for (uint32_t o = mdp.outcome_begin(t.pair); o < mdp.outcome_end(t.pair) && !known; ++o) {
      const envs::Transition& e = mdp.transitions()[o];
      known = e.next_state == t.next_state && e.reward_id == t.reward_id && e.terminal == t.terminal;
    }
    if (!known) return absl::InvalidArgumentError("batch transition counts: a transition the environment cannot make");
    total += t.count;
    pair_total += t.count;
    if (total > stats.steps) break;  // reported below; no overflow
  }
  if (total <= stats.steps && (stats.transitions.empty() || !pair_done(stats.transitions.back().pair) ||
                               visited != stats.pairs.size())) {
    return absl::InvalidArgumentError("batch transition counts do not match the batch's visited pairs");
  }
  if (total != stats.steps) {
    return absl::InvalidArgumentError(absl::StrCat("batch transition counts add up to ", total, "; the batch has ",
                                                   stats.steps, " steps"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckBatch(const ShardBatch& batch, int64_t first, int64_t count, const envs::TabularMdp& mdp,
                        rollout::FitnessMode mode) {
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
    const bool model = mode == rollout::FitnessMode::kModel;
    if (model) {  // the inputs are first-visit steps
      if (!(stats->min_value >= 0.0 && stats->max_value < mdp.max_steps())) {
        return absl::InvalidArgumentError("batch min/max outside the step cap");
      }
      ERPO_RETURN_IF_ERROR(CheckTransitions(*stats, mdp));
    } else if (!stats->transitions.empty()) {
      return absl::InvalidArgumentError("batch has transition counts outside the model fitness mode");
    } else if (!in_bounds(stats->min_value) || !in_bounds(stats->max_value)) {
      return absl::InvalidArgumentError("batch min/max outside the environment's return bounds");
    }
    // The mean return lies within the bounds; squared returns within the square of the larger
    // bound (scaled, capped) and, unless capped, at least the squared mean (the variance is not
    // negative), so a worker cannot forge the guard's estimates.
    const double mean_return = stats->return_sum.Mean(stats->episodes);
    if (!in_bounds(mean_return)) {
      return absl::InvalidArgumentError("batch mean return outside the environment's return bounds");
    }
    const double bound = std::max(std::abs(mdp.return_lower_bound()), std::abs(mdp.return_upper_bound())) + slack;
    const double square_bound =
        std::min(bound * bound * rollout::BatchStatistics::kSquareScale, rollout::BatchStatistics::kMaxSquare);
    const double mean_square = stats->return_square_sum.Mean(stats->episodes);
    if (!(mean_square >= -1e-9 && mean_square <= square_bound * (1.0 + 1e-9) + 1e-9)) {
      return absl::InvalidArgumentError("batch squared returns outside the environment's return bounds");
    }
    const double squared_mean = mean_return * mean_return * rollout::BatchStatistics::kSquareScale;
    if (square_bound < rollout::BatchStatistics::kMaxSquare &&
        mean_square < squared_mean * (1.0 - 1e-9) - 1e-6) {
      return absl::InvalidArgumentError("batch squared returns below the squared mean return");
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
