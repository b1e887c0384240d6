#ifndef ERPO_EXPERIMENTS_BASELINES_VECTOR_ENV_H_
#define ERPO_EXPERIMENTS_BASELINES_VECTOR_ENV_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "envs/random.h"
#include "envs/tabular_mdp.h"

namespace erpo::baselines {

// The environment baseline learners train on: n_envs independent copies of an episodic tabular
// environment stepped one at a time with auto-reset, like stable-baselines3's VecEnv. Each
// episode runs in one MDP drawn uniformly from `variants`: one variant is the level itself,
// several are domain randomisation (PPO-DR). All variants share state and action ids and the
// step cap. Every Step counts one env step. Thread-compatible.
class VectorEnv {
 public:
  // One env step's result. `next_state` is the state reached, before any reset; after a
  // terminal or truncated step the env's current state() is already the next episode's start.
  struct Transition {
    int state = 0;
    int action = 0;
    double reward = 0.0;
    int next_state = 0;
    bool terminal = false;   // the episode ended in a terminal state: do not bootstrap
    bool truncated = false;  // it hit the step cap (and was not terminal): bootstrap
  };

  static absl::StatusOr<VectorEnv> Create(
      std::vector<std::shared_ptr<const envs::TabularMdp>> variants, int n_envs, uint64_t seed);

  int num_envs() const { return static_cast<int>(envs_.size()); }
  int num_states() const { return variants_.front()->num_states(); }
  int num_actions() const { return variants_.front()->num_actions(); }
  int max_steps() const { return variants_.front()->max_steps(); }
  // Env `env`'s current state.
  int state(int env) const { return envs_[env].state; }

  // Takes `action` in env `env`; resets that env when its episode ends.
  Transition Step(int env, int action);

  int64_t env_steps() const { return env_steps_; }
  int64_t episodes_completed() const { return episodes_completed_; }

 private:
  struct Slot {
    envs::CounterRng rng{0};
    const envs::TabularMdp* mdp = nullptr;
    int state = 0;
    int step = 0;  // steps taken in the current episode
  };

  VectorEnv() = default;
  void Reset(Slot& slot);

  std::vector<std::shared_ptr<const envs::TabularMdp>> variants_;
  std::vector<Slot> envs_;
  int64_t env_steps_ = 0;
  int64_t episodes_completed_ = 0;
};

// Index drawn from the distribution weight(0..n-1) (summing to 1) with a uniform u in [0, 1);
// the last index takes any rounding remainder.
template <typename Weight>
int SampleIndex(int n, Weight weight, double u) {
  double cumulative = 0.0;
  for (int i = 0; i + 1 < n; ++i) {
    cumulative += weight(i);
    if (u < cumulative) return i;
  }
  return n - 1;
}

}  // namespace erpo::baselines

#endif  // ERPO_EXPERIMENTS_BASELINES_VECTOR_ENV_H_
