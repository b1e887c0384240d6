#include "experiments/baselines/actor_critic.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/status_macros.h"

namespace erpo::baselines {
namespace {

constexpr uint64_t kActionStream = 0x61637473;  // "acts"

}  // namespace

void RolloutBuffer::Resize(int n_steps_in, int n_envs_in) {
  n_steps = n_steps_in;
  n_envs = n_envs_in;
  const auto n = static_cast<size_t>(n_steps) * static_cast<size_t>(n_envs);
  states.assign(n, 0);
  actions.assign(n, 0);
  rewards.assign(n, 0.0);
  dones.assign(n, 0);
  values.assign(n, 0.0);
  log_probs.assign(n, 0.0);
  last_values.assign(static_cast<size_t>(n_envs), 0.0);
  advantages.assign(n, 0.0);
  returns.assign(n, 0.0);
}

void ComputeGae(double gamma, double gae_lambda, RolloutBuffer& buffer) {
  const int n_envs = buffer.n_envs;
  for (int env = 0; env < n_envs; ++env) {
    double last_gae = 0.0;
    for (int step = buffer.n_steps - 1; step >= 0; --step) {
      const int i = step * n_envs + env;
      const double next_non_terminal = buffer.dones[i] != 0 ? 0.0 : 1.0;
      const double next_value =
          step == buffer.n_steps - 1 ? buffer.last_values[env] : buffer.values[i + n_envs];
      const double delta =
          buffer.rewards[i] + gamma * next_value * next_non_terminal - buffer.values[i];
      last_gae = delta + gamma * gae_lambda * next_non_terminal * last_gae;
      buffer.advantages[i] = last_gae;
      buffer.returns[i] = last_gae + buffer.values[i];
    }
  }
}

ActorCritic::ActorCritic(VectorEnv env, uint64_t seed)
    : env_(std::move(env)),
      num_states_(env_.num_states()),
      num_actions_(env_.num_actions()),
      params_(static_cast<size_t>(num_states_) * (num_actions_ + 1), 0.0),
      log_probs_(static_cast<size_t>(num_actions_), 0.0),
      probs_(static_cast<size_t>(num_actions_), 0.0) {
  action_rngs_.reserve(static_cast<size_t>(env_.num_envs()));
  for (int e = 0; e < env_.num_envs(); ++e) {
    action_rngs_.emplace_back(envs::StreamKey(seed, kActionStream, static_cast<uint64_t>(e)));
  }
}

absl::StatusOr<ActorCritic> ActorCritic::Create(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, int n_envs, uint64_t seed,
    const std::optional<WarmStart>& warm_start) {
  ERPO_ASSIGN_OR_RETURN(VectorEnv env, VectorEnv::Create(std::move(variants), n_envs, seed));
  ActorCritic ac(std::move(env), seed);
  if (!warm_start.has_value()) return ac;
  const int S = ac.num_states_;
  const int A = ac.num_actions_;
  const absl::Status policy_ok = warm_start->policy.Validate(S, A);
  if (!policy_ok.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("warm start policy: ", policy_ok.message()));
  }
  if (warm_start->values.size() != static_cast<size_t>(S)) {
    return absl::InvalidArgumentError(absl::StrCat("warm start values: ", warm_start->values.size(),
                                                   " entries for an environment of ", S,
                                                   " states"));
  }
  for (int s = 0; s < S; ++s) {
    if (!std::isfinite(warm_start->values[s])) {
      return absl::InvalidArgumentError(
          absl::StrCat("warm start values: state ", s, "'s value is not finite"));
    }
    ac.params_[ac.value_index(s)] = warm_start->values[s];
    for (int a = 0; a < A; ++a) {
      ac.params_[ac.logit_index(s, a)] =
          std::log(std::max(warm_start->policy(s, a), kWarmStartFloor));
    }
  }
  return ac;
}

void ActorCritic::LogProbabilities(int state, absl::Span<double> out) const {
  const double* z = params_.data() + logit_index(state, 0);
  double max_z = z[0];
  for (int a = 1; a < num_actions_; ++a) max_z = std::max(max_z, z[a]);
  double sum = 0.0;
  for (int a = 0; a < num_actions_; ++a) sum += std::exp(z[a] - max_z);
  const double log_normaliser = max_z + std::log(sum);
  for (int a = 0; a < num_actions_; ++a) out[a] = z[a] - log_normaliser;
}

void ActorCritic::CollectRollout(double gamma, RolloutBuffer& buffer) {
  const int n_envs = env_.num_envs();
  const absl::Span<double> log_probs = absl::MakeSpan(log_probs_);
  for (int step = 0; step < buffer.n_steps; ++step) {
    for (int e = 0; e < n_envs; ++e) {
      const int s = env_.state(e);
      LogProbabilities(s, log_probs);
      const int a = SampleIndex(
          num_actions_, [&](int b) { return std::exp(log_probs[b]); },
          action_rngs_[e].NextDouble());
      const VectorEnv::Transition t = env_.Step(e, a);
      const int i = step * n_envs + e;
      buffer.states[i] = s;
      buffer.actions[i] = a;
      buffer.log_probs[i] = log_probs[a];
      buffer.values[i] = value(s);
      buffer.rewards[i] = t.truncated ? t.reward + gamma * value(t.next_state) : t.reward;
      buffer.dones[i] = (t.terminal || t.truncated) ? 1 : 0;
    }
  }
  for (int e = 0; e < n_envs; ++e) buffer.last_values[e] = value(env_.state(e));
}

void ActorCritic::AddLossGradient(const RolloutBuffer& buffer, absl::Span<const int> samples,
                                  const LossSettings& settings, SparseGradient& gradient) {
  const int n = static_cast<int>(samples.size());
  if (n == 0) return;
  advantages_.resize(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) advantages_[k] = buffer.advantages[samples[k]];
  if (settings.normalize_advantage && n > 1) {
    double mean = 0.0;
    for (const double x : advantages_) mean += x;
    mean /= n;
    double squares = 0.0;
    for (const double x : advantages_) squares += (x - mean) * (x - mean);
    const double scale = 1.0 / (std::sqrt(squares / (n - 1)) + 1e-8);  // torch.std is unbiased
    for (double& x : advantages_) x = (x - mean) * scale;
  }
  const double inv_n = 1.0 / n;
  const double entropy_weight = settings.ent_coef * inv_n;
  const double upper = 1.0 + settings.clip_range;
  const double lower = 1.0 - settings.clip_range;
  const absl::Span<double> log_probs = absl::MakeSpan(log_probs_);
  for (int k = 0; k < n; ++k) {
    const int i = samples[k];
    const int s = buffer.states[i];
    const int a = buffer.actions[i];
    LogProbabilities(s, log_probs);
    const double advantage = advantages_[k];
    // d loss / d log pi(a|s).
    double policy_weight = -advantage * inv_n;
    if (settings.clipped_surrogate) {
      // min(A r, A clip(r)) follows the clipped term, whose gradient is 0, exactly when r has
      // left the clip range in the direction the advantage pushes it.
      const double ratio = std::exp(log_probs[a] - buffer.log_probs[i]);
      const bool active = advantage >= 0.0 ? ratio <= upper : ratio >= lower;
      policy_weight = active ? policy_weight * ratio : 0.0;
    }
    double entropy = 0.0;
    for (int b = 0; b < num_actions_; ++b) {
      probs_[b] = std::exp(log_probs[b]);
      entropy -= probs_[b] * log_probs[b];
    }
    for (int b = 0; b < num_actions_; ++b) {
      const double p = probs_[b];
      // d log pi(a) / d z_b = [a == b] - pi_b;  d H / d z_b = -pi_b (log pi_b + H).
      const double g = policy_weight * ((b == a ? 1.0 : 0.0) - p) +
                       entropy_weight * p * (log_probs[b] + entropy);
      gradient.Add(logit_index(s, b), g);
    }
    gradient.Add(value_index(s), settings.vf_coef * 2.0 * (value(s) - buffer.returns[i]) * inv_n);
  }
}

envs::PolicyTable ActorCritic::CurrentPolicy() const {
  envs::PolicyTable policy(num_states_, num_actions_);
  std::vector<double> log_probs(static_cast<size_t>(num_actions_));
  for (int s = 0; s < num_states_; ++s) {
    LogProbabilities(s, absl::MakeSpan(log_probs));
    for (int a = 0; a < num_actions_; ++a) policy(s, a) = std::exp(log_probs[a]);
  }
  return policy;
}

std::vector<int> ActorCritic::GreedyActions() const {
  std::vector<int> actions(static_cast<size_t>(num_states_), 0);
  for (int s = 0; s < num_states_; ++s) {
    int best = 0;
    for (int a = 1; a < num_actions_; ++a) {
      if (logit(s, a) > logit(s, best)) best = a;
    }
    actions[s] = best;
  }
  return actions;
}

RolloutLearner::RolloutLearner(ActorCritic actor_critic, const Rollouts& rollouts, const LossSettings& loss)
    : ac_(std::move(actor_critic)), loss_(loss), rollouts_(rollouts) {
  buffer_.Resize(rollouts.n_steps, rollouts.n_envs);
}

void RolloutLearner::Train(int64_t steps) {
  const int64_t now = ac_.env_steps();
  const int64_t target =
      steps >= std::numeric_limits<int64_t>::max() - now ? std::numeric_limits<int64_t>::max() : now + steps;
  while (ac_.env_steps() < target && ac_.env_steps() < rollouts_.total_timesteps) {
    ac_.CollectRollout(rollouts_.gamma, buffer_);
    ComputeGae(rollouts_.gamma, rollouts_.gae_lambda, buffer_);
    Update();
  }
}

}  // namespace erpo::baselines
