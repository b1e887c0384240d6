#ifndef ERPO_SERVER_JOB_RECORDS_H_
#define ERPO_SERVER_JOB_RECORDS_H_

// What the coordinator records and reports of a job, in domain terms: the request as a client
// submits it, a committed iteration, and the job's public view. The RPC layer converts them
// to and from the wire; server/job_codec.h to and from the store's text.

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>

#include "core/adaptation_job.h"
#include "core/job_setup.h"
#include "envs/policy_table.h"
#include "server/job_store.h"

namespace erpo::server {

// A job as a client submits it, in domain terms (the RPC layer converts the wire form).
struct JobRequest {
  core::EnvironmentSource env;
  // pi_old: the exact optimum of `base_env`, or `base_policy`.
  std::optional<core::EnvironmentSource> base_env;
  std::optional<envs::PolicyTable> base_policy;
  std::string preset;                         // empty: "default"
  std::map<std::string, std::string> params;  // overrides, applied in key order
  uint64_t seed = 0;                          // 0: the preset's
  bool evaluate = false;                      // exact evaluation after every iteration
  int64_t eval_every = 0;                     // of them, every N-th; 0: within the budget
};

// One committed iteration as the manager reports it.
struct IterationReport {
  core::IterationRecord record;
  double wall_seconds = 0.0;  // since the job started running in this process
};

// A job's public state.
struct JobView {
  std::string job_id;
  JobRequest request;  // without base_policy's table (a table can be large): its shape is below
  std::optional<std::pair<int, int>> base_policy_shape;  // states, actions
  JobState state = JobState::kQueued;
  std::string message;
  int64_t iterations = 0;
  int64_t total_env_steps = 0;
  std::optional<double> optimal_return;
  std::optional<IterationReport> last;
  int64_t created_unix_ms = 0;
  int64_t updated_unix_ms = 0;
  int max_iterations = 0;
  std::string params_text;  // core::FormatErpoParams of the resolved parameters
};

bool IsFinal(JobState state);

}  // namespace erpo::server

#endif  // ERPO_SERVER_JOB_RECORDS_H_
