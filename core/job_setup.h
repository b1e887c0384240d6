#ifndef ERPO_CORE_JOB_SETUP_H_
#define ERPO_CORE_JOB_SETUP_H_

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/erpo_params.h"
#include "envs/environment.h"
#include "envs/table_environment.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"

namespace erpo::core {

// An environment a job names: a catalogue name, the text of a spec, or the digest of an
// uploaded table file (exactly one). An upload's table is looked up by whoever holds the
// uploads (the coordinator's store) and given in `table` before BuildEnvironmentFrom.
struct EnvironmentSource {
  std::string catalogue_name;
  std::string spec_text;
  std::string upload_digest = {};
  std::shared_ptr<const envs::TableEnvironment> table = nullptr;  // with upload_digest
};

// Builds it; errors say which source and what is wrong (line and column for spec text).
absl::StatusOr<std::shared_ptr<const envs::Environment>> BuildEnvironmentFrom(
    const EnvironmentSource& source);

// What an adaptation job is asked to do, with its environments already built.
struct AdaptationRequest {
  std::string env_name;  // for messages and the "paper" preset
  std::shared_ptr<const envs::Environment> env;
  // pi_old: the exact optimum of `base_env`, or `base_policy` (exactly one).
  std::string base_name;
  std::shared_ptr<const envs::Environment> base_env;
  std::optional<envs::PolicyTable> base_policy;
  std::string base_policy_label;
  std::string preset = "default";
  std::optional<std::string> seed;
  std::vector<std::string> settings;  // "key=value", applied in order after the preset
  envs::OracleOptions oracle;
};

// Everything an adaptation needs, resolved and validated.
struct AdaptationSetup {
  std::string env_name;
  std::shared_ptr<const envs::Environment> env;
  std::shared_ptr<const envs::TabularMdp> mdp;  // aliases env->mdp
  std::optional<double> optimal_return;         // unset when the oracle is too costly
  std::string oracle_note;
  std::string base_label;                       // where pi_old came from
  envs::PolicyTable pi_old;
  std::vector<double> base_q_values;            // with a base environment: its Q*
  std::shared_ptr<const envs::TabularMdp> base_mdp;  // with a base environment: its table
  ErpoParams params;
};

// The base's exact optimum, checked to fit `target`'s state and action spaces.
absl::StatusOr<envs::OptimalSolution> BaseOptimum(const envs::Environment& base,
                                                  absl::string_view base_name,
                                                  const envs::TabularMdp& target,
                                                  const envs::OracleOptions& oracle);

// Resolves the preset, seed and settings, pi_old and the target's exact optimum. Errors are
// INVALID_ARGUMENT for what the request got wrong.
absl::StatusOr<AdaptationSetup> PrepareAdaptation(AdaptationRequest request);

}  // namespace erpo::core

#endif  // ERPO_CORE_JOB_SETUP_H_
