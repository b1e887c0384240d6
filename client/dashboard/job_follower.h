#ifndef ERPO_CLIENT_DASHBOARD_JOB_FOLLOWER_H_
#define ERPO_CLIENT_DASHBOARD_JOB_FOLLOWER_H_

#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/time/time.h"
#include "base/mutex.h"
#include "client/dashboard/coordinator_client.h"

namespace erpo::client::dashboard {

// One page's follow of one job, for its learning curve: WatchJob from `from_iteration` on a
// thread of its own, its events queued until the event stream's writer takes them, so the
// committed iterations a watch first replays go out in a few large frames instead of one frame
// each. At most kMaxQueued events wait; beyond, the watch waits for the writer (a long job's
// replay to a slow page). Thread-safe; the destructor cancels the watch and joins its thread.
class JobFollower {
 public:
  JobFollower(const CoordinatorClient* coordinator, const std::string& job_id,
              int64_t from_iteration);
  ~JobFollower();
  JobFollower(const JobFollower&) = delete;
  JobFollower& operator=(const JobFollower&) = delete;

  // What the watch brought since the last Take.
  struct Batch {
    std::vector<v1::IterationEvent> iterations;
    std::optional<v1::Job> final_job;   // the job in its final state: the watch is over
    std::optional<grpc::Status> error;  // the watch failed: it is over
  };
  // Waits up to `wait` for something, then takes at most `max_iterations` events (the rest
  // stay for the next Take); the final job or the error only once no iteration is left.
  Batch Take(absl::Duration wait, size_t max_iterations);

 private:
  void Run(const std::string& job_id, int64_t from_iteration);

  // A few frames' worth: some megabytes.
  static constexpr size_t kMaxQueued = 20000;

  const CoordinatorClient* const coordinator_;
  grpc::ClientContext context_;

  base::Mutex mu_;
  base::CondVar arrived_;  // an event, the end, or closing
  base::CondVar taken_;    // room in the queue, or closing
  bool closing_ ABSL_GUARDED_BY(mu_) = false;
  std::deque<v1::IterationEvent> queued_ ABSL_GUARDED_BY(mu_);
  std::optional<v1::Job> final_job_ ABSL_GUARDED_BY(mu_);
  std::optional<grpc::Status> error_ ABSL_GUARDED_BY(mu_);

  std::thread thread_;  // last: it starts once the rest is built
};

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_JOB_FOLLOWER_H_
