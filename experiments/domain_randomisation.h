#ifndef ERPO_EXPERIMENTS_DOMAIN_RANDOMISATION_H_
#define ERPO_EXPERIMENTS_DOMAIN_RANDOMISATION_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "envs/environment.h"
#include "envs/tabular_mdp.h"

namespace erpo::experiments {

// The distribution PPO-DR trains on: random variants of a base environment with extra
// obstacles of the family's kind, the way the catalogue's levels shift their bases.
//   FrozenLake: holes.  CliffWalking: cliff cells.  GridWorld: walls.
//   Minigrid: lava or a wall, each with probability 1/2.
//   Taxi: dividers (a wall between two neighbouring cells).
// Each free cell other than a start or a goal (Taxi: each open boundary between neighbouring
// cells) becomes an obstacle independently with probability `density`. A draw in which the
// goal (Taxi: some depot) can no longer be reached is thrown away and drawn again, up to
// `max_attempts_per_variant` times. Variants keep the base's state and action ids, rewards
// and step cap, so one policy table fits them all.
struct RandomisationOptions {
  double density = 0.1;
  int variants = 64;
  uint64_t seed = 1;
  int max_attempts_per_variant = 100;
};

absl::Status ValidateRandomisationOptions(const RandomisationOptions& options);

// `variants` randomised copies of `base`, deterministic in the options. Fails when the options
// are out of range or when no connected draw is found for some variant.
absl::StatusOr<std::vector<std::shared_ptr<const envs::TabularMdp>>> RandomisedVariants(
    const envs::Environment& base, const RandomisationOptions& options);

}  // namespace erpo::experiments

#endif  // ERPO_EXPERIMENTS_DOMAIN_RANDOMISATION_H_
