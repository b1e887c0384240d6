#ifndef ERPO_TESTS_CORE_JOB_HELPERS_H_
#define ERPO_TESTS_CORE_JOB_HELPERS_H_

// Helpers shared by the adaptation-job tests: catalogue MDPs, the base level's exact optimum as
// pi_old, and running a job with the in-process batch source.

#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/adaptation_job.h"
#include "core/erpo_params.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "gtest/gtest.h"
#include "rollout/local_batch_source.h"

namespace erpo::core::testing_jobs {

// The catalogue level `name`'s MDP, built once per test process (null and a test failure when
// it does not build).
inline std::shared_ptr<const envs::TabularMdp> CatalogueMdp(const std::string& name) {
  static auto* cache = new std::map<std::string, std::shared_ptr<const envs::TabularMdp>>();
  if (auto it = cache->find(name); it != cache->end()) return it->second;
  auto entry = envs::FindCatalogueEntry(name);
  if (!entry.ok()) {
    ADD_FAILURE() << entry.status();
    return nullptr;
  }
  auto env = envs::BuildEnvironment((*entry)->spec);
  if (!env.ok()) {
    ADD_FAILURE() << name << ": " << env.status();
    return nullptr;
  }
  auto mdp = std::make_shared<const envs::TabularMdp>(std::move(env->mdp));
  (*cache)[name] = mdp;
  return mdp;
}

// The greedy exact optimum of `base` as a one-hot policy (the job softens it).
inline envs::PolicyTable OptimalPolicyOf(const std::string& base) {
  auto mdp = CatalogueMdp(base);
  if (mdp == nullptr) return {};
  auto solution = envs::SolveOptimal(*mdp);
  EXPECT_TRUE(solution.ok()) << solution.status();
  if (!solution.ok()) return {};
  return envs::PolicyTable::Deterministic(mdp->num_actions(), solution->greedy_actions);
}

struct JobOutcome {
  envs::PolicyTable pi_new;
  envs::PolicyTable pi_train;
  int64_t iterations = 0;
  int64_t env_steps = 0;
  std::string stop_reason;
  std::vector<IterationRecord> records;
};

// Runs a job on `mdp` from `pi_old` for at most `max_iterations` iterations (or until it stops)
// with a LocalBatchSource of `threads` threads. `optimal_return` turns on per-iteration exact
// evaluation; `base_mdp` gives the model fitness mode its prior, as erpo run does.
inline JobOutcome RunJob(std::shared_ptr<const envs::TabularMdp> mdp,
                         const envs::PolicyTable& pi_old, const ErpoParams& params, int threads,
                         int64_t max_iterations,
                         std::optional<double> optimal_return = std::nullopt,
                         rollout::LocalBatchSource* shared_source = nullptr,
                         std::shared_ptr<const envs::TabularMdp> base_mdp = nullptr) {
  JobOutcome outcome;
  AdaptationJob::Options options;
  options.params = params;
  options.mdp = mdp;
  options.pi_old = pi_old;
  options.optimal_return = optimal_return;
  options.base_mdp = std::move(base_mdp);  // the model fitness mode's prior
  auto job = AdaptationJob::Create(std::move(options));
  EXPECT_TRUE(job.ok()) << job.status();
  if (!job.ok()) return outcome;
  std::unique_ptr<rollout::LocalBatchSource> own_source;
  rollout::LocalBatchSource* source = shared_source;
  if (source == nullptr) {
    auto created = rollout::LocalBatchSource::Create(
        mdp, rollout::RolloutOptions{params.fitness_mode, params.gamma}, threads);
    EXPECT_TRUE(created.ok()) << created.status();
    if (!created.ok()) return outcome;
    own_source = *std::move(created);
    source = own_source.get();
  }
  while (!(*job)->done() && (*job)->iteration() < max_iterations) {
    auto record = (*job)->RunIteration(*source);
    EXPECT_TRUE(record.ok()) << record.status();
    if (!record.ok()) break;
    outcome.records.push_back(*record);
  }
  outcome.pi_new = (*job)->pi_new();
  outcome.pi_train = (*job)->ResultPolicy();
  outcome.iterations = (*job)->iteration();
  outcome.env_steps = (*job)->total_env_steps();
  outcome.stop_reason = (*job)->stop_reason();
  return outcome;
}

// Bit-for-bit equality of two policies (memcmp of the doubles, so -0.0 != 0.0 and NaNs count).
inline bool BitIdentical(const envs::PolicyTable& a, const envs::PolicyTable& b) {
  return a.num_states() == b.num_states() && a.num_actions() == b.num_actions() &&
         std::memcmp(a.data().data(), b.data().data(), a.data().size() * sizeof(double)) == 0;
}

}  // namespace erpo::core::testing_jobs

#endif  // ERPO_TESTS_CORE_JOB_HELPERS_H_
