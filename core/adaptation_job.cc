#include "core/adaptation_job.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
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
  pi_new_ = envs::PolicyTable::Uniform(options_.mdp->num_states(), options_.mdp->num_actions());
}

absl::StatusOr<std::unique_ptr<AdaptationJob>> AdaptationJob::Create(Options options) {
  if (options.mdp == nullptr) return absl::InvalidArgumentError("an adaptation job needs an MDP");
  ERPO_RETURN_IF_ERROR(ValidateErpoParams(options.params, options.mdp->num_actions()));
  ERPO_RETURN_IF_ERROR(options.pi_old.Validate(options.mdp->num_states(), options.mdp->num_actions()));
  if (options.optimal_return && !(*options.optimal_return > 0.0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "optimality needs a positive optimal return; got ", *options.optimal_return));
  }
  options.pi_old = SoftenOneHotRows(std::move(options.pi_old), options.params.eps_soft);
  return std::unique_ptr<AdaptationJob>(new AdaptationJob(std::move(options)));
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

envs::PolicyTable AdaptationJob::TrainingPolicy() const {
  return MixPolicies(options_.pi_old, pi_new_, CurrentWeight());
}

namespace {

// Snapshot layout: magic, version, then fixed-width little-endian fields (this project runs
// on little-endian machines; the magic catches anything else), then pi_new row-major.
constexpr uint32_t kSnapshotMagic = 0x4f505245;  // "ERPO"
constexpr uint32_t kSnapshotVersion = 1;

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

}  // namespace

std::string AdaptationJob::Snapshot() const {
  std::string out;
  const auto probabilities = pi_new_.data();
  out.reserve(64 + stop_reason_.size() + probabilities.size() * sizeof(double));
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
  const size_t values = static_cast<size_t>(states) * static_cast<size_t>(actions);
  if (snapshot.size() != values * sizeof(double)) return bad("policy size");
  envs::PolicyTable pi_new(states, actions);
  for (int s = 0; s < states; ++s) {
    for (double& p : pi_new.row(s)) Get(snapshot, &p);
  }
  ERPO_RETURN_IF_ERROR(pi_new.Validate(states, actions));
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
  return envs::PolicyTable::Deterministic(options_.mdp->num_actions(),
                                          TrainingPolicy().GreedyActions());
}

absl::StatusOr<IterationRecord> AdaptationJob::RunIteration(rollout::BatchSource& source) {
  if (done_) return absl::FailedPreconditionError("the job is done: " + stop_reason_);
  const ErpoParams& params = options_.params;
  IterationRecord record;
  record.iteration = iteration_;
  record.w = params.WeightAt(iteration_);
  rollout::SampleRequest request;
  request.iteration = iteration_;
  request.w = record.w;
  request.seed = params.seed;
  request.batch_size = params.batch_size;
  request.shard_size = params.shard_size;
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

  const AffineFitness phi = FitnessFor(params, stats, options_.mdp->return_lower_bound());
  ReplicatorResult update = ReplicatorUpdate(stats, phi, params.alpha, params.p_floor, &pi_new_);
  changed_states_ = std::move(update.updated_states);
  all_changed_ = false;

  record.mean_return = stats.return_sum.Mean(stats.episodes);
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
  ++iteration_;
  if (quiet_iterations_ >= params.patience) {
    done_ = true;
    stop_reason_ = flat_quiet_iterations_ >= quiet_iterations_ ? "no_signal" : "converged";
  } else if (iteration_ >= params.max_iterations) {
    done_ = true;
    stop_reason_ = "max_iterations";
  }

  if (options_.optimal_return) {
    const envs::PolicyTable train = TrainingPolicy();
    auto train_return = envs::ExpectedReturn(*options_.mdp, train, options_.oracle);
    auto greedy_return = envs::ExpectedReturn(*options_.mdp, train.GreedyActions(), options_.oracle);
    if (train_return.ok()) {
      record.train_return = *train_return;
      record.train_optimality = envs::Optimality(*train_return, *options_.optimal_return);
    }
    if (greedy_return.ok()) {
      record.greedy_return = *greedy_return;
      record.greedy_optimality = envs::Optimality(*greedy_return, *options_.optimal_return);
    }
  }
  return record;
}

}  // namespace erpo::core
