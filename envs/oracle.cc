#include "envs/oracle.h"

#include <algorithm>
#include <limits>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "base/status_macros.h"

namespace erpo::envs {

absl::StatusOr<int64_t> ParseOracleLimit(absl::string_view text) {
  double value = 0;
  // 9e18 keeps the conversion to int64_t defined.
  if (!absl::SimpleAtod(text, &value) || !(value >= 0) || value > 9e18) {
    return absl::InvalidArgumentError(absl::StrCat("--oracle-limit must be a non-negative number; got '", text, "'"));
  }
  return static_cast<int64_t>(value);
}
namespace {

absl::Status CheckWork(const TabularMdp& mdp, const OracleOptions& options) {
  const int64_t work = OracleWork(mdp);
  if (work > options.max_work) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "exact oracle skipped: ", mdp.num_states(), " states x ", mdp.num_actions(),
        " actions x ", mdp.max_steps(), " steps x branching is ", work,
        " outcome evaluations, over the limit of ", options.max_work));
  }
  return absl::OkStatus();
}

// One backward induction V_t = F_t(V_{t+1}) from V_T = 0 down to V_0, over live states only
// (dead states are entered only by terminal transitions, so their values are never read).
// `state_value(s, t, q)` returns V_t(s) given `q(a)`, the action value Q_t(s, a). Returns
// V_0 for every state.
template <typename StateValue>
std::vector<double> BackwardInduction(const TabularMdp& mdp, StateValue state_value) {
  const int A = mdp.num_actions();
  std::vector<int> live;
  for (int s = 0; s < mdp.num_states(); ++s) {
    if (mdp.is_live(s)) live.push_back(s);
  }
  std::vector<double> next(mdp.num_states(), 0.0);
  std::vector<double> current(mdp.num_states(), 0.0);
  std::vector<double> rewards(mdp.reward_terms().size());
  const Transition* transitions = mdp.transitions().data();
  for (int t = mdp.max_steps() - 1; t >= 0; --t) {
    // The step taken at time t is the episode's (t + 1)-th.
    for (size_t i = 0; i < rewards.size(); ++i) rewards[i] = mdp.reward_terms()[i].At(t + 1);
    for (const int s : live) {
      auto q = [&](int a) {
        const int pair = s * A + a;
        double value = 0.0;
        for (uint32_t i = mdp.outcome_begin(pair); i < mdp.outcome_end(pair); ++i) {
          const Transition& o = transitions[i];
          value += mdp.probability(i) * (rewards[o.reward_id] + (o.terminal ? 0.0 : next[o.next_state]));
        }
        return value;
      };
      current[s] = state_value(s, t, q);
    }
    std::swap(next, current);
  }
  return next;
}

double StartValue(const TabularMdp& mdp, const std::vector<double>& values) {
  double eta = 0.0;
  for (size_t i = 0; i < mdp.start_states().size(); ++i) {
    eta += mdp.start_probabilities()[i] * values[mdp.start_states()[i]];
  }
  return eta;
}

}  // namespace

int64_t OracleWork(const TabularMdp& mdp) {
  int64_t outcomes = 0;
  const int A = mdp.num_actions();
  for (int s = 0; s < mdp.num_states(); ++s) {
    if (mdp.is_live(s)) outcomes += mdp.outcome_end((s + 1) * A - 1) - mdp.outcome_begin(s * A);
  }
  return outcomes * mdp.max_steps();
}

absl::StatusOr<OptimalSolution> SolveOptimal(const TabularMdp& mdp, const OracleOptions& options) {
  ERPO_RETURN_IF_ERROR(CheckWork(mdp, options));
  OptimalSolution solution;
  solution.greedy_actions.assign(mdp.num_states(), 0);
  const int A = mdp.num_actions();
  solution.q_values.assign(static_cast<size_t>(mdp.num_states()) * A, 0.0);
  solution.values = BackwardInduction(mdp, [&](int s, int t, auto& q) {
    double best = -std::numeric_limits<double>::infinity();
    int best_action = 0;
    for (int a = 0; a < A; ++a) {
      const double value = q(a);
      if (t == 0) solution.q_values[static_cast<size_t>(s) * A + a] = value;
      if (value > best) {
        best = value;
        best_action = a;
      }
    }
    if (t == 0) solution.greedy_actions[s] = best_action;
    return best;
  });
  solution.optimal_return = StartValue(mdp, solution.values);
  return solution;
}

absl::StatusOr<double> ExpectedReturn(const TabularMdp& mdp, const PolicyTable& policy,
                                      const OracleOptions& options) {
  ERPO_RETURN_IF_ERROR(policy.Validate(mdp.num_states(), mdp.num_actions()));
  ERPO_RETURN_IF_ERROR(CheckWork(mdp, options));
  const int A = mdp.num_actions();
  return StartValue(mdp, BackwardInduction(mdp, [&](int s, int, auto& q) {
                      const absl::Span<const double> pi = policy.row(s);
                      double v = 0.0;
                      for (int a = 0; a < A; ++a) {
                        if (pi[a] != 0.0) v += pi[a] * q(a);
                      }
                      return v;
                    }));
}

absl::StatusOr<double> ExpectedReturn(const TabularMdp& mdp, const std::vector<int>& actions,
                                      const OracleOptions& options) {
  if (static_cast<int>(actions.size()) != mdp.num_states()) {
    return absl::InvalidArgumentError(absl::StrCat("policy has ", actions.size(),
                                                   " states; the environment has ",
                                                   mdp.num_states()));
  }
  for (const int a : actions) {
    if (a < 0 || a >= mdp.num_actions()) {
      return absl::InvalidArgumentError(absl::StrCat("action ", a, " out of range [0, ",
                                                     mdp.num_actions(), ")"));
    }
  }
  ERPO_RETURN_IF_ERROR(CheckWork(mdp, options));
  return StartValue(mdp, BackwardInduction(mdp, [&](int s, int, auto& q) { return q(actions[s]); }));
}

}  // namespace erpo::envs
