// The paper's theorem as a property test: with exact fitness f(s, a) = q_pi(s, a) and positive
// rewards, one replicator update
//   pi'(s, a) = pi(s, a) (q(s, a) / qbar(s))^alpha / Z(s),   qbar(s) = sum_a pi(s, a) q(s, a),
// does not lower the value of any state.
//
// What holds exactly, and what is tested:
//  * The update always satisfies sum_a pi'(s,a) q(s,a) >= qbar(s) = v(s) for q > 0 and
//    alpha > 0 (pi' reweights pi by the increasing function q^alpha, and an increasing
//    reweighting cannot lower the mean of q: Chebyshev's association inequality). With q the
//    action values of pi itself, the policy improvement theorem turns that one-step inequality
//    into v_pi'(s) >= v_pi(s) for every s, provided q and v are the stationary action values,
//    i.e. the step cap never cuts an episode short.
//  * The oracle works with the step cap: it evaluates a stationary policy by backward induction
//    over t = T-1 .. 0, so its values are time-dependent, and the theorem does not carry over
//    to q_0 of a capped horizon in general (a stationary pi' improving on q_0 can be worse with
//    less time left). So the value test runs on two families where the cap has no effect:
//      - acyclic MDPs (every transition moves to a higher state or ends the episode) with the
//        cap equal to the number of states, so no episode is ever cut and q_0 is exactly the
//        stationary q;
//      - cyclic MDPs in which every action ends the episode with probability >= 1/2, with cap
//        64, so the cap changes values by at most 2^-64 of the largest return.
//    On a third family, cyclic with a binding cap and time-dependent rewards, only the exact
//    one-step inequality with q = q_0 is checked.
//  Values of the old and the new policy from every state come from the oracle's
//  ExpectedReturn (the MDP rebuilt with that state as its only start). q comes from a
//  backward induction written here, checked against the oracle's value of the same policy.
//  The update is the project's ReplicatorUpdate, fed BatchStatistics in which every pair of
//  every state is "seen" with fitness input x = q * 2^20 and phi(x) = x * 2^-20, so that
//  FixedSum's 2^-32 grid rounds q only at the 53rd significant bit.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "core/model_fitness.h"
#include "core/replicator.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "envs/random.h"
#include "envs/tabular_mdp.h"
#include "gtest/gtest.h"
#include "rollout/batch.h"
#include "rollout/rollout_engine.h"

namespace erpo::core {
namespace {

enum class Family { kAcyclic, kFastTerminating, kBindingCap };

struct OutcomeSpec {
  double probability;
  int next_state;
  envs::RewardTerm reward;
  bool terminal;
};

// A random MDP kept as its outcome lists, so it can be rebuilt with any start state.
struct RandomMdp {
  int num_states = 0;
  int num_actions = 0;
  int max_steps = 0;
  std::vector<std::vector<OutcomeSpec>> pairs;  // by s * A + a

  envs::TabularMdp Build(int start_state) const {
    envs::MdpBuilder b(num_states, num_actions, max_steps);
    for (int s = 0; s < num_states; ++s) {
      for (int a = 0; a < num_actions; ++a) {
        for (const OutcomeSpec& o : pairs[s * num_actions + a]) {
          b.AddOutcome(s, a, o.probability, o.next_state, o.reward, o.terminal);
        }
      }
    }
    b.AddStart(start_state, 1.0);
    auto mdp = std::move(b).Build();
    EXPECT_TRUE(mdp.ok()) << mdp.status();
    return mdp.ok() ? *std::move(mdp) : envs::TabularMdp{};
  }
};

// Positive rewards in [0.1, 1.1]; 1 to 3 outcomes per pair with random probabilities.
RandomMdp MakeRandomMdp(Family family, uint64_t seed) {
  envs::CounterRng rng(envs::StreamKey(seed, static_cast<uint64_t>(family)));
  RandomMdp m;
  m.num_states = 2 + static_cast<int>(rng.NextBelow(5));   // 2..6
  m.num_actions = 2 + static_cast<int>(rng.NextBelow(3));  // 2..4
  m.max_steps = family == Family::kAcyclic           ? m.num_states
                : family == Family::kFastTerminating ? 64
                                                     : 2 + static_cast<int>(rng.NextBelow(5));
  m.pairs.resize(static_cast<size_t>(m.num_states) * m.num_actions);
  for (int s = 0; s < m.num_states; ++s) {
    for (int a = 0; a < m.num_actions; ++a) {
      auto& outcomes = m.pairs[s * m.num_actions + a];
      const int branching = 1 + static_cast<int>(rng.NextBelow(3));
      std::vector<double> weights(branching);
      double total = 0.0;
      for (double& x : weights) total += (x = 0.05 + rng.NextDouble());
      // Fast-terminating pairs put half their mass on an extra terminal outcome.
      const double live_mass = family == Family::kFastTerminating ? 0.5 : 1.0;
      for (int i = 0; i < branching; ++i) {
        OutcomeSpec o{live_mass * weights[i] / total, 0,
                      envs::RewardTerm{0.1 + rng.NextDouble(), 0.0}, false};
        if (family == Family::kBindingCap && rng.NextBelow(2) == 0) {
          o.reward.per_step = -0.01;  // time-dependent; stays positive for t <= 6
        }
        if (family == Family::kAcyclic) {
          const int higher = m.num_states - 1 - s;  // states above s
          const uint64_t pick = rng.NextBelow(static_cast<uint64_t>(higher) + 1);
          if (pick == 0) {
            o.terminal = true;
          } else {
            o.next_state = s + static_cast<int>(pick);
          }
        } else {
          o.next_state = static_cast<int>(rng.NextBelow(static_cast<uint64_t>(m.num_states)));
          o.terminal = family == Family::kBindingCap && rng.NextBelow(6) == 0;
        }
        outcomes.push_back(o);
      }
      if (family == Family::kFastTerminating) {
        outcomes.push_back(
            OutcomeSpec{0.5, 0, envs::RewardTerm{0.1 + rng.NextDouble(), 0.0}, true});
      }
    }
  }
  return m;
}

// A random policy with every probability positive; some rows nearly deterministic.
envs::PolicyTable RandomPolicy(int num_states, int num_actions, uint64_t seed) {
  envs::CounterRng rng(envs::StreamKey(seed, 99));
  envs::PolicyTable pi(num_states, num_actions);
  for (int s = 0; s < num_states; ++s) {
    const bool peaked = rng.NextBelow(4) == 0;
    double total = 0.0;
    for (int a = 0; a < num_actions; ++a) {
      const double x = rng.NextDouble();
      total += (pi(s, a) = peaked ? 1e-3 + x * x * x * x : 0.02 + x);
    }
    for (int a = 0; a < num_actions; ++a) pi(s, a) /= total;
  }
  return pi;
}

struct ActionValues {
  std::vector<double> q;  // Q_0(s, a) of the policy, row-major
  std::vector<double> v;  // V_0(s)
};

// Backward induction over the step cap for a stationary policy, written independently of the
// oracle (which exposes only the start value of a policy).
ActionValues Evaluate(const envs::TabularMdp& mdp, const envs::PolicyTable& pi) {
  const int S = mdp.num_states();
  const int A = mdp.num_actions();
  ActionValues out;
  out.q.assign(static_cast<size_t>(S) * A, 0.0);
  out.v.assign(S, 0.0);
  std::vector<double> next(S, 0.0);
  for (int t = mdp.max_steps() - 1; t >= 0; --t) {
    for (int s = 0; s < S; ++s) {
      double v = 0.0;
      for (int a = 0; a < A; ++a) {
        double q = 0.0;
        for (const envs::Outcome& o : mdp.outcomes(s, a)) {
          q += o.probability * (mdp.Reward(o, t + 1) + (o.terminal ? 0.0 : next[o.next_state]));
        }
        out.q[static_cast<size_t>(s) * A + a] = q;
        v += pi(s, a) * q;
      }
      out.v[s] = v;
    }
    next = out.v;
  }
  return out;
}

constexpr double kFitnessScale = 1048576.0;  // 2^20: q * 2^20 keeps 52 bits on rollout::FixedSum's grid

// Statistics in which every pair of every state is seen once with fitness input q * 2^20.
rollout::BatchStatistics ExactStatistics(const ActionValues& values, int num_actions) {
  rollout::BatchStatistics stats;
  const int S = static_cast<int>(values.v.size());
  for (int s = 0; s < S; ++s) {
    rollout::VisitStat state{s, 1, {}};
    state.sum.Add(values.v[s] * kFitnessScale);
    stats.states.push_back(state);
    for (int a = 0; a < num_actions; ++a) {
      const int key = s * num_actions + a;
      rollout::VisitStat pair{key, 1, {}};
      pair.sum.Add(values.q[key] * kFitnessScale);
      stats.pairs.push_back(pair);
    }
  }
  stats.episodes = 1;
  return stats;
}

AffineFitness ExactFitness() {
  AffineFitness phi;
  phi.shift = 0.0;
  phi.scale = 1.0 / kFitnessScale;
  phi.offset = 0.0;
  return phi;
}

// The value of `pi` from every state, from the oracle.
std::vector<double> OracleValues(const RandomMdp& m, const envs::PolicyTable& pi) {
  std::vector<double> values(m.num_states);
  for (int s = 0; s < m.num_states; ++s) {
    auto value = envs::ExpectedReturn(m.Build(s), pi);
    EXPECT_TRUE(value.ok()) << value.status();
    values[s] = value.ok() ? *value : 0.0;
  }
  return values;
}

constexpr int kMdpsPerFamily = 200;
constexpr int kUpdatesPerMdp = 3;  // the theorem holds for each update, from any policy
constexpr double kRelativeTolerance = 1e-9;
const double kAlphas[] = {0.5, 1.0, 2.0, 3.0, 6.0};

// Runs the property on one family; returns how many updates raised the start state's value by
// more than 1e-6 (so the test can check it is not passing by changing nothing).
int CheckValuesNeverDecrease(Family family) {
  int strict_improvements = 0;
  for (int seed = 0; seed < kMdpsPerFamily; ++seed) {
    const RandomMdp m = MakeRandomMdp(family, static_cast<uint64_t>(seed));
    const envs::TabularMdp mdp = m.Build(0);
    envs::PolicyTable pi = RandomPolicy(m.num_states, m.num_actions, static_cast<uint64_t>(seed));
    const double alpha = kAlphas[seed % 5];
    for (int update = 0; update < kUpdatesPerMdp; ++update) {
      SCOPED_TRACE(testing::Message() << "seed " << seed << " update " << update << " alpha "
                                      << alpha << " S=" << m.num_states << " A=" << m.num_actions);
      const ActionValues values = Evaluate(mdp, pi);
      const std::vector<double> before = OracleValues(m, pi);
      for (int s = 0; s < m.num_states; ++s) {
        EXPECT_NEAR(values.v[s], before[s], 1e-12 * before[s])
            << "evaluator disagrees with oracle, state " << s;
      }
      envs::PolicyTable updated = pi;
      const ReplicatorResult result = ReplicatorUpdate(ExactStatistics(values, m.num_actions),
                                                       ExactFitness(), alpha, 0.0, &updated);
      EXPECT_EQ(static_cast<int>(result.updated_states.size()), m.num_states);
      const std::vector<double> after = OracleValues(m, updated);
      for (int s = 0; s < m.num_states; ++s) {
        EXPECT_GE(after[s], before[s] - kRelativeTolerance * before[s]) << "state " << s;
      }
      strict_improvements += after[0] > before[0] + 1e-6;
      pi = updated;
    }
  }
  return strict_improvements;
}

TEST(ReplicatorTheoremTest, ExactQUpdateNeverLowersAStateValueOnAcyclicMdps) {
  const int improved = CheckValuesNeverDecrease(Family::kAcyclic);
  // Most updates must actually improve, or the property would hold by doing nothing.
  EXPECT_GT(improved, kMdpsPerFamily * kUpdatesPerMdp / 2);
}

TEST(ReplicatorTheoremTest, ExactQUpdateNeverLowersAStateValueOnFastTerminatingMdps) {
  const int improved = CheckValuesNeverDecrease(Family::kFastTerminating);
  EXPECT_GT(improved, kMdpsPerFamily * kUpdatesPerMdp / 2);
}

// With a binding cap and time-dependent rewards only the one-step inequality with q = Q_0 is
// exact: sum_a pi'(s,a) Q_0(s,a) >= V_0(s) in every state.
TEST(ReplicatorTheoremTest, ExactQUpdateRaisesOneStepValueWithABindingCap) {
  for (int seed = 0; seed < kMdpsPerFamily; ++seed) {
    const RandomMdp m = MakeRandomMdp(Family::kBindingCap, static_cast<uint64_t>(seed));
    const envs::TabularMdp mdp = m.Build(0);
    const envs::PolicyTable pi =
        RandomPolicy(m.num_states, m.num_actions, static_cast<uint64_t>(seed));
    const double alpha = kAlphas[seed % 5];
    const ActionValues values = Evaluate(mdp, pi);
    envs::PolicyTable updated = pi;
    ReplicatorUpdate(ExactStatistics(values, m.num_actions), ExactFitness(), alpha, 0.0, &updated);
    for (int s = 0; s < m.num_states; ++s) {
      double one_step = 0.0;
      for (int a = 0; a < m.num_actions; ++a) {
        one_step += updated(s, a) * values.q[static_cast<size_t>(s) * m.num_actions + a];
      }
      EXPECT_GE(one_step, values.v[s] - kRelativeTolerance * values.v[s])
          << "seed " << seed << " state " << s << " alpha " << alpha;
    }
  }
}


// Model fitness on deterministic acyclic MDPs: once every reachable pair has been tried the
// empirical model is exact, so the fitness the update gets is the policy's own q (checked to
// 1e-9 relative plus the 2^-32 fixed-point grid against this file's backward induction), and the monotone-improvement property
// holds for model fitness as for exact q: no state's value drops. The transform is the
// project's min-max one (any increasing positive map of q keeps the property).
TEST(ReplicatorTheoremTest, ModelFitnessUpdateNeverLowersAStateValueOnDeterministicAcyclicMdps) {
  int strict_improvements = 0;
  int checked = 0;
  for (int seed = 0; seed < 60; ++seed) {
    RandomMdp m = MakeRandomMdp(Family::kAcyclic, static_cast<uint64_t>(seed));
    for (auto& outcomes : m.pairs) {  // deterministic: each pair keeps its first outcome
      outcomes.resize(1);
      outcomes[0].probability = 1.0;
    }
    auto mdp = std::make_shared<const envs::TabularMdp>(m.Build(0));
    const envs::PolicyTable pi = RandomPolicy(m.num_states, m.num_actions, static_cast<uint64_t>(seed));
    SCOPED_TRACE(testing::Message() << "seed " << seed << " S=" << m.num_states << " A=" << m.num_actions);
    auto compiled = rollout::CompiledMdp::Create(mdp);
    ASSERT_TRUE(compiled.ok());
    auto engine = rollout::RolloutEngine::Create(*compiled, {rollout::FitnessMode::kModel, 1.0});
    ASSERT_TRUE(engine.ok());
    rollout::PolicyCdf cdf(pi);
    EmpiricalModel model(mdp, 1.0, nullptr, 0.0);
    rollout::BatchStatistics batch;
    for (int64_t first = 0; first < 20000; first += 1000) {
      auto stats = (*engine)->SampleStatistics({&cdf, &cdf, 0.0}, {static_cast<uint64_t>(seed), 0, first, 1000});
      ASSERT_TRUE(stats.ok());
      model.Add(stats->transitions);
      batch.Merge(*stats);
    }
    // Every pair of every visited state tried (20000 episodes make a miss vanishingly rare).
    if (model.observed_pairs() != static_cast<int64_t>(batch.states.size()) * m.num_actions) continue;
    ++checked;
    const rollout::BatchStatistics fitness = model.Fitness(batch, pi, pi, 0.0);
    const ActionValues values = Evaluate(*mdp, pi);
    for (const rollout::VisitStat& pair : fitness.pairs) {
      const double q = values.q[static_cast<size_t>(pair.key)];
      // To rounding: the fitness travels on FixedSum's 2^-32 grid.
      EXPECT_NEAR(pair.sum.Mean(pair.count), q, 1e-9 * q + 0x1.0p-32) << "pair " << pair.key;
    }
    ErpoParams params;
    params.transform = FitnessTransformKind::kMinMax;
    params.kappa = 0.01;
    envs::PolicyTable updated = pi;
    ReplicatorUpdate(fitness, FitnessFor(params, fitness, 0.0), 2.0, 0.0, &updated);
    const std::vector<double> before = OracleValues(m, pi);
    const std::vector<double> after = OracleValues(m, updated);
    for (const rollout::VisitStat& state : batch.states) {
      EXPECT_GE(after[state.key], before[state.key] - kRelativeTolerance * before[state.key]) << "state " << state.key;
    }
    strict_improvements += after[0] > before[0] + 1e-6;
  }
  EXPECT_GT(checked, 50) << "too few MDPs had every reachable pair tried";
  EXPECT_GT(strict_improvements, checked / 2) << "the property would hold by changing nothing";
}

// The checker has teeth: the anti-replicator (alpha < 0, moving mass to worse actions) is
// caught lowering some state's value.
TEST(ReplicatorTheoremTest, NegativeExponentIsCaughtLoweringValues) {
  int lowered = 0;
  for (int seed = 0; seed < 20; ++seed) {
    const RandomMdp m = MakeRandomMdp(Family::kAcyclic, static_cast<uint64_t>(seed));
    const envs::PolicyTable pi =
        RandomPolicy(m.num_states, m.num_actions, static_cast<uint64_t>(seed));
    envs::PolicyTable updated = pi;
    ReplicatorUpdate(ExactStatistics(Evaluate(m.Build(0), pi), m.num_actions), ExactFitness(), -1.0,
                     0.0, &updated);
    const std::vector<double> before = OracleValues(m, pi);
    const std::vector<double> after = OracleValues(m, updated);
    for (int s = 0; s < m.num_states; ++s) lowered += after[s] < before[s] - 1e-6;
  }
  EXPECT_GT(lowered, 0);
}

// Why the value test avoids binding caps: with time-dependent values the update driven by Q_0
// can lower a state's capped value (about 1% of states of this family; up to ~6% of the value).
// This pins the reason the families above are chosen; if it ever stops finding a case, the
// comment at the top of this file needs revisiting.
TEST(ReplicatorTheoremTest, BindingCapCanLowerCappedValues) {
  int lowered = 0;
  for (int seed = 0; seed < 1000; ++seed) {
    const RandomMdp m = MakeRandomMdp(Family::kBindingCap, static_cast<uint64_t>(seed));
    const envs::PolicyTable pi =
        RandomPolicy(m.num_states, m.num_actions, static_cast<uint64_t>(seed));
    envs::PolicyTable updated = pi;
    ReplicatorUpdate(ExactStatistics(Evaluate(m.Build(0), pi), m.num_actions), ExactFitness(),
                     kAlphas[seed % 5], 0.0, &updated);
    const std::vector<double> before = OracleValues(m, pi);
    const std::vector<double> after = OracleValues(m, updated);
    for (int s = 0; s < m.num_states; ++s) lowered += after[s] < before[s] - 1e-6 * before[s];
  }
  EXPECT_GT(lowered, 0);
}

}  // namespace
}  // namespace erpo::core
