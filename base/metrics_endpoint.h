#ifndef ERPO_BASE_METRICS_ENDPOINT_H_
#define ERPO_BASE_METRICS_ENDPOINT_H_

// The HTTP side of `--metrics-listen HOST:PORT` (erpo-coordinator and erpo-worker): checks the
// address and serves `/metrics` in the Prometheus text format with prometheus-cpp's pull
// exposer (civetweb). What the metrics are is each process's own module (server/metrics.h,
// worker/worker_metrics.h); docs/METRICS.md lists them.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "prometheus/collectable.h"
#include "prometheus/labels.h"
#include "prometheus/metric_family.h"

namespace prometheus {
class Exposer;
}  // namespace prometheus

namespace erpo::base {

// A checked `--metrics-listen` value: HOST an IPv4 address or `localhost` (127.0.0.1); PORT in
// [0, 65535] (0: a free port, see MetricsEndpoint::port). No IPv6: Debian's civetweb is built
// without it (it fails to start on [::1]).
struct MetricsAddress {
  std::string host;  // dotted quad
  int port = 0;
  std::string ToString() const;  // HOST:PORT
};
// INVALID_ARGUMENT saying what is allowed for anything else.
absl::StatusOr<MetricsAddress> ParseMetricsAddress(absl::string_view text);

// Serves the collectables at http://ADDRESS/metrics (GET; text format 0.0.4) on two threads of
// its own (and civetweb's listener) until destroyed, which takes milliseconds. prometheus-cpp adds its own exposer_* metrics (scrapes, bytes sent,
// scrape latency). Thread-safe; the collectables' Collect runs on the server's threads.
class MetricsEndpoint {
 public:
  // UNAVAILABLE naming the address and the reason when the port cannot be bound (in use, an
  // address this machine does not have). The collectables are held weakly: one that is gone is
  // skipped.
  static absl::StatusOr<std::unique_ptr<MetricsEndpoint>> Start(
      const MetricsAddress& address, const std::vector<std::weak_ptr<prometheus::Collectable>>& collectables);
  ~MetricsEndpoint();
  MetricsEndpoint(const MetricsEndpoint&) = delete;
  MetricsEndpoint& operator=(const MetricsEndpoint&) = delete;

  // The bound port (the chosen one when the address said 0).
  int port() const { return port_; }

 private:
  MetricsEndpoint() = default;
  std::unique_ptr<prometheus::Exposer> exposer_;
  int port_ = 0;
  MetricsAddress address_;  // the bound one
};

// The value of the sample `name` with exactly `labels` in collected families, as a scrape
// would show it: a counter's or gauge's value, or a histogram's `NAME_count` or `NAME_sum`;
// nullopt when there is no such sample. For tests and logs.
std::optional<double> SampleValue(const std::vector<prometheus::MetricFamily>& families, absl::string_view name,
                                  const prometheus::Labels& labels = {});

}  // namespace erpo::base

#endif  // ERPO_BASE_METRICS_ENDPOINT_H_
