#ifndef ERPO_CLIENT_DASHBOARD_SUBMISSION_H_
#define ERPO_CLIENT_DASHBOARD_SUBMISSION_H_

#include <map>
#include <string>

#include "absl/status/statusor.h"
#include "erpo/v1/jobs.pb.h"
#include "nlohmann/json.hpp"

namespace erpo::client::dashboard {

// A job as the submission form sends it, ready for SubmitJob: the request and the table files
// to upload first (digest -> bytes).
struct Submission {
  v1::SubmitJobRequest request;
  std::map<std::string, std::string> uploads;
};

// The form's JSON body (docs/DASHBOARD.md, POST /api/jobs):
//   {"env":  {"catalogue": NAME} | {"file": {"name": N, "base64": B}},
//    "base": {"catalogue": NAME} | {"file": {...}} | {"policy_file": {"name": N, "base64": B}},
//    "preset": NAME, "seed": N, "set": ["key=value", ...], "evaluate": bool,
//    "request_id": ID}
// An environment file is a spec text, an .npz table or Gymnasium's P as JSON, told apart by
// content as `erpo submit` does; a table becomes an upload. A policy file's format comes from
// its name (.npy, .json, .csv). Files are checked here, as the CLI checks them, so a bad one
// fails before anything is sent; the parameters are the coordinator's to judge. Without a
// request id, one is made up (a retry of the same form then makes a second job). Fails with
// INVALID_ARGUMENT naming the field and what it may be.
absl::StatusOr<Submission> ParseSubmission(const nlohmann::json& body);

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_SUBMISSION_H_
