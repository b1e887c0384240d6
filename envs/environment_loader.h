#ifndef ERPO_ENVS_ENVIRONMENT_LOADER_H_
#define ERPO_ENVS_ENVIRONMENT_LOADER_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "envs/catalogue.h"
#include "envs/environment.h"

namespace erpo::envs {

// A catalogue name ("frozenlake/level3") or, failing that, the path of an environment spec
// file or of a table file (.npz or Gymnasium's P as JSON, told apart by content: family
// table). The entry's name is the catalogue name or the path. With `file_bytes`, a file's
// bytes go there (left empty for a catalogue name), so a caller that sends them reads once.
absl::StatusOr<envs::CatalogueEntry> LoadEnvironmentEntry(const std::string& name_or_file,
                                                          std::string* file_bytes = nullptr);

// LoadEnvironmentEntry then BuildEnvironment; errors are prefixed with the name.
absl::StatusOr<std::shared_ptr<const envs::Environment>> LoadEnvironment(const std::string& name_or_file);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_ENVIRONMENT_LOADER_H_
