#ifndef ERPO_BASE_ZIP_ARCHIVE_H_
#define ERPO_BASE_ZIP_ARCHIVE_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace erpo::base {

// Zip archives as numpy's np.savez and np.savez_compressed write them: members stored or
// deflated (zlib), zip64 extensions allowed, one disk. Members' CRC-32s are checked.
struct ZipMember {
  std::string name;
  std::string data;
};

// Errors say what is wrong; `max_member_bytes` bounds each member's uncompressed size.
absl::StatusOr<std::vector<ZipMember>> ReadZipArchive(absl::string_view bytes, int64_t max_member_bytes);

// Members stored uncompressed, with a fixed timestamp: the same members give the same bytes.
// Each member under 4 GiB and the archive under 4 GiB (no zip64 written).
std::string WriteZipArchive(const std::vector<ZipMember>& members);

// Whether the bytes begin like a zip archive ("PK\3\4").
bool LooksLikeZip(absl::string_view bytes);

}  // namespace erpo::base

#endif  // ERPO_BASE_ZIP_ARCHIVE_H_
