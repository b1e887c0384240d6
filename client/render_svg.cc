#include "client/render_svg.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <utility>
#include <variant>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "base/status_macros.h"
#include "envs/grid_map.h"
#include "envs/taxi_map.h"

namespace erpo::client {
namespace {

// Taxi's dividers and its outer wall: thick enough to read as walls next to the grid lines.
double TaxiDividerWidth(int cell) { return std::max(3.0, cell / 10.0); }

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
        const std::optional<int> heading = GridCellHeading(family, map, actions, x, y, options);
        if (heading) {
          AppendArrow(svg, x * c, y * c, c, *heading);
        } else {
          any_stay = true;
          absl::StrAppend(svg, "<circle class=\"stay\" cx=\"", SvgNum(x * c + c / 2), "\" cy=\"",
                          SvgNum(y * c + c / 2), "\" r=\"", SvgNum(c * 0.14), "\" fill=\"", kSvgInk,
                          "\"/>\n");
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
               std::string(1, kTaxiDepotLetters[d]),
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
        const int action = TaxiCellAction(map, actions, r, col, options);
        if (action == envs::taxi_action::kPickup) {
          AppendCellLetter(svg, col * c, r * c, c, "P", "action");
        } else if (action == envs::taxi_action::kDropoff) {
          AppendCellLetter(svg, col * c, r * c, c, "D", "action");
        } else {
          AppendArrow(svg, col * c, r * c, c, TaxiMoveHeading(action));
        }
      }
    }
  }
  using Mark = LegendItem::Mark;
  std::vector<LegendItem> legend = {{Mark::kSwatch, kSvgFloor, "road"},
                                    {Mark::kSwatch, kSvgDepotFill[0], "depot R G Y B"},
                                    {Mark::kLine, kSvgInk, "divider"},
                                    {Mark::kDashedOutline, kSvgInk, "destination"}};
  if (options.taxi_passenger != kPassengerInTaxi) {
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

}  // namespace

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

}  // namespace erpo::client
