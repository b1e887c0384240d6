// CoordinatorMetrics on its own: every family is there from the start, events move their
// metrics, the state source is read at each scrape, and the names follow Prometheus'
// conventions. (JobManager's updates of it: job_manager_test.cc, "Metrics...".)
#include "server/metrics.h"

#include <set>
#include <string>

#include "absl/strings/match.h"
#include "base/metrics_endpoint.h"
#include "gtest/gtest.h"
#include "prometheus/text_serializer.h"

namespace erpo::server {
namespace {

using base::SampleValue;

TEST(CoordinatorMetricsTest, EveryFamilyIsThereAtZeroFromTheStart) {
  CoordinatorMetrics metrics;
  const auto families = metrics.Collect();
  for (const char* name : {"erpo_iterations_total", "erpo_episodes_total", "erpo_env_steps_total",
                           "erpo_iterations_sampled_here_total", "erpo_leases_offered_total",
                           "erpo_leases_reoffered_total", "erpo_leases_duplicated_total", "erpo_jobs_evicted_total",
                           "erpo_ended_jobs_rebuilt_total",
                           "erpo_workers_connected", "erpo_slots_connected", "erpo_shards_pending",
                           "erpo_leases_outstanding", "erpo_iteration_duration_seconds_count",
                           "erpo_store_commit_duration_seconds_count"}) {
    EXPECT_EQ(SampleValue(families, name), 0) << name;
  }
  for (const char* outcome : {"accepted", "stale", "rejected"}) {
    EXPECT_EQ(SampleValue(families, "erpo_results_total", {{"outcome", outcome}}), 0) << outcome;
  }
  for (const char* state : {"queued", "running", "done", "failed", "cancelled"}) {
    EXPECT_EQ(SampleValue(families, "erpo_jobs", {{"state", state}}), 0) << state;
  }
  for (int i = 0; i < kRpcCount; ++i) {
    const std::string method(RpcName(static_cast<Rpc>(i)));
    EXPECT_EQ(SampleValue(families, "erpo_rpc_duration_seconds_count", {{"method", method}}), 0) << method;
  }
  for (const char* direction : {"sent", "received"}) {
    EXPECT_EQ(SampleValue(families, "erpo_wire_bytes_total", {{"direction", direction}}), 0) << direction;
  }
}

TEST(CoordinatorMetricsTest, EventsMoveTheirMetrics) {
  CoordinatorMetrics metrics;
  metrics.IterationCommitted(40, 123);
  metrics.IterationCommitted(40, 77);
  metrics.ObserveIteration(absl::Milliseconds(20));
  metrics.ObserveStoreCommit(absl::Milliseconds(2));
  metrics.ObserveStoreCommit(absl::Milliseconds(3));
  {
    const RpcTimer timer(metrics, Rpc::kGetJob);
    absl::SleepFor(absl::Milliseconds(5));
  }
  metrics.ObserveRpc(Rpc::kSubmitJob, absl::Seconds(1));
  metrics.WireReceived(100);
  metrics.WireSent(7);
  metrics.WireSent(8);
  const auto f = metrics.Collect();
  EXPECT_EQ(SampleValue(f, "erpo_iterations_total"), 2);
  EXPECT_EQ(SampleValue(f, "erpo_episodes_total"), 80);
  EXPECT_EQ(SampleValue(f, "erpo_env_steps_total"), 200);
  EXPECT_EQ(SampleValue(f, "erpo_iteration_duration_seconds_count"), 1);
  EXPECT_DOUBLE_EQ(*SampleValue(f, "erpo_iteration_duration_seconds_sum"), 0.02);
  EXPECT_EQ(SampleValue(f, "erpo_store_commit_duration_seconds_count"), 2);
  EXPECT_DOUBLE_EQ(*SampleValue(f, "erpo_store_commit_duration_seconds_sum"), 0.005);
  EXPECT_EQ(SampleValue(f, "erpo_rpc_duration_seconds_count", {{"method", "GetJob"}}), 1);
  EXPECT_GE(*SampleValue(f, "erpo_rpc_duration_seconds_sum", {{"method", "GetJob"}}), 0.005);
  EXPECT_LT(*SampleValue(f, "erpo_rpc_duration_seconds_sum", {{"method", "GetJob"}}), 1);
  EXPECT_EQ(SampleValue(f, "erpo_rpc_duration_seconds_count", {{"method", "SubmitJob"}}), 1);
  EXPECT_EQ(SampleValue(f, "erpo_rpc_duration_seconds_count", {{"method", "ListJobs"}}), 0);
  EXPECT_EQ(SampleValue(f, "erpo_wire_bytes_total", {{"direction", "received"}}), 100);
  EXPECT_EQ(SampleValue(f, "erpo_wire_bytes_total", {{"direction", "sent"}}), 15);
}

TEST(CoordinatorMetricsTest, TheStateIsReadAtEachScrapeAndItsCountersNeverGoBack) {
  CoordinatorMetrics metrics;
  CoordinatorState state;
  int reads = 0;
  metrics.SetStateSource([&] {
    ++reads;
    return state;
  });
  state.jobs_by_state[static_cast<size_t>(JobState::kRunning)] = 2;
  state.jobs_by_state[static_cast<size_t>(JobState::kDone)] = 5;
  state.workers = 3;
  state.slots = 12;
  state.shards_pending = 9;
  state.leases_outstanding = 4;
  state.leases_offered = 50;
  state.leases_reoffered = 2;
  state.leases_duplicated = 1;
  state.results_accepted = 45;
  state.results_stale = 3;
  state.results_rejected = 1;
  state.jobs_evicted = 6;
  state.ended_jobs_rebuilt = 2;
  state.iterations_sampled_here = 8;
  auto f = metrics.Collect();
  EXPECT_EQ(reads, 1);
  EXPECT_EQ(SampleValue(f, "erpo_jobs", {{"state", "running"}}), 2);
  EXPECT_EQ(SampleValue(f, "erpo_jobs", {{"state", "done"}}), 5);
  EXPECT_EQ(SampleValue(f, "erpo_jobs", {{"state", "queued"}}), 0);
  EXPECT_EQ(SampleValue(f, "erpo_workers_connected"), 3);
  EXPECT_EQ(SampleValue(f, "erpo_slots_connected"), 12);
  EXPECT_EQ(SampleValue(f, "erpo_shards_pending"), 9);
  EXPECT_EQ(SampleValue(f, "erpo_leases_outstanding"), 4);
  EXPECT_EQ(SampleValue(f, "erpo_leases_offered_total"), 50);
  EXPECT_EQ(SampleValue(f, "erpo_leases_reoffered_total"), 2);
  EXPECT_EQ(SampleValue(f, "erpo_leases_duplicated_total"), 1);
  EXPECT_EQ(SampleValue(f, "erpo_results_total", {{"outcome", "accepted"}}), 45);
  EXPECT_EQ(SampleValue(f, "erpo_results_total", {{"outcome", "stale"}}), 3);
  EXPECT_EQ(SampleValue(f, "erpo_results_total", {{"outcome", "rejected"}}), 1);
  EXPECT_EQ(SampleValue(f, "erpo_jobs_evicted_total"), 6);
  EXPECT_EQ(SampleValue(f, "erpo_ended_jobs_rebuilt_total"), 2);
  EXPECT_EQ(SampleValue(f, "erpo_iterations_sampled_here_total"), 8);

  // Gauges follow the state down; a counter only up (a source that went back is not believed).
  state.shards_pending = 0;
  state.workers = 1;
  state.leases_offered = 70;
  state.results_accepted = 40;
  f = metrics.Collect();
  EXPECT_EQ(reads, 2);
  EXPECT_EQ(SampleValue(f, "erpo_shards_pending"), 0);
  EXPECT_EQ(SampleValue(f, "erpo_workers_connected"), 1);
  EXPECT_EQ(SampleValue(f, "erpo_leases_offered_total"), 70);
  EXPECT_EQ(SampleValue(f, "erpo_results_total", {{"outcome", "accepted"}}), 45);

  // Without a source the last values stay.
  metrics.SetStateSource(nullptr);
  state.workers = 100;
  f = metrics.Collect();
  EXPECT_EQ(reads, 2);
  EXPECT_EQ(SampleValue(f, "erpo_workers_connected"), 1);
}

// Names after https://prometheus.io/docs/practices/naming/: one prefix, counters in _total,
// durations in seconds, byte counts in bytes, and help on every family. (promtool's lint runs
// on a real process's output in tests/integration/metrics_test.cc.)
TEST(CoordinatorMetricsTest, NamesFollowPrometheusConventions) {
  CoordinatorMetrics metrics;
  const auto families = metrics.Collect();
  std::set<std::string> names;
  for (const prometheus::MetricFamily& f : families) {
    EXPECT_TRUE(names.insert(f.name).second) << "two families named " << f.name;
    EXPECT_TRUE(absl::StartsWith(f.name, "erpo_")) << f.name;
    EXPECT_FALSE(f.help.empty()) << f.name;
    EXPECT_FALSE(f.metric.empty()) << f.name << " has no series until something happens";
    if (f.type == prometheus::MetricType::Counter) {
      EXPECT_TRUE(absl::EndsWith(f.name, "_total")) << f.name;
    } else {
      EXPECT_FALSE(absl::EndsWith(f.name, "_total")) << f.name;
    }
    if (f.type == prometheus::MetricType::Histogram) {
      EXPECT_TRUE(absl::EndsWith(f.name, "_seconds")) << f.name;
    }
    if (absl::StrContains(f.name, "bytes")) {
      EXPECT_TRUE(absl::EndsWith(f.name, "_bytes_total")) << f.name;
    }
  }
  EXPECT_EQ(names.size(), 19u);
  const std::string text = prometheus::TextSerializer().Serialize(families);
  EXPECT_TRUE(absl::StrContains(text, "# TYPE erpo_iterations_total counter\nerpo_iterations_total 0\n")) << text;
  EXPECT_TRUE(absl::StrContains(text, "erpo_rpc_duration_seconds_bucket{method=\"GetJob\",le=\"0.0001\"} 0\n"))
      << text;
}

}  // namespace
}  // namespace erpo::server
