#include "experiments/comparison.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "client/compare_command.h"
#include "client/envs_command.h"
#include "client/exit_codes.h"
#include "envs/oracle.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace erpo::client {
namespace {

using ::testing::HasSubstr;

struct CommandResult {
  int code = -1;
  std::string out;
  std::string err;
};

CommandResult Compare(const std::vector<std::string>& args) {
  std::ostringstream out;
  std::ostringstream err;
  CommandResult run;
  run.code = RunCompareCommand(args, out, err);
  run.out = out.str();
  run.err = err.str();
  return run;
}

std::string TempPath(const std::string& name) {
  const auto dir = std::filesystem::path(::testing::TempDir()) /
                   ::testing::UnitTest::GetInstance()->current_test_info()->name();
  std::filesystem::create_directories(dir);
  const auto path = dir / name;
  std::filesystem::remove(path);
  return path.string();
}

std::vector<nlohmann::json> ReadLines(const std::string& path) {
  std::ifstream in(path);
  std::vector<nlohmann::json> lines;
  for (std::string text; std::getline(in, text);) lines.push_back(nlohmann::json::parse(text));
  return lines;
}

experiments::RunResult SampleResult() {
  experiments::RunResult r;
  r.key = {"taxi/level2", "ppo-b", 3};
  r.budget = 2'000'000;
  r.preset = "paper";
  r.stop_at = 0.99;
  r.optimal_return = 2485.6;
  r.returned = "greedy";
  r.curve = {{0, 0.0, -0.5, -0.4}, {1000, 0.25, 0.5, 0.96}, {5000, 1.5, 0.97, 0.995}};
  r.steps_to[0] = 1000;
  r.steps_to[1] = 5000;
  r.seconds_to[0] = 0.25;
  r.seconds_to[1] = 1.5;
  r.final_optimality = 0.995;
  r.final_greedy_optimality = 0.995;
  r.env_steps = 5000;
  r.wall_seconds = 1.5;
  r.parameters = {{"learning_rate", "0.01"}, {"n_steps", "512"}};
  r.plan_length = 12;
  r.nodes_expanded = 345;
  r.path_length = 35.5;
  return r;
}

TEST(ComparisonTest, ResultsLineRoundTrips) {
  const experiments::RunResult r = SampleResult();
  const std::string line = experiments::RunResultToJson(r).dump();
  auto back = experiments::RunResultFromJson(nlohmann::json::parse(line));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, r);

  experiments::RunResult unreached = r;
  unreached.steps_to[1].reset();
  unreached.seconds_to[1].reset();
  unreached.plan_length.reset();
  unreached.error = "boom";
  unreached.stop_at.reset();
  auto back2 = experiments::RunResultFromJson(experiments::RunResultToJson(unreached));
  ASSERT_TRUE(back2.ok()) << back2.status();
  EXPECT_EQ(*back2, unreached);
}

TEST(ComparisonTest, RefusesLinesItDidNotWrite) {
  nlohmann::json j = experiments::RunResultToJson(SampleResult());
  j.erase("budget");
  auto missing = experiments::RunResultFromJson(j);
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("budget"));
  j = experiments::RunResultToJson(SampleResult());
  j["curve"] = {{1, 2}};
  EXPECT_FALSE(experiments::RunResultFromJson(j).ok());
  EXPECT_FALSE(experiments::RunResultFromJson(nlohmann::json::array()).ok());
}

TEST(ComparisonTest, SummaryMedianCountsUnreachedRunsAsInfinite) {
  std::vector<experiments::RunResult> runs(3, SampleResult());
  runs[0].steps_to[0] = 100;
  runs[1].steps_to[0] = 300;
  runs[2].steps_to[0].reset();
  experiments::MethodSummary s = experiments::Summarise("l", "m", runs);
  EXPECT_EQ(s.runs, 3);
  EXPECT_EQ(s.steps_to[0].size(), 2u);
  ASSERT_TRUE(s.median_steps_to_95.has_value());
  EXPECT_DOUBLE_EQ(*s.median_steps_to_95, 300.0);  // 100, 300, inf
  runs[1].steps_to[0].reset();
  EXPECT_FALSE(experiments::Summarise("l", "m", runs).median_steps_to_95.has_value());  // 100, inf, inf
  EXPECT_EQ(experiments::MeanSpread({100, 300}, 3), "200 ± 1.4e+02 (2/3)");
  EXPECT_EQ(experiments::MeanSpread({}, 3), "not reached");
}

TEST(ComparisonTest, ErpoRunRecordsACurveFromItsStartingPolicy) {
  experiments::ComparisonSettings settings;
  auto level = experiments::PrepareComparisonLevel("cliffwalking/level1", settings);
  ASSERT_TRUE(level.ok()) << level.status();
  const experiments::RunResult r = experiments::RunMethod(*level, {"cliffwalking/level1", "erpo", 1}, 200'000, settings);
  ASSERT_TRUE(r.error.empty()) << r.error;
  ASSERT_GE(r.curve.size(), 3u);
  EXPECT_EQ(r.curve.front().env_steps, 0);
  EXPECT_LT(r.curve.front().optimality, 0.95);  // the base's optimum is far from this level's
  for (size_t i = 1; i < r.curve.size(); ++i) {
    EXPECT_GT(r.curve[i].env_steps, r.curve[i - 1].env_steps);
    EXPECT_GE(r.curve[i].seconds, r.curve[i - 1].seconds);
  }
  ASSERT_TRUE(r.steps_to[1].has_value());            // ERPO solves this level in about 3e4 steps
  EXPECT_EQ(r.env_steps, r.curve.back().env_steps);  // it stopped at 0.99 (--stop-at)
  EXPECT_GE(r.final_optimality, 0.99);
  EXPECT_LT(r.env_steps, 200'000);
}

TEST(ComparisonTest, WarmStartedRunsStartFromTheBaseSolution) {
  experiments::ComparisonSettings settings;
  auto level = experiments::PrepareComparisonLevel("frozenlake/level1", settings);
  ASSERT_TRUE(level.ok()) << level.status();
  auto base_return = envs::ExpectedReturn(*level->mdp, level->pi_old);
  ASSERT_TRUE(base_return.ok());
  for (const char* method : {"ppo-b", "a2c-b", "dqn-b"}) {
    SCOPED_TRACE(method);
    const experiments::RunResult r = experiments::RunMethod(*level, {"frozenlake/level1", method, 1}, 5'000, settings);
    ASSERT_TRUE(r.error.empty()) << r.error;
    ASSERT_FALSE(r.curve.empty());
    EXPECT_EQ(r.curve.front().env_steps, 0);
    // The greedy policy of the base's solution, evaluated on the level.
    auto greedy_return = envs::ExpectedReturn(*level->mdp, level->pi_old.GreedyActions());
    ASSERT_TRUE(greedy_return.ok());
    EXPECT_NEAR(r.curve.front().greedy_optimality, *greedy_return / level->optimal_return, 1e-9);
  }
  const experiments::RunResult ppo_b = experiments::RunMethod(*level, {"frozenlake/level1", "ppo-b", 1}, 5'000, settings);
  // Logits are log(pi_old) with zeros clamped at 1e-6, so the start is pi_old to about 1e-5.
  EXPECT_NEAR(ppo_b.curve.front().optimality, *base_return / level->optimal_return, 1e-4);
}

TEST(ComparisonTest, SweepResumesWithoutRedoingFinishedRuns) {
  const std::string results = TempPath("results.jsonl");
  const std::vector<std::string> args = {
      "--levels", "cliffwalking/level1", "--methods", "erpo,astar", "--seeds", "2", "--budget",
      "1e5",      "--results",           results,     "--jobs",     "2"};
  const CommandResult first = Compare(args);
  ASSERT_EQ(first.code, kExitOk) << first.err;
  EXPECT_THAT(first.err, HasSubstr("3 runs to do, 0 already"));
  ASSERT_EQ(ReadLines(results).size(), 3u);  // erpo seeds 1-2, astar once

  // Drop the last line, as if the sweep had been killed before it: only that run is redone.
  auto lines = ReadLines(results);
  {
    std::ofstream rewrite(results, std::ios::trunc);
    for (size_t i = 0; i + 1 < lines.size(); ++i) rewrite << lines[i].dump() << "\n";
  }
  const CommandResult second = Compare(args);
  ASSERT_EQ(second.code, kExitOk) << second.err;
  EXPECT_THAT(second.err, HasSubstr("1 runs to do, 2 already"));
  const auto redone = ReadLines(results);
  ASSERT_EQ(redone.size(), 3u);
  // Runs are deterministic in their seed: the redone run has the same curve, timings aside.
  for (const char* field :
       {"level", "method", "seed", "steps_to_95", "steps_to_99", "final_optimality", "env_steps"}) {
    EXPECT_EQ(redone.back()[field], lines.back()[field]) << field;
  }
  ASSERT_EQ(redone.back()["curve"].size(), lines.back()["curve"].size());
  for (size_t i = 0; i < lines.back()["curve"].size(); ++i) {
    EXPECT_EQ(redone.back()["curve"][i][2], lines.back()["curve"][i][2]);
  }

  const CommandResult third = Compare(args);
  EXPECT_THAT(third.err, HasSubstr("0 runs to do, 3 already"));
  // A different budget makes the old lines not count.
  std::vector<std::string> bigger = args;
  bigger[7] = "2e5";
  EXPECT_THAT(Compare(bigger).err, HasSubstr("3 runs to do, 0 already"));
  // So does another stopping threshold.
  std::vector<std::string> no_stop = args;
  no_stop.insert(no_stop.end(), {"--stop-at", "none"});
  EXPECT_THAT(Compare(no_stop).err, HasSubstr("3 runs to do, 0 already"));
}

TEST(ComparisonTest, ACorruptResultsLineIsReportedWithItsNumber) {
  const std::string results = TempPath("results.jsonl");
  {
    std::ofstream out(results);
    out << experiments::RunResultToJson(SampleResult()).dump() << "\n"
        << "{not json\n";
  }
  const CommandResult r =
      Compare({"--levels", "cliffwalking/level1", "--methods", "astar", "--results", results});
  EXPECT_EQ(r.code, kExitFailure);
  EXPECT_THAT(r.err, HasSubstr("line 2"));
}

TEST(ComparisonTest, BadFlagsAreUsageErrors) {
  CommandResult r = Compare({"--methods", "erpo,sarsa"});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_THAT(r.err, HasSubstr("unknown method 'sarsa'"));
  EXPECT_THAT(r.err, HasSubstr("ppo-dr"));
  r = Compare({"--levels", "cliffwalking/level1", "--set", "sac.lr=1"});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_THAT(r.err, HasSubstr("unknown prefix 'sac'"));
  r = Compare({"--levels", "cliffwalking/level1", "--set", "ppo.n_stepz=5"});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_THAT(r.err, HasSubstr("n_stepz"));
  r = Compare({"--levels", "cliffwalking/base"});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_THAT(r.err, HasSubstr("base map"));
  r = Compare({"--budget", "taxi=abc"});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_THAT(Compare({"--stop-at", "2"}).err, HasSubstr("--stop-at"));
  EXPECT_EQ(Compare({"--help"}).code, kExitOk);
}

}  // namespace
}  // namespace erpo::client

namespace erpo::client {
namespace {

// A table file compares like the level it copies; planners refuse it; a file needs a base.
TEST(ComparisonTest, TableLevelsCompareWithABaseFile) {
  const std::string level = TempPath("level1.npz");
  const std::string base = TempPath("base.npz");
  std::ostringstream sink;
  ASSERT_EQ(RunEnvsCommand({"--show", "cliffwalking/level1", "--export", "npz", "--out", level}, sink, sink), 0);
  ASSERT_EQ(RunEnvsCommand({"--show", "cliffwalking/base", "--export", "npz", "--out", base}, sink, sink), 0);
  const std::vector<std::string> common = {"--methods", "erpo", "--seeds", "1", "--budget", "1e5", "--output", "json"};
  std::vector<std::string> file_args = {"--levels", level, "--base", base};
  file_args.insert(file_args.end(), common.begin(), common.end());
  std::vector<std::string> catalogue_args = {"--levels", "cliffwalking/level1"};
  catalogue_args.insert(catalogue_args.end(), common.begin(), common.end());
  const CommandResult file = Compare(file_args);
  ASSERT_EQ(file.code, kExitOk) << file.err;
  const CommandResult catalogue = Compare(catalogue_args);
  ASSERT_EQ(catalogue.code, kExitOk) << catalogue.err;
  // The same run: the same steps and optimality (only the name and the clock differ).
  const nlohmann::json a = nlohmann::json::parse(file.out, nullptr, false);
  const nlohmann::json b = nlohmann::json::parse(catalogue.out, nullptr, false);
  ASSERT_TRUE(a.is_array() && b.is_array() && a.size() == b.size() && !a.empty()) << file.out;
  for (size_t i = 0; i < a.size(); ++i) {
    for (const auto& [key, value] : b[i].items()) {
      if (key == "level" || key.find("seconds") != std::string::npos) continue;
      EXPECT_EQ(a[i][key], value) << key;
    }
  }

  const CommandResult planner = Compare({"--levels", level, "--base", base, "--methods", "astar"});
  EXPECT_EQ(planner.code, kExitUsage);
  EXPECT_THAT(planner.err, HasSubstr("table environment"));
  const CommandResult no_base = Compare({"--levels", level, "--methods", "erpo"});
  EXPECT_EQ(no_base.code, kExitUsage);
  EXPECT_THAT(no_base.err, HasSubstr("--base"));
}

}  // namespace
}  // namespace erpo::client
