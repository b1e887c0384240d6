#include "envs/tabular_mdp.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace erpo::envs {
namespace {
// Rows are built from sums like 1/3 + 1/3 + 1/3; anything further from 1 is a bug in a family.
constexpr double kRowSumTolerance = 1e-9;
}  // namespace

int TabularMdp::num_live_states() const {
  return static_cast<int>(std::count(live_.begin(), live_.end(), uint8_t{1}));
}

double TabularMdp::return_scale() const {
  double scale = 1.0;
  for (const RewardTerm& r : reward_terms_) scale = std::max(scale, std::abs(r.constant));
  return scale;
}

double TabularMdp::return_lower_bound() const {
  double worst = 0.0;
  for (const RewardTerm& r : reward_terms_) {
    worst = std::min({worst, r.At(1), r.At(max_steps_)});
  }
  return worst * max_steps_;
}

double TabularMdp::return_upper_bound() const {
  double best = 0.0;
  for (const RewardTerm& r : reward_terms_) best = std::max({best, r.At(1), r.At(max_steps_)});
  return best * max_steps_;
}

int TabularMdp::max_branching() const {
  uint32_t most = 1;
  for (size_t p = 0; p + 1 < outcome_offsets_.size(); ++p) {
    most = std::max(most, outcome_offsets_[p + 1] - outcome_offsets_[p]);
  }
  return static_cast<int>(most);
}

size_t TabularMdp::TableBytes() const {
  return outcome_offsets_.capacity() * sizeof(uint32_t) + transitions_.capacity() * sizeof(Transition) +
         probabilities_.capacity() * sizeof(double) + live_.capacity();
}

MdpBuilder::MdpBuilder(int num_states, int num_actions, int max_steps) {
  mdp_.num_states_ = num_states;
  mdp_.num_actions_ = num_actions;
  mdp_.max_steps_ = max_steps;
  if (num_states > 0 && num_actions > 0) {
    mdp_.outcome_offsets_.reserve(static_cast<size_t>(num_states) * num_actions + 1);
    mdp_.live_.assign(num_states, 1);
  }
  mdp_.outcome_offsets_.push_back(0);
}

uint16_t MdpBuilder::RewardId(RewardTerm reward) {
  auto& terms = mdp_.reward_terms_;
  // + 0.0 makes -0.0 the same key as 0.0, as == has it.
  const auto [it, added] = reward_ids_.try_emplace(std::pair(reward.constant + 0.0, reward.per_step + 0.0),
                                                   static_cast<uint16_t>(terms.size()));
  // Past 65535 terms ids would wrap; Build refuses such an MDP.
  if (added) terms.push_back(reward);
  return it->second;
}

void MdpBuilder::AdvanceTo(int pair) {
  if (pair < current_pair_) {
    order_error_ = true;
    return;
  }
  while (current_pair_ < pair) {
    if (current_pair_ >= 0) {
      mdp_.outcome_offsets_.push_back(static_cast<uint32_t>(mdp_.transitions_.size()));
    }
    ++current_pair_;
  }
}

void MdpBuilder::AddOutcome(int state, int action, double probability, int next_state,
                            RewardTerm reward, bool terminal) {
  if (state < 0 || state >= mdp_.num_states_ || action < 0 || action >= mdp_.num_actions_) {
    order_error_ = true;
    return;
  }
  AdvanceTo(state * mdp_.num_actions_ + action);
  const uint16_t reward_id = RewardId(reward);
  const size_t begin = mdp_.outcome_offsets_.back();
  for (size_t i = begin; i < mdp_.transitions_.size(); ++i) {
    const Transition& t = mdp_.transitions_[i];
    if (t.next_state == next_state && t.reward_id == reward_id && t.terminal == terminal) {
      mdp_.probabilities_[i] += probability;
      return;
    }
  }
  mdp_.transitions_.push_back(Transition{next_state, reward_id, terminal});
  mdp_.probabilities_.push_back(probability);
}

void MdpBuilder::AddDeadState(int state) {
  if (state < 0 || state >= mdp_.num_states_) {
    order_error_ = true;
    return;
  }
  mdp_.live_[state] = 0;
  for (int a = 0; a < mdp_.num_actions_; ++a) AddOutcome(state, a, 1.0, state, RewardTerm{}, true);
}

void MdpBuilder::AddStart(int state, double probability) {
  mdp_.start_states_.push_back(state);
  mdp_.start_probabilities_.push_back(probability);
}

absl::StatusOr<TabularMdp> MdpBuilder::Build() && {
  TabularMdp& m = mdp_;
  if (m.num_states_ <= 0 || m.num_actions_ <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("an MDP needs at least one state and action; got ",
                                                   m.num_states_, " states and ", m.num_actions_,
                                                   " actions"));
  }
  if (m.max_steps_ <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("max_steps must be positive; got ", m.max_steps_));
  }
  if (static_cast<int64_t>(m.num_states_) * m.num_actions_ >
      std::numeric_limits<int32_t>::max() / 2) {
    return absl::InvalidArgumentError("too many (state, action) pairs");
  }
  if (m.reward_terms_.size() > std::numeric_limits<uint16_t>::max()) {
    return absl::InvalidArgumentError("more than 65535 distinct rewards");
  }
  if (order_error_) {
    return absl::InternalError("outcomes were added out of (state, action) order or out of range");
  }
  AdvanceTo(m.num_pairs());
  if (m.outcome_offsets_.size() != static_cast<size_t>(m.num_pairs()) + 1) {
    return absl::InternalError("outcome table has the wrong number of pairs");
  }
  for (int p = 0; p < m.num_pairs(); ++p) {
    double sum = 0.0;
    for (uint32_t i = m.outcome_offsets_[p]; i < m.outcome_offsets_[p + 1]; ++i) {
      const Transition& t = m.transitions_[i];
      if (!(m.probabilities_[i] > 0.0) || t.next_state < 0 || t.next_state >= m.num_states_) {
        return absl::InternalError(absl::StrCat("state ", p / m.num_actions_, " action ",
                                                p % m.num_actions_, ": bad outcome"));
      }
      sum += m.probabilities_[i];
    }
    if (std::abs(sum - 1.0) > kRowSumTolerance) {
      return absl::InternalError(absl::StrCat("state ", p / m.num_actions_, " action ",
                                              p % m.num_actions_, ": probabilities sum to ", sum));
    }
  }
  if (m.start_states_.empty()) return absl::InvalidArgumentError("no start state");
  double start_sum = 0.0;
  for (size_t i = 0; i < m.start_states_.size(); ++i) {
    const int s = m.start_states_[i];
    if (s < 0 || s >= m.num_states_ || !m.live_[s] || !(m.start_probabilities_[i] > 0.0)) {
      return absl::InvalidArgumentError(absl::StrCat("start state ", s, " is not a live state"));
    }
    start_sum += m.start_probabilities_[i];
  }
  if (std::abs(start_sum - 1.0) > kRowSumTolerance) {
    return absl::InternalError(absl::StrCat("start probabilities sum to ", start_sum));
  }
  // Drop what a deterministic MDP does not need: offsets when every pair has one outcome
  // (pair p's is then outcome p), probabilities when all are exactly 1.
  if (m.transitions_.size() == static_cast<size_t>(m.num_pairs())) std::vector<uint32_t>().swap(m.outcome_offsets_);
  if (std::all_of(m.probabilities_.begin(), m.probabilities_.end(), [](double p) { return p == 1.0; })) {
    std::vector<double>().swap(m.probabilities_);
  }
  m.transitions_.shrink_to_fit();
  m.probabilities_.shrink_to_fit();
  return std::move(mdp_);
}

}  // namespace erpo::envs
