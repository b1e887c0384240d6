#include "core/param_text.h"

#include <cmath>
#include <cstdint>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/status_macros.h"

namespace erpo::param_text {

absl::Status RangeError(absl::string_view field, double value, absl::string_view range) {
  return absl::InvalidArgumentError(absl::StrCat(field, " = ", absl::StrFormat("%g", value),
                                                 " is out of range; allowed: ", range));
}

absl::Status ParseDouble(absl::string_view key, absl::string_view value, double& out) {
  double x = 0.0;
  if (!absl::SimpleAtod(value, &x) || !std::isfinite(x)) {
    return absl::InvalidArgumentError(absl::StrCat(key, " must be a number; got '", value, "'"));
  }
  out = x;
  return absl::OkStatus();
}

absl::Status ParseInt64(absl::string_view key, absl::string_view value, int64_t& out) {
  int64_t x = 0;
  if (!absl::SimpleAtoi(value, &x)) {
    // Accept integral numbers written like 1e6, as SB3 configs often are.
    double d = 0.0;
    if (!absl::SimpleAtod(value, &d) || !(std::abs(d) < 9.2e18) || d != std::floor(d)) {
      return absl::InvalidArgumentError(
          absl::StrCat(key, " must be an integer; got '", value, "'"));
    }
    x = static_cast<int64_t>(d);
  }
  out = x;
  return absl::OkStatus();
}

absl::Status ParseInt(absl::string_view key, absl::string_view value, int& out) {
  int64_t x = 0;
  ERPO_RETURN_IF_ERROR(ParseInt64(key, value, x));
  if (x < INT32_MIN || x > INT32_MAX) {
    return absl::InvalidArgumentError(absl::StrCat(key, " = ", value, " is out of range"));
  }
  out = static_cast<int>(x);
  return absl::OkStatus();
}

absl::Status ParseUint64(absl::string_view key, absl::string_view value, uint64_t& out) {
  uint64_t x = 0;
  if (!absl::SimpleAtoi(value, &x)) {
    return absl::InvalidArgumentError(
        absl::StrCat(key, " must be an integer in [0, 2^64); got '", value, "'"));
  }
  out = x;
  return absl::OkStatus();
}

absl::Status ParseBool(absl::string_view key, absl::string_view value, bool& out) {
  if (value == "true" || value == "1") {
    out = true;
  } else if (value == "false" || value == "0") {
    out = false;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat(key, " must be true or false; got '", value, "'"));
  }
  return absl::OkStatus();
}

std::string FormatDouble(double value) {
  for (int precision = 6; precision < 17; ++precision) {
    std::string text = absl::StrFormat("%.*g", precision, value);
    double back = 0.0;
    if (absl::SimpleAtod(text, &back) && back == value) return text;
  }
  return absl::StrFormat("%.17g", value);
}

}  // namespace erpo::param_text
