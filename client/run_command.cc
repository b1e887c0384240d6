#include "client/run_command.h"

#include <chrono>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/command_line.h"
#include "base/status_macros.h"
#include "client/exit_codes.h"
#include "client/policy_files.h"
#include "core/adaptation_job.h"
#include "core/job_setup.h"
#include "envs/environment_loader.h"
#include "envs/oracle.h"
#include "nlohmann/json.hpp"
#include "rollout/local_batch_source.h"

namespace erpo::client {
namespace {

const std::vector<base::FlagSpec>& RunFlags() {
  static const auto* flags = new std::vector<base::FlagSpec>{
      {"env", "LEVEL|FILE", "target environment: a catalogue name or an environment spec file"},
      {"base", "LEVEL|FILE", "take pi_old as this environment's exact optimum (oracle)"},
      {"base-policy", "FILE", "take pi_old from a policy file (.json, .csv or .npy)"},
      {"preset", "NAME",
       "parameter preset: default (model fitness: default-stochastic or default-deterministic by "
       "the env's dynamics; mc when the model would be too costly), default-stochastic, "
       "default-deterministic, mc (Monte Carlo fitness: mc-stochastic or mc-deterministic), "
       "mc-stochastic, mc-deterministic, paper (the paper's for the env's family), "
       "paper-frozenlake, paper-cliffwalking, paper-taxi, paper-distshift, paper-wallslava"},
      {"seed", "N", "job seed (default 1): same spec and seed, same policy bit for bit"},
      {"set", "KEY=VALUE", "override a parameter, e.g. --set alpha=2 --set batch_size=50", true},
      {"threads", "N", "sampling threads (default: the machine's cores)"},
      {"policy-out", "FILE", "write the policy to FILE (.json, .csv or .npy); repeatable", true},
      {"policy-which", "train|new|greedy", "which policy --policy-out writes (default train)"},
      {"no-eval", "", "skip the per-iteration exact evaluation (oracle)"},
      {"eval-every", "N|auto",
       "evaluate pi_train exactly every N-th iteration, or (auto, the default) within 10% of the sampling's cost; "
       "the first and last always with N, and with auto where cheap; on a thread of its own, so the iterations "
       "never wait for it"},
      {"oracle-limit", "N", "skip the oracle above N outcome evaluations (default 2e9)"},
      {"output", "text|json", "text lines, or JSON lines (the last one the summary)"},
      {"help", "", "show this help"},
  };
  return *flags;
}

constexpr char kUsage[] =
    "erpo run --env LEVEL --base LEVEL|--base-policy FILE [--preset NAME] [--seed N] "
    "[--set key=value ...] [--policy-out FILE]";
constexpr char kSummary[] =
    "Adapts an old policy to a shifted environment with ERPO, in this process. Prints one line\n"
    "per iteration (iteration, w, mean batch return and its 95% interval, exact return of\n"
    "pi_train and its optimality as of iteration eval_of, the newest evaluated, the newest greedy\n"
    "policy's optimality, env steps so far, wall time) and a summary, with a warning when the result is not the final\n"
    "pi_train or nothing was learnt. Exit 0, or 5 when nothing was learnt (the policy is still\n"
    "written). Parameters: docs/ALGORITHM.md.";

template <typename T>
nlohmann::json OptionalJson(const std::optional<T>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

std::string OptionalText(const std::optional<double>& v, const absl::FormatSpec<double>& format) {
  return v ? absl::StrFormat(format, *v) : std::string("-");
}

// The adaptation that --env, --base or --base-policy, --preset, --seed and --set ask for
// (see `erpo run --help`), with its environments loaded.
absl::StatusOr<core::AdaptationRequest> RequestFromFlags(
    const std::string& env_name, const std::optional<std::string>& base,
    const std::optional<std::string>& base_policy_file, const std::string& preset,
    const std::optional<std::string>& seed, const std::vector<std::string>& settings,
    const envs::OracleOptions& oracle) {
  if (base.has_value() == base_policy_file.has_value()) {
    return absl::InvalidArgumentError("give exactly one of --base LEVEL and --base-policy FILE");
  }
  core::AdaptationRequest request;
  request.env_name = env_name;
  ERPO_ASSIGN_OR_RETURN(request.env, envs::LoadEnvironment(env_name));
  if (base) {
    request.base_name = *base;
    ERPO_ASSIGN_OR_RETURN(request.base_env, envs::LoadEnvironment(*base));
  } else {
    ERPO_ASSIGN_OR_RETURN(request.base_policy, ReadPolicyFile(*base_policy_file));
    request.base_policy_label = *base_policy_file;
  }
  request.preset = preset;
  request.seed = seed;
  request.settings = settings;
  request.oracle = oracle;
  return request;
}

}  // namespace

int RunRunCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  auto line = base::CommandLine::Parse("run", args, RunFlags());
  if (!line.ok()) {
    err << "erpo run: " << line.status().message() << "\n";
    return kExitUsage;
  }
  if (line->Has("help")) {
    out << base::FormatHelp(kUsage, kSummary, RunFlags());
    return kExitOk;
  }
  auto usage_error = [&](const std::string& message) {
    err << "erpo run: " << message << "\n";
    return kExitUsage;
  };
  if (!line->positional().empty()) return usage_error("unexpected argument '" + line->positional()[0] + "'");
  if (!line->Has("env")) return usage_error("--env LEVEL is required (see erpo envs for the catalogue)");
  const std::string output = line->Get("output").value_or("text");
  if (output != "text" && output != "json") return usage_error("--output must be text or json");
  const std::string which = line->Get("policy-which").value_or("train");
  if (which != "train" && which != "new" && which != "greedy") {
    return usage_error("--policy-which must be train, new or greedy");
  }
  for (const std::string& file : line->GetAll("policy-out")) {
    if (auto format = PolicyFormatOf(file); !format.ok()) return usage_error(std::string(format.status().message()));
  }
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (auto t = line->Get("threads")) {
    if (!absl::SimpleAtoi(*t, &threads) || threads < 1 || threads > 256) {
      return usage_error("--threads must be an integer in [1, 256]; got '" + *t + "'");
    }
  }
  int64_t eval_every = 0;  // auto
  if (auto e = line->Get("eval-every"); e && *e != "auto") {
    if (!absl::SimpleAtoi(*e, &eval_every) || eval_every < 1) {
      return usage_error("--eval-every must be a positive integer or auto; got '" + *e + "'");
    }
  }
  envs::OracleOptions oracle;
  if (auto limit = line->Get("oracle-limit")) {
    auto max_work = envs::ParseOracleLimit(*limit);
    if (!max_work.ok()) return usage_error(std::string(max_work.status().message()));
    oracle.max_work = *max_work;
  }

  auto request = RequestFromFlags(*line->Get("env"), line->Get("base"), line->Get("base-policy"),
                                  line->Get("preset").value_or("default"), line->Get("seed"),
                                  line->GetAll("set"), oracle);
  auto setup = request.ok() ? core::PrepareAdaptation(*std::move(request))
                            : absl::StatusOr<core::AdaptationSetup>(request.status());
  if (!setup.ok()) {
    err << "erpo run: " << setup.status().message() << "\n";
    return setup.status().code() == absl::StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
  }
  setup->base_q_values = std::vector<double>();  // only compare's warm starts use them
  core::AdaptationJob::Options options;
  options.params = setup->params;
  options.mdp = setup->mdp;
  options.pi_old = std::move(setup->pi_old);  // the job keeps the only copy
  options.base_mdp = setup->base_mdp;
  if (!line->Has("no-eval")) options.optimal_return = setup->optimal_return;
  options.eval_every = eval_every;
  options.background_evaluation = true;  // the iterations never wait for the oracle
  options.oracle = oracle;
  auto job = core::AdaptationJob::Create(std::move(options));
  if (!job.ok()) {
    err << "erpo run: " << job.status().message() << "\n";
    return kExitUsage;
  }
  rollout::RolloutOptions rollout{setup->params.fitness_mode, setup->params.gamma};
  auto source = rollout::LocalBatchSource::Create(setup->mdp, rollout, threads);
  if (!source.ok()) {
    err << "erpo run: " << source.status().message() << "\n";
    return kExitFailure;
  }

  const bool json = output == "json";
  if (!json) {
    out << "erpo run: " << setup->env_name << " from " << setup->base_label << "; "
        << core::FormatErpoParams(setup->params) << "; threads=" << threads << "\n";
    if (!setup->oracle_note.empty()) out << "note: " << setup->oracle_note << "\n";
  }
  const auto start = std::chrono::steady_clock::now();
  auto seconds = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  // Where the adaptation starts: pi_old's exact return, to read the iteration lines against.
  if (const auto& start_return = (*job)->start_exact_return(); start_return && setup->optimal_return) {
    const double optimality = envs::Optimality(*start_return, *setup->optimal_return);
    if (json) {
      out << nlohmann::json{{"type", "start"}, {"exact_return", *start_return}, {"optimality", optimality}}.dump()
          << "\n";
    } else {
      out << absl::StrFormat("start: pi_old's exact return %.2f, optimality %.4f\n", *start_return, optimality);
    }
  }
  if (!json) {
    // exact_return and optimality are of pi_train after iteration eval_of's update (the newest
    // evaluation finished, which on a large map lags a little), greedy_opt of the newest greedy
    // policy evaluated; +-95% is batch_return's interval.
    out << absl::StrFormat("%5s %6s %12s %9s %12s %10s %7s %10s %12s %9s\n", "iter", "w", "batch_return", "+-95%",
                           "exact_return", "optimality", "eval_of", "greedy_opt", "env_steps", "wall_s");
  }
  std::optional<core::IterationRecord> last;
  // The newest evaluations: of pi_train (with its iteration), and of the greedy policy (on
  // deterministic maps more frequent).
  std::optional<core::IterationRecord> evaluated;
  std::optional<double> greedy_optimality;
  while (!(*job)->done()) {
    auto record = (*job)->RunIteration(**source);
    if (!record.ok()) {
      err << "erpo run: iteration " << (*job)->iteration() << ": " << record.status().message() << "\n";
      return kExitFailure;
    }
    const double wall = seconds();
    if (record->train_return) evaluated = *record;
    if (record->greedy_optimality) greedy_optimality = record->greedy_optimality;
    if (json) {  // an evaluation once, on the record it came with
      nlohmann::json j = {{"type", "iteration"},
                          {"iteration", record->iteration},
                          {"w", record->w},
                          {"batch_return", record->mean_return},
                          {"batch_return_ci95", record->return_ci95},
                          {"evaluated_iteration", OptionalJson(record->evaluated_iteration)},
                          {"exact_return", OptionalJson(record->train_return)},
                          {"optimality", OptionalJson(record->train_optimality)},
                          {"greedy_optimality", OptionalJson(record->greedy_optimality)},
                          {"env_steps", record->total_env_steps},
                          {"wall_seconds", wall}};
      out << j.dump() << "\n";
    } else {  // the newest evaluation on every line
      out << absl::StrFormat("%5d %6.3f %12.2f %9.2f %12s %10s %7s %10s %12d %9.3f\n", record->iteration,
                             record->w, record->mean_return, record->return_ci95,
                             OptionalText(evaluated ? evaluated->train_return : std::nullopt, "%.2f"),
                             OptionalText(evaluated ? evaluated->train_optimality : std::nullopt, "%.4f"),
                             evaluated ? absl::StrCat(*evaluated->evaluated_iteration) : std::string("-"),
                             OptionalText(greedy_optimality, "%.4f"),
                             record->total_env_steps, wall);
    }
    last = *record;
  }
  const double wall = seconds();
  source->reset();  // the sampling tables are not needed for the output

  const core::AdaptationJob& done = **job;
  envs::PolicyTable chosen = which == "new"      ? done.ResultPiNew()
                             : which == "greedy" ? done.GreedyPolicy()
                                                 : done.ResultPolicy();
  for (const std::string& file : line->GetAll("policy-out")) {
    if (absl::Status st = WritePolicyFile(file, chosen); !st.ok()) {
      err << "erpo run: " << st.message() << "\n";
      return kExitFailure;
    }
  }
  const double steps_per_second = wall > 0 ? static_cast<double>(done.total_env_steps()) / wall : 0.0;
  if (json) {
    nlohmann::json j = {{"type", "summary"},
                        {"env", setup->env_name},
                        {"base", setup->base_label},
                        {"stop_reason", done.stop_reason()},
                        {"iterations", done.iteration()},
                        {"env_steps", done.total_env_steps()},
                        {"wall_seconds", wall},
                        {"evaluation_cpu_seconds", done.evaluation_cpu_seconds()},
                        {"steps_per_second", steps_per_second},
                        {"optimal_return", OptionalJson(setup->optimal_return)},
                        {"return", OptionalJson(last ? last->train_return : std::nullopt)},
                        {"optimality", OptionalJson(last ? last->train_optimality : std::nullopt)},
                        {"greedy_return", OptionalJson(last ? last->greedy_return : std::nullopt)},
                        {"greedy_optimality", OptionalJson(last ? last->greedy_optimality : std::nullopt)},
                        {"batch_return", OptionalJson(last ? std::optional<double>(last->mean_return) : std::nullopt)},
                        {"batch_return_ci95", OptionalJson(last ? std::optional<double>(last->return_ci95) : std::nullopt)},
                        {"seed", setup->params.seed},
                        {"result", core::ResultSourceName(done.result_source())},
                        {"nothing_learnt", done.nothing_learnt()},
                        {"warning", done.warning().empty() ? nlohmann::json() : nlohmann::json(done.warning())},
                        {"policy_files", line->GetAll("policy-out")}};
    out << j.dump() << "\n";
  } else {
    out << absl::StrFormat("done: %s after %d iterations, %d env steps in %.3f s (%.0f steps/s)\n",
                           done.stop_reason(), done.iteration(), done.total_env_steps(), wall,
                           steps_per_second);
    if (const double eval_cpu = done.evaluation_cpu_seconds(); eval_cpu > 0 && wall > 0) {
      out << absl::StrFormat("exact evaluation: %.3f s of CPU, %.1f%% of the wall time\n", eval_cpu,
                             100 * eval_cpu / wall);
    }
    if (!done.warning().empty()) out << "warning: " << done.warning() << "\n";
    if (last && last->train_optimality) {
      out << absl::StrFormat("pi_train: return %.2f of optimal %.2f, optimality %.4f; greedy: %.4f\n",
                             *last->train_return, *setup->optimal_return, *last->train_optimality,
                             last->greedy_optimality.value_or(0.0));
    } else if (last && setup->optimal_return && !line->Has("no-eval")) {
      out << absl::StrFormat(
          "pi_train: not evaluated exactly within the budget (--eval-every 1 forces it); the last batch returned "
          "%.2f +- %.2f (95%%) of optimal %.2f%s\n",
          last->mean_return, last->return_ci95, *setup->optimal_return,
          last->greedy_optimality ? absl::StrFormat("; greedy: %.4f", *last->greedy_optimality) : std::string());
    }
    for (const std::string& file : line->GetAll("policy-out")) out << "wrote " << which << " policy to " << file << "\n";
  }
  return done.nothing_learnt() ? kExitNothingLearnt : kExitOk;
}

}  // namespace erpo::client
