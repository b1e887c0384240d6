#include "client/envs_command.h"

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/policy_files.h"
#include "base/command_line.h"
#include "base/file_write.h"
#include "envs/table_environment.h"
#include "client/exit_codes.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/environment_loader.h"
#include "envs/oracle.h"
#include "nlohmann/json.hpp"

namespace erpo::client {
namespace {

const std::vector<base::FlagSpec>& EnvsFlags() {
  static const auto* flags = new std::vector<base::FlagSpec>{
      {"output", "text|json", "output format (default text)"},
      {"show", "NAME|FILE", "print one environment's spec and map text (a table: its sizes)"},
      {"file", "FILE", "summarise your own environment (spec, .npz or Gymnasium-P JSON file) instead of the catalogue"},
      {"export", "npz|gym-json|optimum",
       "with --show: write the environment as a table file (docs/ENVIRONMENTS.md), or its exact optimum's greedy "
       "policy (a policy file by --out's extension: .npy, .json, .csv), to --out"},
      {"out", "FILE", "with --export: the file to write"},
      {"base", "NAME|FILE", "with --file: the base (catalogue name or spec file) to compare with"},
      {"oracle-limit", "N",
       "skip the exact oracle when states x actions x steps x branching exceeds N (default 2e9)"},
      {"help", "", "show this help"},
  };
  return *flags;
}

// Generated maps up to 256 x 256 (65 KB) are printed, as comments, by --show.
constexpr int64_t kMaxCommentedMapCells = 256 * 256;

constexpr char kUsage[] =
    "erpo envs [--output text|json] [--show NAME|FILE [--export npz|gym-json|optimum --out FILE]]\n"
    "          [--file FILE [--base NAME|FILE]]";
constexpr char kSummary[] =
    "Lists the built-in environment catalogue: for each level its states, actions, step cap,\n"
    "total variation distance to its base (mean and max over (s,a)), the exact optimal expected\n"
    "return (oracle), and the exact return of the base's optimal policy on it. Offline.";

std::optional<double> BaseOptimality(const envs::LevelSummary& s) {
  if (!s.optimal_return || !s.base_policy_return || !envs::OptimalityDefined(*s.optimal_return)) return std::nullopt;
  return envs::Optimality(*s.base_policy_return, *s.optimal_return);
}

nlohmann::json ToJson(const envs::LevelSummary& s) {
  nlohmann::json j;
  j["name"] = s.name;
  j["family"] = s.family;
  j["description"] = s.description;
  j["base"] = s.base.empty() ? nlohmann::json(nullptr) : nlohmann::json(s.base);
  j["states"] = s.states;
  j["actions"] = s.actions;
  j["max_steps"] = s.max_steps;
  auto optional = [](const std::optional<double>& v) {
    return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
  };
  j["tv_mean"] = s.shift ? nlohmann::json(s.shift->mean_tv) : nlohmann::json(nullptr);
  j["tv_max"] = s.shift ? nlohmann::json(s.shift->max_tv) : nlohmann::json(nullptr);
  j["pairs_changed"] = s.shift ? nlohmann::json(s.shift->pairs_changed) : nlohmann::json(nullptr);
  j["optimal_return"] = optional(s.optimal_return);
  j["base_policy_return"] = optional(s.base_policy_return);
  j["base_policy_optimality"] = optional(BaseOptimality(s));
  j["uniform_policy_return"] = optional(s.uniform_policy_return);
  j["oracle_note"] = s.oracle_note.empty() ? nlohmann::json(nullptr) : nlohmann::json(s.oracle_note);
  return j;
}

void PrintTable(const std::vector<envs::LevelSummary>& summaries, std::ostream& out) {
  auto cell = [](const std::optional<double>& v, const char* format) {
    return v ? absl::StrFormat(format, *v) : std::string("-");
  };
  out << absl::StrFormat("%-26s %8s %3s %6s %8s %7s %11s %11s %9s %11s\n", "name", "states", "A",
                         "cap", "tv_mean", "tv_max", "optimal", "base_pol", "base_opt", "uniform");
  bool skipped = false;
  for (const envs::LevelSummary& s : summaries) {
    std::optional<double> tv_mean, tv_max;
    if (s.shift) {
      tv_mean = s.shift->mean_tv;
      tv_max = s.shift->max_tv;
    }
    out << absl::StrFormat("%-26s %8d %3d %6d %8s %7s %11s %11s %9s %11s\n", s.name, s.states,
                           s.actions, s.max_steps, cell(tv_mean, "%.4f"), cell(tv_max, "%.3f"),
                           cell(s.optimal_return, "%.2f"), cell(s.base_policy_return, "%.2f"),
                           cell(BaseOptimality(s), "%.4f"), cell(s.uniform_policy_return, "%.2f"));
    skipped |= !s.oracle_note.empty();
  }
  out << "\noptimal: exact optimal expected return (oracle); base_pol: exact return of the base "
         "map's greedy optimum on the level;\nbase_opt: base_pol / optimal; uniform: exact return of the uniform random policy; tv: total variation "
         "distance of the dynamics to the base over live (s,a).\n";
  if (skipped) {
    for (const envs::LevelSummary& s : summaries) {
      if (!s.oracle_note.empty()) out << s.name << ": " << s.oracle_note << "\n";
    }
  }
}

}  // namespace

int RunEnvsCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  auto line = base::CommandLine::Parse("envs", args, EnvsFlags());
  if (!line.ok()) {
    err << "erpo envs: " << line.status().message() << "\n";
    return kExitUsage;
  }
  if (line->Has("help")) {
    out << base::FormatHelp(kUsage, kSummary, EnvsFlags());
    return kExitOk;
  }
  if (!line->positional().empty()) {
    err << "erpo envs: unexpected argument '" << line->positional().front()
        << "'; use --show NAME to print one environment\n";
    return kExitUsage;
  }
  const std::string output = line->Get("output").value_or("text");
  if (output != "text" && output != "json") {
    err << "erpo envs: --output must be text or json; got '" << output << "'\n";
    return kExitUsage;
  }
  envs::OracleOptions oracle;
  if (auto limit = line->Get("oracle-limit")) {
    auto max_work = envs::ParseOracleLimit(*limit);
    if (!max_work.ok()) {
      err << "erpo envs: " << max_work.status().message() << "\n";
      return kExitUsage;
    }
    oracle.max_work = *max_work;
  }

  if ((line->Has("export") || line->Has("out")) && !line->Has("show")) {
    err << "erpo envs: --export and --out go with --show NAME|FILE\n";
    return kExitUsage;
  }
  if (line->Has("export") != line->Has("out")) {
    err << "erpo envs: --export needs --out FILE, and --out needs --export npz|gym-json\n";
    return kExitUsage;
  }
  if (auto format = line->Get("export"); format && *format != "npz" && *format != "gym-json" && *format != "optimum") {
    err << "erpo envs: --export must be npz, gym-json or optimum; got '" << *format << "'\n";
    return kExitUsage;
  }
  if (line->Get("export") == "optimum") {
    if (auto policy_format = PolicyFormatOf(*line->Get("out")); !policy_format.ok()) {
      err << "erpo envs: --out: " << policy_format.status().message() << "\n";
      return kExitUsage;
    }
  }
  if (auto name = line->Get("show")) {
    auto entry = envs::LoadEnvironmentEntry(*name);
    if (!entry.ok()) {
      err << "erpo envs: " << entry.status().message() << "\n";
      return kExitFailure;
    }
    auto env = envs::BuildEnvironment(entry->spec);
    if (!env.ok()) {
      err << "erpo envs: " << entry->name << ": " << env.status().message() << "\n";
      return kExitFailure;
    }
    if (line->Get("export") == "optimum") {
      // A base optimum as a policy file: what `--base-policy` takes when the base is too large
      // for a submission to solve (raise --oracle-limit here, once).
      err << "erpo envs: solving the exact optimum of " << entry->name << " (" << env->mdp.num_states()
          << " states, " << env->mdp.max_steps() << " steps)...\n";
      auto solution = envs::SolveOptimal(env->mdp, oracle);
      if (!solution.ok()) {
        err << "erpo envs: " << entry->name << ": " << solution.status().message() << "\n";
        return kExitFailure;
      }
      const envs::PolicyTable greedy = envs::PolicyTable::Deterministic(env->mdp.num_actions(), solution->greedy_actions);
      if (absl::Status written = WritePolicyFile(*line->Get("out"), greedy); !written.ok()) {
        err << "erpo envs: " << written.message() << "\n";
        return kExitFailure;
      }
      err << "erpo envs: wrote the greedy optimum of " << entry->name << " (optimal return "
          << absl::StrFormat("%.6g", solution->optimal_return) << ") to " << *line->Get("out") << "\n";
      return kExitOk;
    }
    if (auto format = line->Get("export")) {
      envs::TableEnvironment table = envs::TableOf(env->mdp);
      if (const auto* names = std::get_if<envs::TableLayout>(&env->layout)) {
        table.state_names = names->state_names;
        table.action_names = names->action_names;
      }
      const std::string bytes = *format == "npz" ? envs::WriteTableNpz(table) : envs::WriteTableGymJson(table);
      if (absl::Status written = base::WriteFileWhole(*line->Get("out"), bytes); !written.ok()) {
        err << "erpo envs: " << written.message() << "\n";
        return kExitFailure;
      }
      err << "erpo envs: wrote " << entry->name << " (" << env->mdp.num_states() << " states, "
          << env->mdp.num_actions() << " actions, " << table.next_state.size() << " outcomes) as " << *format
          << " to " << *line->Get("out") << "\n";
      return kExitOk;
    }
    const std::string table_note =
        env->HasMap() ? std::string()
                      : absl::StrCat("# ", env->mdp.num_states(), " states, ", env->mdp.num_actions(), " actions, ",
                                     env->mdp.transitions().size(), " outcomes, max_steps ", env->mdp.max_steps(),
                                     "\n");
    if (output == "json") {
      nlohmann::json j;
      j["name"] = entry->name;
      j["spec"] = envs::FormatEnvironmentSpec(entry->spec) + table_note;
      j["map"] = env->MapText();
      out << j.dump(2) << "\n";
    } else {
      out << envs::FormatEnvironmentSpec(entry->spec) << table_note;
      // A generated map as comments, so the output parses back as the spec (which regenerates
      // it); large ones not at all.
      if (entry->spec.generator) {
        const auto& g = *entry->spec.generator;
        if (static_cast<int64_t>(g.width) * g.height <= kMaxCommentedMapCells) {
          out << "# generated map:\n";
          for (absl::string_view row : absl::StrSplit(env->MapText(), '\n', absl::SkipEmpty())) out << "# " << row << "\n";
        } else {
          out << "# generated map: " << g.width << " x " << g.height
              << " cells, not printed (--output json has it; erpo render draws it)\n";
        }
      }
    }
    return kExitOk;
  }

  std::vector<envs::CatalogueEntry> entries;
  if (auto file = line->Get("file")) {
    auto level = envs::LoadEnvironmentEntry(*file);
    if (!level.ok()) {
      err << "erpo envs: " << level.status().message() << "\n";
      return kExitFailure;
    }
    if (auto base = line->Get("base")) {
      auto base_entry = envs::LoadEnvironmentEntry(*base);
      if (!base_entry.ok()) {
        err << "erpo envs: " << base_entry.status().message() << "\n";
        return kExitFailure;
      }
      level->spec.base = base_entry->name;
      entries.push_back(*std::move(base_entry));
    } else if (!level->spec.base.empty()) {
      auto base_entry = envs::FindCatalogueEntry(level->spec.base);
      if (!base_entry.ok()) {
        // Ignoring it would compare the level with itself.
        err << "erpo envs: " << *file << ": its base: line names '" << level->spec.base
            << "', which is not a catalogue level (see erpo envs); give a file with --base FILE\n";
        return kExitFailure;
      }
      entries.push_back(**base_entry);
    }
    entries.push_back(*std::move(level));
  } else if (line->Has("base")) {
    err << "erpo envs: --base needs --file\n";
    return kExitUsage;
  } else {
    entries = envs::BuiltinCatalogue();
  }

  auto summaries = envs::SummarizeLevels(entries, oracle);
  if (!summaries.ok()) {
    err << "erpo envs: " << summaries.status().message() << "\n";
    return kExitFailure;
  }
  if (output == "json") {
    nlohmann::json list = nlohmann::json::array();
    for (const auto& s : *summaries) list.push_back(ToJson(s));
    out << list.dump(2) << "\n";
  } else {
    PrintTable(*summaries, out);
  }
  return kExitOk;
}

}  // namespace erpo::client
