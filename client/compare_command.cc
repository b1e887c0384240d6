#include "client/compare_command.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/command_line.h"
#include "client/environment_loader.h"
#include "client/exit_codes.h"
#include "client/local_batch_source.h"
#include "client/run_command.h"
#include "envs/catalogue.h"
#include "envs/status_macros.h"
#include "nlohmann/json.hpp"
#include "server/adaptation_job.h"
#include "server/baselines/q_learning.h"

namespace erpo::client {
namespace {

const std::vector<FlagSpec>& CompareFlags() {
  static const auto* flags = new std::vector<FlagSpec>{
      {"levels", "L1,L2,...", "catalogue levels (default: level1-3 of the five paper families)"},
      {"methods", "M1,M2,...", "erpo, qlearning, qlearning-warm (default: all)"},
      {"seeds", "N", "seeds 1..N per (level, method) (default 5)"},
      {"budget", "STEPS", "env-step budget of one run (default 2e7)"},
      {"preset", "NAME", "ERPO preset (default: default; 'paper' picks the paper's per family)"},
      {"set", "KEY=VALUE", "override an ERPO parameter", true},
      {"jobs", "N", "runs in parallel (default: the machine's cores)"},
      {"results", "FILE", "JSON-lines file of per-run results; runs already in it are not redone"},
      {"output", "text|markdown|json", "summary format (default text)"},
      {"help", "", "show this help"},
  };
  return *flags;
}

constexpr char kUsage[] =
    "erpo compare [--levels L1,L2] [--methods erpo,qlearning,qlearning-warm] [--seeds N] "
    "[--budget STEPS] [--results FILE]";
constexpr char kSummary[] =
    "Runs each method on each level for each seed, in this process, and reports the env steps\n"
    "each needs to reach 95% and 99% of the optimum (exact, from the oracle): ERPO's pi_train,\n"
    "Q-learning's greedy policy. Evaluations happen every 2% growth of the step count.";

constexpr double kThresholds[] = {0.95, 0.99};
// Evaluation checkpoints: every 2% of growth, at least every 1000 steps.
constexpr double kCheckpointGrowth = 1.02;
constexpr int64_t kMinCheckpointGap = 1000;

struct RunKey {
  std::string level;
  std::string method;
  int seed;
  friend bool operator<(const RunKey& a, const RunKey& b) {
    return std::tie(a.level, a.method, a.seed) < std::tie(b.level, b.method, b.seed);
  }
};

struct RunResult {
  RunKey key;
  std::optional<int64_t> steps_to[2];  // first env step count reaching each threshold
  double final_optimality = 0.0;
  int64_t env_steps = 0;
  double wall_seconds = 0.0;
  std::string error;
};

nlohmann::json ToJson(const RunResult& r) {
  nlohmann::json j = {{"level", r.key.level},         {"method", r.key.method},
                      {"seed", r.key.seed},           {"final_optimality", r.final_optimality},
                      {"env_steps", r.env_steps},     {"wall_seconds", r.wall_seconds}};
  j["steps_to_95"] = r.steps_to[0] ? nlohmann::json(*r.steps_to[0]) : nlohmann::json(nullptr);
  j["steps_to_99"] = r.steps_to[1] ? nlohmann::json(*r.steps_to[1]) : nlohmann::json(nullptr);
  if (!r.error.empty()) j["error"] = r.error;
  return j;
}

std::optional<RunResult> FromJson(const nlohmann::json& j) {
  if (!j.is_object() || !j.contains("level") || !j.contains("method") || !j.contains("seed")) return std::nullopt;
  RunResult r;
  r.key = {j["level"].get<std::string>(), j["method"].get<std::string>(), j["seed"].get<int>()};
  for (int i = 0; i < 2; ++i) {
    const char* field = i == 0 ? "steps_to_95" : "steps_to_99";
    if (j.contains(field) && j[field].is_number()) r.steps_to[i] = j[field].get<int64_t>();
  }
  r.final_optimality = j.value("final_optimality", 0.0);
  r.env_steps = j.value("env_steps", int64_t{0});
  r.wall_seconds = j.value("wall_seconds", 0.0);
  r.error = j.value("error", std::string());
  return r;
}

// Records the first step count at which each threshold is reached.
void Observe(RunResult& r, int64_t steps, double optimality) {
  for (int i = 0; i < 2; ++i) {
    if (!r.steps_to[i] && optimality >= kThresholds[i]) r.steps_to[i] = steps;
  }
  r.final_optimality = optimality;
  r.env_steps = steps;
}

struct LevelContext {
  std::shared_ptr<const envs::TabularMdp> mdp;
  double optimal_return = 0.0;
  envs::PolicyTable pi_old;
  std::vector<double> base_q;  // the base's Q*_0, for warm starts
  server::ErpoParams params;
};

absl::StatusOr<LevelContext> PrepareLevel(const std::string& level, const std::string& preset,
                                          const std::vector<std::string>& settings) {
  ERPO_ASSIGN_OR_RETURN(const envs::CatalogueEntry* entry, envs::FindCatalogueEntry(level));
  if (entry->spec.base.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(level, " is a base map; compare needs a shifted level"));
  }
  ERPO_ASSIGN_OR_RETURN(AdaptationSetup setup, PrepareAdaptation(level, entry->spec.base, std::nullopt,
                                                                 preset, std::nullopt, settings, {}));
  if (!setup.optimal_return) {
    return absl::FailedPreconditionError(absl::StrCat(level, ": ", setup.oracle_note));
  }
  LevelContext context;
  context.mdp = setup.mdp;
  context.optimal_return = *setup.optimal_return;
  context.pi_old = setup.pi_old;
  context.params = setup.params;
  context.base_q = std::move(setup.base_q_values);
  return context;
}

RunResult RunErpo(const LevelContext& level, const RunKey& key, int64_t budget) {
  RunResult result;
  result.key = key;
  server::AdaptationJob::Options options;
  options.params = level.params;
  options.params.seed = static_cast<uint64_t>(key.seed);
  options.params.max_iterations = 1'000'000;  // the step budget ends the run
  options.mdp = level.mdp;
  options.pi_old = level.pi_old;
  auto job = server::AdaptationJob::Create(std::move(options));
  auto source = LocalBatchSource::Create(level.mdp, {level.params.fitness_mode, level.params.gamma}, 1);
  if (!job.ok() || !source.ok()) {
    result.error = std::string(job.ok() ? source.status().message() : job.status().message());
    return result;
  }
  int64_t next_check = 0;
  while (!(*job)->done() && (*job)->total_env_steps() < budget) {
    auto record = (*job)->RunIteration(**source);
    if (!record.ok()) {
      result.error = std::string(record.status().message());
      return result;
    }
    const int64_t steps = (*job)->total_env_steps();
    if (steps < next_check && !(*job)->done()) continue;
    next_check = std::max(steps + kMinCheckpointGap, static_cast<int64_t>(static_cast<double>(steps) * kCheckpointGrowth));
    auto eta = envs::ExpectedReturn(*level.mdp, (*job)->TrainingPolicy());
    if (eta.ok()) Observe(result, steps, envs::Optimality(*eta, level.optimal_return));
  }
  return result;
}

RunResult RunQLearning(const LevelContext& level, const RunKey& key, int64_t budget, bool warm) {
  RunResult result;
  result.key = key;
  server::QLearningParams params;
  params.total_timesteps = budget;
  params.seed = static_cast<uint64_t>(key.seed);
  if (warm) params.exploration_initial_eps = params.exploration_final_eps;  // keep what it knows
  auto learner = server::QLearner::Create(level.mdp, params,
                                          warm ? std::optional<std::vector<double>>(level.base_q) : std::nullopt);
  if (!learner.ok()) {
    result.error = std::string(learner.status().message());
    return result;
  }
  while (!(*learner)->finished()) {
    const int64_t steps = (*learner)->env_steps();
    const int64_t gap = std::max(kMinCheckpointGap,
                                 static_cast<int64_t>(static_cast<double>(steps) * (kCheckpointGrowth - 1.0)));
    (*learner)->Train(gap);
    auto eta = envs::ExpectedReturn(*level.mdp, (*learner)->GreedyActions());
    if (eta.ok()) Observe(result, (*learner)->env_steps(), envs::Optimality(*eta, level.optimal_return));
    if (result.steps_to[1]) break;  // nothing more to learn about this run
  }
  return result;
}

struct Summary {
  int runs = 0;
  std::vector<double> steps[2];
  std::vector<double> final_optimality;
};

std::string MeanSpread(const std::vector<double>& v, int runs) {
  if (v.empty()) return "not reached";
  double mean = 0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  double var = 0;
  for (double x : v) var += (x - mean) * (x - mean);
  const double sd = v.size() > 1 ? std::sqrt(var / static_cast<double>(v.size() - 1)) : 0.0;
  std::string text = absl::StrFormat("%.3g ± %.2g", mean, sd);
  if (static_cast<int>(v.size()) < runs) absl::StrAppend(&text, absl::StrFormat(" (%d/%d)", v.size(), runs));
  return text;
}

}  // namespace

int RunCompareCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  auto line = CommandLine::Parse("compare", args, CompareFlags());
  if (!line.ok()) {
    err << "erpo compare: " << line.status().message() << "\n";
    return kExitUsage;
  }
  if (line->Has("help")) {
    out << FormatHelp(kUsage, kSummary, CompareFlags());
    return kExitOk;
  }
  auto usage_error = [&](const std::string& message) {
    err << "erpo compare: " << message << "\n";
    return kExitUsage;
  };
  std::vector<std::string> levels;
  if (auto l = line->Get("levels")) {
    levels = absl::StrSplit(*l, ',', absl::SkipEmpty());
  } else {
    for (const char* family : {"frozenlake", "cliffwalking", "taxi", "distshift", "wallslava"}) {
      for (int i = 1; i <= 3; ++i) levels.push_back(absl::StrCat(family, "/level", i));
    }
  }
  std::vector<std::string> methods = {"erpo", "qlearning", "qlearning-warm"};
  if (auto m = line->Get("methods")) methods = absl::StrSplit(*m, ',', absl::SkipEmpty());
  for (const std::string& m : methods) {
    if (m != "erpo" && m != "qlearning" && m != "qlearning-warm") {
      return usage_error("unknown method '" + m + "'; methods: erpo, qlearning, qlearning-warm");
    }
  }
  int seeds = 5;
  if (auto s = line->Get("seeds"); s && (!absl::SimpleAtoi(*s, &seeds) || seeds < 1 || seeds > 1000)) {
    return usage_error("--seeds must be an integer in [1, 1000]");
  }
  double budget_value = 2e7;
  if (auto b = line->Get("budget"); b && (!absl::SimpleAtod(*b, &budget_value) || budget_value < 1000 || budget_value > 1e12)) {
    return usage_error("--budget must be a number of env steps in [1000, 1e12]");
  }
  const int64_t budget = static_cast<int64_t>(budget_value);
  int jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (auto j = line->Get("jobs"); j && (!absl::SimpleAtoi(*j, &jobs) || jobs < 1 || jobs > 256)) {
    return usage_error("--jobs must be an integer in [1, 256]");
  }
  const std::string output = line->Get("output").value_or("text");
  if (output != "text" && output != "markdown" && output != "json") {
    return usage_error("--output must be text, markdown or json");
  }

  std::map<std::string, LevelContext> contexts;
  for (const std::string& level : levels) {
    auto context = PrepareLevel(level, line->Get("preset").value_or("default"), line->GetAll("set"));
    if (!context.ok()) {
      err << "erpo compare: " << context.status().message() << "\n";
      return context.status().code() == absl::StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
    }
    contexts.emplace(level, *std::move(context));
  }

  std::map<RunKey, RunResult> done;
  const std::optional<std::string> results_file = line->Get("results");
  if (results_file) {
    std::ifstream in(*results_file);
    std::string text;
    while (std::getline(in, text)) {
      auto j = nlohmann::json::parse(text, nullptr, false);
      if (auto r = FromJson(j); r && r->error.empty()) done[r->key] = *r;
    }
  }
  std::vector<RunKey> todo;
  for (const std::string& level : levels) {
    for (const std::string& method : methods) {
      for (int seed = 1; seed <= seeds; ++seed) {
        RunKey key{level, method, seed};
        if (!done.count(key)) todo.push_back(key);
      }
    }
  }
  const size_t total = todo.size();
  err << "erpo compare: " << total << " runs to do (" << done.size() << " already in the results file), "
      << jobs << " at a time, budget " << budget << " env steps each\n";
  std::ofstream results_out;
  if (results_file) results_out.open(*results_file, std::ios::app);
  std::mutex mu;
  std::atomic<size_t> next{0};
  size_t finished = 0;
  const auto start = std::chrono::steady_clock::now();
  auto work = [&] {
    for (size_t i = next++; i < total; i = next++) {
      const RunKey& key = todo[i];
      const auto run_start = std::chrono::steady_clock::now();
      const LevelContext& context = contexts.at(key.level);
      RunResult result = key.method == "erpo" ? RunErpo(context, key, budget)
                                              : RunQLearning(context, key, budget, key.method == "qlearning-warm");
      result.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
      std::lock_guard<std::mutex> lock(mu);
      done[key] = result;
      if (results_out.is_open()) results_out << ToJson(result).dump() << "\n" << std::flush;
      ++finished;
      const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      err << absl::StrFormat("[%d/%d %.0fs] %s %s seed %d: 0.95 at %s, 0.99 at %s, final %.4f%s\n", finished, total,
                             elapsed, key.level, key.method, key.seed,
                             result.steps_to[0] ? absl::StrCat(*result.steps_to[0]) : "-",
                             result.steps_to[1] ? absl::StrCat(*result.steps_to[1]) : "-",
                             result.final_optimality, result.error.empty() ? "" : " error: " + result.error);
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < jobs; ++t) threads.emplace_back(work);
  for (std::thread& t : threads) t.join();

  // Summary over seeds.
  if (output == "json") {
    nlohmann::json list = nlohmann::json::array();
    for (const auto& [key, r] : done) {
      if (contexts.count(key.level) && std::find(methods.begin(), methods.end(), key.method) != methods.end() &&
          key.seed <= seeds) {
        list.push_back(ToJson(r));
      }
    }
    out << list.dump(2) << "\n";
    return kExitOk;
  }
  const bool markdown = output == "markdown";
  if (markdown) {
    out << "| level | method | env steps to 0.95 | env steps to 0.99 | final optimality |\n"
           "|---|---|---|---|---|\n";
  } else {
    out << absl::StrFormat("%-22s %-15s %-28s %-28s %s\n", "level", "method", "steps to 0.95", "steps to 0.99",
                           "final optimality");
  }
  for (const std::string& level : levels) {
    for (const std::string& method : methods) {
      Summary s;
      for (int seed = 1; seed <= seeds; ++seed) {
        const auto it = done.find(RunKey{level, method, seed});
        if (it == done.end()) continue;
        ++s.runs;
        for (int i = 0; i < 2; ++i) {
          if (it->second.steps_to[i]) s.steps[i].push_back(static_cast<double>(*it->second.steps_to[i]));
        }
        s.final_optimality.push_back(it->second.final_optimality);
      }
      const std::string f95 = MeanSpread(s.steps[0], s.runs);
      const std::string f99 = MeanSpread(s.steps[1], s.runs);
      std::string final_text = MeanSpread(s.final_optimality, s.runs);
      if (markdown) {
        out << "| " << level << " | " << method << " | " << f95 << " | " << f99 << " | " << final_text << " |\n";
      } else {
        out << absl::StrFormat("%-22s %-15s %-28s %-28s %s\n", level, method, f95, f99, final_text);
      }
    }
  }
  out << (markdown ? "\n" : "") << "Mean ± standard deviation over the seeds that reached the threshold; (k/n) when only k of n did within "
      << budget << " env steps.\n";
  return kExitOk;
}

}  // namespace erpo::client
