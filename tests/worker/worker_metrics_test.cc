// WorkerMetrics: what a worker's serving moves, and the names' conventions. (The worker loop's
// updates, through real processes and a real Prometheus: tests/integration/metrics_test.cc.)
#include "worker/worker_metrics.h"

#include <set>
#include <string>

#include "absl/strings/match.h"
#include "base/metrics_endpoint.h"
#include "gtest/gtest.h"

namespace erpo::worker {
namespace {

using base::SampleValue;

TEST(WorkerMetricsTest, ServingMovesTheCounters) {
  WorkerMetrics metrics(4);
  auto f = metrics.registry()->Collect();
  EXPECT_EQ(SampleValue(f, "erpo_worker_slots"), 4);
  EXPECT_EQ(SampleValue(f, "erpo_worker_connected"), 0);
  EXPECT_EQ(SampleValue(f, "erpo_worker_shards_served_total"), 0);
  metrics.SetConnected(true);
  metrics.ShardServed(7, 90, absl::Milliseconds(30));
  metrics.ShardServed(5, 10, absl::Milliseconds(20));
  metrics.LeaseFailed(absl::Milliseconds(1));
  metrics.WireReceived(1000);
  metrics.WireSent(64);
  f = metrics.registry()->Collect();
  EXPECT_EQ(SampleValue(f, "erpo_worker_connected"), 1);
  EXPECT_EQ(SampleValue(f, "erpo_worker_shards_served_total"), 2);
  EXPECT_EQ(SampleValue(f, "erpo_worker_episodes_total"), 12);
  EXPECT_EQ(SampleValue(f, "erpo_worker_env_steps_total"), 100);
  EXPECT_EQ(SampleValue(f, "erpo_worker_leases_failed_total"), 1);
  EXPECT_DOUBLE_EQ(*SampleValue(f, "erpo_worker_busy_seconds_total"), 0.051);
  EXPECT_EQ(SampleValue(f, "erpo_worker_wire_bytes_total", {{"direction", "received"}}), 1000);
  EXPECT_EQ(SampleValue(f, "erpo_worker_wire_bytes_total", {{"direction", "sent"}}), 64);
  metrics.SetConnected(false);
  EXPECT_EQ(SampleValue(metrics.registry()->Collect(), "erpo_worker_connected"), 0);
}

TEST(WorkerMetricsTest, NamesFollowPrometheusConventions) {
  WorkerMetrics metrics(1);
  std::set<std::string> names;
  for (const prometheus::MetricFamily& f : metrics.registry()->Collect()) {
    names.insert(f.name);
    EXPECT_TRUE(absl::StartsWith(f.name, "erpo_worker_")) << f.name;
    EXPECT_FALSE(f.help.empty()) << f.name;
    EXPECT_FALSE(f.metric.empty()) << f.name;
    EXPECT_EQ(f.type == prometheus::MetricType::Counter, absl::EndsWith(f.name, "_total")) << f.name;
  }
  EXPECT_EQ(names, (std::set<std::string>{"erpo_worker_shards_served_total", "erpo_worker_leases_failed_total",
                                          "erpo_worker_episodes_total", "erpo_worker_env_steps_total",
                                          "erpo_worker_busy_seconds_total", "erpo_worker_wire_bytes_total",
                                          "erpo_worker_slots", "erpo_worker_connected"}));
}

}  // namespace
}  // namespace erpo::worker
