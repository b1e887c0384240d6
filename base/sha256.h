#ifndef ERPO_BASE_SHA256_H_
#define ERPO_BASE_SHA256_H_

#include <string>

#include "absl/strings/string_view.h"

namespace erpo::base {

// "sha256:" and the 64 lower-case hex digits of the bytes' SHA-256 (OpenSSL's): how uploads
// are named.
std::string Sha256Digest(absl::string_view bytes);

// Whether `digest` has that form.
bool IsSha256Digest(absl::string_view digest);

}  // namespace erpo::base

#endif  // ERPO_BASE_SHA256_H_
