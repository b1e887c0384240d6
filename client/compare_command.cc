#include "client/compare_command.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <optional>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "base/command_line.h"
#include "base/mutex.h"
#include "client/exit_codes.h"
#include "envs/catalogue.h"
#include "experiments/comparison.h"

namespace erpo::client {
namespace {

const std::vector<base::FlagSpec>& CompareFlags() {
  static const auto* flags = new std::vector<base::FlagSpec>{
      {"levels", "L1,L2,...",
       "catalogue levels or files (spec, .npz, Gymnasium-P JSON) (default: level1-3 of the five paper families)"},
      {"base", "NAME|FILE", "for levels given as files: the base to adapt from (default: the spec's base: line)"},
      {"methods", "M1,M2,...",
       "erpo, erpo-mc, ppo, ppo-b, ppo-dr, a2c, a2c-b, dqn, dqn-b, astar, idastar (default: all)"},
      {"seeds", "N", "seeds 1..N per (level, method) (default 5; planners run once)"},
      {"budget", "[FAMILY=]STEPS",
       "env-step budget of a run, for all levels or one family (default 2e6; repeatable)", true},
      {"preset", "default|paper",
       "every method's tuned defaults, or the paper's settings (default: default)"},
      {"set", "KEY=VALUE",
       "override a parameter: ERPO's as `erpo run --set`, or ppo.KEY, a2c.KEY, dqn.KEY "
       "(stable-baselines3 names), dr.density, dr.variants",
       true},
      {"eval-growth", "X", "checkpoint when the step count grew by this factor (default 1.05)"},
      {"eval-every", "STEPS",
       "and at least this many steps after the last checkpoint (default 1000)"},
      {"stop-at", "X|none", "end a run once its policy reaches this optimality (default 0.99)"},
      {"jobs", "N", "runs in parallel (default: the machine's cores)"},
      {"results", "FILE", "JSON lines, one per finished run; runs already in it are not redone"},
      {"output", "text|markdown|json", "summary format (default text)"},
      {"help", "", "show this help"},
  };
  return *flags;
}

constexpr char kUsage[] =
    "erpo compare [--levels L1,L2] [--methods M1,M2] [--seeds N] [--budget [FAMILY=]STEPS] "
    "[--preset default|paper] [--results FILE] [--output text|markdown|json]";
constexpr char kSummary[] =
    "Runs each method on each level for each seed in this process, on all cores, from the level's\n"
    "base: ERPO and the baselines learn on the shifted level (PPO-DR on randomised variants of\n"
    "the base), A* and IDA* plan on its map. Each run's learning curve (exact optimality from the\n"
    "oracle of its policy and of its greedy policy) is checkpointed on a log scale of env steps.\n"
    "The summary gives env steps and training seconds to reach 95% and 99% of the optimum, final\n"
    "optimality, and ERPO against the best baseline per level. With --results, finished runs are\n"
    "kept in the file and an interrupted sweep resumes where it stopped.";

std::vector<std::string> DefaultLevels() {
  std::vector<std::string> levels;
  for (const char* family : {"frozenlake", "cliffwalking", "taxi", "distshift", "wallslava"}) {
    for (int i = 1; i <= 3; ++i) levels.push_back(absl::StrCat(family, "/level", i));
  }
  return levels;
}

std::string Duration(double seconds) {
  const int64_t s = static_cast<int64_t>(std::llround(seconds));
  if (s < 60) return absl::StrCat(s, "s");
  if (s < 3600) return absl::StrFormat("%dm%02ds", s / 60, s % 60);
  return absl::StrFormat("%dh%02dm", s / 3600, (s / 60) % 60);
}

// Budgets: one for all levels, optionally overridden per family.
struct Budgets {
  int64_t all = 2'000'000;
  std::map<std::string, int64_t> by_family;
  int64_t For(const std::string& level) const {
    const auto it = by_family.find(level.substr(0, level.find('/')));
    return it == by_family.end() ? all : it->second;
  }
};

absl::StatusOr<Budgets> ParseBudgets(const std::vector<std::string>& values) {
  Budgets budgets;
  for (const std::string& v : values) {
    const size_t eq = v.find('=');
    const std::string number = eq == std::string::npos ? v : v.substr(eq + 1);
    double steps = 0;
    if (!absl::SimpleAtod(number, &steps) || steps < 1000 || steps > 1e12) {
      return absl::InvalidArgumentError(
          absl::StrCat("--budget ", v, ": the steps must be a number in [1000, 1e12]"));
    }
    if (eq == std::string::npos) {
      budgets.all = static_cast<int64_t>(steps);
    } else {
      budgets.by_family[v.substr(0, eq)] = static_cast<int64_t>(steps);
    }
  }
  return budgets;
}

// The runs in flight, for the progress line.
struct RunningSlot {
  std::atomic<int64_t> steps{0};
  int64_t budget = 0;
  std::string label;
};

void PrintSummary(const std::vector<std::string>& levels, const std::vector<std::string>& methods,
                  const std::map<experiments::RunKey, experiments::RunResult>& done, int seeds, bool markdown,
                  std::ostream& out) {
  std::map<std::pair<std::string, std::string>, experiments::MethodSummary> summaries;
  for (const std::string& level : levels) {
    for (const std::string& method : methods) {
      std::vector<experiments::RunResult> runs;
      const int last_seed = experiments::IsPlanner(method) ? 1 : seeds;
      for (int seed = 1; seed <= last_seed; ++seed) {
        const auto it = done.find(experiments::RunKey{level, method, seed});
        if (it != done.end() && it->second.error.empty()) runs.push_back(it->second);
      }
      summaries[{level, method}] = experiments::Summarise(level, method, runs);
    }
  }
  auto seconds = [](const std::vector<double>& v, int runs) {
    return v.empty() ? std::string("-") : experiments::MeanSpread(v, runs);
  };
  if (markdown) {
    out << "| level | method | env steps to 0.95 | env steps to 0.99 | seconds to 0.95 | seconds "
           "to 0.99 | final optimality |\n"
           "|---|---|---|---|---|---|---|\n";
  } else {
    out << absl::StrFormat("%-20s %-8s %-24s %-24s %-18s %-18s %s\n", "level", "method",
                           "steps to 0.95", "steps to 0.99", "seconds to 0.95", "seconds to 0.99",
                           "final optimality");
  }
  for (const std::string& level : levels) {
    for (const std::string& method : methods) {
      const experiments::MethodSummary& s = summaries.at({level, method});
      if (s.runs == 0) continue;
      const bool planner = experiments::IsPlanner(method);
      const std::string f95 = planner ? "(plans)" : experiments::MeanSpread(s.steps_to[0], s.runs);
      const std::string f99 = planner ? "(plans)" : experiments::MeanSpread(s.steps_to[1], s.runs);
      const std::string t95 = planner ? "-" : seconds(s.seconds_to[0], s.runs);
      const std::string t99 = planner ? "-" : seconds(s.seconds_to[1], s.runs);
      std::string final_text = experiments::MeanSpread(s.final_optimality, s.runs);
      if (!s.path_length.empty())
        absl::StrAppend(&final_text, ", path ", experiments::MeanSpread(s.path_length, s.runs));
      if (markdown) {
        out << "| " << level << " | " << method << " | " << f95 << " | " << f99 << " | " << t95
            << " | " << t99 << " | " << final_text << " |\n";
      } else {
        out << absl::StrFormat("%-20s %-8s %-24s %-24s %-18s %-18s %s\n", level, method, f95, f99,
                               t95, t99, final_text);
      }
    }
  }
  out << (markdown ? "\n" : "")
      << "Mean ± standard deviation over the seeds that reached the threshold; (k/n) when only k "
         "of n did.\n";

  // ERPO against the best learner that is not ERPO, by median env steps to 0.95.
  if (std::find(methods.begin(), methods.end(), "erpo") == methods.end()) return;
  out << "\n";
  if (markdown) {
    out << "| level | ERPO median steps to 0.95 | best baseline | its median steps to 0.95 | "
           "baseline / ERPO |\n"
           "|---|---|---|---|---|\n";
  } else {
    out << absl::StrFormat("%-20s %-14s %-10s %-14s %s\n", "level", "erpo to 0.95", "best",
                           "its steps", "baseline / erpo");
  }
  for (const std::string& level : levels) {
    const experiments::MethodSummary& erpo = summaries.at({level, "erpo"});
    if (erpo.runs == 0) continue;
    std::optional<double> best;
    std::string best_method = "none reached";
    for (const std::string& method : methods) {
      if (experiments::IsErpo(method) || experiments::IsPlanner(method)) continue;
      const experiments::MethodSummary& s = summaries.at({level, method});
      if (s.median_steps_to_95 && (!best || *s.median_steps_to_95 < *best)) {
        best = s.median_steps_to_95;
        best_method = method;
      }
    }
    auto text = [](const std::optional<double>& v) {
      return v ? absl::StrFormat("%.3g", *v) : std::string("not reached");
    };
    std::string ratio = "-";
    if (erpo.median_steps_to_95 && best) {
      ratio = absl::StrFormat("%.2g (%s)", *best / *erpo.median_steps_to_95,
                              *best > *erpo.median_steps_to_95 ? "ERPO fewer" : "baseline fewer");
    } else if (erpo.median_steps_to_95) {
      ratio = "ERPO only";
    } else if (best) {
      ratio = "baseline only";
    }
    if (markdown) {
      out << "| " << level << " | " << text(erpo.median_steps_to_95) << " | " << best_method
          << " | " << text(best) << " | " << ratio << " |\n";
    } else {
      out << absl::StrFormat("%-20s %-14s %-10s %-14s %s\n", level, text(erpo.median_steps_to_95),
                             best_method, text(best), ratio);
    }
  }
  out << (markdown ? "\n" : "")
      << "Medians over all seeds, a seed that never reached counting as infinitely many steps.\n";
}

}  // namespace

int RunCompareCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
                      bool err_is_terminal) {
  auto line = base::CommandLine::Parse("compare", args, CompareFlags());
  if (!line.ok()) {
    err << "erpo compare: " << line.status().message() << "\n";
    return kExitUsage;
  }
  if (line->Has("help")) {
    out << base::FormatHelp(kUsage, kSummary, CompareFlags());
    return kExitOk;
  }
  auto usage_error = [&](const std::string& message) {
    err << "erpo compare: " << message << "\n";
    return kExitUsage;
  };
  std::vector<std::string> levels = DefaultLevels();
  if (auto l = line->Get("levels")) levels = absl::StrSplit(*l, ',', absl::SkipEmpty());
  std::vector<std::string> methods = experiments::LearnerMethods();
  methods.insert(methods.end(), experiments::PlannerMethods().begin(), experiments::PlannerMethods().end());
  if (auto m = line->Get("methods")) methods = absl::StrSplit(*m, ',', absl::SkipEmpty());
  if (levels.empty() || methods.empty())
    return usage_error("--levels and --methods need at least one name");
  int seeds = 5;
  if (auto s = line->Get("seeds");
      s && (!absl::SimpleAtoi(*s, &seeds) || seeds < 1 || seeds > 1000)) {
    return usage_error("--seeds must be an integer in [1, 1000]");
  }
  auto budgets = ParseBudgets(line->GetAll("budget"));
  if (!budgets.ok()) return usage_error(std::string(budgets.status().message()));
  int jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (auto j = line->Get("jobs"); j && (!absl::SimpleAtoi(*j, &jobs) || jobs < 1 || jobs > 256)) {
    return usage_error("--jobs must be an integer in [1, 256]");
  }
  const std::string output = line->Get("output").value_or("text");
  if (output != "text" && output != "markdown" && output != "json") {
    return usage_error("--output must be text, markdown or json");
  }
  experiments::ComparisonSettings settings;
  settings.preset = line->Get("preset").value_or("default");
  settings.base = line->Get("base").value_or("");
  settings.settings = line->GetAll("set");
  if (auto g = line->Get("eval-growth");
      g && (!absl::SimpleAtod(*g, &settings.eval_growth) || settings.eval_growth < 1.0 ||
            settings.eval_growth > 10)) {
    return usage_error("--eval-growth must be a number in [1, 10]");
  }
  if (auto e = line->Get("eval-every");
      e && (!absl::SimpleAtoi(*e, &settings.eval_min_gap) || settings.eval_min_gap < 1)) {
    return usage_error("--eval-every must be a positive number of env steps");
  }
  if (auto s = line->Get("stop-at")) {
    double stop = 0;
    if (*s == "none") {
      settings.stop_at.reset();
    } else if (absl::SimpleAtod(*s, &stop) && stop > 0 && stop <= 1) {
      settings.stop_at = stop;
    } else {
      return usage_error("--stop-at must be an optimality in (0, 1] or 'none'");
    }
  }

  // Every level and override is checked before the first run starts.
  std::map<std::string, experiments::ComparisonLevel> contexts;
  for (const std::string& level : levels) {
    if (contexts.count(level)) continue;
    auto context = experiments::PrepareComparisonLevel(level, settings);
    if (context.ok()) {
      if (absl::Status st = experiments::ValidateComparison(methods, *context, settings); !st.ok()) context = st;
    }
    if (!context.ok()) {
      err << "erpo compare: " << context.status().message() << "\n";
      return context.status().code() == absl::StatusCode::kInvalidArgument ||
                     context.status().code() == absl::StatusCode::kNotFound
                 ? kExitUsage
                 : kExitFailure;
    }
    contexts.emplace(level, *std::move(context));
  }

  // Finished runs of the results file count when they were made with the same budget, preset
  // and stopping threshold; a later line for a run replaces an earlier one.
  std::map<experiments::RunKey, experiments::RunResult> done;
  const std::optional<std::string> results_file = line->Get("results");
  int kept = 0;
  if (results_file) {
    std::ifstream in(*results_file);
    std::string text;
    int line_number = 0;
    while (std::getline(in, text)) {
      ++line_number;
      if (text.empty()) continue;
      auto result = experiments::RunResultFromJson(nlohmann::json::parse(text, nullptr, false));
      if (!result.ok()) {
        err << "erpo compare: " << *results_file << " line " << line_number << ": "
            << result.status().message() << "; fix or remove the line\n";
        return kExitFailure;
      }
      done[result->key] = *std::move(result);
    }
  }
  std::vector<experiments::RunKey> todo;
  for (const std::string& level : levels) {
    for (const std::string& method : methods) {
      const int last_seed = experiments::IsPlanner(method) ? 1 : seeds;
      for (int seed = 1; seed <= last_seed; ++seed) {
        experiments::RunKey key{level, method, seed};
        const auto it = done.find(key);
        if (it != done.end() && it->second.error.empty() &&
            it->second.budget == budgets->For(level) && it->second.preset == settings.preset &&
            it->second.stop_at == settings.stop_at) {
          ++kept;
          continue;
        }
        todo.push_back(key);
      }
    }
  }
  // Longest first: big budgets and slow levels do not end up alone at the end.
  std::stable_sort(todo.begin(), todo.end(), [&](const experiments::RunKey& a, const experiments::RunKey& b) {
    return budgets->For(a.level) > budgets->For(b.level);
  });
  const size_t total = todo.size();
  err << "erpo compare: " << total << " runs to do, " << kept << " already in the results file, "
      << jobs << " at a time\n";
  std::ofstream results_out;
  if (results_file) {
    results_out.open(*results_file, std::ios::app);
    if (!results_out) {
      err << "erpo compare: cannot write " << *results_file << "\n";
      return kExitFailure;
    }
  }

  base::Mutex mu;
  std::atomic<size_t> next{0};
  size_t finished = 0;
  std::vector<RunningSlot> slots(static_cast<size_t>(jobs));
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  auto eta = [&](size_t completed) {
    return completed == 0 ? std::string("?")
                          : Duration(elapsed() / static_cast<double>(completed) *
                                     static_cast<double>(total - completed));
  };
  auto work = [&](int slot_index) {
    RunningSlot& slot = slots[slot_index];
    for (size_t i = next++; i < total; i = next++) {
      const experiments::RunKey& key = todo[i];
      {
        base::MutexLock lock(mu);
        slot.budget = budgets->For(key.level);
        slot.label = absl::StrCat(key.level, " ", key.method, " seed ", key.seed);
        slot.steps = 0;
      }
      experiments::RunResult result =
          experiments::RunMethod(contexts.at(key.level), key, budgets->For(key.level), settings, &slot.steps);
      base::MutexLock lock(mu);
      slot.label.clear();
      if (results_out.is_open())
        results_out << experiments::RunResultToJson(result).dump() << "\n" << std::flush;
      done[key] = result;
      ++finished;
      if (err_is_terminal) err << "\r\033[K";
      err << absl::StrFormat(
          "[%d/%d %s, ETA %s] %s %s seed %d: 0.95 at %s, 0.99 at %s, final %.4f, %.1fs%s\n",
          finished, total, Duration(elapsed()), eta(finished), key.level, key.method, key.seed,
          result.steps_to[0] ? absl::StrCat(*result.steps_to[0]) : "-",
          result.steps_to[1] ? absl::StrCat(*result.steps_to[1]) : "-", result.final_optimality,
          result.wall_seconds, result.error.empty() ? "" : " error: " + result.error);
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < jobs; ++t) threads.emplace_back(work, t);
  // On a terminal, a progress bar with the runs in flight, redrawn twice a second.
  std::atomic<bool> all_done{false};
  std::thread progress;
  if (err_is_terminal && total > 0) {
    progress = std::thread([&] {
      while (!all_done) {
        std::this_thread::sleep_for(std::chrono::milliseconds(500));
        base::MutexLock lock(mu);
        if (all_done) break;
        constexpr int kWidth = 30;
        const int filled = static_cast<int>(kWidth * finished / total);
        std::string running;
        for (const RunningSlot& s : slots) {
          if (s.label.empty()) continue;
          absl::StrAppend(&running, running.empty() ? "" : "; ", s.label, " ",
                          absl::StrFormat("%.0f%%", 100.0 * static_cast<double>(s.steps) /
                                                        static_cast<double>(s.budget)));
        }
        err << "\r\033[K[" << std::string(filled, '#') << std::string(kWidth - filled, '.') << "] "
            << finished << "/" << total << " " << Duration(elapsed()) << ", ETA " << eta(finished)
            << "  " << running << std::flush;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  all_done = true;
  if (progress.joinable()) progress.join();
  if (err_is_terminal && total > 0) err << "\r\033[K";

  int failed = 0;
  for (const experiments::RunKey& key : todo) failed += done.at(key).error.empty() ? 0 : 1;
  if (output == "json") {
    nlohmann::json list = nlohmann::json::array();
    for (const std::string& level : levels) {
      for (const std::string& method : methods) {
        const int last_seed = experiments::IsPlanner(method) ? 1 : seeds;
        for (int seed = 1; seed <= last_seed; ++seed) {
          const auto it = done.find(experiments::RunKey{level, method, seed});
          if (it == done.end()) continue;
          nlohmann::json j = experiments::RunResultToJson(it->second);
          j.erase("curve");  // the results file has the curves
          list.push_back(std::move(j));
        }
      }
    }
    out << list.dump(2) << "\n";
  } else {
    PrintSummary(levels, methods, done, seeds, output == "markdown", out);
  }
  if (failed > 0) {
    err << "erpo compare: " << failed << " run(s) failed; see the error lines above\n";
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace erpo::client
