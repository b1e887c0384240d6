#include "envs/gridworld_generator.h"

#include <algorithm>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "envs/random.h"

namespace erpo::envs {
namespace {
enum Stream : uint64_t { kBaseWalls = 1, kGoals = 2, kShiftWalls = 3, kStarts = 4 };
}  // namespace

absl::StatusOr<GridMap> GenerateGridWorld(const GridWorldGenerator& params) {
  if (params.width < 2 || params.height < 2) {
    return absl::InvalidArgumentError("GridWorld width and height must be at least 2");
  }
  GridMap map;
  map.width = params.width;
  map.height = params.height;
  const int num_cells = map.width * map.height;
  map.cells.assign(num_cells, Cell::kFloor);

  CounterRng base_rng(StreamKey(params.seed, kBaseWalls));
  for (Cell& cell : map.cells) {
    if (base_rng.NextDouble() < params.obstacle_density) cell = Cell::kWall;
  }
  const int free_cells = map.CountCells(Cell::kFloor);
  if (params.num_goals > free_cells / 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "GridWorld has ", free_cells, " free cells; goals must be at most half of them, got ",
        params.num_goals));
  }
  CounterRng goal_rng(StreamKey(params.seed, kGoals));
  for (int placed = 0; placed < params.num_goals;) {
    const int cell = static_cast<int>(goal_rng.NextBelow(num_cells));
    if (map.cells[cell] == Cell::kFloor) {
      map.cells[cell] = Cell::kGoal;
      ++placed;
    }
  }
  GridMap shifted = map;
  CounterRng shift_rng(StreamKey(params.seed, kShiftWalls));
  for (Cell& cell : shifted.cells) {
    // One draw per cell whatever it holds, so cell k's draw is the same for every map.
    const double u = shift_rng.NextDouble();
    if (cell == Cell::kFloor && u < params.shift_density) cell = Cell::kWall;
  }

  const std::vector<bool> reaches = CellsReachingGoal(shifted);
  std::vector<int> candidates;
  for (int cell = 0; cell < num_cells; ++cell) {
    if (shifted.cells[cell] == Cell::kFloor && reaches[cell]) candidates.push_back(cell);
  }
  if (static_cast<int>(candidates.size()) < params.num_starts) {
    return absl::InvalidArgumentError(absl::StrCat(
        "GridWorld has only ", candidates.size(), " free cells that reach a goal after the shift; ",
        params.num_starts, " starts were asked for (lower the densities or the starts)"));
  }
  CounterRng start_rng(StreamKey(params.seed, kStarts));
  for (int i = 0; i < params.num_starts; ++i) {  // partial Fisher-Yates shuffle
    const int j = i + static_cast<int>(start_rng.NextBelow(candidates.size() - i));
    std::swap(candidates[i], candidates[j]);
  }
  std::vector<int> starts(candidates.begin(), candidates.begin() + params.num_starts);
  std::sort(starts.begin(), starts.end());

  GridMap& result = params.shifted ? shifted : map;
  result.starts = std::move(starts);
  return std::move(result);
}

}  // namespace erpo::envs
