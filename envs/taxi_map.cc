#include "envs/taxi_map.h"

#include <algorithm>
#include <deque>
#include <numeric>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "envs/grid_map.h"

namespace erpo::envs {
namespace {

constexpr char kDepotLetters[] = {'R', 'G', 'Y', 'B'};

absl::Status MapError(int line, int column, absl::string_view what) {
  return absl::InvalidArgumentError(
      absl::StrCat("line ", line, ", column ", column + 1, ": ", what));
}

// Cells reachable from `start` through open sides.
std::vector<bool> Reachable(const TaxiMap& map, int start) {
  std::vector<bool> seen(static_cast<size_t>(map.rows) * map.cols, false);
  std::deque<int> frontier = {start};
  seen[start] = true;
  while (!frontier.empty()) {
    const int cell = frontier.front();
    frontier.pop_front();
    const int r = cell / map.cols;
    const int c = cell % map.cols;
    auto visit = [&](int next) {
      if (!seen[next]) {
        seen[next] = true;
        frontier.push_back(next);
      }
    };
    if (c + 1 < map.cols && !map.wall_east[cell]) visit(cell + 1);
    if (c > 0 && !map.wall_east[cell - 1]) visit(cell - 1);
    if (r + 1 < map.rows && !map.wall_south[cell]) visit(cell + map.cols);
    if (r > 0 && !map.wall_south[cell - map.cols]) visit(cell - map.cols);
  }
  return seen;
}

}  // namespace

int TaxiMap::CountDividers() const {
  return std::accumulate(wall_east.begin(), wall_east.end(), 0) +
         std::accumulate(wall_south.begin(), wall_south.end(), 0);
}

TaxiMap GymnasiumTaxiMap() {
  constexpr absl::string_view kMap =
      "+---------+\n"
      "|R: | : :G|\n"
      "| : | : : |\n"
      "| : : : : |\n"
      "| | : | : |\n"
      "|Y| : |B: |\n"
      "+---------+\n";
  return *ParseTaxiMap(kMap);
}

absl::StatusOr<TaxiMap> ParseTaxiMap(absl::string_view text, int first_line, int max_side) {
  const auto [lines, first, last] = SplitMapLines(text);
  if (last - first < 3) {
    return absl::InvalidArgumentError(
        "taxi map needs a border line, at least one row of cells and a border line");
  }
  const int line0 = first_line + static_cast<int>(first);
  const absl::string_view top = lines[first];
  if (top.size() < 3 || top.size() % 2 == 0 || top.front() != '+' || top.back() != '+') {
    return MapError(line0, 0, "taxi map must start with a border line like +---------+ of odd "
                              "width");
  }
  const int width = static_cast<int>(top.size());
  TaxiMap map;
  map.cols = (width - 1) / 2;
  std::vector<absl::string_view> cell_rows;
  std::vector<int> cell_row_lines;
  std::vector<int> divider_after;  // line index of the divider below cell row i, or -1
  for (size_t i = first + 1; i + 1 < last; ++i) {
    const absl::string_view line = lines[i];
    const int line_number = first_line + static_cast<int>(i);
    if (static_cast<int>(line.size()) != width) {
      return MapError(line_number, std::min<int>(width, static_cast<int>(line.size())),
                      absl::StrCat("ragged rows: this line has ", line.size(),
                                   " characters, the border has ", width));
    }
    if (line.front() == '|') {
      cell_rows.push_back(line);
      cell_row_lines.push_back(line_number);
      divider_after.push_back(-1);
    } else if (line.front() == '+' && !cell_rows.empty() && divider_after.back() == -1) {
      divider_after.back() = static_cast<int>(i);
    } else {
      return MapError(line_number, 0,
                      "expected a row of cells starting with '|' or one divider line starting "
                      "with '+' between two rows");
    }
  }
  if (divider_after.empty() || divider_after.back() != -1) {
    return MapError(first_line + static_cast<int>(last) - 1, 0,
                    "a divider line cannot come right before the bottom border");
  }
  map.rows = static_cast<int>(cell_rows.size());
  if (map.rows > max_side || map.cols > max_side) {
    return MapError(line0, 0, absl::StrCat("taxi map is ", map.cols, " wide and ", map.rows,
                                           " high; the limit is ", max_side, " a side"));
  }
  const absl::string_view bottom = lines[last - 1];
  if (bottom.size() != top.size() || bottom.front() != '+' || bottom.back() != '+') {
    return MapError(first_line + static_cast<int>(last) - 1, 0,
                    "taxi map must end with a border line as wide as the first");
  }
  map.wall_east.assign(static_cast<size_t>(map.rows) * map.cols, 0);
  map.wall_south.assign(static_cast<size_t>(map.rows) * map.cols, 0);
  std::array<int, 4> depot_count{};
  for (int r = 0; r < map.rows; ++r) {
    const absl::string_view line = cell_rows[r];
    if (line.back() != '|') {
      return MapError(cell_row_lines[r], width - 1, "a row of cells must end with '|'");
    }
    for (int c = 0; c < map.cols; ++c) {
      const char letter = line[2 * c + 1];
      const int cell = r * map.cols + c;
      if (letter != ' ') {
        const char* found = std::find(std::begin(kDepotLetters), std::end(kDepotLetters), letter);
        if (found == std::end(kDepotLetters)) {
          return MapError(cell_row_lines[r], 2 * c + 1,
                          absl::StrCat("unknown letter '", std::string(1, letter),
                                       "' in a taxi map; cells are ' ' or a depot R, G, Y, B"));
        }
        const int depot = static_cast<int>(found - std::begin(kDepotLetters));
        if (++depot_count[depot] > 1) {
          return MapError(cell_row_lines[r], 2 * c + 1,
                          absl::StrCat("depot ", std::string(1, letter), " appears twice"));
        }
        map.depots[depot] = cell;
      }
      if (c + 1 < map.cols) {
        const char side = line[2 * c + 2];
        if (side != ':' && side != '|') {
          return MapError(cell_row_lines[r], 2 * c + 2,
                          absl::StrCat("unknown letter '", std::string(1, side),
                                       "' between cells; use ':' (open) or '|' (wall)"));
        }
        map.wall_east[cell] = side == '|';
      }
    }
    if (divider_after[r] >= 0) {
      const absl::string_view divider = lines[divider_after[r]];
      const int line_number = first_line + divider_after[r];
      for (int col = 0; col < width; ++col) {
        const char ch = divider[col];
        const bool ok = col % 2 == 1 ? (ch == '-' || ch == ' ') : (ch == '+' || ch == '-' || ch == ' ');
        if (!ok) {
          return MapError(line_number, col,
                          absl::StrCat("unknown letter '", std::string(1, ch),
                                       "' in a divider line; use '-' (wall) or ' ' (open) under "
                                       "cells and '+' between them"));
        }
        if (col % 2 == 1) map.wall_south[r * map.cols + col / 2] = ch == '-';
      }
    }
  }
  for (int d = 0; d < 4; ++d) {
    if (depot_count[d] == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "no depot ", std::string(1, kDepotLetters[d]),
          " in the taxi map; it needs the four depots R, G, Y and B (start and goal cells)"));
    }
  }
  const std::vector<bool> reach = Reachable(map, map.depots[0]);
  for (int d = 1; d < 4; ++d) {
    if (!reach[map.depots[d]]) {
      const int cell = map.depots[d];
      return MapError(cell_row_lines[cell / map.cols], 2 * (cell % map.cols) + 1,
                      absl::StrCat("goal unreachable: depot ", std::string(1, kDepotLetters[d]),
                                   " cannot be reached from depot R through the dividers"));
    }
  }
  return map;
}

std::string PrintTaxiMap(const TaxiMap& map) {
  const int width = 2 * map.cols + 1;
  const std::string border = absl::StrCat("+", std::string(width - 2, '-'), "+\n");
  std::string text = border;
  for (int r = 0; r < map.rows; ++r) {
    std::string line(width, ' ');
    line.front() = '|';
    line.back() = '|';
    bool has_divider = false;
    std::string divider(width, ' ');
    for (int c = 0; c < map.cols; ++c) {
      const int cell = r * map.cols + c;
      for (int d = 0; d < 4; ++d) {
        if (map.depots[d] == cell) line[2 * c + 1] = kDepotLetters[d];
      }
      if (c + 1 < map.cols) line[2 * c + 2] = map.wall_east[cell] ? '|' : ':';
      if (r + 1 < map.rows && map.wall_south[cell]) {
        divider[2 * c + 1] = '-';
        has_divider = true;
      }
    }
    absl::StrAppend(&text, line, "\n");
    if (has_divider) {
      for (int col = 0; col < width; col += 2) divider[col] = '+';
      absl::StrAppend(&text, divider, "\n");
    }
  }
  absl::StrAppend(&text, border);
  return text;
}

}  // namespace erpo::envs
