#ifndef ERPO_SERVER_RPC_STREAM_LIMITS_H_
#define ERPO_SERVER_RPC_STREAM_LIMITS_H_

// Bounds on the streams that hold a coordinator thread for as long as they are open. The
// synchronous server gives every open stream a thread of its own: 200 worker streams that never
// said hello held 200 threads, and 2,000 WatchJob streams never read held 2,017 threads and
// 580 MiB. A stream over its bound is refused at once with RESOURCE_EXHAUSTED, and a worker
// stream that does not say hello in time is ended.

#include <cstdint>
#include <map>
#include <string>
#include <thread>
#include <utility>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "base/mutex.h"
#include "grpcpp/server_context.h"

namespace erpo::server::rpc {

// The host part of a gRPC peer ("ipv4:10.0.0.2:51234" -> "ipv4:10.0.0.2"), which every stream
// from one machine shares whatever its port.
std::string PeerHost(absl::string_view peer);

// Counts the open streams of one kind, in all and per peer host.
class StreamLimiter {
 public:
  StreamLimiter(std::string what, int max_total, int max_per_peer)
      : what_(std::move(what)), max_total_(max_total), max_per_peer_(max_per_peer) {}

  // Holds one place until destroyed (or moved from).
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& other) noexcept : limiter_(other.limiter_), host_(std::move(other.host_)) { other.limiter_ = nullptr; }
    Slot& operator=(Slot&&) = delete;
    ~Slot();

   private:
    friend class StreamLimiter;
    Slot(StreamLimiter* limiter, std::string host) : limiter_(limiter), host_(std::move(host)) {}
    StreamLimiter* limiter_ = nullptr;
    std::string host_;
  };

  // RESOURCE_EXHAUSTED, saying which bound was reached, when the stream would pass one.
  absl::StatusOr<Slot> Acquire(absl::string_view peer);
  int open() const;

 private:
  void Release(const std::string& host);

  const std::string what_;
  const int max_total_;
  const int max_per_peer_;
  mutable base::Mutex mu_;
  int total_ ABSL_GUARDED_BY(mu_) = 0;
  std::map<std::string, int> by_host_ ABSL_GUARDED_BY(mu_);
};

// Cancels the calls of worker streams that have not said hello by their deadline, from one
// thread for all of them (a read on a synchronous stream cannot time out by itself).
class HelloDeadlines {
 public:
  explicit HelloDeadlines(absl::Duration timeout);
  ~HelloDeadlines();
  HelloDeadlines(const HelloDeadlines&) = delete;
  HelloDeadlines& operator=(const HelloDeadlines&) = delete;

  absl::Duration timeout() const { return timeout_; }
  // Watches `context` from now; Done before the call's handler returns.
  uint64_t Watch(grpc::ServerContext* context);
  void Done(uint64_t watch);

 private:
  void CancelExpired();  // the thread's loop

  struct Watched {
    grpc::ServerContext* context;
    absl::Time deadline;
  };
  const absl::Duration timeout_;
  base::Mutex mu_;
  base::CondVar wake_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t next_ ABSL_GUARDED_BY(mu_) = 0;
  std::map<uint64_t, Watched> watched_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;
};

}  // namespace erpo::server::rpc

#endif  // ERPO_SERVER_RPC_STREAM_LIMITS_H_
