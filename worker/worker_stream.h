#ifndef ERPO_WORKER_WORKER_STREAM_H_
#define ERPO_WORKER_WORKER_STREAM_H_

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "base/mutex.h"
#include "erpo/v1/worker.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "rollout/rollout_engine.h"
#include "worker/job_table_cache.h"
#include "worker/worker_client.h"
#include "worker/worker_metrics.h"

namespace erpo::worker {

// The worker's side of one WorkerService.Connect stream (worker.proto), from Hello to Finish:
// `options.threads` slot threads sample the leases the coordinator sends, a watcher thread
// sends heartbeats and drains on Stop, and the thread that calls Run reads. States:
//   1. Hello: Run writes Hello. If that fails the stream never opened: Run returns nullopt
//      and starts no thread.
//   2. Serving: Run starts the slots and the watcher and reads. A lease is queued for the
//      slots (its job's environment built first if the cache lacks it; least recently used
//      jobs are forgotten); PolicyRows go into the cache. A slot takes a lease, samples it and
//      writes its Result or LeaseFailed. The watcher writes a Heartbeat twice a second and
//      looks at `stopping` every 50 ms. -> 3 when `stopping` is set; -> 4 when the read fails.
//   3. Draining: the watcher writes Drain, waits 300 ms for the leases already on the wire,
//      waits until no lease is queued or being sampled (or step 4), and closes the writing side
//      (WritesDone). Run keeps reading, and leases that still come are served, until the
//      coordinator ends the stream: -> 4.
//   4. Closed: the read failed (the coordinator ended the stream, or it broke). Run drops the
//      queued leases (the coordinator offers the leases of a broken stream again), wakes and
//      joins the slots (they finish the lease in hand) and the watcher, and returns Finish's
//      status.
// Each slot writes its own results: a sender thread was tried twice and lost, since handing
// it a result cost a context switch (docs/BENCHMARKS.md).
//
// Thread-safe: its threads share their state under mu_; Run is called once, from one thread.
class WorkerStream {
 public:
  using Stream = grpc::ClientReaderWriterInterface<v1::WorkerMessage, v1::CoordinatorMessage>;
  // Fetches an uploaded table file by digest (GetEnvironment), for leases that name one.
  using TableFetcher = std::function<absl::StatusOr<std::string>(const std::string& digest)>;

  // `options`, `stopping` and `stream` must outlive the WorkerStream; the caller owns the
  // stream's ClientContext. What it serves is counted in `options.metrics` (a set of its own
  // when that is null).
  WorkerStream(const WorkerOptions& options, uint64_t incarnation,
               const std::atomic<bool>& stopping, Stream& stream, TableFetcher fetch_table);
  WorkerStream(const WorkerStream&) = delete;
  WorkerStream& operator=(const WorkerStream&) = delete;

  // Steps 1 to 4; Finish's status, or nullopt when the hello could not be written.
  std::optional<grpc::Status> Run();

 private:
  // A slot's rollout engines, one per job (an engine holds its scratch; this thread's alone).
  using EnginesByJob = std::map<std::string, std::unique_ptr<rollout::RolloutEngine>>;

  // Steps 2 and 3, the reader: until the read fails.
  void ReadUntilClosed();
  void QueueLease(const v1::Lease& lease) ABSL_LOCKS_EXCLUDED(mu_);
  void ApplyPolicyRows(const v1::PolicyRows& rows) ABSL_LOCKS_EXCLUDED(mu_);
  // Step 4: closes and wakes everyone waiting.
  void Close() ABSL_LOCKS_EXCLUDED(mu_);

  // A slot thread: serves queued leases until closed.
  void RunSlot() ABSL_LOCKS_EXCLUDED(mu_);
  // Samples `lease` and writes its Result, or LeaseFailed saying why; the slot took it at
  // `taken` (its busy time).
  void ServeLease(const v1::Lease& lease, EnginesByJob& engines, std::chrono::steady_clock::time_point taken)
      ABSL_LOCKS_EXCLUDED(mu_);
  // Fills `result` with the lease's batch and `*env_steps` with its steps; an error is the
  // reason the lease failed.
  absl::Status SampleLease(const v1::Lease& lease, EnginesByJob& engines, v1::Result* result, int64_t* env_steps)
      ABSL_LOCKS_EXCLUDED(mu_);

  // The watcher thread: steps 2 and 3.
  void RunWatcher() ABSL_LOCKS_EXCLUDED(mu_);
  // Step 2: heartbeats until `stopping_` (true) or the stream closes (false).
  bool HeartbeatUntilStopping() ABSL_LOCKS_EXCLUDED(mu_);
  // Step 3.
  void Drain() ABSL_LOCKS_EXCLUDED(mu_);

  // Writes under write_mu_, and counts the bytes. False once the stream is broken; only the
  // hello's result matters, since the reader then sees the stream end.
  bool Write(const v1::WorkerMessage& message) ABSL_LOCKS_EXCLUDED(write_mu_);

  // Constant after construction.
  const WorkerOptions& options_;
  const uint64_t incarnation_;
  const std::atomic<bool>& stopping_;  // WorkerClient::Stop: draining
  const TableFetcher fetch_table_;
  Stream& stream_;                     // read by Run's thread alone; written through Write
  const std::shared_ptr<WorkerMetrics> metrics_;  // never null; thread-safe itself

  // Held for each write (the slots and the watcher write); never held together with mu_.
  base::Mutex write_mu_;

  base::Mutex mu_;
  base::CondVar lease_queued_;  // the slots wait on it; one lease wakes one slot
  // The watcher waits on it; only the last busy slot and Close wake it (waking it every
  // shard cost a context switch).
  base::CondVar watcher_wake_;
  // Guarded by mu_.
  JobTableCache cache_ ABSL_GUARDED_BY(mu_);
  std::deque<v1::Lease> queue_ ABSL_GUARDED_BY(mu_);  // leases no slot has taken yet
  int busy_ ABSL_GUARDED_BY(mu_) = 0;                 // slots sampling a lease
  bool closed_ ABSL_GUARDED_BY(mu_) = false;          // step 4
};

}  // namespace erpo::worker

#endif  // ERPO_WORKER_WORKER_STREAM_H_
