#ifndef ERPO_CLIENT_JOB_LABELS_H_
#define ERPO_CLIENT_JOB_LABELS_H_

// How the CLI and the dashboard name what a Job message carries.

#include <string>

#include "erpo/v1/jobs.pb.h"

namespace erpo::client {

// "queued", "running", "done", "failed", "cancelled" ("unknown" for anything else).
std::string StateName(v1::JobState state);
// A job's environment in listings: its catalogue name, its upload's digest, or "spec" for a
// spec text (which the coordinator may have left out of the message).
std::string EnvLabel(const v1::EnvironmentRef& ref);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_JOB_LABELS_H_
