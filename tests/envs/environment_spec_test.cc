#include "envs/environment_spec.h"

#include <string>

#include "absl/strings/str_cat.h"
#include "envs/catalogue.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::envs {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Optional;

std::string ErrorOf(absl::string_view text) {
  auto spec = ParseEnvironmentSpec(text);
  EXPECT_FALSE(spec.ok()) << "parsed:\n" << text;
  return spec.ok() ? std::string() : std::string(spec.status().message());
}

// Every field that ParseEnvironmentSpec reads (map_first_line is where the map sits in its
// file, which formatting may move, so it is compared separately where it matters).
void ExpectSameSpec(const EnvironmentSpec& a, const EnvironmentSpec& b) {
  EXPECT_EQ(a.family, b.family);
  EXPECT_EQ(a.description, b.description);
  EXPECT_EQ(a.base, b.base);
  EXPECT_EQ(a.reward, b.reward);
  EXPECT_EQ(a.max_steps, b.max_steps);
  EXPECT_EQ(a.slippery, b.slippery);
  EXPECT_EQ(a.success_rate, b.success_rate);
  EXPECT_EQ(a.cliff_penalty, b.cliff_penalty);
  EXPECT_EQ(a.map_text, b.map_text);
  ASSERT_EQ(a.generator.has_value(), b.generator.has_value());
  if (a.generator) {
    EXPECT_EQ(a.generator->width, b.generator->width);
    EXPECT_EQ(a.generator->height, b.generator->height);
    EXPECT_EQ(a.generator->obstacle_density, b.generator->obstacle_density);
    EXPECT_EQ(a.generator->shift_density, b.generator->shift_density);
    EXPECT_EQ(a.generator->num_starts, b.generator->num_starts);
    EXPECT_EQ(a.generator->num_goals, b.generator->num_goals);
    EXPECT_EQ(a.generator->seed, b.generator->seed);
    EXPECT_EQ(a.generator->shifted, b.generator->shifted);
  }
}

TEST(EnvironmentSpecTest, FamilyNames) {
  for (const Family f : {Family::kFrozenLake, Family::kCliffWalking, Family::kTaxi,
                         Family::kMinigrid, Family::kGridWorld}) {
    auto parsed = ParseFamily(FamilyName(f));
    ASSERT_TRUE(parsed.ok()) << parsed.status();
    EXPECT_EQ(*parsed, f);
  }
  EXPECT_EQ(FamilyName(Family::kFrozenLake), "frozenlake");
  EXPECT_EQ(FamilyName(Family::kMinigrid), "minigrid");
  auto bad = ParseFamily("FrozenLake");
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), AllOf(HasSubstr("'FrozenLake'"), HasSubstr("frozenlake")));
}

TEST(EnvironmentSpecTest, ParsesEveryKey) {
  // Line 9 is "map:", so the map's first row is line 10.
  auto spec = ParseEnvironmentSpec(
      "# a user's level\n"
      "family: frozenlake   # trailing comment\n"
      "description:  two holes  \n"
      "base: frozenlake/base\n"
      "reward: gymnasium\n"
      "max_steps: 77\n"
      "slippery: true\n"
      "success_rate: 0.5\n"
      "map:\n"
      "SFH\n"
      "FFG\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->family, Family::kFrozenLake);
  EXPECT_EQ(spec->description, "two holes");
  EXPECT_EQ(spec->base, "frozenlake/base");
  EXPECT_EQ(spec->reward, RewardScheme::kGymnasium);
  EXPECT_THAT(spec->max_steps, Optional(77));
  EXPECT_THAT(spec->slippery, Optional(true));
  EXPECT_EQ(spec->success_rate, 0.5);
  EXPECT_FALSE(spec->cliff_penalty.has_value());
  EXPECT_EQ(spec->map_first_line, 10);
  EXPECT_EQ(spec->map_text, "SFH\nFFG\n");
  EXPECT_FALSE(spec->generator.has_value());
}

TEST(EnvironmentSpecTest, Defaults) {
  auto spec = ParseEnvironmentSpec("family: cliffwalking\nmap:\nS.G\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->reward, RewardScheme::kPaper);
  EXPECT_FALSE(spec->max_steps.has_value());
  EXPECT_FALSE(spec->slippery.has_value());
  EXPECT_EQ(spec->success_rate, 1.0 / 3.0);
  EXPECT_TRUE(spec->base.empty());
  EXPECT_EQ(spec->map_first_line, 3);
}

TEST(EnvironmentSpecTest, MapLinesAreNotCommentStripped) {
  // '#' is a wall in the grid dialect: after "map:" nothing is a comment.
  auto spec = ParseEnvironmentSpec("family: minigrid\nmap:\n#####\n#>.G#\n#####\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->map_text, "#####\n#>.G#\n#####\n");
}

TEST(EnvironmentSpecTest, ParsesTheGenerator) {
  auto spec = ParseEnvironmentSpec(
      "family: gridworld\nwidth: 30\nheight: 20\nobstacle_density: 0.25\nshift_density: 0.5\n"
      "starts: 7\ngoals: 2\nseed: 18446744073709551615\nvariant: base\n");
  ASSERT_TRUE(spec.ok()) << spec.status();
  ASSERT_TRUE(spec->generator.has_value());
  EXPECT_EQ(spec->generator->width, 30);
  EXPECT_EQ(spec->generator->height, 20);
  EXPECT_EQ(spec->generator->obstacle_density, 0.25);
  EXPECT_EQ(spec->generator->shift_density, 0.5);
  EXPECT_EQ(spec->generator->num_starts, 7);
  EXPECT_EQ(spec->generator->num_goals, 2);
  EXPECT_EQ(spec->generator->seed, 18446744073709551615ULL);
  EXPECT_FALSE(spec->generator->shifted);
  EXPECT_TRUE(spec->map_text.empty());
}

TEST(EnvironmentSpecTest, UnknownKeyNamesTheLine) {
  EXPECT_THAT(ErrorOf("family: frozenlake\n\ncolour: blue\nmap:\nSG\n"),
              AllOf(HasSubstr("line 3"), HasSubstr("unknown key 'colour'"),
                    HasSubstr("keys: family")));
  EXPECT_THAT(ErrorOf("family: frozenlake\njust words\nmap:\nSG\n"),
              AllOf(HasSubstr("line 2"), HasSubstr("expected 'key: value'")));
}

TEST(EnvironmentSpecTest, BadValuesNameTheLineAndTheRange) {
  EXPECT_THAT(ErrorOf("family: frozenlake\nmax_steps: ten\nmap:\nSG\n"),
              AllOf(HasSubstr("line 2"), HasSubstr("max_steps"), HasSubstr("'ten'")));
  EXPECT_THAT(ErrorOf("family: frozenlake\nmax_steps: 0\nmap:\nSG\n"),
              AllOf(HasSubstr("line 2"), HasSubstr("[1, 1000000]")));
  EXPECT_THAT(ErrorOf("family: frozenlake\nmax_steps: 1000001\nmap:\nSG\n"), HasSubstr("line 2"));
  EXPECT_THAT(ErrorOf("family: frozenlake\n\nsuccess_rate: 1.5\nmap:\nSG\n"),
              AllOf(HasSubstr("line 3"), HasSubstr("success_rate"), HasSubstr("(0, 1]")));
  EXPECT_THAT(ErrorOf("family: frozenlake\nsuccess_rate: 0\nmap:\nSG\n"), HasSubstr("line 2"));
  EXPECT_THAT(ErrorOf("family: frozenlake\nsuccess_rate: nan\nmap:\nSG\n"), HasSubstr("line 2"));
  EXPECT_THAT(ErrorOf("family: frozenlake\nslippery: yes\nmap:\nSG\n"),
              AllOf(HasSubstr("line 2"), HasSubstr("true or false")));
  EXPECT_THAT(ErrorOf("family: cliffwalking\ncliff_penalty: 5\nmap:\nSG\n"),
              AllOf(HasSubstr("line 2"), HasSubstr("cliff_penalty")));
  EXPECT_THAT(ErrorOf("family: frozenlake\nreward: money\nmap:\nSG\n"),
              AllOf(HasSubstr("line 2"), HasSubstr("paper or gymnasium")));
  EXPECT_THAT(ErrorOf("family: lake\nmap:\nSG\n"),
              AllOf(HasSubstr("line 1"), HasSubstr("unknown family 'lake'")));
  EXPECT_THAT(ErrorOf("family: gridworld\nwidth: 1\n"), AllOf(HasSubstr("line 2"), HasSubstr("width")));
  EXPECT_THAT(ErrorOf("family: gridworld\nwidth: 5000\n"), HasSubstr("line 2"));
  EXPECT_THAT(ErrorOf("family: gridworld\n\nobstacle_density: 0.95\n"),
              AllOf(HasSubstr("line 3"), HasSubstr("[0, 0.9]")));
  EXPECT_THAT(ErrorOf("family: gridworld\nseed: -1\n"), AllOf(HasSubstr("line 2"), HasSubstr("seed")));
  EXPECT_THAT(ErrorOf("family: gridworld\nstarts: 0\n"), HasSubstr("line 2"));
  EXPECT_THAT(ErrorOf("family: gridworld\nvariant: middle\n"),
              AllOf(HasSubstr("line 2"), HasSubstr("base or shifted")));
}

TEST(EnvironmentSpecTest, StructuralErrors) {
  EXPECT_THAT(ErrorOf("map:\nSG\n"), HasSubstr("no 'family:' line"));
  EXPECT_THAT(ErrorOf(""), HasSubstr("no 'family:' line"));
  EXPECT_THAT(ErrorOf("family: frozenlake\n"), HasSubstr("'map:'"));
  EXPECT_THAT(ErrorOf("family: gridworld\n"), HasSubstr("generator keys"));
  EXPECT_THAT(ErrorOf("family: gridworld\nwidth: 10\nmap:\nSG\n"), HasSubstr("not both"));
  EXPECT_THAT(ErrorOf("family: taxi\nseed: 3\nmap:\nx\n"), HasSubstr("GridWorld generator keys"));
  EXPECT_THAT(ErrorOf("family: frozenlake\ncliff_penalty: -3\nmap:\nSG\n"),
              HasSubstr("cliffwalking family only"));
  EXPECT_THAT(ErrorOf("family: minigrid\nslippery: true\nmap:\nSG\n"),
              HasSubstr("slippery applies to"));
}

TEST(EnvironmentSpecTest, FormatRoundTripsAHandWrittenSpec) {
  EnvironmentSpec spec;
  spec.family = Family::kCliffWalking;
  spec.description = "a wide cliff";
  spec.base = "cliffwalking/base";
  spec.reward = RewardScheme::kGymnasium;
  spec.max_steps = 321;
  spec.slippery = false;
  spec.success_rate = 0.1 + 0.2;  // not exactly 0.3: needs all 17 digits
  spec.cliff_penalty = -12.5;
  spec.map_text = "....\nSCCG\n";
  const std::string text = FormatEnvironmentSpec(spec);
  auto parsed = ParseEnvironmentSpec(text);
  ASSERT_TRUE(parsed.ok()) << parsed.status() << "\n" << text;
  ExpectSameSpec(*parsed, spec);
  EXPECT_EQ(FormatEnvironmentSpec(*parsed), text);
}

TEST(EnvironmentSpecTest, FormatRoundTripsAGenerator) {
  EnvironmentSpec spec;
  spec.family = Family::kGridWorld;
  spec.generator.emplace();
  spec.generator->width = 17;
  spec.generator->height = 33;
  spec.generator->obstacle_density = 0.15;
  spec.generator->shift_density = 0.05;
  spec.generator->num_starts = 4;
  spec.generator->num_goals = 2;
  spec.generator->seed = 99;
  spec.generator->shifted = false;
  const std::string text = FormatEnvironmentSpec(spec);
  auto parsed = ParseEnvironmentSpec(text);
  ASSERT_TRUE(parsed.ok()) << parsed.status() << "\n" << text;
  ExpectSameSpec(*parsed, spec);
}

TEST(EnvironmentSpecTest, FormatRoundTripsEveryCatalogueSpec) {
  for (const CatalogueEntry& entry : BuiltinCatalogue()) {
    SCOPED_TRACE(entry.name);
    const std::string text = FormatEnvironmentSpec(entry.spec);
    auto parsed = ParseEnvironmentSpec(text);
    ASSERT_TRUE(parsed.ok()) << parsed.status() << "\n" << text;
    ExpectSameSpec(*parsed, entry.spec);
    // Formatting again changes nothing: the text form is a fixed point.
    EXPECT_EQ(FormatEnvironmentSpec(*parsed), text);
  }
}

TEST(EnvironmentSpecTest, MapTextWithoutFinalNewlineGetsOne) {
  auto spec = ParseEnvironmentSpec("family: frozenlake\nmap:\nSF\nFG");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->map_text, "SF\nFG\n");
  EXPECT_EQ(FormatEnvironmentSpec(*spec), "family: frozenlake\nmap:\nSF\nFG\n");
}

}  // namespace
}  // namespace erpo::envs
