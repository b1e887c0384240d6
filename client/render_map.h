#ifndef ERPO_CLIENT_RENDER_MAP_H_
#define ERPO_CLIENT_RENDER_MAP_H_

#include <optional>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/grid_map.h"
#include "envs/taxi_map.h"

// What the two pictures of a greedy map, the text one (render_text.h) and the SVG one
// (render_svg.h), share: the view they draw, what each cell shows and the checks of their
// input. Pure functions.

namespace erpo::client {

// Taxi's depots in Gymnasium's order (passenger locations and destinations 0-3).
inline constexpr char kTaxiDepotLetters[] = "RGYB";
inline constexpr int kPassengerInTaxi = 4;  // Gymnasium's passenger location "in the taxi"

// What RenderGreedyMap and RenderGreedyMapSvg draw besides the map. Plain value type.
struct RenderOptions {
  // Wrap holes, lava, cliffs and goals in ANSI colour codes (for a terminal only).
  bool color = false;
  // Taxi: the one (passenger, destination) pair whose states are drawn. Passenger 0-3 waits at
  // depot R, G, Y, B; 4 is in the taxi. Destination 0-3 is a depot other than the passenger's.
  int taxi_passenger = 0;
  int taxi_destination = 1;
  // Minigrid: draw each cell's heading for the agent facing this direction (0 east, 1 south,
  // 2 west, 3 north); unset: the heading most of the four facings lead to (see
  // MinigridCellHeading).
  std::optional<int> minigrid_facing;
};

// Minigrid: the direction the greedy policy moves forward in from cell (x, y) when the agent
// faces `facing`: follow the policy's turns (at most 3) until it chooses forward. Unset if it
// never does (it turns for ever, e.g. left-right-left). `greedy_actions` is one action per
// Minigrid state, (y * width + x) * 4 + direction.
std::optional<int> MinigridForwardHeading(absl::Span<const int> greedy_actions, int width, int x,
                                          int y, int facing);

// The heading drawn for a Minigrid cell: MinigridForwardHeading from `facing` if given, else
// the heading reached from the most of the four facings (ties: the lowest direction id); unset
// when no facing leads to a forward move.
std::optional<int> MinigridCellHeading(absl::Span<const int> greedy_actions, int width, int x,
                                       int y, std::optional<int> facing);

// The compass direction (0 east, 1 south, 2 west, 3 north) drawn in free cell (x, y) of a
// GridMap family: FrozenLake, CliffWalking, GridWorld the move of the cell's greedy action,
// Minigrid MinigridCellHeading (unset where the policy never moves forward).
std::optional<int> GridCellHeading(envs::Family family, const envs::GridMap& map,
                                   absl::Span<const int> greedy_actions, int x, int y,
                                   const RenderOptions& options);

// Taxi: the greedy action in cell (row, col) of the state with the view's passenger and
// destination.
int TaxiCellAction(const envs::TaxiMap& map, absl::Span<const int> greedy_actions, int row, int col,
                   const RenderOptions& options);

// Taxi: the compass direction of a move action (South, North, East or West).
int TaxiMoveHeading(int action);

// What both renderers refuse: actions that do not fit env.mdp, a facing that is no direction, a
// Taxi view with no live states.
absl::Status CheckRenderInput(const envs::Environment& env, absl::Span<const int> greedy_actions,
                              const RenderOptions& options);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_RENDER_MAP_H_
