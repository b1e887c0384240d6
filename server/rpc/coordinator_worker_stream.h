#ifndef ERPO_SERVER_RPC_COORDINATOR_WORKER_STREAM_H_
#define ERPO_SERVER_RPC_COORDINATOR_WORKER_STREAM_H_

#include <atomic>
#include <cstdint>
#include <string>

#include "absl/functional/any_invocable.h"
#include "absl/status/status.h"
#include "absl/time/time.h"
#include "base/mutex.h"
#include "erpo/v1/worker.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "server/job_manager.h"

namespace erpo::server::rpc {

// The coordinator's side of one WorkerService.Connect stream (worker.proto), from the worker's
// Hello to the handler's return: a reader thread reads what the worker sends, and the thread
// that calls Run waits for work and writes. States:
//   1. Hello: Run reads the first message. It must be a Hello with slots in [1, 256]
//      (INVALID_ARGUMENT otherwise) and this coordinator's protocol revision
//      (FAILED_PRECONDITION otherwise, naming both): then Run returns that error, having
//      registered nothing and started no thread. Otherwise it registers the worker.
//   2. Serving: Run starts the reader and loops. Leases are taken from the JobManager and
//      written, each after the policy rows the worker lacks for it, under send_mu_: by the
//      reader as soon as a Result or LeaseFailed frees a slot, and by Run's thread when new
//      work appears (it waits up to 200 ms for the work generation to move). Run's thread
//      writes a Heartbeat after 5 s without a write. -> 3 when the worker sends Drain; -> 4
//      when a read or write fails, a result is rejected, or the coordinator shuts down.
//   3. Draining: no more leases are written; results still read are submitted. Run's thread
//      keeps the heartbeats and looks every 50 ms until the worker closes the stream (or it
//      breaks, or the coordinator shuts down): -> 4.
//   4. Closed: Run cancels the call, which ends the reader's Read if the worker is still
//      there, joins the reader, unregisters the worker (its outstanding leases are offered
//      again) and returns OK.
// A worker that sends a malformed or rejected result is not trusted with more: the reader
// cancels the call and stops at once, whatever the state.
//
// Thread-safe: Run's thread and the reader share the stream's writing side and what it wrote
// under send_mu_; Run is called once, from the handler's thread.
class CoordinatorWorkerStream {
 public:
  using Stream = grpc::ServerReaderWriterInterface<v1::CoordinatorMessage, v1::WorkerMessage>;

  // `manager`, `context` and `stream` must outlive the CoordinatorWorkerStream. `hello_read`
  // runs once the first message has been read, or its read failed (the handler's bounds on
  // streams that have not said hello).
  CoordinatorWorkerStream(JobManager& manager, grpc::ServerContext& context, Stream& stream,
                          absl::AnyInvocable<void()> hello_read = [] {});
  CoordinatorWorkerStream(const CoordinatorWorkerStream&) = delete;
  CoordinatorWorkerStream& operator=(const CoordinatorWorkerStream&) = delete;

  // Steps 1 to 4: the hello's refusal, or OK once the stream is closed.
  absl::Status Run() ABSL_LOCKS_EXCLUDED(send_mu_);

 private:
  // Step 1: checks the hello and registers the worker.
  absl::Status AcceptHello();
  // Steps 2 and 3 on Run's thread: until closed.
  void ServeUntilClosed() ABSL_LOCKS_EXCLUDED(send_mu_);
  // Steps 2 and 3 on the reader thread: until the read fails or a result is rejected.
  void ReadUntilClosed() ABSL_LOCKS_EXCLUDED(send_mu_);
  // Decodes a result and hands it to the JobManager: an error when it is malformed or does
  // not fit its lease.
  absl::Status SubmitResult(const v1::Result& result);

  // Writes every lease the worker can take now; returns the work generation that held for.
  // The reader (`wait` false) does not wait for the lock (Run's thread may be writing a large
  // table): it leaves `more_` set, which the holder sees before it lets go, or after, and then
  // the reader's TryLock finds the lock free.
  uint64_t SendLeases(bool wait) ABSL_LOCKS_EXCLUDED(send_mu_);
  // Writes a Heartbeat if nothing was written for 5 s; false once the stream is broken.
  bool HeartbeatIfSilent() ABSL_LOCKS_EXCLUDED(send_mu_);

  // Constant after construction.
  JobManager& manager_;
  absl::AnyInvocable<void()> hello_read_;
  grpc::ServerContext& context_;
  // Read by Run's thread in step 1, then by the reader alone; written under send_mu_.
  Stream& stream_;

  // Set in step 1, before the reader starts; read-only after.
  uint64_t worker_ = 0;  // the JobManager's id for it
  std::string name_;     // worker_id#incarnation, for the log

  // Flags read and written without send_mu_.
  std::atomic<bool> reading_{true};    // false once the reader stopped: -> 4
  std::atomic<bool> draining_{false};  // step 3; the reader sets it
  std::atomic<bool> more_{false};      // a slot came free while send_mu_ was held (SendLeases)

  // Leases are taken and written under send_mu_, by the reader as soon as a result frees a
  // slot (no wake-up of another thread for it) and by Run's thread when new work appears, so
  // each worker gets its policy rows before the leases that need them. Held for each write.
  base::Mutex send_mu_;
  // Guarded by send_mu_.
  bool broken_ ABSL_GUARDED_BY(send_mu_) = false;    // a write failed
  absl::Time last_write_ ABSL_GUARDED_BY(send_mu_);  // set when step 2 starts
};

}  // namespace erpo::server::rpc

#endif  // ERPO_SERVER_RPC_COORDINATOR_WORKER_STREAM_H_
