#include "envs/policy_table.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace erpo::envs {

PolicyTable PolicyTable::Deterministic(int num_actions, absl::Span<const int> actions) {
  PolicyTable policy(static_cast<int>(actions.size()), num_actions, 0.0);
  for (size_t s = 0; s < actions.size(); ++s) policy(static_cast<int>(s), actions[s]) = 1.0;
  return policy;
}

std::vector<int> PolicyTable::GreedyActions() const {
  std::vector<int> actions(num_states_, 0);
  for (int s = 0; s < num_states_; ++s) {
    const absl::Span<const double> r = row(s);
    int best = 0;
    for (int a = 1; a < num_actions_; ++a) {
      if (r[a] > r[best]) best = a;
    }
    actions[s] = best;
  }
  return actions;
}

absl::Status PolicyTable::Validate(int num_states, int num_actions, double tolerance) const {
  if (num_states_ != num_states || num_actions_ != num_actions) {
    return absl::InvalidArgumentError(
        absl::StrCat("policy has shape [", num_states_, ", ", num_actions_,
                     "]; the environment needs [", num_states, ", ", num_actions, "]"));
  }
  for (int s = 0; s < num_states_; ++s) {
    double sum = 0.0;
    for (int a = 0; a < num_actions_; ++a) {
      const double p = (*this)(s, a);
      if (!std::isfinite(p) || p < 0.0) {
        return absl::InvalidArgumentError(absl::StrCat("policy state ", s, " action ", a, " is ",
                                                       p, "; entries must be finite and >= 0"));
      }
      sum += p;
    }
    if (std::abs(sum - 1.0) > tolerance) {
      return absl::InvalidArgumentError(
          absl::StrCat("policy row of state ", s, " sums to ", sum, "; rows must sum to 1"));
    }
  }
  return absl::OkStatus();
}

}  // namespace erpo::envs
