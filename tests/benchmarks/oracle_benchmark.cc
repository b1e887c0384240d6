// Benchmarks of the exact oracle: SolveOptimal and ExpectedReturn of the uniform policy on
// catalogue levels. Environments are built once, outside the timed loops. Not run by ctest:
//   build/tests/benchmarks/oracle_benchmark --benchmark_repetitions=5
//       --benchmark_report_aggregates_only=true   (one command line)

#include <map>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "benchmark/benchmark.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"

namespace erpo::envs {
namespace {

// The built catalogue environment `name`, built on first use and kept for the process, or the
// reason it cannot be built.
absl::StatusOr<const Environment*> Catalogue(const std::string& name) {
  static auto* cache = new std::map<std::string, std::unique_ptr<Environment>>();
  if (auto it = cache->find(name); it != cache->end()) return it->second.get();
  auto entry = FindCatalogueEntry(name);
  if (!entry.ok()) return entry.status();
  auto env = BuildEnvironment((*entry)->spec);
  if (!env.ok()) return env.status();
  auto& slot = (*cache)[name];
  slot = std::make_unique<Environment>(*std::move(env));
  return slot.get();
}

// Reports outcome evaluations per second and the problem's size next to the timings.
void AddCounters(benchmark::State& state, const TabularMdp& mdp) {
  state.counters["states"] = mdp.num_states();
  state.counters["steps"] = mdp.max_steps();
  state.counters["outcomes/s"] = benchmark::Counter(
      static_cast<double>(OracleWork(mdp)) * static_cast<double>(state.iterations()),
      benchmark::Counter::kIsRate);
}

// SolveOptimal (shortest paths on deterministic goal-reward MDPs, else the induction) or
// SolveOptimalByInduction, by `induction`. The outcomes/s counter is the induction's work over
// the time taken, for either.
void BM_SolveOptimal(benchmark::State& state, const std::string& name, bool induction) {
  auto env = Catalogue(name);
  if (!env.ok()) {
    state.SkipWithError(std::string(env.status().message()).c_str());
    return;
  }
  const TabularMdp& mdp = (*env)->mdp;
  auto solve = [&] { return induction ? SolveOptimalByInduction(mdp) : SolveOptimal(mdp); };
  // Fail fast, before timing, when the induction refuses this size (the 1000 x 1000 world).
  if (induction && OracleWork(mdp) > OracleOptions{}.max_work) {
    const auto refused = solve();
    state.SkipWithError(std::string(refused.status().message()).c_str());
    return;
  }
  for (auto _ : state) {
    auto solution = solve();
    if (!solution.ok()) {
      state.SkipWithError(std::string(solution.status().message()).c_str());
      break;
    }
    benchmark::DoNotOptimize(solution->optimal_return);
  }
  AddCounters(state, mdp);
}

void BM_ExpectedReturnUniform(benchmark::State& state, const std::string& name) {
  auto env = Catalogue(name);
  if (!env.ok()) {
    state.SkipWithError(std::string(env.status().message()).c_str());
    return;
  }
  const TabularMdp& mdp = (*env)->mdp;
  const PolicyTable uniform = PolicyTable::Uniform(mdp.num_states(), mdp.num_actions());
  for (auto _ : state) {
    auto value = ExpectedReturn(mdp, uniform);
    if (!value.ok()) {
      state.SkipWithError(std::string(value.status().message()).c_str());
      break;
    }
    benchmark::DoNotOptimize(*value);
  }
  AddCounters(state, mdp);
}

// gridworld/100x100 runs with the catalogue's T = 2000 (20 steps per side).
BENCHMARK_CAPTURE(BM_SolveOptimal, gridworld_100x100, std::string("gridworld/100x100"), false)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SolveOptimal, gridworld_100x100_induction, std::string("gridworld/100x100"), true)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_SolveOptimal, frozenlake_level3, std::string("frozenlake/level3"), false)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_SolveOptimal, taxi_level3, std::string("taxi/level3"), false)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ExpectedReturnUniform, gridworld_100x100, std::string("gridworld/100x100"))
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ExpectedReturnUniform, frozenlake_level3, std::string("frozenlake/level3"))
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExpectedReturnUniform, taxi_level3, std::string("taxi/level3"))
    ->Unit(benchmark::kMillisecond);
// Shortest paths: a few iterations (about a second each). The induction would be over its limit.
BENCHMARK_CAPTURE(BM_SolveOptimal, gridworld_1000x1000, std::string("gridworld/1000x1000"), false)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3);

}  // namespace
}  // namespace erpo::envs
