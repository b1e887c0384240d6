#ifndef ERPO_ENVS_ENVIRONMENT_H_
#define ERPO_ENVS_ENVIRONMENT_H_

#include <string>
#include <variant>
#include <vector>

#include "absl/status/statusor.h"
#include "envs/environment_spec.h"
#include "envs/grid_map.h"
#include "envs/tabular_mdp.h"
#include "envs/taxi_map.h"

namespace erpo::envs {

// Action ids of each family, as in Gymnasium and Minigrid.
namespace frozen_lake_action { enum : int { kLeft = 0, kDown = 1, kRight = 2, kUp = 3 }; }
namespace cliff_walking_action { enum : int { kUp = 0, kRight = 1, kDown = 2, kLeft = 3 }; }
namespace taxi_action {
enum : int { kSouth = 0, kNorth = 1, kEast = 2, kWest = 3, kPickup = 4, kDropoff = 5 };
}
namespace minigrid_action { enum : int { kTurnLeft = 0, kTurnRight = 1, kForward = 2 }; }

// Taxi's state id, as Gymnasium encodes it (passenger 4 = in the taxi).
constexpr int TaxiState(int taxi_row, int taxi_col, int passenger, int destination,
                        int num_cols = 5) {
  return ((taxi_row * num_cols + taxi_col) * 5 + passenger) * 4 + destination;
}
// Minigrid's tabular state id: (y * width + x) * 4 + direction (0 east, 1 south, 2 west,
// 3 north), over every cell of the grid including walls.
constexpr int MinigridState(int x, int y, int direction, int width) {
  return (y * width + x) * 4 + direction;
}

// The map rules of a family (what its map text may contain).
MapRules MapRulesFor(Family family);

// What a table environment has in place of a map: the names it gave its states and actions
// (each empty or one per state / action).
struct TableLayout {
  std::vector<std::string> state_names;
  std::vector<std::string> action_names;
};

// A built environment: its spec with defaults resolved, its layout (for printing and drawing)
// and its compiled MDP. Immutable after BuildEnvironment; safe for concurrent access.
struct Environment {
  EnvironmentSpec spec;
  std::variant<GridMap, TaxiMap, TableLayout> layout;
  TabularMdp mdp;

  // The map text of the layout in the family's dialect; empty for a table.
  std::string MapText() const;
  bool HasMap() const { return !std::holds_alternative<TableLayout>(layout); }
};

// Parses the map (or runs the GridWorld generator) and compiles the MDP. Errors say what is
// wrong with the spec or the map, with the line and column in the spec's text.
absl::StatusOr<Environment> BuildEnvironment(const EnvironmentSpec& spec);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_ENVIRONMENT_H_
