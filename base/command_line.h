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
  std::string help;
  bool repeatable = false;
};

// The parsed flags and positional arguments of one command. Accepts "--flag value",
// "--flag=value" and switches; "--" ends the flags. Thread-compatible value type.
class CommandLine {
 public:
  // Fails with a message naming the unknown flag (and listing the known ones) or the flag
  // missing its value.
  static absl::StatusOr<CommandLine> Parse(const std::string& command,
                                           const std::vector<std::string>& args,
                                           const std::vector<FlagSpec>& flags);

  bool Has(const std::string& name) const { return values_.count(name) > 0; }
  // The last value given for `name`.
  std::optional<std::string> Get(const std::string& name) const;
  std::vector<std::string> GetAll(const std::string& name) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::vector<std::string>> values_;
  std::vector<std::string> positional_;
};

// "Usage: <usage>\n\n<summary>\n\nFlags:\n  --name VALUE   help\n..." for --help.
std::string FormatHelp(const std::string& usage, const std::string& summary,
                       const std::vector<FlagSpec>& flags);

}  // namespace erpo::base

#endif  // ERPO_BASE_COMMAND_LINE_H_
