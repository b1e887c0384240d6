#ifndef ERPO_EXPERIMENTS_BASELINES_A2C_H_
#define ERPO_EXPERIMENTS_BASELINES_A2C_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "envs/environment_spec.h"
#include "envs/tabular_mdp.h"
#include "experiments/baselines/learner.h"

namespace erpo::baselines {

// Tabular A2C: stable-baselines3's A2C (n_steps per env, GAE(lambda) returns, one gradient step
// per rollout on the mean loss over all n_steps x n_envs samples, RMSprop, global-norm gradient
// clipping) with a logits table and a value table in place of the networks
// (experiments/baselines/actor_critic.h). RMSprop is lazy but exact (table_optimizers.h).

// stable-baselines3's names and meanings. Ranges (ValidateA2cParams):
//   n_envs [1, 1024]; learning_rate (0, 1]; n_steps [1, 1e6] with n_steps * n_envs <= 1e7 (and
//   at least 2 samples with normalize_advantage); gamma (0, 1]; gae_lambda [0, 1]; ent_coef and
//   vf_coef [0, 100]; max_grad_norm (0, 1e12]; rms_prop_eps (0, 1]; total_timesteps [1, 1e12].
struct A2cParams {
  int n_envs = 8;
  double learning_rate = 5e-4;
  int n_steps = 5;  // per env per rollout
  double gamma = 0.99;
  double gae_lambda = 1.0;
  double ent_coef = 0.0;
  double vf_coef = 0.5;
  double max_grad_norm = 0.5;
  double rms_prop_eps = 1e-5;
  bool normalize_advantage = false;
  int64_t total_timesteps = 1'000'000;
  uint64_t seed = 1;
};

// ALGORITHM.md "Baseline settings used by the paper": the generic A2C settings with the
// per-environment n_steps (CliffWalking 100, Minigrid's DistributionShift and Walls&Lava 500,
// FrozenLake 250 with lr 5e-4; Taxi and GridWorld the generic ones).
A2cParams PaperA2cParams(envs::Family family);

// This project's defaults for tables: the paper's settings with n_steps 5 (SB3's own default)
// and learning_rate 3e-2, ent_coef 0.01; for FrozenLake learning_rate 1e-2, ent_coef 0. The
// paper's settings were for networks: one RMSprop step per rollout moves a logit by about
// learning_rate, and the paper's n_steps of 100-500 leave few steps in 1e6 env steps.
//
// How they were chosen: env steps until the exact return (envs/oracle.h) of the softmax policy
// first reached 0.95 eta*, checked every 4000 steps, budget 1e6, seeds 1-3 (Release build):
//   setting                          cliffwalking/1  taxi/1     distshift/1  frozenlake/1
//   paper's (seed 1)                 no (< 0)        no (< 0)   no (0.04)    no (0.006)
//   lr 3e-2, ent_coef 0.01 (chosen)  16k-20k         316k-320k  12k-32k      no (3 of 3)
//   lr 1e-2 (chosen for FrozenLake)  48k-52k         624k-656k  24k-40k      340k-424k
//   lr 2e-2                          24k             392k-412k  16k-36k      no (3 of 3)
//   lr 1e-1                          4k              436k, no   8k-16k       no
// all with n_steps 5, n_envs 8. n_steps 20 was slower everywhere (taxi missed at every
// learning rate); n_envs 4 or 16 no better.
A2cParams DefaultA2cParams(envs::Family family);

// OK, or InvalidArgument naming the first field out of its range (see A2cParams).
absl::Status ValidateA2cParams(const A2cParams& params);

// Sets one field by its SB3 name from text. Unknown keys and malformed values are
// InvalidArgument; `params` is unchanged on error. Ranges are ValidateA2cParams' business.
absl::Status SetA2cParam(A2cParams& params, const std::string& key, const std::string& value);

// Every field as (SB3 name, text SetA2cParam reads back to the same value), in struct order.
std::vector<std::pair<std::string, std::string>> A2cParamList(const A2cParams& params);

// An A2C learner on `variants` (one: the level; several: domain randomisation), optionally
// warm started (logits = log policy, values = warm_start->values). Fails on invalid parameters
// or a warm start of the wrong shape.
absl::StatusOr<std::unique_ptr<Learner>> CreateA2c(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, const A2cParams& params,
    std::optional<WarmStart> warm_start);

}  // namespace erpo::baselines

#endif  // ERPO_EXPERIMENTS_BASELINES_A2C_H_
