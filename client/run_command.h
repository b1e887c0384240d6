#ifndef ERPO_CLIENT_RUN_COMMAND_H_
#define ERPO_CLIENT_RUN_COMMAND_H_

#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "envs/environment.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "server/erpo_params.h"
#include "server/job_setup.h"

namespace erpo::client {

// Everything an adaptation needs besides its sampler, resolved from names and files.
using server::AdaptationSetup;

// The exact optimum of the base named `base_name` (catalogue name or spec file) for `target`.
absl::StatusOr<envs::OptimalSolution> BaseOptimum(const std::string& base_name,
                                                  const envs::TabularMdp& target,
                                                  const envs::OracleOptions& oracle);

// Resolves --env, --base or --base-policy, --preset, --seed and --set (see `erpo run --help`).
absl::StatusOr<AdaptationSetup> PrepareAdaptation(const std::string& env_name,
                                                  const std::optional<std::string>& base,
                                                  const std::optional<std::string>& base_policy_file,
                                                  const std::string& preset,
                                                  const std::optional<std::string>& seed,
                                                  const std::vector<std::string>& settings,
                                                  const envs::OracleOptions& oracle);

// `erpo run`: an ERPO adaptation in this process. Returns the exit code.
int RunRunCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_RUN_COMMAND_H_
