#include "client/job_labels.h"

namespace erpo::client {

std::string StateName(v1::JobState state) {
  switch (state) {
    case v1::JOB_STATE_QUEUED: return "queued";
    case v1::JOB_STATE_RUNNING: return "running";
    case v1::JOB_STATE_DONE: return "done";
    case v1::JOB_STATE_FAILED: return "failed";
    case v1::JOB_STATE_CANCELLED: return "cancelled";
    default: return "unknown";
  }
}

std::string EnvLabel(const v1::EnvironmentRef& ref) {
  if (ref.has_catalogue_name()) return ref.catalogue_name();
  if (ref.has_upload_digest()) return ref.upload_digest();
  return "spec";
}

}  // namespace erpo::client
