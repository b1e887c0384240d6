#ifndef ERPO_TESTS_EXPERIMENTS_BASELINES_LEARNER_TEST_HELPERS_H_
#define ERPO_TESTS_EXPERIMENTS_BASELINES_LEARNER_TEST_HELPERS_H_

// What the learner tests share: small MDPs, catalogue levels, exact optimality and the base
// solution as a warm start.

#include <memory>
#include <string>

#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "experiments/baselines/learner.h"
#include "gtest/gtest.h"

namespace erpo::baselines::testing_helpers {

inline std::shared_ptr<const envs::TabularMdp> BuildMdpFromText(const std::string& text) {
  auto spec = envs::ParseEnvironmentSpec(text);
  EXPECT_TRUE(spec.ok()) << spec.status();
  auto env = envs::BuildEnvironment(*spec);
  EXPECT_TRUE(env.ok()) << env.status();
  return std::make_shared<const envs::TabularMdp>(std::move(env->mdp));
}

inline std::shared_ptr<const envs::TabularMdp> Catalogue(const std::string& name) {
  auto entry = envs::FindCatalogueEntry(name);
  EXPECT_TRUE(entry.ok()) << entry.status();
  auto env = envs::BuildEnvironment((*entry)->spec);
  EXPECT_TRUE(env.ok()) << env.status();
  return std::make_shared<const envs::TabularMdp>(std::move(env->mdp));
}

// A 4x4 non-slippery FrozenLake with the paper's rewards (500 - t at the goal).
inline std::shared_ptr<const envs::TabularMdp> SmallLake() {
  return BuildMdpFromText("family: frozenlake\nslippery: false\nmap:\nSFFF\nFHFH\nFFFH\nHFFG\n");
}

inline double Optimality(const envs::TabularMdp& mdp, const envs::PolicyTable& policy) {
  auto optimum = envs::SolveOptimal(mdp);
  EXPECT_TRUE(optimum.ok()) << optimum.status();
  auto eta = envs::ExpectedReturn(mdp, policy);
  EXPECT_TRUE(eta.ok()) << eta.status();
  return *eta / optimum->optimal_return;
}

// The base's optimum softened as ERPO's pi_old, with V*_0 of the base.
inline WarmStart BaseWarmStart(const envs::TabularMdp& base) {
  auto optimum = envs::SolveOptimal(base);
  EXPECT_TRUE(optimum.ok()) << optimum.status();
  constexpr double kEpsSoft = 0.01;
  WarmStart warm;
  warm.policy =
      envs::PolicyTable(base.num_states(), base.num_actions(), kEpsSoft / base.num_actions());
  for (int s = 0; s < base.num_states(); ++s)
    warm.policy(s, optimum->greedy_actions[s]) += 1.0 - kEpsSoft;
  warm.values = optimum->values;
  warm.q_values = optimum->q_values;
  return warm;
}

}  // namespace erpo::baselines::testing_helpers

#endif  // ERPO_TESTS_EXPERIMENTS_BASELINES_LEARNER_TEST_HELPERS_H_
