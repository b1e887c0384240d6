#include "envs/environment_loader.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"

namespace erpo::envs {

absl::StatusOr<envs::CatalogueEntry> LoadEnvironmentEntry(const std::string& name_or_file) {
  if (auto entry = envs::FindCatalogueEntry(name_or_file); entry.ok()) return **entry;
  std::ifstream in(name_or_file, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(
        "'", name_or_file, "' is neither a catalogue name (see erpo envs) nor a readable file"));
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  auto spec = envs::ParseEnvironmentSpec(buffer.str());
  if (!spec.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(name_or_file, ": ", spec.status().message()));
  }
  return envs::CatalogueEntry{name_or_file, *std::move(spec)};
}

absl::StatusOr<std::shared_ptr<const envs::Environment>> LoadEnvironment(const std::string& name_or_file) {
  auto entry = LoadEnvironmentEntry(name_or_file);
  if (!entry.ok()) return entry.status();
  auto env = envs::BuildEnvironment(entry->spec);
  if (!env.ok()) {
    return absl::Status(env.status().code(), absl::StrCat(name_or_file, ": ", env.status().message()));
  }
  return std::make_shared<const envs::Environment>(*std::move(env));
}

}  // namespace erpo::envs
