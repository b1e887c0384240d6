#ifndef ERPO_WORKER_WORKER_CLIENT_H_
#define ERPO_WORKER_WORKER_CLIENT_H_

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

namespace erpo::worker {

class WorkerMetrics;  // worker/worker_metrics.h

struct WorkerOptions {
  std::string coordinator = "127.0.0.1:7431";
  std::string token_file;   // bearer token for the worker API
  std::string tls_ca;       // TLS: the coordinator's CA; with tls_cert/tls_key for mutual TLS
  std::string tls_cert;
  std::string tls_key;
  int threads = 1;          // slots: leases sampled at once
  std::string name;         // empty: host:pid
  int result_delay_ms = 0;  // a test mode: every result is held this long (a slow worker)
  // What the worker counts (the --metrics-listen endpoint serves it); null: WorkerClient makes
  // a set of its own, which nothing reads.
  std::shared_ptr<WorkerMetrics> metrics;
};

// erpo-worker's RPC layer (worker.proto): connects to the coordinator, reconnecting with
// backoff, and serves each stream with a WorkerStream (which samples the leases and keeps the
// job tables in a JobTableCache). Holds no state that must outlive a lease.
// Thread-safe: Run is called from one thread; Stop from any thread or a signal handler.
class WorkerClient {
 public:
  explicit WorkerClient(WorkerOptions options);
  ~WorkerClient();

  // Serves until Stop; returns the process exit code.
  int Run();
  // Stops taking leases, finishes those it holds, closes the stream (async-signal-safe: only
  // sets a flag).
  void Stop() { stopping_ = true; }

 private:
  // One stream's life; false when the coordinator could not be reached or the stream broke
  // (reconnect), true when it ended because of Stop.
  bool Serve(uint64_t incarnation);

  // Constant after construction.
  WorkerOptions options_;

  std::atomic<bool> stopping_{false};  // set by Stop, or when a stream cannot be opened at all
};

}  // namespace erpo::worker

#endif  // ERPO_WORKER_WORKER_CLIENT_H_
