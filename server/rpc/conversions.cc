#include "server/rpc/conversions.h"

#include <algorithm>
#include <cstddef>

namespace erpo::server::rpc {
void SourceToProto(const core::EnvironmentSource& source, v1::EnvironmentRef* out) {
  if (!source.upload_digest.empty()) {
    out->set_upload_digest(source.upload_digest);
  } else if (!source.catalogue_name.empty()) {
    out->set_catalogue_name(source.catalogue_name);
  } else {
    out->set_spec_text(source.spec_text);
  }
}

int RowsPerChunk(int actions, size_t chunk_bytes) {
  return static_cast<int>(
      std::max<size_t>(1, chunk_bytes / (sizeof(double) * static_cast<size_t>(actions) + 4)));
}

}  // namespace erpo::server::rpc
