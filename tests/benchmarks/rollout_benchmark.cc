// Throughput of the rollout engine (env steps per second on one core) and cost of the replicator
// update. Run: build/tests/benchmarks/rollout_benchmark --benchmark_repetitions=5
// --benchmark_report_aggregates_only=true (figures in docs/BENCHMARKS.md).
#include <benchmark/benchmark.h>

#include <memory>
#include <string>

#include "absl/strings/str_cat.h"

#include "core/adaptation_job.h"
#include "core/replicator.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/oracle.h"
#include "rollout/rollout_engine.h"

namespace erpo {
namespace {

// Gymnasium's FrozenLake 8x8 map (ENVIRONMENTS.md), slippery, Gymnasium's step cap of 200.
constexpr char kGymnasium8x8[] =
    "family: frozenlake\nreward: gymnasium\nmap:\n"
    "SFFFFFFF\nFFFFFFFF\nFFFHFFFF\nFFFFFHFF\nFFFHFFFF\nFHHFFFHF\nFHFFHFHF\nFFFHFFFG\n";

struct Fixture {
  std::shared_ptr<const envs::Environment> env;
  std::shared_ptr<const rollout::CompiledMdp> compiled;
  rollout::PolicyCdf old_policy;
  rollout::PolicyCdf new_policy;
};

// policy 0: uniform; policy 1: the exact optimum softened to 90% greedy, 10% uniform (long
// episodes, as late in an adaptation).
Fixture MakeFixture(const std::string& spec_text, int policy) {
  Fixture f;
  auto spec = envs::ParseEnvironmentSpec(spec_text);
  f.env = std::make_shared<const envs::Environment>(*envs::BuildEnvironment(*spec));
  const envs::TabularMdp& mdp = f.env->mdp;
  f.compiled = *rollout::CompiledMdp::Create(std::shared_ptr<const envs::TabularMdp>(f.env, &f.env->mdp));
  envs::PolicyTable table = envs::PolicyTable::Uniform(mdp.num_states(), mdp.num_actions());
  if (policy == 1) {
    const auto greedy = envs::SolveOptimal(mdp)->greedy_actions;
    table = core::SoftenOneHotRows(envs::PolicyTable::Deterministic(mdp.num_actions(), greedy), 0.1);
  }
  f.old_policy.Assign(table);
  f.new_policy.Assign(table);
  return f;
}

// The job defaults' fitness (return-to-go, gamma 0.99); range(1) is w in percent: 50 samples a
// true mixture, 0 only pi_new (the schedule's end with the default w_floor of 0).
rollout::RolloutOptions DefaultRolloutOptions() {
  const core::ErpoParams params;
  return {params.fitness_mode, params.gamma};
}

std::string Label(const benchmark::State& state) {
  return absl::StrCat(state.range(0) == 0 ? "uniform policy" : "softened optimum",
                      ", w=", static_cast<double>(state.range(1)) / 100.0);
}

void BM_RolloutStatistics(benchmark::State& state) {
  Fixture f = MakeFixture(kGymnasium8x8, static_cast<int>(state.range(0)));
  auto engine = *rollout::RolloutEngine::Create(f.compiled, DefaultRolloutOptions());
  const rollout::PolicyMixture mixture{&f.old_policy, &f.new_policy,
                                      static_cast<double>(state.range(1)) / 100.0};
  int64_t iteration = 0;
  int64_t steps = 0;
  for (auto _ : state) {
    auto stats = engine->SampleStatistics(mixture, {7, iteration++, 0, 1000});
    steps += stats->steps;
    benchmark::DoNotOptimize(stats->pairs.data());
  }
  state.counters["env_steps_per_s"] = benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsRate);
  state.SetLabel(Label(state));
}
BENCHMARK(BM_RolloutStatistics)->ArgsProduct({{0, 1}, {50, 0}})->Unit(benchmark::kMillisecond);

void BM_RolloutEpisodes(benchmark::State& state) {
  Fixture f = MakeFixture(kGymnasium8x8, static_cast<int>(state.range(0)));
  auto engine = *rollout::RolloutEngine::Create(f.compiled, DefaultRolloutOptions());
  const rollout::PolicyMixture mixture{&f.old_policy, &f.new_policy,
                                      static_cast<double>(state.range(1)) / 100.0};
  rollout::EpisodeBatch batch;
  int64_t iteration = 0;
  int64_t steps = 0;
  for (auto _ : state) {
    (void)engine->SampleEpisodes(mixture, {7, iteration++, 0, 1000}, &batch);
    steps += batch.num_steps();
    benchmark::DoNotOptimize(batch.states.data());
  }
  state.counters["env_steps_per_s"] = benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsRate);
  state.SetLabel(Label(state));
}
BENCHMARK(BM_RolloutEpisodes)->ArgsProduct({{0, 1}, {50, 0}})->Unit(benchmark::kMillisecond);

// The replicator update of one batch of 200 FrozenLake-sized episodes' statistics (under the
// softened optimum, so returns differ and the update does work) applied to a policy table of S
// states: its time must not grow with S (O(pairs visited), not O(S x A)).
void BM_ReplicatorUpdate(benchmark::State& state) {
  const int num_states = static_cast<int>(state.range(0));
  Fixture f = MakeFixture(kGymnasium8x8, 1);
  auto engine = *rollout::RolloutEngine::Create(f.compiled, DefaultRolloutOptions());
  const rollout::PolicyMixture mixture{&f.old_policy, &f.new_policy, 0.0};
  const rollout::BatchStatistics stats = *engine->SampleStatistics(mixture, {7, 0, 0, 200});
  if (!(stats.max_value > stats.min_value)) {
    state.SkipWithError("the batch's returns are all equal: the update would be a no-op");
    return;
  }
  envs::PolicyTable pi_new = envs::PolicyTable::Uniform(num_states, 4);
  const core::ErpoParams params;
  const core::AffineFitness phi = core::FitnessFor(params, stats, 0.0);
  int64_t updated = 0;
  for (auto _ : state) {
    auto result = core::ReplicatorUpdate(stats, phi, params.alpha, params.p_floor, &pi_new);
    updated = static_cast<int64_t>(result.updated_states.size());
    benchmark::DoNotOptimize(result.updated_states.data());
  }
  state.counters["pairs_seen"] = static_cast<double>(stats.pairs.size());
  state.counters["states_updated"] = static_cast<double>(updated);
}
BENCHMARK(BM_ReplicatorUpdate)->Arg(64)->Arg(1'000'000)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace erpo

BENCHMARK_MAIN();
