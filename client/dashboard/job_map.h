#ifndef ERPO_CLIENT_DASHBOARD_JOB_MAP_H_
#define ERPO_CLIENT_DASHBOARD_JOB_MAP_H_

#include <list>
#include <memory>
#include <string>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "base/mutex.h"
#include "envs/environment.h"
#include "envs/policy_table.h"
#include "erpo/v1/jobs.pb.h"

namespace erpo::client::dashboard {

// Draws a job's map with its policy's greedy action in every cell: `erpo render --format svg`'s
// picture (RenderGreedyMapSvg, the same code), of the environment the job names, built here
// from its catalogue name or spec text. Keeps the last few environments built, since a page
// asks for the same map again as its job goes on. Thread-safe.
class JobMapRenderer {
 public:
  // The SVG document. `policy` is the job's (GetPolicy); the title names the job, the
  // iteration and the job's own exact optimality (no oracle runs here). FAILED_PRECONDITION
  // for an uploaded table (it has no map); INVALID_ARGUMENT for a policy that does not fit.
  absl::StatusOr<std::string> Render(const v1::Job& job, const envs::PolicyTable& policy,
                                     int64_t policy_iteration);

 private:
  absl::StatusOr<std::shared_ptr<const envs::Environment>> EnvironmentOf(
      const v1::EnvironmentRef& ref);

  static constexpr size_t kEnvironmentsKept = 4;

  base::Mutex mu_;
  // Most recent first: (catalogue name or spec text, environment).
  std::list<std::pair<std::string, std::shared_ptr<const envs::Environment>>> built_
      ABSL_GUARDED_BY(mu_);
};

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_JOB_MAP_H_
