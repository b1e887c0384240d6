#ifndef ERPO_EXPERIMENTS_BASELINES_DQN_H_
#define ERPO_EXPERIMENTS_BASELINES_DQN_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "envs/environment_spec.h"
#include "envs/random.h"
#include "envs/tabular_mdp.h"
#include "experiments/baselines/learner.h"
#include "experiments/baselines/vector_env.h"

namespace erpo::baselines {

// Tabular DQN: stable-baselines3's DQN loop (vectorised envs, epsilon-greedy behaviour with a
// linear schedule, a ring replay buffer, minibatch TD updates every train_freq vec steps, a
// target table refreshed by polyak averaging) with the Q network replaced by a Q table.
//
// Parameter names and meanings are SB3's (units: env steps = transitions of one env, summed
// over the n_envs envs, as SB3's num_timesteps; train_freq counts vec steps, one step of each
// env, as SB3's train_freq in "step" units).
//
// Deviations from SB3, each because a table is not a network:
//   - The gradient step: SB3 runs Adam on the mean Huber loss of the minibatch. Here every
//     sampled transition moves its entry by learning_rate * (target - Q(s, a)): plain SGD on
//     the squared TD error summed over the minibatch (a table shares no parameters, so the
//     mean over the batch would only rescale learning_rate, and Adam's per-parameter
//     normalisation would turn the step into a sign step). The transitions of a minibatch are
//     applied one after another; that equals the simultaneous update except when one (s, a)
//     is sampled k times, where it compounds to 1 - (1 - lr)^k instead of k * lr. Every update
//     is then a convex combination, so learning_rate <= 1 cannot diverge even when the batch
//     is larger than the buffer.
//   - Exploration: each env draws its own epsilon coin (SB3 draws one coin for the whole
//     vector of envs and then a random action for every env).
//   - Rewards are stored in the buffer as doubles (24 bytes a transition), so learning sees
//     the exact rewards; the buffer grows on demand up to buffer_size.
// As in SB3: actions are uniform random while env_steps < learning_starts; training starts
// once env_steps > learning_starts; targets bootstrap on truncation (handle_timeout_termination)
// and not on terminal transitions; the target table is updated every target_update_interval
// env steps (every max(target_update_interval / n_envs, 1) vec steps), which with tau = 1 is a
// copy of the whole S x A table: cheap when rare (the paper's 10000), costly on big maps with
// an interval of a few steps.
struct DqnParams {
  int n_envs = 8;
  double learning_rate = 1e-4;
  int64_t buffer_size = 1'000'000;  // transitions
  int64_t learning_starts = 1000;   // env steps of uniform random actions before training
  int batch_size = 32;
  double tau = 1.0;  // polyak coefficient; 1 copies
  double gamma = 0.99;
  int train_freq = 4;      // vec steps between training rounds
  int gradient_steps = 1;  // minibatch updates a round; -1: as many as env steps collected
  int64_t target_update_interval = 10'000;  // env steps
  double exploration_fraction = 0.1;        // of total_timesteps over which epsilon decays
  double exploration_initial_eps = 1.0;
  double exploration_final_eps = 0.01;
  int64_t total_timesteps = 1'000'000;  // env steps; also the epsilon schedule's horizon
  uint64_t seed = 1;
};

// The paper's settings (ALGORITHM.md "Baseline settings used by the paper"): the generic DQN
// row with the per-environment exploration_fraction (CliffWalking, DistributionShift, Taxi,
// FrozenLake 0.8; Walls&Lava 0.7; GridWorld the generic 0.1). Minigrid covers both
// DistributionShift and Walls&Lava: `level_name` starting "wallslava/" selects 0.7, anything
// else 0.8.
DqnParams PaperDqnParams(envs::Family family, absl::string_view level_name = "");

// Settings tuned for a Q table: n_envs 8, learning_rate 0.05, buffer_size 50000,
// learning_starts 1000, batch_size 64, tau 1, gamma 0.99, train_freq 1, gradient_steps 1,
// target_update_interval 250, exploration 1 -> 0.05 over exploration_fraction 0.2 of
// total_timesteps (Minigrid 0.8), total_timesteps 1e6.
// Measured with the exact oracle: greedy policy's ExpectedReturn / optimum, checked every
// 5000 env steps of a 1e6-step run; figures are env steps until it first reaches 0.95, for
// seeds 1-3 (final optimality at 1e6 in brackets):
//   frozenlake/level1   120k  90k 115k (0.98)    frozenlake/level3  115k  95k 110k (0.92-0.99)
//   taxi/level1          70k  80k  80k (1.00)    taxi/level3        145k 140k 115k (1.00)
//   distshift/level1     10k   5k  10k (1.00)    cliffwalking/level3 65k  65k  65k (1.00)
//   cliffwalking/level1  20k  15k  20k (1.00)
//   wallslava/level3 (exploration_fraction 0.8, seeds 1-5) 135k 345k 60k 185k 210k (1.00)
//   distshift/level3 (0.8, seeds 1-5) 85k 35k 45k 340k, one seed never (0.0)
// Against the paper's settings (learning_rate 1e-4, buffer 1e6, batch 32, train_freq 4,
// target_update_interval 10000, exploration_fraction 0.8; seed 1): frozenlake/level1 never
// (0.09 at 1e6), taxi/level1 never (-0.8), cliffwalking/level1 unstable, distshift/level1 135k.
// What mattered, one change at a time from the first guess (lr 0.1, batch 8, buffer 10000,
// target 1000): updates per env step (batch 8 -> 32: taxi 200k -> 85k; batch 1 never
// converged; train_freq 4 4x slower), the learning rate (0.01 never on frozenlake and taxi;
// 0.2 and 0.5 faster on deterministic maps but 0.5-0.77 final on the slippery lake),
// target_update_interval (10000: 3-7x slower).
// GridWorld was not tuned. Throughput, one thread: ~12M env steps/s on frozenlake/level1 and
// ~10M on taxi/level1 with these defaults (8 minibatch updates per env step); 3-5M with the
// paper's (its 1e6-transition buffer, 24 MB, misses the cache).
DqnParams DefaultDqnParams(envs::Family family);

// OK when every field is in range; the error names the field, its value and the allowed
// range ("batch_size = 0 is out of range; allowed: [1, 65536]").
absl::Status ValidateDqnParams(const DqnParams& params);

// Sets the field named `key` (its SB3 name) from text. Unknown keys and unparsable values are
// InvalidArgument (unknown keys list the allowed ones); `params` is unchanged on error. Ranges
// are left to ValidateDqnParams.
absl::Status SetDqnParam(DqnParams& params, const std::string& key, const std::string& value);

// Every field as (SB3 name, value text), in declaration order; SetDqnParam of each pair gives
// the same params back.
std::vector<std::pair<std::string, std::string>> DqnParamList(const DqnParams& params);

// The DQN learner. Thread-compatible.
class DqnLearner final : public Learner {
 public:
  // `warm_start`: Q and the target table start at warm_start->q_values ([S x A] row-major);
  // otherwise at 0. The envs are VectorEnv::Create(variants, n_envs, seed); the learner's own
  // draws (exploration, minibatches) come from other streams of the same seed.
  static absl::StatusOr<std::unique_ptr<DqnLearner>> Create(
      std::vector<std::shared_ptr<const envs::TabularMdp>> variants, const DqnParams& params,
      std::optional<WarmStart> warm_start);

  // Runs vec steps until at least `steps` more env steps were taken or total_timesteps is
  // reached (a vec step takes n_envs env steps, so it may overshoot by n_envs - 1).
  void Train(int64_t steps) override;
  int64_t env_steps() const override { return env_.env_steps(); }
  // Epsilon-greedy on Q at the current epsilon (greedy action lowest on ties).
  envs::PolicyTable CurrentPolicy() const override;
  // argmax_a Q(s, a), lowest action on ties.
  std::vector<int> GreedyActions() const override;

  // Epsilon of the schedule at the current env step.
  double epsilon() const;
  // The Q table and the target table, row-major [S x A].
  absl::Span<const double> q_values() const { return q_; }
  absl::Span<const double> target_q_values() const { return q_target_; }
  // Transitions stored in the replay buffer (at most buffer_size).
  int64_t replay_size() const { return static_cast<int64_t>(buffer_.size()); }
  int64_t gradient_updates() const { return gradient_updates_; }

 private:
  // One stored transition: 24 bytes.
  struct Replay {
    int32_t state;
    int32_t next_state;
    double reward;
    int32_t action;
    bool terminal;  // no bootstrap; truncated transitions are stored as not terminal
  };

  DqnLearner(VectorEnv env, const DqnParams& params);
  void VecStep();
  void Store(const VectorEnv::Transition& t);
  void GradientStep();
  void UpdateTarget();
  int Greedy(int state) const;

  // Constant after construction.
  DqnParams params_;
  int num_actions_ = 0;
  int64_t target_update_vec_steps_ = 1;  // max(target_update_interval / n_envs, 1)

  VectorEnv env_;
  std::vector<double> q_;
  std::vector<double> q_target_;
  std::vector<Replay> buffer_;  // ring once full
  int64_t buffer_next_ = 0;     // slot the next transition overwrites once full
  envs::CounterRng action_rng_;
  envs::CounterRng sample_rng_;
  int64_t vec_steps_ = 0;
  int64_t gradient_updates_ = 0;
};

// CreateDqn as a Learner.
absl::StatusOr<std::unique_ptr<Learner>> CreateDqn(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, const DqnParams& params,
    std::optional<WarmStart> warm_start);

}  // namespace erpo::baselines

#endif  // ERPO_EXPERIMENTS_BASELINES_DQN_H_
