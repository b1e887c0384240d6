#include "base/command_line.h"

#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::base {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

const std::vector<FlagSpec>& Flags() {
  static const auto* flags = new std::vector<FlagSpec>{
      {"output", "FORMAT", "output format"},
      {"verbose", "", "a switch"},
      {"tag", "T", "repeatable", true},
  };
  return *flags;
}

TEST(CommandLineTest, ValuesSwitchesAndPositionals) {
  auto line = CommandLine::Parse("x", {"a", "--output", "json", "--verbose", "b", "--tag=1",
                                       "--tag", "2"},
                                 Flags());
  ASSERT_TRUE(line.ok()) << line.status();
  EXPECT_EQ(line->Get("output"), "json");
  EXPECT_TRUE(line->Has("verbose"));
  EXPECT_EQ(line->Get("verbose"), "true");
  EXPECT_THAT(line->GetAll("tag"), ElementsAre("1", "2"));
  EXPECT_THAT(line->positional(), ElementsAre("a", "b"));
  EXPECT_FALSE(line->Has("missing"));
  EXPECT_EQ(line->Get("missing"), std::nullopt);
  EXPECT_TRUE(line->GetAll("missing").empty());
}

TEST(CommandLineTest, DoubleDashEndsTheFlags) {
  auto line = CommandLine::Parse("x", {"--verbose", "--", "--output", "-"}, Flags());
  ASSERT_TRUE(line.ok()) << line.status();
  EXPECT_FALSE(line->Has("output"));
  EXPECT_THAT(line->positional(), ElementsAre("--output", "-"));
}

TEST(CommandLineTest, Errors) {
  auto unknown = CommandLine::Parse("envs", {"--colour", "red"}, Flags());
  ASSERT_FALSE(unknown.ok());
  EXPECT_THAT(unknown.status().message(),
              ::testing::AllOf(HasSubstr("unknown flag --colour"), HasSubstr("'erpo envs'"),
                               HasSubstr("--output, --verbose, --tag")));
  auto missing = CommandLine::Parse("x", {"--output"}, Flags());
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.status().message(), HasSubstr("--output needs a value (FORMAT)"));
  auto switch_value = CommandLine::Parse("x", {"--verbose=yes"}, Flags());
  ASSERT_FALSE(switch_value.ok());
  EXPECT_THAT(switch_value.status().message(), HasSubstr("takes no value"));
  auto twice = CommandLine::Parse("x", {"--output", "a", "--output", "b"}, Flags());
  ASSERT_FALSE(twice.ok());
  EXPECT_THAT(twice.status().message(), HasSubstr("given twice"));
  // The same value twice is harmless.
  EXPECT_TRUE(CommandLine::Parse("x", {"--output", "a", "--output=a"}, Flags()).ok());
}

TEST(CommandLineTest, FormatHelpAlignsTheFlags) {
  const std::string help = FormatHelp("x [flags]", "Does x.", Flags());
  EXPECT_EQ(help,
            "Usage: x [flags]\n\nDoes x.\n\nFlags:\n"
            "  --output FORMAT   output format\n"
            "  --verbose         a switch\n"
            "  --tag T           repeatable\n");
}

}  // namespace
}  // namespace erpo::base
