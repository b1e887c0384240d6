#include "core/job_setup.h"

#include <algorithm>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "base/status_macros.h"
#include "envs/catalogue.h"
#include "envs/environment_spec.h"
#include "rollout/batch.h"

namespace erpo::core {

absl::StatusOr<std::shared_ptr<const envs::Environment>> BuildEnvironmentFrom(
    const EnvironmentSource& source) {
  if (!source.catalogue_name.empty() + !source.spec_text.empty() + !source.upload_digest.empty() != 1) {
    return absl::InvalidArgumentError(
        "an environment is a catalogue name, a spec text or an upload's digest: give exactly one");
  }
  envs::EnvironmentSpec spec;
  if (!source.upload_digest.empty()) {
    if (source.table == nullptr) {
      return absl::FailedPreconditionError(absl::StrCat("upload ", source.upload_digest, " was not looked up"));
    }
    spec.family = envs::Family::kTable;
    spec.description = absl::StrCat("uploaded table ", source.upload_digest);
    spec.table = source.table;
  } else if (!source.catalogue_name.empty()) {
    ERPO_ASSIGN_OR_RETURN(const envs::CatalogueEntry* entry,
                          envs::FindCatalogueEntry(source.catalogue_name));
    spec = entry->spec;
  } else {
    auto parsed = envs::ParseEnvironmentSpec(source.spec_text);
    if (!parsed.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("environment spec: ", parsed.status().message()));
    }
    spec = *std::move(parsed);
  }
  auto env = envs::BuildEnvironment(spec);
  if (!env.ok()) {
    return absl::Status(env.status().code(),
                        absl::StrCat(!source.catalogue_name.empty() ? source.catalogue_name
                                     : !source.upload_digest.empty() ? source.upload_digest
                                                                     : "environment spec",
                                     ": ", env.status().message()));
  }
  return std::shared_ptr<const envs::Environment>(
      std::make_shared<const envs::Environment>(*std::move(env)));
}

absl::StatusOr<envs::OptimalSolution> BaseOptimum(const envs::Environment& base,
                                                  absl::string_view base_name,
                                                  const envs::TabularMdp& target,
                                                  const envs::OracleOptions& oracle) {
  if (base.mdp.num_states() != target.num_states() || base.mdp.num_actions() != target.num_actions()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "base '", base_name, "' has ", base.mdp.num_states(), " states x ", base.mdp.num_actions(),
        " actions; the target has ", target.num_states(), " x ", target.num_actions(),
        " (the maps must have the same size and family)"));
  }
  auto solution = envs::SolveOptimal(base.mdp, oracle);
  if (!solution.ok()) {
    return absl::Status(solution.status().code(),
                        absl::StrCat("base optimum of '", base_name, "': ", solution.status().message(),
                                     "; give the base as a policy instead"));
  }
  return solution;
}

absl::StatusOr<AdaptationSetup> PrepareAdaptation(AdaptationRequest request) {
  if (request.env == nullptr) return absl::InvalidArgumentError("the job needs an environment");
  AdaptationSetup setup;
  setup.env_name = request.env_name;
  setup.env = request.env;
  setup.mdp = std::shared_ptr<const envs::TabularMdp>(setup.env, &setup.env->mdp);
  // Batches sum returns exactly in rollout::FixedSum, which takes |x| < 2^30: a larger return
  // would give a wrong mean in process and a result the coordinator rejects forever.
  const double lowest = setup.mdp->return_lower_bound();
  const double highest = setup.mdp->return_upper_bound();
  if (!(std::max(-lowest, highest) < rollout::FixedSum::kMaxMagnitude)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the environment's returns range over [", lowest, ", ", highest,
        "] (its largest reward times max_steps ", setup.mdp->max_steps(),
        "); erpo sums returns exactly only within +-2^30 (about 1.07e9): lower the rewards or max_steps"));
  }
  if ((request.base_env != nullptr) == request.base_policy.has_value()) {
    return absl::InvalidArgumentError("give exactly one base: an environment or a policy");
  }
  // The cheap checks first (a base policy's shape, the parameters): the base's optimum can
  // take seconds and hundreds of MB, and a request refused anyway should not pay for it.
  if (request.base_policy) {
    ERPO_RETURN_IF_ERROR(request.base_policy->Validate(setup.mdp->num_states(), setup.mdp->num_actions()));
  }
  const PresetContext preset_context{request.env_name, std::string(envs::FamilyName(request.env->spec.family)),
                                     setup.mdp->max_branching() > 1,
                                     static_cast<double>(setup.mdp->num_pairs()) * setup.mdp->max_steps()};
  ERPO_ASSIGN_OR_RETURN(setup.params, ErpoPreset(request.preset, preset_context));
  if (request.seed) ERPO_RETURN_IF_ERROR(SetErpoParam(setup.params, "seed", *request.seed));
  for (const std::string& setting : request.settings) {
    const size_t eq = setting.find('=');
    if (eq == std::string::npos) {
      return absl::InvalidArgumentError(absl::StrCat("a setting is KEY=VALUE; got '", setting, "'"));
    }
    ERPO_RETURN_IF_ERROR(SetErpoParam(setup.params, setting.substr(0, eq), setting.substr(eq + 1)));
  }
  ERPO_RETURN_IF_ERROR(ValidateErpoParams(setup.params, setup.mdp->num_actions()));
  if (request.base_env != nullptr) {
    ERPO_ASSIGN_OR_RETURN(envs::OptimalSolution base_optimum,
                          BaseOptimum(*request.base_env, request.base_name, *setup.mdp, request.oracle));
    setup.pi_old = envs::PolicyTable::Deterministic(setup.mdp->num_actions(), base_optimum.greedy_actions);
    setup.base_q_values = std::move(base_optimum.q_values);
    setup.base_mdp = std::shared_ptr<const envs::TabularMdp>(request.base_env, &request.base_env->mdp);
    setup.base_label = absl::StrCat("optimum of ", request.base_name);
  } else {
    setup.pi_old = *std::move(request.base_policy);
    setup.base_label = request.base_policy_label;
  }
  auto solution = envs::SolveOptimal(*setup.mdp, request.oracle);
  if (solution.ok()) {
    setup.optimal_return = solution->optimal_return;
    if (const int64_t work = envs::OracleWork(*setup.mdp); work > request.oracle.max_work) {
      // The optimum came from shortest paths; pi_train (stochastic) still needs the induction.
      setup.oracle_note = absl::StrCat(
          "exact evaluation of pi_train skipped: ", work, " outcome evaluations an iteration, over the limit of ",
          request.oracle.max_work, "; the greedy policy's exact optimality is still reported (JSON greedy_optimality)");
    }
  } else {
    setup.oracle_note = std::string(solution.status().message());
  }
  return setup;
}

}  // namespace erpo::core
