#ifndef ERPO_SERVER_JOB_MANAGER_INTERNAL_H_
#define ERPO_SERVER_JOB_MANAGER_INTERNAL_H_

// JobManager's private records, shared by its two translation units: job_manager.cc (the
// lifecycle, client queries, the worker side) and job_runner.cc (a job's thread: the ERPO loop,
// its remote batch source and its committer). Not for other users.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "base/mutex.h"
#include "server/job_manager.h"

namespace erpo::server {

inline int64_t NowUnixMs() { return absl::ToUnixMillis(absl::Now()); }

// A job and the iteration it samples (the lease scheduler holds that iteration's shards).
// `adaptation` belongs to the job thread (MakeOffer reads its policies while the job waits for
// its shards);
// `committed_pi_new`, `committed_iterations` and `committed_w` are guarded by `policy_mu`; the rest by the
// manager's mu_.
struct JobManager::Job {
  std::string id;
  // Without base_policy, which only CreateJob needs (the store keeps it); a placeholder for a
  // large submission not yet prepared (adaptation null) keeps it for PrepareAndRun.
  JobRequest request;
  core::AdaptationSetup setup;
  std::shared_ptr<core::AdaptationJob> adaptation;
  base::SharedMutex policy_mu;
  envs::PolicyTable committed_pi_new ABSL_GUARDED_BY(policy_mu);  // pi_new as of the last committed iteration: GetPolicy's
  int64_t committed_iterations ABSL_GUARDED_BY(policy_mu) = 0;
  // The weight GetPolicy mixes committed_pi_new with: the next iteration's while the job runs,
  // the result's once it is done (AdaptationJob::ResultWeight).
  double committed_w ABSL_GUARDED_BY(policy_mu) = 1.0;

  // What views show, fixed at creation so that it outlives a release.
  std::optional<std::pair<int, int>> base_policy_shape;
  std::optional<double> optimal_return;
  // What the job holds, estimated at creation: its MDPs' tables and five policy tables (pi_old,
  // pi_new, the committed and best copies, pi_train's sampling tables).
  int64_t memory_bytes = 0;
  int max_iterations = 0;
  std::string params_text;
  // The store's latest snapshot is of the last committed iteration, so the store alone can
  // answer for the job once it has ended.
  bool snapshot_current = false;

  JobState state = JobState::kQueued;
  std::string message;
  int64_t created_unix_ms = 0;
  int64_t updated_unix_ms = 0;
  std::vector<IterationReport> reports;  // committed, in order: append with AddReport
  // The newest of them with an exact evaluation (views show it; with background evaluation
  // most records carry none, and a scan back would cost a pass over them every GetJob).
  std::optional<size_t> last_evaluated;
  void AddReport(IterationReport report) {
    if (report.record.evaluated_iteration) last_evaluated = reports.size();
    reports.push_back(std::move(report));
  }
  bool cancel_requested = false;
  absl::Time started = absl::Now();

  // The iteration being sampled (the scheduler has its shards): what offers carry.
  bool sampling = false;
  bool want_episodes = false;
  int64_t iteration = 0;
  double w = 0.0;
  int64_t version = 0;
  std::vector<std::optional<ShardBatch>> results;  // whole episodes, per shard
  int total_shards = 0;
  int done_shards = 0;  // accepted and, for statistics, merged
  // The iteration's statistics, merged by the streams as their shards arrive (outside mu_), so
  // the job thread is left with no merging of its own: merging ten shards of gridworld/100x100
  // took it 0.4 ms of each 13 ms iteration, while the workers waited for their next policy.
  base::Mutex merge_mu;
  rollout::BatchStatistics merged ABSL_GUARDED_BY(merge_mu);
  int64_t merged_iteration ABSL_GUARDED_BY(merge_mu) = -1;
  bool all_changed = true;  // the last update changed every row of pi_new (or there was none)
  // The rows of pi_new the last update changed, as the delta to the version being sampled,
  // built by the job thread once for its commit and every worker's lease.
  std::shared_ptr<const PolicyRowsUpdate> delta;
};

// A connected worker (the scheduler keeps its slots and leases, PolicySync what it was sent).
struct JobManager::Worker {
  std::string name;
  int slots = 1;
};

// The job thread's batch source: puts the iteration's shards up for lease and waits for them.

// One iteration's durable record, and what GetPolicy serves once it is committed.
struct JobManager::Commit {
  IterationReport report;
  std::optional<std::string> snapshot;
  // And w: what GetPolicy mixes once this is committed. pi_new whole, or (unset) the rows of
  // the committed copy that this iteration's update changed: the delta the next iteration's
  // leases carry.
  std::optional<envs::PolicyTable> pi_new;
  std::shared_ptr<const PolicyRowsUpdate> changed;
  double w = 1.0;
};

}  // namespace erpo::server

#endif  // ERPO_SERVER_JOB_MANAGER_INTERNAL_H_
