#ifndef ERPO_CORE_ERPO_PARAMS_H_
#define ERPO_CORE_ERPO_PARAMS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "rollout/batch.h"

namespace erpo::core {

// The fitness transform phi (ALGORITHM.md):
//   kMinMax:      phi(x) = (x - x_min) / (x_max - x_min) + kappa over the batch (no-op update
//                 when all x are equal);
//   kFixedShift:  phi(x) = x - L + kappa, L the environment's return lower bound;
//   kExponential: phi(x) = exp(beta * (x - mean) / std), mean and std of the batch's episode
//                 returns. Not affine: needs whole episodes, not sufficient statistics.
enum class FitnessTransformKind { kMinMax, kFixedShift, kExponential };

// How w moves (ALGORITHM.md, "The schedule"):
//   kFixed:   w_i = max(w0 - i nu, w_floor), the paper's;
//   kSignal:  w steps down by nu only after an iteration whose batch gave the update something
//             to learn from (its fitness inputs not all equal), so pi_old keeps steering while
//             pi_new has nothing to go on.
enum class WeightSchedule { kFixed, kSignal };

// What pi_new starts from: the uniform table (the paper's), or pi_old (softened).
enum class PiNewStart { kUniform, kOld };

// Every parameter of an ERPO job. The field defaults are the mc-stochastic preset (Monte Carlo
// fitness); the "default" presets take model fitness (ErpoPreset; docs/RESULTS.md says how
// they were chosen); the paper's settings are presets too. Plain value type.
struct ErpoParams {
  int64_t batch_size = 200;          // B: episodes per iteration
  int64_t shard_size = 0;            // episodes per shard (the unit of work handed out; a
                                     // shard costs a lease round trip, about 0.1 ms); 0 is
                                     // "auto": ShardSize()
  double w0 = 1.0;                   // initial weight of pi_old in pi_train
  double nu = 0.05;                  // w decrease per iteration
  double w_floor = 0.0;              // w never drops below this (the paper's epsilon)
  double alpha = 2.0;                // replicator exponent
  rollout::FitnessMode fitness_mode = rollout::FitnessMode::kReturnToGo;
  double gamma = 0.99;               // discount of returns used as fitness
  FitnessTransformKind transform = FitnessTransformKind::kMinMax;
  double kappa = 3.0;                // added to min-max and fixed-shift fitness (> 0)
  double beta = 1.0;                 // exponential transform's inverse temperature
  double p_floor = 1e-6;             // every probability at least this after an update
  double eps_soft = 0.01;            // softening of a greedy one-hot pi_old
  double delta = 0.001;              // stopping tolerance, in units of the return scale
  int patience = 20;                 // consecutive quiet iterations (w at its floor) to stop
  int max_iterations = 3000;
  uint64_t seed = 1;
  WeightSchedule schedule = WeightSchedule::kSignal;
  PiNewStart pi_new_start = PiNewStart::kUniform;
  // Never worse than the start: iteration 0 samples pi_old alone (w = 1) as the reference, and
  // a result whose estimated return is significantly below the reference's (one-sided Welch
  // test at 99%), or whose exact return is below pi_old's where the oracle runs, is replaced
  // by the best policy sampled (AdaptationJob). Off in the paper presets.
  bool guard = true;
  // Model fitness: pseudo-counts of the base environment's table per pair (0 = off; ignored
  // in the other fitness modes).
  double model_prior = 0.0;

  // w after `steps` steps of the schedule: max(w0 - steps * nu, w_floor), from the integer so
  // no drift accumulates. Under kFixed the step count is the iteration.
  double WeightAt(int64_t steps) const;
  // The shard size in effect: shard_size, or for auto the batch cut into kAutoShards shards of
  // at most kAutoShardMax episodes, so that every core and worker gets work in every iteration
  // (a function of the parameters, so the cut is the same wherever the job runs; the results
  // do not depend on it in any case, docs/ALGORITHM.md).
  int64_t ShardSize() const;
  static constexpr int64_t kAutoShards = 8;
  static constexpr int64_t kAutoShardMax = 100;
  // Whether workers may send sufficient statistics (phi affine in x).
  bool AllowsSufficientStatistics() const { return transform != FitnessTransformKind::kExponential; }
  bool ModelFitness() const { return fitness_mode == rollout::FitnessMode::kModel; }
};

// OK or INVALID_ARGUMENT naming the field, its value and the allowed range. `num_actions` is
// needed for p_floor's bound (p_floor * A < 1).
absl::Status ValidateErpoParams(const ErpoParams& params, int num_actions);

// Sets one field from "key=value" text (the CLI's --set and job files). Keys are the field
// names above; fitness_mode is episode|to-go|model, transform minmax|fixed|exp, schedule
// fixed|signal, pi_new_start uniform|old, guard 0|1. On error `params` is unchanged.
absl::Status SetErpoParam(ErpoParams& params, absl::string_view key, absl::string_view value);

// What the environment-dependent presets look at.
struct PresetContext {
  std::string environment_name;      // catalogue name or file, for "paper"
  std::string family;                // its family's name (FamilyName), for "paper" on a file
  bool stochastic_dynamics = true;   // whether any (s, a) has more than one outcome
  // Pairs x step cap: the model fitness mode's induction costs up to this many multiply-adds
  // an iteration. Above kModelWorkLimit "default" resolves to the Monte Carlo presets.
  double model_work = 0.0;
};
inline constexpr double kModelWorkLimit = 2e8;

// Presets by name (docs/RESULTS.md has their figures):
//   default-stochastic     model fitness with the base table as a prior, pi_new from pi_old,
//                          batches of 50, sharp selection (kappa 0.01, alpha 3);
//   default-deterministic  the same with batches of 5 and alpha 2;
//   default                one of the two by the environment's dynamics, or the mc one when
//                          the model would be too costly (model_work > kModelWorkLimit);
//   mc-stochastic          the struct's defaults: Monte Carlo return-to-go fitness, large
//                          batches, gentle steps (kappa 3);
//   mc-deterministic       Monte Carlo, small batches, sharp selection, slow schedule;
//   mc                     one of the two by the environment's dynamics;
//   paper                  the paper's preset for the environment's family;
//   paper-frozenlake, paper-cliffwalking, paper-taxi, paper-distshift, paper-wallslava.
absl::StatusOr<ErpoParams> ErpoPreset(absl::string_view name, const PresetContext& context);
// The presets that need no environment (all but default, mc and paper).
absl::StatusOr<ErpoParams> ErpoPreset(absl::string_view name);
std::vector<std::string> ErpoPresetNames();
// The paper preset for a catalogue environment name ("frozenlake/level3" -> paper-frozenlake),
// else for the family of a file ("frozenlake" -> paper-frozenlake; minigrid is ambiguous, the
// paper tuned distshift and wallslava apart), or NotFound for environments the paper has no
// preset for.
absl::StatusOr<std::string> PaperPresetFor(absl::string_view environment_name, absl::string_view family = "");

// "key=value" lines of every field, for logs and job records.
std::string FormatErpoParams(const ErpoParams& params);

}  // namespace erpo::core

#endif  // ERPO_CORE_ERPO_PARAMS_H_
