#include "proto/wire.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace erpo::wire {
namespace {

void ToProto(const std::vector<envs::VisitStat>& stats, v1::VisitStats* out) {
  const int n = static_cast<int>(stats.size());
  out->mutable_keys()->Reserve(n);
  out->mutable_counts()->Reserve(n);
  out->mutable_sum_high()->Reserve(n);
  out->mutable_sum_low()->Reserve(n);
  for (const envs::VisitStat& s : stats) {
    out->add_keys(s.key);
    out->add_counts(s.count);
    out->add_sum_high(s.sum.high());
    out->add_sum_low(s.sum.low());
  }
}

// Arrays of unequal length are cut to the shortest; the coordinator's checks catch a batch
// whose counts then do not add up.
std::vector<envs::VisitStat> FromProto(const v1::VisitStats& stats) {
  const int n = std::min({stats.keys_size(), stats.counts_size(), stats.sum_high_size(), stats.sum_low_size()});
  std::vector<envs::VisitStat> out;
  out.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    out.push_back(envs::VisitStat{stats.keys(i), stats.counts(i),
                                  envs::FixedSum::FromHalves(stats.sum_high(i), stats.sum_low(i))});
  }
  return out;
}

}  // namespace

void ToProto(const envs::BatchStatistics& stats, v1::BatchStatistics* out) {
  out->Clear();
  ToProto(stats.pairs, out->mutable_pairs());
  ToProto(stats.states, out->mutable_states());
  out->set_episodes(stats.episodes);
  out->set_steps(stats.steps);
  out->set_return_sum_high(stats.return_sum.high());
  out->set_return_sum_low(stats.return_sum.low());
  out->set_min_value(stats.min_value);
  out->set_max_value(stats.max_value);
}

envs::BatchStatistics FromProto(const v1::BatchStatistics& stats) {
  envs::BatchStatistics out;
  out.pairs = FromProto(stats.pairs());
  out.states = FromProto(stats.states());
  out.episodes = stats.episodes();
  out.steps = stats.steps();
  out.return_sum = envs::FixedSum::FromHalves(stats.return_sum_high(), stats.return_sum_low());
  out.min_value = stats.min_value();
  out.max_value = stats.max_value();
  return out;
}

void ToProto(const envs::EpisodeBatch& batch, v1::EpisodeBatch* out) {
  out->Clear();
  out->set_first_episode(batch.first_episode);
  out->mutable_states()->Add(batch.states.begin(), batch.states.end());
  out->mutable_actions()->Add(batch.actions.begin(), batch.actions.end());
  out->mutable_reward_ids()->Add(batch.reward_ids.begin(), batch.reward_ids.end());
  out->mutable_episode_offsets()->Add(batch.episode_offsets.begin(), batch.episode_offsets.end());
  out->mutable_returns()->Add(batch.returns.begin(), batch.returns.end());
}

envs::EpisodeBatch FromProto(const v1::EpisodeBatch& batch) {
  envs::EpisodeBatch out;
  out.first_episode = batch.first_episode();
  out.states.assign(batch.states().begin(), batch.states().end());
  out.actions.assign(batch.actions().begin(), batch.actions().end());
  out.reward_ids.reserve(static_cast<size_t>(batch.reward_ids_size()));
  for (const uint32_t id : batch.reward_ids()) {  // beyond uint16: no palette has it, rejected later
    out.reward_ids.push_back(static_cast<uint16_t>(std::min<uint32_t>(id, 0xFFFF)));
  }
  out.episode_offsets.assign(batch.episode_offsets().begin(), batch.episode_offsets().end());
  out.returns.assign(batch.returns().begin(), batch.returns().end());
  return out;
}

void ToProto(const envs::PolicyTable& policy, v1::PolicyTable* out) {
  out->set_states(policy.num_states());
  out->set_actions(policy.num_actions());
  out->mutable_probabilities()->Assign(policy.data().begin(), policy.data().end());
}

absl::StatusOr<envs::PolicyTable> FromProto(const v1::PolicyTable& policy, const char* field) {
  if (policy.states() < 1 || policy.actions() < 1 ||
      static_cast<int64_t>(policy.probabilities_size()) !=
          static_cast<int64_t>(policy.states()) * policy.actions()) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": needs states >= 1, actions >= 1 and states * actions probabilities; got ",
        policy.states(), " x ", policy.actions(), " and ", policy.probabilities_size(), " values"));
  }
  envs::PolicyTable table(policy.states(), policy.actions());
  for (int s = 0; s < policy.states(); ++s) {
    std::copy_n(policy.probabilities().begin() + static_cast<ptrdiff_t>(s) * policy.actions(),
                policy.actions(), table.row(s).begin());
  }
  return table;
}

}  // namespace erpo::wire
