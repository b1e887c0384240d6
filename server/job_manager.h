#ifndef ERPO_SERVER_JOB_MANAGER_H_
#define ERPO_SERVER_JOB_MANAGER_H_

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "base/mutex.h"
#include "core/adaptation_job.h"
#include "core/job_setup.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "rollout/batch.h"
#include "server/batch_check.h"
#include "server/job_records.h"
#include "server/job_store.h"
#include "server/lease_scheduler.h"
#include "server/policy_sync.h"
#include "server/table_uploads.h"

namespace erpo::server {

class CoordinatorMetrics;  // server/metrics.h
struct CoordinatorState;

enum class PolicyWhich { kTrain, kNew, kGreedy };

// One shard handed to a worker.
struct LeaseOffer {
  uint64_t lease_id = 0;
  std::string job_id;
  std::optional<core::EnvironmentSource> env;  // none: the worker was sent it with an earlier lease
  int64_t iteration = 0;
  int64_t first_episode = 0;
  int64_t count = 0;
  uint64_t seed = 0;
  double w = 0.0;
  int64_t policy_version = 0;
  rollout::FitnessMode fitness_mode = rollout::FitnessMode::kEpisodeReturn;
  double gamma = 1.0;
  bool whole_episodes = false;
  int64_t deadline_ms = 0;
  std::vector<std::shared_ptr<const PolicyRowsUpdate>> policy_updates;  // to apply, in order, before sampling
};


// What Submit checks before anything is stored: builds the request's environments, applies
// the preset, seed and overrides, resolves pi_old and the optimum (PrepareAdaptation).
// INVALID_ARGUMENT naming the field for what the request got wrong. A free function so
// tests/fuzz drives it without a store.
absl::StatusOr<core::AdaptationSetup> PrepareJob(const JobRequest& request, const envs::OracleOptions& oracle);

struct ManagerOptions {
  absl::Duration lease_timeout = absl::Seconds(60);
  // Policies up to this size are snapshotted with every iteration; larger ones every
  // `snapshot_interval` (or, for tables over 50 MB, the time ten writes of them take at 100
  // MB/s) and at the end (a resumed job replays the iterations since).
  size_t snapshot_every_iteration_bytes = size_t{64} << 10;
  absl::Duration snapshot_interval = absl::Seconds(5);
  envs::OracleOptions oracle;
  // How many of the most recently ended jobs stay in memory. Older ended jobs are dropped:
  // GetJob, ListJobs, Watch and GetPolicy answer for them from the store (GetPolicy rebuilds
  // pi_old from the spec, so costs what a submission does), so memory does not grow with the
  // jobs run.
  int ended_jobs_in_memory = 16;
  // And while they hold more than this many bytes (Job::memory_bytes, estimated), oldest first:
  // sixteen ended 10^6-state jobs held 2.3 GB.
  int64_t ended_jobs_memory_bytes = int64_t{512} << 20;
  UploadLimits uploads;
  // An iteration estimated at this many env steps or fewer (the last iteration's count), on a
  // table of up to 2^24 pairs, may be sampled by the coordinator itself rather than leased:
  // where that costs less than the lease's share of the steps, round trip and policy rows
  // (docs/SERVICE.md, "Small iterations sampled by the coordinator"), with a core free of
  // other jobs' sampling. 0: always lease.
  int64_t local_sampling_steps = 0;
  // Large submissions (IsLargeRequest: an environment of over 2^16 cells, a spec text over
  // 64 KiB, an uploaded table) are acknowledged once stored, as queued jobs "preparing", and prepared (tables, optima) on their job's thread, at
  // most max_large_preparing at once: each can take seconds and hundreds of MB (a 2040x2040 map
  // with itself as base: 5-9 s and 573 MiB; four at once 1.9 GiB). Beyond max_large_pending
  // acknowledged and not yet prepared, another is refused with RESOURCE_EXHAUSTED. Small ones
  // are prepared in SubmitJob, as before.
  int max_large_preparing = 2;
  int max_large_pending = 8;
  // Where the manager's metrics go (the --metrics-listen endpoint serves them); null: a set of
  // its own, which nothing reads. The manager is their state source while it lives.
  std::shared_ptr<CoordinatorMetrics> metrics;
};

// Counters for logs, tests, ListJobs and the metrics.
struct ManagerCounters {
  int64_t leases_offered = 0;
  int64_t leases_reoffered = 0;   // after a deadline or a lost worker
  int64_t leases_duplicated = 0;  // second copies of straggling shards
  int64_t results_accepted = 0;
  int64_t results_stale = 0;      // for a shard already done or an iteration already over
  int64_t results_rejected = 0;   // malformed (wrong size, keys out of range)
  int64_t jobs_evicted = 0;       // ended jobs dropped from memory (the store answers for them)
  // Ended jobs GetPolicy rebuilt from their spec: those ended before the store kept results.
  int64_t ended_jobs_rebuilt = 0;
  int64_t iterations_sampled_here = 0;  // by the coordinator (local_sampling_steps), not leased
  int workers = 0;
  int slots = 0;  // of the connected workers, in all
};

// The coordinator's domain core: jobs from submission to a final state, each running the ERPO
// loop (AdaptationJob) in its own thread against a batch source whose shards are leased to
// workers; the durable store; the lease scheduler (round-robin over jobs with work, at most
// `slots` leases per worker, deadlines, re-offers, first result wins). No gRPC: the RPC layer
// calls these methods. Thread-safe.
class JobManager {
 public:
  // Opens the store in `state_dir` and resumes every job that was queued or running, from its
  // last committed iteration.
  static absl::StatusOr<std::unique_ptr<JobManager>> Open(const std::string& state_dir,
                                                          ManagerOptions options);
  ~JobManager();  // stops the job threads (jobs stay running in the store, to resume)

  // Client side.
  // With a `request_id` (SubmitJobRequest.request_id, validated by the caller), the job id is
  // derived from it: a second Submit with it returns the first's job, or INVALID_ARGUMENT if
  // the spec differs.
  absl::StatusOr<std::string> Submit(JobRequest request, absl::string_view request_id = {});
  // Uploaded table environments, which jobs name by digest.
  TableUploads& uploads() { return *uploads_; }
  absl::StatusOr<JobView> GetJob(absl::string_view job_id);
  // Jobs in submission order (ended ones from the store): `page_size` of them (0: all) after
  // the job `page_token` names (empty: from the first); `next_page_token` is empty on the last
  // page. INVALID_ARGUMENT for a token this manager did not give.
  struct JobPage {
    std::vector<JobView> jobs;
    std::string next_page_token;
  };
  absl::StatusOr<JobPage> ListJobs(int page_size = 0, absl::string_view page_token = {});
  // The page token that lists the jobs after this one (for a page cut short by its caller).
  static std::string PageTokenAfter(int64_t created_unix_ms, absl::string_view job_id);
  absl::StatusOr<JobView> Cancel(absl::string_view job_id);
  // Committed iterations from `from_iteration` on, waiting up to `timeout` for at least one
  // new one unless the job is final; `job` is its state after them.
  struct WatchResult {
    std::vector<IterationReport> iterations;
    JobView job;
  };
  absl::StatusOr<WatchResult> Watch(absl::string_view job_id, int64_t from_iteration,
                                    absl::Duration timeout);
  // The policy of the last committed iteration, and that iteration count.
  absl::StatusOr<std::pair<envs::PolicyTable, int64_t>> GetPolicy(absl::string_view job_id,
                                                                  PolicyWhich which);

  // Worker side.
  uint64_t RegisterWorker(absl::string_view name, int slots);
  // Its outstanding leases are offered again.
  void UnregisterWorker(uint64_t worker);
  // A lease for the worker if one can be taken now; nullopt when there is none (or the worker
  // is at its slot limit). `*generation` gets the work generation this answer holds for.
  std::optional<LeaseOffer> TryLease(uint64_t worker, uint64_t* generation);
  // Waits until the work generation differs from `generation` (a shard became pending, a
  // worker was heard or left, shutdown), or `timeout`. With TryLease, a stream's thread can
  // take leases and write them under one lock of its own, so leases and the policy rows they
  // need leave in the order they were offered, whichever thread offered them.
  void WaitForWork(uint64_t generation, absl::Duration timeout);
  // A result; OK also when it is dropped as stale (that is counted); INVALID_ARGUMENT when it
  // does not fit its lease (the shard is offered again).
  absl::Status SubmitResult(uint64_t worker, uint64_t lease_id, int64_t policy_version,
                            ShardBatch batch);
  void LeaseFailed(uint64_t worker, uint64_t lease_id, absl::string_view message);
  // The worker said something (any message): it is alive. A worker one of whose leases
  // expired gets no new lease until it is heard from again, so a frozen worker stops
  // swallowing the shards offered again.
  void Heard(uint64_t worker);
  bool shutting_down();
  // Wakes WaitForWork waiters (shutdown of the RPC layer).
  void Shutdown();

  ManagerCounters counters();
  // The Prometheus metrics it updates, and reads its state into at each scrape.
  CoordinatorMetrics& metrics() { return *metrics_; }

 private:
  struct Job;
  struct Worker;
  struct Commit;
  class RemoteSource;
  class Committer;
  JobManager(std::unique_ptr<JobStore> store, ManagerOptions options);

  absl::StatusOr<std::shared_ptr<Job>> CreateJob(std::string job_id, JobRequest request);
  // Runs the job on a thread of its own; a job acknowledged before it was prepared (its
  // adaptation null) is prepared there first (PrepareAndRun).
  void StartJob(const std::shared_ptr<Job>& job);
  void RunJob(std::shared_ptr<Job> job);
  // CreateJob for `placeholder`'s request, within the bound on preparations at once; then the
  // prepared job takes the placeholder's place and runs, or the placeholder fails (or ends
  // cancelled) with the reason.
  void PrepareAndRun(std::shared_ptr<Job> placeholder);
  void FinishJob(const std::shared_ptr<Job>& job, JobState state, const std::string& message);
  // Puts an ended job in the queue of those kept in memory and evicts the oldest beyond
  // options_.ended_jobs_in_memory or options_.ended_jobs_memory_bytes.
  void KeepEnded(const std::shared_ptr<Job>& job) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Rebuilds an ended job's policies from the store (as a restart does).
  absl::StatusOr<std::shared_ptr<Job>> Reload(absl::string_view job_id);
  JobView ViewOf(const Job& job) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The view of a job that is not in memory (it has ended), from the store.
  absl::StatusOr<JobView> StoredView(absl::string_view job_id);
  // The offer for a lease the scheduler granted: the lease, the job's sampling parameters and
  // the policy rows the worker lacks (PolicySync).
  LeaseOffer MakeOffer(const LeaseScheduler::Lease& lease, const Job& job) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Wakes WaitForWork if the scheduler's work generation moved since the last wake-up.
  void WorkChanged() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Moves a job in memory to `state`, and jobs_by_state_ with it.
  void SetJobState(Job& job, JobState state) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // What the metrics read at a scrape (their state source).
  CoordinatorState MetricsState() ABSL_LOCKS_EXCLUDED(mu_);

  std::unique_ptr<JobStore> store_;
  std::unique_ptr<TableUploads> uploads_;  // on store_
  ManagerOptions options_;

  const std::shared_ptr<CoordinatorMetrics> metrics_;  // never null

  // Lock order: mu_ (jobs, workers, leases, the scheduler), then a job's merge_mu (its running
  // statistics; RemoteSource resets them under mu_), never the reverse. No other lock is
  // taken while one is held: threads_mu_ (job threads), a job's policy_mu (its committed
  // pi_new) and a Committer's mu_ are each released before another is taken, and the store
  // (its own mu_) is written with none of them held. tests/thread_safety checks what each lock
  // guards; ThreadSanitizer's lock-order detector (tests/sanitizers tsan) checks the nesting
  // at run time, since clang's analysis cannot name another object's mutex. A scrape takes the
  // metrics' source lock, then mu_ (MetricsState); updating a metric takes at most that
  // metric's own lock, a leaf.
  base::Mutex mu_;
  base::CondVar work_available_;  // the scheduler's work generation changed, or shutdown
  LeaseScheduler scheduler_ ABSL_GUARDED_BY(mu_);
  PolicySync policy_sync_ ABSL_GUARDED_BY(mu_);
  uint64_t notified_generation_ ABSL_GUARDED_BY(mu_) = 0;
  base::CondVar job_progress_;    // a shard finished, a job committed or ended, or cancel
  std::map<std::string, std::shared_ptr<Job>> jobs_ ABSL_GUARDED_BY(mu_);
  std::map<uint64_t, std::unique_ptr<Worker>> workers_ ABSL_GUARDED_BY(mu_);
  uint64_t next_worker_ ABSL_GUARDED_BY(mu_) = 1;
  std::deque<std::shared_ptr<Job>> ended_in_memory_ ABSL_GUARDED_BY(mu_);  // oldest first
  int64_t ended_in_memory_bytes_ ABSL_GUARDED_BY(mu_) = 0;
  ManagerCounters counters_ ABSL_GUARDED_BY(mu_);
  // The coordinator's cores claimed now by iterations sampled here (local_sampling_steps): a
  // job claims the free ones, up to one a shard; past local_sampling_cores_ only while no
  // worker is connected.
  int sampling_here_now_ ABSL_GUARDED_BY(mu_) = 0;
  const int local_sampling_cores_ = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  // Every job the store holds by state (JobState), the ended ones dropped from memory too.
  std::array<int64_t, 5> jobs_by_state_ ABSL_GUARDED_BY(mu_){};
  bool shutdown_ ABSL_GUARDED_BY(mu_) = false;
  // Large submissions acknowledged and not yet prepared, and those being prepared now.
  int large_pending_ ABSL_GUARDED_BY(mu_) = 0;
  int large_preparing_ ABSL_GUARDED_BY(mu_) = 0;
  base::CondVar preparation_slot_;  // large_preparing_ went down, or shutdown
  // Job threads; those whose job has ended are joined when the next job starts (an exited
  // thread keeps its stack mapped until joined), the rest on destruction.
  struct JobThread {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> ended;
  };
  base::Mutex threads_mu_;
  std::vector<JobThread> threads_ ABSL_GUARDED_BY(threads_mu_);
};

}  // namespace erpo::server

#endif  // ERPO_SERVER_JOB_MANAGER_H_
