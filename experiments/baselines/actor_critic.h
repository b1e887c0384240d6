#ifndef ERPO_EXPERIMENTS_BASELINES_ACTOR_CRITIC_H_
#define ERPO_EXPERIMENTS_BASELINES_ACTOR_CRITIC_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "core/param_text.h"
#include "envs/policy_table.h"
#include "envs/random.h"
#include "envs/tabular_mdp.h"
#include "experiments/baselines/learner.h"
#include "experiments/baselines/table_optimizers.h"
#include "experiments/baselines/vector_env.h"

namespace erpo::baselines {

// What tabular PPO and A2C share: a logits table and a value table in place of SB3's networks,
// on-policy rollouts from a VectorEnv, SB3's GAE and the gradient of SB3's actor-critic loss.

// One rollout of n_steps per env, in SB3's layout: sample i = step * n_envs + env.
struct RolloutBuffer {
  int n_steps = 0;
  int n_envs = 0;
  std::vector<int> states;
  std::vector<int> actions;
  // The env's reward, plus gamma * V(next_state) when the step was truncated by the step cap:
  // SB3's bootstrap with the terminal observation on a TimeLimit truncation.
  std::vector<double> rewards;
  std::vector<uint8_t> dones;       // the episode ended with this step (terminal or truncated)
  std::vector<double> values;       // V(state) when the sample was collected
  std::vector<double> log_probs;    // log pi(action | state) when the sample was collected
  std::vector<double> last_values;  // per env: V of its state after the rollout
  std::vector<double> advantages;   // set by ComputeGae
  std::vector<double> returns;      // advantages + values, the value target

  // Sizes every array for n_steps x n_envs samples.
  void Resize(int n_steps_in, int n_envs_in);
  int size() const { return n_steps * n_envs; }
};

// SB3's RolloutBuffer.compute_returns_and_advantage: GAE(lambda) per env, backwards in time,
// cutting at every done; the last step bootstraps with last_values unless it was done. A
// truncated step is cut too; its bootstrap is already in its reward.
void ComputeGae(double gamma, double gae_lambda, RolloutBuffer& buffer);

// Which loss the gradient is of (SB3's names and meanings). The loss is a mean over the samples:
//   policy part: A2C -A * log pi(a|s); PPO -min(A * r, A * clip(r, 1 - c, 1 + c)) with
//                r = pi(a|s) / pi_collect(a|s);
//   entropy part: -ent_coef * H(pi(.|s));  value part: vf_coef * (return - V(s))^2.
// With normalize_advantage, A is standardised over the samples (torch's unbiased std + 1e-8;
// PPO skips it for a single sample, as SB3 does).
struct LossSettings {
  bool clipped_surrogate = false;  // true for PPO, false for A2C's plain policy gradient
  double clip_range = 0.2;
  bool normalize_advantage = false;
  double ent_coef = 0.0;
  double vf_coef = 0.5;
};

// The policy's and the critic's tables and the environment they are trained on. Parameters are
// one flat vector: logits row-major [S x A], then values [S], so that one optimizer step covers
// both tables as SB3's one optimizer covers the shared network. Thread-compatible.
class ActorCritic {
 public:
  // Logits start at 0 (uniform policy) and values at 0, or from `warm_start`: logits at
  // log(max(policy, kWarmStartFloor)) and values at warm_start->values. Randomness (action
  // sampling, the env) comes from `seed`.
  static absl::StatusOr<ActorCritic> Create(
      std::vector<std::shared_ptr<const envs::TabularMdp>> variants, int n_envs, uint64_t seed,
      const std::optional<WarmStart>& warm_start);

  // Probability given to a warm start's zero entries so their logits are finite: small enough
  // not to change the policy's return visibly, not so small that the learner cannot revive the
  // action (log(1e-6) = -13.8).
  static constexpr double kWarmStartFloor = 1e-6;

  int num_states() const { return num_states_; }
  int num_actions() const { return num_actions_; }
  int64_t num_params() const { return static_cast<int64_t>(params_.size()); }
  int64_t logit_index(int state, int action) const {
    return static_cast<int64_t>(state) * num_actions_ + action;
  }
  int64_t value_index(int state) const {
    return static_cast<int64_t>(num_states_) * num_actions_ + state;
  }
  double logit(int state, int action) const { return params_[logit_index(state, action)]; }
  double value(int state) const { return params_[value_index(state)]; }
  absl::Span<double> params() { return absl::MakeSpan(params_); }
  absl::Span<const double> params() const { return params_; }

  // log pi(.|state) into `out` (size A): the log-softmax of the state's logits.
  void LogProbabilities(int state, absl::Span<double> out) const;

  // Steps every env buffer.n_steps times with actions drawn from the current policy and fills
  // the buffer (not its advantages and returns: see ComputeGae). `buffer` must be Resized to
  // this learner's n_envs.
  void CollectRollout(double gamma, RolloutBuffer& buffer);

  // Adds to `gradient` (size num_params()) the gradient with respect to params() of the loss of
  // `settings` averaged over the buffer's samples `samples` (not empty). Touches only the
  // logits rows and values of the samples' states.
  void AddLossGradient(const RolloutBuffer& buffer, absl::Span<const int> samples,
                       const LossSettings& settings, SparseGradient& gradient);

  envs::PolicyTable CurrentPolicy() const;  // softmax of the logits
  std::vector<int> GreedyActions() const;   // argmax of the logits, lowest action on ties
  int64_t env_steps() const { return env_.env_steps(); }
  int num_envs() const { return env_.num_envs(); }

 private:
  ActorCritic(VectorEnv env, uint64_t seed);

  VectorEnv env_;
  int num_states_ = 0;
  int num_actions_ = 0;
  std::vector<double> params_;
  std::vector<envs::CounterRng> action_rngs_;  // one stream per env
  // Scratch, allocated once.
  std::vector<double> log_probs_;   // [A]
  std::vector<double> probs_;       // [A]
  std::vector<double> advantages_;  // one per sample of a minibatch
};


// The checks PPO's and A2C's parameters share (fields of the same names), with the errors of
// param_text::RangeError; each adds its own after these.
template <typename Params>
absl::Status ValidateRolloutParams(const Params& p) {
  using param_text::RangeError;
  if (p.n_envs < 1 || p.n_envs > 1024) return RangeError("n_envs", p.n_envs, "integers in [1, 1024]");
  if (!(p.learning_rate > 0.0 && p.learning_rate <= 1.0)) return RangeError("learning_rate", p.learning_rate, "(0, 1]");
  if (p.n_steps < 1 || p.n_steps > 1'000'000) return RangeError("n_steps", p.n_steps, "integers in [1, 1e6]");
  constexpr int64_t kMaxRolloutSamples = 10'000'000;  // a rollout's samples must fit in memory
  if (const int64_t samples = int64_t{p.n_steps} * p.n_envs; samples > kMaxRolloutSamples) {
    return absl::InvalidArgumentError(absl::StrCat("n_steps * n_envs = ", samples,
                                                   " is out of range; allowed: up to 1e7 samples a rollout"));
  }
  if (!(p.gamma > 0.0 && p.gamma <= 1.0)) return RangeError("gamma", p.gamma, "(0, 1]");
  if (!(p.gae_lambda >= 0.0 && p.gae_lambda <= 1.0)) return RangeError("gae_lambda", p.gae_lambda, "[0, 1]");
  if (!(p.ent_coef >= 0.0 && p.ent_coef <= 100.0)) return RangeError("ent_coef", p.ent_coef, "[0, 100]");
  if (!(p.vf_coef >= 0.0 && p.vf_coef <= 100.0)) return RangeError("vf_coef", p.vf_coef, "[0, 100]");
  if (!(p.max_grad_norm > 0.0 && p.max_grad_norm <= 1e12)) {
    return RangeError("max_grad_norm", p.max_grad_norm, "(0, 1e12]");
  }
  if (p.total_timesteps < 1 || p.total_timesteps > 1'000'000'000'000) {
    return RangeError("total_timesteps", static_cast<double>(p.total_timesteps), "integers in [1, 1e12]");
  }
  return absl::OkStatus();
}

// What PPO's and A2C's learners share: the actor-critic, a rollout buffer of n_steps x n_envs
// and the loss settings. Train collects rollouts with their GAE advantages and hands each to
// Update, the one part that differs. Thread-compatible.
class RolloutLearner : public Learner {
 public:
  // Rollouts until `steps` more env steps (or total_timesteps): the rollout in progress is
  // finished, so it may overshoot by less than one.
  void Train(int64_t steps) final;
  int64_t env_steps() const final { return ac_.env_steps(); }
  envs::PolicyTable CurrentPolicy() const final { return ac_.CurrentPolicy(); }
  std::vector<int> GreedyActions() const final { return ac_.GreedyActions(); }

 protected:
  struct Rollouts {
    int n_steps = 0;
    int n_envs = 0;
    double gamma = 0.99;
    double gae_lambda = 0.95;
    int64_t total_timesteps = 0;
  };
  RolloutLearner(ActorCritic actor_critic, const Rollouts& rollouts, const LossSettings& loss);
  // One update from buffer_, which holds a whole rollout and its advantages.
  virtual void Update() = 0;

  ActorCritic ac_;
  RolloutBuffer buffer_;
  const LossSettings loss_;

 private:
  const Rollouts rollouts_;
};

}  // namespace erpo::baselines

#endif  // ERPO_EXPERIMENTS_BASELINES_ACTOR_CRITIC_H_
