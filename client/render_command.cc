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
#include "base/command_line.h"
#include "base/file_write.h"
#include "client/exit_codes.h"
#include "client/policy_files.h"
#include "client/render_map.h"
#include "client/render_svg.h"
#include "client/render_text.h"
#include "core/job_setup.h"
#include "envs/environment.h"
#include "envs/environment_loader.h"
#include "envs/environment_spec.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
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

std::string CellName(const envs::TaxiMap& map, int cell) {
  return absl::StrFormat("row %d, col %d", cell / map.cols, cell % map.cols);
}

// What a Taxi or Minigrid picture shows, for the header and the JSON's "view".
std::string ViewDescription(const envs::Environment& env, const RenderOptions& options) {
  if (const auto* taxi = std::get_if<envs::TaxiMap>(&env.layout)) {
    const auto depot = [&](int d) {
      return absl::StrCat(std::string(1, kTaxiDepotLetters[d]), " (",
                          CellName(*taxi, taxi->depots[static_cast<size_t>(d)]), ")");
    };
    const std::string passenger = options.taxi_passenger == kPassengerInTaxi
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
    if (value == std::string(1, kTaxiDepotLetters[d])) return d;
  }
  if (allow_taxi && value == "taxi") return kPassengerInTaxi;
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
    auto max_work = envs::ParseOracleLimit(*limit);
    if (!max_work.ok()) return usage_error(std::string(max_work.status().message()));
    oracle.max_work = *max_work;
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
  if (!(*env)->HasMap()) {
    return failure(absl::StrCat(env_name, " is a table environment: it has no map to draw (erpo render draws the "
                                "grid families and Taxi)"));
  }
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
    // The optimum may come from shortest paths where a stochastic policy's return would need
    // the induction, over the limit: then the return is skipped with the note.
    auto value = envs::ExpectedReturn(mdp, policy, oracle);
    if (value.ok()) {
      policy_return = *value;
      if (envs::OptimalityDefined(*optimal_return)) optimality = envs::Optimality(*policy_return, *optimal_return);
    } else if (value.status().code() == absl::StatusCode::kResourceExhausted) {
      oracle_note = std::string(value.status().message());
    } else {
      return failure(value.status().message());
    }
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
    if (absl::Status st = base::WriteFileWhole(*out_file, text); !st.ok()) return failure(st.message());
  } else {
    out << text;
  }
  return kExitOk;
}

}  // namespace erpo::client
