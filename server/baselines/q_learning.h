#ifndef ERPO_SERVER_BASELINES_Q_LEARNING_H_
#define ERPO_SERVER_BASELINES_Q_LEARNING_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "envs/random.h"
#include "envs/tabular_mdp.h"

namespace erpo::server {

// Tabular Q-learning with a linearly decaying epsilon-greedy behaviour policy; parameter
// names follow stable-baselines3 where it has them.
struct QLearningParams {
  double learning_rate = 0.1;
  double gamma = 0.99;
  double exploration_initial_eps = 1.0;
  double exploration_final_eps = 0.05;
  double exploration_fraction = 0.5;  // of total_timesteps over which epsilon decays
  int64_t total_timesteps = 1'000'000;
  uint64_t seed = 1;
};

absl::Status ValidateQLearningParams(const QLearningParams& params);

// One Q-learning run: steps the MDP itself (an env step is one transition, counted the same way
// as ERPO's rollouts), one episode after another, up to max_steps each. Truncated episodes
// bootstrap; terminal transitions do not. Thread-compatible.
class QLearner {
 public:
  // `initial_q` (row-major [S x A]) warm-starts the table, e.g. from the base level's Q*.
  static absl::StatusOr<std::unique_ptr<QLearner>> Create(std::shared_ptr<const envs::TabularMdp> mdp,
                                                          const QLearningParams& params,
                                                          std::optional<std::vector<double>> initial_q);

  // Runs `steps` more env steps (or up to total_timesteps, whichever comes first).
  void Train(int64_t steps);
  int64_t env_steps() const { return env_steps_; }
  bool finished() const { return env_steps_ >= params_.total_timesteps; }
  // argmax_a Q(s, a), lowest action on ties.
  std::vector<int> GreedyActions() const;

 private:
  QLearner(std::shared_ptr<const envs::TabularMdp> mdp, const QLearningParams& params);
  double Epsilon() const;
  void StartEpisode();

  std::shared_ptr<const envs::TabularMdp> mdp_;
  QLearningParams params_;
  std::vector<double> q_;
  envs::CounterRng rng_;
  int64_t env_steps_ = 0;
  int state_ = 0;
  int episode_step_ = 0;
};

}  // namespace erpo::server

#endif  // ERPO_SERVER_BASELINES_Q_LEARNING_H_
