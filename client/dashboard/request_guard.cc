#include "client/dashboard/request_guard.h"

#include <algorithm>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"

namespace erpo::client::dashboard {

RequestGuard RequestGuard::ForListenAddress(const std::string& host, int port) {
  if (host.empty() || host == "0.0.0.0" || host == "::" || host == "[::]") return RequestGuard({});
  const std::string suffix = absl::StrCat(":", port);
  if (host == "127.0.0.1" || host == "localhost" || host == "::1" || host == "[::1]") {
    return RequestGuard({"127.0.0.1" + suffix, "localhost" + suffix, "[::1]" + suffix});
  }
  const bool ipv6 = host.find(':') != std::string::npos && host.front() != '[';
  return RequestGuard({(ipv6 ? absl::StrCat("[", host, "]") : host) + suffix});
}

absl::Status RequestGuard::CheckHost(const RequestHeaders& headers) const {
  if (allowed_hosts_.empty()) return absl::OkStatus();
  const std::string host = absl::AsciiStrToLower(headers.host);
  if (std::find(allowed_hosts_.begin(), allowed_hosts_.end(), host) != allowed_hosts_.end()) {
    return absl::OkStatus();
  }
  return absl::PermissionDeniedError(absl::StrCat("Host '", headers.host,
                                                  "' is not this dashboard's; it serves ",
                                                  absl::StrJoin(allowed_hosts_, ", ")));
}

absl::Status RequestGuard::CheckStateChange(const RequestHeaders& headers) const {
  if (absl::Status st = CheckHost(headers); !st.ok()) return st;
  if (!headers.origin.empty()) {
    const std::string own = absl::StrCat("http://", absl::AsciiStrToLower(headers.host));
    if (absl::AsciiStrToLower(headers.origin) != own) {
      return absl::PermissionDeniedError(absl::StrCat("cross-site request refused: Origin '",
                                                      headers.origin, "' is not this dashboard (",
                                                      own, ")"));
    }
  } else if (headers.sec_fetch_site != "same-origin") {
    return absl::PermissionDeniedError(
        "request refused: a change must come from the dashboard's own page (an Origin header "
        "naming it, "
        "or Sec-Fetch-Site: same-origin)");
  }
  absl::string_view type = headers.content_type;
  type = absl::StripAsciiWhitespace(type.substr(0, type.find(';')));
  if (!absl::EqualsIgnoreCase(type, "application/json")) {
    return absl::InvalidArgumentError(
        absl::StrCat("the body must be JSON (Content-Type: application/json); got '",
                     headers.content_type, "'"));
  }
  return absl::OkStatus();
}

}  // namespace erpo::client::dashboard
