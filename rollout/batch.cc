#include "rollout/batch.h"

#include <algorithm>
#include <cmath>

namespace erpo::rollout {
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

std::vector<TransitionCount> MergeTransitionCounts(const std::vector<TransitionCount>& a,
                                                   const std::vector<TransitionCount>& b) {
  std::vector<TransitionCount> out;
  out.reserve(a.size() + b.size());
  size_t i = 0;
  size_t j = 0;
  while (i < a.size() || j < b.size()) {
    if (j == b.size() || (i < a.size() && TransitionCount::KeyLess(a[i], b[j]))) {
      out.push_back(a[i++]);
    } else if (i == a.size() || TransitionCount::KeyLess(b[j], a[i])) {
      out.push_back(b[j++]);
    } else {
      TransitionCount t = a[i++];
      t.count += b[j++].count;
      out.push_back(t);
    }
  }
  return out;
}

double ReturnVariance(const BatchStatistics& stats) {
  if (stats.episodes < 2) return 0.0;
  const double n = static_cast<double>(stats.episodes);
  const double mean = stats.return_sum.Mean(stats.episodes);
  const double mean_square = stats.return_square_sum.Mean(stats.episodes) / BatchStatistics::kSquareScale;
  // The unbiased estimate; rounding can take a constant batch's a hair below 0.
  return std::max(0.0, (mean_square - mean * mean) * n / (n - 1.0));
}

void BatchStatistics::Merge(const BatchStatistics& other) {
  pairs = MergeSorted(pairs, other.pairs);
  states = MergeSorted(states, other.states);
  if (!other.transitions.empty()) transitions = MergeTransitionCounts(transitions, other.transitions);
  episodes += other.episodes;
  steps += other.steps;
  return_sum.Add(other.return_sum);
  return_square_sum.Add(other.return_square_sum);
  min_value = std::min(min_value, other.min_value);
  max_value = std::max(max_value, other.max_value);
}

FirstVisitAccumulator::FirstVisitAccumulator(int num_states, int num_actions, FitnessMode mode,
                                             double gamma)
    : num_actions_(num_actions),
      mode_(mode),
      gamma_(gamma),
      pairs_(static_cast<size_t>(num_states) * num_actions),
      states_(static_cast<size_t>(num_states)) {}

int32_t FirstVisitAccumulator::Keys::Open(int32_t key) {
  const int32_t slot = static_cast<int32_t>(slots.size());
  slot_of[key] = slot;
  slots.emplace_back();
  key_of.push_back(key);
  return slot;
}

void FirstVisitAccumulator::Keys::Drain(std::vector<VisitStat>* out) {
  out->clear();
  out->reserve(slots.size());
  auto emit = [&](int32_t key) {
    const Slot& slot = slots[slot_of[key]];
    out->push_back(VisitStat{key, slot.count, slot.sum});
    slot_of[key] = -1;
  };
  // In key order. Sorting the 32-byte stats themselves was a seventh of an in-process run on
  // gridworld/100x100; sorting the keys is cheaper, and where the shard touched a 64th of all
  // keys or more, a scan of the dense index in key order (4 bytes a key, read in order) is
  // cheaper still.
  if (slots.size() * 64 >= slot_of.size()) {
    for (size_t key = 0; key < slot_of.size(); ++key) {
      if (slot_of[key] >= 0) emit(static_cast<int32_t>(key));
    }
  } else {
    std::sort(key_of.begin(), key_of.end());
    for (const int32_t key : key_of) emit(key);
  }
  slots.clear();
  key_of.clear();
}

void FirstVisitAccumulator::LaneMarks::Grow(int max_steps) {
  const size_t n = static_cast<size_t>(max_steps);
  pair_steps.resize(n);
  pair_slots.resize(n);
  state_steps.resize(n);
  state_slots.resize(n);
}

void FirstVisitAccumulator::AddEpisode(absl::Span<const int32_t> states,
                                       absl::Span<const int32_t> actions,
                                       absl::Span<const double> rewards, double episode_return) {
  const size_t n = states.size();
  BeginEpisode(0, static_cast<int>(n));
  for (size_t j = 0; j < n; ++j) {
    MarkStep(0, static_cast<int32_t>(j), states[j], states[j] * num_actions_ + actions[j]);
  }
  double undiscounted_return = 0.0;
  for (const double reward : rewards) undiscounted_return += reward;
  EndEpisode(0, rewards, episode_return, undiscounted_return);
}

double FirstVisitAccumulator::FitnessInput(double x) const {
  // The exponent is clamped to +-20 so exp stays within FixedSum's range (e^20 < 2^30).
  return exponential_ ? std::exp(std::clamp(exp_scale_ * (x - exp_mean_), -20.0, 20.0)) : x;
}

void FirstVisitAccumulator::EndEpisode(int lane, absl::Span<const double> rewards,
                                       double episode_return, double undiscounted_return) {
  LaneMarks& marks = lanes_[lane];
  const size_t n = rewards.size();
  const bool to_go = mode_ == FitnessMode::kReturnToGo;
  const bool model = mode_ == FitnessMode::kModel;
  if (to_go) {
    to_go_.resize(n);
    double g = 0.0;
    for (size_t j = n; j-- > 0;) {
      g = rewards[j] + gamma_ * g;
      to_go_[j] = g;
    }
  }
  double min_value = totals_.min_value;
  double max_value = totals_.max_value;
  // Every state's first visit is some pair's first visit: the pairs' inputs, kept by step
  // (the exponential transform costs an exp each), serve the states and bound them all.
  inputs_.resize(n);
  for (int i = 0; i < marks.num_pairs; ++i) {
    const int32_t j = marks.pair_steps[i];
    const double x = model ? static_cast<double>(j) : FitnessInput(to_go ? to_go_[j] : episode_return);
    inputs_[j] = x;
    pairs_.Credit(marks.pair_slots[i], x);
    min_value = std::min(min_value, x);
    max_value = std::max(max_value, x);
  }
  for (int i = 0; i < marks.num_states; ++i) {
    states_.Credit(marks.state_slots[i], inputs_[marks.state_steps[i]]);
  }
  totals_.min_value = min_value;
  totals_.max_value = max_value;
  if (++marks.episode == std::numeric_limits<int32_t>::max()) {
    // After 2^31 episodes in one shard: clear the stamps so old ones cannot match a reused number.
    for (Slot& slot : pairs_.slots) slot.last_episode[lane] = -1;
    for (Slot& slot : states_.slots) slot.last_episode[lane] = -1;
    marks.episode = 0;
  }
  ++totals_.episodes;
  totals_.steps += static_cast<int64_t>(n);
  totals_.return_sum.Add(undiscounted_return);
  const double square = undiscounted_return * undiscounted_return * BatchStatistics::kSquareScale;
  totals_.return_square_sum.Add(std::min(square, BatchStatistics::kMaxSquare));
}

void FirstVisitAccumulator::AddBatch(const EpisodeBatch& batch, absl::Span<const envs::RewardTerm> reward_terms) {
  for (int64_t e = 0; e < batch.num_episodes(); ++e) {
    const size_t begin = static_cast<size_t>(batch.episode_offsets[e]);
    const size_t length = static_cast<size_t>(batch.episode_offsets[e + 1]) - begin;
    episode_rewards_.resize(length);
    for (size_t j = 0; j < length; ++j) {
      episode_rewards_[j] = reward_terms[batch.reward_ids[begin + j]].At(static_cast<int>(j + 1));
    }
    AddEpisode(absl::MakeConstSpan(batch.states).subspan(begin, length),
               absl::MakeConstSpan(batch.actions).subspan(begin, length), episode_rewards_, batch.returns[e]);
  }
}

void FirstVisitAccumulator::SetExponentialTransform(double mean, double std, double beta) {
  exponential_ = true;
  exp_mean_ = mean;
  exp_scale_ = std > 0.0 ? beta / std : 0.0;
}

void FirstVisitAccumulator::DrainTransitions() {
  std::vector<TransitionCount>& out = totals_.transitions;
  out.clear();
  for (size_t slot = 0; slot < pairs_.slots.size(); ++slot) {
    const size_t begin = out.size();
    for (int32_t i = pairs_.slots[slot].first_outcome; i >= 0; i = outcomes_[i].next) {
      const OutcomeNode& node = outcomes_[i];
      out.push_back(TransitionCount{pairs_.key_of[slot], node.outcome.next_state, node.outcome.reward_id,
                                    node.outcome.terminal, node.count});
    }
    // A pair's list is short (its branching), so sorting it in place is cheap.
    std::sort(out.begin() + static_cast<std::ptrdiff_t>(begin), out.end(), TransitionCount::KeyLess);
  }
  // Pairs in key order: the slots' lists are contiguous per pair, so a stable sort by pair
  // keeps each pair's order.
  std::stable_sort(out.begin(), out.end(),
                   [](const TransitionCount& a, const TransitionCount& b) { return a.pair < b.pair; });
  outcomes_.clear();
}

BatchStatistics FirstVisitAccumulator::Take() {
  if (counts_transitions()) DrainTransitions();
  BatchStatistics result = std::move(totals_);
  pairs_.Drain(&result.pairs);
  states_.Drain(&result.states);
  totals_ = BatchStatistics{};
  for (LaneMarks& marks : lanes_) marks.episode = 0;
  return result;
}

}  // namespace erpo::rollout
