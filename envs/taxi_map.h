#ifndef ERPO_ENVS_TAXI_MAP_H_
#define ERPO_ENVS_TAXI_MAP_H_

#include <array>
#include <cstdint>
#include <string>
#include "absl/strings/string_view.h"
#include <vector>

#include "absl/status/statusor.h"

namespace erpo::envs {

// A Taxi map: a grid of cells, walls between neighbouring cells ("dividers" in the paper), and
// the four depots R, G, Y, B. Thread-compatible value type.
struct TaxiMap {
  int rows = 0;
  int cols = 0;
  std::vector<uint8_t> wall_east;   // wall between (r, c) and (r, c + 1); index r * cols + c
  std::vector<uint8_t> wall_south;  // wall between (r, c) and (r + 1, c); index r * cols + c
  std::array<int, 4> depots{};      // cell index r * cols + c of R, G, Y, B, in that order

  int CountDividers() const;
  friend bool operator==(const TaxiMap&, const TaxiMap&) = default;
};

// Gymnasium's Taxi map.
TaxiMap GymnasiumTaxiMap();

// Parses Gymnasium's map text, extended with optional horizontal dividers:
//
//   +---------+      border lines start with '+'
//   |R: | : :G|      a row of cells: cell letters at odd columns (' ', R, G, Y, B), between
//   | : | : : |      them ':' (open) or '|' (wall)
//   +-+ + + + +      optional divider line between two rows: '-' under a cell walls it off from
//   | : : : : |      the cell below; ' ' leaves it open; '+' at even columns
//   | | : | : |
//   |Y| : |B: |
//   +---------+
//
// Errors name the line and column: unknown letter, ragged rows, a depot missing or repeated,
// a depot unreachable from another, a map over the size limit (max_side cells a side).
absl::StatusOr<TaxiMap> ParseTaxiMap(absl::string_view text, int first_line = 1, int max_side = 32);

// The map text of `map` (with divider lines only where a row has one). ParseTaxiMap of it
// gives `map` back.
std::string PrintTaxiMap(const TaxiMap& map);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_TAXI_MAP_H_
