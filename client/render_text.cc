#include "client/render_text.h"

#include <array>
#include <optional>
#include <utility>
#include <variant>

#include "absl/strings/str_cat.h"
#include "base/status_macros.h"
#include "envs/grid_map.h"
#include "envs/taxi_map.h"

namespace erpo::client {
namespace {

// Arrows by compass direction, in Minigrid's order: 0 east, 1 south, 2 west, 3 north.
constexpr std::array<const char*, 4> kArrows = {"→", "↓", "←", "↑"};
constexpr char kNoHeading[] = "·";

constexpr char kColorHole[] = "\x1b[31m";   // red: holes and lava end the episode
constexpr char kColorCliff[] = "\x1b[35m";  // magenta: cliffs send the agent back
constexpr char kColorGoal[] = "\x1b[32m";   // green
constexpr char kColorReset[] = "\x1b[0m";

std::string Colored(char letter, const char* color, bool enabled) {
  if (!enabled) return std::string(1, letter);
  return absl::StrCat(color, std::string(1, letter), kColorReset);
}

std::vector<std::string> RenderGrid(const envs::Environment& env, const envs::GridMap& map,
                                    absl::Span<const int> actions, const RenderOptions& options) {
  const envs::Family family = env.spec.family;
  const bool frozen_lake = family == envs::Family::kFrozenLake;
  std::vector<std::string> rows;
  rows.reserve(static_cast<size_t>(map.height));
  for (int y = 0; y < map.height; ++y) {
    std::string row;
    row.reserve(static_cast<size_t>(map.width) * 3);  // arrows are 3 bytes of UTF-8
    for (int x = 0; x < map.width; ++x) {
      switch (map.at(x, y)) {
        case envs::Cell::kWall:
          row += '#';
          continue;
        case envs::Cell::kHole:
          row += Colored(frozen_lake ? 'H' : 'L', kColorHole, options.color);
          continue;
        case envs::Cell::kCliff:
          row += Colored('C', kColorCliff, options.color);
          continue;
        case envs::Cell::kGoal:
          row += Colored('G', kColorGoal, options.color);
          continue;
        case envs::Cell::kFloor:
          break;
      }
      const std::optional<int> heading = GridCellHeading(family, map, actions, x, y, options);
      row += heading ? kArrows[static_cast<size_t>(*heading)] : kNoHeading;
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

// Gymnasium's Taxi frame (as envs::PrintTaxiMap draws it) with actions in the cells.
std::vector<std::string> RenderTaxi(const envs::TaxiMap& map, absl::Span<const int> actions,
                                    const RenderOptions& options) {
  const std::string border =
      absl::StrCat("+", std::string(static_cast<size_t>(2 * map.cols - 1), '-'), "+");
  std::vector<std::string> rows = {border};
  for (int r = 0; r < map.rows; ++r) {
    std::string line = "|";
    std::string divider = "+";
    bool has_divider = false;
    for (int c = 0; c < map.cols; ++c) {
      const int cell = r * map.cols + c;
      const int action = TaxiCellAction(map, actions, r, c, options);
      if (action == envs::taxi_action::kPickup) {
        line += 'P';
      } else if (action == envs::taxi_action::kDropoff) {
        line += 'D';
      } else {
        line += kArrows[static_cast<size_t>(TaxiMoveHeading(action))];
      }
      line += c + 1 < map.cols ? (map.wall_east[static_cast<size_t>(cell)] ? '|' : ':') : '|';
      const bool wall_below = r + 1 < map.rows && map.wall_south[static_cast<size_t>(cell)];
      has_divider |= wall_below;
      divider += wall_below ? '-' : ' ';
      divider += '+';
    }
    rows.push_back(std::move(line));
    if (has_divider) rows.push_back(std::move(divider));
  }
  rows.push_back(border);
  return rows;
}

}  // namespace

absl::StatusOr<std::vector<std::string>> RenderGreedyMap(const envs::Environment& env,
                                                         absl::Span<const int> greedy_actions,
                                                         const RenderOptions& options) {
  ERPO_RETURN_IF_ERROR(CheckRenderInput(env, greedy_actions, options));
  if (const auto* taxi = std::get_if<envs::TaxiMap>(&env.layout)) {
    return RenderTaxi(*taxi, greedy_actions, options);
  }
  return RenderGrid(env, std::get<envs::GridMap>(env.layout), greedy_actions, options);
}

}  // namespace erpo::client
