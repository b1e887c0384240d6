#include "client/render_command.h"

#include <array>
#include <optional>
#include <utility>
#include <variant>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "client/command_line.h"
#include "client/environment_loader.h"
#include "client/exit_codes.h"
#include "client/policy_files.h"
#include "client/run_command.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "nlohmann/json.hpp"

namespace erpo::client {
namespace {

const std::vector<FlagSpec>& RenderFlags() {
  static const auto* flags = new std::vector<FlagSpec>{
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
      {"output", "text|json", "the map as text lines, or one JSON object"},
      {"help", "", "show this help"},
  };
  return *flags;
}

constexpr char kUsage[] =
    "erpo render --env LEVEL|FILE (--policy FILE | --base LEVEL|FILE) [--color auto|always|never] "
    "[--output text|json]";
constexpr char kSummary[] =
    "Prints an environment's map with a policy's greedy action in every free cell as an arrow\n"
    "(walls #, holes H, lava L, cliffs C, goals G as in the map text), then the policy's exact\n"
    "expected return and optimality (oracle). Minigrid cells show the heading the policy moves\n"
    "forward in after its turns (· if it never does); Taxi shows one (passenger, destination)\n"
    "pair, P pickup, D dropoff. docs/CLI.md has the rules.";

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

absl::StatusOr<std::vector<std::string>> RenderGreedyMap(const envs::Environment& env,
                                                         absl::Span<const int> greedy_actions,
                                                         const RenderOptions& options) {
  if (absl::Status st = CheckActions(env.mdp, greedy_actions); !st.ok()) return st;
  if (options.minigrid_facing && (*options.minigrid_facing < 0 || *options.minigrid_facing > 3)) {
    return absl::InvalidArgumentError(
        absl::StrCat("Minigrid facing ", *options.minigrid_facing, " is not a direction 0..3"));
  }
  if (const auto* taxi = std::get_if<envs::TaxiMap>(&env.layout)) {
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
    return RenderTaxi(*taxi, greedy_actions, options);
  }
  return RenderGrid(env, std::get<envs::GridMap>(env.layout), greedy_actions, options);
}

int RunRenderCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
                     bool stdout_is_terminal) {
  auto line = CommandLine::Parse("render", args, RenderFlags());
  if (!line.ok()) {
    err << "erpo render: " << line.status().message() << "\n";
    return kExitUsage;
  }
  if (line->Has("help")) {
    out << FormatHelp(kUsage, kSummary, RenderFlags());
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
  const std::string output = line->Get("output").value_or("text");
  if (output != "text" && output != "json")
    return usage_error("--output must be text or json; got '" + output + "'");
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
  auto env = LoadEnvironment(env_name);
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
    auto optimum = BaseOptimum(base, mdp, oracle);
    if (!optimum.ok()) return failure(optimum.status().message());
    policy = envs::PolicyTable::Deterministic(mdp.num_actions(), optimum->greedy_actions);
    label = absl::StrCat("optimum of ", base);
  }
  auto rows = RenderGreedyMap(**env, policy.GreedyActions(), options);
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
    out << j.dump() << "\n";
    return kExitOk;
  }
  out << env_name << ": greedy actions of " << label << "\n";
  if (!view.empty()) out << view << "\n";
  for (const std::string& row : *rows) out << row << "\n";
  if (policy_return) {
    out << absl::StrFormat("return %.2f of optimal %.2f, optimality %s\n", *policy_return,
                           *optimal_return,
                           optimality ? absl::StrFormat("%.4f", *optimality) : std::string("-"));
  } else {
    out << "return -, optimality -: " << oracle_note << " (raise --oracle-limit)\n";
  }
  return kExitOk;
}

}  // namespace erpo::client
