#include "envs/oracle.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_replace.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/random.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/reference_sampler.h"
#include "tests/envs/test_helpers.h"

namespace erpo::envs {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using testing_helpers::BuildFromText;
using testing_helpers::CatalogueEnvironment;

// The slip chain: state 0 (start) and a dead goal, state 1; step cap 3.
//   action 0 "go":   with 0.5 reach the goal (terminal, reward 10 - t), with 0.5 stay (reward 0)
//   action 1 "wait": stay, reward 3
constexpr int kGo = 0;
constexpr int kWait = 1;

TabularMdp SlipChain(int max_steps = 3) {
  MdpBuilder b(2, 2, max_steps);
  b.AddOutcome(0, kGo, 0.5, 1, RewardTerm{10.0, -1.0}, true);
  b.AddOutcome(0, kGo, 0.5, 0, RewardTerm{}, false);
  b.AddOutcome(0, kWait, 1.0, 0, RewardTerm{3.0, 0.0}, false);
  b.AddDeadState(1);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  EXPECT_TRUE(mdp.ok()) << mdp.status();
  return mdp.ok() ? *std::move(mdp) : TabularMdp{};
}

// Backward induction by hand, V_3 = 0, the step at time t is step t + 1:
//   t = 2 (step 3): Q(go) = 0.5 * (10 - 3) + 0.5 * 0     = 3.5;  Q(wait) = 3 + 0   = 3    -> 3.5
//   t = 1 (step 2): Q(go) = 0.5 * (10 - 2) + 0.5 * 3.5   = 5.75; Q(wait) = 3 + 3.5 = 6.5  -> 6.5
//   t = 0 (step 1): Q(go) = 0.5 * (10 - 1) + 0.5 * 6.5   = 7.75; Q(wait) = 3 + 6.5 = 9.5  -> 9.5
// So V*_0(0) = 9.5 with the time-dependent plan wait, wait, go; the greedy action at t = 0 is
// wait.
// The catalogue's levels within the induction's default limit (not the 1000 x 1000 ones).
std::vector<std::string> SolvableLevels() {
  std::vector<std::string> names;
  for (const CatalogueEntry& entry : BuiltinCatalogue()) {
    if (entry.name.find("1000x1000") == std::string::npos) names.push_back(entry.name);
  }
  return names;
}

// On every catalogue level the optimum SolveOptimal returns (the shortest-path solution where
// the MDP allows it) is the induction's, double for double, and so is a deterministic policy's
// return by following paths.
TEST(OracleTest, ShortestPathOptimumIsTheInductionsOnEveryCatalogueLevel) {
  int deterministic = 0;
  for (const std::string& name : SolvableLevels()) {
    SCOPED_TRACE(name);
    const Environment* env = CatalogueEnvironment(name);
    ASSERT_NE(env, nullptr);
    const TabularMdp& mdp = env->mdp;
    auto fast = SolveOptimal(mdp);
    auto slow = SolveOptimalByInduction(mdp);
    ASSERT_TRUE(fast.ok() && slow.ok());
    EXPECT_EQ(fast->optimal_return, slow->optimal_return);
    EXPECT_EQ(fast->values, slow->values);
    EXPECT_EQ(fast->q_values, slow->q_values);
    EXPECT_EQ(fast->greedy_actions, slow->greedy_actions);
    auto followed = ExpectedReturn(mdp, slow->greedy_actions);
    auto induced = ExpectedReturn(mdp, PolicyTable::Deterministic(mdp.num_actions(), slow->greedy_actions));
    ASSERT_TRUE(followed.ok() && induced.ok());
    EXPECT_EQ(*followed, *induced);
    deterministic += mdp.deterministic() && mdp.certain();
  }
  EXPECT_GE(deterministic, 8);  // GridWorld and Minigrid levels: the fast path is exercised
}

// The induction written out plainly, outcome by outcome, as the oracle did before its loop for
// deterministic MDPs: V_T = 0, V_t(s) = sum_a pi(a|s) sum_o p_o (r_o(t + 1) + V_{t+1}(s'_o)).
double ReferenceExpectedReturn(const TabularMdp& mdp, const PolicyTable& policy) {
  std::vector<double> next(mdp.num_states(), 0.0), current(mdp.num_states(), 0.0);
  for (int t = mdp.max_steps() - 1; t >= 0; --t) {
    for (int s = 0; s < mdp.num_states(); ++s) {
      if (!mdp.is_live(s)) continue;
      double v = 0.0;
      for (int a = 0; a < mdp.num_actions(); ++a) {
        if (policy.row(s)[a] == 0.0) continue;
        double q = 0.0;
        for (const Outcome& o : mdp.outcomes(s, a)) {
          q += o.probability * (mdp.reward_terms()[o.reward_id].At(t + 1) + (o.terminal ? 0.0 : next[o.next_state]));
        }
        v += policy.row(s)[a] * q;
      }
      current[s] = v;
    }
    std::swap(next, current);
  }
  double eta = 0.0;
  for (size_t i = 0; i < mdp.start_states().size(); ++i) {
    eta += mdp.start_probabilities()[i] * next[mdp.start_states()[i]];
  }
  return eta;
}

// The oracle's loop for deterministic MDPs (no offsets or probabilities looked up) gives the
// plain induction's doubles, bit for bit, on every catalogue level, for a policy with zeros.
TEST(OracleTest, ExpectedReturnIsThePlainInductionsOnEveryCatalogueLevel) {
  std::mt19937_64 rng(7);
  int deterministic = 0;
  for (const std::string& name : SolvableLevels()) {
    SCOPED_TRACE(name);
    const Environment* env = CatalogueEnvironment(name);
    ASSERT_NE(env, nullptr);
    const TabularMdp& mdp = env->mdp;
    PolicyTable policy(mdp.num_states(), mdp.num_actions());
    for (int s = 0; s < mdp.num_states(); ++s) {  // random rows, a quarter of their entries 0
      double sum = 0.0;
      for (double& p : policy.row(s)) {
        p = rng() % 4 == 0 ? 0.0 : 1.0 + static_cast<double>(rng() % 1000);
        sum += p;
      }
      if (sum == 0.0) policy.row(s)[0] = sum = 1.0;
      for (double& p : policy.row(s)) p /= sum;
    }
    auto exact = ExpectedReturn(mdp, policy);
    ASSERT_TRUE(exact.ok()) << exact.status();
    EXPECT_EQ(*exact, ReferenceExpectedReturn(mdp, policy));
    deterministic += mdp.deterministic() && mdp.certain();
  }
  EXPECT_GE(deterministic, 8);
}

// The 10^6-state GridWorld, 8e10 outcome evaluations for the induction, solves with the default
// limit: the shortest-path solution has none.
TEST(OracleTest, MillionStateGridWorldSolvesWithoutTheInduction) {
  auto entry = FindCatalogueEntry("gridworld/1000x1000-base");
  ASSERT_TRUE(entry.ok());
  auto env = BuildEnvironment((*entry)->spec);
  ASSERT_TRUE(env.ok()) << env.status();
  EXPECT_FALSE(SolveOptimalByInduction(env->mdp).ok());
  auto solution = SolveOptimal(env->mdp);
  ASSERT_TRUE(solution.ok()) << solution.status();
  EXPECT_GT(solution->optimal_return, 0.0);
  EXPECT_LE(solution->optimal_return, env->mdp.max_steps());
  auto followed = ExpectedReturn(env->mdp, solution->greedy_actions);
  ASSERT_TRUE(followed.ok()) << followed.status();
  EXPECT_EQ(*followed, solution->optimal_return);  // the greedy policy attains it from every start
}

TEST(OracleTest, OptimalityIsAtMostOneForEitherSign) {
  EXPECT_DOUBLE_EQ(Optimality(250.0, 500.0), 0.5);
  EXPECT_DOUBLE_EQ(Optimality(500.0, 500.0), 1.0);
  // Costs: twice the optimum's cost is 0.5, not 2.
  EXPECT_DOUBLE_EQ(Optimality(-26.0, -13.0), 0.5);
  EXPECT_DOUBLE_EQ(Optimality(-13.0, -13.0), 1.0);
  EXPECT_LT(Optimality(-17.0, -13.0), 1.0);
  EXPECT_GT(Optimality(-17.0, -13.0), Optimality(-1700.0, -13.0));
  EXPECT_FALSE(OptimalityDefined(0.0));
  EXPECT_TRUE(OptimalityDefined(-1e-9));
}

TEST(OracleTest, SolvesTheSlipChainByHand) {
  const TabularMdp mdp = SlipChain();
  auto solution = SolveOptimal(mdp);
  ASSERT_TRUE(solution.ok()) << solution.status();
  EXPECT_DOUBLE_EQ(solution->optimal_return, 9.5);
  ASSERT_EQ(solution->values.size(), 2u);
  EXPECT_DOUBLE_EQ(solution->values[0], 9.5);
  EXPECT_EQ(solution->values[1], 0.0);  // dead: never entered except by a terminal step
  EXPECT_EQ(solution->greedy_actions[0], kWait);
}

// Stationary policies of the slip chain, by hand:
//   always wait: 3 + 3 + 3 = 9.
//   always go:   step 1: 0.5 * 9 + 0.5 * (step 2: 0.5 * 8 + 0.5 * (step 3: 0.5 * 7))
//              = 4.5 + 0.5 * (4 + 1.75) = 7.375.
//   50/50:       t = 2: 0.5 * 3.5 + 0.5 * 3 = 3.25
//                t = 1: Q(go) = 4 + 0.5 * 3.25 = 5.625, Q(wait) = 3 + 3.25 = 6.25 -> 5.9375
//                t = 0: Q(go) = 4.5 + 0.5 * 5.9375 = 7.46875, Q(wait) = 8.9375 -> 8.203125
// The best stationary policy (9) is below the time-dependent optimum (9.5).
TEST(OracleTest, ExpectedReturnOfStationaryPoliciesByHand) {
  const TabularMdp mdp = SlipChain();
  auto wait = ExpectedReturn(mdp, std::vector<int>{kWait, kWait});
  ASSERT_TRUE(wait.ok()) << wait.status();
  EXPECT_DOUBLE_EQ(*wait, 9.0);
  auto go = ExpectedReturn(mdp, std::vector<int>{kGo, kGo});
  ASSERT_TRUE(go.ok()) << go.status();
  EXPECT_DOUBLE_EQ(*go, 7.375);

  PolicyTable half = PolicyTable::Uniform(2, 2);
  auto mixed = ExpectedReturn(mdp, half);
  ASSERT_TRUE(mixed.ok()) << mixed.status();
  EXPECT_DOUBLE_EQ(*mixed, 8.203125);

  // The table form of a deterministic policy agrees with the action-list form.
  auto table = ExpectedReturn(mdp, PolicyTable::Deterministic(2, std::vector<int>{kGo, kGo}));
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_DOUBLE_EQ(*table, 7.375);
}

TEST(OracleTest, StepCapOfOneAndLonger) {
  // Cap 1: Q(go) = 0.5 * 9 = 4.5 > Q(wait) = 3: the optimum is 4.5 and the greedy action go.
  auto one = SolveOptimal(SlipChain(1));
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_DOUBLE_EQ(one->optimal_return, 4.5);
  EXPECT_EQ(one->greedy_actions[0], kGo);
  // Cap 5, always wait: 5 x 3 = 15.
  auto wait = ExpectedReturn(SlipChain(5), std::vector<int>{kWait, kWait});
  ASSERT_TRUE(wait.ok()) << wait.status();
  EXPECT_DOUBLE_EQ(*wait, 15.0);
}

TEST(OracleTest, StartDistributionWeightsTheValues) {
  // Two live states with their own constant rewards and a 0.25 / 0.75 start:
  //   state 0: reward 4 a step, stays; state 1: reward -2 a step, stays; cap 2.
  //   V(0) = 8, V(1) = -4; eta = 0.25 * 8 + 0.75 * -4 = -1.
  MdpBuilder b(2, 1, 2);
  b.AddOutcome(0, 0, 1.0, 0, RewardTerm{4.0, 0.0}, false);
  b.AddOutcome(1, 0, 1.0, 1, RewardTerm{-2.0, 0.0}, false);
  b.AddStart(0, 0.25);
  b.AddStart(1, 0.75);
  auto mdp = std::move(b).Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  auto solution = SolveOptimal(*mdp);
  ASSERT_TRUE(solution.ok()) << solution.status();
  EXPECT_THAT(solution->values, ElementsAre(8.0, -4.0));
  EXPECT_DOUBLE_EQ(solution->optimal_return, -1.0);
}

TEST(OracleTest, GreedyActionsOnANonSlipperyLake) {
  // Gymnasium's 4x4 map, deterministic; a shortest way from 0 to 15 avoiding the holes has 6
  // steps (0 -> 4 -> 8 -> 9 -> 13 -> 14 -> 15, or 0 -> 1 -> 2 -> 6 -> 10 -> 14 -> 15), so the
  // optimum is 500 - 6 = 494. At 0, Down and Right tie: the lowest id, Down (1), wins.
  auto env = BuildFromText("family: frozenlake\nslippery: false\nmap:\nSFFF\nFHFH\nFFFH\nHFFG\n");
  ASSERT_TRUE(env.ok()) << env.status();
  auto solution = SolveOptimal(env->mdp);
  ASSERT_TRUE(solution.ok()) << solution.status();
  EXPECT_DOUBLE_EQ(solution->optimal_return, 494.0);
  namespace fl = frozen_lake_action;
  EXPECT_EQ(solution->greedy_actions[0], fl::kDown);
  EXPECT_EQ(solution->greedy_actions[14], fl::kRight);  // 14 -> 15
  EXPECT_EQ(solution->greedy_actions[10], fl::kDown);   // 10 -> 14 (Right is the hole 11)
  EXPECT_EQ(solution->greedy_actions[9], fl::kDown);    // 9 -> 13 and 9 -> 10 tie: Down
  // From 14 one step is left: V(14) = 500 - 1.
  EXPECT_DOUBLE_EQ(solution->values[14], 499.0);
  auto greedy = ExpectedReturn(env->mdp, solution->greedy_actions);
  ASSERT_TRUE(greedy.ok()) << greedy.status();
  EXPECT_DOUBLE_EQ(*greedy, 494.0);
}

TEST(OracleTest, HandCountedOptimaOfCatalogueBases) {
  // CliffWalking: up, 11 x right, down = 13 steps; 12 cost -1, the last earns +500: 488.
  // Empty 8x8 (wallslava/base): from (1,1) facing east, 5 forward, turn right, 5 forward = 11
  // steps: 2000 - 11 = 1989.
  // DistShift1: turn right, 2 forward (below the lava rows y = 1, 2), turn left, 6 forward,
  // turn left, 2 forward = 13 steps: 2000 - 13 = 1987.
  const std::pair<const char*, double> cases[] = {
      {"cliffwalking/base", 488.0}, {"wallslava/base", 1989.0}, {"distshift/base", 1987.0}};
  for (const auto& [name, optimum] : cases) {
    const Environment* env = CatalogueEnvironment(name);
    ASSERT_NE(env, nullptr);
    auto solution = SolveOptimal(env->mdp);
    ASSERT_TRUE(solution.ok()) << solution.status();
    EXPECT_DOUBLE_EQ(solution->optimal_return, optimum) << name;
  }
}

TEST(OracleTest, RefusesWorkOverTheLimit) {
  const TabularMdp mdp = SlipChain();
  // Live state 0 has 2 + 1 = 3 outcomes; 3 steps: 9 outcome evaluations (the dead state is
  // not counted).
  EXPECT_EQ(OracleWork(mdp), 9);
  OracleOptions tight;
  tight.max_work = 8;
  auto solution = SolveOptimal(mdp, tight);
  ASSERT_FALSE(solution.ok());
  EXPECT_EQ(solution.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(solution.status().message(),
              ::testing::AllOf(HasSubstr("exact oracle skipped"), HasSubstr("9 outcome"),
                               HasSubstr("limit of 8")));
  auto policy_return = ExpectedReturn(mdp, PolicyTable::Uniform(2, 2), tight);
  EXPECT_EQ(policy_return.status().code(), absl::StatusCode::kResourceExhausted);
  auto action_return = ExpectedReturn(mdp, std::vector<int>{0, 0}, tight);
  EXPECT_EQ(action_return.status().code(), absl::StatusCode::kResourceExhausted);
  tight.max_work = 9;
  EXPECT_TRUE(SolveOptimal(mdp, tight).ok());
}

// Its induction is over the default limit, so a stochastic policy's evaluation is refused; the
// optimum is not (the shortest-path solution).
TEST(OracleTest, TheThousandByThousandWorldIsOverTheDefaultLimit) {
  const Environment* env = CatalogueEnvironment("gridworld/1000x1000");
  ASSERT_NE(env, nullptr);
  EXPECT_GT(OracleWork(env->mdp), OracleOptions{}.max_work);
  auto uniform = ExpectedReturn(env->mdp, PolicyTable::Uniform(env->mdp.num_states(), env->mdp.num_actions()));
  EXPECT_EQ(uniform.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(SolveOptimalByInduction(env->mdp).status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_TRUE(SolveOptimal(env->mdp).ok());
}

TEST(OracleTest, RejectsPoliciesOfTheWrongShape) {
  const TabularMdp mdp = SlipChain();
  EXPECT_FALSE(ExpectedReturn(mdp, PolicyTable::Uniform(3, 2)).ok());
  EXPECT_FALSE(ExpectedReturn(mdp, PolicyTable::Uniform(2, 3)).ok());
  EXPECT_FALSE(ExpectedReturn(mdp, PolicyTable(2, 2, 0.0)).ok());  // rows sum to 0
  EXPECT_FALSE(ExpectedReturn(mdp, std::vector<int>{0}).ok());
  auto out_of_range = ExpectedReturn(mdp, std::vector<int>{0, 2});
  ASSERT_FALSE(out_of_range.ok());
  EXPECT_THAT(out_of_range.status().message(), HasSubstr("action 2 out of range"));
  EXPECT_FALSE(ExpectedReturn(mdp, std::vector<int>{-1, 0}).ok());
}

TEST(OracleTest, Optimality) {
  EXPECT_DOUBLE_EQ(Optimality(9.0, 9.5), 9.0 / 9.5);
  EXPECT_DOUBLE_EQ(Optimality(494.0, 494.0), 1.0);
  EXPECT_DOUBLE_EQ(Optimality(-100.0, 400.0), -0.25);
}

// ---------------------------------------------------------------------------------------------
// Monte Carlo: on every catalogue level the oracle can solve, the mean sampled return under a
// policy matches ExpectedReturn within 4 standard errors, for the oracle's greedy policy and the
// uniform random one. The 1000 x 1000 pair is over the oracle's limit and is left out.

struct McResult {
  double mean = 0.0;
  double standard_error = 0.0;
};

McResult SampleMean(const TabularMdp& mdp, const PolicyTable& policy, int episodes,
                    uint64_t key) {
  CounterRng rng(key);
  double sum = 0.0;
  double sum_sq = 0.0;
  for (int i = 0; i < episodes; ++i) {
    const SampledEpisode e = SampleEpisode(mdp, policy, rng);
    EXPECT_LE(e.steps, mdp.max_steps());
    sum += e.total_return;
    sum_sq += e.total_return * e.total_return;
  }
  const double n = episodes;
  const double mean = sum / n;
  const double variance = std::max(0.0, (sum_sq - n * mean * mean) / (n - 1.0));
  return {mean, std::sqrt(variance / n)};
}

// The exact mean and variance of an episode's return under `policy`, by a backward induction
// written here independently of the oracle. With G_t the return from time t, r the reward of
// the step taken at time t (the (t+1)-th) and s' the next state:
//   E[G_t]   = sum_a pi(a) sum_o p (r + [not terminal] E[G_{t+1}(s')])
//   E[G_t^2] = sum_a pi(a) sum_o p (r^2 + [not terminal] (2 r E[G_{t+1}(s')] + E[G_{t+1}^2(s')]))
// and the variance over the start distribution is E[G_0^2] - E[G_0]^2.
struct Moments {
  double mean = 0.0;
  double variance = 0.0;
};

Moments ReturnMoments(const TabularMdp& mdp, const PolicyTable& policy) {
  const int S = mdp.num_states();
  const int A = mdp.num_actions();
  std::vector<double> m1(S, 0.0), m2(S, 0.0), next1(S, 0.0), next2(S, 0.0);
  for (int t = mdp.max_steps() - 1; t >= 0; --t) {
    for (int s = 0; s < S; ++s) {
      double e1 = 0.0;
      double e2 = 0.0;
      for (int a = 0; a < A; ++a) {
        const double pi = policy(s, a);
        if (pi == 0.0) continue;
        for (const Outcome& o : mdp.outcomes(s, a)) {
          const double r = mdp.Reward(o, t + 1);
          const double g1 = o.terminal ? 0.0 : next1[o.next_state];
          const double g2 = o.terminal ? 0.0 : next2[o.next_state];
          e1 += pi * o.probability * (r + g1);
          e2 += pi * o.probability * (r * r + 2.0 * r * g1 + g2);
        }
      }
      m1[s] = e1;
      m2[s] = e2;
    }
    std::swap(m1, next1);
    std::swap(m2, next2);
  }
  Moments moments;
  double second = 0.0;
  for (size_t i = 0; i < mdp.start_states().size(); ++i) {
    moments.mean += mdp.start_probabilities()[i] * next1[mdp.start_states()[i]];
    second += mdp.start_probabilities()[i] * next2[mdp.start_states()[i]];
  }
  moments.variance = std::max(0.0, second - moments.mean * moments.mean);
  return moments;
}

// |sample mean - exact| within 4 standard errors. The standard error is the larger of the
// sample's and the exact one: a rare large return (a random walk that finds the goal once in
// 10^5 episodes) is often absent from the sample, whose standard error is then 0.
void ExpectWithinFourStandardErrors(const McResult& mc, double exact, const Moments& moments,
                                    int episodes, double scale, const std::string& what) {
  const double exact_se = std::sqrt(moments.variance / episodes);
  // A sliver of slack for deterministic cases, where both standard errors are 0.
  const double tolerance = 4.0 * std::max(mc.standard_error, exact_se) + 1e-9 * scale;
  EXPECT_NEAR(mc.mean, exact, tolerance)
      << what << ": sample standard error " << mc.standard_error << ", exact " << exact_se;
}

TEST(OracleTest, ReferenceMomentsOfTheSlipChain) {
  // Always go, cap 3: the goal at step 1, 2 or 3 with probability 1/2, 1/4, 1/8 (returns 9, 8,
  // 7), else 0 (1/8). Mean 7.375; E[G^2] = 81/2 + 64/4 + 49/8 = 62.625; variance
  // 62.625 - 7.375^2 = 8.234375.
  const Moments m = ReturnMoments(SlipChain(), PolicyTable::Deterministic(2, std::vector<int>{0, 0}));
  EXPECT_DOUBLE_EQ(m.mean, 7.375);
  EXPECT_DOUBLE_EQ(m.variance, 8.234375);
}

// Level names except the 1000 x 1000 pair.
std::string TestName(const ::testing::TestParamInfo<std::string>& param) {
  return absl::StrReplaceAll(param.param, {{"/", "_"}, {"-", "_"}});
}

class OracleCatalogueTest : public ::testing::TestWithParam<std::string> {};

TEST_P(OracleCatalogueTest, MonteCarloAgreesWithExpectedReturn) {
  const Environment* env = CatalogueEnvironment(GetParam());
  ASSERT_NE(env, nullptr);
  const TabularMdp& mdp = env->mdp;
  auto solution = SolveOptimal(mdp);
  ASSERT_TRUE(solution.ok()) << solution.status();

  const PolicyTable greedy = PolicyTable::Deterministic(mdp.num_actions(), solution->greedy_actions);
  const PolicyTable uniform = PolicyTable::Uniform(mdp.num_states(), mdp.num_actions());
  auto greedy_return = ExpectedReturn(mdp, greedy);
  auto uniform_return = ExpectedReturn(mdp, uniform);
  ASSERT_TRUE(greedy_return.ok()) << greedy_return.status();
  ASSERT_TRUE(uniform_return.ok()) << uniform_return.status();
  // No stationary policy beats the optimum.
  EXPECT_LE(*greedy_return, solution->optimal_return + 1e-9 * mdp.return_scale());
  EXPECT_LE(*uniform_return, solution->optimal_return + 1e-9 * mdp.return_scale());

  // Episodes: a few thousand on the small maps; the 100 x 100 world's random walks run the
  // whole 2000-step cap, so fewer there.
  const bool large = mdp.num_states() > 1000;
  const int greedy_episodes = large ? 1000 : 4000;
  const int uniform_episodes = large ? 400 : 2000;
  const uint64_t seed = std::hash<std::string>{}(GetParam());
  const double scale = mdp.return_scale();
  const Moments greedy_moments = ReturnMoments(mdp, greedy);
  const Moments uniform_moments = ReturnMoments(mdp, uniform);
  // The oracle and the reference induction agree on the mean.
  EXPECT_NEAR(greedy_moments.mean, *greedy_return, 1e-9 * scale);
  EXPECT_NEAR(uniform_moments.mean, *uniform_return, 1e-9 * scale);
  ExpectWithinFourStandardErrors(SampleMean(mdp, greedy, greedy_episodes, StreamKey(seed, 1)),
                                 *greedy_return, greedy_moments, greedy_episodes, scale,
                                 "greedy policy");
  ExpectWithinFourStandardErrors(SampleMean(mdp, uniform, uniform_episodes, StreamKey(seed, 2)),
                                 *uniform_return, uniform_moments, uniform_episodes, scale,
                                 "uniform policy");
}

INSTANTIATE_TEST_SUITE_P(Catalogue, OracleCatalogueTest, ::testing::ValuesIn(SolvableLevels()),
                         TestName);

}  // namespace
}  // namespace erpo::envs
