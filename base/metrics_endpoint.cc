#include "base/metrics_endpoint.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <exception>
#include <thread>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "prometheus/exposer.h"

namespace erpo::base {
namespace {

absl::Status BadAddress(absl::string_view text) {
  return absl::InvalidArgumentError(
      absl::StrCat("'", text, "' is not HOST:PORT (HOST an IPv4 address or localhost; PORT in [0, 65535])"));
}

// The socket address of `address` (a valid one: ParseMetricsAddress checked it); its length.
sockaddr_in SocketAddress(const MetricsAddress& address) {
  sockaddr_in in4{};
  in4.sin_family = AF_INET;
  in4.sin_port = htons(static_cast<uint16_t>(address.port));
  inet_pton(AF_INET, address.host.c_str(), &in4.sin_addr);
  return in4;
}

// Binds a socket to the address as civetweb will (SO_REUSEADDR) and closes it: civetweb's own
// failure says only that it could not start, this says why (in use, not this machine's).
absl::Status ProbeBind(const MetricsAddress& address) {
  const sockaddr_in in4 = SocketAddress(address);
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return absl::UnavailableError(absl::StrCat("socket: ", std::strerror(errno)));
  const int on = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &on, sizeof on);
  const int bound = bind(fd, reinterpret_cast<const sockaddr*>(&in4), sizeof in4);
  const int error = errno;
  close(fd);
  if (bound != 0) return absl::UnavailableError(std::strerror(error));
  return absl::OkStatus();
}

}  // namespace

std::string MetricsAddress::ToString() const { return absl::StrCat(host, ":", port); }

absl::StatusOr<MetricsAddress> ParseMetricsAddress(absl::string_view text) {
  MetricsAddress address;
  const size_t colon = text.rfind(':');
  if (colon == absl::string_view::npos) return BadAddress(text);
  const absl::string_view host = text.substr(0, colon);
  const absl::string_view port = text.substr(colon + 1);
  address.host = host == "localhost" ? "127.0.0.1" : std::string(host);
  in_addr scratch;
  if (inet_pton(AF_INET, address.host.c_str(), &scratch) != 1) return BadAddress(text);
  if (port.empty() || port.size() > 5 || !std::all_of(port.begin(), port.end(), absl::ascii_isdigit) ||
      !absl::SimpleAtoi(port, &address.port) || address.port > 65535) {
    return BadAddress(text);
  }
  return address;
}

absl::StatusOr<std::unique_ptr<MetricsEndpoint>> MetricsEndpoint::Start(
    const MetricsAddress& address, const std::vector<std::weak_ptr<prometheus::Collectable>>& collectables) {
  const std::string where = address.ToString();
  if (absl::Status probed = ProbeBind(address); !probed.ok()) {
    return absl::UnavailableError(absl::StrCat("cannot serve metrics on ", where, ": ", probed.message()));
  }
  auto endpoint = std::unique_ptr<MetricsEndpoint>(new MetricsEndpoint());
  try {
    // Two threads: Prometheus scrapes one request at a time, and a second answers a person's
    // curl meanwhile.
    endpoint->exposer_ = std::make_unique<prometheus::Exposer>(where, /*num_threads=*/2);
  } catch (const std::exception& e) {  // civetweb's CivetException: the port was taken since
    return absl::UnavailableError(absl::StrCat("cannot serve metrics on ", where, ": ", e.what()));
  }
  const std::vector<int> ports = endpoint->exposer_->GetListeningPorts();
  if (ports.empty()) return absl::UnavailableError(absl::StrCat("cannot serve metrics on ", where));
  endpoint->port_ = ports.front();
  endpoint->address_ = address;
  endpoint->address_.port = endpoint->port_;
  for (const std::weak_ptr<prometheus::Collectable>& c : collectables) endpoint->exposer_->RegisterCollectable(c);
  return endpoint;
}

MetricsEndpoint::~MetricsEndpoint() {
  if (exposer_ == nullptr) return;
  // civetweb's listener polls its socket 2 s at a time and looks at its stop flag only between
  // polls, so stopping took 2 s (and a process's exit with it). A connection ends the poll: one
  // every 10 ms, each closed at once, until the exposer is gone.
  MetricsAddress wake = address_;
  if (wake.host == "0.0.0.0") wake.host = "127.0.0.1";
  std::atomic<bool> stopped{false};
  std::thread waker([&wake, &stopped] {
    const sockaddr_in in4 = SocketAddress(wake);
    while (!stopped.load()) {
      const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
      if (fd >= 0) {
        connect(fd, reinterpret_cast<const sockaddr*>(&in4), sizeof in4);
        close(fd);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  exposer_.reset();
  stopped.store(true);
  waker.join();
}

std::optional<double> SampleValue(const std::vector<prometheus::MetricFamily>& families, absl::string_view name,
                                  const prometheus::Labels& labels) {
  for (const prometheus::MetricFamily& family : families) {
    const bool histogram = family.type == prometheus::MetricType::Histogram;
    const bool count = histogram && name == absl::StrCat(family.name, "_count");
    const bool sum = histogram && name == absl::StrCat(family.name, "_sum");
    if (!(count || sum || (!histogram && name == family.name))) continue;
    for (const prometheus::ClientMetric& metric : family.metric) {
      prometheus::Labels have;
      for (const prometheus::ClientMetric::Label& l : metric.label) have[l.name] = l.value;
      if (have != labels) continue;
      switch (family.type) {
        case prometheus::MetricType::Counter: return metric.counter.value;
        case prometheus::MetricType::Gauge: return metric.gauge.value;
        case prometheus::MetricType::Histogram:
          return count ? static_cast<double>(metric.histogram.sample_count) : metric.histogram.sample_sum;
        case prometheus::MetricType::Untyped: return metric.untyped.value;
        default: return std::nullopt;
      }
    }
  }
  return std::nullopt;
}

}  // namespace erpo::base
