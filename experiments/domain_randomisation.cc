#include "experiments/domain_randomisation.h"

#include "absl/strings/str_cat.h"
#include "base/status_macros.h"
#include "envs/random.h"

namespace erpo::experiments {
namespace {

// One random draw of the base's layout, as map text the spec parser takes.
std::string DrawLayout(const envs::Environment& base, double density, envs::CounterRng& rng) {
  if (const auto* taxi = std::get_if<envs::TaxiMap>(&base.layout)) {
    envs::TaxiMap map = *taxi;
    for (int r = 0; r < map.rows; ++r) {
      for (int c = 0; c < map.cols; ++c) {
        const int i = r * map.cols + c;
        if (c + 1 < map.cols && !map.wall_east[i] && rng.NextDouble() < density)
          map.wall_east[i] = 1;
        if (r + 1 < map.rows && !map.wall_south[i] && rng.NextDouble() < density)
          map.wall_south[i] = 1;
      }
    }
    return envs::PrintTaxiMap(map);
  }
  envs::GridMap map = std::get<envs::GridMap>(base.layout);
  std::vector<bool> is_start(map.cells.size(), false);
  for (int s : map.starts) is_start[s] = true;
  for (size_t i = 0; i < map.cells.size(); ++i) {
    if (map.cells[i] != envs::Cell::kFloor || is_start[i] || rng.NextDouble() >= density) continue;
    switch (base.spec.family) {
      case envs::Family::kFrozenLake:
        map.cells[i] = envs::Cell::kHole;
        break;
      case envs::Family::kCliffWalking:
        map.cells[i] = envs::Cell::kCliff;
        break;
      case envs::Family::kGridWorld:
        map.cells[i] = envs::Cell::kWall;
        break;
      case envs::Family::kMinigrid:
        map.cells[i] = rng.NextDouble() < 0.5 ? envs::Cell::kHole : envs::Cell::kWall;
        break;
      case envs::Family::kTaxi:
      case envs::Family::kTable:
        break;
    }
  }
  return PrintGridMap(map, MapRulesFor(base.spec.family));
}

}  // namespace

absl::Status ValidateRandomisationOptions(const RandomisationOptions& options) {
  if (!(options.density >= 0.0 && options.density <= 0.5)) {
    return absl::InvalidArgumentError(
        absl::StrCat("dr_density = ", options.density, " is out of range; allowed: [0, 0.5]"));
  }
  if (options.variants < 1 || options.variants > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("dr_variants = ", options.variants, " is out of range; allowed: [1, 4096]"));
  }
  if (options.max_attempts_per_variant < 1) {
    return absl::InvalidArgumentError("max_attempts_per_variant must be at least 1");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::shared_ptr<const envs::TabularMdp>>> RandomisedVariants(
    const envs::Environment& base, const RandomisationOptions& options) {
  ERPO_RETURN_IF_ERROR(ValidateRandomisationOptions(options));
  if (!base.HasMap()) {
    return absl::InvalidArgumentError("domain randomisation draws maps; a table environment has none");
  }
  envs::EnvironmentSpec spec = base.spec;
  spec.generator.reset();  // a generated GridWorld's variants are given as map text
  spec.map_first_line = 1;
  std::vector<std::shared_ptr<const envs::TabularMdp>> variants;
  variants.reserve(static_cast<size_t>(options.variants));
  for (int v = 0; v < options.variants; ++v) {
    envs::CounterRng rng(envs::StreamKey(options.seed, 0x4452, static_cast<uint64_t>(v)));
    absl::Status last_error;
    for (int attempt = 0; attempt < options.max_attempts_per_variant; ++attempt) {
      spec.map_text = DrawLayout(base, options.density, rng);
      auto env = envs::BuildEnvironment(spec);
      if (env.ok()) {
        variants.push_back(std::make_shared<const envs::TabularMdp>(std::move(env->mdp)));
        break;
      }
      last_error = env.status();  // a draw that cut the goal off: draw again
    }
    if (static_cast<int>(variants.size()) <= v) {
      return absl::FailedPreconditionError(
          absl::StrCat("no randomised variant with a reachable goal in ",
                       options.max_attempts_per_variant, " draws at density ", options.density,
                       "; the last draw failed with: ", last_error.message()));
    }
  }
  return variants;
}

}  // namespace erpo::experiments
