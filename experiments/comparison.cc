#include "experiments/comparison.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "base/status_macros.h"
#include "core/adaptation_job.h"
#include "core/job_setup.h"
#include "envs/catalogue.h"
#include "envs/environment_loader.h"
#include "envs/oracle.h"
#include "experiments/baselines/a2c.h"
#include "experiments/baselines/dqn.h"
#include "experiments/baselines/learner.h"
#include "experiments/baselines/planners.h"
#include "experiments/baselines/ppo.h"
#include "rollout/local_batch_source.h"

namespace erpo::experiments {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// The overrides of one prefix ("ppo", "a2c", "dqn", "dr"), as (key, value), in order; with an
// empty prefix, ERPO's "key=value" strings.
std::vector<std::pair<std::string, std::string>> Overrides(const ComparisonSettings& settings,
                                                           const std::string& prefix) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const std::string& s : settings.settings) {
    const size_t eq = s.find('=');
    const std::string key = s.substr(0, eq);
    const std::string value = eq == std::string::npos ? "" : s.substr(eq + 1);
    const size_t dot = key.find('.');
    const std::string key_prefix = dot == std::string::npos ? "" : key.substr(0, dot);
    if (key_prefix != prefix) continue;
    out.emplace_back(dot == std::string::npos ? key : key.substr(dot + 1), value);
  }
  return out;
}

std::vector<std::string> ErpoSettings(const ComparisonSettings& settings) {
  std::vector<std::string> out;
  for (const auto& [key, value] : Overrides(settings, ""))
    out.push_back(absl::StrCat(key, "=", value));
  return out;
}

// A baseline's parameters for a level: the preset's (`paper` or `defaults`), then the
// overrides of `prefix`.
template <typename Params>
absl::StatusOr<Params> ResolveParams(const ComparisonSettings& settings, const std::string& prefix,
                                     Params paper, Params defaults,
                                     absl::Status (*set)(Params&, const std::string&,
                                                         const std::string&)) {
  Params params = settings.preset == "paper" ? paper : defaults;
  for (const auto& [key, value] : Overrides(settings, prefix)) {
    if (absl::Status st = set(params, key, value); !st.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--set ", prefix, ".", key, ": ", st.message()));
    }
  }
  return params;
}

absl::StatusOr<baselines::PpoParams> PpoParamsFor(const ComparisonLevel& level,
                                                  const ComparisonSettings& settings) {
  const envs::Family family = level.env->spec.family;
  return ResolveParams(settings, "ppo", baselines::PaperPpoParams(family),
                       baselines::DefaultPpoParams(family), baselines::SetPpoParam);
}
absl::StatusOr<baselines::A2cParams> A2cParamsFor(const ComparisonLevel& level,
                                                  const ComparisonSettings& settings) {
  const envs::Family family = level.env->spec.family;
  return ResolveParams(settings, "a2c", baselines::PaperA2cParams(family),
                       baselines::DefaultA2cParams(family), baselines::SetA2cParam);
}
absl::StatusOr<baselines::DqnParams> DqnParamsFor(const ComparisonLevel& level,
                                                  const ComparisonSettings& settings) {
  const envs::Family family = level.env->spec.family;
  return ResolveParams(settings, "dqn", baselines::PaperDqnParams(family, level.name),
                       baselines::DefaultDqnParams(family), baselines::SetDqnParam);
}

absl::StatusOr<RandomisationOptions> ResolveRandomisation(
    const ComparisonSettings& settings) {
  RandomisationOptions options;
  for (const auto& [key, value] : Overrides(settings, "dr")) {
    char* end = nullptr;
    const double number = std::strtod(value.c_str(), &end);
    if (value.empty() || end != value.c_str() + value.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--set dr.", key, ": '", value, "' is not a number"));
    }
    if (key == "density") {
      options.density = number;
    } else if (key == "variants") {
      options.variants = static_cast<int>(number);
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("--set dr.", key, ": unknown key; allowed: density, variants"));
    }
  }
  ERPO_RETURN_IF_ERROR(ValidateRandomisationOptions(options));
  return options;
}

std::vector<std::pair<std::string, std::string>> ErpoParamList(const core::ErpoParams& p) {
  return {{"batch_size", absl::StrCat(p.batch_size)},
          {"w0", absl::StrCat(p.w0)},
          {"nu", absl::StrCat(p.nu)},
          {"w_floor", absl::StrCat(p.w_floor)},
          {"kappa", absl::StrCat(p.kappa)},
          {"alpha", absl::StrCat(p.alpha)}};
}

baselines::WarmStart WarmStartOf(const ComparisonLevel& level) {
  return baselines::WarmStart{level.pi_old, level.base_values, level.base_q_values};
}

// Evaluates and records checkpoints for a run.
class CurveRecorder {
 public:
  CurveRecorder(const ComparisonLevel& level, RunResult& result, bool returned_is_current)
      : level_(level), result_(result), returned_is_current_(returned_is_current) {}

  // Adds a checkpoint; returns the returned policy's optimality.
  absl::StatusOr<double> Record(int64_t env_steps, double seconds, const envs::PolicyTable& current,
                                const std::vector<int>& greedy) {
    ERPO_ASSIGN_OR_RETURN(const double eta, envs::ExpectedReturn(*level_.mdp, current));
    ERPO_ASSIGN_OR_RETURN(const double greedy_eta, envs::ExpectedReturn(*level_.mdp, greedy));
    CurvePoint point{env_steps, seconds, envs::Optimality(eta, level_.optimal_return),
                     envs::Optimality(greedy_eta, level_.optimal_return)};
    result_.curve.push_back(point);
    const double returned = returned_is_current_ ? point.optimality : point.greedy_optimality;
    for (int i = 0; i < 2; ++i) {
      if (!result_.steps_to[i] && returned >= kThresholds[i]) {
        result_.steps_to[i] = env_steps;
        result_.seconds_to[i] = seconds;
      }
    }
    result_.final_optimality = returned;
    result_.final_greedy_optimality = point.greedy_optimality;
    result_.env_steps = env_steps;
    result_.wall_seconds = seconds;
    if (level_.env->spec.family == envs::Family::kGridWorld) {
      result_.path_length = level_.mdp->max_steps() - (returned_is_current_ ? eta : greedy_eta);
    }
    return returned;
  }

 private:
  const ComparisonLevel& level_;
  RunResult& result_;
  const bool returned_is_current_;
};

int64_t NextCheckpoint(int64_t steps, const ComparisonSettings& settings) {
  return std::max(
      steps + settings.eval_min_gap,
      static_cast<int64_t>(std::ceil(static_cast<double>(steps) * settings.eval_growth)));
}

bool ReachedStop(const ComparisonSettings& settings, double optimality) {
  return settings.stop_at && optimality >= *settings.stop_at;
}

absl::Status RunErpo(const ComparisonLevel& level, const RunKey& key, int64_t budget,
                     const ComparisonSettings& settings, std::atomic<int64_t>* progress,
                     RunResult& result) {
  core::AdaptationJob::Options options;
  const core::ErpoParams& params = key.method == "erpo-mc" ? level.erpo_mc_params : level.erpo_params;
  options.params = params;
  options.params.seed = static_cast<uint64_t>(key.seed);
  options.params.max_iterations = 1'000'000;  // the most allowed: the step budget ends the run
  options.mdp = level.mdp;
  options.pi_old = level.pi_old;
  options.base_mdp = std::shared_ptr<const envs::TabularMdp>(level.base_env, &level.base_env->mdp);
  result.parameters = ErpoParamList(options.params);
  ERPO_ASSIGN_OR_RETURN(auto job, core::AdaptationJob::Create(std::move(options)));
  ERPO_ASSIGN_OR_RETURN(
      auto source, rollout::LocalBatchSource::Create(
                       level.mdp, {params.fitness_mode, params.gamma}, 1));
  CurveRecorder recorder(level, result, /*returned_is_current=*/true);
  double seconds = 0.0;
  ERPO_ASSIGN_OR_RETURN(double returned, recorder.Record(0, 0.0, job->TrainingPolicy(),
                                                         job->TrainingPolicy().GreedyActions()));
  int64_t next_check = NextCheckpoint(0, settings);
  while (!job->done() && job->total_env_steps() < budget && !ReachedStop(settings, returned)) {
    const auto start = Clock::now();
    ERPO_RETURN_IF_ERROR(job->RunIteration(*source).status());
    seconds += SecondsSince(start);
    const int64_t steps = job->total_env_steps();
    if (progress != nullptr) progress->store(steps);
    if (steps < next_check && !job->done() && steps < budget) continue;
    next_check = NextCheckpoint(steps, settings);
    // The job's result once it is done (the guard may return an earlier policy), as erpo run.
    const envs::PolicyTable pi_train = job->ResultPolicy();
    ERPO_ASSIGN_OR_RETURN(returned,
                          recorder.Record(steps, seconds, pi_train, pi_train.GreedyActions()));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<baselines::Learner>> CreateLearner(
    const ComparisonLevel& level, const RunKey& key, int64_t budget,
    const ComparisonSettings& settings, RunResult& result) {
  const std::string& m = key.method;
  const bool warm = absl::EndsWith(m, "-b");
  std::optional<baselines::WarmStart> warm_start;
  if (warm) warm_start = WarmStartOf(level);
  if (absl::StartsWith(m, "ppo")) {
    ERPO_ASSIGN_OR_RETURN(baselines::PpoParams params, PpoParamsFor(level, settings));
    params.seed = static_cast<uint64_t>(key.seed);
    params.total_timesteps = budget;
    result.parameters = baselines::PpoParamList(params);
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants = {level.mdp};
    if (m == "ppo-dr") {
      ERPO_ASSIGN_OR_RETURN(RandomisationOptions dr, ResolveRandomisation(settings));
      dr.seed = static_cast<uint64_t>(key.seed);
      ERPO_ASSIGN_OR_RETURN(variants, RandomisedVariants(*level.base_env, dr));
      result.parameters.emplace_back("dr.density", absl::StrCat(dr.density));
      result.parameters.emplace_back("dr.variants", absl::StrCat(dr.variants));
    }
    return baselines::CreatePpo(std::move(variants), params, std::move(warm_start));
  }
  if (absl::StartsWith(m, "a2c")) {
    ERPO_ASSIGN_OR_RETURN(baselines::A2cParams params, A2cParamsFor(level, settings));
    params.seed = static_cast<uint64_t>(key.seed);
    params.total_timesteps = budget;
    result.parameters = baselines::A2cParamList(params);
    return baselines::CreateA2c({level.mdp}, params, std::move(warm_start));
  }
  if (absl::StartsWith(m, "dqn")) {
    ERPO_ASSIGN_OR_RETURN(baselines::DqnParams params, DqnParamsFor(level, settings));
    params.seed = static_cast<uint64_t>(key.seed);
    params.total_timesteps = budget;
    result.parameters = baselines::DqnParamList(params);
    return baselines::CreateDqn({level.mdp}, params, std::move(warm_start));
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown method '", m, "'"));
}

absl::Status RunLearner(const ComparisonLevel& level, const RunKey& key, int64_t budget,
                        const ComparisonSettings& settings, std::atomic<int64_t>* progress,
                        RunResult& result) {
  ERPO_ASSIGN_OR_RETURN(std::unique_ptr<baselines::Learner> learner,
                        CreateLearner(level, key, budget, settings, result));
  CurveRecorder recorder(level, result, /*returned_is_current=*/result.returned == "current");
  double seconds = 0.0;
  ERPO_ASSIGN_OR_RETURN(
      double returned, recorder.Record(0, 0.0, learner->CurrentPolicy(), learner->GreedyActions()));
  while (learner->env_steps() < budget && !ReachedStop(settings, returned)) {
    const int64_t steps = learner->env_steps();
    const int64_t target = std::min(budget, NextCheckpoint(steps, settings));
    const auto start = Clock::now();
    learner->Train(target - steps);
    seconds += SecondsSince(start);
    if (learner->env_steps() == steps) break;  // the learner reached its own total_timesteps
    if (progress != nullptr) progress->store(learner->env_steps());
    ERPO_ASSIGN_OR_RETURN(returned,
                          recorder.Record(learner->env_steps(), seconds, learner->CurrentPolicy(),
                                          learner->GreedyActions()));
  }
  return absl::OkStatus();
}

absl::Status RunPlanner(const ComparisonLevel& level, const RunKey& key, RunResult& result) {
  const baselines::Planner planner =
      key.method == "astar" ? baselines::Planner::kAStar : baselines::Planner::kIdaStar;
  const auto start = Clock::now();
  ERPO_ASSIGN_OR_RETURN(baselines::PlanResult plan, baselines::PlanPolicy(*level.env, planner));
  const double seconds = SecondsSince(start);
  CurveRecorder recorder(level, result, /*returned_is_current=*/false);
  ERPO_RETURN_IF_ERROR(
      recorder
          .Record(0, seconds,
                  envs::PolicyTable::Deterministic(level.mdp->num_actions(), plan.actions),
                  plan.actions)
          .status());
  result.curve.clear();  // a planner has no learning curve, only its result
  result.steps_to[0] = result.steps_to[1] = std::nullopt;
  result.seconds_to[0] = result.seconds_to[1] = std::nullopt;
  result.nodes_expanded = plan.nodes_expanded;
  if (plan.start_plan_length) result.plan_length = *plan.start_plan_length;
  result.parameters = {{"heuristic", "manhattan"}, {"searches", absl::StrCat(plan.searches)}};
  return absl::OkStatus();
}

template <typename T>
nlohmann::json Optional(const std::optional<T>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

}  // namespace

bool IsPlanner(const std::string& method) {
  return std::find(PlannerMethods().begin(), PlannerMethods().end(), method) !=
         PlannerMethods().end();
}

absl::StatusOr<ComparisonLevel> PrepareComparisonLevel(const std::string& level,
                                                       const ComparisonSettings& settings) {
  core::AdaptationRequest request;
  request.env_name = level;
  if (auto entry = envs::FindCatalogueEntry(level); entry.ok()) {
    if ((*entry)->spec.base.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(level, " is a base map; compare needs a shifted level"));
    }
    request.base_name = (*entry)->spec.base;
  } else {
    ERPO_ASSIGN_OR_RETURN(const envs::CatalogueEntry file, envs::LoadEnvironmentEntry(level));
    request.base_name = !settings.base.empty() ? settings.base : file.spec.base;
    if (request.base_name.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          level, ": a level given as a file needs a base to adapt from: --base NAME|FILE (or a base: line in its spec)"));
    }
  }
  ERPO_ASSIGN_OR_RETURN(request.env, envs::LoadEnvironment(level));
  ERPO_ASSIGN_OR_RETURN(request.base_env, envs::LoadEnvironment(request.base_name));
  request.preset = settings.preset;
  request.settings = ErpoSettings(settings);
  std::shared_ptr<const envs::Environment> base_env = request.base_env;
  core::AdaptationRequest mc_request = request;  // erpo-mc: the same with Monte Carlo fitness
  if (settings.preset == "default") mc_request.preset = "mc";
  ERPO_ASSIGN_OR_RETURN(core::AdaptationSetup setup, core::PrepareAdaptation(std::move(request)));
  if (!setup.optimal_return)
    return absl::FailedPreconditionError(absl::StrCat(level, ": ", setup.oracle_note));
  ComparisonLevel out;
  out.name = level;
  out.env = setup.env;
  out.base_env = std::move(base_env);
  out.mdp = setup.mdp;
  out.optimal_return = *setup.optimal_return;
  out.pi_old = std::move(setup.pi_old);
  out.base_q_values = std::move(setup.base_q_values);
  const int actions = out.mdp->num_actions();
  out.base_values.resize(static_cast<size_t>(out.mdp->num_states()));
  for (int s = 0; s < out.mdp->num_states(); ++s) {
    const auto row = out.base_q_values.begin() + static_cast<ptrdiff_t>(s) * actions;
    out.base_values[s] = *std::max_element(row, row + actions);
  }
  out.erpo_params = setup.params;
  ERPO_ASSIGN_OR_RETURN(core::AdaptationSetup mc_setup, core::PrepareAdaptation(std::move(mc_request)));
  out.erpo_mc_params = mc_setup.params;
  return out;
}

absl::Status ValidateComparison(const std::vector<std::string>& methods,
                                const ComparisonLevel& level, const ComparisonSettings& settings) {
  for (const std::string& m : methods) {
    if (std::find(LearnerMethods().begin(), LearnerMethods().end(), m) == LearnerMethods().end() &&
        !IsPlanner(m)) {
      return absl::InvalidArgumentError(
          absl::StrCat("unknown method '", m, "'; methods: ", absl::StrJoin(LearnerMethods(), ", "),
                       ", ", absl::StrJoin(PlannerMethods(), ", ")));
    }
  }
  for (const std::string& m : methods) {
    if (IsPlanner(m) && !level.env->HasMap()) {
      return absl::InvalidArgumentError(absl::StrCat("method ", m, " plans on a map and ", level.name,
                                                     " is a table environment; leave the planners out of --methods"));
    }
  }
  if (settings.preset != "default" && settings.preset != "paper") {
    // ERPO accepts its other presets; the baselines only these two.
    for (const std::string& m : methods) {
      if (!IsErpo(m) && !IsPlanner(m)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "--preset ", settings.preset, " is ERPO's; with baselines use default or paper"));
      }
    }
  }
  for (const std::string& s : settings.settings) {
    const std::string key = s.substr(0, s.find('='));
    const size_t dot = key.find('.');
    if (dot == std::string::npos) continue;  // ERPO's, checked by core::PrepareAdaptation
    const std::string prefix = key.substr(0, dot);
    if (prefix != "ppo" && prefix != "a2c" && prefix != "dqn" && prefix != "dr") {
      return absl::InvalidArgumentError(
          absl::StrCat("--set ", s, ": unknown prefix '", prefix,
                       "'; allowed: ppo., a2c., dqn., dr. or none (ERPO)"));
    }
  }
  ERPO_ASSIGN_OR_RETURN(auto ppo, PpoParamsFor(level, settings));
  ERPO_RETURN_IF_ERROR(baselines::ValidatePpoParams(ppo));
  ERPO_ASSIGN_OR_RETURN(auto a2c, A2cParamsFor(level, settings));
  ERPO_RETURN_IF_ERROR(baselines::ValidateA2cParams(a2c));
  ERPO_ASSIGN_OR_RETURN(auto dqn, DqnParamsFor(level, settings));
  ERPO_RETURN_IF_ERROR(baselines::ValidateDqnParams(dqn));
  return ResolveRandomisation(settings).status();
}

RunResult RunMethod(const ComparisonLevel& level, const RunKey& key, int64_t budget,
                    const ComparisonSettings& settings, std::atomic<int64_t>* progress) {
  RunResult result;
  result.key = key;
  result.budget = budget;
  result.preset = settings.preset;
  result.stop_at = settings.stop_at;
  result.optimal_return = level.optimal_return;
  const bool greedy = absl::StartsWith(key.method, "dqn") || IsPlanner(key.method);
  result.returned = greedy ? "greedy" : "current";
  absl::Status status;
  if (IsErpo(key.method)) {
    status = RunErpo(level, key, budget, settings, progress, result);
  } else if (IsPlanner(key.method)) {
    status = RunPlanner(level, key, result);
  } else {
    status = RunLearner(level, key, budget, settings, progress, result);
  }
  if (!status.ok()) result.error = std::string(status.message());
  return result;
}

nlohmann::json RunResultToJson(const RunResult& r) {
  nlohmann::json curve = nlohmann::json::array();
  for (const CurvePoint& p : r.curve)
    curve.push_back({p.env_steps, p.seconds, p.optimality, p.greedy_optimality});
  nlohmann::json parameters = nlohmann::json::object();
  for (const auto& [k, v] : r.parameters) parameters[k] = v;
  nlohmann::json j = {{"level", r.key.level},
                      {"method", r.key.method},
                      {"seed", r.key.seed},
                      {"budget", r.budget},
                      {"preset", r.preset},
                      {"stop_at", Optional(r.stop_at)},
                      {"optimal_return", r.optimal_return},
                      {"returned", r.returned},
                      {"steps_to_95", Optional(r.steps_to[0])},
                      {"steps_to_99", Optional(r.steps_to[1])},
                      {"seconds_to_95", Optional(r.seconds_to[0])},
                      {"seconds_to_99", Optional(r.seconds_to[1])},
                      {"final_optimality", r.final_optimality},
                      {"final_greedy_optimality", r.final_greedy_optimality},
                      {"env_steps", r.env_steps},
                      {"wall_seconds", r.wall_seconds},
                      {"settings", parameters},
                      {"curve", curve}};
  if (r.plan_length) j["plan_length"] = *r.plan_length;
  if (r.nodes_expanded) j["nodes_expanded"] = *r.nodes_expanded;
  if (r.path_length) j["path_length"] = *r.path_length;
  if (!r.error.empty()) j["error"] = r.error;
  return j;
}

absl::StatusOr<RunResult> RunResultFromJson(const nlohmann::json& j) {
  if (!j.is_object()) return absl::InvalidArgumentError("a results line must be a JSON object");
  RunResult r;
  try {
    r.key = {j.at("level").get<std::string>(), j.at("method").get<std::string>(),
             j.at("seed").get<int>()};
    r.budget = j.at("budget").get<int64_t>();
    r.preset = j.at("preset").get<std::string>();
    if (!j.at("stop_at").is_null()) r.stop_at = j.at("stop_at").get<double>();
    r.optimal_return = j.at("optimal_return").get<double>();
    r.returned = j.at("returned").get<std::string>();
    const char* steps_fields[2] = {"steps_to_95", "steps_to_99"};
    const char* seconds_fields[2] = {"seconds_to_95", "seconds_to_99"};
    for (int i = 0; i < 2; ++i) {
      if (!j.at(steps_fields[i]).is_null()) r.steps_to[i] = j.at(steps_fields[i]).get<int64_t>();
      if (!j.at(seconds_fields[i]).is_null())
        r.seconds_to[i] = j.at(seconds_fields[i]).get<double>();
    }
    r.final_optimality = j.at("final_optimality").get<double>();
    r.final_greedy_optimality = j.at("final_greedy_optimality").get<double>();
    r.env_steps = j.at("env_steps").get<int64_t>();
    r.wall_seconds = j.at("wall_seconds").get<double>();
    for (const auto& [k, v] : j.at("settings").items())
      r.parameters.emplace_back(k, v.get<std::string>());
    for (const auto& p : j.at("curve")) {
      if (!p.is_array() || p.size() != 4)
        return absl::InvalidArgumentError(
            "a curve point must be [steps, seconds, optimality, greedy_optimality]");
      r.curve.push_back(
          {p[0].get<int64_t>(), p[1].get<double>(), p[2].get<double>(), p[3].get<double>()});
    }
    if (j.contains("plan_length")) r.plan_length = j["plan_length"].get<int64_t>();
    if (j.contains("nodes_expanded")) r.nodes_expanded = j["nodes_expanded"].get<int64_t>();
    if (j.contains("path_length")) r.path_length = j["path_length"].get<double>();
    if (j.contains("error")) r.error = j["error"].get<std::string>();
  } catch (const nlohmann::json::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("not a results line of erpo compare: ", e.what()));
  }
  // Parameters come back in the JSON object's (sorted) key order.
  std::sort(r.parameters.begin(), r.parameters.end());
  return r;
}

MethodSummary Summarise(const std::string& level, const std::string& method,
                        const std::vector<RunResult>& runs) {
  MethodSummary s;
  s.level = level;
  s.method = method;
  std::vector<double> to_95;
  for (const RunResult& r : runs) {
    ++s.runs;
    for (int i = 0; i < 2; ++i) {
      if (r.steps_to[i]) s.steps_to[i].push_back(static_cast<double>(*r.steps_to[i]));
      if (r.seconds_to[i]) s.seconds_to[i].push_back(*r.seconds_to[i]);
    }
    s.final_optimality.push_back(r.final_optimality);
    if (r.path_length) s.path_length.push_back(*r.path_length);
    to_95.push_back(r.steps_to[0] ? static_cast<double>(*r.steps_to[0]) : HUGE_VAL);
  }
  if (!to_95.empty()) {
    std::sort(to_95.begin(), to_95.end());
    const size_t n = to_95.size();
    const double median = n % 2 == 1 ? to_95[n / 2] : 0.5 * (to_95[n / 2 - 1] + to_95[n / 2]);
    if (std::isfinite(median)) s.median_steps_to_95 = median;
  }
  return s;
}

std::string MeanSpread(const std::vector<double>& v, int runs) {
  if (v.empty()) return "not reached";
  double mean = 0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  double var = 0;
  for (double x : v) var += (x - mean) * (x - mean);
  const double sd = v.size() > 1 ? std::sqrt(var / static_cast<double>(v.size() - 1)) : 0.0;
  std::string text = absl::StrFormat("%.3g ± %.2g", mean, sd);
  if (static_cast<int>(v.size()) < runs)
    absl::StrAppend(&text, absl::StrFormat(" (%d/%d)", v.size(), runs));
  return text;
}

}  // namespace erpo::experiments
