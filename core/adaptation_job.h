#ifndef ERPO_CORE_ADAPTATION_JOB_H_
#define ERPO_CORE_ADAPTATION_JOB_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/erpo_params.h"
#include "core/model_fitness.h"
#include "core/policy_evaluator.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "rollout/batch.h"
#include "rollout/batch_source.h"

namespace erpo::core {

// What one iteration reports.
struct IterationRecord {
  int64_t iteration = 0;
  double w = 0.0;                 // the weight of pi_old this iteration sampled with
  double mean_return = 0.0;       // eta_i, the batch's mean undiscounted return
  int64_t episodes = 0;
  int64_t env_steps = 0;          // this iteration's
  int64_t total_env_steps = 0;    // so far
  int64_t states_updated = 0;
  // Whether the batch gave the update something to learn from (its fitness inputs not all
  // equal); the signal schedule moves w only after such a batch.
  bool signal = false;
  // On the last iteration of a finished job: which policy it returns ("final", "best",
  // "start"), the warning (empty when none) and whether it learnt nothing.
  std::string result;
  std::string warning;
  bool nothing_learnt = false;
  // Half the 95% confidence interval of mean_return as an estimate of the sampled policy's
  // expected return (1.96 standard errors): the figure to go by where no exact one is.
  double return_ci95 = 0.0;
  // Exact return (oracle) of the training policy after iteration `evaluated_iteration`'s update
  // and of its greedy policy, and their optimality, when this record carries an evaluation.
  // Inline (Options::background_evaluation off, or a small MDP) that is this iteration; in the
  // background the newest one finished since the last record, an earlier iteration's.
  std::optional<int64_t> evaluated_iteration;
  std::optional<double> train_return;
  std::optional<double> greedy_return;
  std::optional<double> train_optimality;
  std::optional<double> greedy_optimality;
};

// The ERPO algorithm for one job (ALGORITHM.md), without the sampling: it asks a BatchSource
// for each iteration's batch and applies the replicator update, the w schedule and the
// stopping rule. Thread-compatible.
class AdaptationJob {
 public:
  struct Options {
    ErpoParams params;
    std::shared_ptr<const envs::TabularMdp> mdp;  // the shifted environment (for bounds, oracle)
    envs::PolicyTable pi_old;                     // softened here if rows are one-hot
    // Oracle evaluation per iteration; off when optimal_return is unset.
    std::optional<double> optimal_return;
    // Which iterations evaluate pi_train exactly (with optimal_return): every eval_every-th, or
    // with 0 ("auto") those that keep the evaluation's work within kEvalShare of the sampling's,
    // counting an env step as kOutcomesPerStep outcome evaluations; the first and the last
    // always. A function of the env steps, so the same on a replay. The greedy policy's return is
    // evaluated with them, and with 0 also within kGreedyEvalShare where it is cheap (a
    // deterministic MDP: a path followed), which on small maps is every iteration.
    int64_t eval_every = 1;
    // Evaluate on a thread of the job's own so that iterations never wait for it (the last one
    // does, so the final record has the result's figures), where one evaluation is more than
    // kInlineEvalWork. Records then carry earlier iterations' evaluations. Off: every
    // evaluation is of its own iteration, as curves need (erpo compare).
    bool background_evaluation = false;
    envs::OracleOptions oracle;
    // The base environment's table, for the model fitness mode's prior (model_prior > 0).
    std::shared_ptr<const envs::TabularMdp> base_mdp;
  };

  // Which policy a finished job returns (params.guard).
  enum class ResultSource {
    kFinal,  // pi_train after the last iteration: Algorithm 1's output
    kBest,   // the final one was significantly worse than the start: the best batch's policy
    kStart,  // nothing sampled was as good as the start, exactly: pi_old
  };
  // A batch's estimate of its policy's expected return.
  struct ReturnEstimate {
    double mean = 0.0;
    double variance = 0.0;  // of one episode's return
    int64_t episodes = 0;
  };
  // Whether `a` is significantly below `b`: one-sided Welch z-test at 99% (z > 2.326); when
  // both batches are constant, any drop beyond rounding (1e-9 of `scale`).
  static bool SignificantlyBelow(const ReturnEstimate& a, const ReturnEstimate& b, double scale);
  // eval_every = 0: at most this share of the sampling's cost on exact evaluation...
  static constexpr double kEvalShare = 0.1;
  // ...with an env step costing about this many outcome evaluations: rollouts at 12-15e6
  // steps/s a thread on 10^5-10^6-state GridWorlds against the induction's 0.5-1e9 outcomes/s
  // on this machine (docs/BENCHMARKS.md "Cost growth"). At 100 the evaluations took 11.7% of a
  // 10^5-state run's wall time in CPU.
  static constexpr double kOutcomesPerStep = 50.0;
  // The greedy policy's return alone, where it is cheap (a deterministic MDP), within this share.
  static constexpr double kGreedyEvalShare = 0.02;
  // Evaluations up to this many outcome evaluations (0.2-0.4 ms) run inline even with
  // background_evaluation: the hand-over would cost more than they do.
  static constexpr double kInlineEvalWork = 2e5;
  // With eval_every = 0, an evaluation of up to this much work (0.1-0.2 s at the induction's
  // 0.5-1 G outcomes a second) is always made where it is wanted: pi_old's at creation, the
  // first and the last iteration's, the guard's exact check. A dearer one only within the budget: pi_old's and the guard's at the end if
  // the budget affords three evaluations, the last iteration's if it affords one; otherwise
  // the records carry the batch estimate alone (return_ci95).
  static constexpr double kCheapEvalWork = 1e8;

  static absl::StatusOr<std::unique_ptr<AdaptationJob>> Create(Options options);

  // Samples and applies one iteration. Fails when done() or when the source fails (the job's
  // state is then unchanged, so the iteration can be retried).
  absl::StatusOr<IterationRecord> RunIteration(rollout::BatchSource& source);

  bool done() const { return done_; }
  // Once done: "converged" (the stopping rule), "no_signal" (the stopping rule, but every
  // quiet batch had all fitness inputs equal, so nothing was learnt: typically no episode
  // reached a reward; a larger batch_size or slower schedule may help) or "max_iterations".
  const std::string& stop_reason() const { return stop_reason_; }
  // Once done, which policy the job returns, and a warning when that is not simply the final
  // pi_train or nothing was learnt (empty otherwise); nothing_learnt() when the result is the
  // start policy or the job stopped with no signal (the CLI's exit status 5).
  ResultSource result_source() const { return result_source_; }
  const std::string& warning() const { return warning_; }
  bool nothing_learnt() const;
  // Iteration 0's batch (with guard on, the reference: pi_old alone) and the best batch so far
  // (guard on only).
  const std::optional<ReturnEstimate>& start_estimate() const { return start_; }
  std::optional<ReturnEstimate> best_estimate() const;
  int64_t best_iteration() const { return best_ ? best_->iteration : -1; }
  int64_t iteration() const { return iteration_; }
  int64_t total_env_steps() const { return total_env_steps_; }
  // The CPU time the exact evaluations have taken so far, on whichever thread ran them (the
  // background evaluator's, the job's for the guard's checks), in seconds: the budget's
  // actual cost. Not part of a snapshot.
  double evaluation_cpu_seconds() const;
  const ErpoParams& params() const { return options_.params; }

  const envs::PolicyTable& pi_old() const { return options_.pi_old; }
  // pi_old's exact return (softened, as sampled), where the oracle runs (Options::optimal_return).
  const std::optional<double>& start_exact_return() const { return start_exact_return_; }
  const envs::PolicyTable& pi_new() const { return pi_new_; }
  // The weight the next iteration samples with; the training policy uses it. With guard on,
  // iteration 0 samples pi_old alone (w = 1) and the schedule starts at iteration 1.
  double CurrentWeight() const;
  // pi_train = w * pi_old + (1 - w) * pi_new with the current weight: Algorithm 1's output.
  envs::PolicyTable TrainingPolicy() const;
  // What the job returns: TrainingPolicy() until it is done, then per result_source(). Also as
  // its pi_new and weight (the result is ResultWeight() * pi_old + (1 - w) * ResultPiNew()).
  envs::PolicyTable ResultPolicy() const;
  const envs::PolicyTable& ResultPiNew() const;
  double ResultWeight() const;
  // w * pi_old + (1 - w) * pi_new for tables of one shape.
  static envs::PolicyTable MixPolicies(const envs::PolicyTable& pi_old, envs::PolicyTable pi_new, double w);
  // The greedy policy of the result, one-hot.
  envs::PolicyTable GreedyPolicy() const;
  // The states whose pi_new rows the last iteration changed (what a sampler must refresh).
  absl::Span<const int32_t> last_changed_states() const { return changed_states_; }

  // The job's evolving state (iteration, counters, stopping-rule state, pi_new) as bytes, for
  // the durable store; Restore on a job created with the same Options continues exactly where
  // the snapshot was taken (same results bit for bit). Restore fails with INVALID_ARGUMENT on
  // bytes that are not a snapshot of this job's shape, leaving the job unchanged.
  std::string Snapshot() const;
  absl::Status Restore(absl::string_view snapshot);

 private:
  // Whether this iteration's record gets pi_train's exact return (Options::eval_every).
  // `work` is one evaluation's, in outcome evaluations; `share` the budget's share.
  bool EvaluatesIteration(const IterationRecord& record, double work, double share) const;
  // The budget's outcome evaluations after `steps` env steps (eval_every = 0).
  static double EvalBudget(int64_t steps, double share) { return share * kOutcomesPerStep * static_cast<double>(steps); }
  // pi_train's exact return, its CPU time counted in inline_eval_ns_.
  absl::StatusOr<double> ExactReturn(const envs::PolicyTable& policy);
  // Whether the guard's exact check (pi_old's and the result's exact returns) is made.
  bool GuardEvaluatesExactly() const;
  explicit AdaptationJob(Options options);
  // Adds the scheduled evaluation of the iteration just applied, or one finished since.
  void Evaluate(IterationRecord& record);
  // Whether the job stopped with no_signal and its last batch did no better than its first.
  bool NoSignalAndNoGain() const;
  // Sets result_source_ and warning_ once the job is done.
  void ChooseResult(const ReturnEstimate& last);

  Options options_;
  envs::PolicyTable pi_new_;
  int64_t iteration_ = 0;
  int64_t total_env_steps_ = 0;
  std::optional<double> previous_return_;
  int quiet_iterations_ = 0;
  int flat_quiet_iterations_ = 0;  // of the quiet ones, those whose batch had no signal
  bool done_ = false;
  std::string stop_reason_;
  std::vector<int32_t> changed_states_;
  bool all_changed_ = true;
  int64_t schedule_steps_ = 0;   // steps w has taken (the iteration count under kFixed)
  int no_signal_streak_ = 0;     // consecutive iterations without signal
  std::optional<double> start_exact_return_;  // pi_old's, where the oracle runs
  // The result's exact return as the guard's check computed it (the last record reuses it).
  std::optional<double> result_exact_return_;
  std::optional<ReturnEstimate> start_;
  struct Best {
    ReturnEstimate estimate;
    int64_t iteration = 0;
    double w = 1.0;
    envs::PolicyTable pi_new;  // as that iteration sampled it
  };
  std::optional<Best> best_;
  ResultSource result_source_ = ResultSource::kFinal;
  std::string warning_;
  std::unique_ptr<EmpiricalModel> model_;  // fitness_mode=model
  std::unique_ptr<PolicyEvaluator> evaluator_;  // with optimal_return
  bool evaluate_inline_ = true;
  double oracle_work_ = 0.0;  // envs::OracleWork of the MDP: a pass over it, so once
  int64_t inline_eval_ns_ = 0;  // CPU of the exact evaluations made on the job's thread outside evaluator_
};

// "final", "best" or "start".
const char* ResultSourceName(AdaptationJob::ResultSource source);

// (1 - eps) * onehot + eps / A for rows that are one-hot; other rows unchanged.
// Takes the table by value so a caller that moves it in pays for no copy.
envs::PolicyTable SoftenOneHotRows(envs::PolicyTable policy, double eps_soft);

}  // namespace erpo::core

#endif  // ERPO_CORE_ADAPTATION_JOB_H_
