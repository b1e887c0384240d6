#include "core/adaptation_job.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "base/cpu_time.h"
#include "base/status_macros.h"
#include "core/replicator.h"

namespace erpo::core {

envs::PolicyTable SoftenOneHotRows(envs::PolicyTable policy, double eps_soft) {
  const int num_actions = policy.num_actions();
  for (int s = 0; s < policy.num_states(); ++s) {
    absl::Span<double> row = policy.row(s);
    int ones = 0;
    int zeros = 0;
    for (const double p : row) {
      ones += p == 1.0;
      zeros += p == 0.0;
    }
    if (ones != 1 || zeros != num_actions - 1) continue;
    for (double& p : row) p = (1.0 - eps_soft) * p + eps_soft / num_actions;
  }
  return policy;
}

AdaptationJob::AdaptationJob(Options options) : options_(std::move(options)) {
  pi_new_ = options_.params.pi_new_start == PiNewStart::kOld
                ? options_.pi_old
                : envs::PolicyTable::Uniform(options_.mdp->num_states(), options_.mdp->num_actions());
  if (options_.params.ModelFitness()) {
    model_ = std::make_unique<EmpiricalModel>(options_.mdp, options_.params.gamma, options_.base_mdp,
                                              options_.params.model_prior);
  }
}

const char* ResultSourceName(AdaptationJob::ResultSource source) {
  switch (source) {
    case AdaptationJob::ResultSource::kFinal: return "final";
    case AdaptationJob::ResultSource::kBest: return "best";
    case AdaptationJob::ResultSource::kStart: return "start";
  }
  return "final";
}

double AdaptationJob::CurrentWeight() const {
  if (options_.params.guard && iteration_ == 0) return 1.0;
  return options_.params.WeightAt(schedule_steps_);
}

bool AdaptationJob::SignificantlyBelow(const ReturnEstimate& a, const ReturnEstimate& b, double scale) {
  const double drop = b.mean - a.mean;
  if (!(drop > 0.0) || a.episodes < 1 || b.episodes < 1) return false;
  const double se = std::sqrt(a.variance / static_cast<double>(a.episodes) + b.variance / static_cast<double>(b.episodes));
  if (se == 0.0) return drop > 1e-9 * scale;
  constexpr double kZ99 = 2.326;  // one-sided 99%
  return drop / se > kZ99;
}

std::optional<AdaptationJob::ReturnEstimate> AdaptationJob::best_estimate() const {
  if (!best_) return std::nullopt;
  return best_->estimate;
}

bool AdaptationJob::NoSignalAndNoGain() const {
  // A no_signal stop learnt nothing unless its last batch did better than the first (a
  // deterministic level can converge to batches whose episodes all return the same).
  if (stop_reason_ != "no_signal") return false;
  if (!start_ || !previous_return_) return true;
  return !(*previous_return_ > start_->mean + 1e-9 * options_.mdp->return_scale());
}

bool AdaptationJob::nothing_learnt() const {
  if (!done_) return false;
  if (NoSignalAndNoGain() || result_source_ == ResultSource::kStart) return true;
  // The best batch was the reference itself: pi_old alone.
  return result_source_ == ResultSource::kBest && best_ && best_->w == 1.0;
}

const envs::PolicyTable& AdaptationJob::ResultPiNew() const {
  if (done_ && result_source_ == ResultSource::kBest && best_) return best_->pi_new;
  if (done_ && result_source_ == ResultSource::kStart) return options_.pi_old;
  return pi_new_;
}

double AdaptationJob::ResultWeight() const {
  if (done_ && result_source_ == ResultSource::kBest && best_) return best_->w;
  if (done_ && result_source_ == ResultSource::kStart) return 1.0;
  return CurrentWeight();
}

envs::PolicyTable AdaptationJob::ResultPolicy() const {
  return MixPolicies(options_.pi_old, ResultPiNew(), ResultWeight());
}

void AdaptationJob::ChooseResult(const ReturnEstimate& last) {
  result_source_ = ResultSource::kFinal;
  warning_.clear();
  const double scale = options_.mdp->return_scale();
  if (NoSignalAndNoGain()) {
    warning_ =
        "no batch of the last iterations gave the update anything to learn from (typically no episode reached a "
        "reward), so pi_new learnt nothing there; try fitness_mode=model, a larger batch_size or a smaller nu";
  }
  if (!options_.params.guard || !start_) return;
  if (SignificantlyBelow(last, *start_, scale)) result_source_ = ResultSource::kBest;
  if (!start_exact_return_ && GuardEvaluatesExactly()) {
    auto r = ExactReturn(options_.pi_old);
    if (r.ok()) start_exact_return_ = *r;
  }
  if (start_exact_return_ && GuardEvaluatesExactly()) {
    auto exact = [&]() -> std::optional<double> {
      auto r = ExactReturn(ResultPolicy());
      return r.ok() ? std::optional<double>(*r) : std::nullopt;
    };
    const double tolerance = 1e-9 * scale;
    std::optional<double> result = exact();
    if (result && *result < *start_exact_return_ - tolerance && result_source_ == ResultSource::kFinal) {
      result_source_ = ResultSource::kBest;
      result = exact();
    }
    if (result && *result < *start_exact_return_ - tolerance) {
      result_source_ = ResultSource::kStart;
      result = start_exact_return_;
    }
    result_exact_return_ = result;
  }
  const std::string advice = "; try fitness_mode=model, a larger batch_size or a smaller nu";
  if (result_source_ == ResultSource::kBest) {
    warning_ = absl::StrCat("the final policy's return (", last.mean,
                            " a batch) was below the start policy's; returning the best policy sampled, from iteration ",
                            best_->iteration, " (", best_->estimate.mean, " a batch)",
                            best_->w == 1.0 ? ": the start policy itself" : "", advice);
  } else if (result_source_ == ResultSource::kStart) {
    warning_ = absl::StrCat("no policy sampled was exactly as good as the start policy; returning the start policy",
                            advice);
  }
}

bool AdaptationJob::EvaluatesIteration(const IterationRecord& record, double work, double share) const {
  const bool first_or_last = record.iteration == 0 || done_;
  if (options_.eval_every > 0) return first_or_last || record.iteration % options_.eval_every == 0;
  if (first_or_last && work <= kCheapEvalWork) return true;
  if (done_ && work <= EvalBudget(record.total_env_steps, share)) return true;
  // Another evaluation each time the budget, `share` of the steps' cost so far, grows past
  // another multiple of one evaluation's work: stateless, so a restored job keeps the schedule.
  work = std::max(1.0, work);
  const double before = EvalBudget(record.total_env_steps - record.env_steps, share);
  const double after = EvalBudget(record.total_env_steps, share);
  return std::floor(after / work) > std::floor(before / work);
}

bool AdaptationJob::GuardEvaluatesExactly() const {
  if (!options_.optimal_return) return false;
  const double work = oracle_work_;
  return options_.eval_every > 0 || work <= kCheapEvalWork || 3.0 * work <= EvalBudget(total_env_steps_, kEvalShare);
}

absl::StatusOr<std::unique_ptr<AdaptationJob>> AdaptationJob::Create(Options options) {
  if (options.mdp == nullptr) return absl::InvalidArgumentError("an adaptation job needs an MDP");
  ERPO_RETURN_IF_ERROR(ValidateErpoParams(options.params, options.mdp->num_actions()));
  ERPO_RETURN_IF_ERROR(options.pi_old.Validate(options.mdp->num_states(), options.mdp->num_actions()));
  if (options.optimal_return && !envs::OptimalityDefined(*options.optimal_return)) {
    return absl::FailedPreconditionError(
        "optimality is undefined when the optimal return is 0 (docs/ALGORITHM.md, \"Optimality\"); run without "
        "exact evaluation (erpo run --no-eval) or shift the rewards");
  }
  // A base given as a policy has no table: the model starts empty (docs/ALGORITHM.md).
  if (options.base_mdp == nullptr) options.params.model_prior = 0.0;
  if (options.params.model_prior > 0.0) {
    if (options.base_mdp->num_states() != options.mdp->num_states() ||
        options.base_mdp->num_actions() != options.mdp->num_actions()) {
      return absl::InvalidArgumentError("model_prior: the base environment's states and actions differ from the target's");
    }
  }
  options.pi_old = SoftenOneHotRows(std::move(options.pi_old), options.params.eps_soft);
  std::optional<double> start_exact;
  const double oracle_work = static_cast<double>(envs::OracleWork(*options.mdp));
  // The guard's reference, and what erpo run prints first; a dear one only at the end, within
  // the budget (kCheapEvalWork).
  int64_t start_eval_ns = 0;
  if (options.optimal_return && (options.eval_every > 0 || oracle_work <= kCheapEvalWork)) {
    const int64_t began = base::ThreadCpuNanos();
    auto r = envs::ExpectedReturn(*options.mdp, options.pi_old, options.oracle);
    if (r.ok()) start_exact = *r;
    start_eval_ns = base::ThreadCpuNanos() - began;
  }
  auto job = std::unique_ptr<AdaptationJob>(new AdaptationJob(std::move(options)));
  job->start_exact_return_ = start_exact;
  job->inline_eval_ns_ = start_eval_ns;
  job->oracle_work_ = oracle_work;
  const Options& o = job->options_;
  if (o.optimal_return) {
    job->evaluator_ = std::make_unique<PolicyEvaluator>(o.mdp, *o.optimal_return, o.oracle);
    job->evaluate_inline_ =
        !o.background_evaluation || oracle_work <= kInlineEvalWork;
  }
  return job;
}

envs::PolicyTable AdaptationJob::MixPolicies(const envs::PolicyTable& pi_old, envs::PolicyTable pi_new,
                                             double w) {
  for (int s = 0; s < pi_new.num_states(); ++s) {
    absl::Span<double> row = pi_new.row(s);
    const absl::Span<const double> old_row = pi_old.row(s);
    for (int a = 0; a < pi_new.num_actions(); ++a) row[a] = w * old_row[a] + (1.0 - w) * row[a];
  }
  return pi_new;
}

absl::StatusOr<double> AdaptationJob::ExactReturn(const envs::PolicyTable& policy) {
  const int64_t began = base::ThreadCpuNanos();
  absl::StatusOr<double> r = envs::ExpectedReturn(*options_.mdp, policy, options_.oracle);
  inline_eval_ns_ += base::ThreadCpuNanos() - began;
  return r;
}

double AdaptationJob::evaluation_cpu_seconds() const {
  return static_cast<double>(inline_eval_ns_) * 1e-9 + (evaluator_ != nullptr ? evaluator_->cpu_seconds() : 0.0);
}

envs::PolicyTable AdaptationJob::TrainingPolicy() const {
  return MixPolicies(options_.pi_old, pi_new_, CurrentWeight());
}

namespace {

// Snapshot layout: magic, version, then fixed-width little-endian fields (this project runs
// on little-endian machines; the magic catches anything else), then pi_new row-major, then
// (version 2) the schedule, the guard's estimates and best policy, the result, and the model's
// counts.
constexpr uint32_t kSnapshotMagic = 0x4f505245;  // "ERPO"
constexpr uint32_t kSnapshotVersion = 2;

template <typename T>
void Put(std::string& out, T value) {
  out.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

template <typename T>
bool Get(absl::string_view& in, T* value) {
  if (in.size() < sizeof(T)) return false;
  std::memcpy(value, in.data(), sizeof(T));
  in.remove_prefix(sizeof(T));
  return true;
}

void PutEstimate(std::string& out, const std::optional<AdaptationJob::ReturnEstimate>& e) {
  Put(out, static_cast<uint8_t>(e.has_value()));
  const AdaptationJob::ReturnEstimate v = e.value_or(AdaptationJob::ReturnEstimate{});
  Put(out, v.mean);
  Put(out, v.variance);
  Put(out, v.episodes);
}

bool GetEstimate(absl::string_view& in, std::optional<AdaptationJob::ReturnEstimate>* e) {
  uint8_t has = 0;
  AdaptationJob::ReturnEstimate v;
  if (!Get(in, &has) || !Get(in, &v.mean) || !Get(in, &v.variance) || !Get(in, &v.episodes)) return false;
  *e = has != 0 ? std::optional<AdaptationJob::ReturnEstimate>(v) : std::nullopt;
  return v.episodes >= 0;
}

bool GetTable(absl::string_view& in, int states, int actions, envs::PolicyTable* table) {
  const size_t values = static_cast<size_t>(states) * static_cast<size_t>(actions);
  if (in.size() < values * sizeof(double)) return false;
  envs::PolicyTable t(states, actions);
  for (int s = 0; s < states; ++s) {
    for (double& p : t.row(s)) Get(in, &p);
  }
  if (!t.Validate(states, actions).ok()) return false;
  *table = std::move(t);
  return true;
}

}  // namespace

constexpr size_t kSnapshotFixedBytes = 256;

std::string AdaptationJob::Snapshot() const {
  std::string out;
  const auto probabilities = pi_new_.data();
  // Reserved whole (the fixed fields take under 256 bytes): growing a 64 MB string by doubling
  // would hold both buffers at once.
  out.reserve(kSnapshotFixedBytes + stop_reason_.size() + warning_.size() + probabilities.size() * sizeof(double) +
              (best_ ? best_->pi_new.data().size() * sizeof(double) : 0) +
              (model_ != nullptr ? model_->AppendedBytes() : 0));
  Put(out, kSnapshotMagic);
  Put(out, kSnapshotVersion);
  Put(out, static_cast<int32_t>(pi_new_.num_states()));
  Put(out, static_cast<int32_t>(pi_new_.num_actions()));
  Put(out, iteration_);
  Put(out, total_env_steps_);
  Put(out, static_cast<uint8_t>(previous_return_.has_value()));
  Put(out, previous_return_.value_or(0.0));
  Put(out, static_cast<int32_t>(quiet_iterations_));
  Put(out, static_cast<int32_t>(flat_quiet_iterations_));
  Put(out, static_cast<uint8_t>(done_));
  Put(out, static_cast<uint32_t>(stop_reason_.size()));
  out += stop_reason_;
  for (const double p : probabilities) Put(out, p);
  Put(out, schedule_steps_);
  Put(out, static_cast<int32_t>(no_signal_streak_));
  PutEstimate(out, start_);
  PutEstimate(out, best_estimate());
  if (best_) {
    Put(out, best_->iteration);
    Put(out, best_->w);
    for (const double p : best_->pi_new.data()) Put(out, p);
  }
  Put(out, static_cast<uint8_t>(result_source_));
  Put(out, static_cast<uint32_t>(warning_.size()));
  out += warning_;
  if (model_ != nullptr) model_->AppendTo(&out);
  return out;
}

absl::Status AdaptationJob::Restore(absl::string_view snapshot) {
  const auto bad = [](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat("not a snapshot of this job: ", what));
  };
  uint32_t magic = 0, version = 0, reason_size = 0;
  int32_t states = 0, actions = 0, quiet = 0, flat_quiet = 0;
  int64_t iteration = 0, steps = 0;
  uint8_t has_previous = 0, done = 0;
  double previous = 0.0;
  if (!Get(snapshot, &magic) || magic != kSnapshotMagic) return bad("magic");
  if (!Get(snapshot, &version) || version != kSnapshotVersion) return bad("version");
  if (!Get(snapshot, &states) || !Get(snapshot, &actions) || states != pi_new_.num_states() ||
      actions != pi_new_.num_actions()) {
    return bad("policy shape");
  }
  if (!Get(snapshot, &iteration) || !Get(snapshot, &steps) || !Get(snapshot, &has_previous) ||
      !Get(snapshot, &previous) || !Get(snapshot, &quiet) || !Get(snapshot, &flat_quiet) ||
      !Get(snapshot, &done) || !Get(snapshot, &reason_size) || snapshot.size() < reason_size) {
    return bad("truncated header");
  }
  if (iteration < 0 || steps < 0 || quiet < 0 || flat_quiet < 0) return bad("negative counter");
  const std::string reason(snapshot.substr(0, reason_size));
  snapshot.remove_prefix(reason_size);
  envs::PolicyTable pi_new;
  if (!GetTable(snapshot, states, actions, &pi_new)) return bad("pi_new");
  int64_t schedule_steps = 0;
  int32_t streak = 0;
  std::optional<ReturnEstimate> start, best_estimate;
  if (!Get(snapshot, &schedule_steps) || !Get(snapshot, &streak) || !GetEstimate(snapshot, &start) ||
      !GetEstimate(snapshot, &best_estimate) || schedule_steps < 0 || streak < 0) {
    return bad("schedule or estimates");
  }
  std::optional<Best> best;
  if (best_estimate) {
    best = Best{};  // not emplace(): clang finds Best not default-constructible there
    best->estimate = *best_estimate;
    if (!Get(snapshot, &best->iteration) || !Get(snapshot, &best->w) || !(best->w >= 0.0 && best->w <= 1.0) ||
        !GetTable(snapshot, states, actions, &best->pi_new)) {
      return bad("best policy");
    }
  }
  uint8_t source = 0;
  uint32_t warning_size = 0;
  if (!Get(snapshot, &source) || source > static_cast<uint8_t>(ResultSource::kStart) ||
      !Get(snapshot, &warning_size) || snapshot.size() < warning_size) {
    return bad("result");
  }
  std::string warning(snapshot.substr(0, warning_size));
  snapshot.remove_prefix(warning_size);
  std::unique_ptr<EmpiricalModel> model;
  if (model_ != nullptr) {  // restored aside, so a bad snapshot leaves the job unchanged
    model = std::make_unique<EmpiricalModel>(*model_);
    ERPO_RETURN_IF_ERROR(model->Restore(&snapshot));
  }
  if (!snapshot.empty()) return bad("trailing bytes");
  if (model != nullptr) model_ = std::move(model);
  schedule_steps_ = schedule_steps;
  no_signal_streak_ = streak;
  start_ = start;
  best_ = std::move(best);
  result_source_ = static_cast<ResultSource>(source);
  warning_ = std::move(warning);
  pi_new_ = std::move(pi_new);
  iteration_ = iteration;
  total_env_steps_ = steps;
  previous_return_ = has_previous != 0 ? std::optional<double>(previous) : std::nullopt;
  quiet_iterations_ = quiet;
  flat_quiet_iterations_ = flat_quiet;
  done_ = done != 0;
  stop_reason_ = reason;
  changed_states_.clear();
  all_changed_ = true;  // a sampler must take every row again
  return absl::OkStatus();
}

envs::PolicyTable AdaptationJob::GreedyPolicy() const {
  return envs::PolicyTable::Deterministic(options_.mdp->num_actions(), ResultPolicy().GreedyActions());
}

absl::StatusOr<IterationRecord> AdaptationJob::RunIteration(rollout::BatchSource& source) {
  if (done_) return absl::FailedPreconditionError("the job is done: " + stop_reason_);
  const ErpoParams& params = options_.params;
  IterationRecord record;
  record.iteration = iteration_;
  record.w = CurrentWeight();
  rollout::SampleRequest request;
  request.iteration = iteration_;
  request.w = record.w;
  request.seed = params.seed;
  request.batch_size = params.batch_size;
  request.shard_size = params.ShardSize();
  request.pi_old = &options_.pi_old;
  request.pi_new = &pi_new_;
  request.changed_states = changed_states_;
  request.all_states_changed = all_changed_;

  rollout::BatchStatistics stats;
  if (params.AllowsSufficientStatistics()) {
    ERPO_ASSIGN_OR_RETURN(stats, source.SampleStatistics(request));
  } else {
    ERPO_ASSIGN_OR_RETURN(std::vector<rollout::EpisodeBatch> shards, source.SampleEpisodes(request));
    // Exponential fitness: standardise by the batch's episode returns, then accumulate phi.
    rollout::FixedSum sum;
    int64_t n = 0;
    for (const auto& shard : shards) {
      for (const double g : shard.returns) {
        sum.Add(g);
        ++n;
      }
    }
    const double mean = n > 0 ? sum.Mean(n) : 0.0;
    rollout::FixedSum squares;
    for (const auto& shard : shards) {
      // FixedSum takes |x| < 2^30, so a square is capped below that: a return more than 2^15
      // from the mean (within the MDP's return bounds, say Gymnasium CliffWalking's falls)
      // overflowed its rounding, undefined behaviour. Smaller squares are summed as before,
      // bit for bit.
      constexpr double kMaxSquare = rollout::FixedSum::kMaxMagnitude / 2;
      for (const double g : shard.returns) squares.Add(std::min((g - mean) * (g - mean), kMaxSquare));
    }
    const double stddev = n > 1 ? std::sqrt(squares.Mean(n)) : 0.0;
    rollout::FirstVisitAccumulator accumulator(options_.mdp->num_states(), options_.mdp->num_actions(),
                                            params.fitness_mode, params.gamma);
    accumulator.SetExponentialTransform(mean, stddev, params.beta);
    for (const auto& shard : shards) accumulator.AddBatch(shard, options_.mdp->reward_terms());
    stats = accumulator.Take();
  }
  if (stats.episodes != params.batch_size) {
    return absl::InternalError(absl::StrCat("batch source returned ", stats.episodes,
                                            " episodes; the batch has ", params.batch_size));
  }

  if (model_ != nullptr) {  // first-visit steps and counts in; the model's returns-to-go out
    model_->Add(stats.transitions);
    stats = model_->Fitness(stats, options_.pi_old, pi_new_, record.w);
  }
  const AffineFitness phi = FitnessFor(params, stats, options_.mdp->return_lower_bound());
  record.signal = !phi.no_op && stats.max_value > stats.min_value;
  const ReturnEstimate estimate{stats.return_sum.Mean(stats.episodes), rollout::ReturnVariance(stats),
                                stats.episodes};
  if (iteration_ == 0) start_ = estimate;  // the guard's reference; also what no_signal is judged by
  if (params.guard) {
    if (!best_ || estimate.mean > best_->estimate.mean) best_ = Best{estimate, iteration_, record.w, pi_new_};
  }
  ReplicatorResult update = ReplicatorUpdate(stats, phi, params.alpha, params.p_floor, &pi_new_);
  changed_states_ = std::move(update.updated_states);
  all_changed_ = false;

  record.mean_return = stats.return_sum.Mean(stats.episodes);
  record.return_ci95 = 1.96 * std::sqrt(estimate.variance / static_cast<double>(stats.episodes));
  record.episodes = stats.episodes;
  record.env_steps = stats.steps;
  total_env_steps_ += stats.steps;
  record.total_env_steps = total_env_steps_;
  record.states_updated = static_cast<int64_t>(changed_states_.size());

  // Stopping rule: quiet iterations counted once w is at its floor.
  const double scale = options_.mdp->return_scale();
  const bool at_floor = record.w <= params.w_floor;
  if (at_floor && previous_return_ &&
      std::abs(record.mean_return - *previous_return_) <= params.delta * scale) {
    ++quiet_iterations_;
    // A batch whose fitness inputs are all equal (say every episode returned 0) carries no
    // signal: the update was a no-op, so "quiet" means stuck, not converged.
    if (!(stats.max_value > stats.min_value)) ++flat_quiet_iterations_;
  } else {
    quiet_iterations_ = 0;
    flat_quiet_iterations_ = 0;
  }
  previous_return_ = record.mean_return;
  no_signal_streak_ = record.signal ? 0 : no_signal_streak_ + 1;
  // The schedule: the reference iteration (guard) takes no step; the signal schedule steps
  // only after a batch with signal.
  const bool reference = params.guard && iteration_ == 0;
  if (!reference && (params.schedule == WeightSchedule::kFixed || record.signal)) ++schedule_steps_;
  ++iteration_;
  if (quiet_iterations_ >= params.patience) {
    done_ = true;
    stop_reason_ = flat_quiet_iterations_ >= quiet_iterations_ ? "no_signal" : "converged";
  } else if (params.schedule == WeightSchedule::kSignal && !at_floor && no_signal_streak_ >= params.patience) {
    // w waits for signal that does not come: stop rather than sample pi_old until the cap.
    done_ = true;
    stop_reason_ = "no_signal";
  } else if (iteration_ >= params.max_iterations) {
    done_ = true;
    stop_reason_ = "max_iterations";
  }
  if (done_) {
    ChooseResult(estimate);
    record.result = ResultSourceName(result_source_);
    record.warning = warning_;
    record.nothing_learnt = nothing_learnt();
  }

  Evaluate(record);
  return record;
}

void AdaptationJob::Evaluate(IterationRecord& record) {
  if (evaluator_ == nullptr) return;
  const envs::TabularMdp& mdp = *options_.mdp;
  const bool evaluate = EvaluatesIteration(record, oracle_work_, kEvalShare);
  // On a deterministic MDP the greedy return is a path followed: about three passes over the
  // table (pi_train, its greedy actions) and the starts' paths, so it comes more often.
  const bool cheap_greedy =
      mdp.deterministic() && mdp.certain() && options_.eval_every == 0 &&
      EvaluatesIteration(record,
                         3.0 * mdp.num_pairs() + static_cast<double>(mdp.start_states().size()) * mdp.max_steps(),
                         kGreedyEvalShare);
  std::optional<PolicyEvaluation> evaluation;
  if (done_ && evaluate && result_exact_return_) {
    // The guard has just evaluated the result: only its greedy policy is left to do.
    if (!evaluate_inline_) evaluator_->Finish();  // an earlier iteration's, superseded
    evaluation = evaluator_->Evaluate(record.iteration, ResultPolicy(), /*train=*/false);
    evaluation->train_return = result_exact_return_;
    evaluation->train_optimality = envs::Optimality(*result_exact_return_, *options_.optimal_return);
  } else if (evaluate_inline_) {
    if (evaluate || cheap_greedy) evaluation = evaluator_->Evaluate(record.iteration, ResultPolicy(), evaluate);
  } else {
    if (evaluate || cheap_greedy) evaluator_->Offer(record.iteration, ResultPolicy(), evaluate);
    evaluation = done_ ? evaluator_->Finish() : evaluator_->Take();
  }
  if (!evaluation) return;
  record.evaluated_iteration = evaluation->iteration;
  record.train_return = evaluation->train_return;
  record.train_optimality = evaluation->train_optimality;
  record.greedy_return = evaluation->greedy_return;
  record.greedy_optimality = evaluation->greedy_optimality;
}

}  // namespace erpo::core
