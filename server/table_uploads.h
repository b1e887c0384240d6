#ifndef ERPO_SERVER_TABLE_UPLOADS_H_
#define ERPO_SERVER_TABLE_UPLOADS_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "base/mutex.h"
#include "envs/table_environment.h"
#include "server/job_store.h"

namespace erpo::server {

// Limits on uploads (docs/SERVICE.md, "Uploads"). The client token is one for every client, so
// the quota is the service's: every upload together, complete or not.
struct UploadLimits {
  int64_t max_file_bytes = envs::kMaxTableFileBytes;  // 1 GiB
  int64_t max_total_bytes = int64_t{4} << 30;         // 4 GiB
  int64_t max_piece_bytes = int64_t{1} << 20;         // 1 MiB a chunk
};

// Uploaded table environments (UploadEnvironment): pieces into the store as they arrive, and
// once the last is in, the SHA-256 and the table checked (the same validation as erpo envs
// --file) before the upload counts as complete; a file that fails is forgotten. Complete
// tables are parsed once and shared while any job holds them. No gRPC.
//
// Thread-safe.
class TableUploads {
 public:
  TableUploads(JobStore* store, UploadLimits limits) : store_(store), limits_(limits) {}

  // Stores one piece. INVALID_ARGUMENT for a malformed digest, a size over the limits or a
  // piece that does not fit; RESOURCE_EXHAUSTED over the quota; FAILED_PRECONDITION for a
  // piece that does not start where the upload stands (GetUpload says where). When the piece
  // completes the file: INVALID_ARGUMENT if the bytes do not have `digest` or are not a valid
  // table (the upload is then forgotten). A complete upload answers at once, storing nothing.
  absl::StatusOr<StoredUpload> Append(absl::string_view digest, int64_t total_bytes, int64_t offset,
                                      absl::string_view data);
  // NOT_FOUND for an upload never started.
  absl::StatusOr<StoredUpload> Get(absl::string_view digest);
  // The table of a complete upload. FAILED_PRECONDITION if it is not complete.
  absl::StatusOr<std::shared_ptr<const envs::TableEnvironment>> Table(absl::string_view digest);
  // The file's bytes (for workers).
  absl::StatusOr<std::string> Bytes(absl::string_view digest);

  const UploadLimits& limits() const { return limits_; }

 private:
  absl::StatusOr<StoredUpload> Finish(absl::string_view digest);

  JobStore* const store_;
  const UploadLimits limits_;
  base::Mutex mu_;  // serialises quota checks with the first piece, and the cache
  std::map<std::string, std::weak_ptr<const envs::TableEnvironment>, std::less<>> tables_ ABSL_GUARDED_BY(mu_);
};

}  // namespace erpo::server

#endif  // ERPO_SERVER_TABLE_UPLOADS_H_
