#ifndef ERPO_BASE_FILE_WRITE_H_
#define ERPO_BASE_FILE_WRITE_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace erpo::base {

// Writes `bytes` to a temporary file next to `path` and renames it over `path`, so a reader
// never sees half a file and a failed write leaves none behind. UNAVAILABLE naming the path and
// the reason (the system's, or "disk full?" when the data did not all reach the file).
absl::Status WriteFileWhole(const std::string& path, absl::string_view bytes);

}  // namespace erpo::base

#endif  // ERPO_BASE_FILE_WRITE_H_
