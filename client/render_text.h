#ifndef ERPO_CLIENT_RENDER_TEXT_H_
#define ERPO_CLIENT_RENDER_TEXT_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "client/render_map.h"
#include "envs/environment.h"

namespace erpo::client {

// The map of `env` with the greedy action of each free cell drawn in it, one string (UTF-8) per
// text row. Pure: no I/O. Letters as in the map text: '#' wall, 'H' hole (FrozenLake), 'L'
// lava, 'C' cliff, 'G' goal. Free cells, the start included, show an arrow (← ↓ → ↑):
//   FrozenLake, CliffWalking, GridWorld: the greedy action of the cell's state.
//   Minigrid: MinigridCellHeading; '·' when the policy never moves forward there.
//   Taxi: the map frame of Gymnasium's text with each cell the greedy action of the state
//         (cell, options.taxi_passenger, options.taxi_destination): an arrow for a move, 'P'
//         pickup, 'D' dropoff. Depot letters are replaced by the actions drawn on them.
// Fails when `greedy_actions` does not have one valid action per state of env.mdp, or for a
// Taxi view whose passenger and destination are the same depot (no such live state).
absl::StatusOr<std::vector<std::string>> RenderGreedyMap(const envs::Environment& env,
                                                         absl::Span<const int> greedy_actions,
                                                         const RenderOptions& options = {});

}  // namespace erpo::client

#endif  // ERPO_CLIENT_RENDER_TEXT_H_
