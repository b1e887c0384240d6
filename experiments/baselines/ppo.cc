#include "experiments/baselines/ppo.h"

#include <algorithm>
#include <numeric>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/types/span.h"
#include "base/status_macros.h"
#include "core/param_text.h"
#include "envs/random.h"
#include "experiments/baselines/actor_critic.h"
#include "experiments/baselines/table_optimizers.h"

namespace erpo::baselines {
namespace {

using param_text::RangeError;

constexpr uint64_t kShuffleStream = 0x73687566;  // "shuf"

// One PPO run. Thread-compatible.
class PpoLearner final : public RolloutLearner {
 public:
  PpoLearner(const PpoParams& params, ActorCritic actor_critic)
      : RolloutLearner(std::move(actor_critic),
                       Rollouts{params.n_steps, params.n_envs, params.gamma, params.gae_lambda, params.total_timesteps},
                       LossSettings{.clipped_surrogate = true,
                                    .clip_range = params.clip_range,
                                    .normalize_advantage = params.normalize_advantage,
                                    .ent_coef = params.ent_coef,
                                    .vf_coef = params.vf_coef}),
        params_(params),
        adam_(ac_.num_params(),
              SparseAdam::Options{.learning_rate = params.learning_rate, .eps = params.adam_eps}),
        gradient_(ac_.num_params()),
        shuffle_rng_(envs::StreamKey(params.seed, kShuffleStream)) {
    order_.resize(static_cast<size_t>(buffer_.size()));
    std::iota(order_.begin(), order_.end(), 0);
  }

 private:
  void Update() override {
    const int n = buffer_.size();
    for (int epoch = 0; epoch < params_.n_epochs; ++epoch) {
      // A fresh uniform permutation per epoch (Fisher-Yates), as SB3's RolloutBuffer.get.
      for (int i = n - 1; i > 0; --i) {
        std::swap(order_[i], order_[shuffle_rng_.NextBelow(static_cast<uint64_t>(i) + 1)]);
      }
      for (int start = 0; start < n; start += params_.batch_size) {
        const int count = std::min(params_.batch_size, n - start);
        gradient_.Clear();
        ac_.AddLossGradient(buffer_, absl::MakeConstSpan(order_).subspan(start, count), loss_,
                            gradient_);
        ClipGradientNorm(gradient_, params_.max_grad_norm);
        adam_.Step(ac_.params(), gradient_);
      }
    }
  }

  const PpoParams params_;  // constant after construction
  SparseAdam adam_;
  SparseGradient gradient_;
  std::vector<int> order_;  // sample order of the current epoch
  envs::CounterRng shuffle_rng_;
};

// Sets the field in `p`, which may be left half-written on error; SetPpoParam works on a copy.
absl::Status SetOnCopy(PpoParams& p, const std::string& key, const std::string& value) {
  using namespace param_text;  // NOLINT(google-build-using-namespace): Parse* helpers only
  if (key == "n_envs") return ParseInt(key, value, p.n_envs);
  if (key == "learning_rate") return ParseDouble(key, value, p.learning_rate);
  if (key == "n_steps") return ParseInt(key, value, p.n_steps);
  if (key == "batch_size") return ParseInt(key, value, p.batch_size);
  if (key == "n_epochs") return ParseInt(key, value, p.n_epochs);
  if (key == "gamma") return ParseDouble(key, value, p.gamma);
  if (key == "gae_lambda") return ParseDouble(key, value, p.gae_lambda);
  if (key == "clip_range") return ParseDouble(key, value, p.clip_range);
  if (key == "normalize_advantage") return ParseBool(key, value, p.normalize_advantage);
  if (key == "ent_coef") return ParseDouble(key, value, p.ent_coef);
  if (key == "vf_coef") return ParseDouble(key, value, p.vf_coef);
  if (key == "max_grad_norm") return ParseDouble(key, value, p.max_grad_norm);
  if (key == "adam_eps") return ParseDouble(key, value, p.adam_eps);
  if (key == "total_timesteps") return ParseInt64(key, value, p.total_timesteps);
  if (key == "seed") return ParseUint64(key, value, p.seed);
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown PPO parameter '", key,
      "'; parameters: n_envs, learning_rate, n_steps, batch_size, n_epochs, gamma, gae_lambda, "
      "clip_range, normalize_advantage, ent_coef, vf_coef, max_grad_norm, adam_eps, "
      "total_timesteps, seed"));
}

}  // namespace

PpoParams PaperPpoParams(envs::Family family) {
  PpoParams p;  // the generic settings are the struct's initialisers
  switch (family) {
    case envs::Family::kFrozenLake:
    case envs::Family::kCliffWalking:
    case envs::Family::kMinigrid:
      p.n_steps = 512;
      p.learning_rate = 2.5e-4;
      break;
    case envs::Family::kTaxi:
      p.n_steps = 4096;
      p.learning_rate = 2.5e-4;
      break;
    case envs::Family::kGridWorld:
    case envs::Family::kTable:
      break;
  }
  return p;
}

PpoParams DefaultPpoParams(envs::Family family) {
  // Tuned on catalogue levels (see ppo.h): one setting for every family.
  PpoParams p = PaperPpoParams(family);
  p.n_steps = 512;
  p.learning_rate = 2e-2;
  return p;
}

absl::Status ValidatePpoParams(const PpoParams& p) {
  ERPO_RETURN_IF_ERROR(ValidateRolloutParams(p));
  const int64_t buffer_size = static_cast<int64_t>(p.n_steps) * p.n_envs;
  const int min_batch =
      p.normalize_advantage ? 2 : 1;  // SB3: one sample has no std to normalise by
  if (p.batch_size < min_batch || p.batch_size > buffer_size) {
    return RangeError(
        "batch_size", p.batch_size,
        absl::StrCat("integers in [", min_batch, ", n_steps * n_envs = ", buffer_size, "]",
                     p.normalize_advantage ? " (at least 2 with normalize_advantage)" : ""));
  }
  if (p.n_epochs < 1 || p.n_epochs > 1000)
    return RangeError("n_epochs", p.n_epochs, "integers in [1, 1000]");
  if (!(p.clip_range > 0.0 && p.clip_range <= 10.0))
    return RangeError("clip_range", p.clip_range, "(0, 10]");
  if (!(p.adam_eps > 0.0 && p.adam_eps <= 1.0)) return RangeError("adam_eps", p.adam_eps, "(0, 1]");
  return absl::OkStatus();
}

absl::Status SetPpoParam(PpoParams& params, const std::string& key, const std::string& value) {
  PpoParams copy = params;
  ERPO_RETURN_IF_ERROR(SetOnCopy(copy, key, value));
  params = copy;
  return absl::OkStatus();
}

std::vector<std::pair<std::string, std::string>> PpoParamList(const PpoParams& p) {
  using param_text::FormatDouble;
  return {
      {"n_envs", absl::StrCat(p.n_envs)},
      {"learning_rate", FormatDouble(p.learning_rate)},
      {"n_steps", absl::StrCat(p.n_steps)},
      {"batch_size", absl::StrCat(p.batch_size)},
      {"n_epochs", absl::StrCat(p.n_epochs)},
      {"gamma", FormatDouble(p.gamma)},
      {"gae_lambda", FormatDouble(p.gae_lambda)},
      {"clip_range", FormatDouble(p.clip_range)},
      {"normalize_advantage", p.normalize_advantage ? "true" : "false"},
      {"ent_coef", FormatDouble(p.ent_coef)},
      {"vf_coef", FormatDouble(p.vf_coef)},
      {"max_grad_norm", FormatDouble(p.max_grad_norm)},
      {"adam_eps", FormatDouble(p.adam_eps)},
      {"total_timesteps", absl::StrCat(p.total_timesteps)},
      {"seed", absl::StrCat(p.seed)},
  };
}

absl::StatusOr<std::unique_ptr<Learner>> CreatePpo(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, const PpoParams& params,
    std::optional<WarmStart> warm_start) {
  ERPO_RETURN_IF_ERROR(ValidatePpoParams(params));
  ERPO_ASSIGN_OR_RETURN(ActorCritic ac, ActorCritic::Create(std::move(variants), params.n_envs,
                                                            params.seed, warm_start));
  return std::make_unique<PpoLearner>(params, std::move(ac));
}

}  // namespace erpo::baselines
