#ifndef ERPO_CLIENT_POLICY_FILES_H_
#define ERPO_CLIENT_POLICY_FILES_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "envs/policy_table.h"

namespace erpo::client {

// Policy files, chosen by extension (docs/CLI.md has the exact layouts):
//   .json  {"format": "erpo-policy-v1", "states": S, "actions": A, "probabilities": [[...], ...]}
//   .csv   '#' comment line, then S lines of A comma-separated probabilities
//   .npy   NumPy float64 array of shape [S, A] (np.load gives it directly; float32 is read too)
// Rows are states in the environment's state order (Gymnasium's for the Gymnasium families).
absl::Status WritePolicyFile(const std::string& path, const envs::PolicyTable& policy);

// Reads any of the three forms. Checks shape consistency and that entries are finite numbers;
// the caller validates rows against its environment (PolicyTable::Validate).
absl::StatusOr<envs::PolicyTable> ReadPolicyFile(const std::string& path);

// The bytes of a policy in the format named "json", "csv" or "npy".
absl::StatusOr<std::string> EncodePolicy(const envs::PolicyTable& policy, const std::string& format);
absl::StatusOr<envs::PolicyTable> DecodePolicy(const std::string& bytes, const std::string& format);

// "json", "csv" or "npy" from a file name, or an error naming the allowed extensions.
absl::StatusOr<std::string> PolicyFormatOf(const std::string& path);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_POLICY_FILES_H_
