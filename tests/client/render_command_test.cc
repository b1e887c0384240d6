#include "client/render_command.h"
#include "client/envs_command.h"
#include "client/exit_codes.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <variant>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/exit_codes.h"
#include "client/policy_files.h"
#include "client/render_map.h"
#include "client/render_svg.h"
#include "client/render_text.h"
#include "envs/environment.h"
#include "envs/environment_loader.h"
#include "envs/environment_spec.h"
#include "envs/policy_table.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace erpo::client {
namespace {

using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::StartsWith;

struct CommandResult {
  int code = -1;
  std::string out;
  std::string err;
  std::vector<std::string> lines;  // out split at '\n', without the empty tail
};

CommandResult Render(const std::vector<std::string>& args, bool terminal = false) {
  std::ostringstream out;
  std::ostringstream err;
  CommandResult run;
  run.code = RunRenderCommand(args, out, err, terminal);
  run.out = out.str();
  run.err = err.str();
  run.lines = absl::StrSplit(run.out, '\n', absl::SkipEmpty());
  return run;
}

std::string WriteTempFile(const std::string& name, const std::string& text) {
  // One directory a test: ctest runs the tests of this binary as parallel processes, and
  // two writing the same file raced (one read another's half-written policy).
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) /
      absl::StrCat("render_command_test_", getpid(), "_", ::testing::UnitTest::GetInstance()->current_test_info()->name());
  std::filesystem::create_directories(dir);
  const std::filesystem::path path = dir / name;
  std::ofstream(path, std::ios::binary) << text;
  return path.string();
}

envs::Environment Build(const std::string& spec_text) {
  auto spec = envs::ParseEnvironmentSpec(spec_text);
  EXPECT_TRUE(spec.ok()) << spec.status();
  auto env = envs::BuildEnvironment(*spec);
  EXPECT_TRUE(env.ok()) << env.status();
  return *std::move(env);
}

// A 3x3 deterministic lake: the way is right, down, right, down.
constexpr char kTinyLake[] = "family: frozenlake\nslippery: false\nmap:\nSFH\nFFF\nHFG\n";

// Hand-made, states row by row (row * 3 + col), actions 0 Left 1 Down 2 Right 3 Up. State 3 is
// stochastic (greedy: Up); rows of holes and the goal are ignored by the environment.
constexpr char kTinyLakePolicy[] = R"({"format": "erpo-policy-v1", "states": 9, "actions": 4,
  "probabilities": [
    [0, 0, 1, 0], [0, 1, 0, 0], [0.25, 0.25, 0.25, 0.25],
    [0.1, 0.2, 0.3, 0.4], [0, 0, 1, 0], [0, 1, 0, 0],
    [0.25, 0.25, 0.25, 0.25], [0, 0, 1, 0], [0.25, 0.25, 0.25, 0.25]]})";

TEST(RenderCommandTest, FrozenLakeArrowsFromAHandMadePolicyFile) {
  const std::string env = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile("tiny.json", kTinyLakePolicy);
  const CommandResult run = Render({"--env", env, "--policy", policy});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_TRUE(run.err.empty());
  EXPECT_THAT(run.lines, ElementsAre(env + ": greedy actions of " + policy, "→↓H", "↑→↓", "H→G",
                                     "return 496.00 of optimal 496.00, optimality 1.0000"));
}

TEST(RenderCommandTest, CsvPolicyGivesTheSameRows) {
  const std::string env = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile(
      "tiny.csv",
      "# "
      "hand-made\n0,0,1,0\n0,1,0,0\n1,0,0,0\n0.1,0.2,0.3,0.4\n0,0,1,0\n0,1,0,0\n1,0,0,0\n0,0,1,0\n"
      "1,0,0,0\n");
  const CommandResult run = Render({"--env", env, "--policy", policy});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  ASSERT_EQ(run.lines.size(), 5u);
  EXPECT_EQ(run.lines[1], "→↓H");
  EXPECT_EQ(run.lines[2], "↑→↓");
  EXPECT_EQ(run.lines[3], "H→G");
}

TEST(RenderCommandTest, BaseOnItsOwnLevelIsOptimal) {
  const CommandResult run = Render({"--env", "frozenlake/base", "--base", "frozenlake/base"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  ASSERT_EQ(run.lines.size(), 10u) << run.out;  // header, 8 rows, return
  EXPECT_EQ(run.lines[0], "frozenlake/base: greedy actions of optimum of frozenlake/base");
  for (int row = 1; row <= 8; ++row) {
    EXPECT_EQ(run.lines[static_cast<size_t>(row)].find_first_of("SF"), std::string::npos)
        << "every free cell shows an arrow: " << run.lines[static_cast<size_t>(row)];
  }
  EXPECT_THAT(run.lines[3], HasSubstr("H"));  // the hole at (3, 2)
  EXPECT_THAT(run.lines[8], testing::EndsWith("G"));
  EXPECT_THAT(run.lines[9],
              AllOf(StartsWith("return 435.05 of optimal 435.05"), HasSubstr("optimality 1.0000")));
}

TEST(RenderCommandTest, BaseOnAShiftedLevelShowsTheLostOptimality) {
  // docs/ENVIRONMENTS.md's table: the base optimum keeps 0.4755 of frozenlake/level1's optimum.
  const CommandResult run = Render({"--env", "frozenlake/level1", "--base", "frozenlake/base"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_THAT(run.out, HasSubstr("optimality 0.4755"));
}

TEST(RenderCommandTest, CliffWalkingUsesItsOwnActionOrder) {
  // CliffWalking's actions are 0 Up, 1 Right, 2 Down, 3 Left.
  const envs::Environment env = Build("family: cliffwalking\nmap:\n...\nSCG\n");
  const std::vector<int> actions = {1, 1, 2, 0, 0, 0};
  auto rows = RenderGreedyMap(env, actions);
  ASSERT_TRUE(rows.ok()) << rows.status();
  EXPECT_THAT(*rows, ElementsAre("→→↓", "↑CG"));
}

TEST(RenderCommandTest, ColorWrapsHolesAndGoalsOnlyWhenAsked) {
  const envs::Environment env = Build(kTinyLake);
  const std::vector<int> actions(9, 2);
  RenderOptions options;
  options.color = true;
  auto colored = RenderGreedyMap(env, actions, options);
  ASSERT_TRUE(colored.ok()) << colored.status();
  EXPECT_EQ((*colored)[0], "→→\x1b[31mH\x1b[0m");
  EXPECT_EQ((*colored)[2], "\x1b[31mH\x1b[0m→\x1b[32mG\x1b[0m");

  const std::string spec = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile("tiny.json", kTinyLakePolicy);
  EXPECT_THAT(Render({"--env", spec, "--policy", policy, "--color", "always"}).out,
              HasSubstr("\x1b[31m"));
  EXPECT_THAT(Render({"--env", spec, "--policy", policy, "--color", "auto"}, /*terminal=*/true).out,
              HasSubstr("\x1b["));
  EXPECT_THAT(Render({"--env", spec, "--policy", policy}).out, Not(HasSubstr("\x1b[")));
  EXPECT_THAT(Render({"--env", spec, "--policy", policy, "--color", "never"}, true).out,
              Not(HasSubstr("\x1b[")));
  EXPECT_THAT(
      Render({"--env", spec, "--policy", policy, "--color", "always", "--output", "json"}).out,
      Not(HasSubstr("\\u001b")));
}

// A 5 x 3 Minigrid corridor: (1, 1) and (2, 1) are free, the goal at (3, 1).
constexpr char kCorridor[] = "family: minigrid\nmap:\n#####\n#>.G#\n#####\n";
constexpr int kCorridorWidth = 5;

// Every state turns left, except the ones set.
std::vector<int> CorridorActions() {
  return std::vector<int>(static_cast<size_t>(kCorridorWidth * 3 * 4),
                          envs::minigrid_action::kTurnLeft);
}

int CorridorState(int x, int direction) {
  return envs::MinigridState(x, 1, direction, kCorridorWidth);
}

TEST(RenderCommandTest, MinigridFollowsTurnsUntilForward) {
  using namespace envs::minigrid_action;
  std::vector<int> actions = CorridorActions();
  // (1, 1): east turns right to south, south turns right to west, west goes forward.
  actions[static_cast<size_t>(CorridorState(1, 0))] = kTurnRight;
  actions[static_cast<size_t>(CorridorState(1, 1))] = kTurnRight;
  actions[static_cast<size_t>(CorridorState(1, 2))] = kForward;
  EXPECT_EQ(MinigridForwardHeading(actions, kCorridorWidth, 1, 1, 0), 2);
  EXPECT_EQ(MinigridForwardHeading(actions, kCorridorWidth, 1, 1, 3), 2);  // north: left to west
  // (2, 1) turns left for ever: after 3 turns it has faced every way without moving.
  EXPECT_EQ(MinigridForwardHeading(actions, kCorridorWidth, 2, 1, 0), std::nullopt);
  // Left, right, left, ...: never forward either.
  actions[static_cast<size_t>(CorridorState(2, 3))] = kTurnRight;
  EXPECT_EQ(MinigridForwardHeading(actions, kCorridorWidth, 2, 1, 0), std::nullopt);

  const envs::Environment env = Build(kCorridor);
  auto rows = RenderGreedyMap(env, actions);
  ASSERT_TRUE(rows.ok()) << rows.status();
  EXPECT_THAT(*rows, ElementsAre("#####", "#←·G#", "#####"));

  // South now goes forward (into the wall): east and south lead south, west and north lead
  // west. The tie goes to the lower direction id (south); --minigrid-facing picks one facing.
  actions[static_cast<size_t>(CorridorState(1, 1))] = kForward;
  EXPECT_EQ(MinigridCellHeading(actions, kCorridorWidth, 1, 1, std::nullopt), 1);
  EXPECT_EQ(MinigridCellHeading(actions, kCorridorWidth, 1, 1, 2), 2);

  const std::string spec = WriteTempFile("corridor.env", kCorridor);
  auto policy = envs::PolicyTable::Deterministic(3, actions);
  const std::string file = WriteTempFile("corridor.json", "");
  ASSERT_TRUE(WritePolicyFile(file, policy).ok());
  const CommandResult any = Render({"--env", spec, "--policy", file});
  ASSERT_EQ(any.code, kExitOk) << any.err;
  EXPECT_THAT(any.lines, testing::Contains("#↓·G#"));
  const CommandResult west = Render({"--env", spec, "--policy", file, "--minigrid-facing", "west"});
  ASSERT_EQ(west.code, kExitOk) << west.err;
  EXPECT_THAT(west.lines, testing::Contains("#←·G#"));
}

TEST(RenderCommandTest, MinigridOptimumHeadsForTheGoal) {
  const std::string spec = WriteTempFile("corridor.env", kCorridor);
  const CommandResult run = Render({"--env", spec, "--base", spec});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_THAT(run.lines, testing::Contains("#→→G#"));
  EXPECT_THAT(run.out, HasSubstr("optimality 1.0000"));
}

TEST(RenderCommandTest, TaxiShowsOnePassengerAndDestination) {
  // Default view: passenger waiting at R, destination G. At R the optimum picks up.
  const CommandResult waiting = Render({"--env", "taxi/base", "--base", "taxi/base"});
  ASSERT_EQ(waiting.code, kExitOk) << waiting.err;
  ASSERT_EQ(waiting.lines.size(), 10u) << waiting.out;  // header, view, 7 map lines, return
  EXPECT_THAT(waiting.lines[1],
              HasSubstr("passenger at R (row 0, col 0), destination G (row 0, col 4)"));
  EXPECT_EQ(waiting.lines[2], "+---------+");
  EXPECT_THAT(waiting.lines[3], StartsWith("|P:"));
  EXPECT_THAT(waiting.out, HasSubstr("optimality 1.0000"));

  // Passenger aboard, bound for G: drop off at G, which is the top-right cell.
  const CommandResult aboard = Render({"--env", "taxi/base", "--base", "taxi/base",
                                       "--taxi-passenger", "taxi", "--taxi-destination", "G"});
  ASSERT_EQ(aboard.code, kExitOk) << aboard.err;
  EXPECT_THAT(aboard.lines[3], testing::EndsWith(":D|"));
  EXPECT_THAT(aboard.lines[3], HasSubstr("|"));

  const CommandResult same = Render({"--env", "taxi/base", "--base", "taxi/base",
                                     "--taxi-passenger", "G", "--taxi-destination", "G"});
  EXPECT_EQ(same.code, kExitUsage);
  EXPECT_THAT(same.err, StartsWith("erpo render: "));
}

TEST(RenderCommandTest, WrongShapePolicyNamesTheExpectedShape) {
  const std::string env = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile("big.json", "");
  ASSERT_TRUE(WritePolicyFile(policy, envs::PolicyTable::Uniform(16, 4)).ok());
  const CommandResult run = Render({"--env", env, "--policy", policy});
  EXPECT_EQ(run.code, kExitFailure);
  EXPECT_TRUE(run.out.empty());
  EXPECT_THAT(run.err, AllOf(StartsWith("erpo render: "), HasSubstr("[16, 4]"),
                             HasSubstr("the environment needs [9, 4]")));
  EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
}

TEST(RenderCommandTest, PolicyAndBaseAreExclusiveAndOneIsRequired) {
  const std::string env = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile("tiny.json", kTinyLakePolicy);
  const CommandResult both = Render({"--env", env, "--policy", policy, "--base", env});
  EXPECT_EQ(both.code, kExitUsage);
  EXPECT_THAT(both.err, HasSubstr("exactly one of --policy FILE and --base"));
  const CommandResult neither = Render({"--env", env});
  EXPECT_EQ(neither.code, kExitUsage);
  EXPECT_THAT(neither.err, HasSubstr("exactly one of --policy FILE and --base"));
  EXPECT_EQ(Render({"--policy", policy}).code, kExitUsage);  // no --env
  EXPECT_EQ(Render({"--env", env, "--policy", policy, "--color", "red"}).code, kExitUsage);
  EXPECT_EQ(Render({"--env", env, "--policy", policy, "--taxi-passenger", "R"}).code, kExitUsage);
  EXPECT_EQ(Render({"--env", env, "--policy", policy, "--frobnicate"}).code, kExitUsage);
  EXPECT_EQ(Render({"--env", env + ".missing", "--policy", policy}).code, kExitFailure);
}

TEST(RenderCommandTest, JsonHasTheRowsAndTheOraclesNumbers) {
  const std::string env = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile("tiny.json", kTinyLakePolicy);
  const CommandResult run = Render({"--env", env, "--policy", policy, "--output", "json"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  const nlohmann::json j = nlohmann::json::parse(run.out, nullptr, /*allow_exceptions=*/false);
  ASSERT_FALSE(j.is_discarded()) << run.out;
  for (const char* key : {"env", "policy", "rows", "return", "optimal_return", "optimality"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["env"], env);
  EXPECT_EQ(j["rows"], nlohmann::json({"→↓H", "↑→↓", "H→G"}));
  EXPECT_DOUBLE_EQ(j["return"].get<double>(), 496.0);
  EXPECT_DOUBLE_EQ(j["optimal_return"].get<double>(), 496.0);
  EXPECT_DOUBLE_EQ(j["optimality"].get<double>(), 1.0);
  EXPECT_TRUE(j["oracle_note"].is_null());
}

TEST(RenderCommandTest, OracleLimitSkipsTheReturnWithANote) {
  const std::string env = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile("tiny.json", kTinyLakePolicy);
  const CommandResult text = Render({"--env", env, "--policy", policy, "--oracle-limit", "10"});
  ASSERT_EQ(text.code, kExitOk) << text.err;
  EXPECT_EQ(text.lines[1], "→↓H");
  EXPECT_THAT(text.lines.back(), AllOf(StartsWith("return -, optimality -: exact oracle skipped"),
                                       HasSubstr("--oracle-limit")));
  const CommandResult json =
      Render({"--env", env, "--policy", policy, "--oracle-limit", "10", "--output", "json"});
  const nlohmann::json j = nlohmann::json::parse(json.out);
  EXPECT_TRUE(j["return"].is_null());
  EXPECT_TRUE(j["optimality"].is_null());
  EXPECT_THAT(j["oracle_note"].get<std::string>(), HasSubstr("over the limit of 10"));
  // --base takes the base's optimum, which on this deterministic lake is a shortest-path
  // solution with no limit; its greedy policy's return needs none either.
  const CommandResult base = Render({"--env", env, "--base", env, "--oracle-limit", "10"});
  EXPECT_EQ(base.code, kExitOk) << base.err;
  EXPECT_THAT(base.lines.back(), HasSubstr("optimality 1.0000"));
  // On a slippery lake the base's optimum needs the induction: over the limit, refused.
  const std::string slippery = WriteTempFile("slippery.env", "family: frozenlake\nmap:\nSFH\nFFF\nHFG\n");
  const CommandResult slip = Render({"--env", slippery, "--base", slippery, "--oracle-limit", "10"});
  EXPECT_EQ(slip.code, kExitFailure);
  EXPECT_THAT(slip.err, AllOf(StartsWith("erpo render: "), HasSubstr("exact oracle skipped")));
}

// ---- --format svg ----

// Whether `svg` is well-formed as far as tags go: every start tag is closed in order, nothing
// is left open, and attribute values are quoted. Enough for SVG written without CDATA or
// comments; on failure `why` says where.
bool TagsBalance(const std::string& svg, std::string* why) {
  std::vector<std::string> open;
  for (size_t i = svg.find('<'); i != std::string::npos; i = svg.find('<', i + 1)) {
    const size_t end = svg.find('>', i);
    if (end == std::string::npos) {
      *why = "unterminated tag at " + std::to_string(i);
      return false;
    }
    const std::string tag = svg.substr(i + 1, end - i - 1);
    if (std::count(tag.begin(), tag.end(), '"') % 2 != 0) {
      *why = "odd quotes in <" + tag + ">";
      return false;
    }
    if (tag.empty() || tag.back() == '/') continue;
    const std::string name = tag.substr(0, tag.find_first_of(" \n"));
    if (name[0] == '/') {
      if (open.empty() || open.back() != name.substr(1)) {
        *why = "</" + name.substr(1) + "> closes " + (open.empty() ? "nothing" : open.back());
        return false;
      }
      open.pop_back();
    } else {
      open.push_back(name);
    }
  }
  if (!open.empty()) *why = "unclosed <" + open.back() + ">";
  return open.empty();
}

// The elements `<NAME class="CLASS" ...>` of `svg`, each as its attribute text.
std::vector<std::string> Elements(const std::string& svg, const std::string& name,
                                  const std::string& css_class) {
  std::vector<std::string> found;
  const std::string head = "<" + name + " class=\"" + css_class + "\"";
  for (size_t i = svg.find(head); i != std::string::npos; i = svg.find(head, i + 1)) {
    found.push_back(svg.substr(i, svg.find('>', i) - i + 1));
  }
  return found;
}

std::string Attribute(const std::string& element, const std::string& name) {
  const std::string head = " " + name + "=\"";
  const size_t at = element.find(head);
  if (at == std::string::npos) return "";
  const size_t begin = at + head.size();
  return element.substr(begin, element.find('"', begin) - begin);
}

TEST(RenderSvgTest, TinyLakeIsOneBalancedDocumentWithAnArrowPerFreeCell) {
  const envs::Environment env = Build(kTinyLake);
  const std::vector<int> actions = {2, 1, 0, 3, 2, 1, 0, 2, 0};  // the text test's policy
  auto svg = RenderGreedyMapSvg(env, actions, {}, "tiny: greedy actions of hand-made\nreturn 1");
  ASSERT_TRUE(svg.ok()) << svg.status();
  EXPECT_THAT(*svg, StartsWith("<svg xmlns=\"http://www.w3.org/2000/svg\""));
  EXPECT_THAT(*svg, testing::EndsWith("</svg>\n"));
  EXPECT_TRUE(std::regex_search(*svg, std::regex(R"(viewBox="0 0 [0-9.]+ [0-9.]+")")));
  std::string why;
  EXPECT_TRUE(TagsBalance(*svg, &why)) << why;
  // S and the five F cells; holes and the goal have none.
  const std::vector<std::string> arrows = Elements(*svg, "use", "arrow");
  EXPECT_EQ(arrows.size(), 6u);
  // The first row's arrows: right at (0, 0), down at (1, 0); 3x3 cells are 48 px.
  EXPECT_THAT(arrows, testing::Contains(AllOf(HasSubstr("#arrow-e"), HasSubstr("x=\"24\""),
                                              HasSubstr("y=\"24\""))));
  EXPECT_THAT(arrows, testing::Contains(AllOf(HasSubstr("#arrow-s"), HasSubstr("x=\"72\""),
                                              HasSubstr("y=\"24\""))));
  EXPECT_THAT(*svg, AllOf(HasSubstr("id=\"arrow-e\""), HasSubstr("id=\"arrow-n\"")));
  EXPECT_THAT(*svg, HasSubstr(">tiny: greedy actions of hand-made</text>"));
  EXPECT_THAT(*svg, HasSubstr(">return 1</text>"));
  EXPECT_EQ(Elements(*svg, "rect", "start").size(), 1u);
  EXPECT_EQ(Elements(*svg, "rect", "goal").size(), 1u);
}

TEST(RenderSvgTest, HolesShareTheHoleColourOfTheLegend) {
  const envs::Environment env = Build(kTinyLake);
  auto svg = RenderGreedyMapSvg(env, std::vector<int>(9, 1), {}, "tiny");
  ASSERT_TRUE(svg.ok()) << svg.status();
  const std::vector<std::string> holes = Elements(*svg, "rect", "hole");
  ASSERT_EQ(holes.size(), 2u);
  const std::string hole_fill = Attribute(holes[0], "fill");
  EXPECT_EQ(Attribute(holes[1], "fill"), hole_fill);
  const std::vector<std::string> floors = Elements(*svg, "rect", "floor");
  ASSERT_EQ(floors.size(), 1u);
  EXPECT_NE(Attribute(floors[0], "fill"), hole_fill);
  EXPECT_NE(Attribute(Elements(*svg, "rect", "goal")[0], "fill"), hole_fill);
  // The legend's hole swatch is drawn just before its label.
  const size_t label = svg->find(">hole</text>");
  ASSERT_NE(label, std::string::npos);
  const size_t swatch = svg->rfind("<rect", label);
  EXPECT_EQ(Attribute(svg->substr(swatch, svg->find('>', swatch) - swatch), "fill"), hole_fill);
}

TEST(RenderSvgTest, TitleTextIsEscaped) {
  const envs::Environment env = Build(kTinyLake);
  auto svg = RenderGreedyMapSvg(env, std::vector<int>(9, 1), {}, "a<b & \"c\"");
  ASSERT_TRUE(svg.ok()) << svg.status();
  EXPECT_THAT(*svg, HasSubstr(">a&lt;b &amp; &quot;c&quot;</text>"));
  std::string why;
  EXPECT_TRUE(TagsBalance(*svg, &why)) << why;
}

TEST(RenderSvgTest, MinigridDrawsADotWhereThePolicyNeverMovesForward) {
  std::vector<int> actions = CorridorActions();  // (2, 1) turns for ever
  actions[static_cast<size_t>(CorridorState(1, 0))] = envs::minigrid_action::kForward;
  const envs::Environment env = Build(kCorridor);
  auto svg = RenderGreedyMapSvg(env, actions, {}, "corridor");
  ASSERT_TRUE(svg.ok()) << svg.status();
  EXPECT_EQ(Elements(*svg, "use", "arrow").size(), 1u);
  EXPECT_EQ(Elements(*svg, "circle", "stay").size(), 1u);
  EXPECT_EQ(Elements(*svg, "rect", "wall").size(), 12u);  // the border of a 5 x 3 grid
  EXPECT_THAT(*svg, AllOf(HasSubstr(">never moves forward</text>"), HasSubstr(">wall</text>")));
}

TEST(RenderSvgTest, TaxiLabelsItsDepotsAndDrawsItsDividers) {
  const CommandResult run =
      Render({"--env", "taxi/base", "--base", "taxi/base", "--format", "svg"});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  std::string why;
  EXPECT_TRUE(TagsBalance(run.out, &why)) << why;
  std::set<std::string> labels;
  for (const std::string& text : Elements(run.out, "text", "depot-label")) {
    const size_t end = run.out.find("</text>", run.out.find(text));
    labels.insert(
        run.out.substr(run.out.find(text) + text.size(), end - run.out.find(text) - text.size()));
  }
  EXPECT_EQ(labels, (std::set<std::string>{"R", "G", "Y", "B"}));
  EXPECT_EQ(Elements(run.out, "rect", "depot").size(), 4u);
  EXPECT_EQ(Elements(run.out, "path", "divider").size(), 1u);
  // Gymnasium's map has 6 wall segments between cells, each one "M x y v|h len" move.
  const std::string dividers = Attribute(Elements(run.out, "path", "divider")[0], "d");
  EXPECT_EQ(std::count(dividers.begin(), dividers.end(), 'M'), 6);
  // Default view: passenger at R, bound for G; the optimum picks up at R (the top-left cell).
  EXPECT_EQ(Elements(run.out, "circle", "passenger").size(), 1u);
  EXPECT_EQ(Elements(run.out, "rect", "destination").size(), 1u);
  EXPECT_THAT(run.out, HasSubstr("class=\"action\""));
  EXPECT_THAT(run.out, HasSubstr(">P</text>"));
  EXPECT_EQ(Elements(run.out, "use", "arrow").size() + Elements(run.out, "text", "action").size(),
            25u);
  EXPECT_THAT(run.out, HasSubstr("passenger at R (row 0, col 0), destination G (row 0, col 4)"));
  EXPECT_THAT(run.out, HasSubstr("optimality 1.0000</text>"));
}

TEST(RenderSvgTest, HundredByHundredGridWorldStaysSmallWithArrows) {
  auto env = envs::LoadEnvironment("gridworld/100x100");
  ASSERT_TRUE(env.ok()) << env.status();
  const auto& map = std::get<envs::GridMap>((*env)->layout);
  const std::vector<int> actions(static_cast<size_t>((*env)->mdp.num_states()), 2);
  auto svg = RenderGreedyMapSvg(**env, actions, {}, "gridworld/100x100");
  ASSERT_TRUE(svg.ok()) << svg.status();
  EXPECT_LT(svg->size(), 2u << 20);
  EXPECT_EQ(static_cast<int>(Elements(*svg, "use", "arrow").size()),
            map.CountCells(envs::Cell::kFloor));
  EXPECT_EQ(Attribute(Elements(*svg, "rect", "wall")[0], "width"), "8");  // 800 px / 100 cells
  std::string why;
  EXPECT_TRUE(TagsBalance(*svg, &why)) << why;
}

TEST(RenderSvgTest, OutFileIsWrittenWholeAndStdoutStaysEmpty) {
  const std::string env = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile("tiny.json", kTinyLakePolicy);
  const std::filesystem::path dir = std::filesystem::path(env).parent_path() / "svg_out";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string file = (dir / "tiny.svg").string();
  const CommandResult run =
      Render({"--env", env, "--policy", policy, "--format", "svg", "-o", file});
  ASSERT_EQ(run.code, kExitOk) << run.err;
  EXPECT_TRUE(run.out.empty());
  std::ifstream in(file);
  const std::string written((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_THAT(written, StartsWith("<svg"));
  EXPECT_THAT(written, HasSubstr("return 496.00 of optimal 496.00, optimality 1.0000"));
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir),
                          std::filesystem::directory_iterator()),
            1)
      << "no temporary file left behind";

  // --out works for the text too, and the long spelling is accepted.
  const std::string text_file = (dir / "tiny.txt").string();
  ASSERT_EQ(Render({"--env", env, "--policy", policy, "--out", text_file}).code, kExitOk);
  std::ifstream text_in(text_file);
  std::string first;
  std::getline(text_in, first);
  EXPECT_EQ(first, env + ": greedy actions of " + policy);

  const std::string missing = (dir / "no-such-dir" / "tiny.svg").string();
  const CommandResult bad =
      Render({"--env", env, "--policy", policy, "--format", "svg", "-o", missing});
  EXPECT_EQ(bad.code, kExitFailure);
  EXPECT_THAT(bad.err, AllOf(StartsWith("erpo render: cannot write "), HasSubstr(missing)));
  EXPECT_FALSE(std::filesystem::exists(missing));
}

TEST(RenderSvgTest, BadFormatIsAUsageError) {
  const std::string env = WriteTempFile("tiny.env", kTinyLake);
  const std::string policy = WriteTempFile("tiny.json", kTinyLakePolicy);
  const CommandResult png = Render({"--env", env, "--policy", policy, "--format", "png"});
  EXPECT_EQ(png.code, kExitUsage);
  EXPECT_TRUE(png.out.empty());
  EXPECT_THAT(png.err, AllOf(StartsWith("erpo render: "),
                             HasSubstr("--format must be text, json or svg; got 'png'"),
                             HasSubstr("erpo render --help")));
  const CommandResult clash =
      Render({"--env", env, "--policy", policy, "--format", "svg", "--output", "json"});
  EXPECT_EQ(clash.code, kExitUsage);
  EXPECT_THAT(clash.err, HasSubstr("disagree"));
  // --output is the other commands' spelling of the same flag.
  const CommandResult svg = Render({"--env", env, "--policy", policy, "--output", "svg"});
  ASSERT_EQ(svg.code, kExitOk) << svg.err;
  EXPECT_THAT(svg.out, StartsWith("<svg"));
  EXPECT_EQ(Render({"--env", env, "--policy", policy, "-o"}).code, kExitUsage);  // no FILE
}

TEST(RenderCommandTest, HelpListsEveryFlag) {
  const CommandResult run = Render({"--help"});
  EXPECT_EQ(run.code, kExitOk);
  EXPECT_THAT(run.out, HasSubstr("Usage: erpo render"));
  for (const char* flag : {"--env", "--policy", "--base", "--color", "--format", "--output",
                           "--out", "-o FILE", "--oracle-limit", "--taxi-passenger",
                           "--taxi-destination", "--minigrid-facing", "--help"}) {
    EXPECT_THAT(run.out, HasSubstr(flag));
  }
  EXPECT_TRUE(run.err.empty());
}

// render_map.h: what the text and the SVG renderer both draw in a cell.
TEST(RenderMapTest, GridCellHeadingIsTheCompassDirectionOfEachFamilysMoves) {
  using Family = envs::Family;
  const envs::Environment lake = Build(kTinyLake);
  const auto& lake_map = std::get<envs::GridMap>(lake.layout);
  // FrozenLake (and GridWorld) 0 Left, 1 Down, 2 Right, 3 Up; (1, 1) is state 4.
  // CliffWalking 0 Up, 1 Right, 2 Down, 3 Left.
  constexpr std::array<int, 4> kLakeHeadings = {2, 1, 0, 3};
  constexpr std::array<int, 4> kCliffHeadings = {3, 0, 1, 2};
  std::vector<int> actions(9, 0);
  for (size_t action = 0; action < 4; ++action) {
    actions[4] = static_cast<int>(action);
    EXPECT_EQ(GridCellHeading(Family::kFrozenLake, lake_map, actions, 1, 1, {}),
              kLakeHeadings[action]);
    EXPECT_EQ(GridCellHeading(Family::kCliffWalking, lake_map, actions, 1, 1, {}),
              kCliffHeadings[action]);
  }
  // Minigrid: MinigridCellHeading, unset where the policy only turns.
  const envs::Environment corridor = Build(kCorridor);
  const auto& corridor_map = std::get<envs::GridMap>(corridor.layout);
  std::vector<int> turns = CorridorActions();
  turns[static_cast<size_t>(CorridorState(1, 0))] = envs::minigrid_action::kForward;
  RenderOptions facing_east;
  facing_east.minigrid_facing = 0;
  EXPECT_EQ(GridCellHeading(Family::kMinigrid, corridor_map, turns, 1, 1, facing_east), 0);
  EXPECT_EQ(GridCellHeading(Family::kMinigrid, corridor_map, turns, 2, 1, facing_east),
            std::nullopt);
}

TEST(RenderMapTest, TaxiCellActionReadsTheViewsStateAndTaxiMoveHeadingItsDirection) {
  auto env = envs::LoadEnvironment("taxi/base");
  ASSERT_TRUE(env.ok()) << env.status();
  const auto& map = std::get<envs::TaxiMap>((*env)->layout);
  std::vector<int> actions(static_cast<size_t>((*env)->mdp.num_states()));
  for (size_t s = 0; s < actions.size(); ++s) actions[s] = static_cast<int>(s % 6);
  RenderOptions view;
  view.taxi_passenger = kPassengerInTaxi;
  view.taxi_destination = 2;
  for (int row = 0; row < map.rows; ++row) {
    for (int col = 0; col < map.cols; ++col) {
      EXPECT_EQ(TaxiCellAction(map, actions, row, col, view),
                envs::TaxiState(row, col, kPassengerInTaxi, 2, map.cols) % 6);
    }
  }
  using namespace envs::taxi_action;
  EXPECT_EQ(TaxiMoveHeading(kSouth), 1);
  EXPECT_EQ(TaxiMoveHeading(kNorth), 3);
  EXPECT_EQ(TaxiMoveHeading(kEast), 0);
  EXPECT_EQ(TaxiMoveHeading(kWest), 2);
}

}  // namespace
}  // namespace erpo::client

namespace erpo::client {
namespace {

TEST(RenderCommandTest, TableEnvironmentsHaveNoMapToDraw) {
  const std::string path = ::testing::TempDir() + "/render_table.npz";
  std::ostringstream sink;
  ASSERT_EQ(RunEnvsCommand({"--show", "frozenlake/base", "--export", "npz", "--out", path}, sink, sink), 0);
  std::ostringstream out, err;
  EXPECT_EQ(RunRenderCommand({"--env", path, "--base", path}, out, err), kExitFailure);
  EXPECT_THAT(err.str(), ::testing::HasSubstr("no map to draw"));
}

}  // namespace
}  // namespace erpo::client
