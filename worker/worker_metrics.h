#ifndef ERPO_WORKER_WORKER_METRICS_H_
#define ERPO_WORKER_WORKER_METRICS_H_

// erpo-worker's Prometheus metrics (docs/METRICS.md lists them): what this worker served,
// sampled and how busy its slots were, in a prometheus::Registry. No gRPC; the endpoint that
// serves the registry is base/metrics_endpoint.h, started only with --metrics-listen. Without
// it the updates still happen and cost an atomic add each: nothing reads them.
//
// Busy fraction: rate(erpo_worker_busy_seconds_total[1m]) / erpo_worker_slots, the share of
// the slots' time spent serving leases.

#include <cstddef>
#include <cstdint>
#include <memory>

#include "absl/time/time.h"
#include "prometheus/counter.h"
#include "prometheus/gauge.h"
#include "prometheus/registry.h"

namespace erpo::worker {

// Thread-safe (prometheus-cpp's metrics are).
class WorkerMetrics {
 public:
  explicit WorkerMetrics(int slots);
  WorkerMetrics(const WorkerMetrics&) = delete;
  WorkerMetrics& operator=(const WorkerMetrics&) = delete;

  // What the endpoint serves.
  std::shared_ptr<prometheus::Registry> registry() const { return registry_; }

  // A lease sampled, its result about to be written: its episodes and env steps, and how long
  // the slot was busy with it (from taking the lease to handing over the result).
  void ShardServed(int64_t episodes, int64_t env_steps, absl::Duration busy);
  // A lease the worker could not serve (LeaseFailed sent), and the slot's time on it.
  void LeaseFailed(absl::Duration busy);
  // Whether a stream to the coordinator is open (after the hello, until it closes).
  void SetConnected(bool connected) { connected_->Set(connected ? 1 : 0); }
  // Stream messages, by their serialised size (ByteSizeLong): gRPC's framing, HTTP/2 and TLS
  // are not counted.
  void WireReceived(size_t bytes) { wire_received_->Increment(static_cast<double>(bytes)); }
  void WireSent(size_t bytes) { wire_sent_->Increment(static_cast<double>(bytes)); }

 private:
  // Constant after construction: the registry and its metrics.
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Counter* shards_served_;
  prometheus::Counter* leases_failed_;
  prometheus::Counter* episodes_;
  prometheus::Counter* env_steps_;
  prometheus::Counter* busy_seconds_;
  prometheus::Counter* wire_received_;
  prometheus::Counter* wire_sent_;
  prometheus::Gauge* slots_;
  prometheus::Gauge* connected_;
};

}  // namespace erpo::worker

#endif  // ERPO_WORKER_WORKER_METRICS_H_
