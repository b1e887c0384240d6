#ifndef ERPO_SERVER_JOB_CODEC_H_
#define ERPO_SERVER_JOB_CODEC_H_

// The job records as the store keeps them: JSON text, decoded with DATA_LOSS for a damaged
// record (a damaged record fails its job, never the coordinator). Doubles round-trip exactly.

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "server/job_records.h"
#include "server/job_store.h"

namespace erpo::server {

std::string EncodeJobRequest(const JobRequest& request);
absl::StatusOr<JobRequest> DecodeJobRequest(absl::string_view text);

std::string EncodeReport(const IterationReport& report);
absl::StatusOr<IterationReport> DecodeReport(absl::string_view text);

// What a listing shows of a job beyond the store's own columns: the request without its base
// policy's table, that table's shape, and what came from resolving the request.
std::string EncodeSummary(const JobView& view);
// A view of a job from the store alone. What cannot be read (a damaged summary or record) is
// left out: a listing shows the rest.
JobView ViewOfStored(const StoredJob& stored);

}  // namespace erpo::server

#endif  // ERPO_SERVER_JOB_CODEC_H_
