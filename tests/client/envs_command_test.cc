#include "client/envs_command.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/exit_codes.h"
#include "client/policy_files.h"
#include "envs/environment_loader.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/oracle.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace erpo::client {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

struct CommandResult {
  int code = -1;
  std::string out;
  std::string err;
};

CommandResult Envs(const std::vector<std::string>& args) {
  std::ostringstream out;
  std::ostringstream err;
  CommandResult run;
  run.code = RunEnvsCommand(args, out, err);
  run.out = out.str();
  run.err = err.str();
  return run;
}

// Writes `text` to a fresh file in the test's temporary directory and returns its path.
std::string WriteTempFile(const std::string& name, const std::string& text) {
  // One directory a test: ctest runs the tests of this binary as parallel processes, and
  // two writing the same file raced (one read another's half-written policy).
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) /
      absl::StrCat("envs_command_test_", getpid(), "_", ::testing::UnitTest::GetInstance()->current_test_info()->name());
  std::filesystem::create_directories(dir);
  const std::filesystem::path path = dir / name;
  std::ofstream(path, std::ios::binary) << text;
  return path.string();
}

nlohmann::json ParseJson(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  EXPECT_FALSE(j.is_discarded()) << "not JSON:\n" << text;
  return j;
}

TEST(EnvsCommandTest, HelpListsEveryFlag) {
  const CommandResult run = Envs({"--help"});
  EXPECT_EQ(run.code, kExitOk);
  EXPECT_THAT(run.out, HasSubstr("Usage: erpo envs"));
  for (const char* flag : {"--output", "--show", "--file", "--base", "--oracle-limit", "--help"}) {
    EXPECT_THAT(run.out, HasSubstr(flag));
  }
  EXPECT_TRUE(run.err.empty());
}

TEST(EnvsCommandTest, UsageErrorsExitTwoAndSayWhy) {
  const CommandResult unknown = Envs({"--colour", "red"});
  EXPECT_EQ(unknown.code, kExitUsage);
  EXPECT_THAT(unknown.err, AllOf(HasSubstr("--colour"), HasSubstr("unknown flag")));
  EXPECT_TRUE(unknown.out.empty());

  const CommandResult positional = Envs({"frozenlake/base"});
  EXPECT_EQ(positional.code, kExitUsage);
  EXPECT_THAT(positional.err, AllOf(HasSubstr("'frozenlake/base'"), HasSubstr("--show")));

  const CommandResult format = Envs({"--output", "xml"});
  EXPECT_EQ(format.code, kExitUsage);
  EXPECT_THAT(format.err, HasSubstr("--output must be text or json; got 'xml'"));

  const CommandResult no_value = Envs({"--show"});
  EXPECT_EQ(no_value.code, kExitUsage);
  EXPECT_THAT(no_value.err, HasSubstr("--show needs a value"));

  const CommandResult limit = Envs({"--oracle-limit", "lots"});
  EXPECT_EQ(limit.code, kExitUsage);
  EXPECT_THAT(limit.err, HasSubstr("--oracle-limit"));
  EXPECT_EQ(Envs({"--oracle-limit", "-5"}).code, kExitUsage);

  const CommandResult base_alone = Envs({"--base", "frozenlake/base"});
  EXPECT_EQ(base_alone.code, kExitUsage);
  EXPECT_THAT(base_alone.err, HasSubstr("--base needs --file"));
}

TEST(EnvsCommandTest, JsonListsTheWholeCatalogue) {
  const CommandResult run = Envs({"--output", "json"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  const nlohmann::json list = ParseJson(run.out);
  ASSERT_TRUE(list.is_array());
  const auto& catalogue = envs::BuiltinCatalogue();
  ASSERT_EQ(list.size(), 24u);
  ASSERT_EQ(catalogue.size(), 24u);
  for (size_t i = 0; i < list.size(); ++i) {
    const nlohmann::json& level = list[i];
    const envs::CatalogueEntry& entry = catalogue[i];
    SCOPED_TRACE(entry.name);
    for (const char* key : {"name", "states", "actions", "max_steps", "tv_mean", "tv_max",
                            "optimal_return", "base_policy_return"}) {
      EXPECT_TRUE(level.contains(key)) << key;
    }
    EXPECT_EQ(level.value("name", ""), entry.name);
    EXPECT_TRUE(level["states"].is_number_integer());
    EXPECT_GT(level["states"].get<int>(), 0);
    EXPECT_TRUE(level["actions"].is_number_integer());
    EXPECT_TRUE(level["max_steps"].is_number_integer());
    // Shift only for levels, which have a base.
    EXPECT_EQ(level["tv_mean"].is_null(), entry.spec.base.empty());
    EXPECT_EQ(level["tv_max"].is_null(), entry.spec.base.empty());
    if (!entry.spec.base.empty()) {
      EXPECT_GT(level["tv_mean"].get<double>(), 0.0);
      EXPECT_LE(level["tv_mean"].get<double>(), level["tv_max"].get<double>());
      EXPECT_LE(level["tv_max"].get<double>(), 1.0);
    }
    // The optima everywhere (the 1000 x 1000 pair's by shortest paths); the uniform policy's
    // return, which needs the induction, everywhere but there, which says why.
    const bool huge = entry.name.find("1000x1000") != std::string::npos;
    EXPECT_FALSE(level["optimal_return"].is_null());
    EXPECT_FALSE(level["base_policy_return"].is_null());
    EXPECT_EQ(level["uniform_policy_return"].is_null(), huge);
    if (huge) {
      EXPECT_THAT(level.value("oracle_note", ""), HasSubstr("uniform policy not evaluated: exact oracle skipped"));
      EXPECT_EQ(level["states"].get<int>(), 1000000);
    }
  }
}

TEST(EnvsCommandTest, JsonNumbersAreTheOraclesAndTheTable) {
  const CommandResult run = Envs({"--output=json"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  const nlohmann::json list = ParseJson(run.out);
  ASSERT_TRUE(list.is_array());
  // frozenlake/base: 8 x 8, 4 actions, cap 500; its optimum as the oracle computes it.
  const nlohmann::json& lake = list.at(0);
  EXPECT_EQ(lake["name"], "frozenlake/base");
  EXPECT_EQ(lake["states"], 64);
  EXPECT_EQ(lake["actions"], 4);
  EXPECT_EQ(lake["max_steps"], 500);
  auto entry = envs::FindCatalogueEntry("frozenlake/base");
  ASSERT_TRUE(entry.ok());
  auto env = envs::BuildEnvironment((*entry)->spec);
  ASSERT_TRUE(env.ok());
  auto solution = envs::SolveOptimal(env->mdp);
  ASSERT_TRUE(solution.ok());
  EXPECT_DOUBLE_EQ(lake["optimal_return"].get<double>(), solution->optimal_return);
  // cliffwalking/base: 13 steps, 12 of them -1, then +500: 488 (hand count).
  const nlohmann::json& cliff = list.at(4);
  EXPECT_EQ(cliff["name"], "cliffwalking/base");
  EXPECT_EQ(cliff["states"], 48);
  EXPECT_NEAR(cliff["optimal_return"].get<double>(), 488.0, 1e-9);
  // taxi: 500 states, 6 actions.
  EXPECT_EQ(list.at(8)["states"], 500);
  EXPECT_EQ(list.at(8)["actions"], 6);
}

TEST(EnvsCommandTest, TextTableNamesEveryLevel) {
  const CommandResult run = Envs({});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  for (const envs::CatalogueEntry& entry : envs::BuiltinCatalogue()) {
    EXPECT_THAT(run.out, HasSubstr(entry.name + " ")) << entry.name;
  }
  EXPECT_THAT(run.out, AllOf(HasSubstr("tv_mean"), HasSubstr("optimal"), HasSubstr("base_pol")));
  // The skipped oracle is explained under the table.
  EXPECT_THAT(run.out, HasSubstr("gridworld/1000x1000: uniform policy not evaluated: exact oracle skipped"));
}

TEST(EnvsCommandTest, ShowPrintsTheSpecAndMap) {
  const CommandResult run = Envs({"--show", "frozenlake/base"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_THAT(run.out, HasSubstr("family: frozenlake\n"));
  EXPECT_THAT(run.out, HasSubstr("map:\nSFFFFFFF\nFFFFFFFF\nFFFHFFFF\n"));
  EXPECT_THAT(run.out, HasSubstr("FFFFFFFG\n"));

  const CommandResult taxi = Envs({"--show", "taxi/base"});
  ASSERT_EQ(taxi.code, kExitOk) << taxi.err;
  EXPECT_THAT(taxi.out, HasSubstr("|R: | : :G|\n"));
}

TEST(EnvsCommandTest, ShowGeneratedGridWorldPrintsTheGeneratedMap) {
  const CommandResult run = Envs({"--show", "gridworld/100x100"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_THAT(run.out, AllOf(HasSubstr("width: 100\n"), HasSubstr("# generated map:\n")));
  // 100 commented rows of 100 cells after the marker.
  const std::string map = run.out.substr(run.out.find("# generated map:\n") + 17);
  std::istringstream rows(map);
  std::string row;
  int count = 0;
  while (std::getline(rows, row)) {
    EXPECT_EQ(row.size(), 102u);
    EXPECT_EQ(row.substr(0, 2), "# ");
    ++count;
  }
  EXPECT_EQ(count, 100);
  // What it prints parses back as the level's spec, which regenerates the same map.
  auto parsed = envs::ParseEnvironmentSpec(run.out);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(envs::FormatEnvironmentSpec(*parsed), envs::FormatEnvironmentSpec((*envs::FindCatalogueEntry("gridworld/100x100"))->spec));
  // A 10^6-cell map is not printed.
  const CommandResult large = Envs({"--show", "gridworld/1000x1000"});
  ASSERT_EQ(large.code, kExitOk) << large.err;
  EXPECT_LT(large.out.size(), 2000u);
  EXPECT_THAT(large.out, HasSubstr("1000 x 1000 cells, not printed"));
  EXPECT_TRUE(envs::ParseEnvironmentSpec(large.out).ok());
}

// --export optimum writes the base's greedy optimum as a policy file --base-policy takes.
TEST(EnvsCommandTest, ExportOptimumWritesTheGreedyOptimum) {
  const std::string path = WriteTempFile("optimum.npy", "");
  const CommandResult run = Envs({"--show", "frozenlake/base", "--export", "optimum", "--out", path});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_THAT(run.err, HasSubstr("optimal return 435.04"));
  auto policy = ReadPolicyFile(path);
  ASSERT_TRUE(policy.ok()) << policy.status();
  auto env = envs::LoadEnvironment("frozenlake/base");
  ASSERT_TRUE(env.ok());
  auto solution = envs::SolveOptimal((*env)->mdp);
  for (int s = 0; s < policy->num_states(); ++s) EXPECT_EQ((*policy)(s, solution->greedy_actions[s]), 1.0) << s;
  EXPECT_EQ(Envs({"--show", "frozenlake/base", "--export", "optimum", "--out", "pi.txt"}).code, kExitUsage);
  const CommandResult over = Envs({"--show", "frozenlake/base", "--export", "optimum", "--out", path, "--oracle-limit", "10"});
  EXPECT_EQ(over.code, kExitFailure);
}

TEST(EnvsCommandTest, ShowJson) {
  const CommandResult run = Envs({"--show", "wallslava/level1", "--output", "json"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  const nlohmann::json j = ParseJson(run.out);
  EXPECT_EQ(j.value("name", ""), "wallslava/level1");
  EXPECT_EQ(j.value("map", ""),
            "########\n#>.....#\n#......#\n#.LLLLL#\n#......#\n#......#\n#.....G#\n########\n");
  EXPECT_THAT(j.value("spec", ""), HasSubstr("family: minigrid\n"));
}

TEST(EnvsCommandTest, ShowUnknownNameExitsOne) {
  const CommandResult run = Envs({"--show", "frozenlake/level9"});
  EXPECT_EQ(run.code, kExitFailure);
  EXPECT_THAT(run.err, HasSubstr("'frozenlake/level9'"));
}

// A user's level: Gymnasium's 4x4 lake made deterministic. The shortest safe way has 6 steps
// (0 -> 4 -> 8 -> 9 -> 13 -> 14 -> 15), so the optimum is 500 - 6 = 494.
constexpr char kUserLake[] =
    "family: frozenlake\n"
    "description: my lake\n"
    "slippery: false\n"
    "map:\n"
    "SFFF\n"
    "FHFH\n"
    "FFFH\n"
    "HFFG\n";

TEST(EnvsCommandTest, FileSummarisesAUsersSpec) {
  const std::string path = WriteTempFile("lake.env", kUserLake);
  const CommandResult run = Envs({"--file", path, "--output", "json"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  const nlohmann::json list = ParseJson(run.out);
  ASSERT_TRUE(list.is_array());
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0]["name"], path);
  EXPECT_EQ(list[0]["description"], "my lake");
  EXPECT_EQ(list[0]["states"], 16);
  EXPECT_EQ(list[0]["max_steps"], 500);
  EXPECT_TRUE(list[0]["tv_mean"].is_null());
  EXPECT_NEAR(list[0]["optimal_return"].get<double>(), 494.0, 1e-9);

  const CommandResult text = Envs({"--file", path});
  ASSERT_EQ(text.code, kExitOk) << text.err;
  EXPECT_THAT(text.out, HasSubstr(path));
  EXPECT_THAT(text.out, Not(HasSubstr("frozenlake/base")));
}

TEST(EnvsCommandTest, FileWithABaseMeasuresTheShift) {
  // 3 x 3 slippery lakes; the level makes the centre a hole. By hand (see shift_metrics_test):
  // the hole's 4 pairs change by 1, 12 neighbouring pairs by 1/3, over 32 pairs: mean 0.25.
  const std::string base = WriteTempFile("open.env", "family: frozenlake\nmap:\nSFF\nFFF\nFFG\n");
  const std::string level = WriteTempFile("hole.env", "family: frozenlake\nmap:\nSFF\nFHF\nFFG\n");
  const CommandResult run = Envs({"--file", level, "--base", base, "--output", "json"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  const nlohmann::json list = ParseJson(run.out);
  ASSERT_TRUE(list.is_array());
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0]["name"], base);
  EXPECT_TRUE(list[0]["tv_mean"].is_null());
  EXPECT_EQ(list[1]["name"], level);
  EXPECT_EQ(list[1]["base"], base);
  EXPECT_NEAR(list[1]["tv_mean"].get<double>(), 0.25, 1e-12);
  EXPECT_DOUBLE_EQ(list[1]["tv_max"].get<double>(), 1.0);
  EXPECT_FALSE(list[1]["optimal_return"].is_null());
}

TEST(EnvsCommandTest, FileNamingACatalogueBase) {
  // The level names a catalogue base in its spec: the base is summarised too.
  const std::string path = WriteTempFile(
      "taxi.env",
      "family: taxi\nbase: taxi/base\nmap:\n+---------+\n|R: | : :G|\n| : | : : |\n"
      "+-+ + + + +\n| : : : : |\n| | : | : |\n|Y| : |B: |\n+---------+\n");
  const CommandResult run = Envs({"--file", path, "--output", "json"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  const nlohmann::json list = ParseJson(run.out);
  ASSERT_TRUE(list.is_array());
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0]["name"], "taxi/base");
  EXPECT_EQ(list[1]["name"], path);
  EXPECT_GT(list[1]["tv_mean"].get<double>(), 0.0);
}

TEST(EnvsCommandTest, BadUserFilesExitOneWithTheLineAndColumn) {
  // Line 1 family, 2 comment, 3 map:, 4 "SFFF", 5 "FQFH": 'Q' at line 5, column 2.
  const std::string letter =
      WriteTempFile("letter.env", "family: frozenlake\n# mine\nmap:\nSFFF\nFQFH\nFFFH\nHFFG\n");
  const CommandResult bad_map = Envs({"--file", letter});
  EXPECT_EQ(bad_map.code, kExitFailure);
  EXPECT_THAT(bad_map.err, AllOf(HasSubstr(letter), HasSubstr("line 5, column 2"),
                                 HasSubstr("'Q'")));
  EXPECT_TRUE(bad_map.out.empty());

  const std::string key = WriteTempFile("key.env", "family: frozenlake\nlakes: 3\nmap:\nSG\n");
  const CommandResult bad_key = Envs({"--file", key});
  EXPECT_EQ(bad_key.code, kExitFailure);
  EXPECT_THAT(bad_key.err, AllOf(HasSubstr("line 2"), HasSubstr("unknown key 'lakes'")));

  const std::string ragged = WriteTempFile("ragged.env", "family: frozenlake\nmap:\nSFF\nFG\n");
  const CommandResult bad_rows = Envs({"--file", ragged, "--output", "json"});
  EXPECT_EQ(bad_rows.code, kExitFailure);
  EXPECT_THAT(bad_rows.err, AllOf(HasSubstr("line 4"), HasSubstr("ragged")));

  const CommandResult missing = Envs({"--file", WriteTempFile("x", "") + ".does-not-exist"});
  EXPECT_EQ(missing.code, kExitFailure);
  EXPECT_THAT(missing.err, AllOf(HasSubstr("neither a catalogue name"), HasSubstr("nor a readable file")));

  const std::string lake = WriteTempFile("lake2.env", kUserLake);
  const CommandResult bad_base = Envs({"--file", lake, "--base", "nowhere/base"});
  EXPECT_EQ(bad_base.code, kExitFailure);
  EXPECT_THAT(bad_base.err, HasSubstr("'nowhere/base'"));
}

TEST(EnvsCommandTest, OracleLimitSkipsTheOracle) {
  // Slippery: the optimum needs the induction, over the limit.
  std::string slippery = kUserLake;
  slippery.replace(slippery.find("slippery: false\n"), 16, "");
  const std::string path = WriteTempFile("limit.env", slippery);
  const CommandResult run = Envs({"--file", path, "--oracle-limit", "10", "--output", "json"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  const nlohmann::json list = ParseJson(run.out);
  ASSERT_TRUE(list.is_array());
  ASSERT_EQ(list.size(), 1u);
  EXPECT_TRUE(list[0]["optimal_return"].is_null());
  EXPECT_THAT(list[0].value("oracle_note", ""), HasSubstr("over the limit of 10"));
  // Deterministic: the optimum is a shortest-path solution with no limit; only the uniform
  // policy's return (stochastic) is skipped.
  const std::string deterministic = WriteTempFile("limit-det.env", kUserLake);
  const CommandResult det = Envs({"--file", deterministic, "--oracle-limit", "10", "--output", "json"});
  ASSERT_EQ(det.code, kExitOk) << det.err;
  const nlohmann::json det_list = ParseJson(det.out);
  EXPECT_NEAR(det_list[0]["optimal_return"].get<double>(), 494.0, 1e-9);
  EXPECT_TRUE(det_list[0]["uniform_policy_return"].is_null());
  EXPECT_THAT(det_list[0].value("oracle_note", ""), HasSubstr("uniform policy not evaluated"));
}

}  // namespace
}  // namespace erpo::client

namespace erpo::client {
namespace {

// --export writes a table that --file and --show read back with the same optimum.
TEST(EnvsCommandTest, ExportedTablesSummariseLikeTheLevel) {
  for (const char* format : {"npz", "gym-json"}) {
    SCOPED_TRACE(format);
    const std::string level = WriteTempFile(std::string("level3.") + format, "");
    const std::string base = WriteTempFile(std::string("base.") + format, "");
    ASSERT_EQ(Envs({"--show", "frozenlake/level3", "--export", format, "--out", level}).code, kExitOk);
    ASSERT_EQ(Envs({"--show", "frozenlake/base", "--export", format, "--out", base}).code, kExitOk);
    const CommandResult table = Envs({"--file", level, "--base", base, "--output", "json"});
    ASSERT_EQ(table.code, kExitOk) << table.err;
    const CommandResult catalogue = Envs({"--output", "json"});
    const nlohmann::json listed = ParseJson(catalogue.out);
    const nlohmann::json mine = ParseJson(table.out);
    ASSERT_EQ(mine.size(), 2u);
    EXPECT_EQ(mine[1]["family"], "table");
    for (const nlohmann::json& entry : listed) {
      if (entry["name"] != "frozenlake/level3") continue;
      for (const char* key : {"optimal_return", "base_policy_return", "tv_mean", "tv_max", "pairs_changed"}) {
        EXPECT_EQ(mine[1][key], entry[key]) << key;
      }
    }
    const CommandResult show = Envs({"--show", level});
    ASSERT_EQ(show.code, kExitOk) << show.err;
    EXPECT_THAT(show.out, HasSubstr("family: table"));
    EXPECT_THAT(show.out, HasSubstr("64 states, 4 actions"));
  }
  EXPECT_EQ(Envs({"--show", "frozenlake/level3", "--export", "csv", "--out", "x"}).code, kExitUsage);
  EXPECT_EQ(Envs({"--show", "frozenlake/level3", "--export", "npz"}).code, kExitUsage);
  EXPECT_EQ(Envs({"--export", "npz", "--out", "x"}).code, kExitUsage);
}

// A base: line that names no catalogue level is refused (it used to be ignored, and the level
// compared with itself).
TEST(EnvsCommandTest, FileWithAnUnknownBaseLineIsRefused) {
  const std::string path =
      WriteTempFile("typo.env", "family: frozenlake\nbase: frozenlake/bsae\nmap:\nSFF\nFHF\nFFG\n");
  const CommandResult run = Envs({"--file", path});
  EXPECT_EQ(run.code, kExitFailure);
  EXPECT_THAT(run.err, AllOf(HasSubstr("frozenlake/bsae"), HasSubstr("not a catalogue level"), HasSubstr("--base")));
}

}  // namespace
}  // namespace erpo::client
