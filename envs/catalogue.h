#ifndef ERPO_ENVS_CATALOGUE_H_
#define ERPO_ENVS_CATALOGUE_H_

#include <optional>
#include <string>
#include "absl/strings/string_view.h"
#include <vector>

#include "absl/status/statusor.h"
#include "envs/environment_spec.h"
#include "envs/oracle.h"
#include "envs/shift_metrics.h"

namespace erpo::envs {

// A named environment shipped with erpo (envs/catalogue/<name>.env, compiled into the library
// so every process, on any machine, has the same catalogue).
struct CatalogueEntry {
  std::string name;  // e.g. "frozenlake/level3", "gridworld/100x100-base"
  EnvironmentSpec spec;
};

// The shipped catalogue in display order (envs/catalogue/INDEX). The shipped files are checked
// by a test; a malformed one is a build defect and aborts with the file's error.
const std::vector<CatalogueEntry>& BuiltinCatalogue();

// The entry named `name`, or NotFound listing the names there are.
absl::StatusOr<const CatalogueEntry*> FindCatalogueEntry(absl::string_view name);

// What `erpo envs` shows for one level.
struct LevelSummary {
  std::string name;
  std::string family;
  std::string description;
  std::string base;  // empty for base maps
  int states = 0;
  int actions = 0;
  int max_steps = 0;
  std::optional<ShiftDistance> shift;            // against `base`
  std::optional<double> optimal_return;          // eta* from the oracle
  std::optional<double> base_policy_return;      // exact return here of the base's greedy optimum
  std::optional<double> uniform_policy_return;   // exact return of the uniform random policy
  std::string oracle_note;                       // why the oracle was skipped, if it was
};

// Builds each entry (and its base) once, measures the shift and runs the oracle where
// `options` allows. Entries whose base is not among `entries` are measured without one.
absl::StatusOr<std::vector<LevelSummary>> SummarizeLevels(const std::vector<CatalogueEntry>& entries,
                                                          const OracleOptions& options = {});

}  // namespace erpo::envs

#endif  // ERPO_ENVS_CATALOGUE_H_
