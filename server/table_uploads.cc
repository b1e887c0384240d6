#include "server/table_uploads.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "base/sha256.h"
#include "base/status_macros.h"

namespace erpo::server {

absl::StatusOr<StoredUpload> TableUploads::Append(absl::string_view digest, int64_t total_bytes, int64_t offset,
                                                  absl::string_view data) {
  if (!base::IsSha256Digest(digest)) {
    return absl::InvalidArgumentError(absl::StrCat("digest '", digest.substr(0, 80),
                                                   "' is not \"sha256:\" and 64 lower-case hex digits"));
  }
  if (total_bytes < 1 || total_bytes > limits_.max_file_bytes) {
    return absl::InvalidArgumentError(absl::StrCat("total_bytes is ", total_bytes, "; an upload has 1 to ",
                                                   limits_.max_file_bytes, " bytes"));
  }
  if (static_cast<int64_t>(data.size()) > limits_.max_piece_bytes) {
    return absl::InvalidArgumentError(absl::StrCat("a chunk has ", data.size(), " bytes; at most ",
                                                   limits_.max_piece_bytes));
  }
  absl::StatusOr<StoredUpload> existing = store_->GetUpload(digest);
  if (existing.ok() && existing->complete) return *existing;  // deduplicated: nothing stored again
  if (!existing.ok() && !absl::IsNotFound(existing.status())) return existing.status();
  {
    base::MutexLock lock(mu_);
    if (!existing.ok()) {
      ERPO_ASSIGN_OR_RETURN(const int64_t stored, store_->UploadedBytes());
      if (stored + total_bytes > limits_.max_total_bytes) {
        return absl::ResourceExhaustedError(absl::StrCat("uploads would take ", stored + total_bytes,
                                                         " bytes, over the quota of ", limits_.max_total_bytes,
                                                         " (docs/SERVICE.md, Uploads)"));
      }
    }
    ERPO_RETURN_IF_ERROR(store_->AppendUpload(digest, total_bytes, offset, data));
  }
  ERPO_ASSIGN_OR_RETURN(StoredUpload upload, store_->GetUpload(digest));
  if (upload.received_bytes < upload.total_bytes) return upload;
  return Finish(digest);
}

absl::StatusOr<StoredUpload> TableUploads::Finish(absl::string_view digest) {
  ERPO_ASSIGN_OR_RETURN(const std::string bytes, store_->ReadUpload(digest));
  const std::string actual = base::Sha256Digest(bytes);
  absl::Status problem;
  int64_t states = 0;
  int64_t actions = 0;
  if (actual != digest) {
    problem = absl::InvalidArgumentError(absl::StrCat("the bytes received have digest ", actual,
                                                      ", not the upload's ", digest, "; the upload was dropped"));
  } else if (auto table = envs::ReadTable(bytes); !table.ok()) {
    problem = absl::InvalidArgumentError(absl::StrCat("not a table environment: ", table.status().message()));
  } else if (auto mdp = envs::CompileTable(*table); !mdp.ok()) {
    problem = absl::InvalidArgumentError(absl::StrCat("not a valid table: ", mdp.status().message()));
  } else {
    states = table->num_states;
    actions = table->num_actions;
  }
  if (!problem.ok()) {
    ERPO_RETURN_IF_ERROR(store_->DeleteUpload(digest));  // nothing partial is kept
    return problem;
  }
  ERPO_RETURN_IF_ERROR(store_->CompleteUpload(digest, states, actions));
  return store_->GetUpload(digest);
}

absl::StatusOr<StoredUpload> TableUploads::Get(absl::string_view digest) { return store_->GetUpload(digest); }

absl::StatusOr<std::shared_ptr<const envs::TableEnvironment>> TableUploads::Table(absl::string_view digest) {
  {
    base::MutexLock lock(mu_);
    if (auto it = tables_.find(digest); it != tables_.end()) {
      if (auto table = it->second.lock()) return table;
    }
  }
  absl::StatusOr<StoredUpload> upload = store_->GetUpload(digest);
  if (!upload.ok() || !upload->complete) {
    return absl::FailedPreconditionError(absl::StrCat("no complete upload ", digest, " (UploadEnvironment first)"));
  }
  ERPO_ASSIGN_OR_RETURN(const std::string bytes, store_->ReadUpload(digest));
  ERPO_ASSIGN_OR_RETURN(envs::TableEnvironment table, envs::ReadTable(bytes));
  auto shared = std::make_shared<const envs::TableEnvironment>(std::move(table));
  base::MutexLock lock(mu_);
  tables_[std::string(digest)] = shared;
  return shared;
}

absl::StatusOr<std::string> TableUploads::Bytes(absl::string_view digest) {
  absl::StatusOr<StoredUpload> upload = store_->GetUpload(digest);
  if (!upload.ok() || !upload->complete) {
    return absl::NotFoundError(absl::StrCat("no complete upload ", digest));
  }
  return store_->ReadUpload(digest);
}

}  // namespace erpo::server
