#include "envs/grid_map.h"

#include <algorithm>
#include <deque>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace erpo::envs {
namespace {

std::string Position(const MapRules& rules, int row, int column) {
  return absl::StrCat("line ", rules.first_line + row, ", column ", column + 1, ": ");
}

std::string LetterName(char c) {
  if (c >= 33 && c < 127) return absl::StrCat("'", std::string(1, c), "'");
  return absl::StrCat("byte 0x", absl::Hex(static_cast<unsigned char>(c), absl::kZeroPad2));
}

std::string AllowedLetters(const MapRules& rules) {
  if (rules.dialect == MapDialect::kFrozenLake) return "S start, F frozen, H hole, G goal";
  std::string allowed = "'.' floor";
  if (rules.allow_walls) absl::StrAppend(&allowed, ", '#' wall");
  if (rules.allow_holes) absl::StrAppend(&allowed, ", 'L' lava");
  if (rules.allow_cliffs) absl::StrAppend(&allowed, ", 'C' cliff");
  absl::StrAppend(&allowed, ", 'G' goal");
  absl::StrAppend(&allowed, rules.directional_start ? ", agent '>' 'v' '<' '^'" : ", 'S' start");
  return allowed;
}

// Decodes one letter. Returns false for a letter the rules do not allow.
bool DecodeLetter(char c, const MapRules& rules, Cell* cell, bool* is_start, int* direction) {
  *is_start = false;
  if (rules.dialect == MapDialect::kFrozenLake) {
    switch (c) {
      case 'S': *cell = Cell::kFloor; *is_start = true; return true;
      case 'F': *cell = Cell::kFloor; return true;
      case 'H': *cell = Cell::kHole; return true;
      case 'G': *cell = Cell::kGoal; return true;
      default: return false;
    }
  }
  switch (c) {
    case '.': *cell = Cell::kFloor; return true;
    case '#': *cell = Cell::kWall; return rules.allow_walls;
    case 'L': *cell = Cell::kHole; return rules.allow_holes;
    case 'C': *cell = Cell::kCliff; return rules.allow_cliffs;
    case 'G': *cell = Cell::kGoal; return true;
    case 'S': *cell = Cell::kFloor; *is_start = true; return !rules.directional_start;
    default: break;
  }
  static constexpr char kFacing[] = {'>', 'v', '<', '^'};
  for (int d = 0; d < 4; ++d) {
    if (c == kFacing[d]) {
      *cell = Cell::kFloor;
      *is_start = true;
      *direction = d;
      return rules.directional_start;
    }
  }
  return false;
}

}  // namespace

int GridMap::CountCells(Cell kind) const {
  return static_cast<int>(std::count(cells.begin(), cells.end(), kind));
}

std::vector<bool> CellsReachingGoal(const GridMap& map) {
  std::vector<bool> reaches(map.cells.size(), false);
  std::deque<int> frontier;
  for (size_t i = 0; i < map.cells.size(); ++i) {
    if (map.cells[i] == Cell::kGoal) {
      reaches[i] = true;
      frontier.push_back(static_cast<int>(i));
    }
  }
  constexpr int kDx[] = {1, 0, -1, 0};
  constexpr int kDy[] = {0, 1, 0, -1};
  while (!frontier.empty()) {
    const int cell = frontier.front();
    frontier.pop_front();
    const int x = cell % map.width;
    const int y = cell / map.width;
    for (int d = 0; d < 4; ++d) {
      const int nx = x + kDx[d];
      const int ny = y + kDy[d];
      if (nx < 0 || ny < 0 || nx >= map.width || ny >= map.height) continue;
      const int next = map.index(nx, ny);
      if (reaches[next] || map.cells[next] != Cell::kFloor) continue;
      reaches[next] = true;
      frontier.push_back(next);
    }
  }
  return reaches;
}

MapLines SplitMapLines(absl::string_view text) {
  MapLines result;
  result.lines = absl::StrSplit(text, '\n');
  for (absl::string_view& line : result.lines) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) {
      line.remove_suffix(1);
    }
  }
  const std::vector<absl::string_view>& lines = result.lines;
  result.last = lines.size();
  while (result.first < lines.size() && lines[result.first].empty()) ++result.first;
  while (result.last > result.first && lines[result.last - 1].empty()) --result.last;
  return result;
}

absl::StatusOr<GridMap> ParseGridMap(absl::string_view text, const MapRules& rules) {
  const auto [lines, first, last] = SplitMapLines(text);
  if (first == last) {
    return absl::InvalidArgumentError(absl::StrCat(rules.family_name, " map is empty"));
  }
  MapRules located = rules;
  located.first_line = rules.first_line + static_cast<int>(first);
  const int height = static_cast<int>(last - first);
  const int width = static_cast<int>(lines[first].size());
  if (height > rules.max_side || width > rules.max_side ||
      static_cast<int64_t>(width) * height > rules.max_cells) {
    return absl::InvalidArgumentError(absl::StrCat(
        Position(located, 0, 0), "map is ", width, " wide and ", height,
        " high; the limit is ", rules.max_side, " a side and ", rules.max_cells, " cells"));
  }

  GridMap map;
  map.width = width;
  map.height = height;
  map.cells.resize(static_cast<size_t>(width) * height);
  for (int y = 0; y < height; ++y) {
    const absl::string_view line = lines[first + y];
    if (static_cast<int>(line.size()) != width) {
      return absl::InvalidArgumentError(absl::StrCat(
          Position(located, y, std::min<int>(width, static_cast<int>(line.size()))),
          "ragged rows: this row has ", line.size(), " cells, the first row has ", width));
    }
    for (int x = 0; x < width; ++x) {
      Cell cell = Cell::kFloor;
      bool is_start = false;
      int direction = 0;
      if (!DecodeLetter(line[x], rules, &cell, &is_start, &direction)) {
        return absl::InvalidArgumentError(
            absl::StrCat(Position(located, y, x), "unknown letter ", LetterName(line[x]), " in a ",
                         rules.family_name, " map; allowed: ", AllowedLetters(rules)));
      }
      map.cells[map.index(x, y)] = cell;
      if (is_start) {
        if (static_cast<int>(map.starts.size()) == rules.max_starts) {
          return absl::InvalidArgumentError(absl::StrCat(
              Position(located, y, x), "too many start cells; a ", rules.family_name,
              " map has at most ", rules.max_starts));
        }
        map.starts.push_back(map.index(x, y));
        map.start_direction = direction;
      }
    }
  }
  if (static_cast<int>(map.starts.size()) < rules.min_starts) {
    return absl::InvalidArgumentError(absl::StrCat(
        "no start in the ", rules.family_name, " map: mark ",
        rules.min_starts == 1 ? "the start cell" : "start cells", " with ",
        rules.dialect == MapDialect::kFrozenLake ? "'S'"
        : rules.directional_start               ? "one of '>' 'v' '<' '^'"
                                                : "'S'"));
  }
  if (map.CountCells(Cell::kGoal) == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("no goal in the ", rules.family_name, " map: mark at least one cell 'G'"));
  }
  const std::vector<bool> reaches = CellsReachingGoal(map);
  for (const int start : map.starts) {
    if (!reaches[start]) {
      return absl::InvalidArgumentError(absl::StrCat(
          Position(located, start / width, start % width),
          "goal unreachable from this start: every path is blocked by walls, holes, lava or "
          "cliffs"));
    }
  }
  return map;
}

std::string PrintGridMap(const GridMap& map, const MapRules& rules) {
  const MapDialect dialect = rules.dialect;
  std::string text;
  text.reserve(static_cast<size_t>(map.width + 1) * map.height);
  std::vector<bool> is_start(map.cells.size(), false);
  for (const int s : map.starts) is_start[s] = true;
  static constexpr char kFacing[] = {'>', 'v', '<', '^'};
  for (int y = 0; y < map.height; ++y) {
    for (int x = 0; x < map.width; ++x) {
      const int i = map.index(x, y);
      char c = '?';
      if (is_start[i]) {
        c = rules.directional_start ? kFacing[map.start_direction & 3] : 'S';
      } else {
        switch (map.cells[i]) {
          case Cell::kFloor: c = dialect == MapDialect::kFrozenLake ? 'F' : '.'; break;
          case Cell::kWall: c = '#'; break;
          case Cell::kHole: c = dialect == MapDialect::kFrozenLake ? 'H' : 'L'; break;
          case Cell::kCliff: c = 'C'; break;
          case Cell::kGoal: c = 'G'; break;
        }
      }
      text.push_back(c);
    }
    text.push_back('\n');
  }
  return text;
}

}  // namespace erpo::envs
