#include "envs/catalogue.h"

#include <cstdlib>
#include <iostream>
#include <map>
#include <memory>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "base/status_macros.h"
#include "envs/environment.h"

namespace erpo::envs {

namespace internal {
// Generated at build time from envs/catalogue/ by cmake/embed_files.cmake.
struct EmbeddedFile {
  const char* path;
  const unsigned char* data;
  unsigned long size;
};
extern const EmbeddedFile kCatalogueFiles[];
extern const unsigned long kNumCatalogueFiles;
}  // namespace internal

namespace {

absl::string_view EmbeddedText(absl::string_view path) {
  for (unsigned long i = 0; i < internal::kNumCatalogueFiles; ++i) {
    const internal::EmbeddedFile& f = internal::kCatalogueFiles[i];
    if (path == f.path) return {reinterpret_cast<const char*>(f.data), f.size};
  }
  return {};
}

absl::StatusOr<std::vector<CatalogueEntry>> LoadCatalogue() {
  std::vector<CatalogueEntry> entries;
  const absl::string_view index = EmbeddedText("INDEX");
  if (index.empty()) return absl::InternalError("catalogue INDEX is missing");
  for (absl::string_view line : absl::StrSplit(index, '\n')) {
    if (const size_t hash = line.find('#'); hash != absl::string_view::npos) line = line.substr(0, hash);
    line = absl::StripAsciiWhitespace(line);
    if (line.empty()) continue;
    const std::string path = absl::StrCat(line, ".env");
    const absl::string_view text = EmbeddedText(path);
    if (text.empty()) return absl::InternalError(absl::StrCat("catalogue file ", path, " is missing"));
    auto spec = ParseEnvironmentSpec(text);
    if (!spec.ok()) {
      return absl::InternalError(absl::StrCat("catalogue file ", path, ": ", spec.status().message()));
    }
    entries.push_back(CatalogueEntry{std::string(line), *std::move(spec)});
  }
  return entries;
}

}  // namespace

const std::vector<CatalogueEntry>& BuiltinCatalogue() {
  static const std::vector<CatalogueEntry>* const catalogue = [] {
    auto loaded = LoadCatalogue();
    if (!loaded.ok()) {  // programmer error: the shipped data is checked by catalogue_test
      std::cerr << "erpo: broken built-in catalogue: " << loaded.status() << "\n";
      std::abort();
    }
    return new std::vector<CatalogueEntry>(*std::move(loaded));
  }();
  return *catalogue;
}

absl::StatusOr<const CatalogueEntry*> FindCatalogueEntry(absl::string_view name) {
  const auto& catalogue = BuiltinCatalogue();
  std::vector<absl::string_view> names;
  for (const CatalogueEntry& entry : catalogue) {
    if (entry.name == name) return &entry;
    names.push_back(entry.name);
  }
  return absl::NotFoundError(absl::StrCat("no environment named '", name,
                                          "' in the catalogue; names: ", absl::StrJoin(names, ", ")));
}

absl::StatusOr<std::vector<LevelSummary>> SummarizeLevels(const std::vector<CatalogueEntry>& entries,
                                                          const OracleOptions& options) {
  struct Built {
    std::unique_ptr<Environment> env;
    absl::StatusOr<OptimalSolution> solution = absl::UnknownError("not solved");
  };
  std::map<std::string, Built> built;
  for (const CatalogueEntry& entry : entries) {
    auto env = BuildEnvironment(entry.spec);
    if (!env.ok()) {
      return absl::Status(env.status().code(), absl::StrCat(entry.name, ": ", env.status().message()));
    }
    Built& b = built[entry.name];
    b.env = std::make_unique<Environment>(*std::move(env));
    b.solution = SolveOptimal(b.env->mdp, options);
  }
  std::vector<LevelSummary> summaries;
  for (const CatalogueEntry& entry : entries) {
    const Built& level = built.at(entry.name);
    const TabularMdp& mdp = level.env->mdp;
    LevelSummary summary;
    summary.name = entry.name;
    summary.family = std::string(FamilyName(entry.spec.family));
    summary.description = entry.spec.description;
    summary.base = entry.spec.base;
    summary.states = mdp.num_states();
    summary.actions = mdp.num_actions();
    summary.max_steps = mdp.max_steps();
    if (level.solution.ok()) {
      summary.optimal_return = level.solution->optimal_return;
      // A stochastic policy needs the induction, which may be over the limit where the
      // shortest-path optimum was not.
      auto uniform = ExpectedReturn(mdp, PolicyTable::Uniform(mdp.num_states(), mdp.num_actions()), options);
      if (uniform.ok()) {
        summary.uniform_policy_return = *uniform;
      } else if (absl::IsResourceExhausted(uniform.status())) {
        summary.oracle_note = absl::StrCat("uniform policy not evaluated: ", uniform.status().message());
      } else {
        return uniform.status();
      }
    } else {
      summary.oracle_note = std::string(level.solution.status().message());
    }
    const auto base_it = entry.spec.base.empty() ? built.end() : built.find(entry.spec.base);
    if (base_it != built.end()) {
      ERPO_ASSIGN_OR_RETURN(summary.shift, MeasureShift(base_it->second.env->mdp, mdp));
      if (base_it->second.solution.ok() && level.solution.ok()) {
        ERPO_ASSIGN_OR_RETURN(
            summary.base_policy_return,
            ExpectedReturn(mdp, base_it->second.solution->greedy_actions, options));
      }
    } else if (level.solution.ok()) {
      // A base map: its own greedy optimum, to show how close a stationary policy gets.
      ERPO_ASSIGN_OR_RETURN(summary.base_policy_return,
                            ExpectedReturn(mdp, level.solution->greedy_actions, options));
    }
    summaries.push_back(std::move(summary));
  }
  return summaries;
}

}  // namespace erpo::envs
