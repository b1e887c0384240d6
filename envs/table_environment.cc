#include "envs/table_environment.h"

#include <cmath>
#include <map>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "base/npy.h"
#include "base/status_macros.h"
#include "base/zip_archive.h"
#include "nlohmann/json.hpp"

namespace erpo::envs {
namespace {

using nlohmann::json;

absl::Status Invalid(absl::string_view what) { return absl::InvalidArgumentError(std::string(what)); }

// ---- .npz --------------------------------------------------------------------------------

constexpr const char* kNpzArrays[] = {"offsets",         "next_state", "probability", "reward",
                                      "terminal",        "start",      "max_steps",   "reward_per_step",
                                      "state_names",     "action_names"};

absl::Status ArrayError(absl::string_view name, const absl::Status& status) {
  return Invalid(absl::StrCat("array '", name, "': ", status.message()));
}

absl::Status CheckOneDimensional(absl::string_view name, const base::NpyArray& array) {
  if (array.shape.size() == 1) return absl::OkStatus();
  std::vector<std::string> dims;
  for (const int64_t d : array.shape) dims.push_back(absl::StrCat(d));
  return Invalid(absl::StrCat("array '", name, "' has shape (", absl::StrJoin(dims, ", "),
                              "); it must be 1-D"));
}

// ---- Gymnasium P as JSON -----------------------------------------------------------------

// The entries of a JSON object with keys "0" .. "n-1" (what json.dump writes for int keys), or
// of an array, in index order. `where` names it in errors.
absl::StatusOr<std::vector<const json*>> IndexedEntries(const json& node, absl::string_view where) {
  std::vector<const json*> out;
  if (node.is_array()) {
    for (const json& e : node) out.push_back(&e);
    return out;
  }
  if (!node.is_object()) return Invalid(absl::StrCat(where, " must be an object keyed 0, 1, ... or an array"));
  out.assign(node.size(), nullptr);
  for (auto it = node.begin(); it != node.end(); ++it) {
    int64_t index = -1;
    if (!absl::SimpleAtoi(it.key(), &index) || index < 0 || index >= static_cast<int64_t>(node.size()) ||
        out[static_cast<size_t>(index)] != nullptr) {
      return Invalid(absl::StrCat(where, " has key \"", it.key(), "\"; its keys must be 0 to ", node.size() - 1,
                                  ", each once"));
    }
    out[static_cast<size_t>(index)] = &it.value();
  }
  return out;
}

absl::StatusOr<std::vector<std::string>> Names(const json& root, const char* key) {
  std::vector<std::string> names;
  if (!root.contains(key)) return names;
  const json& node = root[key];
  if (!node.is_array()) return Invalid(absl::StrCat("\"", key, "\" must be an array of strings"));
  for (size_t i = 0; i < node.size(); ++i) {
    if (!node[i].is_string()) return Invalid(absl::StrCat("\"", key, "\"[", i, "] is not a string"));
    names.push_back(node[i].get<std::string>());
  }
  return names;
}

// A JSON number as a double; bools count as 0/1. `where` names it in errors.
absl::StatusOr<double> Number(const json& node, const std::string& where) {
  if (node.is_number()) return node.get<double>();
  if (node.is_boolean()) return node.get<bool>() ? 1.0 : 0.0;
  return Invalid(absl::StrCat(where, " must be a number"));
}

std::string PairName(int64_t pair, int64_t num_actions) {
  return absl::StrCat("state ", pair / num_actions, " action ", pair % num_actions);
}

bool DeadState(const TableEnvironment& t, int64_t s) {
  for (int64_t a = 0; a < t.num_actions; ++a) {
    const int64_t p = s * t.num_actions + a;
    const int64_t o = t.offsets[p];
    if (t.offsets[p + 1] - o != 1 || t.probability[o] != 1.0 || t.next_state[o] != s || t.terminal[o] == 0 ||
        t.reward[o] != 0.0 || (!t.reward_per_step.empty() && t.reward_per_step[o] != 0.0)) {
      return false;
    }
  }
  return true;
}

}  // namespace

std::optional<TableFormat> DetectTableFormat(absl::string_view bytes) {
  if (base::LooksLikeZip(bytes)) return TableFormat::kNpz;
  for (const char c : bytes.substr(0, 4096)) {
    if (c == ' ' || c == '\t' || c == '\n' || c == '\r') continue;
    if (c == '{') return TableFormat::kGymJson;
    break;
  }
  return std::nullopt;
}

absl::StatusOr<TableEnvironment> ReadTableNpz(absl::string_view bytes) {
  if (static_cast<int64_t>(bytes.size()) > kMaxTableFileBytes) {
    return Invalid(absl::StrCat("the file has ", bytes.size(), " bytes; a table file is at most ", kMaxTableFileBytes));
  }
  ERPO_ASSIGN_OR_RETURN(std::vector<base::ZipMember> members, base::ReadZipArchive(bytes, kMaxTableFileBytes));
  std::map<std::string, base::NpyArray> arrays;
  for (base::ZipMember& m : members) {
    std::string name = m.name;
    if (name.size() > 4 && name.substr(name.size() - 4) == ".npy") name.resize(name.size() - 4);
    bool known = false;
    for (const char* k : kNpzArrays) known = known || name == k;
    if (!known) {
      return Invalid(absl::StrCat("unknown array '", name, "'; arrays: offsets, next_state, probability, reward, "
                                  "terminal, start, max_steps, and optionally reward_per_step, state_names, "
                                  "action_names"));
    }
    auto array = base::ParseNpy(m.data);
    if (!array.ok()) return ArrayError(name, array.status());
    arrays[name] = *std::move(array);
  }
  for (const char* required : {"offsets", "next_state", "probability", "reward", "terminal", "start", "max_steps"}) {
    if (!arrays.contains(required)) return Invalid(absl::StrCat("the .npz has no array '", required, "'"));
  }
  TableEnvironment t;
  auto ints = [&](const char* name, std::vector<int64_t>* out) -> absl::Status {
    ERPO_RETURN_IF_ERROR(CheckOneDimensional(name, arrays[name]));
    auto v = base::NpyToInts(arrays[name]);
    if (!v.ok()) return ArrayError(name, v.status());
    *out = *std::move(v);
    return absl::OkStatus();
  };
  auto doubles = [&](const char* name, std::vector<double>* out) -> absl::Status {
    ERPO_RETURN_IF_ERROR(CheckOneDimensional(name, arrays[name]));
    auto v = base::NpyToDoubles(arrays[name]);
    if (!v.ok()) return ArrayError(name, v.status());
    *out = *std::move(v);
    return absl::OkStatus();
  };
  ERPO_RETURN_IF_ERROR(ints("offsets", &t.offsets));
  ERPO_RETURN_IF_ERROR(ints("next_state", &t.next_state));
  ERPO_RETURN_IF_ERROR(doubles("probability", &t.probability));
  ERPO_RETURN_IF_ERROR(doubles("reward", &t.reward));
  ERPO_RETURN_IF_ERROR(doubles("start", &t.start));
  std::vector<int64_t> terminal;
  ERPO_RETURN_IF_ERROR(ints("terminal", &terminal));
  t.terminal.resize(terminal.size());
  for (size_t i = 0; i < terminal.size(); ++i) {
    if (terminal[i] != 0 && terminal[i] != 1) {
      return Invalid(absl::StrCat("terminal[", i, "] = ", terminal[i], "; it must be 0 or 1 (or a bool array)"));
    }
    t.terminal[i] = static_cast<uint8_t>(terminal[i]);
  }
  if (arrays.contains("reward_per_step")) ERPO_RETURN_IF_ERROR(doubles("reward_per_step", &t.reward_per_step));
  const base::NpyArray& cap = arrays["max_steps"];
  if (cap.size() != 1 || cap.shape.size() > 1) return Invalid("array 'max_steps' must hold one integer (0-d or shape (1,))");
  auto cap_value = base::NpyToInts(cap);
  if (!cap_value.ok()) return ArrayError("max_steps", cap_value.status());
  t.max_steps = (*cap_value)[0];
  for (const char* key : {"state_names", "action_names"}) {
    if (!arrays.contains(key)) continue;
    ERPO_RETURN_IF_ERROR(CheckOneDimensional(key, arrays[key]));
    auto names = base::NpyToStrings(arrays[key]);
    if (!names.ok()) return ArrayError(key, names.status());
    (std::string(key) == "state_names" ? t.state_names : t.action_names) = *std::move(names);
  }
  t.num_states = static_cast<int64_t>(t.start.size());
  if (t.num_states < 1) return Invalid("array 'start' is empty; it gives the start probability of every state");
  if (t.offsets.empty() || (static_cast<int64_t>(t.offsets.size()) - 1) % t.num_states != 0) {
    return Invalid(absl::StrCat("array 'offsets' has ", t.offsets.size(), " entries; it must have S * A + 1 with S = ",
                                t.num_states, " states (the length of 'start')"));
  }
  t.num_actions = (static_cast<int64_t>(t.offsets.size()) - 1) / t.num_states;
  return t;
}

absl::StatusOr<TableEnvironment> ReadTableGymJson(absl::string_view text) {
  if (static_cast<int64_t>(text.size()) > kMaxTableFileBytes) {
    return Invalid(absl::StrCat("the file has ", text.size(), " bytes; a table file is at most ", kMaxTableFileBytes));
  }
  json root = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) return Invalid("not valid JSON");
  if (!root.is_object()) return Invalid("the JSON must be an object with \"P\", \"isd\" and \"max_steps\"");
  for (auto it = root.begin(); it != root.end(); ++it) {
    const std::string& k = it.key();
    if (k != "P" && k != "isd" && k != "initial_state_distrib" && k != "max_steps" && k != "state_names" &&
        k != "action_names") {
      return Invalid(absl::StrCat("unknown field \"", k, "\"; fields: P, isd (or initial_state_distrib), max_steps, "
                                  "and optionally state_names, action_names"));
    }
  }
  if (!root.contains("P")) return Invalid("field \"P\" is missing: Gymnasium's env.unwrapped.P");
  const char* isd_key = root.contains("isd") ? "isd" : "initial_state_distrib";
  if (!root.contains(isd_key)) {
    return Invalid("field \"isd\" is missing: the start distribution, Gymnasium's initial_state_distrib");
  }
  if (!root.contains("max_steps")) {
    return Invalid("field \"max_steps\" is missing: the step cap, as Gymnasium's TimeLimit max_episode_steps");
  }
  TableEnvironment t;
  const json& cap = root["max_steps"];
  if (!cap.is_number_integer()) return Invalid("field \"max_steps\" must be an integer");
  t.max_steps = cap.get<int64_t>();
  ERPO_ASSIGN_OR_RETURN(std::vector<const json*> states, IndexedEntries(root["P"], "\"P\""));
  t.num_states = static_cast<int64_t>(states.size());
  if (t.num_states < 1) return Invalid("\"P\" has no state");
  if (t.num_states > kMaxTableStates) {
    return Invalid(absl::StrCat("\"P\" has ", t.num_states, " states; at most ", kMaxTableStates));
  }
  t.offsets.push_back(0);
  for (int64_t s = 0; s < t.num_states; ++s) {
    const std::string where = absl::StrCat("\"P\"[", s, "]");
    ERPO_ASSIGN_OR_RETURN(std::vector<const json*> actions, IndexedEntries(*states[s], where));
    if (s == 0) {
      t.num_actions = static_cast<int64_t>(actions.size());
      if (t.num_actions < 1) return Invalid(absl::StrCat(where, " has no action; every state needs the same actions"));
    } else if (static_cast<int64_t>(actions.size()) != t.num_actions) {
      return Invalid(absl::StrCat(where, " has ", actions.size(), " actions and \"P\"[0] ", t.num_actions,
                                  "; every state needs the same actions"));
    }
    for (int64_t a = 0; a < t.num_actions; ++a) {
      const json& outcomes = *actions[a];
      const std::string pair_where = absl::StrCat(where, "[", a, "]");
      if (!outcomes.is_array()) return Invalid(absl::StrCat(pair_where, " must be a list of outcomes"));
      for (size_t o = 0; o < outcomes.size(); ++o) {
        const json& e = outcomes[o];
        const std::string at = absl::StrCat(pair_where, "[", o, "]");
        if (!e.is_array() || (e.size() != 4 && e.size() != 5)) {
          return Invalid(absl::StrCat(at, " must be [probability, next_state, reward, done] "
                                          "(optionally a 5th element, reward_per_step)"));
        }
        ERPO_ASSIGN_OR_RETURN(const double p, Number(e[0], at + " probability"));
        if (!e[1].is_number_integer()) return Invalid(absl::StrCat(at, " next_state must be an integer"));
        ERPO_ASSIGN_OR_RETURN(const double r, Number(e[2], at + " reward"));
        if (!e[3].is_boolean() && !(e[3].is_number_integer() && (e[3] == 0 || e[3] == 1))) {
          return Invalid(absl::StrCat(at, " done must be true/false (or 0/1)"));
        }
        t.probability.push_back(p);
        t.next_state.push_back(e[1].get<int64_t>());
        t.reward.push_back(r);
        t.terminal.push_back(e[3].is_boolean() ? e[3].get<bool>() : e[3].get<int>() != 0);
        if (e.size() == 5) {
          ERPO_ASSIGN_OR_RETURN(const double d, Number(e[4], at + " reward_per_step"));
          t.reward_per_step.resize(t.reward.size() - 1, 0.0);
          t.reward_per_step.push_back(d);
        }
        if (static_cast<int64_t>(t.probability.size()) > kMaxTableOutcomes) {
          return Invalid(absl::StrCat("more than ", kMaxTableOutcomes, " outcomes in all"));
        }
      }
      t.offsets.push_back(static_cast<int64_t>(t.probability.size()));
    }
  }
  if (!t.reward_per_step.empty()) t.reward_per_step.resize(t.reward.size(), 0.0);
  const json& isd = root[isd_key];
  if (!isd.is_array()) return Invalid(absl::StrCat("field \"", isd_key, "\" must be an array of probabilities"));
  for (size_t i = 0; i < isd.size(); ++i) {
    ERPO_ASSIGN_OR_RETURN(const double p, Number(isd[i], absl::StrCat("\"", isd_key, "\"[", i, "]")));
    t.start.push_back(p);
  }
  ERPO_ASSIGN_OR_RETURN(t.state_names, Names(root, "state_names"));
  ERPO_ASSIGN_OR_RETURN(t.action_names, Names(root, "action_names"));
  return t;
}

absl::StatusOr<TableEnvironment> ReadTable(absl::string_view bytes) {
  const auto format = DetectTableFormat(bytes);
  if (!format) return Invalid("neither an .npz archive nor a JSON object (Gymnasium's P)");
  return *format == TableFormat::kNpz ? ReadTableNpz(bytes) : ReadTableGymJson(bytes);
}

absl::StatusOr<TabularMdp> CompileTable(const TableEnvironment& t) {
  const int64_t S = t.num_states;
  const int64_t A = t.num_actions;
  if (S < 1 || S > kMaxTableStates) {
    return Invalid(absl::StrCat("the table has ", S, " states; it needs 1 to ", kMaxTableStates));
  }
  if (A < 1 || A > kMaxTableActions) {
    return Invalid(absl::StrCat("the table has ", A, " actions; it needs 1 to ", kMaxTableActions));
  }
  if (S * A > kMaxTablePairs) {
    return Invalid(absl::StrCat("the table has ", S * A, " (state, action) pairs; at most ", kMaxTablePairs));
  }
  if (t.max_steps < 1 || t.max_steps > kMaxTableSteps) {
    return Invalid(absl::StrCat("max_steps is ", t.max_steps, "; it must be 1 to ", kMaxTableSteps));
  }
  if (static_cast<int64_t>(t.offsets.size()) != S * A + 1) {
    return Invalid(absl::StrCat("offsets has ", t.offsets.size(), " entries; S * A + 1 = ", S * A + 1));
  }
  if (t.offsets[0] != 0) return Invalid(absl::StrCat("offsets[0] is ", t.offsets[0], "; it must be 0"));
  const int64_t N = static_cast<int64_t>(t.next_state.size());
  if (N > kMaxTableOutcomes) return Invalid(absl::StrCat("the table has ", N, " outcomes; at most ", kMaxTableOutcomes));
  for (const auto& [name, size] : {std::pair<const char*, size_t>{"probability", t.probability.size()},
                                   {"reward", t.reward.size()},
                                   {"terminal", t.terminal.size()}}) {
    if (static_cast<int64_t>(size) != N) {
      return Invalid(absl::StrCat(name, " has ", size, " entries and next_state ", N, "; one each per outcome"));
    }
  }
  if (!t.reward_per_step.empty() && static_cast<int64_t>(t.reward_per_step.size()) != N) {
    return Invalid(absl::StrCat("reward_per_step has ", t.reward_per_step.size(), " entries and next_state ", N,
                                "; one each per outcome"));
  }
  if (t.offsets[S * A] != N) {
    return Invalid(absl::StrCat("offsets[", S * A, "] (the last) is ", t.offsets[S * A], "; it must be ", N,
                                ", the number of outcomes"));
  }
  if (static_cast<int64_t>(t.start.size()) != S) {
    return Invalid(absl::StrCat("start has ", t.start.size(), " entries; one per state (", S, ")"));
  }
  if (!t.state_names.empty() && static_cast<int64_t>(t.state_names.size()) != S) {
    return Invalid(absl::StrCat("state_names has ", t.state_names.size(), " names for ", S, " states"));
  }
  if (!t.action_names.empty() && static_cast<int64_t>(t.action_names.size()) != A) {
    return Invalid(absl::StrCat("action_names has ", t.action_names.size(), " names for ", A, " actions"));
  }
  for (int64_t p = 0; p < S * A; ++p) {
    if (t.offsets[p + 1] < t.offsets[p]) {
      return Invalid(absl::StrCat("offsets[", p + 1, "] = ", t.offsets[p + 1], " is below offsets[", p, "] = ",
                                  t.offsets[p], "; offsets must not decrease"));
    }
  }
  for (int64_t p = 0; p < S * A; ++p) {
    if (t.offsets[p + 1] == t.offsets[p]) {
      return Invalid(absl::StrCat(PairName(p, A), " (pair ", p, ") has no outcome; every action of every state "
                                  "needs at least one (a terminal self-loop for an action that ends the episode)"));
    }
    double sum = 0.0;
    for (int64_t o = t.offsets[p]; o < t.offsets[p + 1]; ++o) {
      const double prob = t.probability[o];
      if (std::isnan(prob) || prob < 0.0 || std::isinf(prob)) {
        return Invalid(absl::StrCat("probability[", o, "] (", PairName(p, A), ") is ", prob,
                                    "; probabilities are finite and not negative"));
      }
      if (t.next_state[o] < 0 || t.next_state[o] >= S) {
        return Invalid(absl::StrCat("next_state[", o, "] (", PairName(p, A), ") is ", t.next_state[o],
                                    "; states are 0 to ", S - 1));
      }
      if (!std::isfinite(t.reward[o])) {
        return Invalid(absl::StrCat("reward[", o, "] (", PairName(p, A), ") is ", t.reward[o], "; rewards are finite"));
      }
      if (!t.reward_per_step.empty() && !std::isfinite(t.reward_per_step[o])) {
        return Invalid(absl::StrCat("reward_per_step[", o, "] (", PairName(p, A), ") is not finite"));
      }
      sum += prob;
    }
    if (std::abs(sum - 1.0) > kTableProbabilityTolerance) {
      return Invalid(absl::StrCat(PairName(p, A), ": its probabilities (outcomes ", t.offsets[p], " to ",
                                  t.offsets[p + 1] - 1, ") sum to ", absl::StrFormat("%.12g", sum),
                                  "; they must sum to 1 within ", kTableProbabilityTolerance));
    }
  }
  double start_sum = 0.0;
  for (int64_t s = 0; s < S; ++s) {
    const double p = t.start[s];
    if (std::isnan(p) || p < 0.0 || std::isinf(p)) {
      return Invalid(absl::StrCat("start[", s, "] is ", p, "; probabilities are finite and not negative"));
    }
    start_sum += p;
  }
  if (start_sum == 0.0) return Invalid("start is all zeros: no state to start from");
  if (std::abs(start_sum - 1.0) > kTableProbabilityTolerance) {
    return Invalid(absl::StrCat("start sums to ", absl::StrFormat("%.12g", start_sum), "; it must sum to 1 within ",
                                kTableProbabilityTolerance));
  }

  MdpBuilder builder(static_cast<int>(S), static_cast<int>(A), static_cast<int>(t.max_steps));
  std::vector<uint8_t> dead(static_cast<size_t>(S), 0);
  for (int64_t s = 0; s < S; ++s) {
    if (DeadState(t, s)) {
      dead[s] = 1;
      builder.AddDeadState(static_cast<int>(s));
      continue;
    }
    for (int64_t a = 0; a < A; ++a) {
      const int64_t p = s * A + a;
      for (int64_t o = t.offsets[p]; o < t.offsets[p + 1]; ++o) {
        if (t.probability[o] == 0.0) continue;
        builder.AddOutcome(static_cast<int>(s), static_cast<int>(a), t.probability[o],
                           static_cast<int>(t.next_state[o]),
                           RewardTerm{t.reward[o], t.reward_per_step.empty() ? 0.0 : t.reward_per_step[o]},
                           t.terminal[o] != 0);
      }
    }
  }
  for (int64_t s = 0; s < S; ++s) {
    if (t.start[s] == 0.0) continue;
    if (dead[s]) {
      return Invalid(absl::StrCat("start[", s, "] = ", t.start[s], " but every action of state ", s,
                                  " ends the episode at once with reward 0 (a hole or goal): no episode can "
                                  "start there"));
    }
    builder.AddStart(static_cast<int>(s), t.start[s]);
  }
  auto mdp = std::move(builder).Build();
  if (!mdp.ok()) return Invalid(absl::StrCat("the table does not compile: ", mdp.status().message()));
  return mdp;
}

TableEnvironment TableOf(const TabularMdp& mdp) {
  TableEnvironment t;
  t.num_states = mdp.num_states();
  t.num_actions = mdp.num_actions();
  t.max_steps = mdp.max_steps();
  t.offsets.reserve(static_cast<size_t>(mdp.num_pairs()) + 1);
  t.offsets.push_back(0);
  const auto terms = mdp.reward_terms();
  bool per_step = false;
  for (const RewardTerm& term : terms) per_step = per_step || term.per_step != 0.0;
  for (int p = 0; p < mdp.num_pairs(); ++p) {
    for (uint32_t o = mdp.outcome_begin(p); o < mdp.outcome_end(p); ++o) {
      const Transition& e = mdp.transitions()[o];
      t.next_state.push_back(e.next_state);
      t.probability.push_back(mdp.probability(o));
      t.reward.push_back(terms[e.reward_id].constant);
      if (per_step) t.reward_per_step.push_back(terms[e.reward_id].per_step);
      t.terminal.push_back(e.terminal);
    }
    t.offsets.push_back(static_cast<int64_t>(t.next_state.size()));
  }
  t.start.assign(static_cast<size_t>(mdp.num_states()), 0.0);
  for (size_t i = 0; i < mdp.start_states().size(); ++i) t.start[mdp.start_states()[i]] += mdp.start_probabilities()[i];
  return t;
}

std::string WriteTableNpz(const TableEnvironment& t) {
  std::vector<base::ZipMember> members;
  auto add = [&](const char* name, const base::NpyArray& array) {
    members.push_back(base::ZipMember{absl::StrCat(name, ".npy"), base::FormatNpy(array)});
  };
  const auto n = static_cast<int64_t>(t.next_state.size());
  add("offsets", base::NpyOfInts(t.offsets, {static_cast<int64_t>(t.offsets.size())}));
  add("next_state", base::NpyOfInts(t.next_state, {n}));
  add("probability", base::NpyOfDoubles(t.probability, {n}));
  add("reward", base::NpyOfDoubles(t.reward, {n}));
  if (!t.reward_per_step.empty()) add("reward_per_step", base::NpyOfDoubles(t.reward_per_step, {n}));
  add("terminal", base::NpyOfBools(t.terminal, {n}));
  add("start", base::NpyOfDoubles(t.start, {static_cast<int64_t>(t.start.size())}));
  add("max_steps", base::NpyOfInts({t.max_steps}, {}));
  if (!t.state_names.empty()) add("state_names", base::NpyOfStrings(t.state_names));
  if (!t.action_names.empty()) add("action_names", base::NpyOfStrings(t.action_names));
  return base::WriteZipArchive(members);
}

std::string WriteTableGymJson(const TableEnvironment& t) {
  // Written by hand rather than through a json tree: a 10^5-state table would take a GB there.
  std::string out = "{\"P\": {";
  for (int64_t s = 0; s < t.num_states; ++s) {
    absl::StrAppend(&out, s ? ",\n  " : "\n  ", "\"", s, "\": {");
    for (int64_t a = 0; a < t.num_actions; ++a) {
      absl::StrAppend(&out, a ? ", " : "", "\"", a, "\": [");
      const int64_t p = s * t.num_actions + a;
      for (int64_t o = t.offsets[p]; o < t.offsets[p + 1]; ++o) {
        absl::StrAppend(&out, o > t.offsets[p] ? ", " : "", "[", json(t.probability[o]).dump(), ", ", t.next_state[o],
                        ", ", json(t.reward[o]).dump(), ", ", t.terminal[o] ? "true" : "false");
        if (!t.reward_per_step.empty() && t.reward_per_step[o] != 0.0) {
          absl::StrAppend(&out, ", ", json(t.reward_per_step[o]).dump());
        }
        out += "]";
      }
      out += "]";
    }
    out += "}";
  }
  out += "\n},\n\"isd\": [";
  for (size_t s = 0; s < t.start.size(); ++s) absl::StrAppend(&out, s ? ", " : "", json(t.start[s]).dump());
  absl::StrAppend(&out, "],\n\"max_steps\": ", t.max_steps);
  if (!t.state_names.empty()) absl::StrAppend(&out, ",\n\"state_names\": ", json(t.state_names).dump());
  if (!t.action_names.empty()) absl::StrAppend(&out, ",\n\"action_names\": ", json(t.action_names).dump());
  out += "}\n";
  return out;
}

}  // namespace erpo::envs
