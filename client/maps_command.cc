#include "client/maps_command.h"

#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <system_error>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/command_line.h"
#include "base/file_write.h"
#include "base/status_macros.h"
#include "client/exit_codes.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/oracle.h"
#include "envs/random_maps.h"

namespace erpo::client {
namespace {

// Maps one run may write: a typo in --count should not fill a disk.
constexpr int64_t kMaxCount = 10'000;

const std::vector<base::FlagSpec>& MapsFlags() {
  static const auto* flags = new std::vector<base::FlagSpec>{
      {"family", "frozenlake|gridworld", "which family of random map"},
      {"size", "N", "width and height of every map, 2 to 256"},
      {"count", "M", "how many maps: seeds S, S+1, ..., S+M-1 (1 to 10000)"},
      {"first-seed", "S", "seed of the first map (0 to 2^64-1)"},
      {"new-holes", "K", "holes (frozenlake) or walls (gridworld) the shift adds"},
      {"out", "DIR", "directory to write the .env files to (created if missing)"},
      {"frozen-probability", "P",
       "frozenlake: probability a cell is frozen, in (0, 1]\n(default 0.8, Gymnasium's)"},
      {"obstacle-density", "D",
       "gridworld: probability a cell is a wall, in [0, 0.9]\n(default 0.1)"},
      {"starts", "N", "gridworld: start cells, uniform start distribution (default 4)"},
      {"goals", "N", "gridworld: goal cells (default 1)"},
      {"oracle-limit", "N",
       "fail on maps whose exact oracle needs more than N outcome\nevaluations (default 2e9)"},
      {"help", "", "show this help"},
  };
  return *flags;
}

constexpr char kUsage[] =
    "erpo maps --family frozenlake|gridworld --size N --count M --first-seed S --new-holes K "
    "--out DIR [--frozen-probability P] [--obstacle-density D] [--starts N] [--goals N]";
constexpr char kSummary[] =
    "Writes held-out random maps and their shifts, for evaluating on maps nobody tuned on. For\n"
    "each seed: DIR/<family><size>-<seed>-base.env, a random base map (FrozenLake under\n"
    "Gymnasium's generate_random_map rules; GridWorld from the GridWorld generator), and\n"
    "DIR/<family><size>-<seed>.env, the base with K new holes or walls on the cells its exact\n"
    "optimum visits most, never cutting a start off from the goal, whose base: line names the\n"
    "base file. Prints one line per map: both files, the base optimum's exact return on each,\n"
    "the shifted map's optimum and their ratio. Offline; docs/CLI.md has the details.";

// The parsed, checked flags.
struct MapsSettings {
  envs::Family family = envs::Family::kFrozenLake;
  int size = 0;
  int64_t count = 0;
  uint64_t first_seed = 0;
  int new_holes = 0;
  std::string out_dir;
  double frozen_probability = envs::kGymnasiumFrozenProbability;
  envs::RandomGridWorldOptions grid;
  envs::OracleOptions oracle;
};

// One map's outcome, as printed.
struct MapReport {
  std::string base_path;
  std::string shifted_path;
  double base_return = 0.0;      // the base's greedy optimum on the base
  double shifted_return = 0.0;   // ... on the shifted map
  double shifted_optimal = 0.0;  // eta* of the shifted map
};

// Parses a spec text as a reader of the file will, so what is shifted and evaluated is what
// the file holds. A failure is a bug in the formatter, hence INTERNAL.
absl::StatusOr<envs::EnvironmentSpec> ParseBack(const std::string& text, const std::string& name) {
  auto spec = envs::ParseEnvironmentSpec(text);
  if (!spec.ok()) {
    return absl::InternalError(
        absl::StrCat(name, " does not parse back: ", spec.status().message()));
  }
  return spec;
}

absl::StatusOr<MapReport> MakeMap(const MapsSettings& settings, uint64_t seed) {
  envs::EnvironmentSpec base;
  if (settings.family == envs::Family::kFrozenLake) {
    envs::RandomFrozenLakeOptions options;
    options.size = settings.size;
    options.frozen_probability = settings.frozen_probability;
    options.seed = seed;
    ERPO_ASSIGN_OR_RETURN(base, envs::RandomFrozenLakeSpec(options));
  } else {
    envs::RandomGridWorldOptions options = settings.grid;
    options.size = settings.size;
    options.seed = seed;
    ERPO_ASSIGN_OR_RETURN(base, envs::RandomGridWorldSpec(options));
  }
  const std::string stem =
      absl::StrCat(envs::FamilyName(settings.family), settings.size, "-", seed);
  MapReport report;
  report.base_path = (std::filesystem::path(settings.out_dir) / (stem + "-base.env")).string();
  report.shifted_path = (std::filesystem::path(settings.out_dir) / (stem + ".env")).string();

  const std::string base_text = envs::FormatEnvironmentSpec(base);
  ERPO_ASSIGN_OR_RETURN(const envs::EnvironmentSpec base_spec,
                        ParseBack(base_text, report.base_path));
  ERPO_ASSIGN_OR_RETURN(const envs::Environment base_env, envs::BuildEnvironment(base_spec));
  envs::ShiftOptions shift;
  shift.new_obstacles = settings.new_holes;
  shift.seed = seed;
  shift.base_name = report.base_path;
  shift.oracle = settings.oracle;
  ERPO_ASSIGN_OR_RETURN(const envs::ShiftedSpec shifted, envs::MakeShiftedSpec(base_spec, shift));
  const std::string shifted_text = envs::FormatEnvironmentSpec(shifted.spec);
  ERPO_ASSIGN_OR_RETURN(const envs::EnvironmentSpec shifted_spec,
                        ParseBack(shifted_text, report.shifted_path));
  ERPO_ASSIGN_OR_RETURN(const envs::Environment shifted_env, envs::BuildEnvironment(shifted_spec));

  const std::vector<int>& greedy = shifted.base_optimum.greedy_actions;
  ERPO_ASSIGN_OR_RETURN(report.base_return,
                        envs::ExpectedReturn(base_env.mdp, greedy, settings.oracle));
  ERPO_ASSIGN_OR_RETURN(report.shifted_return,
                        envs::ExpectedReturn(shifted_env.mdp, greedy, settings.oracle));
  ERPO_ASSIGN_OR_RETURN(const envs::OptimalSolution shifted_optimum,
                        envs::SolveOptimal(shifted_env.mdp, settings.oracle));
  report.shifted_optimal = shifted_optimum.optimal_return;

  // Both files or neither: nothing is written until both specs are made and evaluated.
  ERPO_RETURN_IF_ERROR(base::WriteFileWhole(report.base_path, base_text));
  ERPO_RETURN_IF_ERROR(base::WriteFileWhole(report.shifted_path, shifted_text));
  return report;
}

std::string FormatReport(const MapReport& r) {
  const std::string optimality =
      envs::OptimalityDefined(r.shifted_optimal)
          ? absl::StrFormat("%.4f", envs::Optimality(r.shifted_return, r.shifted_optimal))
          : std::string("-");
  return absl::StrFormat(
      "base=%s shifted=%s base_return=%.2f shifted_return=%.2f shifted_optimal=%.2f "
      "optimality=%s\n",
      r.base_path, r.shifted_path, r.base_return, r.shifted_return, r.shifted_optimal, optimality);
}

}  // namespace

int RunMapsCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  auto line = base::CommandLine::Parse("maps", args, MapsFlags());
  if (!line.ok()) {
    err << "erpo maps: " << line.status().message() << "\n";
    return kExitUsage;
  }
  if (line->Has("help")) {
    out << base::FormatHelp(kUsage, kSummary, MapsFlags());
    return kExitOk;
  }
  auto usage_error = [&](const std::string& message) {
    err << "erpo maps: " << message << " (see erpo maps --help)\n";
    return kExitUsage;
  };
  if (!line->positional().empty()) {
    return usage_error("unexpected argument '" + line->positional().front() + "'");
  }
  for (const char* required : {"family", "size", "count", "first-seed", "new-holes", "out"}) {
    if (!line->Has(required)) return usage_error(absl::StrCat("--", required, " is required"));
  }

  MapsSettings settings;
  const std::string family = *line->Get("family");
  if (family == "frozenlake") {
    settings.family = envs::Family::kFrozenLake;
  } else if (family == "gridworld") {
    settings.family = envs::Family::kGridWorld;
  } else {
    return usage_error("--family must be frozenlake or gridworld; got '" + family + "'");
  }
  // An integer flag in [low, high], or a usage error naming it.
  auto integer = [&](const char* name, int64_t low, int64_t high) -> std::optional<int64_t> {
    const std::string value = *line->Get(name);
    int64_t v = 0;
    if (!absl::SimpleAtoi(value, &v) || v < low || v > high) return std::nullopt;
    return v;
  };
  auto integer_error = [&](const char* name, int64_t low, int64_t high) {
    return usage_error(absl::StrCat("--", name, " must be an integer in [", low, ", ", high,
                                    "]; got '", *line->Get(name), "'"));
  };
  if (auto v = integer("size", envs::kMinRandomMapSize, envs::kMaxRandomMapSize)) {
    settings.size = static_cast<int>(*v);
  } else {
    return integer_error("size", envs::kMinRandomMapSize, envs::kMaxRandomMapSize);
  }
  if (auto v = integer("count", 1, kMaxCount)) {
    settings.count = *v;
  } else {
    return integer_error("count", 1, kMaxCount);
  }
  const int64_t max_holes = int64_t{envs::kMaxRandomMapSize} * envs::kMaxRandomMapSize;
  if (auto v = integer("new-holes", 1, max_holes)) {
    settings.new_holes = static_cast<int>(*v);
  } else {
    return integer_error("new-holes", 1, max_holes);
  }
  if (!absl::SimpleAtoi(*line->Get("first-seed"), &settings.first_seed)) {
    return usage_error("--first-seed must be an integer in [0, 2^64); got '" +
                       *line->Get("first-seed") + "'");
  }
  if (settings.first_seed >
      std::numeric_limits<uint64_t>::max() - static_cast<uint64_t>(settings.count - 1)) {
    return usage_error("--first-seed + --count - 1 must stay below 2^64");
  }
  settings.out_dir = *line->Get("out");
  if (settings.out_dir.empty()) return usage_error("--out needs a directory");

  const bool lake = settings.family == envs::Family::kFrozenLake;
  for (const char* grid_only : {"obstacle-density", "starts", "goals"}) {
    if (lake && line->Has(grid_only)) {
      return usage_error(absl::StrCat("--", grid_only, " applies to --family gridworld only"));
    }
  }
  if (!lake && line->Has("frozen-probability")) {
    return usage_error("--frozen-probability applies to --family frozenlake only");
  }
  if (auto p = line->Get("frozen-probability")) {
    double v = 0;
    if (!absl::SimpleAtod(*p, &v) || !(v > 0.0 && v <= 1.0)) {
      return usage_error("--frozen-probability must be a number in (0, 1]; got '" + *p + "'");
    }
    settings.frozen_probability = v;
  }
  if (auto d = line->Get("obstacle-density")) {
    double v = 0;
    if (!absl::SimpleAtod(*d, &v) || !(v >= 0.0 && v <= 0.9)) {
      return usage_error("--obstacle-density must be a number in [0, 0.9]; got '" + *d + "'");
    }
    settings.grid.obstacle_density = v;
  }
  if (line->Has("starts")) {
    if (auto v = integer("starts", 1, max_holes)) {
      settings.grid.num_starts = static_cast<int>(*v);
    } else {
      return integer_error("starts", 1, max_holes);
    }
  }
  if (line->Has("goals")) {
    if (auto v = integer("goals", 1, max_holes)) {
      settings.grid.num_goals = static_cast<int>(*v);
    } else {
      return integer_error("goals", 1, max_holes);
    }
  }
  if (auto limit = line->Get("oracle-limit")) {
    auto max_work = envs::ParseOracleLimit(*limit);
    if (!max_work.ok()) return usage_error(std::string(max_work.status().message()));
    settings.oracle.max_work = *max_work;
  }

  std::error_code error;
  std::filesystem::create_directories(settings.out_dir, error);
  if (error) {
    err << "erpo maps: cannot create " << settings.out_dir << ": " << error.message() << "\n";
    return kExitFailure;
  }
  for (int64_t i = 0; i < settings.count; ++i) {
    const uint64_t seed = settings.first_seed + static_cast<uint64_t>(i);
    auto report = MakeMap(settings, seed);
    if (!report.ok()) {
      err << "erpo maps: " << family << " " << settings.size << "x" << settings.size << " seed "
          << seed << ": " << report.status().message() << "\n";
      return kExitFailure;
    }
    out << FormatReport(*report) << std::flush;
  }
  return kExitOk;
}

}  // namespace erpo::client
