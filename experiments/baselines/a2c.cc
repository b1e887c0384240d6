#include "experiments/baselines/a2c.h"

#include <numeric>
#include <utility>

#include "absl/strings/str_cat.h"
#include "base/status_macros.h"
#include "core/param_text.h"
#include "experiments/baselines/actor_critic.h"
#include "experiments/baselines/table_optimizers.h"

namespace erpo::baselines {
namespace {

using param_text::RangeError;


// One A2C run: one gradient step over the whole rollout. Thread-compatible.
class A2cLearner final : public RolloutLearner {
 public:
  A2cLearner(const A2cParams& params, ActorCritic actor_critic)
      : RolloutLearner(std::move(actor_critic),
                       Rollouts{params.n_steps, params.n_envs, params.gamma, params.gae_lambda, params.total_timesteps},
                       LossSettings{.clipped_surrogate = false,
                                    .normalize_advantage = params.normalize_advantage,
                                    .ent_coef = params.ent_coef,
                                    .vf_coef = params.vf_coef}),
        max_grad_norm_(params.max_grad_norm),
        rmsprop_(ac_.num_params(), LazyRmsprop::Options{.learning_rate = params.learning_rate,
                                                        .alpha = 0.99,
                                                        .eps = params.rms_prop_eps}),
        gradient_(ac_.num_params()) {
    all_samples_.resize(static_cast<size_t>(buffer_.size()));
    std::iota(all_samples_.begin(), all_samples_.end(), 0);
  }

 private:
  void Update() override {
    gradient_.Clear();
    ac_.AddLossGradient(buffer_, all_samples_, loss_, gradient_);
    ClipGradientNorm(gradient_, max_grad_norm_);
    rmsprop_.Step(ac_.params(), gradient_);
  }

  const double max_grad_norm_;
  std::vector<int> all_samples_;  // 0 .. n_steps * n_envs - 1
  LazyRmsprop rmsprop_;
  SparseGradient gradient_;
};

// Sets the field in `p`, which may be left half-written on error; SetA2cParam works on a copy.
absl::Status SetOnCopy(A2cParams& p, const std::string& key, const std::string& value) {
  using namespace param_text;  // NOLINT(google-build-using-namespace): Parse* helpers only
  if (key == "n_envs") return ParseInt(key, value, p.n_envs);
  if (key == "learning_rate") return ParseDouble(key, value, p.learning_rate);
  if (key == "n_steps") return ParseInt(key, value, p.n_steps);
  if (key == "gamma") return ParseDouble(key, value, p.gamma);
  if (key == "gae_lambda") return ParseDouble(key, value, p.gae_lambda);
  if (key == "ent_coef") return ParseDouble(key, value, p.ent_coef);
  if (key == "vf_coef") return ParseDouble(key, value, p.vf_coef);
  if (key == "max_grad_norm") return ParseDouble(key, value, p.max_grad_norm);
  if (key == "rms_prop_eps") return ParseDouble(key, value, p.rms_prop_eps);
  if (key == "normalize_advantage") return ParseBool(key, value, p.normalize_advantage);
  if (key == "total_timesteps") return ParseInt64(key, value, p.total_timesteps);
  if (key == "seed") return ParseUint64(key, value, p.seed);
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown A2C parameter '", key,
      "'; parameters: n_envs, learning_rate, n_steps, gamma, gae_lambda, ent_coef, vf_coef, "
      "max_grad_norm, rms_prop_eps, normalize_advantage, total_timesteps, seed"));
}

}  // namespace

A2cParams PaperA2cParams(envs::Family family) {
  A2cParams p;  // the generic settings are the struct's initialisers
  switch (family) {
    case envs::Family::kCliffWalking:
      p.n_steps = 100;
      break;
    case envs::Family::kMinigrid:
      p.n_steps = 500;
      break;
    case envs::Family::kFrozenLake:
      p.n_steps = 250;
      p.learning_rate = 5e-4;
      break;
    case envs::Family::kTaxi:
    case envs::Family::kGridWorld:
    case envs::Family::kTable:
      break;
  }
  return p;
}

A2cParams DefaultA2cParams(envs::Family family) {
  // Tuned on catalogue levels (see a2c.h).
  A2cParams p = PaperA2cParams(family);
  p.n_steps = 5;
  if (family == envs::Family::kFrozenLake) {
    p.learning_rate = 1e-2;  // the slippery lake's noisy returns need the smaller step
    p.ent_coef = 0.0;
  } else {
    p.learning_rate = 3e-2;
    p.ent_coef = 0.01;
  }
  return p;
}

absl::Status ValidateA2cParams(const A2cParams& p) {
  ERPO_RETURN_IF_ERROR(ValidateRolloutParams(p));
  if (p.normalize_advantage && p.n_steps * p.n_envs < 2) {
    return absl::InvalidArgumentError(
        "n_steps * n_envs = 1 is out of range with normalize_advantage; allowed: at least 2 "
        "samples a rollout");
  }
  if (!(p.rms_prop_eps > 0.0 && p.rms_prop_eps <= 1.0))
    return RangeError("rms_prop_eps", p.rms_prop_eps, "(0, 1]");
  return absl::OkStatus();
}

absl::Status SetA2cParam(A2cParams& params, const std::string& key, const std::string& value) {
  A2cParams copy = params;
  ERPO_RETURN_IF_ERROR(SetOnCopy(copy, key, value));
  params = copy;
  return absl::OkStatus();
}

std::vector<std::pair<std::string, std::string>> A2cParamList(const A2cParams& p) {
  using param_text::FormatDouble;
  return {
      {"n_envs", absl::StrCat(p.n_envs)},
      {"learning_rate", FormatDouble(p.learning_rate)},
      {"n_steps", absl::StrCat(p.n_steps)},
      {"gamma", FormatDouble(p.gamma)},
      {"gae_lambda", FormatDouble(p.gae_lambda)},
      {"ent_coef", FormatDouble(p.ent_coef)},
      {"vf_coef", FormatDouble(p.vf_coef)},
      {"max_grad_norm", FormatDouble(p.max_grad_norm)},
      {"rms_prop_eps", FormatDouble(p.rms_prop_eps)},
      {"normalize_advantage", p.normalize_advantage ? "true" : "false"},
      {"total_timesteps", absl::StrCat(p.total_timesteps)},
      {"seed", absl::StrCat(p.seed)},
  };
}

absl::StatusOr<std::unique_ptr<Learner>> CreateA2c(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, const A2cParams& params,
    std::optional<WarmStart> warm_start) {
  ERPO_RETURN_IF_ERROR(ValidateA2cParams(params));
  ERPO_ASSIGN_OR_RETURN(ActorCritic ac, ActorCritic::Create(std::move(variants), params.n_envs,
                                                            params.seed, warm_start));
  return std::make_unique<A2cLearner>(params, std::move(ac));
}

}  // namespace erpo::baselines
