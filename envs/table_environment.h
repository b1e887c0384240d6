#ifndef ERPO_ENVS_TABLE_ENVIRONMENT_H_
#define ERPO_ENVS_TABLE_ENVIRONMENT_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "envs/tabular_mdp.h"

namespace erpo::envs {

// A tabular MDP given as a table by the user (docs/ENVIRONMENTS.md, "Your own MDP"): for each
// (state, action) pair p = s * A + a, outcomes [offsets[p], offsets[p + 1]) of the flat
// arrays; a start distribution; a step cap. The reward of an outcome taken as the episode's
// t-th step (t = 1 first) is reward + reward_per_step * t. As read, before CompileTable checks
// it. Plain value type.
struct TableEnvironment {
  int64_t num_states = 0;
  int64_t num_actions = 0;
  int64_t max_steps = 0;
  std::vector<int64_t> offsets;          // S * A + 1
  std::vector<int64_t> next_state;       // N
  std::vector<double> probability;       // N
  std::vector<double> reward;            // N
  std::vector<double> reward_per_step;   // N, or empty (all 0)
  std::vector<uint8_t> terminal;         // N; the episode ends after the outcome
  std::vector<double> start;             // S
  std::vector<std::string> state_names;  // S, or empty
  std::vector<std::string> action_names; // A, or empty
};

// Limits, with the reason for each (docs/ENVIRONMENTS.md repeats them).
inline constexpr int64_t kMaxTableStates = int64_t{1} << 24;    // 16.7 M: GridWorld's largest
inline constexpr int64_t kMaxTableActions = 1024;
inline constexpr int64_t kMaxTablePairs = int64_t{1} << 26;     // 67 M policy entries
inline constexpr int64_t kMaxTableOutcomes = int64_t{1} << 27;  // 134 M: 2.7 GB compiled
inline constexpr int64_t kMaxTableSteps = 1'000'000;            // as a spec's max_steps
inline constexpr int64_t kMaxTableFileBytes = int64_t{1} << 30; // 1 GiB, the upload limit
// Each pair's probabilities (and the start distribution) must sum to 1 within this.
inline constexpr double kTableProbabilityTolerance = 1e-9;

enum class TableFormat { kNpz, kGymJson };

// The form the bytes are in, from their first bytes: a zip archive is an .npz, a JSON object
// ('{' after blanks) Gymnasium's P as JSON. nullopt for anything else.
std::optional<TableFormat> DetectTableFormat(absl::string_view bytes);

// Readers. Errors name the array or JSON field and the index, and say what is allowed.
absl::StatusOr<TableEnvironment> ReadTableNpz(absl::string_view bytes);
absl::StatusOr<TableEnvironment> ReadTableGymJson(absl::string_view text);
// Either form, told apart by DetectTableFormat.
absl::StatusOr<TableEnvironment> ReadTable(absl::string_view bytes);

// Checks everything (sizes and limits, offsets, probabilities that sum to 1 within
// kTableProbabilityTolerance, next states in range, finite rewards, the start distribution)
// and compiles. A state every action of which is one certain, terminal, reward-0 self-loop
// (Gymnasium's holes and goals) is dead: shift metrics skip it and no episode may start there.
// Outcomes of probability 0 are dropped.
absl::StatusOr<TabularMdp> CompileTable(const TableEnvironment& table);

// The table of a compiled MDP (the pairs' outcomes in their stored order), for export: the
// table compiles back to the same MDP bit for bit.
TableEnvironment TableOf(const TabularMdp& mdp);

// Writers: an .npz that np.load reads (stored members, fixed timestamps: the same table gives
// the same bytes), and Gymnasium's P as JSON (a 5th outcome element only where
// reward_per_step is not 0).
std::string WriteTableNpz(const TableEnvironment& table);
std::string WriteTableGymJson(const TableEnvironment& table);

}  // namespace erpo::envs

#endif  // ERPO_ENVS_TABLE_ENVIRONMENT_H_
