#ifndef ERPO_SERVER_JOB_STORE_H_
#define ERPO_SERVER_JOB_STORE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "base/mutex.h"

// From <sqlite3.h>; declared here so the header does not pull SQLite into its includers.
struct sqlite3;

namespace erpo::server {

// The lifecycle of a job. The store records states; which transitions are allowed is the
// coordinator's rule, not the store's.
enum class JobState { kQueued, kRunning, kDone, kFailed, kCancelled };

// "queued", "running", "done", "failed", "cancelled" (the text stored in the database).
absl::string_view JobStateName(JobState state);
// The inverse of JobStateName; INVALID_ARGUMENT naming the allowed names for anything else.
absl::StatusOr<JobState> ParseJobState(absl::string_view name);

struct StoredJob {
  std::string job_id;
  std::string spec;  // the job spec as submitted (opaque text, JSON in practice)
  JobState state = JobState::kQueued;
  std::string message;          // stop or failure reason
  int64_t iterations = 0;       // iterations committed
  int64_t created_unix_ms = 0;  // set by the store's clock in CreateJob
  int64_t updated_unix_ms = 0;  // set by the store's clock on every change
  std::string summary;          // what a listing shows (opaque text); empty for old jobs
  std::string last_record;      // read only: the last committed iteration's record, if any
};

// An ended job's policy as last committed: what GetPolicy answers with once the job has left
// memory. The tables are states x actions doubles each, as bytes in the machine's order.
struct StoredResult {
  int64_t iterations = 0;  // committed when it was taken
  int32_t states = 0;
  int32_t actions = 0;
  double w = 1.0;  // what pi_train mixes: w * pi_old + (1 - w) * pi_new
  absl::string_view pi_old;
  absl::string_view pi_new;
};

// One committed iteration: the per-iteration record (opaque text, JSON in practice).
struct StoredIteration {
  int64_t iteration = 0;
  std::string record;
};

// An uploaded table environment (UploadEnvironment) as stored.
struct StoredUpload {
  std::string digest;
  int64_t total_bytes = 0;
  int64_t received_bytes = 0;
  bool complete = false;  // every byte in, digest and table checked
  int64_t states = 0;     // set once complete
  int64_t actions = 0;
};

// Added to the brief's interface so tests are fast and deterministic (STYLE.md habit 5).
struct JobStoreOptions {
  // The time, in Unix milliseconds, stamped into created/updated times. Empty: the system clock.
  std::function<int64_t()> now_unix_ms;
  // How long a statement waits for a lock held by another connection (another process on the
  // same state directory, or a checkpoint) before failing with UNAVAILABLE. 5 s rides out a
  // checkpoint of a large WAL; tests lower it to see the error quickly.
  int busy_timeout_ms = 5000;
};

// The coordinator's durable job store: job spec, state, per-iteration records and the latest
// policy snapshot of every job, in one SQLite database <state_dir>/erpo.db (WAL journal,
// synchronous=FULL, so an acknowledged write survives a crash of the process and of the
// machine). Every call is one transaction: it happens entirely or not at all.
//
// Thread-safe: one internal mutex serialises all calls onto one SQLite connection. Errors,
// including every SQLite error, are returned as absl::Status naming the operation; nothing
// here crashes on a bad file or a failed write.
class JobStore {
 public:
  // Opens or creates <state_dir>/erpo.db, creating state_dir (and its parents) if missing.
  // FAILED_PRECONDITION if state_dir cannot be a directory or the database has a schema
  // version newer than this binary knows; DATA_LOSS if erpo.db is not a database.
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const std::string& state_dir);
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const std::string& state_dir,
                                                        JobStoreOptions options);

  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;
  ~JobStore();

  // Stores a new job with `job.job_id`, `spec`, `state`, `message` and `summary`; its created and updated
  // times are the store's clock (the fields in `job` are ignored). INVALID_ARGUMENT for an
  // empty id or nonzero `iterations`; ALREADY_EXISTS on a duplicate id.
  absl::Status CreateJob(const StoredJob& job);

  // Sets the state and message and stamps the updated time. Any state may follow any other.
  // NOT_FOUND for an unknown job.
  absl::Status SetState(absl::string_view job_id, JobState state, absl::string_view message);

  // In one transaction: sets the state and message (as SetState), stores `result` as the job's
  // (replacing one stored before) and deletes its snapshot, which an ended job no longer needs.
  // `result.iterations` must be the job's committed iterations (FAILED_PRECONDITION), its
  // tables of its shape (INVALID_ARGUMENT); NOT_FOUND for an unknown job. Nothing changes on error.
  absl::Status EndJob(absl::string_view job_id, JobState state, absl::string_view message, const StoredResult& result);
  // Calls `read` with the job's stored result, whose views are valid during the call, and
  // returns true; false if the job has none (it has not ended, ended with no policy, or ended
  // under a coordinator older than results). Without `with_pi_old`, pi_old is left empty.
  // NOT_FOUND for an unknown job, DATA_LOSS if the stored tables are not of the stored shape.
  absl::StatusOr<bool> ReadResult(absl::string_view job_id, bool with_pi_old,
                                  absl::FunctionRef<void(const StoredResult&)> read);

  // In one transaction: appends iteration `iteration` with its `record`, replaces the job's
  // snapshot with `snapshot` when given (opaque bytes, may be tens of MB; without one the
  // previous snapshot stays, and a resumed job replays from it) and sets iterations =
  // iteration + 1. `iteration` must equal the job's `iterations`: ALREADY_EXISTS if it is
  // already committed (a duplicate or a replay after a restart), FAILED_PRECONDITION if it
  // skips ahead, INVALID_ARGUMENT if negative, NOT_FOUND for an unknown job. On any error
  // nothing is changed.
  absl::Status CommitIteration(absl::string_view job_id, int64_t iteration,
                               absl::string_view record,
                               std::optional<absl::string_view> snapshot);
  // Consecutive iterations in one transaction (one fsync): as CommitIteration of each in order,
  // the snapshot written being the last one given; all or nothing.
  struct IterationCommit {
    int64_t iteration = 0;
    absl::string_view record;
    std::optional<absl::string_view> snapshot;
  };
  absl::Status CommitIterations(absl::string_view job_id, absl::Span<const IterationCommit> commits);

  // Replaces the job's snapshot with one taken after `iterations` committed iterations (a job
  // that ends between snapshots saves its last state this way). FAILED_PRECONDITION unless
  // exactly `iterations` are committed, NOT_FOUND for an unknown job; nothing changes on error.
  // With `iterations` 0 nothing is written: a job is its own snapshot before its first one.
  absl::Status SaveSnapshot(absl::string_view job_id, int64_t iterations, absl::string_view snapshot);

  // Replaces the job's summary (for jobs stored without one). NOT_FOUND for an unknown job.
  absl::Status SetSummary(absl::string_view job_id, absl::string_view summary);

  // NOT_FOUND for an unknown job. Without `with_spec` the spec is left empty (it can be large).
  absl::StatusOr<StoredJob> GetJob(absl::string_view job_id, bool with_spec = true);
  // Every job, by created time, then id. With `after` (a job's created time and id), only
  // the jobs after it; with `limit` > 0, at most that many.
  struct ListAfter {
    int64_t created_unix_ms = 0;
    std::string job_id;
  };
  absl::StatusOr<std::vector<StoredJob>> ListJobs(bool with_specs = true,
                                                  const std::optional<ListAfter>& after = std::nullopt,
                                                  int64_t limit = 0);
  // The committed iterations numbered from_iteration and above, in order. INVALID_ARGUMENT
  // for a negative from_iteration, NOT_FOUND for an unknown job.
  absl::StatusOr<std::vector<StoredIteration>> ListIterations(absl::string_view job_id,
                                                              int64_t from_iteration);
  // The snapshot of the last committed iteration, or nullopt if none yet. NOT_FOUND for an
  // unknown job.
  absl::StatusOr<std::optional<std::string>> LatestSnapshot(absl::string_view job_id);

  // Uploads. AppendUpload stores the piece [offset, offset + data.size()) of the upload
  // `digest` of `total_bytes` (creating it with the first piece, at offset 0): offset must be
  // the bytes received so far (FAILED_PRECONDITION otherwise), total_bytes the same each time
  // and the piece within it (INVALID_ARGUMENT), the upload not complete (ALREADY_EXISTS).
  absl::Status AppendUpload(absl::string_view digest, int64_t total_bytes, int64_t offset, absl::string_view data);
  // Marks a fully received upload complete (the caller checked its digest and table).
  absl::Status CompleteUpload(absl::string_view digest, int64_t states, int64_t actions);
  // Forgets an upload and its bytes (one that failed its checks).
  absl::Status DeleteUpload(absl::string_view digest);
  // NOT_FOUND for an unknown digest.
  absl::StatusOr<StoredUpload> GetUpload(absl::string_view digest);
  // The bytes received, in order.
  absl::StatusOr<std::string> ReadUpload(absl::string_view digest);
  // total_bytes summed over every upload, complete or not (the quota).
  absl::StatusOr<int64_t> UploadedBytes();

 private:
  JobStore(sqlite3* db, std::function<int64_t()> now_unix_ms);

  // Constant after construction.
  const std::function<int64_t()> now_unix_ms_;

  base::Mutex mu_;  // innermost: taken with no other lock of the coordinator held
  // The connection; SQLite is opened without its own mutex, so every use is under mu_.
  sqlite3* const db_ ABSL_PT_GUARDED_BY(mu_);
};

// Copies <state_dir>/erpo.db to `to_file` with SQLite's online backup: a consistent copy of
// every committed transaction at one instant, taken while a coordinator runs on the directory
// (its commits wait while the copy runs). `to_file` must not exist (ALREADY_EXISTS);
// it is checked with PRAGMA integrity_check, and written whole or not at all. What it holds:
// the number of jobs and of iterations in the copy.
struct BackupSummary {
  int64_t jobs = 0;
  int64_t iterations = 0;
  int64_t bytes = 0;
};
absl::StatusOr<BackupSummary> BackupStateDatabase(const std::string& state_dir, const std::string& to_file);

}  // namespace erpo::server

#endif  // ERPO_SERVER_JOB_STORE_H_
