// The --metrics-listen endpoint: the address check, and /metrics served over real HTTP by
// prometheus-cpp's exposer (read back with libcurl).
#include "base/metrics_endpoint.h"

#include <arpa/inet.h>
#include <curl/curl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "prometheus/counter.h"
#include "prometheus/family.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"

namespace erpo::base {
namespace {

using ::testing::HasSubstr;

size_t AppendBody(char* data, size_t size, size_t count, void* body) {
  static_cast<std::string*>(body)->append(data, size * count);
  return size * count;
}

// The body of GET `url`, or "" with `*status` the HTTP status (0: no answer).
std::string Get(const std::string& url, long* status) {
  CURL* curl = curl_easy_init();
  std::string body;
  curl_easy_setopt(curl, CURLOPT_URL, url.c_str());
  curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, AppendBody);
  curl_easy_setopt(curl, CURLOPT_WRITEDATA, &body);
  curl_easy_setopt(curl, CURLOPT_TIMEOUT_MS, 5000L);
  curl_easy_setopt(curl, CURLOPT_NOSIGNAL, 1L);
  *status = 0;
  if (curl_easy_perform(curl) == CURLE_OK) curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, status);
  curl_easy_cleanup(curl);
  return body;
}

TEST(MetricsEndpointTest, AddressesAreHostAndPort) {
  auto v4 = ParseMetricsAddress("0.0.0.0:9431");
  ASSERT_TRUE(v4.ok()) << v4.status();
  EXPECT_EQ(v4->host, "0.0.0.0");
  EXPECT_EQ(v4->port, 9431);
  EXPECT_EQ(v4->ToString(), "0.0.0.0:9431");
  auto local = ParseMetricsAddress("localhost:0");
  ASSERT_TRUE(local.ok()) << local.status();
  EXPECT_EQ(local->ToString(), "127.0.0.1:0");
  auto top = ParseMetricsAddress("10.1.2.3:65535");
  ASSERT_TRUE(top.ok()) << top.status();
  EXPECT_EQ(top->port, 65535);
  for (const char* bad : {"", "9431", ":9431", "127.0.0.1", "127.0.0.1:", "127.0.0.1:65536", "127.0.0.1:-1",
                          "127.0.0.1:+80", "127.0.0.1:80x", "127.0.0.1:000009431", "1.2.3:80", "256.0.0.1:80",
                          "metrics.example:80", "::1:80", "[::1]:80", "[::]:9431", "[127.0.0.1]:80"}) {
    auto parsed = ParseMetricsAddress(bad);
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument) << "'" << bad << "'";
    EXPECT_THAT(parsed.status().message(), HasSubstr("HOST:PORT")) << bad;
  }
}

TEST(MetricsEndpointTest, ServesTheCollectablesInTheTextFormat) {
  auto registry = std::make_shared<prometheus::Registry>();
  prometheus::BuildCounter().Name("test_things_total").Help("Things.").Register(*registry).Add({}).Increment(3);
  auto endpoint = MetricsEndpoint::Start(*ParseMetricsAddress("127.0.0.1:0"), {registry});
  ASSERT_TRUE(endpoint.ok()) << endpoint.status();
  ASSERT_GT((*endpoint)->port(), 0);
  long status = 0;
  const std::string body = Get(absl::StrCat("http://127.0.0.1:", (*endpoint)->port(), "/metrics"), &status);
  EXPECT_EQ(status, 200);
  EXPECT_THAT(body, HasSubstr("# HELP test_things_total Things.\n# TYPE test_things_total counter\n"
                              "test_things_total 3\n"));
  // A collectable gone is skipped, the rest still served.
  registry.reset();
  EXPECT_EQ(Get(absl::StrCat("http://127.0.0.1:", (*endpoint)->port(), "/metrics"), &status).find("test_things"),
            std::string::npos);
  EXPECT_EQ(status, 200);
  // Gone with the endpoint, at once (civetweb alone took 2 s to stop after a request).
  const int port = (*endpoint)->port();
  const absl::Time stopping = absl::Now();
  endpoint->reset();
  EXPECT_LT(absl::Now() - stopping, absl::Milliseconds(500));
  Get(absl::StrCat("http://127.0.0.1:", port, "/metrics"), &status);
  EXPECT_EQ(status, 0);
}

TEST(MetricsEndpointTest, APortInUseIsAnErrorSayingSo) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof address;
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
  ASSERT_EQ(listen(fd, 1), 0);
  ASSERT_EQ(getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length), 0);
  const std::string taken = absl::StrCat("127.0.0.1:", ntohs(address.sin_port));
  auto endpoint = MetricsEndpoint::Start(*ParseMetricsAddress(taken), {});
  EXPECT_EQ(endpoint.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(endpoint.status().message(), absl::StrCat("cannot serve metrics on ", taken, ": Address already in use"));
  close(fd);
  // An address this machine does not have (TEST-NET-1, RFC 5737).
  auto elsewhere = MetricsEndpoint::Start(*ParseMetricsAddress("192.0.2.1:9431"), {});
  EXPECT_EQ(elsewhere.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(elsewhere.status().message(), HasSubstr("Cannot assign requested address"));
}

TEST(MetricsEndpointTest, SampleValueReadsCountersGaugesAndHistograms) {
  prometheus::Registry registry;
  auto& counters = prometheus::BuildCounter().Name("c_total").Help("c").Register(registry);
  counters.Add({{"k", "a"}}).Increment(2);
  counters.Add({{"k", "b"}}).Increment(5);
  prometheus::BuildGauge().Name("g").Help("g").Register(registry).Add({}).Set(-1.5);
  auto& h = prometheus::BuildHistogram().Name("h_seconds").Help("h").Register(registry).Add({}, prometheus::Histogram::BucketBoundaries{0.1, 1.0});
  h.Observe(0.05);
  h.Observe(2);
  const auto families = registry.Collect();
  EXPECT_EQ(SampleValue(families, "c_total", {{"k", "a"}}), 2);
  EXPECT_EQ(SampleValue(families, "c_total", {{"k", "b"}}), 5);
  EXPECT_EQ(SampleValue(families, "c_total"), std::nullopt);  // labels must match exactly
  EXPECT_EQ(SampleValue(families, "g"), -1.5);
  EXPECT_EQ(SampleValue(families, "h_seconds_count"), 2);
  EXPECT_EQ(SampleValue(families, "h_seconds_sum"), 2.05);
  EXPECT_EQ(SampleValue(families, "h_seconds"), std::nullopt);
  EXPECT_EQ(SampleValue(families, "nothing"), std::nullopt);
}

}  // namespace
}  // namespace erpo::base
