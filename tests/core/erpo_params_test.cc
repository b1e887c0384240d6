#include "core/erpo_params.h"

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::core {
namespace {

using ::testing::HasSubstr;

constexpr int kActions = 4;

PresetContext Context(const char* environment, bool stochastic) {
  PresetContext context;
  context.environment_name = environment;
  context.stochastic_dynamics = stochastic;
  return context;
}

TEST(ErpoParamsTest, DefaultsAndEveryPresetValidate) {
  EXPECT_TRUE(ValidateErpoParams(ErpoParams{}, kActions).ok());
  for (const std::string& name : ErpoPresetNames()) {
    auto params = ErpoPreset(name, Context("frozenlake/level1", true));
    ASSERT_TRUE(params.ok()) << name << ": " << params.status();
    EXPECT_TRUE(ValidateErpoParams(*params, 6).ok()) << name;
  }
}

// ALGORITHM.md, "Paper presets": | env | B | w0 | epsilon (= w_floor) | alpha | nu |.
TEST(ErpoParamsTest, PaperPresetsMatchTheAlgorithmTable) {
  struct Row {
    const char* preset;
    int64_t batch_size;
    double w0, w_floor, alpha, nu;
  };
  const Row table[] = {
      {"paper-cliffwalking", 50, 0.3, 0.01, 2, 0.05}, {"paper-distshift", 50, 0.3, 0.01, 2, 0.01},
      {"paper-wallslava", 30, 0.5, 0.01, 2, 0.01},    {"paper-taxi", 20, 0.5, 0.01, 3, 0.01},
      {"paper-frozenlake", 30, 0.2, 0.01, 3, 0.05},
  };
  for (const Row& row : table) {
    auto p = ErpoPreset(row.preset);
    ASSERT_TRUE(p.ok()) << row.preset << ": " << p.status();
    EXPECT_EQ(p->batch_size, row.batch_size) << row.preset;
    EXPECT_EQ(p->w0, row.w0) << row.preset;
    EXPECT_EQ(p->w_floor, row.w_floor) << row.preset;
    EXPECT_EQ(p->alpha, row.alpha) << row.preset;
    EXPECT_EQ(p->nu, row.nu) << row.preset;
    // The paper's fitness (ALGORITHM.md steps 3-4 and "Fitness transform"): undiscounted
    // whole-episode returns, min-max shifted with kappa 1e-3.
    EXPECT_EQ(p->fitness_mode, rollout::FitnessMode::kEpisodeReturn) << row.preset;
    EXPECT_EQ(p->gamma, 1.0) << row.preset;
    EXPECT_EQ(p->transform, FitnessTransformKind::kMinMax) << row.preset;
    EXPECT_EQ(p->kappa, 1e-3) << row.preset;
  }
  std::vector<std::string> names = ErpoPresetNames();
  EXPECT_THAT(names,
              ::testing::IsSupersetOf({"default", "paper", "paper-cliffwalking", "paper-distshift",
                                       "paper-wallslava", "paper-taxi", "paper-frozenlake"}));
}

// "default" picks the stochastic or deterministic default by the environment's dynamics; the
// stochastic one is the struct's defaults. Neither "default" nor "paper" resolves without an
// environment.
TEST(ErpoParamsTest, DefaultPresetFollowsTheDynamics) {
  auto stochastic = ErpoPreset("default", Context("frozenlake/level1", true));
  auto deterministic = ErpoPreset("default", Context("cliffwalking/level1", false));
  ASSERT_TRUE(stochastic.ok()) << stochastic.status();
  ASSERT_TRUE(deterministic.ok()) << deterministic.status();
  EXPECT_EQ(FormatErpoParams(*stochastic), FormatErpoParams(*ErpoPreset("default-stochastic")));
  EXPECT_EQ(FormatErpoParams(*deterministic),
            FormatErpoParams(*ErpoPreset("default-deterministic")));
  EXPECT_TRUE(stochastic->ModelFitness() && deterministic->ModelFitness()) << "the defaults take model fitness";
  EXPECT_TRUE(stochastic->guard && deterministic->guard);
  // mc resolves the same way to the Monte Carlo presets; mc-stochastic is the struct's defaults.
  auto mc = ErpoPreset("mc", Context("frozenlake/level1", true));
  ASSERT_TRUE(mc.ok()) << mc.status();
  EXPECT_EQ(FormatErpoParams(*mc), FormatErpoParams(ErpoParams{}));
  EXPECT_EQ(FormatErpoParams(*ErpoPreset("mc", Context("cliffwalking/level1", false))),
            FormatErpoParams(*ErpoPreset("mc-deterministic")));
  // Too large for the model's induction: the Monte Carlo preset.
  PresetContext large = Context("gridworld/1000x1000", false);
  large.model_work = kModelWorkLimit * 2;
  EXPECT_EQ(FormatErpoParams(*ErpoPreset("default", large)), FormatErpoParams(*ErpoPreset("mc-deterministic")));
  for (const char* name : {"default", "paper", "mc"}) {
    auto p = ErpoPreset(name);
    EXPECT_EQ(p.status().code(), absl::StatusCode::kInvalidArgument) << name;
    EXPECT_THAT(p.status().message(), HasSubstr(name));
  }
}

TEST(ErpoParamsTest, PaperPresetFollowsTheEnvironmentsFamily) {
  auto paper = ErpoPreset("paper", Context("wallslava/level2", false));
  ASSERT_TRUE(paper.ok()) << paper.status();
  EXPECT_EQ(FormatErpoParams(*paper), FormatErpoParams(*ErpoPreset("paper-wallslava")));
  EXPECT_EQ(ErpoPreset("paper", Context("gridworld/100x100", false)).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(ErpoParamsTest, UnknownPresetIsAnErrorListingThePresets) {
  auto p = ErpoPreset("paper-lunarlander");
  EXPECT_EQ(p.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(p.status().message(), HasSubstr("paper-lunarlander"));
  EXPECT_THAT(p.status().message(), HasSubstr("paper-frozenlake"));
  EXPECT_FALSE(ErpoPreset("").ok());
  EXPECT_FALSE(ErpoPreset("Default").ok());
}

TEST(ErpoParamsTest, PaperPresetForMapsCatalogueFamilies) {
  const std::pair<const char*, const char*> cases[] = {
      {"frozenlake/level3", "paper-frozenlake"},     {"frozenlake/base", "paper-frozenlake"},
      {"cliffwalking/level1", "paper-cliffwalking"}, {"taxi/level2", "paper-taxi"},
      {"distshift/level1", "paper-distshift"},       {"wallslava/level3", "paper-wallslava"},
  };
  for (const auto& [env, preset] : cases) {
    auto name = PaperPresetFor(env);
    ASSERT_TRUE(name.ok()) << env << ": " << name.status();
    EXPECT_EQ(*name, preset) << env;
    EXPECT_TRUE(ErpoPreset(*name).ok()) << *name;
  }
  for (const char* env : {"gridworld/100x100", "frozenlake", "my/frozenlake/level1", ""}) {
    EXPECT_EQ(PaperPresetFor(env).status().code(), absl::StatusCode::kNotFound) << env;
  }
}

// A spec file gets the paper preset of the family it says (a copy of a catalogue level is not
// refused for its name); Minigrid's two are told apart only by name.
TEST(ErpoParamsTest, PaperPresetForAFileGoesByItsFamily) {
  EXPECT_EQ(*PaperPresetFor("l3.env", "frozenlake"), "paper-frozenlake");
  EXPECT_EQ(*PaperPresetFor("/tmp/cliff.env", "cliffwalking"), "paper-cliffwalking");
  EXPECT_EQ(*PaperPresetFor("taxi.env", "taxi"), "paper-taxi");
  EXPECT_EQ(*PaperPresetFor("frozenlake/level3", "frozenlake"), "paper-frozenlake");
  const auto minigrid = PaperPresetFor("mine.env", "minigrid");
  ASSERT_FALSE(minigrid.ok());
  EXPECT_THAT(minigrid.status().message(), HasSubstr("paper-distshift or paper-wallslava"));
  const auto table = PaperPresetFor("mine.npz", "table");
  ASSERT_FALSE(table.ok());
  EXPECT_THAT(table.status().message(), HasSubstr("family table"));
  PresetContext context = Context("l3.env", true);
  context.family = "frozenlake";
  auto paper = ErpoPreset("paper", context);
  ASSERT_TRUE(paper.ok()) << paper.status();
  EXPECT_EQ(paper->batch_size, ErpoPreset("paper-frozenlake")->batch_size);
}

// Each bad field is rejected with INVALID_ARGUMENT naming the field.
TEST(ErpoParamsTest, ValidationNamesTheBadField) {
  struct Case {
    const char* field;
    void (*set)(ErpoParams&);
  };
  const Case cases[] = {
      {"batch_size", [](ErpoParams& p) { p.batch_size = 0; }},
      {"shard_size", [](ErpoParams& p) { p.shard_size = -1; }},
      {"w0", [](ErpoParams& p) { p.w0 = 1.5; }},
      {"w0", [](ErpoParams& p) { p.w0 = -0.1; }},
      {"nu", [](ErpoParams& p) { p.nu = -0.01; }},
      {"w_floor",
       [](ErpoParams& p) {
         p.w0 = 0.2;
         p.w_floor = 0.3;
       }},
      {"alpha", [](ErpoParams& p) { p.alpha = 0.0; }},
      {"gamma", [](ErpoParams& p) { p.gamma = 0.0; }},
      {"gamma", [](ErpoParams& p) { p.gamma = 1.01; }},
      {"kappa", [](ErpoParams& p) { p.kappa = 0.0; }},
      {"beta", [](ErpoParams& p) { p.beta = 0.0; }},
      {"p_floor", [](ErpoParams& p) { p.p_floor = -1e-9; }},
      {"p_floor", [](ErpoParams& p) { p.p_floor = 1.0 / kActions; }},  // p_floor * A = 1
      {"p_floor", [](ErpoParams& p) { p.p_floor = 0.3; }},
      {"eps_soft", [](ErpoParams& p) { p.eps_soft = 1.5; }},
      {"delta", [](ErpoParams& p) { p.delta = -1.0; }},
      {"patience", [](ErpoParams& p) { p.patience = 0; }},
      {"max_iterations", [](ErpoParams& p) { p.max_iterations = 0; }},
      {"alpha", [](ErpoParams& p) { p.alpha = std::nan(""); }},
  };
  for (const Case& c : cases) {
    ErpoParams p;
    c.set(p);
    const absl::Status st = ValidateErpoParams(p, kActions);
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << c.field;
    EXPECT_THAT(st.message(), HasSubstr(c.field)) << st;
  }
}

TEST(ErpoParamsTest, EdgeValuesThatAreAllowed) {
  ErpoParams p;
  p.batch_size = 1;
  p.shard_size = 1;
  EXPECT_TRUE(ValidateErpoParams(p, kActions).ok());
  p.p_floor = 0.0;
  EXPECT_TRUE(ValidateErpoParams(p, kActions).ok());
  p.p_floor = 0.2499;  // p_floor * A just below 1
  EXPECT_TRUE(ValidateErpoParams(p, kActions).ok());
  p = ErpoParams{};
  p.w0 = 0.2;
  p.w_floor = 0.0;
  p.nu = 0.5;  // larger than w0
  EXPECT_TRUE(ValidateErpoParams(p, kActions).ok());
  p.w_floor = p.w0;  // constant schedule
  EXPECT_TRUE(ValidateErpoParams(p, kActions).ok());
  p.nu = 0.0;
  EXPECT_TRUE(ValidateErpoParams(p, kActions).ok());
}

TEST(WeightAtTest, NuLargerThanW0GoesToTheFloorAtIterationOneAndStays) {
  ErpoParams p;
  p.w0 = 0.2;
  p.nu = 0.5;
  p.w_floor = 0.01;
  EXPECT_EQ(p.WeightAt(0), 0.2);
  for (int64_t i = 1; i < 1000; ++i) ASSERT_EQ(p.WeightAt(i), 0.01) << i;
}

TEST(WeightAtTest, FloorZeroIsReachedExactly) {
  ErpoParams p;
  p.w0 = 0.5;
  p.nu = 0.25;
  p.w_floor = 0.0;
  EXPECT_EQ(p.WeightAt(0), 0.5);
  EXPECT_EQ(p.WeightAt(1), 0.25);
  EXPECT_EQ(p.WeightAt(2), 0.0);
  EXPECT_EQ(p.WeightAt(1'000'000), 0.0);
}

// w is computed from the integer iteration, so the floor is reached when the arithmetic says,
// not early or late by accumulated rounding.
TEST(WeightAtTest, ComputedFromTheIntegerIterationWithoutDrift) {
  ErpoParams p;
  p.w0 = 0.3;
  p.nu = 0.1;
  p.w_floor = 0.0;
  EXPECT_GT(p.WeightAt(2), 0.0);
  EXPECT_EQ(p.WeightAt(3), 0.0);
  p.w_floor = 0.01;
  EXPECT_GT(p.WeightAt(2), p.w_floor);
  EXPECT_EQ(p.WeightAt(3), 0.01);

  // 1.0 - 0.1 - 0.1 - ... (ten times) is 1.4e-16, not 0: a running subtraction would still be
  // above a zero floor at iteration 10 and never hit it exactly.
  p.w0 = 1.0;
  p.w_floor = 0.0;
  double running = p.w0;
  for (int i = 0; i < 10; ++i) running -= p.nu;
  ASSERT_GT(running, 0.0);  // the drift this guards against is real
  EXPECT_GT(p.WeightAt(9), 0.0);
  EXPECT_EQ(p.WeightAt(10), 0.0);
  // And each weight is w0 - i * nu itself.
  for (int64_t i = 0; i <= 10; ++i) {
    EXPECT_EQ(p.WeightAt(i), std::max(1.0 - static_cast<double>(i) * 0.1, 0.0)) << i;
  }
}

// shard_size=auto (0, the default): 8 shards of at most 100 episodes; a number is taken as it is.
TEST(ErpoParamsTest, AutoShardSizeCutsTheBatchInEightOfAtMostAHundred) {
  ErpoParams p;
  EXPECT_EQ(p.shard_size, 0);
  for (const auto& [batch, shard] : std::vector<std::pair<int64_t, int64_t>>{
           {1, 1}, {5, 1}, {8, 1}, {9, 2}, {50, 7}, {200, 25}, {800, 100}, {100000, 100}}) {
    p.batch_size = batch;
    EXPECT_EQ(p.ShardSize(), shard) << batch;
  }
  ASSERT_TRUE(SetErpoParam(p, "shard_size", "3").ok());
  EXPECT_EQ(p.ShardSize(), 3);
  ASSERT_TRUE(SetErpoParam(p, "shard_size", "auto").ok());
  EXPECT_EQ(p.shard_size, 0);
  EXPECT_THAT(FormatErpoParams(p), HasSubstr("shard_size=auto"));
  const absl::Status zero = SetErpoParam(p, "shard_size", "0");
  EXPECT_EQ(zero.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(zero.message(), HasSubstr("auto or an integer"));
}

TEST(SetErpoParamTest, SetsEveryFieldByNameAndAlias) {
  ErpoParams p;
  ASSERT_TRUE(SetErpoParam(p, "batch_size", "17").ok());
  EXPECT_EQ(p.batch_size, 17);
  ASSERT_TRUE(SetErpoParam(p, "B", "23").ok());
  EXPECT_EQ(p.batch_size, 23);
  ASSERT_TRUE(SetErpoParam(p, "shard_size", "5").ok());
  EXPECT_EQ(p.shard_size, 5);
  ASSERT_TRUE(SetErpoParam(p, "w0", "0.75").ok());
  EXPECT_EQ(p.w0, 0.75);
  ASSERT_TRUE(SetErpoParam(p, "nu", "0.125").ok());
  EXPECT_EQ(p.nu, 0.125);
  ASSERT_TRUE(SetErpoParam(p, "epsilon", "0.03").ok());
  EXPECT_EQ(p.w_floor, 0.03);
  ASSERT_TRUE(SetErpoParam(p, "w_floor", "0.05").ok());
  EXPECT_EQ(p.w_floor, 0.05);
  ASSERT_TRUE(SetErpoParam(p, "alpha", "2.5").ok());
  EXPECT_EQ(p.alpha, 2.5);
  ASSERT_TRUE(SetErpoParam(p, "gamma", "0.9").ok());
  EXPECT_EQ(p.gamma, 0.9);
  ASSERT_TRUE(SetErpoParam(p, "kappa", "1e-2").ok());
  EXPECT_EQ(p.kappa, 1e-2);
  ASSERT_TRUE(SetErpoParam(p, "beta", "4").ok());
  EXPECT_EQ(p.beta, 4.0);
  ASSERT_TRUE(SetErpoParam(p, "p_floor", "0").ok());
  EXPECT_EQ(p.p_floor, 0.0);
  ASSERT_TRUE(SetErpoParam(p, "eps_soft", "0.2").ok());
  EXPECT_EQ(p.eps_soft, 0.2);
  ASSERT_TRUE(SetErpoParam(p, "delta", "0.004").ok());
  EXPECT_EQ(p.delta, 0.004);
  ASSERT_TRUE(SetErpoParam(p, "patience", "7").ok());
  EXPECT_EQ(p.patience, 7);
  ASSERT_TRUE(SetErpoParam(p, "max_iterations", "99").ok());
  EXPECT_EQ(p.max_iterations, 99);
  ASSERT_TRUE(SetErpoParam(p, "seed", "18446744073709551615").ok());
  EXPECT_EQ(p.seed, UINT64_MAX);
  ASSERT_TRUE(SetErpoParam(p, "fitness_mode", "to-go").ok());
  EXPECT_EQ(p.fitness_mode, rollout::FitnessMode::kReturnToGo);
  ASSERT_TRUE(SetErpoParam(p, "fitness_mode", "episode").ok());
  EXPECT_EQ(p.fitness_mode, rollout::FitnessMode::kEpisodeReturn);
  for (const auto& [text, kind] : {std::pair{"minmax", FitnessTransformKind::kMinMax},
                                   std::pair{"fixed", FitnessTransformKind::kFixedShift},
                                   std::pair{"exp", FitnessTransformKind::kExponential}}) {
    ASSERT_TRUE(SetErpoParam(p, "transform", text).ok()) << text;
    EXPECT_EQ(p.transform, kind) << text;
  }
}

// Bad keys and values are INVALID_ARGUMENT naming the key.
TEST(SetErpoParamTest, BadKeysAndValuesNameTheKey) {
  const std::pair<const char*, const char*> cases[] = {
      {"alpah", "2"},
      {"batch_size", "1.5"},
      {"batch_size", "many"},
      {"batch_size", ""},
      {"alpha", "two"},
      {"alpha", "nan"},
      {"alpha", "inf"},
      {"w0", ""},
      {"patience", "3000000000"},
      {"max_iterations", "-"},
      {"seed", "-1"},
      {"seed", "18446744073709551616"},
      {"fitness_mode", "to_go"},
      {"transform", "minimax"},
      {"gamma", "0.9x"},
  };
  for (const auto& [key, value] : cases) {
    ErpoParams p;
    const absl::Status st = SetErpoParam(p, key, value);
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << key << "=" << value;
    EXPECT_THAT(st.message(), HasSubstr(key)) << key << "=" << value;
  }
}

// SetErpoParam accepts what FormatErpoParams prints, so a job record's line reproduces the job
// (for values %g prints exactly).
TEST(SetErpoParamTest, ParsesWhatFormatErpoParamsPrints) {
  ErpoParams p;
  p.batch_size = 41;
  p.shard_size = 3;
  p.w0 = 0.75;
  p.nu = 0.125;
  p.w_floor = 0.0625;
  p.alpha = 1.5;
  p.fitness_mode = rollout::FitnessMode::kReturnToGo;
  p.gamma = 0.5;
  p.transform = FitnessTransformKind::kFixedShift;
  p.kappa = 0.25;
  p.beta = 2;
  p.p_floor = 0.001;
  p.eps_soft = 0.05;
  p.delta = 0.02;
  p.patience = 9;
  p.max_iterations = 77;
  p.seed = 12345;
  const std::string text = FormatErpoParams(p);
  ErpoParams parsed;
  for (absl::string_view field : absl::StrSplit(text, ' ', absl::SkipEmpty())) {
    const size_t eq = field.find('=');
    ASSERT_NE(eq, absl::string_view::npos) << field;
    ASSERT_TRUE(SetErpoParam(parsed, field.substr(0, eq), field.substr(eq + 1)).ok()) << field;
  }
  EXPECT_EQ(FormatErpoParams(parsed), text);
  EXPECT_EQ(parsed.w_floor, p.w_floor);
  EXPECT_EQ(parsed.transform, p.transform);
  EXPECT_EQ(parsed.fitness_mode, p.fitness_mode);
  EXPECT_EQ(parsed.seed, p.seed);
}

// A rejected value leaves every field as it was, even where parsing got half-way (a negative
// or too large seed, a patience beyond int).
TEST(SetErpoParamTest, RejectedValuesChangeNothing) {
  ErpoParams params;
  params.seed = 42;
  params.patience = 7;
  const std::string before = FormatErpoParams(params);
  for (const auto& [key, value] : std::vector<std::pair<std::string, std::string>>{
           {"seed", "-1"}, {"seed", "18446744073709551616"}, {"patience", "3000000000"},
           {"alpha", "nan"}, {"fitness_mode", "sideways"}}) {
    EXPECT_FALSE(SetErpoParam(params, key, value).ok()) << key << "=" << value;
    EXPECT_EQ(FormatErpoParams(params), before) << key << "=" << value;
  }
}

}  // namespace
}  // namespace erpo::core
