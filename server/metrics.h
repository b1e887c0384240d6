#ifndef ERPO_SERVER_METRICS_H_
#define ERPO_SERVER_METRICS_H_

// The coordinator's Prometheus metrics (docs/METRICS.md lists them): families in a
// prometheus::Registry, some updated where things happen (iterations committed, their
// duration, the store's commits, RPCs, the worker streams' bytes), the rest read from the
// JobManager at each scrape (jobs by state, workers, slots, pending shards, the lease and result
// counters it keeps anyway). No gRPC; the endpoint that serves them is base/metrics_endpoint.h,
// started only with --metrics-listen. Without it every update still happens and costs an
// atomic add (a histogram's, a short lock): nothing reads them.

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "base/mutex.h"
#include "prometheus/collectable.h"
#include "prometheus/counter.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/metric_family.h"
#include "prometheus/registry.h"
#include "server/job_store.h"

namespace erpo::server {

// What the gauges and the lease and result counters show: the JobManager's state when scraped.
struct CoordinatorState {
  std::array<int64_t, 5> jobs_by_state{};  // indexed by JobState; ended jobs from the store too
  int64_t workers = 0;                     // connected
  int64_t slots = 0;                       // theirs, summed
  int64_t shards_pending = 0;              // of iterations being sampled, waiting for a worker
  int64_t leases_outstanding = 0;
  int64_t leases_offered = 0;
  int64_t leases_reoffered = 0;
  int64_t leases_duplicated = 0;
  int64_t results_accepted = 0;
  int64_t results_stale = 0;
  int64_t results_rejected = 0;
  int64_t jobs_evicted = 0;
  int64_t ended_jobs_rebuilt = 0;
  int64_t iterations_sampled_here = 0;
};

// The RPCs erpo_rpc_duration_seconds times, by their method names. Not WorkerService.Connect:
// a worker's stream lasts as long as the worker.
enum class Rpc {
  kSubmitJob,
  kGetJob,
  kListJobs,
  kCancelJob,
  kWatchJob,
  kGetPolicy,
  kListEnvironments,
  kUploadEnvironment,
  kGetUpload,
  kGetEnvironment,
};
inline constexpr int kRpcCount = 10;
absl::string_view RpcName(Rpc rpc);

// The coordinator's metrics. Also the Collectable the endpoint serves: Collect reads the state
// source, then the registry. Thread-safe. Lock order: its source_mu_ before anything the
// source takes (the JobManager's mu_).
class CoordinatorMetrics final : public prometheus::Collectable {
 public:
  using StateSource = std::function<CoordinatorState()>;

  CoordinatorMetrics();
  ~CoordinatorMetrics() override;
  CoordinatorMetrics(const CoordinatorMetrics&) = delete;
  CoordinatorMetrics& operator=(const CoordinatorMetrics&) = delete;

  // An iteration made durable (the committer), and its batch.
  void IterationCommitted(int64_t episodes, int64_t env_steps);
  // How long an iteration took to sample and update (the job thread), and a store commit (one
  // transaction, of every iteration queued while the previous one ran).
  void ObserveIteration(absl::Duration took);
  void ObserveStoreCommit(absl::Duration took);
  // How long the handler of `rpc` took (RpcTimer).
  void ObserveRpc(Rpc rpc, absl::Duration took);
  // Worker-stream messages, by their serialised size (ByteSizeLong): gRPC's framing, HTTP/2
  // and TLS are not counted.
  void WireReceived(size_t bytes) { wire_received_->Increment(static_cast<double>(bytes)); }
  void WireSent(size_t bytes) { wire_sent_->Increment(static_cast<double>(bytes)); }

  // What Collect reads the state from; null for none (the gauges keep their last values). The
  // JobManager sets itself here and clears it before it goes. One source at a time.
  void SetStateSource(StateSource source) ABSL_LOCKS_EXCLUDED(source_mu_);

  // Every family, the state read first (prometheus::Collectable; the endpoint's threads call it).
  std::vector<prometheus::MetricFamily> Collect() const override ABSL_LOCKS_EXCLUDED(source_mu_);

 private:
  void Publish(const CoordinatorState& state) const;

  // Constant after construction: the registry and its metrics (which are thread-safe).
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Counter* iterations_;
  prometheus::Counter* episodes_;
  prometheus::Counter* env_steps_;
  prometheus::Counter* iterations_sampled_here_;
  prometheus::Counter* leases_offered_;
  prometheus::Counter* leases_reoffered_;
  prometheus::Counter* leases_duplicated_;
  prometheus::Counter* results_accepted_;
  prometheus::Counter* results_stale_;
  prometheus::Counter* results_rejected_;
  prometheus::Counter* jobs_evicted_;
  prometheus::Counter* ended_jobs_rebuilt_;
  prometheus::Counter* wire_received_;
  prometheus::Counter* wire_sent_;
  std::array<prometheus::Gauge*, 5> jobs_by_state_;
  prometheus::Gauge* workers_;
  prometheus::Gauge* slots_;
  prometheus::Gauge* shards_pending_;
  prometheus::Gauge* leases_outstanding_;
  prometheus::Histogram* iteration_duration_;
  prometheus::Histogram* store_commit_duration_;
  std::array<prometheus::Histogram*, kRpcCount> rpc_duration_;

  // Held while the source is read and the registry collected, so scrapes do not interleave
  // their updates of the state's counters, and SetStateSource waits for a scrape in progress.
  mutable base::Mutex source_mu_;
  StateSource source_ ABSL_GUARDED_BY(source_mu_);
};

// Times one RPC handler, from construction to destruction, on a monotonic clock.
class RpcTimer {
 public:
  RpcTimer(CoordinatorMetrics& metrics, Rpc rpc)
      : metrics_(metrics), rpc_(rpc), start_(std::chrono::steady_clock::now()) {}
  ~RpcTimer() { metrics_.ObserveRpc(rpc_, absl::FromChrono(std::chrono::steady_clock::now() - start_)); }
  RpcTimer(const RpcTimer&) = delete;
  RpcTimer& operator=(const RpcTimer&) = delete;

 private:
  CoordinatorMetrics& metrics_;
  const Rpc rpc_;
  const std::chrono::steady_clock::time_point start_;
};

}  // namespace erpo::server

#endif  // ERPO_SERVER_METRICS_H_
