#include "base/command_line.h"

#include <string>
#include <vector>

#include "absl/status/statusor.h"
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

TEST(CommandLineTest, FormatHelpIndentsFurtherLinesOfAFlagsHelp) {
  const std::string help =
      FormatHelp("x", "Does x.",
                 {{"listen", "HOST:PORT", "where to listen;\nport 0 picks one"},
                  {"help", "", "show this help"}});
  EXPECT_EQ(help,
            "Usage: x\n\nDoes x.\n\nFlags:\n"
            "  --listen HOST:PORT   where to listen;\n"
            "                       port 0 picks one\n"
            "  --help               show this help\n");
}

// Flags of a standalone program in the tests of ParseProgram.
const std::vector<FlagSpec>& ProgramFlags() {
  static const auto* flags = new std::vector<FlagSpec>{
      {"threads", "N", "threads"},
      {"name", "NAME", "a name"},
      {"help", "", "show this help"},
  };
  return *flags;
}

absl::StatusOr<CommandLine> ParseArgv(std::vector<const char*> argv) {
  return CommandLine::ParseProgram("erpo-worker", static_cast<int>(argv.size()), argv.data(),
                                   ProgramFlags());
}

TEST(CommandLineTest, ParseProgramSkipsArgvZero) {
  auto line = ParseArgv({"/usr/bin/erpo-worker", "--threads", "4", "--name=w"});
  ASSERT_TRUE(line.ok()) << line.status();
  EXPECT_EQ(line->Get("threads"), "4");
  EXPECT_EQ(line->Get("name"), "w");
  EXPECT_FALSE(line->Has("help"));
  EXPECT_TRUE(line->positional().empty());
  auto bare = ParseArgv({"erpo-worker"});
  ASSERT_TRUE(bare.ok()) << bare.status();
  EXPECT_FALSE(bare->Has("threads"));
}

TEST(CommandLineTest, ParseProgramTakesDashHForHelpWhereAFlagStands) {
  auto help = ParseArgv({"erpo-worker", "--threads", "2", "-h"});
  ASSERT_TRUE(help.ok()) << help.status();
  EXPECT_TRUE(help->Has("help"));
  // As a flag's value "-h" is the value.
  auto value = ParseArgv({"erpo-worker", "--name", "-h"});
  ASSERT_TRUE(value.ok()) << value.status();
  EXPECT_EQ(value->Get("name"), "-h");
  EXPECT_FALSE(value->Has("help"));
  // Parse, for the erpo CLI's commands, keeps "-h" a positional argument.
  auto cli = CommandLine::Parse("x", {"-h"}, ProgramFlags());
  ASSERT_TRUE(cli.ok()) << cli.status();
  EXPECT_FALSE(cli->Has("help"));
  EXPECT_THAT(cli->positional(), ElementsAre("-h"));
}

TEST(CommandLineTest, ParseProgramErrorsNameTheProgram) {
  auto unknown = ParseArgv({"erpo-worker", "--colour", "red"});
  ASSERT_FALSE(unknown.ok());
  EXPECT_THAT(unknown.status().message(),
              ::testing::AllOf(HasSubstr("unknown flag --colour for 'erpo-worker'"),
                               HasSubstr("--threads, --name, --help"),
                               ::testing::Not(HasSubstr("erpo erpo-worker"))));
  auto missing = ParseArgv({"erpo-worker", "--threads"});
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.status().message(), HasSubstr("--threads needs a value (N)"));
  auto positional = ParseArgv({"erpo-worker", "--threads", "2", "extra"});
  ASSERT_FALSE(positional.ok());
  EXPECT_THAT(positional.status().message(),
              HasSubstr("unexpected argument 'extra'; erpo-worker takes flags only"));
  auto after_dashes = ParseArgv({"erpo-worker", "--", "--threads"});
  ASSERT_FALSE(after_dashes.ok());
  EXPECT_THAT(after_dashes.status().message(), HasSubstr("unexpected argument '--threads'"));
}

}  // namespace
}  // namespace erpo::base
