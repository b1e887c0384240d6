#include "base/command_line.h"

#include <algorithm>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"

namespace erpo::base {

absl::StatusOr<CommandLine> CommandLine::Parse(const std::string& command,
                                               const std::vector<std::string>& args,
                                               const std::vector<FlagSpec>& flags) {
  return ParseArgs(absl::StrCat("erpo ", command), args, flags, /*dash_h_is_help=*/false);
}

absl::StatusOr<CommandLine> CommandLine::ParseProgram(const std::string& program, int argc,
                                                      const char* const* argv,
                                                      const std::vector<FlagSpec>& flags) {
  const std::vector<std::string> args(argv + std::min(argc, 1), argv + argc);
  auto line = ParseArgs(program, args, flags, /*dash_h_is_help=*/true);
  if (line.ok() && !line->positional_.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "unexpected argument '", line->positional_.front(), "'; ", program, " takes flags only"));
  }
  return line;
}

absl::StatusOr<CommandLine> CommandLine::ParseArgs(const std::string& name_in_messages,
                                                   const std::vector<std::string>& args,
                                                   const std::vector<FlagSpec>& flags,
                                                   bool dash_h_is_help) {
  CommandLine line;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "--") {
      line.positional_.insert(line.positional_.end(), args.begin() + i + 1, args.end());
      break;
    }
    const bool short_help = dash_h_is_help && arg == "-h";
    if (!short_help && (!absl::StartsWith(arg, "--") || arg.size() == 2)) {
      line.positional_.push_back(arg);
      continue;
    }
    std::string name = short_help ? "help" : arg.substr(2);
    std::optional<std::string> value;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name.resize(eq);
    }
    const auto spec = std::find_if(flags.begin(), flags.end(),
                                   [&](const FlagSpec& f) { return f.name == name; });
    if (spec == flags.end()) {
      std::vector<std::string> known;
      for (const FlagSpec& f : flags) known.push_back("--" + f.name);
      return absl::InvalidArgumentError(absl::StrCat("unknown flag --", name, " for '",
                                                     name_in_messages,
                                                     "'; flags: ", absl::StrJoin(known, ", ")));
    }
    if (spec->value_name.empty()) {
      if (value) {
        return absl::InvalidArgumentError(absl::StrCat("flag --", name, " takes no value"));
      }
      value = "true";
    } else if (!value) {
      if (i + 1 >= args.size()) {
        return absl::InvalidArgumentError(
            absl::StrCat("flag --", name, " needs a value (", spec->value_name, ")"));
      }
      value = args[++i];
    }
    auto& values = line.values_[name];
    if (!values.empty() && !spec->repeatable && !spec->value_name.empty() && values.back() != *value) {
      return absl::InvalidArgumentError(absl::StrCat("flag --", name, " given twice"));
    }
    values.push_back(*value);
  }
  return line;
}

std::optional<std::string> CommandLine::Get(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second.back();
}

std::vector<std::string> CommandLine::GetAll(const std::string& name) const {
  const auto it = values_.find(name);
  return it == values_.end() ? std::vector<std::string>{} : it->second;
}

std::string FormatHelp(const std::string& usage, const std::string& summary,
                       const std::vector<FlagSpec>& flags) {
  std::string text = absl::StrCat("Usage: ", usage, "\n\n", summary, "\n");
  if (flags.empty()) return text;
  absl::StrAppend(&text, "\nFlags:\n");
  size_t width = 0;
  std::vector<std::string> heads;
  for (const FlagSpec& f : flags) {
    heads.push_back(absl::StrCat("--", f.name, f.value_name.empty() ? "" : " ", f.value_name));
    width = std::max(width, heads.back().size());
  }
  const std::string help_indent(2 + width + 3, ' ');
  for (size_t i = 0; i < flags.size(); ++i) {
    absl::StrAppend(&text, "  ", heads[i], std::string(width - heads[i].size() + 3, ' '),
                    absl::StrReplaceAll(flags[i].help, {{"\n", "\n" + help_indent}}), "\n");
  }
  return text;
}

}  // namespace erpo::base
