#ifndef ERPO_ENVS_POLICY_TABLE_H_
#define ERPO_ENVS_POLICY_TABLE_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace erpo::envs {

// A stationary tabular policy: row-major [states x actions] probabilities, each row a
// distribution. Row s is the distribution over actions in state s (Gymnasium's state order
// for the Gymnasium families; see docs/ENVIRONMENTS.md for Minigrid). Thread-compatible.
class PolicyTable {
 public:
  PolicyTable() = default;
  PolicyTable(int num_states, int num_actions, double fill = 0.0)
      : num_states_(num_states),
        num_actions_(num_actions),
        probabilities_(static_cast<size_t>(num_states) * num_actions, fill) {}

  static PolicyTable Uniform(int num_states, int num_actions) {
    return PolicyTable(num_states, num_actions, 1.0 / num_actions);
  }
  // One action per state with probability 1.
  static PolicyTable Deterministic(int num_actions, absl::Span<const int> actions);

  int num_states() const { return num_states_; }
  int num_actions() const { return num_actions_; }
  double operator()(int state, int action) const {
    return probabilities_[static_cast<size_t>(state) * num_actions_ + action];
  }
  double& operator()(int state, int action) {
    return probabilities_[static_cast<size_t>(state) * num_actions_ + action];
  }
  absl::Span<const double> row(int state) const {
    return absl::MakeConstSpan(probabilities_.data() + static_cast<size_t>(state) * num_actions_,
                               num_actions_);
  }
  absl::Span<double> row(int state) {
    return absl::MakeSpan(probabilities_.data() + static_cast<size_t>(state) * num_actions_,
                          num_actions_);
  }
  absl::Span<const double> data() const { return probabilities_; }

  // The most probable action of each state (lowest action id on ties).
  std::vector<int> GreedyActions() const;

  // OK when the shape is (num_states, num_actions) and every row is a distribution: entries
  // finite and non-negative, summing to 1 within `tolerance`. The error names the first bad
  // state and what is wrong with it.
  absl::Status Validate(int num_states, int num_actions, double tolerance = 1e-6) const;

 private:
  int num_states_ = 0;
  int num_actions_ = 0;
  std::vector<double> probabilities_;
};

}  // namespace erpo::envs

#endif  // ERPO_ENVS_POLICY_TABLE_H_
