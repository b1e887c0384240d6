#include "client/maps_command.h"

#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <variant>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/exit_codes.h"
#include "envs/environment.h"
#include "envs/environment_loader.h"
#include "envs/grid_map.h"
#include "envs/oracle.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::client {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::MatchesRegex;

struct CommandResult {
  int code = -1;
  std::string out;
  std::string err;
  std::vector<std::string> lines;
};

CommandResult Maps(const std::vector<std::string>& args) {
  std::ostringstream out;
  std::ostringstream err;
  CommandResult run;
  run.code = RunMapsCommand(args, out, err);
  run.out = out.str();
  run.err = err.str();
  run.lines = absl::StrSplit(run.out, '\n', absl::SkipEmpty());
  return run;
}

// A fresh, empty directory under the test's temporary directory.
std::string FreshDir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / "maps_command_test" / name;
  std::filesystem::remove_all(dir);
  return dir.string();
}

std::shared_ptr<const envs::Environment> Load(const std::string& path) {
  auto env = envs::LoadEnvironment(path);
  EXPECT_TRUE(env.ok()) << env.status();
  return env.ok() ? *env : nullptr;
}

TEST(MapsCommandTest, HelpListsEveryFlag) {
  const CommandResult run = Maps({"--help"});
  EXPECT_EQ(run.code, kExitOk);
  EXPECT_THAT(run.out, HasSubstr("Usage: erpo maps"));
  for (const char* flag : {"--family", "--size", "--count", "--first-seed", "--new-holes", "--out",
                           "--frozen-probability", "--obstacle-density", "--starts", "--goals",
                           "--oracle-limit", "--help"}) {
    EXPECT_THAT(run.out, HasSubstr(flag));
  }
  EXPECT_TRUE(run.err.empty());
}

TEST(MapsCommandTest, WritesFrozenLakePairsThatLoadBack) {
  const std::string dir = FreshDir("frozenlake");
  const CommandResult run = Maps({"--family", "frozenlake", "--size", "8", "--count", "3",
                                  "--first-seed", "11", "--new-holes", "3", "--out", dir});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_TRUE(run.err.empty());
  ASSERT_EQ(run.lines.size(), 3u) << run.out;
  for (int i = 0; i < 3; ++i) {
    const std::string stem = absl::StrCat(dir, "/frozenlake8-", 11 + i);
    const std::string base_path = stem + "-base.env";
    const std::string shifted_path = stem + ".env";
    EXPECT_THAT(run.lines[i], AllOf(HasSubstr("base=" + base_path + " "),
                                    HasSubstr("shifted=" + shifted_path + " "),
                                    MatchesRegex(".* base_return=[0-9.]+ shifted_return=[0-9.]+ "
                                                 "shifted_optimal=[0-9.]+ optimality=[0-9.]+")));
    const auto base = Load(base_path);
    const auto shifted = Load(shifted_path);
    ASSERT_NE(base, nullptr);
    ASSERT_NE(shifted, nullptr);
    EXPECT_EQ(base->spec.family, envs::Family::kFrozenLake);
    EXPECT_TRUE(base->spec.base.empty());
    EXPECT_EQ(shifted->spec.base, base_path);
    EXPECT_EQ(shifted->spec.slippery, std::optional<bool>(true));
    const auto& before = std::get<envs::GridMap>(base->layout);
    const auto& after = std::get<envs::GridMap>(shifted->layout);
    EXPECT_EQ(after.CountCells(envs::Cell::kHole), before.CountCells(envs::Cell::kHole) + 3);

    // The printed returns are the base optimum's exact returns on the two files' maps.
    const auto optimum = envs::SolveOptimal(base->mdp);
    ASSERT_TRUE(optimum.ok());
    const double on_base = *envs::ExpectedReturn(base->mdp, optimum->greedy_actions);
    const double on_shifted = *envs::ExpectedReturn(shifted->mdp, optimum->greedy_actions);
    EXPECT_THAT(run.lines[i], HasSubstr(absl::StrFormat("base_return=%.2f ", on_base)));
    EXPECT_THAT(run.lines[i], HasSubstr(absl::StrFormat("shifted_return=%.2f ", on_shifted)));
    EXPECT_LT(on_shifted, on_base);
  }
  // No temporary files left behind.
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    EXPECT_THAT(entry.path().string(), MatchesRegex(".*/frozenlake8-1[123](-base)?\\.env"));
    ++files;
  }
  EXPECT_EQ(files, 6);
}

TEST(MapsCommandTest, SameSeedsWriteTheSameFiles) {
  auto read = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  };
  const std::string a = FreshDir("same_a");
  const std::string b = FreshDir("same_b");
  for (const std::string& dir : {a, b}) {
    ASSERT_EQ(Maps({"--family", "frozenlake", "--size", "6", "--count", "1", "--first-seed", "4",
                    "--new-holes", "2", "--out", dir, "--frozen-probability", "0.9"})
                  .code,
              kExitOk);
  }
  EXPECT_EQ(read(a + "/frozenlake6-4-base.env"), read(b + "/frozenlake6-4-base.env"));
  EXPECT_THAT(read(a + "/frozenlake6-4-base.env"), HasSubstr("frozen probability 0.9"));
  // The shifted files differ only in the base: line (the directory).
  std::string shifted_a = read(a + "/frozenlake6-4.env");
  std::string shifted_b = read(b + "/frozenlake6-4.env");
  EXPECT_NE(shifted_a.find("base: " + a + "/frozenlake6-4-base.env\n"), std::string::npos);
  shifted_a.replace(shifted_a.find(a), a.size(), "DIR");
  shifted_b.replace(shifted_b.find(b), b.size(), "DIR");
  EXPECT_EQ(shifted_a, shifted_b);
}

TEST(MapsCommandTest, WritesGridWorldPairsWithNewWalls) {
  const std::string dir = FreshDir("gridworld");
  const CommandResult run =
      Maps({"--family", "gridworld", "--size", "16", "--count", "2", "--first-seed", "1",
            "--new-holes", "5", "--out", dir, "--starts", "3", "--goals", "2"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  ASSERT_EQ(run.lines.size(), 2u);
  for (const int seed : {1, 2}) {
    const std::string stem = absl::StrCat(dir, "/gridworld16-", seed);
    const auto base = Load(stem + "-base.env");
    const auto shifted = Load(stem + ".env");
    ASSERT_NE(base, nullptr);
    ASSERT_NE(shifted, nullptr);
    const auto& before = std::get<envs::GridMap>(base->layout);
    const auto& after = std::get<envs::GridMap>(shifted->layout);
    EXPECT_EQ(before.width, 16);
    EXPECT_EQ(before.starts.size(), 3u);
    EXPECT_EQ(before.CountCells(envs::Cell::kGoal), 2);
    EXPECT_EQ(after.CountCells(envs::Cell::kWall), before.CountCells(envs::Cell::kWall) + 5);
    EXPECT_EQ(after.starts, before.starts);
    EXPECT_EQ(shifted->spec.base, stem + "-base.env");
  }
}

TEST(MapsCommandTest, UsageErrorsExitTwoAndSayWhy) {
  const std::string dir = FreshDir("usage");
  const std::vector<std::string> good = {"--family",    "frozenlake", "--size",       "8",
                                         "--count",     "1",          "--first-seed", "1",
                                         "--new-holes", "2",          "--out",        dir};
  auto with = [&](const std::string& flag, const std::string& value) {
    std::vector<std::string> args = good;
    for (size_t i = 0; i + 1 < args.size(); i += 2) {
      if (args[i] == flag) {
        args[i + 1] = value;
        return args;
      }
    }
    args.push_back(flag);
    args.push_back(value);
    return args;
  };
  auto without = [&](const std::string& flag) {
    std::vector<std::string> args;
    for (size_t i = 0; i + 1 < good.size(); i += 2) {
      if (good[i] != flag) args.insert(args.end(), {good[i], good[i + 1]});
    }
    return args;
  };
  const struct {
    std::vector<std::string> args;
    const char* message;
  } cases[] = {
      {with("--family", "taxi"), "--family must be frozenlake or gridworld; got 'taxi'"},
      {with("--size", "1"), "--size must be an integer in [2, 256]; got '1'"},
      {with("--size", "300"), "--size must be an integer in [2, 256]"},
      {with("--size", "eight"), "--size must be an integer"},
      {with("--count", "0"), "--count must be an integer in [1, 10000]"},
      {with("--new-holes", "0"), "--new-holes must be an integer in [1, "},
      {with("--first-seed", "-3"), "--first-seed must be an integer in [0, 2^64)"},
      {with("--frozen-probability", "0"), "--frozen-probability must be a number in (0, 1]"},
      {with("--frozen-probability", "1.5"), "--frozen-probability must be a number in (0, 1]"},
      {with("--starts", "3"), "--starts applies to --family gridworld only"},
      {with("--oracle-limit", "-1"), "--oracle-limit must be a non-negative number"},
      {without("--out"), "--out is required"},
      {without("--new-holes"), "--new-holes is required"},
      {without("--family"), "--family is required"},
      {with("--colour", "red"), "unknown flag"},
  };
  for (const auto& c : cases) {
    const CommandResult run = Maps(c.args);
    EXPECT_EQ(run.code, kExitUsage) << c.message;
    EXPECT_THAT(run.err, HasSubstr(c.message));
    EXPECT_TRUE(run.out.empty());
  }
  EXPECT_FALSE(std::filesystem::exists(dir)) << "nothing is written on a usage error";

  std::vector<std::string> grid = with("--family", "gridworld");
  grid.insert(grid.end(), {"--frozen-probability", "0.7"});
  EXPECT_THAT(Maps(grid).err,
              HasSubstr("--frozen-probability applies to --family frozenlake only"));
}

TEST(MapsCommandTest, AMapThatCannotTakeTheHolesFailsNamingTheSeed) {
  const std::string dir = FreshDir("too_many");
  const CommandResult run =
      Maps({"--family", "frozenlake", "--size", "2", "--count", "1", "--first-seed", "5",
            "--new-holes", "3", "--out", dir, "--frozen-probability", "1"});
  EXPECT_EQ(run.code, kExitFailure);
  EXPECT_THAT(run.err, AllOf(HasSubstr("seed 5"), HasSubstr("new holes fit")));
  EXPECT_FALSE(std::filesystem::exists(dir + "/frozenlake2-5-base.env"))
      << "neither file of a failed pair is written";
}

}  // namespace
}  // namespace erpo::client
