#ifndef ERPO_CLIENT_DASHBOARD_EVENT_STREAMS_H_
#define ERPO_CLIENT_DASHBOARD_EVENT_STREAMS_H_

// The dashboard's two server-sent-event streams, as what each writes next; the HTTP layer
// only copies the text to the connection. Each is driven by one HTTP thread
// (thread-compatible).

#include <memory>
#include <optional>
#include <string>

#include "absl/time/time.h"
#include "client/dashboard/job_board.h"
#include "client/dashboard/job_follower.h"

namespace erpo::client::dashboard {

// The cluster view (GET /api/cluster, and the `cluster` event): the coordinator's address,
// whether the last listing reached it and why not, its service counters, jobs by state, the
// jobs followed live, when it was polled.
nlohmann::json ClusterJson(const JobBoard::ClusterView& view, const std::string& address);

// How the streams pace themselves.
struct StreamPacing {
  absl::Duration pace = absl::Milliseconds(250);  // at most this often a frame, once caught up
  absl::Duration wait = absl::Seconds(1);         // how long one Next waits for news
  // A comment after this long without a frame keeps proxies and the browser from giving up.
  absl::Duration keep_alive = absl::Seconds(15);
  int reconnect_milliseconds = 2000;  // the browser's wait before it reconnects
};

// GET /api/events: the board's rows that changed after version `since` (event `jobs`, id the
// version), and the cluster view after each listing (event `cluster`).
//   1. the first Next gives the reconnect delay;
//   2. each later one waits (pace, then up to `wait`) and gives the news, a keep-alive, or "".
// The stream never ends by itself: the page keeps it while it is open.
class BoardEventStream {
 public:
  BoardEventStream(const JobBoard* board, std::string coordinator_address, uint64_t since,
                   const StreamPacing& pacing = {});
  std::string Next();

 private:
  const JobBoard* const board_;
  const std::string address_;
  const StreamPacing pacing_;
  uint64_t since_;
  bool started_ = false;
  absl::Time last_cluster_;
  absl::Time quiet_since_;
};

// GET /api/jobs/ID/events: a job's learning curve from `follower`.
//   1. the first Next gives the reconnect delay;
//   2. then `iterations` frames, arrays of curve points (CurvePointJson against
//      `optimal_return`), id the last iteration: the replay of committed iterations at full
//      speed, in frames of up to `max_points`, then the new ones at most every `pace`;
//   3. last `job`, the job in its final state, or `failure` with the error; Next then returns
//      nullopt: the stream is over.
class CurveEventStream {
 public:
  CurveEventStream(std::unique_ptr<JobFollower> follower, std::optional<double> optimal_return,
                   std::string coordinator_address, const StreamPacing& pacing = {},
                   size_t max_points = 2000);
  std::optional<std::string> Next();

 private:
  const std::unique_ptr<JobFollower> follower_;
  const std::optional<double> optimal_return_;
  const std::string address_;
  const StreamPacing pacing_;
  const size_t max_points_;
  bool started_ = false;
  bool caught_up_ = false;
  bool ended_ = false;
  absl::Time quiet_since_;
};

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_EVENT_STREAMS_H_
