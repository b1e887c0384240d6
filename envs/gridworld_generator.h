#ifndef ERPO_ENVS_GRIDWORLD_GENERATOR_H_
#define ERPO_ENVS_GRIDWORLD_GENERATOR_H_

#include "absl/status/statusor.h"
#include "envs/environment_spec.h"
#include "envs/grid_map.h"

namespace erpo::envs {

// Generates the base or the shifted map of a random GridWorld (walls as obstacles, several goal
// cells, many start cells). The same parameters give the same maps on every machine:
//   1. base walls: each cell independently with probability obstacle_density (stream 1);
//   2. goals: num_goals distinct free cells (stream 2);
//   3. shift: each free non-goal cell of the base becomes a wall with probability
//      shift_density (stream 3), so the base does not depend on shift_density;
//   4. starts: num_starts distinct cells, free in the shifted map and able to reach a goal
//      there (hence in the base too), listed in reading order (stream 4).
// Fails when there are not enough free cells for the goals or starts.
absl::StatusOr<GridMap> GenerateGridWorld(const GridWorldGenerator& params);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_GRIDWORLD_GENERATOR_H_
