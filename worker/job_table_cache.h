#ifndef ERPO_WORKER_JOB_TABLE_CACHE_H_
#define ERPO_WORKER_JOB_TABLE_CACHE_H_

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "envs/environment.h"
#include "rollout/rollout_engine.h"

namespace erpo::worker {

// One PolicyRows message (worker.proto) in domain terms: a piece of one version of a job's
// pi_old or pi_new. The spans point into the message and need only outlast the call.
struct PolicyRowsChunk {
  bool old_policy = false;  // pi_old (version 0) or pi_new
  int64_t version = 0;
  int64_t from_version = -1;  // the rows are changes since this version; -1: a full table
  int num_states = 0;
  int num_actions = 0;
  absl::Span<const int32_t> rows;          // state ids
  absl::Span<const double> probabilities;  // rows.size() * num_actions, row by row
  bool last = false;                       // the version is complete with this chunk
};

// What a lease of a job samples with. Immutable snapshots: a slot samples with them without
// the cache's lock, and they stay valid after the job is evicted.
struct LeaseTables {
  std::shared_ptr<const rollout::CompiledMdp> compiled;  // null: the environment did not build
  std::shared_ptr<const rollout::PolicyCdf> old_policy;  // null: pi_old not received
  std::shared_ptr<const rollout::PolicyCdf> new_policy;  // null: that pi_new version not held
};

// The worker's per-job tables: each job's environment and compiled MDP, its pi_old, its
// latest pi_new versions and the version now arriving in pieces; forgets the least recently
// used jobs when over its budget. Holds nothing that must outlive a lease: a lease of a
// forgotten job fails and the coordinator resends whole tables.
//
// Thread-compatible: the worker stream calls it under its own mutex. What Find returns may be
// used without that lock.
class JobTableCache {
 public:
  struct Options {
    // Jobs are forgotten, least recently used first, while there are more than max_jobs or
    // their tables (TableBytes) take more than max_table_bytes. (With a count alone, 16, a
    // worker serving 32 small jobs kept forgetting them, and a third of its leases failed for
    // want of a policy it had dropped: the soak, docs/RELIABILITY.md.)
    size_t max_jobs = 256;
    int64_t max_table_bytes = int64_t{2} << 30;
    size_t versions_kept = 3;  // pi_new versions kept per job, the newest
  };

  JobTableCache();
  explicit JobTableCache(const Options& options);

  // Makes `job_id` the most recently used job, adding it if new. False while it has no
  // environment: the caller builds one (without holding its lock: that takes a while) and
  // calls SetEnvironment.
  bool MarkUsed(const std::string& job_id);
  // `env` and `compiled` null when the environment did not build: the next MarkUsed asks for
  // it again. `compiled` null alone: it is not retried, and leases of the job fail.
  void SetEnvironment(const std::string& job_id, std::shared_ptr<const envs::Environment> env,
                      std::shared_ptr<const rollout::CompiledMdp> compiled);

  // Adds one chunk of a policy version (adding the job if new, without marking it used). The
  // first chunk of a version starts it: from a full table of `num_states` x `num_actions`
  // rows, or from pi_new `from_version`: its own table when no lease holds it (that version is
  // then gone; a copy of a 10^6-state table was 32 MB and 4 ms each version), a copy of it
  // otherwise; every chunk writes its rows; the one with
  // `last` completes the version, and it becomes pi_old or pi_new `version` (the oldest pi_new
  // beyond versions_kept is dropped). Changes to a version the cache lacks (it forgot the job,
  // say) complete nothing, and pi_new `version` is dropped if held.
  // InvalidArgument when the chunk does not fit the version it adds to: a different number of
  // actions or probabilities (none of its rows is written), or state ids out of range (the
  // others are written). The version still completes at `last`.
  absl::Status ApplyPolicyRows(const std::string& job_id, const PolicyRowsChunk& chunk);

  // While over the budget (Options), forgets the least recently used job, but never `keep`:
  // a job alone over the budget stays.
  void EvictLeastRecentlyUsed(const std::string& keep);

  // The tables of `job_id` for a lease at pi_new `policy_version`; nullopt when the job is
  // not held (never seen, or forgotten). Does not mark it used.
  std::optional<LeaseTables> Find(const std::string& job_id, int64_t policy_version) const;
  bool Contains(const std::string& job_id) const { return jobs_.contains(job_id); }

 private:
  // What the worker knows of one job.
  struct JobTables {
    std::shared_ptr<const envs::Environment> env;
    std::shared_ptr<const rollout::CompiledMdp> compiled;
    std::shared_ptr<const rollout::PolicyCdf> old_cdf;
    std::map<int64_t, std::shared_ptr<rollout::PolicyCdf>> new_cdfs;  // by version
    std::shared_ptr<rollout::PolicyCdf> receiving;  // a version arriving in several chunks
    bool receiving_lacks_base = false;  // its from_version is not here: dropped at `last`
    int64_t last_used = 0;              // `clock_` when last marked used; 0: never
  };

  // What a job's tables take: its MDP, their compiled form, and 8 bytes a pair per policy table.
  static int64_t TableBytes(const JobTables& tables);

  // Constant after construction.
  const Options options_;

  std::map<std::string, JobTables> jobs_;
  int64_t clock_ = 0;  // counts MarkUsed calls: the order of use
};

}  // namespace erpo::worker

#endif  // ERPO_WORKER_JOB_TABLE_CACHE_H_
