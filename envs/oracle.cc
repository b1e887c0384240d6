#include "envs/oracle.h"

#include <algorithm>
#include <limits>
#include <optional>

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
  if (mdp.deterministic() && mdp.certain()) {
    // Pair p's one outcome is transitions[p], of probability 1: the same sums as below (1 x v
    // is v, and 0 + v the first term), without the offsets and probabilities looked up: 1.5x
    // faster for a policy's return, 2.7x for the optimum (gridworld/100x100).
    for (int t = mdp.max_steps() - 1; t >= 0; --t) {
      for (size_t i = 0; i < rewards.size(); ++i) rewards[i] = mdp.reward_terms()[i].At(t + 1);
      const double* after = next.data();
      const double* reward = rewards.data();
      for (const int s : live) {
        const Transition* row = transitions + static_cast<size_t>(s) * A;
        auto q = [&](int a) {
          const Transition& o = row[a];
          return 0.0 + (reward[o.reward_id] + (o.terminal ? 0.0 : after[o.next_state]));
        };
        current[s] = state_value(s, t, q);
      }
      std::swap(next, current);
    }
    return next;
  }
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

// Every outcome certain and the only one of its pair.
bool DeterministicAndCertain(const TabularMdp& mdp) { return mdp.deterministic() && mdp.certain(); }

// The optimum of a deterministic MDP whose rewards have the goal shape every grid family has
// (GridWorld, FrozenLake without slip, Minigrid): continuing steps pay exactly 0, and an episode
// ends with 0 (holes, lava) or at a goal whose reward is `constant + p * t` with one p <= 0 for
// all goals and never negative within the cap. Then every return is 0 or a goal's reward, and
// V_t(s) = max(0, the best goal reward reachable from s, taken at step t + d): a shortest-path
// problem. Dijkstra over the reversed transition graph from the goal steps (d = 1), best reward
// first and shortest d on ties, costs S x A x log S instead of S x A x T. nullopt when the MDP
// has another shape, or when some state's best goal is further than the cap allows (the cap
// would then bind, and the induction decides). The values are the same doubles the induction
// computes (each is one RewardTerm::At, plus zeros): tests/envs/oracle_test.cc checks every
// catalogue level it applies to.
std::optional<OptimalSolution> ShortestPathOptimum(const TabularMdp& mdp) {
  if (!DeterministicAndCertain(mdp)) return std::nullopt;
  const int S = mdp.num_states();
  const int A = mdp.num_actions();
  const int T = mdp.max_steps();
  const auto terms = mdp.reward_terms();
  std::optional<double> goal_slope;
  for (int s = 0; s < S; ++s) {
    if (!mdp.is_live(s)) continue;
    for (int a = 0; a < A; ++a) {
      const Transition& o = mdp.transitions()[mdp.outcome_begin(s * A + a)];
      const RewardTerm& r = terms[o.reward_id];
      if (r == RewardTerm{}) continue;
      if (!o.terminal || r.per_step > 0.0 || r.At(T) < 0.0) return std::nullopt;
      if (goal_slope && *goal_slope != r.per_step) return std::nullopt;
      goal_slope = r.per_step;
    }
  }
  // Reversed continuing edges of live states, CSR by target.
  std::vector<int32_t> in_begin(static_cast<size_t>(S) + 1, 0);
  for (int s = 0; s < S; ++s) {
    if (!mdp.is_live(s)) continue;
    for (int a = 0; a < A; ++a) {
      const Transition& o = mdp.transitions()[mdp.outcome_begin(s * A + a)];
      if (!o.terminal) ++in_begin[o.next_state + 1];
    }
  }
  for (int s = 0; s < S; ++s) in_begin[s + 1] += in_begin[s];
  std::vector<int32_t> in_from(static_cast<size_t>(in_begin[S]));
  {
    std::vector<int32_t> fill(in_begin.begin(), in_begin.end() - 1);
    for (int s = 0; s < S; ++s) {
      if (!mdp.is_live(s)) continue;
      for (int a = 0; a < A; ++a) {
        const Transition& o = mdp.transitions()[mdp.outcome_begin(s * A + a)];
        if (!o.terminal && fill[o.next_state] < in_begin[o.next_state + 1]) in_from[fill[o.next_state]++] = s;
      }
    }
  }
  // Best (goal term, steps d) per state: the goal reward At(t + d) from time t.
  struct Label {
    int32_t term = -1;
    int32_t d = 0;
  };
  std::vector<Label> best(static_cast<size_t>(S));
  auto better = [&](const Label& x, const Label& y) {  // x beats y
    if (y.term < 0) return x.term >= 0;
    if (x.term < 0) return false;
    const double vx = terms[x.term].At(x.d);
    const double vy = terms[y.term].At(y.d);
    return vx > vy || (vx == vy && x.d < y.d);
  };
  struct Entry {
    Label label;
    int32_t state;
  };
  auto heap_less = [&](const Entry& x, const Entry& y) { return better(y.label, x.label); };
  std::vector<Entry> heap;
  for (int s = 0; s < S; ++s) {
    if (!mdp.is_live(s)) continue;
    for (int a = 0; a < A; ++a) {
      const Transition& o = mdp.transitions()[mdp.outcome_begin(s * A + a)];
      if (!o.terminal || terms[o.reward_id] == RewardTerm{}) continue;
      const Label goal{o.reward_id, 1};
      if (better(goal, best[s])) {
        best[s] = goal;
        heap.push_back({goal, s});
        std::push_heap(heap.begin(), heap.end(), heap_less);
      }
    }
  }
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), heap_less);
    const Entry e = heap.back();
    heap.pop_back();
    if (better(best[e.state], e.label)) continue;  // a stale entry
    if (e.label.d > T - 1) return std::nullopt;      // the cap binds somewhere: induction
    for (int32_t i = in_begin[e.state]; i < in_begin[e.state + 1]; ++i) {
      const Label via{e.label.term, e.label.d + 1};
      if (better(via, best[in_from[i]])) {
        best[in_from[i]] = via;
        heap.push_back({via, in_from[i]});
        std::push_heap(heap.begin(), heap.end(), heap_less);
      }
    }
  }
  // V_1, then Q_0 and V_0 exactly as the induction forms them: probability 1 times (reward +
  // the next state's value), the best action the lowest id of the largest.
  auto value_at = [&](int s, int t) {
    const Label& l = best[s];
    return l.term < 0 || !mdp.is_live(s) ? 0.0 : std::max(0.0, terms[l.term].At(t + l.d));
  };
  OptimalSolution solution;
  solution.values.assign(static_cast<size_t>(S), 0.0);
  solution.greedy_actions.assign(static_cast<size_t>(S), 0);
  solution.q_values.assign(static_cast<size_t>(S) * A, 0.0);
  for (int s = 0; s < S; ++s) {
    if (!mdp.is_live(s)) continue;
    double top = -std::numeric_limits<double>::infinity();
    for (int a = 0; a < A; ++a) {
      const Transition& o = mdp.transitions()[mdp.outcome_begin(s * A + a)];
      const double q = 1.0 * (terms[o.reward_id].At(1) + (o.terminal ? 0.0 : value_at(o.next_state, 1)));
      solution.q_values[static_cast<size_t>(s) * A + a] = q;
      if (q > top) {
        top = q;
        solution.greedy_actions[s] = a;
      }
    }
    solution.values[s] = top;
  }
  solution.optimal_return = StartValue(mdp, solution.values);
  return solution;
}

// The return of a deterministic policy on a deterministic MDP by following each start's path,
// summed from its end as the induction does (the same double).
double FollowPaths(const TabularMdp& mdp, const std::vector<int>& actions) {
  const int A = mdp.num_actions();
  std::vector<double> rewards;
  double eta = 0.0;
  for (size_t i = 0; i < mdp.start_states().size(); ++i) {
    rewards.clear();
    int s = mdp.start_states()[i];
    for (int step = 1; step <= mdp.max_steps() && mdp.is_live(s); ++step) {
      const Transition& o = mdp.transitions()[mdp.outcome_begin(s * A + actions[s])];
      rewards.push_back(mdp.reward_terms()[o.reward_id].At(step));
      if (o.terminal) break;
      s = o.next_state;
    }
    double value = 0.0;
    for (size_t k = rewards.size(); k-- > 0;) value = 1.0 * (rewards[k] + value);
    eta += mdp.start_probabilities()[i] * value;
  }
  return eta;
}

}  // namespace

absl::StatusOr<OptimalSolution> SolveOptimalByInduction(const TabularMdp& mdp, const OracleOptions& options) {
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

int64_t OracleWork(const TabularMdp& mdp) {
  int64_t outcomes = 0;
  const int A = mdp.num_actions();
  for (int s = 0; s < mdp.num_states(); ++s) {
    if (mdp.is_live(s)) outcomes += mdp.outcome_end((s + 1) * A - 1) - mdp.outcome_begin(s * A);
  }
  return outcomes * mdp.max_steps();
}

absl::StatusOr<OptimalSolution> SolveOptimal(const TabularMdp& mdp, const OracleOptions& options) {
  if (auto fast = ShortestPathOptimum(mdp)) return *std::move(fast);  // no work limit: S x A x log S
  return SolveOptimalByInduction(mdp, options);
}

absl::StatusOr<double> ExpectedReturn(const TabularMdp& mdp, const PolicyTable& policy,
                                      const OracleOptions& options) {
  ERPO_RETURN_IF_ERROR(policy.Validate(mdp.num_states(), mdp.num_actions()));
  if (DeterministicAndCertain(mdp)) {
    // A one-hot policy (a greedy one, a base's optimum) on a deterministic MDP: its paths.
    std::vector<int> actions(static_cast<size_t>(mdp.num_states()), 0);
    bool one_hot = true;
    for (int s = 0; s < mdp.num_states() && one_hot; ++s) {
      if (!mdp.is_live(s)) continue;
      const absl::Span<const double> row = policy.row(s);
      int ones = 0;
      for (int a = 0; a < mdp.num_actions(); ++a) {
        if (row[a] == 1.0) {
          actions[s] = a;
          ++ones;
        } else if (row[a] != 0.0) {
          one_hot = false;
        }
      }
      one_hot = one_hot && ones == 1;
    }
    if (one_hot) return FollowPaths(mdp, actions);
  }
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
  if (DeterministicAndCertain(mdp)) return FollowPaths(mdp, actions);  // starts x T at most
  ERPO_RETURN_IF_ERROR(CheckWork(mdp, options));
  return StartValue(mdp, BackwardInduction(mdp, [&](int s, int, auto& q) { return q(actions[s]); }));
}

}  // namespace erpo::envs
