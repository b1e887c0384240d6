#ifndef ERPO_CLIENT_DASHBOARD_REQUEST_GUARD_H_
#define ERPO_CLIENT_DASHBOARD_REQUEST_GUARD_H_

#include <string>
#include <vector>

#include "absl/status/status.h"

namespace erpo::client::dashboard {

// The request headers the guard reads; empty when absent.
struct RequestHeaders {
  std::string host;
  std::string origin;
  std::string sec_fetch_site;
  std::string content_type;
};

// What keeps other web sites away from the dashboard, which acts with the coordinator token it
// was given. Every request: its Host must name the dashboard (against DNS rebinding: a
// foreign name resolved to this address would otherwise read the jobs). Every state change
// (all are POSTs; no GET changes anything): the browser must say the request comes from the
// dashboard's own page, by an Origin of http://<Host> or, without Origin, Sec-Fetch-Site
// same-origin; and the body must be application/json, which a cross-site form cannot send
// without a CORS preflight the dashboard never answers. Immutable; thread-safe.
class RequestGuard {
 public:
  // For a dashboard listening on `host`:`port`: a loopback host accepts every loopback name
  // of that port (127.0.0.1, localhost, [::1]); a wildcard host (0.0.0.0, ::, empty) accepts
  // any Host; another host only itself.
  static RequestGuard ForListenAddress(const std::string& host, int port);

  // PERMISSION_DENIED saying which Host names are served.
  absl::Status CheckHost(const RequestHeaders& headers) const;
  // CheckHost, then PERMISSION_DENIED for a cross-site or unlabelled request, and
  // INVALID_ARGUMENT for a body that is not JSON; each message says what is required.
  absl::Status CheckStateChange(const RequestHeaders& headers) const;

 private:
  explicit RequestGuard(std::vector<std::string> allowed_hosts)
      : allowed_hosts_(std::move(allowed_hosts)) {}

  std::vector<std::string> allowed_hosts_;  // "host:port" as a Host header says it; empty: any
};

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_REQUEST_GUARD_H_
