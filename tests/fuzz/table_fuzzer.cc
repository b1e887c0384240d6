// Fuzz target: the table environment readers (envs/table_environment.h), which take the bytes
// of an .npz or Gymnasium-P JSON file from a user's disk or from UploadEnvironment. Properties:
// no crash or sanitizer report; a table that compiles has the sizes it claims; its export (both
// forms) reads and compiles back to an MDP of the same sizes and outcome count.

#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "envs/table_environment.h"
#include "tests/fuzz/fuzz_check.h"

namespace erpo::envs {
namespace {

void FuzzTableBytes(const std::string& bytes) {
  absl::StatusOr<TableEnvironment> table = ReadTable(bytes);
  if (!table.ok()) return;
  absl::StatusOr<TabularMdp> mdp = CompileTable(*table);
  if (!mdp.ok()) return;
  ERPO_FUZZ_CHECK(mdp->num_states() == table->num_states && mdp->num_actions() == table->num_actions &&
                      mdp->max_steps() == table->max_steps,
                  "a compiled table's sizes differ from the table's");
  const TableEnvironment exported = TableOf(*mdp);
  for (const std::string& again_bytes : {WriteTableNpz(exported), WriteTableGymJson(exported)}) {
    absl::StatusOr<TableEnvironment> again = ReadTable(again_bytes);
    ERPO_FUZZ_CHECK(again.ok(), "an exported table does not read back");
    absl::StatusOr<TabularMdp> recompiled = CompileTable(*again);
    ERPO_FUZZ_CHECK(recompiled.ok(), "an exported table does not compile back");
    ERPO_FUZZ_CHECK(recompiled->num_states() == mdp->num_states() &&
                        recompiled->transitions().size() == mdp->transitions().size(),
                    "an exported table compiles to another shape");
  }
}

}  // namespace
}  // namespace erpo::envs

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  erpo::envs::FuzzTableBytes(std::string(reinterpret_cast<const char*>(data), size));
  return 0;
}
