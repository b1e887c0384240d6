#include "core/erpo_params.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "base/status_macros.h"
#include "core/param_text.h"

namespace erpo::core {
namespace {

// Bounds with their reasons.
constexpr int64_t kMaxBatch = 10'000'000;    // a batch's statistics must fit in memory
constexpr int64_t kMaxShard = 1'000'000;
constexpr double kMaxAlpha = 100.0;          // beyond this (f/fbar)^alpha overflows doubles
constexpr double kMaxBeta = 50.0;            // exp(beta * z) overflow for |z| up to ~14
constexpr int kMaxIterations = 1'000'000;

using param_text::RangeError;

struct Preset {
  const char* name;
  const char* catalogue_family;  // catalogue name prefix the paper used it for
  int64_t batch_size;
  double w0;
  double w_floor;
  double alpha;
  double nu;
};
// ALGORITHM.md, "Paper presets": epsilon read as w_floor.
constexpr Preset kPaperPresets[] = {
    {"paper-cliffwalking", "cliffwalking/", 50, 0.3, 0.01, 2, 0.05},
    {"paper-distshift", "distshift/", 50, 0.3, 0.01, 2, 0.01},
    {"paper-wallslava", "wallslava/", 30, 0.5, 0.01, 2, 0.01},
    {"paper-taxi", "taxi/", 20, 0.5, 0.01, 3, 0.01},
    {"paper-frozenlake", "frozenlake/", 30, 0.2, 0.01, 3, 0.05},
};

}  // namespace

int64_t ErpoParams::ShardSize() const {
  if (shard_size > 0) return shard_size;
  return std::clamp<int64_t>((batch_size + kAutoShards - 1) / kAutoShards, 1, kAutoShardMax);
}

double ErpoParams::WeightAt(int64_t steps) const {
  return std::max(w0 - static_cast<double>(steps) * nu, w_floor);
}

absl::Status ValidateErpoParams(const ErpoParams& p, int num_actions) {
  if (p.batch_size < 1 || p.batch_size > kMaxBatch) {
    return RangeError("batch_size", static_cast<double>(p.batch_size), "integers in [1, 10000000]");
  }
  if (p.shard_size < 0 || p.shard_size > kMaxShard) {
    return RangeError("shard_size", static_cast<double>(p.shard_size), "auto or integers in [1, 1000000]");
  }
  if (!(p.w0 >= 0.0 && p.w0 <= 1.0)) return RangeError("w0", p.w0, "[0, 1]");
  if (!(p.nu >= 0.0 && p.nu <= 1.0)) return RangeError("nu", p.nu, "[0, 1]");
  if (!(p.w_floor >= 0.0 && p.w_floor <= p.w0)) return RangeError("w_floor", p.w_floor, "[0, w0]");
  if (!(p.alpha > 0.0 && p.alpha <= kMaxAlpha)) return RangeError("alpha", p.alpha, "(0, 100]");
  if (!(p.gamma > 0.0 && p.gamma <= 1.0)) return RangeError("gamma", p.gamma, "(0, 1]");
  if (!(p.kappa > 0.0 && p.kappa <= 1e6)) return RangeError("kappa", p.kappa, "(0, 1e6]");
  if (!(p.beta > 0.0 && p.beta <= kMaxBeta)) return RangeError("beta", p.beta, "(0, 50]");
  if (num_actions > 0 && !(p.p_floor >= 0.0 && p.p_floor * num_actions < 1.0)) {
    return RangeError("p_floor", p.p_floor, absl::StrCat("[0, 1/", num_actions, ")"));
  }
  if (!(p.eps_soft >= 0.0 && p.eps_soft <= 1.0)) return RangeError("eps_soft", p.eps_soft, "[0, 1]");
  if (!(p.delta >= 0.0 && p.delta <= 1.0)) return RangeError("delta", p.delta, "[0, 1]");
  if (p.patience < 1 || p.patience > 10000) return RangeError("patience", p.patience, "[1, 10000]");
  if (p.max_iterations < 1 || p.max_iterations > kMaxIterations) {
    return RangeError("max_iterations", p.max_iterations, "[1, 1000000]");
  }
  if (!(p.model_prior >= 0.0 && p.model_prior <= 1e6)) return RangeError("model_prior", p.model_prior, "[0, 1e6]");
  if (p.ModelFitness() && p.transform == FitnessTransformKind::kExponential) {
    return absl::InvalidArgumentError(
        "fitness_mode=model takes transform minmax or fixed; exp needs whole episodes, which the model mode does "
        "not send");
  }
  return absl::OkStatus();
}

namespace {

// Sets the field in `p`, which may be left half-written on error; SetErpoParam works on a copy.
absl::Status SetErpoParamOnCopy(ErpoParams& p, absl::string_view key, absl::string_view value) {
  auto parse = [&](auto& field) { return param_text::Parse(key, value, field); };
  if (key == "batch_size" || key == "B") return parse(p.batch_size);
  if (key == "shard_size") {
    if (value == "auto") {
      p.shard_size = 0;
      return absl::OkStatus();
    }
    ERPO_RETURN_IF_ERROR(parse(p.shard_size));
    if (p.shard_size == 0) {
      return absl::InvalidArgumentError("shard_size must be auto or an integer in [1, 1000000]; got 0");
    }
    return absl::OkStatus();
  }
  if (key == "w0") return parse(p.w0);
  if (key == "nu") return parse(p.nu);
  if (key == "w_floor" || key == "epsilon") return parse(p.w_floor);
  if (key == "alpha") return parse(p.alpha);
  if (key == "gamma") return parse(p.gamma);
  if (key == "kappa") return parse(p.kappa);
  if (key == "beta") return parse(p.beta);
  if (key == "p_floor") return parse(p.p_floor);
  if (key == "eps_soft") return parse(p.eps_soft);
  if (key == "delta") return parse(p.delta);
  if (key == "patience") return parse(p.patience);
  if (key == "max_iterations") return parse(p.max_iterations);
  if (key == "seed") return parse(p.seed);
  if (key == "fitness_mode") {
    if (value == "episode") {
      p.fitness_mode = rollout::FitnessMode::kEpisodeReturn;
    } else if (value == "to-go") {
      p.fitness_mode = rollout::FitnessMode::kReturnToGo;
    } else if (value == "model") {
      p.fitness_mode = rollout::FitnessMode::kModel;
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("fitness_mode must be episode, to-go or model; got '", value, "'"));
    }
    return absl::OkStatus();
  }
  if (key == "schedule") {
    if (value == "fixed") {
      p.schedule = WeightSchedule::kFixed;
    } else if (value == "signal") {
      p.schedule = WeightSchedule::kSignal;
    } else {
      return absl::InvalidArgumentError(absl::StrCat("schedule must be fixed or signal; got '", value, "'"));
    }
    return absl::OkStatus();
  }
  if (key == "pi_new_start") {
    if (value == "uniform") {
      p.pi_new_start = PiNewStart::kUniform;
    } else if (value == "old") {
      p.pi_new_start = PiNewStart::kOld;
    } else {
      return absl::InvalidArgumentError(absl::StrCat("pi_new_start must be uniform or old; got '", value, "'"));
    }
    return absl::OkStatus();
  }
  if (key == "guard") {
    if (value == "1" || value == "true") {
      p.guard = true;
    } else if (value == "0" || value == "false") {
      p.guard = false;
    } else {
      return absl::InvalidArgumentError(absl::StrCat("guard must be 0 or 1; got '", value, "'"));
    }
    return absl::OkStatus();
  }
  if (key == "model_prior") return parse(p.model_prior);
  if (key == "transform") {
    if (value == "minmax") {
      p.transform = FitnessTransformKind::kMinMax;
    } else if (value == "fixed") {
      p.transform = FitnessTransformKind::kFixedShift;
    } else if (value == "exp") {
      p.transform = FitnessTransformKind::kExponential;
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("transform must be minmax, fixed or exp; got '", value, "'"));
    }
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown parameter '", key,
      "'; parameters: batch_size, shard_size, w0, nu, w_floor, alpha, fitness_mode, gamma, "
      "transform, kappa, beta, p_floor, eps_soft, delta, patience, max_iterations, seed, schedule, "
      "pi_new_start, guard, model_prior"));
}

}  // namespace

absl::Status SetErpoParam(ErpoParams& params, absl::string_view key, absl::string_view value) {
  ErpoParams copy = params;
  ERPO_RETURN_IF_ERROR(SetErpoParamOnCopy(copy, key, value));
  params = copy;
  return absl::OkStatus();
}

absl::StatusOr<ErpoParams> ErpoPreset(absl::string_view name, const PresetContext& context) {
  if (name == "default") {
    if (context.model_work > kModelWorkLimit) return ErpoPreset("mc", context);
    return ErpoPreset(context.stochastic_dynamics ? "default-stochastic" : "default-deterministic");
  }
  if (name == "mc") return ErpoPreset(context.stochastic_dynamics ? "mc-stochastic" : "mc-deterministic");
  if (name == "paper") {
    ERPO_ASSIGN_OR_RETURN(const std::string paper, PaperPresetFor(context.environment_name, context.family));
    return ErpoPreset(paper);
  }
  return ErpoPreset(name);
}

absl::StatusOr<ErpoParams> ErpoPreset(absl::string_view name) {
  if (name == "default" || name == "paper" || name == "mc") {
    return absl::InvalidArgumentError(absl::StrCat(
        "preset '", name, "' depends on the environment; give it one (PresetContext)"));
  }
  if (name == "mc-stochastic") return ErpoParams{};
  if (name == "mc-deterministic") {
    // With deterministic dynamics an episode's return is an exact evaluation of its path, so
    // small batches and sharp selection are safe; a slow schedule keeps pi_old's guidance.
    ErpoParams p;
    p.batch_size = 50;
    p.w0 = 0.3;
    p.nu = 0.01;
    p.kappa = 1e-3;
    return p;
  }
  if (name == "default-stochastic" || name == "default-deterministic") {
    // Model fitness with the base's table as 2 pseudo-counts a pair, pi_new starting from
    // pi_old, sharp selection: what won the tuning (docs/RESULTS.md, "How the defaults were
    // chosen"). With deterministic dynamics the model is exact after one visit of a pair, so the
    // smallest batches learn fastest per env step.
    ErpoParams p;
    p.fitness_mode = rollout::FitnessMode::kModel;
    p.model_prior = 2.0;
    p.pi_new_start = PiNewStart::kOld;
    p.kappa = 0.01;
    if (name == "default-stochastic") {
      p.batch_size = 50;
      p.alpha = 3.0;
    } else {
      p.batch_size = 5;
    }
    return p;
  }
  for (const Preset& preset : kPaperPresets) {
    if (name == preset.name) {
      // The paper's fitness: whole-episode undiscounted return, min-max shifted with a small
      // kappa; the table gives the rest. Stopping and sampling settings stay ours.
      ErpoParams p;
      p.fitness_mode = rollout::FitnessMode::kEpisodeReturn;
      p.gamma = 1.0;
      p.schedule = WeightSchedule::kFixed;
      p.pi_new_start = PiNewStart::kUniform;
      p.guard = false;
      p.transform = FitnessTransformKind::kMinMax;
      p.kappa = 1e-3;
      p.batch_size = preset.batch_size;
      p.w0 = preset.w0;
      p.w_floor = preset.w_floor;
      p.alpha = preset.alpha;
      p.nu = preset.nu;
      return p;
    }
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown preset '", name, "'; presets: ",
                                                 absl::StrJoin(ErpoPresetNames(), ", ")));
}

std::vector<std::string> ErpoPresetNames() {
  std::vector<std::string> names = {"default", "default-stochastic", "default-deterministic", "mc",
                                    "mc-stochastic", "mc-deterministic", "paper"};
  for (const Preset& preset : kPaperPresets) names.emplace_back(preset.name);
  return names;
}

absl::StatusOr<std::string> PaperPresetFor(absl::string_view environment_name, absl::string_view family) {
  for (const Preset& preset : kPaperPresets) {
    if (absl::StartsWith(environment_name, preset.catalogue_family)) return std::string(preset.name);
  }
  // A file: by the family its spec says (a copy of a catalogue level gets the level's preset).
  if (family == "frozenlake" || family == "cliffwalking" || family == "taxi") return absl::StrCat("paper-", family);
  if (family == "minigrid") {
    return absl::NotFoundError(absl::StrCat("the paper tuned two Minigrid presets; for '", environment_name,
                                            "' choose paper-distshift or paper-wallslava"));
  }
  return absl::NotFoundError(absl::StrCat("the paper has no preset for '", environment_name, "'",
                                          family.empty() ? "" : absl::StrCat(" (family ", family, ")"),
                                          "; use default, mc or a paper-<family> preset"));
}

std::string FormatErpoParams(const ErpoParams& p) {
  return absl::StrFormat(
      "batch_size=%d shard_size=%s w0=%g nu=%g w_floor=%g alpha=%g fitness_mode=%s gamma=%g "
      "transform=%s kappa=%g beta=%g p_floor=%g eps_soft=%g delta=%g patience=%d "
      "max_iterations=%d seed=%d schedule=%s pi_new_start=%s guard=%d model_prior=%g",
      p.batch_size, p.shard_size > 0 ? absl::StrCat(p.shard_size) : std::string("auto"), p.w0, p.nu, p.w_floor, p.alpha,
      p.fitness_mode == rollout::FitnessMode::kReturnToGo ? "to-go"
      : p.ModelFitness()                                   ? "model"
                                                           : "episode",
      p.gamma,
      p.transform == FitnessTransformKind::kMinMax       ? "minmax"
      : p.transform == FitnessTransformKind::kFixedShift ? "fixed"
                                                         : "exp",
      p.kappa, p.beta, p.p_floor, p.eps_soft, p.delta, p.patience, p.max_iterations, p.seed,
      p.schedule == WeightSchedule::kSignal ? "signal" : "fixed",
      p.pi_new_start == PiNewStart::kOld ? "old" : "uniform", p.guard ? 1 : 0, p.model_prior);
}

}  // namespace erpo::core
