#ifndef ERPO_SERVER_POLICY_SYNC_H_
#define ERPO_SERVER_POLICY_SYNC_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/types/span.h"
#include "envs/policy_table.h"

namespace erpo::server {

// Rows of pi_old or pi_new that a worker needs before it can serve a lease.
struct PolicyRowsUpdate {
  bool old_policy = false;   // pi_old (version 0) or pi_new
  int64_t version = 0;
  int64_t from_version = -1;  // -1: `rows` is every state
  int num_states = 0;
  int num_actions = 0;
  std::vector<int32_t> rows;
  std::vector<double> probabilities;  // rows.size() * num_actions
};

// `rows` of pi_new (any order) as the delta to `version` from the version before, in state
// order.
PolicyRowsUpdate DeltaRows(const envs::PolicyTable& pi_new, int64_t version, absl::Span<const int32_t> rows);

// What each worker has been sent of each job's policies, and so what it lacks for a lease:
// pi_old once per job; pi_new in full, or, when the worker holds the previous version and the
// last update changed only some rows, the job's delta of just those rows (on gridworld/100x100
// most updates change a few hundred of 10^4 rows), built once by the job thread and shared by
// every worker's lease. Thread-compatible: JobManager calls it under its mu_.
class PolicySync {
 public:
  // The updates, in the order to apply them, that bring the worker to pi_old and pi_new at
  // `version`: `delta` (DeltaRows) when it is the change to `version` and not every row
  // changed (`all_changed`), pi_new whole otherwise. Records them as sent: the next call for
  // the same version returns none.
  std::vector<std::shared_ptr<const PolicyRowsUpdate>> UpdatesFor(
      uint64_t worker, const std::string& job_id, const envs::PolicyTable& pi_old,
      const envs::PolicyTable& pi_new, int64_t version,
      const std::shared_ptr<const PolicyRowsUpdate>& delta, bool all_changed);
  // True the first time it is asked for a worker and job (and after Forget): the lease then
  // carries the job's environment, which the worker keeps.
  bool SendEnvironment(uint64_t worker, const std::string& job_id);
  // The worker may have lost what it was sent of the job (it failed a lease): resend in full.
  void Forget(uint64_t worker, const std::string& job_id);
  void ForgetJob(const std::string& job_id);
  void ForgetWorker(uint64_t worker);

 private:
  struct Sent {
    bool has_env = false;
    bool has_old = false;
    int64_t new_version = -1;
  };
  std::map<uint64_t, std::map<std::string, Sent>> sent_;  // per worker, per job
};

}  // namespace erpo::server

#endif  // ERPO_SERVER_POLICY_SYNC_H_
