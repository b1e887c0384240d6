#ifndef ERPO_ENVS_TABULAR_MDP_H_
#define ERPO_ENVS_TABULAR_MDP_H_

#include <cstddef>
#include <cstdint>
#include <iterator>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace erpo::envs {

// Reward of a transition taken as the agent's t-th step of an episode (t = 1 for the first
// step): `constant + per_step * t`. FrozenLake's goal reward `500 - t` is {500, -1}; a plain
// step cost is {-1, 0}.
struct RewardTerm {
  double constant = 0.0;
  double per_step = 0.0;

  double At(int step) const { return constant + per_step * step; }
  friend bool operator==(const RewardTerm&, const RewardTerm&) = default;
};

// Where an outcome leads, without its probability: 8 bytes, as samplers read it.
struct Transition {
  int32_t next_state = 0;
  uint16_t reward_id = 0;  // index into TabularMdp::reward_terms()
  bool terminal = false;   // the episode ends after this transition
};
static_assert(sizeof(Transition) == 8, "samplers stream transitions; keep them at 8 bytes");

// One possible result of taking an action in a state.
struct Outcome {
  double probability = 0.0;
  int32_t next_state = 0;
  uint16_t reward_id = 0;  // index into TabularMdp::reward_terms()
  bool terminal = false;   // the episode ends after this transition
};

// The outcomes of one (state, action), read as Outcome values (the MDP stores transitions and
// probabilities apart). It and its iterators are valid while its MDP is.
class OutcomeRange {
 public:
  // `probabilities` null: every outcome is certain (probability 1).
  OutcomeRange(const Transition* transitions, const double* probabilities, size_t size)
      : transitions_(transitions), probabilities_(probabilities), size_(size) {}

  class Iterator {
   public:
    using iterator_category = std::forward_iterator_tag;
    using value_type = Outcome;
    using difference_type = ptrdiff_t;
    using pointer = void;
    using reference = Outcome;
    Iterator() = default;
    Iterator(const Transition* transitions, const double* probabilities, size_t i)
        : transitions_(transitions), probabilities_(probabilities), i_(i) {}
    Outcome operator*() const { return At(transitions_, probabilities_, i_); }
    Iterator& operator++() {
      ++i_;
      return *this;
    }
    Iterator operator++(int) {
      Iterator before = *this;
      ++i_;
      return before;
    }
    friend bool operator==(const Iterator& a, const Iterator& b) { return a.i_ == b.i_; }

   private:
    const Transition* transitions_ = nullptr;
    const double* probabilities_ = nullptr;
    size_t i_ = 0;
  };

  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  Outcome operator[](size_t i) const { return At(transitions_, probabilities_, i); }
  Iterator begin() const { return Iterator(transitions_, probabilities_, 0); }
  Iterator end() const { return Iterator(transitions_, probabilities_, size_); }

 private:
  static Outcome At(const Transition* transitions, const double* probabilities, size_t i) {
    const Transition& t = transitions[i];
    return Outcome{probabilities != nullptr ? probabilities[i] : 1.0, t.next_state, t.reward_id, t.terminal};
  }

  const Transition* transitions_;
  const double* probabilities_;
  size_t size_;
};

// A compiled finite MDP with a step cap: for every (state, action) its outcomes, the start
// distribution, and a small palette of (possibly time-dependent) rewards. Outcomes are stored
// flat (CSR by pair s * A + a) so samplers and the oracle walk contiguous memory: 8-byte
// transitions, and their probabilities apart. A deterministic MDP (every pair one outcome of
// probability 1, as GridWorld's) keeps neither offsets nor probabilities, so a 10^6-state
// level costs 8 bytes a pair, not 20.
//
// States where the agent can never stand when it must act (holes, goals, lava, walls, cliffs)
// are "dead": they keep a single terminal self-loop with reward 0 so that every row is a
// distribution, and they are excluded from shift metrics.
//
// Immutable after construction; safe for concurrent access.
class TabularMdp {
 public:
  TabularMdp() = default;  // an empty MDP; real ones come from MdpBuilder::Build
  int num_states() const { return num_states_; }
  int num_actions() const { return num_actions_; }
  int num_pairs() const { return num_states_ * num_actions_; }
  // Episodes are truncated after this many steps.
  int max_steps() const { return max_steps_; }

  OutcomeRange outcomes(int state, int action) const {
    const int pair = state * num_actions_ + action;
    const uint32_t begin = outcome_begin(pair);
    return OutcomeRange(transitions_.data() + begin, certain() ? nullptr : probabilities_.data() + begin,
                        outcome_end(pair) - begin);
  }
  // The flat table: pair p's outcomes are [outcome_begin(p), outcome_end(p)) of transitions()
  // and, unless certain(), of probabilities().
  bool deterministic() const { return outcome_offsets_.empty(); }  // one outcome a pair
  bool certain() const { return probabilities_.empty(); }           // every probability is 1
  uint32_t outcome_begin(int pair) const {
    return deterministic() ? static_cast<uint32_t>(pair) : outcome_offsets_[pair];
  }
  uint32_t outcome_end(int pair) const {
    return deterministic() ? static_cast<uint32_t>(pair) + 1 : outcome_offsets_[pair + 1];
  }
  absl::Span<const Transition> transitions() const { return transitions_; }
  absl::Span<const double> probabilities() const { return probabilities_; }
  double probability(uint32_t outcome) const { return certain() ? 1.0 : probabilities_[outcome]; }
  absl::Span<const RewardTerm> reward_terms() const { return reward_terms_; }
  double Reward(const Outcome& outcome, int step) const {
    return reward_terms_[outcome.reward_id].At(step);
  }
  // Bytes the outcome tables take (a worker's budget for the jobs it keeps).
  size_t TableBytes() const;

  // The start distribution as parallel arrays; probabilities sum to 1.
  absl::Span<const int32_t> start_states() const { return start_states_; }
  absl::Span<const double> start_probabilities() const { return start_probabilities_; }

  bool is_live(int state) const { return live_[state] != 0; }
  int num_live_states() const;

  // Largest magnitude of a reward's constant part: the scale of returns used by ERPO's
  // stopping rule (500 for FrozenLake's `500 - t`, 2500 for the paper's Taxi).
  double return_scale() const;
  // Bounds no episode's return can leave: step cap times the worst (best) reward of any
  // outcome at any step, clamped through 0. Used by the fixed-shift fitness transform.
  double return_lower_bound() const;
  double return_upper_bound() const;
  // Largest number of outcomes of any (state, action).
  int max_branching() const;

 private:
  friend class MdpBuilder;

  int num_states_ = 0;
  int num_actions_ = 0;
  int max_steps_ = 0;
  // Empty when deterministic(): pair p's outcome is then outcome p.
  std::vector<uint32_t> outcome_offsets_;
  std::vector<Transition> transitions_;
  std::vector<double> probabilities_;  // empty when certain()
  std::vector<RewardTerm> reward_terms_;
  std::vector<int32_t> start_states_;
  std::vector<double> start_probabilities_;
  std::vector<uint8_t> live_;
};

// Builds a TabularMdp. Outcomes must be added pair by pair in increasing order of
// (state, action); outcomes of one pair with the same (next state, reward, terminal) are merged
// by adding their probabilities. Thread-compatible.
class MdpBuilder {
 public:
  MdpBuilder(int num_states, int num_actions, int max_steps);

  void AddOutcome(int state, int action, double probability, int next_state, RewardTerm reward,
                  bool terminal);
  // Marks `state` dead and gives all its actions the terminal self-loop.
  void AddDeadState(int state);
  void AddStart(int state, double probability);

  // Checks that every pair has outcomes whose probabilities sum to 1, every next state is in
  // range, the start distribution is a distribution over live states, and the sizes fit.
  absl::StatusOr<TabularMdp> Build() &&;

 private:
  uint16_t RewardId(RewardTerm reward);
  void AdvanceTo(int pair);

  TabularMdp mdp_;
  // Reward term -> id: a user's table may have tens of thousands of distinct rewards.
  absl::flat_hash_map<std::pair<double, double>, uint16_t> reward_ids_;
  int current_pair_ = -1;
  bool order_error_ = false;
};

}  // namespace erpo::envs

#endif  // ERPO_ENVS_TABULAR_MDP_H_
