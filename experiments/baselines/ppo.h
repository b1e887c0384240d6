#ifndef ERPO_EXPERIMENTS_BASELINES_PPO_H_
#define ERPO_EXPERIMENTS_BASELINES_PPO_H_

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

// Tabular PPO: stable-baselines3's PPO (clipped surrogate, GAE, n_epochs passes over shuffled
// minibatches, Adam, global-norm gradient clipping) with a logits table and a value table in
// place of the networks (experiments/baselines/actor_critic.h). SB3 defaults not listed here are
// fixed at theirs: clip_range_vf None (value loss unclipped), target_kl None, no learning-rate
// schedule. Adam is sparse (experiments/baselines/table_optimizers.h): a state's entries move only in
// minibatches that contain the state.

// stable-baselines3's names and meanings. Ranges (ValidatePpoParams):
//   n_envs [1, 1024]; learning_rate (0, 1]; n_steps [1, 1e6] with n_steps * n_envs <= 1e7;
//   batch_size [1, n_steps * n_envs], at least 2 with normalize_advantage (SB3's rule). It need
//   not divide n_steps * n_envs: as in SB3, each epoch's last minibatch is then smaller.
//   n_epochs [1, 1000]; gamma (0, 1]; gae_lambda [0, 1]; clip_range (0, 10]; ent_coef and
//   vf_coef [0, 100]; max_grad_norm (0, 1e12]; adam_eps (0, 1]; total_timesteps [1, 1e12].
struct PpoParams {
  int n_envs = 8;
  double learning_rate = 3e-4;
  int n_steps = 2048;  // per env per rollout
  int batch_size = 64;
  int n_epochs = 10;
  double gamma = 0.99;
  double gae_lambda = 0.95;
  double clip_range = 0.2;
  bool normalize_advantage = true;
  double ent_coef = 0.0;
  double vf_coef = 0.5;
  double max_grad_norm = 0.5;
  double adam_eps = 1e-5;  // SB3 sets Adam's eps to 1e-5 for its policies
  int64_t total_timesteps = 1'000'000;
  uint64_t seed = 1;
};

// ALGORITHM.md "Baseline settings used by the paper": the generic PPO settings with the
// per-environment n_steps and learning_rate (CliffWalking, Minigrid's DistributionShift and
// Walls&Lava, FrozenLake: n_steps 512, lr 2.5e-4; Taxi: n_steps 4096, lr 2.5e-4). GridWorld,
// not in the paper, gets the generic ones.
PpoParams PaperPpoParams(envs::Family family);

// This project's defaults for tables: the paper's settings with n_steps 512 and learning_rate
// 2e-2, for every family. The paper's settings were for networks; on a table each Adam step
// moves a logit by about learning_rate, so 2.5e-4 needs tens of thousands of minibatches per
// state to turn a policy.
//
// How they were chosen: env steps until the exact return (envs/oracle.h) of the softmax policy
// first reached 0.95 eta*, checked every 4096 steps, budget 1e6, seeds 1-3 (Release build):
//   setting                        cliffwalking/1  taxi/1       distshift/1  frozenlake/1
//   paper's (seed 1)               344k            no (0.44)    590k         no (0.05)
//   n_steps 512, lr 2e-2 (chosen)  29k-33k         127k-233k    45k-53k      no; 0.85 at 578k-897k
//   n_steps 512, lr 1e-2           37k-41k         172k-192k    53k-86k      0.85: 1 of 3 missed
//   n_steps 256, lr 1e-2 / 2e-2    16k-25k         1-2 of 3 no  33k-70k      0.85: 1-2 of 3 no
//   n_steps 128, lr 3e-2 (2 seeds) 12k-16k         no           29k          no
// ent_coef 0.01 and n_envs 4 were no better. On the slippery frozenlake/level1 PPO levels off at
// 0.87-0.89 of eta* (its greedy policy too, and with gamma 0.999 or 1), where A2C gets past 0.95.
PpoParams DefaultPpoParams(envs::Family family);

// OK, or InvalidArgument naming the first field out of its range (see PpoParams).
absl::Status ValidatePpoParams(const PpoParams& params);

// Sets one field by its SB3 name from text. Unknown keys and malformed values are
// InvalidArgument; `params` is unchanged on error. Ranges are ValidatePpoParams' business.
absl::Status SetPpoParam(PpoParams& params, const std::string& key, const std::string& value);

// Every field as (SB3 name, text SetPpoParam reads back to the same value), in struct order.
std::vector<std::pair<std::string, std::string>> PpoParamList(const PpoParams& params);

// A PPO learner on `variants` (one: the level; several: domain randomisation), optionally warm
// started (logits = log policy, values = warm_start->values). Fails on invalid parameters or a
// warm start of the wrong shape.
absl::StatusOr<std::unique_ptr<Learner>> CreatePpo(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, const PpoParams& params,
    std::optional<WarmStart> warm_start);

}  // namespace erpo::baselines

#endif  // ERPO_EXPERIMENTS_BASELINES_PPO_H_
