#ifndef ERPO_EXPERIMENTS_COMPARISON_H_
#define ERPO_EXPERIMENTS_COMPARISON_H_

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/erpo_params.h"
#include "envs/environment.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "experiments/domain_randomisation.h"
#include "nlohmann/json.hpp"

// What `erpo compare` does for one run: a method on a level for a seed within an env-step
// budget, recording its learning curve from the oracle. No CLI, no threads: the command
// (compare_command.cc) parses flags, schedules runs on the cores and prints summaries.
namespace erpo::experiments {

// Learners, in the order tables and figures list them; "erpo-mc" is ERPO with Monte Carlo
// fitness (the "mc" preset, under --preset default; otherwise the same preset as "erpo"), "-b"
// methods warm-start from the base level's exact solution, "ppo-dr" trains PPO on randomised
// variants of the base.
inline const std::vector<std::string>& LearnerMethods() {
  static const auto* m = new std::vector<std::string>{"erpo", "erpo-mc", "ppo",   "ppo-b", "ppo-dr",
                                                      "a2c",  "a2c-b",   "dqn",   "dqn-b"};
  return *m;
}
// Planners: computed once per level (they are deterministic), no learning curve.
inline const std::vector<std::string>& PlannerMethods() {
  static const auto* m = new std::vector<std::string>{"astar", "idastar"};
  return *m;
}
bool IsPlanner(const std::string& method);

// Settings shared by every run of a comparison.
struct ComparisonSettings {
  // "default" (each method's tuned defaults) or "paper" (the paper's settings per family;
  // docs/ALGORITHM.md). For ERPO any preset name `erpo run` accepts.
  std::string preset = "default";
  // "key=value" overrides, in order: unprefixed ones are ERPO's (as `erpo run --set`);
  // "ppo.KEY", "a2c.KEY", "dqn.KEY" set a baseline's parameter by its stable-baselines3 name
  // (the "-b" and "-dr" variants share their method's); "dr.density", "dr.variants" the
  // randomisation of PPO-DR.
  std::vector<std::string> settings;
  // Evaluation checkpoints: after `eval_min_gap` env steps and at least `eval_growth` times
  // the previous checkpoint's count (log-spaced curves, about 48 points a decade at 1.05).
  double eval_growth = 1.05;
  int64_t eval_min_gap = 1000;
  // A run ends once its returned policy reaches this optimality (unset: at its budget).
  std::optional<double> stop_at = 0.99;
  // For levels given as files (spec or table): their base, a catalogue name or file (empty:
  // the spec's base: line).
  std::string base;
};

// A level, resolved once and shared read-only by its runs.
struct ComparisonLevel {
  std::string name;
  std::shared_ptr<const envs::Environment> env;
  std::shared_ptr<const envs::Environment> base_env;
  std::shared_ptr<const envs::TabularMdp> mdp;
  double optimal_return = 0.0;
  envs::PolicyTable pi_old;           // the base's exact optimum, softened (ERPO's pi_old)
  std::vector<double> base_q_values;  // the base's Q*_0 [S x A]
  std::vector<double> base_values;    // the base's V*_0 [S]
  core::ErpoParams erpo_params;
  core::ErpoParams erpo_mc_params;  // "erpo-mc"'s
};
// Whether `method` is ERPO in one of its fitness modes (erpo, erpo-mc).
inline bool IsErpo(const std::string& method) { return method == "erpo" || method == "erpo-mc"; }

// Builds the level and its base (from the catalogue, or a file and settings.base), their optima,
// and ERPO's parameters.
absl::StatusOr<ComparisonLevel> PrepareComparisonLevel(const std::string& level,
                                                       const ComparisonSettings& settings);

// Checks every override and method name before any run starts. Errors are InvalidArgument
// and say what is allowed.
absl::Status ValidateComparison(const std::vector<std::string>& methods,
                                const ComparisonLevel& level, const ComparisonSettings& settings);

struct RunKey {
  std::string level;
  std::string method;
  int seed = 1;
  friend bool operator<(const RunKey& a, const RunKey& b) {
    return std::tie(a.level, a.method, a.seed) < std::tie(b.level, b.method, b.seed);
  }
  friend bool operator==(const RunKey&, const RunKey&) = default;
};

// One checkpoint of a learning curve. `seconds` is training time only (evaluations are not
// counted); optimality is exact: eta(policy) / eta*.
struct CurvePoint {
  int64_t env_steps = 0;
  double seconds = 0.0;
  double optimality = 0.0;         // the policy the method acts with (see RunResult::returned)
  double greedy_optimality = 0.0;  // its greedy (argmax) policy
  friend bool operator==(const CurvePoint&, const CurvePoint&) = default;
};

// The outcome of one run, one line of a results file.
struct RunResult {
  RunKey key;
  int64_t budget = 0;
  std::string preset;
  std::optional<double> stop_at;  // ComparisonSettings::stop_at of the run
  double optimal_return = 0.0;
  // Which curve column the thresholds and final figures use: the policy the method learns, with
  // no exploration added: "current" for ERPO (pi_train, what Algorithm 1 returns), PPO and A2C
  // (their softmax policy); "greedy" for DQN (argmax Q; its epsilon-greedy policy only
  // explores) and the planners.
  std::string returned;
  std::vector<CurvePoint> curve;
  std::optional<int64_t> steps_to[2];  // first checkpoint at or above 0.95 / 0.99
  std::optional<double> seconds_to[2];
  double final_optimality = 0.0;  // of the returned policy at the end of the run
  double final_greedy_optimality = 0.0;
  int64_t env_steps = 0;
  double wall_seconds = 0.0;  // training time of the whole run, evaluations excluded
  std::vector<std::pair<std::string, std::string>> parameters;  // the method's resolved settings
  // Planners: the plan from the start and the search work; GridWorld: expected path length
  // (step cap - expected return, meaningful when every start reaches the goal).
  std::optional<int64_t> plan_length;
  std::optional<int64_t> nodes_expanded;
  std::optional<double> path_length;
  std::string error;
  friend bool operator==(const RunResult&, const RunResult&) = default;
};

inline constexpr double kThresholds[2] = {0.95, 0.99};

nlohmann::json RunResultToJson(const RunResult& result);
// Fails (InvalidArgument, saying which field) on a line `erpo compare` did not write.
absl::StatusOr<RunResult> RunResultFromJson(const nlohmann::json& json);

// Runs `key.method` on `level` within `budget` env steps. Never throws; failures are in
// RunResult::error. `progress`, when given, is updated with the env steps taken so far.
RunResult RunMethod(const ComparisonLevel& level, const RunKey& key, int64_t budget,
                    const ComparisonSettings& settings, std::atomic<int64_t>* progress = nullptr);

// Summary of one (level, method) over its seeds.
struct MethodSummary {
  std::string level;
  std::string method;
  int runs = 0;
  std::vector<double> steps_to[2];  // of the runs that reached each threshold
  std::vector<double> seconds_to[2];
  std::vector<double> final_optimality;
  std::vector<double> path_length;
  // Median env steps to 0.95 over all runs, counting a run that never reached as +infinity
  // (unset when at least half did not reach): the figure the ERPO-vs-best comparison uses.
  std::optional<double> median_steps_to_95;
};
MethodSummary Summarise(const std::string& level, const std::string& method,
                        const std::vector<RunResult>& runs);

// "mean ± sd" of `values` with "(k/n)" when only k of n runs are in it; "not reached" if none.
std::string MeanSpread(const std::vector<double>& values, int runs);

}  // namespace erpo::experiments

#endif  // ERPO_EXPERIMENTS_COMPARISON_H_
