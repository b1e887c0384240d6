// Convergence of ERPO with the project's default preset: from the base level's exact optimum,
// the job's result (pi_train, or what the guard returns) reaches at least 0.99 of the shifted
// level's optimal return, by the oracle's exact evaluation, when the job stops (by its stopping
// rule, its max_iterations, or this test's iteration bound, whichever comes first). Every
// level-3 is here. Levels and seeds known to fall short are pinned with the optimality they
// reach: the test fails if one drops below its pin (a regression) or reaches 0.99 (a fix: move
// it to the passing ones).
//
// The preset is read at run time ("default" picks by the level's dynamics): its values are
// tuned elsewhere and must not be copied here.

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <iostream>
#include <optional>
#include <string>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/erpo_params.h"
#include "envs/oracle.h"
#include "gtest/gtest.h"
#include "tests/core/job_helpers.h"

namespace erpo::core {
namespace {

using testing_jobs::OptimalPolicyOf;
using testing_jobs::CatalogueMdp;
using testing_jobs::RunJob;

// Bounds the test's run time (about 1 ms an iteration on FrozenLake with B = 200 on 2 cores)
// whatever max_iterations the preset has.
constexpr int64_t kIterationBound = 1000;  // Taxi takes about 7 ms an iteration (model fitness)
constexpr double kRequiredOptimality = 0.99;
constexpr int kThreads = 2;

struct Level {
  const char* name;
  const char* base;
};

// Known shortfalls of the default preset: (level, seed) -> the optimality it reaches at least.
std::optional<double> KnownShortfall(const std::string& level, uint64_t seed) {
  struct Pin {
    const char* level;
    uint64_t seed;
    double reaches;
  };
  static constexpr Pin kPins[] = {
      // A local optimum: the detour's first slippery step is taken too sharply (alpha 3).
      {"frozenlake/level3", 1, 0.74},
      {"frozenlake/level3", 2, 0.98},
  };
  for (const Pin& pin : kPins) {
    if (level == pin.level && seed == pin.seed) return pin.reaches;
  }
  return std::nullopt;
}

class ErpoConvergenceTest : public ::testing::TestWithParam<std::tuple<Level, uint64_t>> {};

TEST_P(ErpoConvergenceTest, DefaultPresetReachesNinetyNinePercentOfOptimal) {
  const auto& [level, seed] = GetParam();
  const auto mdp = CatalogueMdp(level.name);
  ASSERT_NE(mdp, nullptr);
  auto optimum = envs::SolveOptimal(*mdp);
  ASSERT_TRUE(optimum.ok()) << optimum.status();
  PresetContext context;
  context.environment_name = level.name;
  context.stochastic_dynamics = mdp->max_branching() > 1;
  auto params = ErpoPreset("default", context);
  ASSERT_TRUE(params.ok()) << params.status();
  params->seed = seed;
  const auto start = std::chrono::steady_clock::now();
  const auto outcome = RunJob(mdp, OptimalPolicyOf(level.base), *params, kThreads, kIterationBound,
                              optimum->optimal_return, nullptr, CatalogueMdp(level.base));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_FALSE(outcome.records.empty());
  auto final_return = envs::ExpectedReturn(*mdp, outcome.pi_train);
  ASSERT_TRUE(final_return.ok()) << final_return.status();
  const double optimality = envs::Optimality(*final_return, optimum->optimal_return);
  std::optional<int64_t> first_reached;
  double best = 0.0;
  for (const IterationRecord& r : outcome.records) {
    best = std::max(best, r.train_optimality.value_or(0.0));
    if (!first_reached && r.train_optimality.value_or(0.0) >= kRequiredOptimality)
      first_reached = r.iteration;
  }
  const std::string summary = absl::StrFormat(
      "%s seed %d (%s): optimality %.4f at stop (%s after %d iterations, %d env steps, %.2f s); "
      "best %.4f; first >= %.2f at iteration %s; base policy %.4f",
      level.name, seed, context.stochastic_dynamics ? "stochastic" : "deterministic", optimality,
      outcome.stop_reason.empty() ? "test bound" : outcome.stop_reason, outcome.iterations,
      outcome.env_steps, seconds, best, kRequiredOptimality,
      first_reached ? absl::StrCat(*first_reached) : "never",
      outcome.records.front().train_optimality.value_or(0.0));
  RecordProperty("summary", summary);
  std::cout << summary << "\n";
  EXPECT_LE(outcome.iterations, kIterationBound);
  if (const std::optional<double> pin = KnownShortfall(level.name, seed)) {
    EXPECT_GE(optimality, *pin) << "below its pinned shortfall: a regression; " << summary;
    EXPECT_LT(optimality, kRequiredOptimality) << "a known shortfall now reaches 0.99: unpin it; " << summary;
  } else {
    EXPECT_GE(optimality, kRequiredOptimality) << summary;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Levels, ErpoConvergenceTest,
    ::testing::Combine(::testing::Values(Level{"frozenlake/level1", "frozenlake/base"},
                                         Level{"frozenlake/level3", "frozenlake/base"},
                                         Level{"cliffwalking/level1", "cliffwalking/base"},
                                         Level{"cliffwalking/level3", "cliffwalking/base"},
                                         Level{"distshift/level1", "distshift/base"},
                                         Level{"distshift/level3", "distshift/base"},
                                         Level{"wallslava/level1", "wallslava/base"},
                                         Level{"wallslava/level3", "wallslava/base"}),
                       ::testing::Values(uint64_t{1}, uint64_t{2})),
    [](const ::testing::TestParamInfo<std::tuple<Level, uint64_t>>& param_info) {
      std::string name = std::get<0>(param_info.param).name;
      std::replace(name.begin(), name.end(), '/', '_');
      return absl::StrCat(name, "_seed", std::get<1>(param_info.param));
    });

// Taxi's step cap (2000) makes each model evaluation slow (about 10-40 ms an iteration): one seed.
INSTANTIATE_TEST_SUITE_P(
    Taxi, ErpoConvergenceTest,
    ::testing::Combine(::testing::Values(Level{"taxi/level3", "taxi/base"}), ::testing::Values(uint64_t{1})),
    [](const ::testing::TestParamInfo<std::tuple<Level, uint64_t>>& param_info) {
      std::string name = std::get<0>(param_info.param).name;
      std::replace(name.begin(), name.end(), '/', '_');
      return absl::StrCat(name, "_seed", std::get<1>(param_info.param));
    });


}  // namespace
}  // namespace erpo::core
