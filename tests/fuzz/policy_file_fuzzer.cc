// Fuzz target: the CLI's policy file parsers (client/policy_files.h), which read files a user
// hands to `erpo submit --base-policy` and friends. The bytes are decoded as each of the three
// formats. Properties: no crash or sanitizer report; a decoded table has the shape it claims
// and only finite entries (the header's promise); a table of probabilities encodes in the
// same format and decodes again to the same shape.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "client/policy_files.h"
#include "envs/policy_table.h"
#include "tests/fuzz/fuzz_check.h"

namespace erpo::client {
namespace {

void FuzzPolicyBytes(const std::string& bytes) {
  for (const char* format : {"json", "csv", "npy"}) {
    absl::StatusOr<envs::PolicyTable> table = DecodePolicy(bytes, format);
    if (!table.ok()) continue;
    ERPO_FUZZ_CHECK(
        table->num_states() >= 1 && table->num_actions() >= 1 &&
            table->data().size() == static_cast<size_t>(table->num_states()) * table->num_actions(),
        "a decoded policy's shape does not match its data");
    bool probabilities = true;
    for (const double p : table->data()) {
      ERPO_FUZZ_CHECK(std::isfinite(p), "a decoded policy has an entry that is not finite");
      probabilities = probabilities && p >= 0.0 && p <= 1.0;
    }
    // Writing is for policies: only tables of probabilities are required to survive the round
    // trip (the formats would carry any finite value, but that is not their contract).
    if (!probabilities) continue;
    absl::StatusOr<std::string> encoded = EncodePolicy(*table, format);
    ERPO_FUZZ_CHECK(encoded.ok(), "a decoded policy does not encode");
    absl::StatusOr<envs::PolicyTable> again = DecodePolicy(*encoded, format);
    ERPO_FUZZ_CHECK(again.ok() && again->num_states() == table->num_states() &&
                        again->num_actions() == table->num_actions(),
                    "an encoded policy does not decode to its shape");
  }
}

}  // namespace
}  // namespace erpo::client

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  erpo::client::FuzzPolicyBytes(std::string(reinterpret_cast<const char*>(data), size));
  return 0;
}
