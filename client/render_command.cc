#include "client/render_command.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <optional>
#include <utility>
#include <variant>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "base/command_line.h"
#include "envs/environment_loader.h"
#include "client/exit_codes.h"
#include "client/policy_files.h"
#include "core/job_setup.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "base/status_macros.h"
#include "nlohmann/json.hpp"

namespace erpo::client {
namespace {

const std::vector<base::FlagSpec>& RenderFlags() {
  static const auto* flags = new std::vector<base::FlagSpec>{
      {"env", "LEVEL|FILE", "environment to draw: a catalogue name or an environment spec file"},
      {"policy", "FILE", "draw this policy file's greedy actions (.json, .csv or .npy)"},
      {"base", "LEVEL|FILE", "draw this environment's exact optimum (oracle) instead"},
      {"color", "auto|always|never",
       "ANSI colours for holes, lava, cliffs and goals (default auto: when stdout is a terminal)"},
      {"taxi-passenger", "R|G|Y|B|taxi",
       "Taxi: draw the states with the passenger at this depot or in the taxi (default R)"},
      {"taxi-destination", "R|G|Y|B",
       "Taxi: draw the states with this destination (default the first of R, G, Y, B that is "
       "not the passenger's depot: G)"},
      {"minigrid-facing", "any|east|south|west|north",
       "Minigrid: draw the heading from this facing only (default any: the heading most facings "
       "lead to)"},
      {"oracle-limit", "N", "skip the exact return above N outcome evaluations (default 2e9)"},
      {"format", "text|json|svg",
       "the map as text lines, one JSON object, or an SVG picture for a browser (default text)"},
      {"output", "text|json|svg", "the same as --format (the spelling of the other commands)"},
      {"out", "FILE",
       "write to FILE (-o FILE) instead of standard output; the file appears whole or not at all"},
      {"help", "", "show this help"},
  };
  return *flags;
}

constexpr char kUsage[] =
    "erpo render --env LEVEL|FILE (--policy FILE | --base LEVEL|FILE) [--color auto|always|never] "
    "[--format text|json|svg] [-o FILE]";
constexpr char kSummary[] =
    "Prints an environment's map with a policy's greedy action in every free cell as an arrow\n"
    "(walls #, holes H, lava L, cliffs C, goals G as in the map text), then the policy's exact\n"
    "expected return and optimality (oracle). Minigrid cells show the heading the policy moves\n"
    "forward in after its turns (· if it never does); Taxi shows one (passenger, destination)\n"
    "pair, P pickup, D dropoff. --format svg draws the same as a picture: coloured cells,\n"
    "arrow shapes, a title with the return and a legend. docs/CLI.md has the rules.";

constexpr char kDepotLetters[] = "RGYB";
constexpr int kInTaxi = 4;  // Gymnasium's passenger location "in the taxi"

// Arrows by compass direction, in Minigrid's order: 0 east, 1 south, 2 west, 3 north.
constexpr std::array<const char*, 4> kArrows = {"→", "↓", "←", "↑"};
constexpr char kNoHeading[] = "·";
// Compass direction (index into kArrows) of each move action.
constexpr std::array<int, 4> kFrozenLakeHeadings = {2, 1, 0, 3};    // Left, Down, Right, Up
constexpr std::array<int, 4> kCliffWalkingHeadings = {3, 0, 1, 2};  // Up, Right, Down, Left
constexpr std::array<int, 4> kTaxiHeadings = {1, 3, 0, 2};          // South, North, East, West

constexpr char kColorHole[] = "\x1b[31m";   // red: holes and lava end the episode
constexpr char kColorCliff[] = "\x1b[35m";  // magenta: cliffs send the agent back
constexpr char kColorGoal[] = "\x1b[32m";   // green
constexpr char kColorReset[] = "\x1b[0m";

std::string Colored(char letter, const char* color, bool enabled) {
  if (!enabled) return std::string(1, letter);
  return absl::StrCat(color, std::string(1, letter), kColorReset);
}

absl::Status CheckActions(const envs::TabularMdp& mdp, absl::Span<const int> actions) {
  if (static_cast<int64_t>(actions.size()) != mdp.num_states()) {
    return absl::InvalidArgumentError(absl::StrCat("greedy actions cover ", actions.size(),
                                                   " states; the environment has ",
                                                   mdp.num_states()));
  }
  for (size_t s = 0; s < actions.size(); ++s) {
    if (actions[s] < 0 || actions[s] >= mdp.num_actions()) {
      return absl::InvalidArgumentError(absl::StrCat("greedy action of state ", s, " is ",
                                                     actions[s], "; actions are 0..",
                                                     mdp.num_actions() - 1));
    }
  }
  return absl::OkStatus();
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
      if (family == envs::Family::kMinigrid) {
        const std::optional<int> heading =
            MinigridCellHeading(actions, map.width, x, y, options.minigrid_facing);
        row += heading ? kArrows[static_cast<size_t>(*heading)] : kNoHeading;
      } else {
        const auto& headings =
            family == envs::Family::kCliffWalking ? kCliffWalkingHeadings : kFrozenLakeHeadings;
        const int action = actions[static_cast<size_t>(map.index(x, y))];
        row += kArrows[static_cast<size_t>(headings[static_cast<size_t>(action)])];
      }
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
      const int state =
          envs::TaxiState(r, c, options.taxi_passenger, options.taxi_destination, map.cols);
      const int action = actions[static_cast<size_t>(state)];
      if (action == envs::taxi_action::kPickup) {
        line += 'P';
      } else if (action == envs::taxi_action::kDropoff) {
        line += 'D';
      } else {
        line += kArrows[static_cast<size_t>(kTaxiHeadings[static_cast<size_t>(action)])];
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

std::string CellName(const envs::TaxiMap& map, int cell) {
  return absl::StrFormat("row %d, col %d", cell / map.cols, cell % map.cols);
}

// What a Taxi or Minigrid picture shows, for the header and the JSON's "view".
std::string ViewDescription(const envs::Environment& env, const RenderOptions& options) {
  if (const auto* taxi = std::get_if<envs::TaxiMap>(&env.layout)) {
    const auto depot = [&](int d) {
      return absl::StrCat(std::string(1, kDepotLetters[d]), " (",
                          CellName(*taxi, taxi->depots[static_cast<size_t>(d)]), ")");
    };
    const std::string passenger = options.taxi_passenger == kInTaxi
                                      ? std::string("in the taxi")
                                      : absl::StrCat("at ", depot(options.taxi_passenger));
    return absl::StrCat("passenger ", passenger, ", destination ", depot(options.taxi_destination),
                        "; arrows move, P pickup, D dropoff");
  }
  if (env.spec.family == envs::Family::kMinigrid) {
    static constexpr std::array<const char*, 4> kFacingNames = {"east", "south", "west", "north"};
    return absl::StrCat(
        "arrow: the heading the greedy policy moves forward in after its turns, facing ",
        options.minigrid_facing ? kFacingNames[static_cast<size_t>(*options.minigrid_facing)]
                                : "any way (the most common)",
        "; · never moves forward");
  }
  return "";
}

// Taxi's dividers and its outer wall: thick enough to read as walls next to the grid lines.
double TaxiDividerWidth(int cell) { return std::max(3.0, cell / 10.0); }

// ---- The SVG picture (RenderGreedyMapSvg) ----

// Cell colours: dark for what blocks or ends an episode, light where the agent walks, so the
// picture also reads in greyscale print.
constexpr char kSvgFloor[] = "#f4f1e8";
constexpr char kSvgWall[] = "#4b4f58";
constexpr char kSvgHole[] = "#2f5d9e";  // FrozenLake: open water
constexpr char kSvgLava[] = "#e0542c";
constexpr char kSvgCliff[] = "#8e4b8c";
constexpr char kSvgGoal[] = "#4caf50";
constexpr char kSvgStart[] = "#f0a202";  // outline of start cells, on top of the floor
constexpr char kSvgInk[] = "#1d1d1f";    // arrows, letters, Taxi's dividers
constexpr char kSvgGridLine[] = "#cdc8ba";
constexpr char kSvgPassenger[] = "#d9462b";
// Taxi's depot tints in R, G, Y, B order, after the colours of Gymnasium's own picture.
constexpr std::array<const char*, 4> kSvgDepotFill = {"#f6c9c4", "#cbe8c8", "#f6ebaa", "#c8d8f2"};

constexpr int kSvgMargin = 16;
constexpr int kSvgTargetSide = 800;  // px of the map's longer side: fits a laptop screen
constexpr int kSvgMaxCell = 48;      // small maps: readable, not poster-sized
constexpr int kSvgMinArrowCell = 6;  // below this an arrow is a speck; 100x100 maps get 8 px
constexpr double kSvgTitleFont = 15;
constexpr double kSvgTextFont = 12;  // further title lines and the legend
constexpr double kSvgLineHeight = 1.45;
// Estimated advance of a sans-serif glyph per px of font size, to make room for the text
// (the SVG cannot measure it); generous so text does not run off the canvas.
constexpr double kSvgCharWidth = 0.56;
constexpr double kSvgSwatch = 12;

// Coordinates with at most two decimals, trailing zeros dropped: small files, exact enough.
std::string SvgNum(double v) {
  std::string s = absl::StrFormat("%.2f", v);
  while (s.back() == '0') s.pop_back();
  if (s.back() == '.') s.pop_back();
  if (s == "-0") s = "0";
  return s;
}

std::string XmlEscape(absl::string_view text) {
  std::string escaped;
  escaped.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&':
        escaped += "&amp;";
        break;
      case '<':
        escaped += "&lt;";
        break;
      case '>':
        escaped += "&gt;";
        break;
      case '"':
        escaped += "&quot;";
        break;
      case '\'':
        escaped += "&apos;";
        break;
      default:
        escaped += c;
    }
  }
  return escaped;
}

// Characters (UTF-8 code points) of `text`, for the width estimate.
size_t CodePoints(absl::string_view text) {
  return static_cast<size_t>(std::count_if(text.begin(), text.end(), [](char c) {
    return (static_cast<unsigned char>(c) & 0xC0) != 0x80;
  }));
}

double TextWidth(absl::string_view text, double font) {
  return static_cast<double>(CodePoints(text)) * font * kSvgCharWidth;
}

// An arrow (shaft and head, a closed path) centred on (0, 0) and `size` px long, pointing in
// compass `direction` (0 east, 1 south, 2 west, 3 north).
std::string ArrowPath(int direction, double size) {
  // Pointing east, in units of the size; each quarter turn is clockwise on screen (y down).
  static constexpr std::array<std::pair<double, double>, 7> kEast = {{{-0.47, -0.1},
                                                                      {0.05, -0.1},
                                                                      {0.05, -0.3},
                                                                      {0.5, 0},
                                                                      {0.05, 0.3},
                                                                      {0.05, 0.1},
                                                                      {-0.47, 0.1}}};
  std::string d;
  for (size_t i = 0; i < kEast.size(); ++i) {
    auto [x, y] = kEast[i];
    for (int turn = 0; turn < direction; ++turn) x = -std::exchange(y, x);
    absl::StrAppend(&d, i == 0 ? "M" : "L", SvgNum(x * size), ",", SvgNum(y * size));
  }
  return d + "Z";
}

void AppendRect(std::string* svg, double x, double y, double w, double h, absl::string_view fill,
                absl::string_view css_class, absl::string_view extra = "") {
  absl::StrAppend(svg, "<rect", css_class.empty() ? "" : absl::StrCat(" class=\"", css_class, "\""),
                  " x=\"", SvgNum(x), "\" y=\"", SvgNum(y), "\" width=\"", SvgNum(w),
                  "\" height=\"", SvgNum(h), "\" fill=\"", fill, "\"", extra, "/>\n");
}

void AppendText(std::string* svg, absl::string_view css_class, double x, double y, double font,
                absl::string_view text, absl::string_view attributes) {
  absl::StrAppend(svg, "<text", css_class.empty() ? "" : absl::StrCat(" class=\"", css_class, "\""),
                  " x=\"", SvgNum(x), "\" y=\"", SvgNum(y), "\" font-size=\"", SvgNum(font), "\"",
                  attributes, ">", XmlEscape(text), "</text>\n");
}

// A letter centred in the cell whose top-left corner is (x, y).
void AppendCellLetter(std::string* svg, double x, double y, double cell, absl::string_view letter,
                      absl::string_view css_class) {
  const double font = cell * 0.5;
  // dy: SVG 1.1 has no portable vertical centring; a cap height is about 0.7 em.
  AppendText(svg, css_class, x + cell / 2, y + cell / 2 + font * 0.35, font, letter,
             absl::StrCat(" text-anchor=\"middle\" font-weight=\"bold\" fill=\"", kSvgInk, "\""));
}

void AppendArrow(std::string* svg, double x, double y, double cell, int direction) {
  static constexpr std::array<const char*, 4> kIds = {"arrow-e", "arrow-s", "arrow-w", "arrow-n"};
  absl::StrAppend(svg, "<use class=\"arrow\" xlink:href=\"#", kIds[static_cast<size_t>(direction)],
                  "\" x=\"", SvgNum(x + cell / 2), "\" y=\"", SvgNum(y + cell / 2), "\"/>\n");
}

// What one legend entry draws in front of its label.
struct LegendItem {
  enum class Mark { kSwatch, kOutline, kDashedOutline, kArrow, kDot, kLine, kLetter };
  Mark mark = Mark::kSwatch;
  std::string color;  // swatch fill, outline or line colour; the letter for kLetter
  std::string label;
};

// The grid of a GridMap family; returns the legend entries for what it drew.
std::vector<LegendItem> AppendGridCells(std::string* svg, const envs::Environment& env,
                                        const envs::GridMap& map, absl::Span<const int> actions,
                                        const RenderOptions& options, int cell, bool arrows) {
  const envs::Family family = env.spec.family;
  const bool frozen_lake = family == envs::Family::kFrozenLake;
  const double c = cell;
  // Cells in a crisp-edged group: anti-aliased edges of neighbouring squares leave seams.
  absl::StrAppend(svg, "<g shape-rendering=\"crispEdges\">\n");
  AppendRect(svg, 0, 0, map.width * c, map.height * c, kSvgFloor, "floor");
  // Grid lines under the cells, so walls stay solid; below 12 px a cell they would turn the
  // floor into a grey texture, and the arrows already mark the cells.
  if (cell >= 12) {
    std::string d;
    for (int x = 1; x < map.width; ++x)
      absl::StrAppend(&d, "M", x * cell, " 0V", map.height * cell);
    for (int y = 1; y < map.height; ++y)
      absl::StrAppend(&d, "M0 ", y * cell, "H", map.width * cell);
    absl::StrAppend(svg, "<path class=\"grid\" d=\"", d, "\" stroke=\"", kSvgGridLine,
                    "\" stroke-width=\"", cell >= 24 ? "1" : "0.5", "\" fill=\"none\"/>\n");
  }
  std::array<bool, 5> seen{};
  for (int y = 0; y < map.height; ++y) {
    for (int x = 0; x < map.width; ++x) {
      const envs::Cell kind = map.at(x, y);
      seen[static_cast<size_t>(kind)] = true;
      switch (kind) {
        case envs::Cell::kFloor:
          break;
        case envs::Cell::kWall:
          AppendRect(svg, x * c, y * c, c, c, kSvgWall, "wall");
          break;
        case envs::Cell::kHole:
          AppendRect(svg, x * c, y * c, c, c, frozen_lake ? kSvgHole : kSvgLava,
                     frozen_lake ? "hole" : "lava");
          break;
        case envs::Cell::kCliff:
          AppendRect(svg, x * c, y * c, c, c, kSvgCliff, "cliff");
          break;
        case envs::Cell::kGoal:
          AppendRect(svg, x * c, y * c, c, c, kSvgGoal, "goal");
          break;
      }
    }
  }
  absl::StrAppend(svg, "</g>\n");
  const double start_stroke = std::max(1.0, c / 10);
  for (int start : map.starts) {
    const int x = start % map.width;
    const int y = start / map.width;
    AppendRect(
        svg, x * c + start_stroke / 2, y * c + start_stroke / 2, c - start_stroke, c - start_stroke,
        "none", "start",
        absl::StrCat(" stroke=\"", kSvgStart, "\" stroke-width=\"", SvgNum(start_stroke), "\""));
  }
  bool any_stay = false;
  if (arrows) {
    for (int y = 0; y < map.height; ++y) {
      for (int x = 0; x < map.width; ++x) {
        if (map.at(x, y) != envs::Cell::kFloor) continue;
        if (family == envs::Family::kMinigrid) {
          const std::optional<int> heading =
              MinigridCellHeading(actions, map.width, x, y, options.minigrid_facing);
          if (heading) {
            AppendArrow(svg, x * c, y * c, c, *heading);
          } else {
            any_stay = true;
            absl::StrAppend(svg, "<circle class=\"stay\" cx=\"", SvgNum(x * c + c / 2), "\" cy=\"",
                            SvgNum(y * c + c / 2), "\" r=\"", SvgNum(c * 0.14), "\" fill=\"",
                            kSvgInk, "\"/>\n");
          }
        } else {
          const auto& headings =
              family == envs::Family::kCliffWalking ? kCliffWalkingHeadings : kFrozenLakeHeadings;
          const int action = actions[static_cast<size_t>(map.index(x, y))];
          AppendArrow(svg, x * c, y * c, c, headings[static_cast<size_t>(action)]);
        }
      }
    }
  }

  using Mark = LegendItem::Mark;
  std::vector<LegendItem> legend = {{Mark::kSwatch, kSvgFloor, frozen_lake ? "frozen" : "floor"}};
  if (seen[static_cast<size_t>(envs::Cell::kWall)])
    legend.push_back({Mark::kSwatch, kSvgWall, "wall"});
  if (seen[static_cast<size_t>(envs::Cell::kHole)]) {
    legend.push_back(frozen_lake ? LegendItem{Mark::kSwatch, kSvgHole, "hole"}
                                 : LegendItem{Mark::kSwatch, kSvgLava, "lava"});
  }
  if (seen[static_cast<size_t>(envs::Cell::kCliff)]) {
    legend.push_back({Mark::kSwatch, kSvgCliff, "cliff"});
  }
  legend.push_back({Mark::kSwatch, kSvgGoal, "goal"});
  legend.push_back({Mark::kOutline, kSvgStart, map.starts.size() > 1 ? "starts" : "start"});
  if (arrows) {
    legend.push_back(
        {Mark::kArrow, kSvgInk,
         family == envs::Family::kMinigrid ? "heading after the policy's turns" : "greedy action"});
    if (any_stay) legend.push_back({Mark::kDot, kSvgInk, "never moves forward"});
  }
  return legend;
}

std::vector<LegendItem> AppendTaxiCells(std::string* svg, const envs::TaxiMap& map,
                                        absl::Span<const int> actions, const RenderOptions& options,
                                        int cell, bool arrows) {
  const double c = cell;
  absl::StrAppend(svg, "<g shape-rendering=\"crispEdges\">\n");  // as AppendGridCells
  AppendRect(svg, 0, 0, map.cols * c, map.rows * c, kSvgFloor, "floor");
  for (int d = 0; d < 4; ++d) {
    const int depot = map.depots[static_cast<size_t>(d)];
    AppendRect(svg, (depot % map.cols) * c, (depot / map.cols) * c, c, c,
               kSvgDepotFill[static_cast<size_t>(d)], "depot");
  }
  absl::StrAppend(svg, "</g>\n");
  std::string grid, dividers;
  for (int r = 0; r < map.rows; ++r) {
    for (int col = 0; col < map.cols; ++col) {
      const size_t i = static_cast<size_t>(r * map.cols + col);
      if (col + 1 < map.cols) {
        absl::StrAppend(map.wall_east[i] ? &dividers : &grid, "M", (col + 1) * cell, " ", r * cell,
                        "v", cell);
      }
      if (r + 1 < map.rows) {
        absl::StrAppend(map.wall_south[i] ? &dividers : &grid, "M", col * cell, " ", (r + 1) * cell,
                        "h", cell);
      }
    }
  }
  const double divider_width = TaxiDividerWidth(cell);
  if (!grid.empty()) {
    absl::StrAppend(svg, "<path class=\"grid\" d=\"", grid, "\" stroke=\"", kSvgGridLine,
                    "\" stroke-width=\"1\" stroke-dasharray=\"3,3\" fill=\"none\"/>\n");
  }
  if (!dividers.empty()) {
    absl::StrAppend(svg, "<path class=\"divider\" d=\"", dividers, "\" stroke=\"", kSvgInk,
                    "\" stroke-width=\"", SvgNum(divider_width),
                    "\" stroke-linecap=\"square\" fill=\"none\"/>\n");
  }
  for (int d = 0; d < 4; ++d) {
    const int depot = map.depots[static_cast<size_t>(d)];
    const double x = (depot % map.cols) * c;
    const double y = (depot / map.cols) * c;
    AppendText(svg, "depot-label", x + c * 0.1, y + c * 0.3, c * 0.26,
               std::string(1, kDepotLetters[d]),
               absl::StrCat(" font-weight=\"bold\" fill=\"", kSvgInk, "\""));
    if (d == options.taxi_destination) {
      const double inset = c * 0.06;
      AppendRect(svg, x + inset, y + inset, c - 2 * inset, c - 2 * inset, "none", "destination",
                 absl::StrCat(" stroke=\"", kSvgInk, "\" stroke-width=\"", SvgNum(c / 24 + 1),
                              "\" stroke-dasharray=\"", SvgNum(c / 8), ",", SvgNum(c / 12), "\""));
    }
    if (d == options.taxi_passenger) {
      absl::StrAppend(svg, "<circle class=\"passenger\" cx=\"", SvgNum(x + c * 0.8), "\" cy=\"",
                      SvgNum(y + c * 0.2), "\" r=\"", SvgNum(c * 0.1), "\" fill=\"", kSvgPassenger,
                      "\"/>\n");
    }
  }
  if (arrows) {
    for (int r = 0; r < map.rows; ++r) {
      for (int col = 0; col < map.cols; ++col) {
        const int state =
            envs::TaxiState(r, col, options.taxi_passenger, options.taxi_destination, map.cols);
        const int action = actions[static_cast<size_t>(state)];
        if (action == envs::taxi_action::kPickup) {
          AppendCellLetter(svg, col * c, r * c, c, "P", "action");
        } else if (action == envs::taxi_action::kDropoff) {
          AppendCellLetter(svg, col * c, r * c, c, "D", "action");
        } else {
          AppendArrow(svg, col * c, r * c, c, kTaxiHeadings[static_cast<size_t>(action)]);
        }
      }
    }
  }
  using Mark = LegendItem::Mark;
  std::vector<LegendItem> legend = {{Mark::kSwatch, kSvgFloor, "road"},
                                    {Mark::kSwatch, kSvgDepotFill[0], "depot R G Y B"},
                                    {Mark::kLine, kSvgInk, "divider"},
                                    {Mark::kDashedOutline, kSvgInk, "destination"}};
  if (options.taxi_passenger != kInTaxi) {
    legend.push_back({Mark::kDot, kSvgPassenger, "passenger waiting"});
  }
  if (arrows) {
    legend.push_back({Mark::kArrow, kSvgInk, "move"});
    legend.push_back({Mark::kLetter, "P", "pickup"});
    legend.push_back({Mark::kLetter, "D", "dropoff"});
  }
  return legend;
}

// The legend's width in px of one entry.
double LegendItemWidth(const LegendItem& item) {
  return kSvgSwatch + 5 + TextWidth(item.label, kSvgTextFont) + 16;
}

void AppendLegendItem(std::string* svg, const LegendItem& item, double x, double y) {
  using Mark = LegendItem::Mark;
  const double s = kSvgSwatch;
  switch (item.mark) {
    case Mark::kSwatch:
      AppendRect(svg, x, y, s, s, item.color, "", " stroke=\"#8a8a8a\" stroke-width=\"0.5\"");
      break;
    case Mark::kOutline:
    case Mark::kDashedOutline:
      AppendRect(
          svg, x + 1, y + 1, s - 2, s - 2, kSvgFloor, "",
          absl::StrCat(" stroke=\"", item.color, "\" stroke-width=\"2\"",
                       item.mark == Mark::kDashedOutline ? " stroke-dasharray=\"3,2\"" : ""));
      break;
    case Mark::kArrow:
      absl::StrAppend(svg, "<use class=\"legend-arrow\" xlink:href=\"#legend-arrow\" x=\"",
                      SvgNum(x + s / 2), "\" y=\"", SvgNum(y + s / 2), "\"/>\n");
      break;
    case Mark::kDot:
      absl::StrAppend(svg, "<circle cx=\"", SvgNum(x + s / 2), "\" cy=\"", SvgNum(y + s / 2),
                      "\" r=\"3\" fill=\"", item.color, "\"/>\n");
      break;
    case Mark::kLine:
      absl::StrAppend(svg, "<path d=\"M", SvgNum(x), " ", SvgNum(y + s / 2), "h", SvgNum(s),
                      "\" stroke=\"", item.color, "\" stroke-width=\"3\"/>\n");
      break;
    case Mark::kLetter:
      AppendText(svg, "", x + s / 2, y + s - 1.5, kSvgTextFont, item.color,
                 " text-anchor=\"middle\" font-weight=\"bold\"");
      break;
  }
  AppendText(svg, "", x + s + 5, y + s - 2, kSvgTextFont, item.label, "");
}

std::optional<int> ParseDepot(const std::string& value, bool allow_taxi) {
  for (int d = 0; d < 4; ++d) {
    if (value == std::string(1, kDepotLetters[d])) return d;
  }
  if (allow_taxi && value == "taxi") return kInTaxi;
  return std::nullopt;
}

std::optional<int> ParseFacing(const std::string& value) {
  static constexpr std::array<const char*, 4> kNames = {"east", "south", "west", "north"};
  for (int d = 0; d < 4; ++d) {
    if (value == kNames[static_cast<size_t>(d)]) return d;
  }
  return std::nullopt;
}

// Writes `bytes` to a temporary file next to `path` and renames it over `path`, so a reader
// never sees half a picture and a failed run leaves no file behind.
absl::Status WriteFileWhole(const std::string& path, const std::string& bytes) {
  const std::string temp = absl::StrCat(path, ".tmp.", getpid());
  {
    std::ofstream file(temp, std::ios::binary | std::ios::trunc);
    if (!file) {
      return absl::UnavailableError(
          absl::StrCat("cannot write ", path, ": ", std::strerror(errno)));
    }
    file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    file.close();
    if (!file) {
      std::remove(temp.c_str());
      return absl::UnavailableError(absl::StrCat("cannot write ", path, " (disk full?)"));
    }
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    std::remove(temp.c_str());
    return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", reason));
  }
  return absl::OkStatus();
}

nlohmann::json OptionalJson(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

}  // namespace

std::optional<int> MinigridForwardHeading(absl::Span<const int> greedy_actions, int width, int x,
                                          int y, int facing) {
  int direction = facing;
  constexpr int kMaxTurns = 3;  // a fourth turn would only face a direction already tried
  for (int turns = 0; turns <= kMaxTurns; ++turns) {
    const int action =
        greedy_actions[static_cast<size_t>(envs::MinigridState(x, y, direction, width))];
    if (action == envs::minigrid_action::kForward) return direction;
    direction =
        action == envs::minigrid_action::kTurnLeft ? (direction + 3) % 4 : (direction + 1) % 4;
  }
  return std::nullopt;
}

std::optional<int> MinigridCellHeading(absl::Span<const int> greedy_actions, int width, int x,
                                       int y, std::optional<int> facing) {
  if (facing) return MinigridForwardHeading(greedy_actions, width, x, y, *facing);
  std::array<int, 4> votes{};
  for (int d = 0; d < 4; ++d) {
    if (auto heading = MinigridForwardHeading(greedy_actions, width, x, y, d)) {
      ++votes[static_cast<size_t>(*heading)];
    }
  }
  std::optional<int> best;
  for (int d = 0; d < 4; ++d) {
    if (votes[static_cast<size_t>(d)] > 0 &&
        (!best || votes[static_cast<size_t>(d)] > votes[static_cast<size_t>(*best)])) {
      best = d;
    }
  }
  return best;
}

namespace {

// What both renderers refuse: actions that do not fit env.mdp, a facing that is no direction, a
// Taxi view with no live states.
absl::Status CheckRenderInput(const envs::Environment& env, absl::Span<const int> greedy_actions,
                              const RenderOptions& options) {
  ERPO_RETURN_IF_ERROR(CheckActions(env.mdp, greedy_actions));
  if (options.minigrid_facing && (*options.minigrid_facing < 0 || *options.minigrid_facing > 3)) {
    return absl::InvalidArgumentError(
        absl::StrCat("Minigrid facing ", *options.minigrid_facing, " is not a direction 0..3"));
  }
  if (std::holds_alternative<envs::TaxiMap>(env.layout)) {
    if (options.taxi_passenger < 0 || options.taxi_passenger > kInTaxi ||
        options.taxi_destination < 0 || options.taxi_destination > 3) {
      return absl::InvalidArgumentError("Taxi view: passenger must be 0..4 and destination 0..3");
    }
    if (options.taxi_passenger == options.taxi_destination) {
      return absl::InvalidArgumentError(
          absl::StrCat("Taxi view: the passenger waits at its destination ",
                       std::string(1, kDepotLetters[options.taxi_destination]),
                       " (already delivered); choose another destination"));
    }
  }
  return absl::OkStatus();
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

absl::StatusOr<std::string> RenderGreedyMapSvg(const envs::Environment& env,
                                               absl::Span<const int> greedy_actions,
                                               const RenderOptions& options,
                                               const std::string& title) {
  ERPO_RETURN_IF_ERROR(CheckRenderInput(env, greedy_actions, options));
  const auto* taxi = std::get_if<envs::TaxiMap>(&env.layout);
  const auto* grid = std::get_if<envs::GridMap>(&env.layout);
  const int cols = taxi ? taxi->cols : grid->width;
  const int rows = taxi ? taxi->rows : grid->height;
  const int cell = std::clamp(kSvgTargetSide / std::max(cols, rows), 1, kSvgMaxCell);
  const bool arrows = cell >= kSvgMinArrowCell;

  std::vector<std::string> lines = absl::StrSplit(title, '\n', absl::SkipEmpty());
  if (!arrows) {
    lines.push_back(absl::StrFormat(
        "cells of %d px are too small for arrows: the map only (the text output has them)", cell));
  }
  std::string map_body;
  const std::vector<LegendItem> legend =
      taxi ? AppendTaxiCells(&map_body, *taxi, greedy_actions, options, cell, arrows)
           : AppendGridCells(&map_body, env, *grid, greedy_actions, options, cell, arrows);

  // Layout, top to bottom: title lines, the map, the legend (wrapped into rows).
  const double map_width = static_cast<double>(cols) * cell;
  const double map_height = static_cast<double>(rows) * cell;
  double content_width = map_width;
  double title_height = 0;
  for (size_t i = 0; i < lines.size(); ++i) {
    const double font = i == 0 ? kSvgTitleFont : kSvgTextFont;
    title_height += font * kSvgLineHeight;
    content_width = std::max(content_width, TextWidth(lines[i], font));
  }
  for (const LegendItem& item : legend) {
    content_width = std::max(content_width, LegendItemWidth(item));
  }
  constexpr double kGap = 10;                        // between the title, the map and the legend
  constexpr double kLegendRow = 18;                  // px per legend row
  std::vector<std::pair<double, double>> legend_at;  // top-left of each entry's mark
  double legend_x = 0;
  int legend_rows = 1;
  for (const LegendItem& item : legend) {
    const double w = LegendItemWidth(item);
    if (legend_x > 0 && legend_x + w > content_width) {
      ++legend_rows;
      legend_x = 0;
    }
    legend_at.emplace_back(legend_x, (legend_rows - 1) * kLegendRow);
    legend_x += w;
  }
  const double map_top = kSvgMargin + title_height + kGap;
  const double legend_top = map_top + map_height + kGap + 4;
  const double width = std::ceil(content_width + 2 * kSvgMargin);
  const double height = std::ceil(legend_top + legend_rows * kLegendRow + kSvgMargin - 6);

  std::string svg;
  svg.reserve(map_body.size() + 4096);
  absl::StrAppend(&svg, "<svg xmlns=\"http://www.w3.org/2000/svg\" ",
                  "xmlns:xlink=\"http://www.w3.org/1999/xlink\" version=\"1.1\" width=\"",
                  SvgNum(width), "\" height=\"", SvgNum(height), "\" viewBox=\"0 0 ", SvgNum(width),
                  " ", SvgNum(height), "\" font-family=\"sans-serif\">\n");
  if (!lines.empty()) absl::StrAppend(&svg, "<title>", XmlEscape(lines[0]), "</title>\n");
  // One arrow shape per direction, drawn by reference: a 100x100 map stays well under 1 MB.
  static constexpr std::array<const char*, 4> kArrowIds = {"arrow-e", "arrow-s", "arrow-w",
                                                           "arrow-n"};
  constexpr double kArrowLength = 0.72;  // of a cell: room around it for the grid lines
  absl::StrAppend(&svg, "<defs>\n");
  for (int d = 0; d < 4; ++d) {
    absl::StrAppend(&svg, "<path id=\"", kArrowIds[static_cast<size_t>(d)], "\" d=\"",
                    ArrowPath(d, cell * kArrowLength), "\" fill=\"", kSvgInk, "\"/>\n");
  }
  absl::StrAppend(&svg, "<path id=\"legend-arrow\" d=\"", ArrowPath(0, kSvgSwatch), "\" fill=\"",
                  kSvgInk, "\"/>\n</defs>\n");
  AppendRect(&svg, 0, 0, width, height, "#ffffff", "background");
  double baseline = kSvgMargin;
  for (size_t i = 0; i < lines.size(); ++i) {
    const double font = i == 0 ? kSvgTitleFont : kSvgTextFont;
    baseline += font * (i == 0 ? 1.0 : kSvgLineHeight);
    AppendText(&svg, "title", kSvgMargin, baseline, font, lines[i],
               absl::StrCat(i == 0 ? " font-weight=\"bold\"" : "", " fill=\"", kSvgInk, "\""));
  }
  absl::StrAppend(&svg, "<g class=\"map\" transform=\"translate(", kSvgMargin, ",", SvgNum(map_top),
                  ")\">\n", map_body);
  AppendRect(&svg, 0, 0, map_width, map_height, "none", "border",
             absl::StrCat(" stroke=\"", kSvgInk, "\" stroke-width=\"",
                          SvgNum(taxi ? TaxiDividerWidth(cell) : 1.5), "\""));
  absl::StrAppend(&svg, "</g>\n<g class=\"legend\" transform=\"translate(", kSvgMargin, ",",
                  SvgNum(legend_top), ")\">\n");
  for (size_t i = 0; i < legend.size(); ++i) {
    AppendLegendItem(&svg, legend[i], legend_at[i].first, legend_at[i].second);
  }
  absl::StrAppend(&svg, "</g>\n</svg>\n");
  return svg;
}

int RunRenderCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
                     bool stdout_is_terminal) {
  // -o is the one short flag (as in erpo policy get); CommandLine knows long flags only.
  std::vector<std::string> long_args = args;
  for (std::string& a : long_args) {
    if (a == "--") break;
    if (a == "-o") a = "--out";
  }
  auto line = base::CommandLine::Parse("render", long_args, RenderFlags());
  if (!line.ok()) {
    err << "erpo render: " << line.status().message() << "\n";
    return kExitUsage;
  }
  if (line->Has("help")) {
    out << base::FormatHelp(kUsage, kSummary, RenderFlags());
    return kExitOk;
  }
  auto usage_error = [&](const std::string& message) {
    err << "erpo render: " << message << " (see erpo render --help)\n";
    return kExitUsage;
  };
  auto failure = [&](absl::string_view message) {
    err << "erpo render: " << message << "\n";
    return kExitFailure;
  };
  if (!line->positional().empty())
    return usage_error("unexpected argument '" + line->positional()[0] + "'");
  if (!line->Has("env"))
    return usage_error("--env LEVEL|FILE is required (see erpo envs for the catalogue)");
  if (line->Has("policy") == line->Has("base")) {
    return usage_error("give exactly one of --policy FILE and --base LEVEL|FILE");
  }
  const std::optional<std::string> format_flag = line->Get("format");
  const std::optional<std::string> output_flag = line->Get("output");
  if (format_flag && output_flag && *format_flag != *output_flag) {
    return usage_error("--format " + *format_flag + " and --output " + *output_flag +
                       " disagree; give one");
  }
  const std::string output = format_flag.value_or(output_flag.value_or("text"));
  if (output != "text" && output != "json" && output != "svg") {
    return usage_error("--format must be text, json or svg; got '" + output + "'");
  }
  const std::optional<std::string> out_file = line->Get("out");
  if (out_file && out_file->empty()) return usage_error("-o needs a file name");
  const std::string color = line->Get("color").value_or("auto");
  if (color != "auto" && color != "always" && color != "never") {
    return usage_error("--color must be auto, always or never; got '" + color + "'");
  }
  envs::OracleOptions oracle;
  if (auto limit = line->Get("oracle-limit")) {
    double value = 0;
    if (!absl::SimpleAtod(*limit, &value) || !(value >= 0) || value > 9e18) {
      return usage_error("--oracle-limit must be a non-negative number; got '" + *limit + "'");
    }
    oracle.max_work = static_cast<int64_t>(value);
  }
  RenderOptions options;
  options.color =
      output == "text" && (color == "always" || (color == "auto" && stdout_is_terminal));
  std::optional<int> passenger, destination;
  if (auto p = line->Get("taxi-passenger")) {
    passenger = ParseDepot(*p, /*allow_taxi=*/true);
    if (!passenger)
      return usage_error("--taxi-passenger must be R, G, Y, B or taxi; got '" + *p + "'");
  }
  if (auto d = line->Get("taxi-destination")) {
    destination = ParseDepot(*d, /*allow_taxi=*/false);
    if (!destination)
      return usage_error("--taxi-destination must be R, G, Y or B; got '" + *d + "'");
  }
  options.taxi_passenger = passenger.value_or(0);
  options.taxi_destination = destination.value_or(options.taxi_passenger == 0 ? 1 : 0);
  if (options.taxi_passenger == options.taxi_destination) {
    return usage_error(
        "the passenger cannot wait at its destination; give different --taxi-passenger and "
        "--taxi-destination");
  }
  if (auto f = line->Get("minigrid-facing"); f && *f != "any") {
    options.minigrid_facing = ParseFacing(*f);
    if (!options.minigrid_facing) {
      return usage_error("--minigrid-facing must be any, east, south, west or north; got '" + *f +
                         "'");
    }
  }

  const std::string env_name = *line->Get("env");
  auto env = envs::LoadEnvironment(env_name);
  if (!env.ok()) return failure(env.status().message());
  const envs::TabularMdp& mdp = (*env)->mdp;
  const envs::Family family = (*env)->spec.family;
  if (family != envs::Family::kTaxi && (passenger || destination)) {
    return usage_error("--taxi-passenger and --taxi-destination apply to Taxi environments only");
  }
  if (family != envs::Family::kMinigrid && line->Has("minigrid-facing")) {
    return usage_error("--minigrid-facing applies to Minigrid environments only");
  }

  // The policy: a file's table as given (its return is the stochastic policy's), or the base's
  // deterministic greedy optimum.
  envs::PolicyTable policy;
  std::string label;
  if (auto file = line->Get("policy")) {
    auto read = ReadPolicyFile(*file);
    if (!read.ok()) return failure(read.status().message());
    if (absl::Status st = read->Validate(mdp.num_states(), mdp.num_actions()); !st.ok()) {
      return failure(absl::StrCat(*file, ": ", st.message(), " (", envs::FamilyName(family), " ",
                                  env_name, ": [states, actions])"));
    }
    policy = *std::move(read);
    label = *file;
  } else {
    const std::string base = *line->Get("base");
    auto base_env = envs::LoadEnvironment(base);
    if (!base_env.ok()) return failure(base_env.status().message());
    auto optimum = core::BaseOptimum(**base_env, base, mdp, oracle);
    if (!optimum.ok()) return failure(optimum.status().message());
    policy = envs::PolicyTable::Deterministic(mdp.num_actions(), optimum->greedy_actions);
    label = absl::StrCat("optimum of ", base);
  }
  const std::vector<int> greedy_actions = policy.GreedyActions();
  auto rows = RenderGreedyMap(**env, greedy_actions, options);
  if (!rows.ok()) return failure(rows.status().message());

  std::optional<double> policy_return, optimal_return, optimality;
  std::string oracle_note;
  {
    // Scoped: the optimum's Q* (large on big maps) is not needed for the output.
    auto solution = envs::SolveOptimal(mdp, oracle);
    if (solution.ok()) {
      optimal_return = solution->optimal_return;
    } else if (solution.status().code() == absl::StatusCode::kResourceExhausted) {
      oracle_note = std::string(solution.status().message());
    } else {
      return failure(solution.status().message());
    }
  }
  if (optimal_return) {
    auto value = envs::ExpectedReturn(mdp, policy, oracle);
    if (!value.ok()) return failure(value.status().message());
    policy_return = *value;
    // eta / eta*, defined for eta* != 0 (as erpo envs reports it).
    if (*optimal_return != 0.0) optimality = envs::Optimality(*policy_return, *optimal_return);
  }

  const std::string view = ViewDescription(**env, options);
  std::string text;  // the whole output, for stdout or -o FILE
  if (output == "json") {
    nlohmann::json j = {{"env", env_name},
                        {"policy", label},
                        {"view", view.empty() ? nlohmann::json(nullptr) : nlohmann::json(view)},
                        {"rows", *rows},
                        {"return", OptionalJson(policy_return)},
                        {"optimal_return", OptionalJson(optimal_return)},
                        {"optimality", OptionalJson(optimality)},
                        {"oracle_note", oracle_note.empty() ? nlohmann::json(nullptr)
                                                            : nlohmann::json(oracle_note)}};
    text = j.dump() + "\n";
  } else {
    const std::string header = absl::StrCat(env_name, ": greedy actions of ", label);
    const std::string result =
        policy_return
            ? absl::StrFormat("return %.2f of optimal %.2f, optimality %s", *policy_return,
                              *optimal_return,
                              optimality ? absl::StrFormat("%.4f", *optimality) : std::string("-"))
            : absl::StrCat("return -, optimality -: ", oracle_note, " (raise --oracle-limit)");
    if (output == "svg") {
      // The result goes second: the one line everybody reads, right under the names.
      const std::string title =
          absl::StrCat(header, "\n", result, view.empty() ? "" : absl::StrCat("\n", view));
      auto svg = RenderGreedyMapSvg(**env, greedy_actions, options, title);
      if (!svg.ok()) return failure(svg.status().message());
      text = *std::move(svg);
    } else {
      text = absl::StrCat(header, "\n", view.empty() ? "" : absl::StrCat(view, "\n"));
      for (const std::string& row : *rows) absl::StrAppend(&text, row, "\n");
      absl::StrAppend(&text, result, "\n");
    }
  }
  if (out_file) {
    if (absl::Status st = WriteFileWhole(*out_file, text); !st.ok()) return failure(st.message());
  } else {
    out << text;
  }
  return kExitOk;
}

}  // namespace erpo::client
