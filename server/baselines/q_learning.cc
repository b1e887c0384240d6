#include "server/baselines/q_learning.h"

#include <algorithm>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace erpo::server {
namespace {

// Index from a distribution given by weight(i), i in [0, n), with a uniform u in [0, 1).
template <typename Weight>
int Pick(int n, Weight weight, double u) {
  double cumulative = 0.0;
  for (int i = 0; i + 1 < n; ++i) {
    cumulative += weight(i);
    if (u < cumulative) return i;
  }
  return n - 1;
}

}  // namespace

absl::Status ValidateQLearningParams(const QLearningParams& p) {
  auto bad = [](const char* field, double v, const char* range) {
    return absl::InvalidArgumentError(absl::StrCat(field, " = ", v, " is out of range; allowed: ", range));
  };
  if (!(p.learning_rate > 0 && p.learning_rate <= 1)) return bad("learning_rate", p.learning_rate, "(0, 1]");
  if (!(p.gamma > 0 && p.gamma <= 1)) return bad("gamma", p.gamma, "(0, 1]");
  if (!(p.exploration_initial_eps >= 0 && p.exploration_initial_eps <= 1)) {
    return bad("exploration_initial_eps", p.exploration_initial_eps, "[0, 1]");
  }
  if (!(p.exploration_final_eps >= 0 && p.exploration_final_eps <= 1)) {
    return bad("exploration_final_eps", p.exploration_final_eps, "[0, 1]");
  }
  if (!(p.exploration_fraction >= 0 && p.exploration_fraction <= 1)) {
    return bad("exploration_fraction", p.exploration_fraction, "[0, 1]");
  }
  if (p.total_timesteps < 1) return bad("total_timesteps", static_cast<double>(p.total_timesteps), ">= 1");
  return absl::OkStatus();
}

QLearner::QLearner(std::shared_ptr<const envs::TabularMdp> mdp, const QLearningParams& params)
    : mdp_(std::move(mdp)),
      params_(params),
      q_(static_cast<size_t>(mdp_->num_pairs()), 0.0),
      rng_(envs::StreamKey(params.seed, 0x71)) {}

absl::StatusOr<std::unique_ptr<QLearner>> QLearner::Create(std::shared_ptr<const envs::TabularMdp> mdp,
                                                           const QLearningParams& params,
                                                           std::optional<std::vector<double>> initial_q) {
  if (mdp == nullptr) return absl::InvalidArgumentError("Q-learning needs an MDP");
  if (absl::Status st = ValidateQLearningParams(params); !st.ok()) return st;
  std::unique_ptr<QLearner> learner(new QLearner(std::move(mdp), params));
  if (initial_q) {
    if (initial_q->size() != learner->q_.size()) {
      return absl::InvalidArgumentError(absl::StrCat("initial Q table has ", initial_q->size(),
                                                     " entries; the MDP has ", learner->q_.size(), " pairs"));
    }
    learner->q_ = *std::move(initial_q);
  }
  learner->StartEpisode();
  return learner;
}

double QLearner::Epsilon() const {
  const double horizon = params_.exploration_fraction * static_cast<double>(params_.total_timesteps);
  const double progress = horizon > 0 ? std::min(1.0, static_cast<double>(env_steps_) / horizon) : 1.0;
  return params_.exploration_initial_eps +
         progress * (params_.exploration_final_eps - params_.exploration_initial_eps);
}

void QLearner::StartEpisode() {
  const auto starts = mdp_->start_states();
  const auto probabilities = mdp_->start_probabilities();
  state_ = starts[Pick(static_cast<int>(starts.size()), [&](int i) { return probabilities[i]; },
                       rng_.NextDouble())];
  episode_step_ = 0;
}

void QLearner::Train(int64_t steps) {
  const int num_actions = mdp_->num_actions();
  const int64_t end = std::min(params_.total_timesteps, env_steps_ + steps);
  while (env_steps_ < end) {
    const double* q_row = q_.data() + static_cast<size_t>(state_) * num_actions;
    int action;
    if (rng_.NextDouble() < Epsilon()) {
      action = static_cast<int>(rng_.NextBelow(static_cast<uint64_t>(num_actions)));
    } else {
      action = static_cast<int>(std::max_element(q_row, q_row + num_actions) - q_row);
    }
    const auto outcomes = mdp_->outcomes(state_, action);
    const envs::Outcome& o = outcomes[Pick(static_cast<int>(outcomes.size()),
                                           [&](int i) { return outcomes[i].probability; },
                                           rng_.NextDouble())];
    ++episode_step_;
    ++env_steps_;
    const double reward = mdp_->Reward(o, episode_step_);
    double target = reward;
    if (!o.terminal) {
      const double* next_row = q_.data() + static_cast<size_t>(o.next_state) * num_actions;
      target += params_.gamma * *std::max_element(next_row, next_row + num_actions);
    }
    double& q = q_[static_cast<size_t>(state_) * num_actions + action];
    q += params_.learning_rate * (target - q);
    if (o.terminal || episode_step_ >= mdp_->max_steps()) {
      StartEpisode();
    } else {
      state_ = o.next_state;
    }
  }
}

std::vector<int> QLearner::GreedyActions() const {
  const int num_actions = mdp_->num_actions();
  std::vector<int> actions(mdp_->num_states());
  for (int s = 0; s < mdp_->num_states(); ++s) {
    const double* row = q_.data() + static_cast<size_t>(s) * num_actions;
    actions[s] = static_cast<int>(std::max_element(row, row + num_actions) - row);
  }
  return actions;
}

}  // namespace erpo::server
