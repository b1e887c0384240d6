#ifndef ERPO_CLIENT_RENDER_COMMAND_H_
#define ERPO_CLIENT_RENDER_COMMAND_H_

#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "envs/environment.h"

namespace erpo::client {

// What RenderGreedyMap draws besides the map. Plain value type.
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

// The same picture as RenderGreedyMap as one SVG 1.1 document (UTF-8, no XML declaration: it
// starts with "<svg"), for a browser. Pure: no I/O. `title` is drawn above the map, one line per
// '\n'-separated line (the first larger); the caller puts the environment, the policy and its
// return there. Cells are squares coloured by kind (floor, wall, hole, lava, cliff, goal; start
// cells outlined), sized so the map is about 800 px on its longer side (48 px a cell at most,
// 1 at least). Each free cell gets one <use class="arrow"> of an arrow shape (Minigrid: a
// <circle class="stay"> where the policy never moves forward); Taxi draws its dividers as thick
// lines, labels the depots R G Y B, marks the view's passenger and destination, and writes
// pickup and dropoff as the letters P and D. Below cells of 6 px the arrows would be specks and
// are left out (a line under the title says so). A legend below the map names what it shows.
// `options.color` is ignored (the picture always has colours). Fails as RenderGreedyMap does.
absl::StatusOr<std::string> RenderGreedyMapSvg(const envs::Environment& env,
                                               absl::Span<const int> greedy_actions,
                                               const RenderOptions& options,
                                               const std::string& title);

// `erpo render`: prints an environment's map with a policy's greedy action in each cell, and
// the policy's exact return and optimality. `stdout_is_terminal` decides `--color auto` (the
// caller passes isatty(1); tests pass false). Returns the exit code.
int RunRenderCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
                     bool stdout_is_terminal = false);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_RENDER_COMMAND_H_
