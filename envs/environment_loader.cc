#include "envs/environment_loader.h"

#include <fstream>
#include <memory>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "envs/table_environment.h"

namespace erpo::envs {
namespace {

// NUL bytes or many control characters in the first KiB: not a spec text.
bool LooksBinary(absl::string_view bytes) {
  int control = 0;
  const absl::string_view head = bytes.substr(0, 1024);
  for (const char c : head) {
    const auto u = static_cast<unsigned char>(c);
    if (u == 0) return true;
    control += u < 0x20 && c != '\n' && c != '\r' && c != '\t';
  }
  return control * 10 > static_cast<int>(head.size());
}

}  // namespace

absl::StatusOr<envs::CatalogueEntry> LoadEnvironmentEntry(const std::string& name_or_file, std::string* file_bytes) {
  if (auto entry = envs::FindCatalogueEntry(name_or_file); entry.ok()) return **entry;
  std::ifstream in(name_or_file, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat(
        "'", name_or_file, "' is neither a catalogue name (see erpo envs) nor a readable file"));
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  std::string local;
  std::string& bytes = file_bytes != nullptr ? *file_bytes : local;
  bytes = buffer.str();
  if (DetectTableFormat(bytes)) {
    auto table = ReadTable(bytes);
    if (!table.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(name_or_file, ": ", table.status().message()));
    }
    EnvironmentSpec spec;
    spec.family = Family::kTable;
    spec.description = absl::StrCat("table from ", name_or_file);
    spec.table = std::make_shared<const TableEnvironment>(*std::move(table));
    return envs::CatalogueEntry{name_or_file, std::move(spec)};
  }
  if (LooksBinary(bytes)) {
    // Never quote the bytes: say what the file is not and what is accepted.
    return absl::InvalidArgumentError(absl::StrCat(
        name_or_file, ": a binary file that is not an .npz archive; an environment is a catalogue name, a spec "
                      "text file (.env), an .npz table or Gymnasium's P as JSON (docs/ENVIRONMENTS.md)"));
  }
  auto spec = envs::ParseEnvironmentSpec(bytes);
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
