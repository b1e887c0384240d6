#ifndef ERPO_BASE_FILE_WRITE_H_
#define ERPO_BASE_FILE_WRITE_H_

#include <cstdio>
#include <memory>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace erpo::base {

// Writes `bytes` to a temporary file next to `path` and renames it over `path`, so a reader
// never sees half a file and a failed write leaves none behind. UNAVAILABLE naming the path and
// the reason (the system's, or "disk full?" when the data did not all reach the file).
absl::Status WriteFileWhole(const std::string& path, absl::string_view bytes);

// The same for a file written in pieces: Append writes to the temporary file, Commit renames
// it over `path`; destroyed uncommitted (an error, a stream cut short), it removes the
// temporary and leaves `path` as it was. Errors as WriteFileWhole's.
class FileWriter {
 public:
  static absl::StatusOr<std::unique_ptr<FileWriter>> Open(const std::string& path);
  FileWriter(const FileWriter&) = delete;
  FileWriter& operator=(const FileWriter&) = delete;
  ~FileWriter();

  absl::Status Append(absl::string_view bytes);
  absl::Status Commit();

 private:
  FileWriter(std::string path, std::string temp, std::FILE* file)
      : path_(std::move(path)), temp_(std::move(temp)), file_(file) {}

  const std::string path_;
  const std::string temp_;
  std::FILE* file_;  // null once committed
};

}  // namespace erpo::base

#endif  // ERPO_BASE_FILE_WRITE_H_
