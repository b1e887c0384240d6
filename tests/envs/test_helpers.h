#ifndef ERPO_TESTS_ENVS_TEST_HELPERS_H_
#define ERPO_TESTS_ENVS_TEST_HELPERS_H_

// Small helpers shared by the envs tests (and others): reading a pair's outcomes, matching
// them, building environments from spec text or the catalogue, comparing episode batches.

#include <map>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/tabular_mdp.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::envs {

// Readable failure messages for outcomes (found by ADL).
inline void PrintTo(const Outcome& o, std::ostream* os) {
  *os << "{p=" << o.probability << ", next=" << o.next_state << ", reward_id=" << o.reward_id
      << ", terminal=" << (o.terminal ? "true" : "false") << "}";
}

namespace testing_helpers {

// Gymnasium's Taxi map, restated here rather than taken from the library under test.
inline constexpr char kGymnasiumTaxiMap[] =
    "+---------+\n"
    "|R: | : :G|\n"
    "| : | : : |\n"
    "| : : : : |\n"
    "| | : | : |\n"
    "|Y| : |B: |\n"
    "+---------+\n";

inline std::vector<Outcome> OutcomesOf(const TabularMdp& mdp, int state, int action) {
  const auto span = mdp.outcomes(state, action);
  return std::vector<Outcome>(span.begin(), span.end());
}

// An outcome moving to `next_state` with `probability` (to 1e-12), ending the episode or not.
inline ::testing::Matcher<const Outcome&> IsOutcome(int next_state, double probability,
                                                    bool terminal) {
  using ::testing::AllOf;
  using ::testing::DoubleNear;
  using ::testing::Field;
  return AllOf(Field("next_state", &Outcome::next_state, next_state),
               Field("probability", &Outcome::probability, DoubleNear(probability, 1e-12)),
               Field("terminal", &Outcome::terminal, terminal));
}

// Parses spec text and builds it.
inline absl::StatusOr<Environment> BuildFromText(absl::string_view text) {
  auto spec = ParseEnvironmentSpec(text);
  if (!spec.ok()) return spec.status();
  return BuildEnvironment(*spec);
}

// The built catalogue environment `name`, built once per test process. Aborts the test (via
// ADD_FAILURE and a null return) when the name is missing or does not build.
inline const Environment* CatalogueEnvironment(const std::string& name) {
  static auto* cache = new std::map<std::string, std::unique_ptr<Environment>>();
  auto it = cache->find(name);
  if (it != cache->end()) return it->second.get();
  auto entry = FindCatalogueEntry(name);
  if (!entry.ok()) {
    ADD_FAILURE() << entry.status();
    return nullptr;
  }
  auto env = BuildEnvironment((*entry)->spec);
  if (!env.ok()) {
    ADD_FAILURE() << name << ": " << env.status();
    return nullptr;
  }
  auto& slot = (*cache)[name];
  slot = std::make_unique<Environment>(*std::move(env));
  return slot.get();
}

}  // namespace testing_helpers
}  // namespace erpo::envs

#endif  // ERPO_TESTS_ENVS_TEST_HELPERS_H_
