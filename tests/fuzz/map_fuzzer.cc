// Fuzz target: map texts and environment specs (envs/grid_map.h, envs/taxi_map.h,
// envs/environment_spec.h, envs/environment.h). The same bytes go to every family's map parser
// and to the spec parser. Properties: no crash or sanitizer report; what parses prints back to
// text that parses to the same value (the round trips the headers promise); a spec that parses
// formats to text that parses to an equal spec; BuildEnvironment errors or builds.

#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/strings/string_view.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/grid_map.h"
#include "envs/taxi_map.h"
#include "tests/fuzz/fuzz_check.h"

namespace erpo::envs {
namespace {

constexpr Family kFamilies[] = {Family::kFrozenLake, Family::kCliffWalking, Family::kTaxi,
                                Family::kMinigrid, Family::kGridWorld};

// A generated GridWorld's size is the spec's own (up to 4096 x 4096 by the parser's limits);
// building one that big takes seconds and would only slow the search, so generated specs are
// built up to this many cells. Parsing and formatting still see every size.
constexpr int64_t kMaxGeneratedCells = 64 * 64;

bool SameSpec(const EnvironmentSpec& a, const EnvironmentSpec& b) {
  // map_first_line is where the map starts in its text, which formatting may move.
  auto same_generator = [](const GridWorldGenerator& x, const GridWorldGenerator& y) {
    return x.width == y.width && x.height == y.height && x.obstacle_density == y.obstacle_density &&
           x.shift_density == y.shift_density && x.num_starts == y.num_starts &&
           x.num_goals == y.num_goals && x.seed == y.seed && x.shifted == y.shifted;
  };
  return a.family == b.family && a.description == b.description && a.base == b.base &&
         a.reward == b.reward && a.max_steps == b.max_steps && a.slippery == b.slippery &&
         a.success_rate == b.success_rate && a.cliff_penalty == b.cliff_penalty &&
         a.map_text == b.map_text && a.generator.has_value() == b.generator.has_value() &&
         (!a.generator || same_generator(*a.generator, *b.generator));
}

void FuzzMaps(absl::string_view text) {
  for (const Family family : kFamilies) {
    if (family == Family::kTaxi) {
      auto map = ParseTaxiMap(text);
      if (!map.ok()) continue;
      auto again = ParseTaxiMap(PrintTaxiMap(*map));
      ERPO_FUZZ_CHECK(again.ok() && *again == *map, "PrintTaxiMap does not parse back to the map");
      continue;
    }
    const MapRules rules = MapRulesFor(family);
    auto map = ParseGridMap(text, rules);
    if (!map.ok()) continue;
    auto again = ParseGridMap(PrintGridMap(*map, rules), rules);
    ERPO_FUZZ_CHECK(again.ok() && *again == *map, "PrintGridMap does not parse back to the map");
  }
}

void FuzzSpec(absl::string_view text) {
  auto spec = ParseEnvironmentSpec(text);
  if (!spec.ok()) return;
  const std::string formatted = FormatEnvironmentSpec(*spec);
  auto again = ParseEnvironmentSpec(formatted);
  ERPO_FUZZ_CHECK(again.ok(), "FormatEnvironmentSpec's text does not parse");
  ERPO_FUZZ_CHECK(SameSpec(*again, *spec), "FormatEnvironmentSpec does not parse back to the spec");
  if (spec->generator &&
      int64_t{spec->generator->width} * spec->generator->height > kMaxGeneratedCells) {
    return;
  }
  auto env = BuildEnvironment(*spec);
  if (!env.ok()) return;
  ERPO_FUZZ_CHECK(env->mdp.num_states() > 0 && env->mdp.num_actions() > 0,
                  "an empty MDP was built");
  // The layout prints in the family's dialect and parses back to itself.
  const std::string map_text = env->MapText();
  if (const auto* taxi = std::get_if<TaxiMap>(&env->layout)) {
    auto parsed = ParseTaxiMap(map_text);
    ERPO_FUZZ_CHECK(parsed.ok() && *parsed == *taxi, "Environment::MapText does not parse back");
  } else {
    auto parsed = ParseGridMap(map_text, MapRulesFor(env->spec.family));
    ERPO_FUZZ_CHECK(parsed.ok() && *parsed == std::get<GridMap>(env->layout),
                    "Environment::MapText does not parse back");
  }
}

}  // namespace
}  // namespace erpo::envs

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  erpo::envs::FuzzMaps(text);
  erpo::envs::FuzzSpec(text);
  return 0;
}
