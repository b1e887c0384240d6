#ifndef ERPO_CORE_PARAM_TEXT_H_
#define ERPO_CORE_PARAM_TEXT_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

// Parameter text for every Set*Param and *ParamList (ERPO's, PPO's, A2C's, DQN's), so all
// give the same errors: "<key> must be a number; got 'x'", "<field> = v is out of range;
// allowed: [a, b]".
namespace erpo::param_text {

absl::Status RangeError(absl::string_view field, double value, absl::string_view range);
absl::Status ParseDouble(absl::string_view key, absl::string_view value, double& out);
// Integers; integral numbers written like 1e6 too, as SB3 configs often are.
absl::Status ParseInt(absl::string_view key, absl::string_view value, int& out);
absl::Status ParseInt64(absl::string_view key, absl::string_view value, int64_t& out);
absl::Status ParseUint64(absl::string_view key, absl::string_view value, uint64_t& out);
absl::Status ParseBool(absl::string_view key, absl::string_view value, bool& out);  // true|false|1|0
// The parser for the field's type, for Set*Param's `if (key == "x") return Parse(key, value, p.x);`.
inline absl::Status Parse(absl::string_view key, absl::string_view value, double& out) {
  return ParseDouble(key, value, out);
}
inline absl::Status Parse(absl::string_view key, absl::string_view value, int& out) { return ParseInt(key, value, out); }
inline absl::Status Parse(absl::string_view key, absl::string_view value, int64_t& out) {
  return ParseInt64(key, value, out);
}
inline absl::Status Parse(absl::string_view key, absl::string_view value, uint64_t& out) {
  return ParseUint64(key, value, out);
}
// The shortest decimal text that reads back as exactly `value`.
std::string FormatDouble(double value);

}  // namespace erpo::param_text

#endif  // ERPO_CORE_PARAM_TEXT_H_
