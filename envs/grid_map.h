#ifndef ERPO_ENVS_GRID_MAP_H_
#define ERPO_ENVS_GRID_MAP_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace erpo::envs {

// What occupies a cell of a grid map. Holes (FrozenLake) and lava (Minigrid) are the same
// thing to the dynamics: entering one ends the episode without reward.
enum class Cell : uint8_t { kFloor, kWall, kHole, kCliff, kGoal };

// A rectangular grid map, the parsed form of a map text. Cells are row-major (index
// y * width + x, y growing downwards as in Gymnasium and Minigrid); start cells are floor.
// Thread-compatible value type.
struct GridMap {
  int width = 0;
  int height = 0;
  std::vector<Cell> cells;
  std::vector<int> starts;  // cell indices, in reading order
  int start_direction = 0;  // Minigrid only: 0 east, 1 south, 2 west, 3 north

  int index(int x, int y) const { return y * width + x; }
  Cell at(int x, int y) const { return cells[index(x, y)]; }
  int CountCells(Cell kind) const;
  friend bool operator==(const GridMap&, const GridMap&) = default;
};

// How a map text is written.
//   kFrozenLake: Gymnasium's letters S (start), F (frozen), H (hole), G (goal).
//   kGrid:       '.' floor, '#' wall, 'L' lava, 'C' cliff, 'G' goal, 'S' start, and for
//                Minigrid the agent facing '>' east, 'v' south, '<' west, '^' north.
enum class MapDialect { kFrozenLake, kGrid };

// What a family accepts in a map. The parser refuses anything else with the line and column.
struct MapRules {
  MapDialect dialect = MapDialect::kGrid;
  std::string family_name = "grid";  // for error messages
  bool allow_walls = true;
  bool allow_holes = true;
  bool allow_cliffs = false;
  bool directional_start = false;  // Minigrid: the start is one of > v < ^
  int min_starts = 1;
  int max_starts = 1;
  // Size limit: protects every process that builds tables from a map it was sent.
  int max_side = 2048;
  int64_t max_cells = int64_t{1} << 22;
  // Line number of the map's first row in its file, so errors point into the file.
  int first_line = 1;
};

// A map text's lines, trailing whitespace and '\r' removed, and [first, last): the lines left
// after dropping blank lines at either end. Both map dialects (grid and Taxi) start here.
struct MapLines {
  std::vector<absl::string_view> lines;
  size_t first = 0;
  size_t last = 0;
};
MapLines SplitMapLines(absl::string_view text);

// Parses a map text. Trailing whitespace and '\r' on a line, and blank lines before and after
// the map, are ignored. Errors say "line L, column C: <what is wrong>" for an unknown letter,
// ragged rows, a goal unreachable from a start, a map over the size limit, and say what is
// missing for no start or no goal.
absl::StatusOr<GridMap> ParseGridMap(absl::string_view text, const MapRules& rules);

// The map text of `map` in the rules' dialect, one row a line, each ending in '\n'.
// ParseGridMap of it with the same rules gives `map` back.
std::string PrintGridMap(const GridMap& map, const MapRules& rules);

// For every cell, whether some goal can be reached from it by moves between orthogonal
// neighbours through floor cells (holes, lava, cliffs and walls block). Goals count as reaching.
std::vector<bool> CellsReachingGoal(const GridMap& map);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_GRID_MAP_H_
