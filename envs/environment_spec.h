#ifndef ERPO_ENVS_ENVIRONMENT_SPEC_H_
#define ERPO_ENVS_ENVIRONMENT_SPEC_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include "absl/strings/string_view.h"

#include "absl/status/statusor.h"
#include "envs/table_environment.h"

namespace erpo::envs {

// kTable: the user's own MDP as a table file (.npz or Gymnasium's P as JSON; see
// table_environment.h), with no map.
enum class Family { kFrozenLake, kCliffWalking, kTaxi, kMinigrid, kGridWorld, kTable };

// Which rewards and step caps to use (see docs/ENVIRONMENTS.md):
//   kPaper:     the paper's (FrozenLake 500 - t at the goal, cap 500; CliffWalking -1 a step
//               and +500 at the goal, cap 2000; Taxi -1 a step and +2500, cap 2000; Minigrid
//               2000 - t at the goal, cap 2000).
//   kGymnasium: Gymnasium's and Minigrid's own.
enum class RewardScheme { kPaper, kGymnasium };

absl::string_view FamilyName(Family family);
absl::StatusOr<Family> ParseFamily(absl::string_view name);

// Parameters of the random GridWorld generator. The base and the shifted map come from the
// same parameters: the shifted one adds obstacles to the base. Deterministic given the seed.
struct GridWorldGenerator {
  int width = 100;
  int height = 100;
  double obstacle_density = 0.1;  // fraction of cells that are walls in the base map
  double shift_density = 0.2;     // fraction of the base's free cells walled off by the shift
  int num_starts = 20;            // start cells, uniform start distribution
  int num_goals = 3;
  uint64_t seed = 1;
  bool shifted = true;            // false: the base map
};

// Everything needed to build an environment: the family, its options and its map (or the
// GridWorld generator). This is what catalogue files, users' files and job specs carry.
// Plain value type.
//
// Text form: "key: value" lines ('#' starts a comment), then a line "map:" followed by the
// map text. Keys: family, description, base (catalogue name of the level this one shifts
// from), reward (paper|gymnasium), max_steps, slippery (true|false), success_rate,
// cliff_penalty, and for a generated GridWorld width, height, obstacle_density, shift_density,
// starts, goals, seed, variant (base|shifted) in place of a map.
struct EnvironmentSpec {
  Family family = Family::kFrozenLake;
  std::string description;
  std::string base;
  RewardScheme reward = RewardScheme::kPaper;
  std::optional<int> max_steps;      // default: the family's cap under `reward`
  std::optional<bool> slippery;      // default: FrozenLake true, others false
  double success_rate = 1.0 / 3.0;   // slippery moves: intended direction's probability
  std::optional<double> cliff_penalty;  // CliffWalking: reward of stepping into the cliff
  std::string map_text;              // empty only for a generated GridWorld
  int map_first_line = 1;            // line of the map's first row in its file
  std::optional<GridWorldGenerator> generator;
  // Family kTable only: the table as read from its file (never from spec text).
  std::shared_ptr<const TableEnvironment> table;
};

// Parses the text form (any family but table, whose tables come from files: LoadTableEntry in
// environment_loader.h). Errors name the line and say what is wrong and what is allowed.
// Only syntax and ranges are checked here; BuildEnvironment parses the map.
absl::StatusOr<EnvironmentSpec> ParseEnvironmentSpec(absl::string_view text);

// The text form; ParseEnvironmentSpec of it gives back an equal spec. For a table, only the
// family and description lines (a table has no text form).
std::string FormatEnvironmentSpec(const EnvironmentSpec& spec);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_ENVIRONMENT_SPEC_H_
