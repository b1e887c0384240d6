#ifndef ERPO_CLIENT_DASHBOARD_DASHBOARD_SERVER_H_
#define ERPO_CLIENT_DASHBOARD_DASHBOARD_SERVER_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "client/dashboard/coordinator_client.h"
#include "client/dashboard/job_board.h"
#include "client/dashboard/job_map.h"
#include "client/dashboard/request_guard.h"

namespace httplib {
class Server;
}

namespace erpo::client::dashboard {

// `erpo dashboard`'s web server: the page (client/dashboard/assets, built in) and its JSON and
// server-sent-event API (docs/DASHBOARD.md), over cpp-httplib, each handler a thin step from
// an HTTP request to one client-API call and back. Thread-safe: httplib runs each request on a
// thread of its pool.
class DashboardServer {
 public:
  struct Options {
    std::string host = "127.0.0.1";
    int port = 8431;  // 0: a free one (port() says which)
    JobBoard::Options board;
  };

  // Binds the port and takes the first look at the coordinator's jobs (an unreachable
  // coordinator is no error: the page says so until it answers). UNAVAILABLE when the port
  // cannot be bound.
  static absl::StatusOr<std::unique_ptr<DashboardServer>> Create(
      std::unique_ptr<CoordinatorClient> coordinator, const Options& options);
  ~DashboardServer();

  int port() const { return port_; }
  // Serves until Stop; returns once every request in flight has ended.
  void Run();
  // From any thread (a signal handler's thread, a test).
  void Stop();

 private:
  DashboardServer(std::unique_ptr<CoordinatorClient> coordinator, const Options& options);
  void Route();

  // Constant after Create; declared so the server goes first on destruction.
  std::unique_ptr<CoordinatorClient> coordinator_;
  JobBoard board_;
  JobMapRenderer maps_;
  RequestGuard guard_;
  std::unique_ptr<httplib::Server> http_;
  int port_ = 0;
};

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_DASHBOARD_SERVER_H_
