#ifndef ERPO_ENVS_ORACLE_H_
#define ERPO_ENVS_ORACLE_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"

namespace erpo::envs {

// The oracle: exact finite-horizon answers for a known MDP, by backward induction over
// t = max_steps .. 0 with the true (time-dependent) rewards. Learners never call it; it is for
// evaluation. Cost: max_steps x (outcomes of live states), i.e. S x A x T x branching.

struct OracleOptions {
  // Refuse (ResourceExhausted) when max_steps x outcomes exceeds this. The default, about
  // 2 s on this project's 2-core machines, keeps catalogue listings and per-iteration
  // evaluation interactive; raise it for one-off exact answers on big maps.
  int64_t max_work = 2'000'000'000;
};

// The text of an --oracle-limit flag as OracleOptions::max_work: a number in [0, 9e18];
// INVALID_ARGUMENT naming the flag and the text otherwise.
absl::StatusOr<int64_t> ParseOracleLimit(absl::string_view text);

// The work (outcome evaluations) one backward induction over `mdp` costs.
int64_t OracleWork(const TabularMdp& mdp);

struct OptimalSolution {
  // eta*: the optimal expected return from the start distribution with the step cap.
  double optimal_return = 0.0;
  // V*_0: optimal value of each state with the whole step budget ahead.
  std::vector<double> values;
  // The stationary greedy policy: in each state the action maximising Q*_0 (lowest id on ties).
  // Finite-horizon optima are in general time-dependent; this is the one that is optimal with
  // the most time left, which is what a stationary tabular policy can represent.
  std::vector<int> greedy_actions;
  // Q*_0(s, a), row-major [states x actions] (0 for dead states): warm starts for learners.
  std::vector<double> q_values;
};

// The exact optimum. On a deterministic MDP with the grid families' goal rewards (continuing
// steps pay 0; episodes end with 0 or at goals paying constant + p * t, one p <= 0) it is a
// shortest-path problem, solved by Dijkstra in S x A x log S with no work limit, to the same
// values; otherwise, and where the cap binds, by backward induction (within options).
absl::StatusOr<OptimalSolution> SolveOptimal(const TabularMdp& mdp,
                                             const OracleOptions& options = {});
// Always by backward induction: the reference the shortest-path solution is checked against.
absl::StatusOr<OptimalSolution> SolveOptimalByInduction(const TabularMdp& mdp, const OracleOptions& options = {});

// The exact expected return (from the start distribution, with the step cap) of a stationary
// policy. Fails if the policy's shape differs from the MDP's.
absl::StatusOr<double> ExpectedReturn(const TabularMdp& mdp, const PolicyTable& policy,
                                      const OracleOptions& options = {});

// The same for a deterministic policy given as one action per state. On a deterministic MDP
// it follows each start's path (starts x T at most, no work limit), to the same value.
absl::StatusOr<double> ExpectedReturn(const TabularMdp& mdp, const std::vector<int>& actions,
                                      const OracleOptions& options = {});

// The measure every result reports, 1 at the optimum and below it for worse policies, for an
// optimum of either sign (docs/ALGORITHM.md, "Optimality"): eta / eta* when eta* > 0 (the
// paper's), eta* / eta when eta* < 0 (a cost ratio: a policy that costs twice the optimum's
// scores 0.5; eta <= eta* < 0). Undefined for eta* = 0: callers check (OptimalityDefined).
inline bool OptimalityDefined(double optimal_return) { return optimal_return != 0.0; }
inline double Optimality(double expected_return, double optimal_return) {
  return optimal_return > 0.0 ? expected_return / optimal_return : optimal_return / expected_return;
}

}  // namespace erpo::envs

#endif  // ERPO_ENVS_ORACLE_H_
