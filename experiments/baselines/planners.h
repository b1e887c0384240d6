#ifndef ERPO_EXPERIMENTS_BASELINES_PLANNERS_H_
#define ERPO_EXPERIMENTS_BASELINES_PLANNERS_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "envs/environment.h"
#include "envs/tabular_mdp.h"

namespace erpo::baselines {

// Classical planners as baselines: A* and IDA* over the *intended* moves of an environment's
// layout, with unit step costs and an admissible, consistent heuristic, turned into a policy
// for the stochastic MDP by re-planning in every state the agent can reach.
//
// The search model, per family (search states are the MDP's state ids):
//   - FrozenLake, CliffWalking, GridWorld: a move goes to the neighbour in the action's
//     direction (FrozenLake's slip is ignored, as in the paper). Walls and the grid's edge
//     block (a blocked move is a no-op, never useful, so it is not a successor); holes and
//     cliffs are never entered. Goal: a goal cell. Heuristic: Manhattan distance to the
//     nearest goal cell.
//   - Minigrid: states (x, y, direction); turn left, turn right, forward (into floor or the
//     goal; walls block, lava is never entered). Heuristic: Manhattan distance to the nearest
//     goal, nothing for turns (admissible, if weak).
//   - Taxi: states (row, col, passenger, destination) with the map's walls and dividers, the
//     four moves, pickup at the passenger's depot and drop-off with the passenger aboard at a
//     depot (at the destination it is the goal). Heuristic: the Manhattan lengths of the legs
//     still to drive plus the pickup and drop-off actions still needed.
// Thread-compatible: every call uses its own scratch.

enum class Planner { kAStar, kIdaStar };

struct PlanOptions {
  // IDA* re-expands nodes in every iteration and, without a closed set, once per path to them;
  // on a big open map it can take exponentially long. One search stops with ResourceExhausted
  // when it has expanded this many nodes (over all its iterations). A* needs no budget: it
  // expands each search state at most once.
  int64_t max_nodes_per_search = 20'000'000;
};

struct PlanResult {
  // One action per MDP state: the first action of the plan from that state, for every state
  // the policy reaches; 0 for states never reached and for states with no plan.
  std::vector<int> actions;
  int64_t nodes_expanded = 0;  // over all searches (a node expanded = its successors generated)
  int searches = 0;            // states planned from
  // Actions in the shortest plan from the MDP's first start state; unset if there is none.
  std::optional<int> start_plan_length;
  int unplannable_states = 0;  // reached states from which no plan exists
};

// A shortest plan from one state.
struct SinglePlan {
  std::vector<int> actions;  // empty when the state is a goal or when there is no plan
  bool found = false;
  int64_t nodes_expanded = 0;
};

// The shortest plan (unit costs) from `state` to a goal under the search model above.
absl::StatusOr<SinglePlan> PlanFrom(const envs::Environment& env, Planner planner, int state,
                                    const PlanOptions& options = {});

// The planner's policy for executing in the (possibly stochastic) MDP. The paper notes that a
// planner must search again in states it did not plan for; here the policy is built by
// planning from every state the agent can reach under it: start from the MDP's start states;
// for each state taken from the queue, plan from it, use the plan's first action, and queue
// every next state of that action's outcomes in env.mdp. A state with no plan gets action 0
// (its outcomes are queued all the same, since the agent moves on from it). Evaluate the
// result exactly with envs::ExpectedReturn(env.mdp, result.actions).
// Errors: InvalidArgument for a layout that does not match the family, ResourceExhausted when
// an IDA* search exceeds options.max_nodes_per_search.
absl::StatusOr<PlanResult> PlanPolicy(const envs::Environment& env, Planner planner,
                                      const PlanOptions& options = {});

// The expected number of steps an episode lasts under the deterministic policy `actions`
// (until a terminal transition or the step cap), exactly, by propagating the state
// distribution forward. For a policy that reaches a goal in every episode this is the
// expected path length (the paper's GridWorld "path length"); under the paper's GridWorld
// rewards (0 a step, cap - t at a goal) it is then cap - ExpectedReturn. Cost: max_steps x
// the states carrying probability x branching.
absl::StatusOr<double> ExpectedEpisodeLength(const envs::TabularMdp& mdp,
                                             const std::vector<int>& actions);

}  // namespace erpo::baselines

#endif  // ERPO_EXPERIMENTS_BASELINES_PLANNERS_H_
