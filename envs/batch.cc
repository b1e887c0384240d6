#include "envs/batch.h"

#include <algorithm>
#include <cmath>

namespace erpo::envs {
namespace {

// Merges two key-sorted lists, adding stats of equal keys.
std::vector<VisitStat> MergeSorted(const std::vector<VisitStat>& a, const std::vector<VisitStat>& b) {
  std::vector<VisitStat> out;
  out.reserve(a.size() + b.size());
  size_t i = 0;
  size_t j = 0;
  while (i < a.size() || j < b.size()) {
    if (j == b.size() || (i < a.size() && a[i].key < b[j].key)) {
      out.push_back(a[i++]);
    } else if (i == a.size() || b[j].key < a[i].key) {
      out.push_back(b[j++]);
    } else {
      VisitStat s = a[i++];
      s.count += b[j].count;
      s.sum.Add(b[j++].sum);
      out.push_back(s);
    }
  }
  return out;
}

}  // namespace

void BatchStatistics::Merge(const BatchStatistics& other) {
  pairs = MergeSorted(pairs, other.pairs);
  states = MergeSorted(states, other.states);
  episodes += other.episodes;
  steps += other.steps;
  return_sum.Add(other.return_sum);
  min_value = std::min(min_value, other.min_value);
  max_value = std::max(max_value, other.max_value);
}

FirstVisitAccumulator::FirstVisitAccumulator(int num_states, int num_actions, FitnessMode mode,
                                             double gamma)
    : num_actions_(num_actions),
      mode_(mode),
      gamma_(gamma),
      pairs_(static_cast<size_t>(num_states) * num_actions),
      states_(num_states) {}

inline void FirstVisitAccumulator::Record(int32_t key, double x,
                                          std::vector<KeyState>& key_states,
                                          std::vector<Slot>& slots, std::vector<int32_t>& keys) {
  int32_t slot = key_states[key].slot;
  if (slot < 0) {
    slot = static_cast<int32_t>(slots.size());
    key_states[key].slot = slot;
    slots.emplace_back();
    keys.push_back(key);
  }
  ++slots[slot].count;
  slots[slot].sum.Add(x);
}

void FirstVisitAccumulator::AddEpisode(absl::Span<const int32_t> states,
                                       absl::Span<const int32_t> actions,
                                       absl::Span<const double> rewards, double episode_return) {
  const size_t n = states.size();
  first_visit_steps_.resize(n);
  size_t firsts = 0;
  for (size_t j = 0; j < n; ++j) {
    first_visit_steps_[firsts] = static_cast<int32_t>(j);
    firsts += MarkVisit(states[j] * num_actions_ + actions[j]) ? 1 : 0;
  }
  double undiscounted_return = 0.0;
  for (const double reward : rewards) undiscounted_return += reward;
  EndEpisode(states, actions, rewards, episode_return, undiscounted_return,
             absl::MakeConstSpan(first_visit_steps_.data(), firsts));
}

void FirstVisitAccumulator::EndEpisode(absl::Span<const int32_t> states,
                                       absl::Span<const int32_t> actions,
                                       absl::Span<const double> rewards, double episode_return,
                                       double undiscounted_return,
                                       absl::Span<const int32_t> first_visit_steps) {
  const size_t n = states.size();
  if (mode_ == FitnessMode::kReturnToGo) {
    to_go_.resize(n);
    double g = 0.0;
    for (size_t j = n; j-- > 0;) {
      g = rewards[j] + gamma_ * g;
      to_go_[j] = g;
    }
  }
  double min_value = totals_.min_value;
  double max_value = totals_.max_value;
  for (const int32_t j : first_visit_steps) {
    const int32_t s = states[j];
    double x = mode_ == FitnessMode::kReturnToGo ? to_go_[j] : episode_return;
    // The exponent is clamped to +-20 so exp stays within FixedSum's range (e^20 < 2^30).
    if (exponential_) x = std::exp(std::clamp(exp_scale_ * (x - exp_mean_), -20.0, 20.0));
    Record(s * num_actions_ + actions[j], x, pairs_, pair_slots_, pair_keys_);
    // A state's first visit is the first visit of the pair it starts, so checking states
    // only at pairs' first visits finds them all.
    if (states_[s].stamp != episode_) {
      states_[s].stamp = episode_;
      Record(s, x, states_, state_slots_, state_keys_);
    }
    min_value = std::min(min_value, x);
    max_value = std::max(max_value, x);
  }
  totals_.min_value = min_value;
  totals_.max_value = max_value;
  if (++episode_ == std::numeric_limits<int32_t>::max()) {
    // Once in 2^31 episodes: clear the stamps so old ones cannot match a reused number.
    for (KeyState& k : pairs_) k.stamp = -1;
    for (KeyState& k : states_) k.stamp = -1;
    episode_ = 0;
  }
  ++totals_.episodes;
  totals_.steps += static_cast<int64_t>(n);
  totals_.return_sum.Add(undiscounted_return);
}

void FirstVisitAccumulator::AddBatch(const EpisodeBatch& batch) {
  for (int64_t e = 0; e < batch.num_episodes(); ++e) {
    const size_t begin = static_cast<size_t>(batch.episode_offsets[e]);
    const size_t length = static_cast<size_t>(batch.episode_offsets[e + 1]) - begin;
    AddEpisode(absl::MakeConstSpan(batch.states).subspan(begin, length),
               absl::MakeConstSpan(batch.actions).subspan(begin, length),
               absl::MakeConstSpan(batch.rewards).subspan(begin, length), batch.returns[e]);
  }
}

void FirstVisitAccumulator::SetExponentialTransform(double mean, double std, double beta) {
  exponential_ = true;
  exp_mean_ = mean;
  exp_scale_ = std > 0.0 ? beta / std : 0.0;
}

BatchStatistics FirstVisitAccumulator::Take() {
  auto drain = [](std::vector<int32_t>& keys, std::vector<KeyState>& key_states,
                  std::vector<Slot>& slots, std::vector<VisitStat>* out) {
    std::sort(keys.begin(), keys.end());
    out->clear();
    out->reserve(keys.size());
    for (const int32_t key : keys) {
      const Slot& slot = slots[key_states[key].slot];
      out->push_back(VisitStat{key, slot.count, slot.sum});
      key_states[key].slot = -1;
    }
    keys.clear();
    slots.clear();
  };
  BatchStatistics result = std::move(totals_);
  drain(pair_keys_, pairs_, pair_slots_, &result.pairs);
  drain(state_keys_, states_, state_slots_, &result.states);
  totals_ = BatchStatistics{};
  return result;
}

}  // namespace erpo::envs
