#include "experiments/baselines/dqn.h"

#include <algorithm>
#include <charconv>
#include <cmath>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/status_macros.h"
#include "core/param_text.h"

namespace erpo::baselines {
namespace {

// Bounds with their reasons.
constexpr int kMaxEnvs = 1024;                   // VectorEnv's own limit
constexpr int64_t kMaxBufferSize = 100'000'000;  // 24 bytes a transition: 2.4 GB
constexpr int kMaxBatchSize = 65536;
constexpr int kMaxTrainFreq = 1'000'000;
constexpr int kMaxGradientSteps = 1'000'000;
constexpr int64_t kMaxTimesteps = int64_t{1} << 50;  // far beyond any run; keeps products finite
// Smallest buffer growth step: small runs stay small, big ones do not reallocate often.
constexpr int64_t kBufferGrowthMin = 1024;

using param_text::RangeError;

std::string NumberText(double x) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), x);  // shortest round trip
  return std::string(buffer, result.ptr);
}

constexpr char kAllowedKeys[] =
    "n_envs, learning_rate, buffer_size, learning_starts, batch_size, tau, gamma, train_freq, "
    "gradient_steps, target_update_interval, exploration_fraction, exploration_initial_eps, "
    "exploration_final_eps, total_timesteps, seed";

absl::Status SetOnCopy(DqnParams& p, const std::string& key, const std::string& value) {
  auto parse = [&](auto& field) { return param_text::Parse(key, value, field); };
  if (key == "n_envs") return parse(p.n_envs);
  if (key == "learning_rate") return parse(p.learning_rate);
  if (key == "buffer_size") return parse(p.buffer_size);
  if (key == "learning_starts") return parse(p.learning_starts);
  if (key == "batch_size") return parse(p.batch_size);
  if (key == "tau") return parse(p.tau);
  if (key == "gamma") return parse(p.gamma);
  if (key == "train_freq") return parse(p.train_freq);
  if (key == "gradient_steps") return parse(p.gradient_steps);
  if (key == "target_update_interval") return parse(p.target_update_interval);
  if (key == "exploration_fraction") return parse(p.exploration_fraction);
  if (key == "exploration_initial_eps") return parse(p.exploration_initial_eps);
  if (key == "exploration_final_eps") return parse(p.exploration_final_eps);
  if (key == "total_timesteps") return parse(p.total_timesteps);
  if (key == "seed") return parse(p.seed);
  return absl::InvalidArgumentError(
      absl::StrCat("unknown DQN parameter '", key, "'; parameters: ", kAllowedKeys));
}

}  // namespace

DqnParams PaperDqnParams(envs::Family family, absl::string_view level_name) {
  DqnParams p;  // the generic row is the struct's defaults
  switch (family) {
    case envs::Family::kCliffWalking:
    case envs::Family::kTaxi:
    case envs::Family::kFrozenLake:
      p.exploration_fraction = 0.8;
      break;
    case envs::Family::kMinigrid:
      p.exploration_fraction = absl::StartsWith(level_name, "wallslava/") ? 0.7 : 0.8;
      break;
    case envs::Family::kGridWorld:
    case envs::Family::kTable:
      break;  // not in the paper's table: the generic 0.1
  }
  return p;
}

DqnParams DefaultDqnParams(envs::Family family) {
  // Tuned with the exact oracle (figures in dqn.h): a table takes large steps (0.05, not a
  // network's 1e-4); 64 samples per vec step of 8 envs (8 updates per env step) spread each
  // transition's information fast; a 250-step target interval passes values along quickly
  // (10000 took 3-7x longer); 50000 transitions keep old random-policy data from dominating
  // without forgetting rare goal transitions.
  DqnParams p;
  p.learning_rate = 0.05;
  p.buffer_size = 50'000;
  p.batch_size = 64;
  p.train_freq = 1;
  p.gradient_steps = 1;
  p.target_update_interval = 250;
  p.learning_starts = 1000;
  p.exploration_final_eps = 0.05;
  // Minigrid's goals sit behind lava and pay nothing on the way: a random walk rarely gets
  // there, so exploration lasts longer (0.2 found the goal of wallslava/level3 on 1 of 5
  // seeds, 0.8 on 5 of 5).
  p.exploration_fraction = family == envs::Family::kMinigrid ? 0.8 : 0.2;
  return p;
}

absl::Status ValidateDqnParams(const DqnParams& p) {
  if (p.n_envs < 1 || p.n_envs > kMaxEnvs) return RangeError("n_envs", p.n_envs, "[1, 1024]");
  if (!(p.learning_rate > 0.0 && p.learning_rate <= 1.0)) {
    return RangeError("learning_rate", p.learning_rate, "(0, 1]");
  }
  if (p.buffer_size < 1 || p.buffer_size > kMaxBufferSize) {
    return RangeError("buffer_size", static_cast<double>(p.buffer_size), "[1, 100000000]");
  }
  if (p.learning_starts < 0 || p.learning_starts > kMaxTimesteps) {
    return RangeError("learning_starts", static_cast<double>(p.learning_starts), "[0, 2^50]");
  }
  if (p.batch_size < 1 || p.batch_size > kMaxBatchSize) {
    return RangeError("batch_size", p.batch_size, "[1, 65536]");
  }
  if (!(p.tau > 0.0 && p.tau <= 1.0)) return RangeError("tau", p.tau, "(0, 1]");
  if (!(p.gamma >= 0.0 && p.gamma <= 1.0)) return RangeError("gamma", p.gamma, "[0, 1]");
  if (p.train_freq < 1 || p.train_freq > kMaxTrainFreq) {
    return RangeError("train_freq", p.train_freq, "[1, 1000000]");
  }
  if (p.gradient_steps != -1 && (p.gradient_steps < 1 || p.gradient_steps > kMaxGradientSteps)) {
    return RangeError("gradient_steps", p.gradient_steps,
                      "-1 (as many as env steps collected) or [1, 1000000]");
  }
  if (p.target_update_interval < 1 || p.target_update_interval > kMaxTimesteps) {
    return RangeError("target_update_interval", static_cast<double>(p.target_update_interval),
                      "[1, 2^50]");
  }
  if (!(p.exploration_fraction >= 0.0 && p.exploration_fraction <= 1.0)) {
    return RangeError("exploration_fraction", p.exploration_fraction, "[0, 1]");
  }
  if (!(p.exploration_initial_eps >= 0.0 && p.exploration_initial_eps <= 1.0)) {
    return RangeError("exploration_initial_eps", p.exploration_initial_eps, "[0, 1]");
  }
  if (!(p.exploration_final_eps >= 0.0 && p.exploration_final_eps <= 1.0)) {
    return RangeError("exploration_final_eps", p.exploration_final_eps, "[0, 1]");
  }
  if (p.total_timesteps < 1 || p.total_timesteps > kMaxTimesteps) {
    return RangeError("total_timesteps", static_cast<double>(p.total_timesteps), "[1, 2^50]");
  }
  return absl::OkStatus();
}

absl::Status SetDqnParam(DqnParams& params, const std::string& key, const std::string& value) {
  DqnParams copy = params;
  ERPO_RETURN_IF_ERROR(SetOnCopy(copy, key, value));
  params = copy;
  return absl::OkStatus();
}

std::vector<std::pair<std::string, std::string>> DqnParamList(const DqnParams& p) {
  return {
      {"n_envs", absl::StrCat(p.n_envs)},
      {"learning_rate", NumberText(p.learning_rate)},
      {"buffer_size", absl::StrCat(p.buffer_size)},
      {"learning_starts", absl::StrCat(p.learning_starts)},
      {"batch_size", absl::StrCat(p.batch_size)},
      {"tau", NumberText(p.tau)},
      {"gamma", NumberText(p.gamma)},
      {"train_freq", absl::StrCat(p.train_freq)},
      {"gradient_steps", absl::StrCat(p.gradient_steps)},
      {"target_update_interval", absl::StrCat(p.target_update_interval)},
      {"exploration_fraction", NumberText(p.exploration_fraction)},
      {"exploration_initial_eps", NumberText(p.exploration_initial_eps)},
      {"exploration_final_eps", NumberText(p.exploration_final_eps)},
      {"total_timesteps", absl::StrCat(p.total_timesteps)},
      {"seed", absl::StrCat(p.seed)},
  };
}

DqnLearner::DqnLearner(VectorEnv env, const DqnParams& params)
    : params_(params),
      num_actions_(env.num_actions()),
      target_update_vec_steps_(std::max<int64_t>(params.target_update_interval / params.n_envs, 1)),
      env_(std::move(env)),
      q_(static_cast<size_t>(env_.num_states()) * static_cast<size_t>(num_actions_), 0.0),
      q_target_(q_),
      action_rng_(envs::StreamKey(params.seed, 0x64716e, 1)),
      sample_rng_(envs::StreamKey(params.seed, 0x64716e, 2)) {}

absl::StatusOr<std::unique_ptr<DqnLearner>> DqnLearner::Create(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, const DqnParams& params,
    std::optional<WarmStart> warm_start) {
  ERPO_RETURN_IF_ERROR(ValidateDqnParams(params));
  ERPO_ASSIGN_OR_RETURN(VectorEnv env,
                        VectorEnv::Create(std::move(variants), params.n_envs, params.seed));
  std::unique_ptr<DqnLearner> learner(new DqnLearner(std::move(env), params));
  if (warm_start) {
    if (warm_start->q_values.size() != learner->q_.size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "warm start Q table has ", warm_start->q_values.size(), " entries; the environment has ",
          learner->q_.size(), " (state, action) pairs"));
    }
    learner->q_ = std::move(warm_start->q_values);
    learner->q_target_ = learner->q_;
  }
  return learner;
}

double DqnLearner::epsilon() const {
  // SB3's get_linear_fn over progress = env_steps / total_timesteps.
  const double horizon =
      params_.exploration_fraction * static_cast<double>(params_.total_timesteps);
  const double progress =
      horizon > 0 ? std::min(1.0, static_cast<double>(env_.env_steps()) / horizon) : 1.0;
  return params_.exploration_initial_eps +
         progress * (params_.exploration_final_eps - params_.exploration_initial_eps);
}

int DqnLearner::Greedy(int state) const {
  const double* row = q_.data() + static_cast<size_t>(state) * num_actions_;
  return static_cast<int>(std::max_element(row, row + num_actions_) - row);
}

void DqnLearner::Train(int64_t steps) {
  const int64_t end =
      std::min(params_.total_timesteps, env_.env_steps() + std::max<int64_t>(steps, 0));
  while (env_.env_steps() < end) VecStep();
}

void DqnLearner::VecStep() {
  // 1. Act in every env (uniform random while warming up, else epsilon-greedy at one epsilon
  //    for the whole vec step, as SB3 updates it once a vec step) and store the transitions.
  const bool warming_up = env_.env_steps() < params_.learning_starts;
  const double eps = epsilon();
  const auto num_actions = static_cast<uint64_t>(num_actions_);
  for (int e = 0; e < params_.n_envs; ++e) {
    const int state = env_.state(e);
    int action;
    if (warming_up || (eps > 0.0 && action_rng_.NextDouble() < eps)) {
      action = static_cast<int>(action_rng_.NextBelow(num_actions));
    } else {
      action = Greedy(state);
    }
    Store(env_.Step(e, action));
  }
  ++vec_steps_;
  // 2. The target table (SB3's _on_step, before this round's training).
  if (vec_steps_ % target_update_vec_steps_ == 0) UpdateTarget();
  // 3. Train every train_freq vec steps once past learning_starts.
  if (vec_steps_ % params_.train_freq == 0 && env_.env_steps() > params_.learning_starts) {
    const int64_t rounds = params_.gradient_steps == -1
                               ? int64_t{params_.train_freq} * params_.n_envs
                               : int64_t{params_.gradient_steps};
    for (int64_t i = 0; i < rounds; ++i) GradientStep();
  }
}

void DqnLearner::Store(const VectorEnv::Transition& t) {
  const Replay entry{t.state, t.next_state, t.reward, t.action, t.terminal};
  if (static_cast<int64_t>(buffer_.size()) < params_.buffer_size) {
    if (buffer_.size() == buffer_.capacity()) {
      // Grow geometrically but never past buffer_size.
      const int64_t grown =
          std::max<int64_t>(kBufferGrowthMin, 2 * static_cast<int64_t>(buffer_.capacity()));
      buffer_.reserve(static_cast<size_t>(std::min(grown, params_.buffer_size)));
    }
    buffer_.push_back(entry);
    return;
  }
  buffer_[static_cast<size_t>(buffer_next_)] = entry;
  buffer_next_ = (buffer_next_ + 1) % params_.buffer_size;
}

void DqnLearner::GradientStep() {
  const auto size = static_cast<uint64_t>(buffer_.size());
  for (int i = 0; i < params_.batch_size; ++i) {
    const Replay& r = buffer_[static_cast<size_t>(sample_rng_.NextBelow(size))];
    double target = r.reward;
    if (!r.terminal) {
      const double* next = q_target_.data() + static_cast<size_t>(r.next_state) * num_actions_;
      target += params_.gamma * *std::max_element(next, next + num_actions_);
    }
    double& q = q_[static_cast<size_t>(r.state) * num_actions_ + r.action];
    q += params_.learning_rate * (target - q);
  }
  ++gradient_updates_;
}

void DqnLearner::UpdateTarget() {
  if (params_.tau >= 1.0) {
    std::copy(q_.begin(), q_.end(), q_target_.begin());
    return;
  }
  for (size_t i = 0; i < q_.size(); ++i) {
    q_target_[i] = params_.tau * q_[i] + (1.0 - params_.tau) * q_target_[i];
  }
}

envs::PolicyTable DqnLearner::CurrentPolicy() const {
  const int num_states = env_.num_states();
  const double eps = epsilon();
  envs::PolicyTable policy(num_states, num_actions_, eps / num_actions_);
  for (int s = 0; s < num_states; ++s) policy(s, Greedy(s)) += 1.0 - eps;
  return policy;
}

std::vector<int> DqnLearner::GreedyActions() const {
  std::vector<int> actions(static_cast<size_t>(env_.num_states()));
  for (int s = 0; s < env_.num_states(); ++s) actions[s] = Greedy(s);
  return actions;
}

absl::StatusOr<std::unique_ptr<Learner>> CreateDqn(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, const DqnParams& params,
    std::optional<WarmStart> warm_start) {
  ERPO_ASSIGN_OR_RETURN(std::unique_ptr<DqnLearner> learner,
                        DqnLearner::Create(std::move(variants), params, std::move(warm_start)));
  return std::unique_ptr<Learner>(std::move(learner));
}

}  // namespace erpo::baselines
