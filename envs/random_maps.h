#ifndef ERPO_ENVS_RANDOM_MAPS_H_
#define ERPO_ENVS_RANDOM_MAPS_H_

// Held-out maps for evaluating ERPO on levels nobody tuned it on: random FrozenLake and
// GridWorld base maps, and a shift maker that turns a base into a shifted level by putting new
// holes (walls) where the base's optimal policy goes most. Everything is deterministic given
// the seed, on every machine (envs/random.h streams, no standard-library distributions).
// Free functions on values; safe to call concurrently.

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "envs/environment_spec.h"
#include "envs/oracle.h"
#include "envs/tabular_mdp.h"

namespace erpo::envs {

// Gymnasium's default `p` of generate_random_map.
inline constexpr double kGymnasiumFrozenProbability = 0.8;
// Sides accepted for random maps. At 256 the shift maker's oracle stays inside its default
// budget (GridWorld 256 x 256: 65,536 states x 4 actions x 5,120 steps = 1.3e9 outcome
// evaluations; FrozenLake: 3 outcomes a pair but a 500-step cap, 3.9e8).
inline constexpr int kMinRandomMapSize = 2;
inline constexpr int kMaxRandomMapSize = 256;

// A random size x size FrozenLake map under Gymnasium's generate_random_map rules: every cell
// is F with probability `frozen_probability` and H otherwise, the top-left cell is then S and
// the bottom-right G, and the whole board is drawn again until S reaches G through non-H cells
// moving between orthogonal neighbours. Board n (n = 0, 1, ...) draws cell i (reading order, S
// and G included) as draw i of the stream StreamKey(seed, 1, n). Returns the map text, one row
// a line, each row ending in '\n' (the form ParseEnvironmentSpec gives a map).
// INVALID_ARGUMENT for a size outside [2, 256] or a probability outside (0, 1];
// RESOURCE_EXHAUSTED when 2^28 cell draws (about a second) give no board with a path, which
// happens when the probability is well below what a board that size can be crossed with
// (site percolation on a large square grid needs about 0.59).
absl::StatusOr<std::string> GenerateFrozenLakeMap(int size, double frozen_probability,
                                                  uint64_t seed);

struct RandomFrozenLakeOptions {
  int size = 8;
  double frozen_probability = kGymnasiumFrozenProbability;
  uint64_t seed = 1;
};

// A FrozenLake spec around GenerateFrozenLakeMap: slippery, paper rewards and cap (500 steps),
// a description naming the size, probability and seed. Errors as GenerateFrozenLakeMap.
absl::StatusOr<EnvironmentSpec> RandomFrozenLakeSpec(const RandomFrozenLakeOptions& options);

struct RandomGridWorldOptions {
  int size = 16;                  // width and height
  double obstacle_density = 0.1;  // as the catalogue's GridWorlds
  int num_starts = 4;             // uniform start distribution over these cells
  int num_goals = 1;
  uint64_t seed = 1;
};

// A random size x size GridWorld base map from GenerateGridWorld (envs/gridworld_generator.h)
// with these parameters and shift_density 0 (so the starts are any free cells that reach a
// goal), written out as a map: the spec holds the map text, not the generator keys, so the
// shift maker can edit it and a held-out file stays the same map whatever becomes of the
// generator. The generator runs with `seed`; when that draw fails (too few free cells reach a
// goal, e.g. the goal is walled in) it runs again with StreamKey(seed, 3, n) for n = 1, 2, ...
// up to 1000 draws; the description names the generator seed used. Paper rewards and cap
// (20 x size steps), not slippery. INVALID_ARGUMENT for a size outside [2, 256], a density
// outside [0, 0.9], fewer than 1 start or goal, more starts and goals than cells, or 1000
// failed draws.
absl::StatusOr<EnvironmentSpec> RandomGridWorldSpec(const RandomGridWorldOptions& options);

// Expected number of decisions the agent makes in each state (the agent is in the state, the
// episode not over, a step still allowed) when it follows `actions` from the start
// distribution for at most max_steps steps: sum over t < max_steps of P(state at step t).
// Dead states get 0. Cost: max_steps x states. INVALID_ARGUMENT if `actions` does not have one
// action in range per state.
absl::StatusOr<std::vector<double>> ExpectedVisits(const TabularMdp& mdp,
                                                   const std::vector<int>& actions);

struct ShiftOptions {
  int new_obstacles = 1;  // k: holes (FrozenLake) or walls (GridWorld) to add
  uint64_t seed = 1;      // breaks ties between equally visited cells
  // What the shifted spec's `base:` names, e.g. the path the base spec is written to. Required:
  // a level without a base reads as a base map everywhere (erpo envs, compare).
  std::string base_name;
  OracleOptions oracle;
};

struct ShiftedSpec {
  EnvironmentSpec spec;  // the shifted level: the base's options, the new map, base: base_name
  std::vector<int> new_obstacle_cells;  // cell indices y * width + x, in the order placed
  OptimalSolution base_optimum;         // the base's exact optimum (oracle)
  std::vector<double> base_visits;      // ExpectedVisits of its greedy policy on the base
};

// The shifted level of `base` (FrozenLake or GridWorld; a generated GridWorld is taken as the
// map it generates): 1. solve the base exactly and take the greedy policy; 2. its expected
// visits per cell on the base (ExpectedVisits); 3. rank the cells it visits (visits > 0; never a
// start, goal, hole or wall) by visits rounded to multiples of 1e-9, most first, ties in the
// order of draw `cell` of the stream StreamKey(seed, 2), then reading order; 4. walk the ranking
// and turn each cell into a hole (FrozenLake) or wall (GridWorld) unless that would leave some
// start with no path to a goal, in which case leave it and take the next, until k are placed.
// The result keeps the base's options (rewards, cap, slip), has the new map and base_name as
// its `base:`. INVALID_ARGUMENT for another family, k < 1, an empty base_name or one with '#'
// or a line break; FAILED_PRECONDITION when fewer than k cells can be placed (the message says
// how many could); the oracle's RESOURCE_EXHAUSTED above options.oracle.max_work.
absl::StatusOr<ShiftedSpec> MakeShiftedSpec(const EnvironmentSpec& base,
                                            const ShiftOptions& options);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_RANDOM_MAPS_H_
