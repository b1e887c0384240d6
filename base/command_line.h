#ifndef ERPO_BASE_COMMAND_LINE_H_
#define ERPO_BASE_COMMAND_LINE_H_

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace erpo::base {

// One flag a command accepts.
struct FlagSpec {
  std::string name;        // without the leading "--"
  std::string value_name;  // empty for a switch that takes no value
  std::string help;        // may hold '\n': FormatHelp indents the further lines under the first
  bool repeatable = false;
};

// The parsed flags and positional arguments of one command. Accepts "--flag value",
// "--flag=value" and switches; "--" ends the flags. Thread-compatible value type.
class CommandLine {
 public:
  // Parses the arguments of `erpo <command>`. Fails with a message naming the unknown flag
  // (and listing the known ones) or the flag missing its value.
  static absl::StatusOr<CommandLine> Parse(const std::string& command,
                                           const std::vector<std::string>& args,
                                           const std::vector<FlagSpec>& flags);

  // Parses argv[1..argc) of a standalone program, such as erpo-worker, that takes flags only:
  // as Parse, with messages naming `program`, "-h" where a flag may stand meaning --help (so
  // `flags` should have a "help" switch), and a positional argument an error.
  static absl::StatusOr<CommandLine> ParseProgram(const std::string& program, int argc,
                                                  const char* const* argv,
                                                  const std::vector<FlagSpec>& flags);

  bool Has(const std::string& name) const { return values_.count(name) > 0; }
  // The last value given for `name`.
  std::optional<std::string> Get(const std::string& name) const;
  std::vector<std::string> GetAll(const std::string& name) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  // Parse and ParseProgram: `name_in_messages` is the command as messages call it.
  static absl::StatusOr<CommandLine> ParseArgs(const std::string& name_in_messages,
                                               const std::vector<std::string>& args,
                                               const std::vector<FlagSpec>& flags,
                                               bool dash_h_is_help);

  std::map<std::string, std::vector<std::string>> values_;
  std::vector<std::string> positional_;
};

// "Usage: <usage>\n\n<summary>\n\nFlags:\n  --name VALUE   help\n..." for --help.
std::string FormatHelp(const std::string& usage, const std::string& summary,
                       const std::vector<FlagSpec>& flags);

}  // namespace erpo::base

#endif  // ERPO_BASE_COMMAND_LINE_H_
