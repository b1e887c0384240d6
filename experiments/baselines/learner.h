#ifndef ERPO_EXPERIMENTS_BASELINES_LEARNER_H_
#define ERPO_EXPERIMENTS_BASELINES_LEARNER_H_

#include <cstdint>
#include <vector>

#include "envs/policy_table.h"

namespace erpo::baselines {

// What `erpo compare` needs from a baseline learner: train for a number of env steps, then
// show the policy it would act with. An env step is one transition of the environment, counted
// the same way as ERPO's rollouts. Implementations are thread-compatible.
class Learner {
 public:
  virtual ~Learner() = default;

  // Trains until at least `steps` more env steps have been taken. Learners that update in
  // whole rollouts (PPO, A2C) finish the rollout they are in, so they may overshoot by less
  // than one rollout.
  virtual void Train(int64_t steps) = 0;
  virtual int64_t env_steps() const = 0;

  // The policy the learner acts with now: PPO and A2C their softmax policy, DQN its
  // epsilon-greedy policy at the current epsilon.
  virtual envs::PolicyTable CurrentPolicy() const = 0;
  // argmax of the policy's logits or Q values per state, lowest action on ties.
  virtual std::vector<int> GreedyActions() const = 0;
};

// The base level's solution, for the "-B" warm starts: PPO and A2C start their logits at
// log(policy) and their value table at `values`; DQN starts its Q table at `q_values`.
struct WarmStart {
  envs::PolicyTable policy;      // [S x A], e.g. the softened base optimum (ERPO's pi_old)
  std::vector<double> values;    // V*_0 of the base per state, size S
  std::vector<double> q_values;  // Q*_0 of the base, row-major [S x A]
};

}  // namespace erpo::baselines

#endif  // ERPO_EXPERIMENTS_BASELINES_LEARNER_H_
