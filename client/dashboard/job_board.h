#ifndef ERPO_CLIENT_DASHBOARD_JOB_BOARD_H_
#define ERPO_CLIENT_DASHBOARD_JOB_BOARD_H_

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/time/time.h"
#include "base/mutex.h"
#include "client/dashboard/coordinator_client.h"
#include "nlohmann/json.hpp"

namespace erpo::client::dashboard {

// The dashboard's live copy of the coordinator's jobs, for the jobs table and its events.
// A poller lists every job (ListJobs) each `poll_interval`, which finds new jobs, state
// changes and the service counters; each running job, up to `max_watched_jobs` of them, is
// also followed with WatchJob, so its row changes with every committed iteration. (A WatchJob
// holds one of the coordinator's threads for as long as it lasts: thousands of running jobs are
// followed by the poll alone beyond the cap.) Every change of a row gets a new version, so a
// subscriber asks for what changed since the version it last saw.
// Thread-safe. Lock order: watches_mu_ before mu_.
class JobBoard {
 public:
  struct Options {
    absl::Duration poll_interval = absl::Seconds(2);
    int max_watched_jobs = 32;
  };

  // One page of the table: rows newest first, the number matching the filter, and the number
  // of jobs in each state.
  struct Page {
    std::vector<nlohmann::json> rows;
    int64_t matching = 0;
    std::map<std::string, int64_t> states;
    uint64_t version = 0;  // ask WaitForChanges for what came after this
  };
  // Rows whose version is above the one asked about, and the version they bring the caller to.
  struct Changes {
    std::vector<nlohmann::json> rows;
    uint64_t version = 0;
  };
  // What the cluster view shows: the counters of the last poll and whether it reached the
  // coordinator (`error` is why not).
  struct ClusterView {
    std::optional<v1::ServiceCounters> counters;
    std::string error;
    std::map<std::string, int64_t> states;
    int watched_jobs = 0;
    absl::Time polled_at;
  };

  JobBoard(const CoordinatorClient* coordinator, const Options& options);
  ~JobBoard();  // stops the poller and every watch
  JobBoard(const JobBoard&) = delete;
  JobBoard& operator=(const JobBoard&) = delete;

  // Starts polling; the first poll runs before this returns, so the first page is not empty
  // for lack of time.
  void Start();

  // Rows in state `state` (unset: every state), newest first, from `offset`, at most `limit`.
  Page List(std::optional<v1::JobState> state, int64_t offset, int64_t limit) const;
  // Waits up to `timeout` for a row to change after `since`; returns the changed rows (none on
  // a timeout or when the board stops).
  Changes WaitForChanges(uint64_t since, absl::Duration timeout) const;
  ClusterView Cluster() const;
  // A job the dashboard itself submitted or cancelled: shown at once, followed if running.
  void Track(const v1::Job& job);
  bool stopping() const { return stopping_.load(); }

 private:
  struct Entry {
    v1::Job job;
    nlohmann::json row;  // JobRowJson(job), kept to tell a change from a repeat
    uint64_t version = 0;
  };
  struct Watch {
    std::unique_ptr<grpc::ClientContext> context;
    std::thread thread;
    std::atomic<bool> finished{false};
  };

  void PollLoop();
  void PollOnce();
  // Stores `job` as the newest view of it if it is (ReplacesKnownView) and it changed.
  void Upsert(const v1::Job& job) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Starts watches for running jobs up to the cap, and joins the ones that ended.
  void TendWatches();
  void WatchLoop(const std::string& job_id, int64_t from_iteration, grpc::ClientContext* context,
                 std::atomic<bool>* finished);

  // Constant after construction.
  const CoordinatorClient* const coordinator_;
  const Options options_;

  std::atomic<bool> stopping_{false};
  std::thread poller_;

  mutable base::Mutex watches_mu_ ABSL_ACQUIRED_BEFORE(mu_);
  std::map<std::string, std::unique_ptr<Watch>> watches_ ABSL_GUARDED_BY(watches_mu_);

  mutable base::Mutex mu_;
  mutable base::CondVar changed_;  // a row changed or the board stops
  std::map<std::string, Entry> entries_ ABSL_GUARDED_BY(mu_);
  std::vector<std::string> order_ ABSL_GUARDED_BY(mu_);  // job ids, oldest first
  uint64_t version_ ABSL_GUARDED_BY(mu_) = 0;
  std::optional<v1::ServiceCounters> counters_ ABSL_GUARDED_BY(mu_);
  std::string poll_error_ ABSL_GUARDED_BY(mu_);
  absl::Time polled_at_ ABSL_GUARDED_BY(mu_);
};

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_JOB_BOARD_H_
