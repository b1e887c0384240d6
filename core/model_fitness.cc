#include "core/model_fitness.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "Eigen/SparseCore"
#include "absl/strings/str_cat.h"

namespace erpo::core {
namespace {

using SparseRows = Eigen::SparseMatrix<double, Eigen::RowMajor, int32_t>;

// One outcome of a model pair: where it leads and what it pays, with its (pseudo-)count.
struct ModelOutcome {
  int32_t next_state;
  envs::RewardTerm reward;
  bool terminal;
  double weight;
};

bool SameOutcome(const ModelOutcome& a, int32_t next_state, const envs::RewardTerm& reward, bool terminal) {
  return a.next_state == next_state && a.reward == reward && a.terminal == terminal;
}

}  // namespace

EmpiricalModel::EmpiricalModel(std::shared_ptr<const envs::TabularMdp> mdp, double gamma,
                               std::shared_ptr<const envs::TabularMdp> prior_mdp, double prior_weight)
    : mdp_(std::move(mdp)),
      gamma_(gamma),
      prior_mdp_(prior_weight > 0.0 ? std::move(prior_mdp) : nullptr),
      prior_weight_(prior_mdp_ != nullptr ? prior_weight : 0.0) {}

void EmpiricalModel::Add(const std::vector<rollout::TransitionCount>& counts) {
  if (counts.empty()) return;
  counts_ = rollout::MergeTransitionCounts(counts_, counts);
}

bool EmpiricalModel::FullPrior() const {
  return static_cast<double>(mdp_->num_pairs()) * mdp_->max_steps() <= kFullPriorWork;
}

int64_t EmpiricalModel::observed_pairs() const {
  int64_t pairs = 0;
  for (size_t i = 0; i < counts_.size(); ++i) pairs += i == 0 || counts_[i].pair != counts_[i - 1].pair;
  return pairs;
}

rollout::BatchStatistics EmpiricalModel::Fitness(const rollout::BatchStatistics& batch,
                                                 const envs::PolicyTable& pi_old, const envs::PolicyTable& pi_new,
                                                 double w) const {
  const envs::TabularMdp& mdp = *mdp_;
  const int num_actions = mdp.num_actions();
  const auto terms = mdp.reward_terms();

  // 1. The model's pairs in pair order, each with its outcomes' probabilities.
  std::vector<int32_t> pair_key;        // model pair j -> pair index s * A + a
  std::vector<int32_t> outcome_begin;   // model pair j's outcomes [begin[j], begin[j + 1])
  std::vector<ModelOutcome> outcomes;
  outcome_begin.push_back(0);
  size_t c = 0;
  std::vector<ModelOutcome> pair_outcomes;
  auto add_pair = [&](int32_t pair) {
    pair_outcomes.clear();
    for (; c < counts_.size() && counts_[c].pair == pair; ++c) {
      const rollout::TransitionCount& t = counts_[c];
      pair_outcomes.push_back(ModelOutcome{t.next_state, terms[t.reward_id], t.terminal, static_cast<double>(t.count)});
    }
    if (prior_mdp_ != nullptr) {
      // The prior counts only where every observed outcome is one the base has.
      const envs::TabularMdp& base = *prior_mdp_;
      const auto base_terms = base.reward_terms();
      bool agrees = true;
      for (size_t i = 0; i < pair_outcomes.size() && agrees; ++i) {
        bool found = false;
        for (uint32_t o = base.outcome_begin(pair); o < base.outcome_end(pair) && !found; ++o) {
          const envs::Transition& e = base.transitions()[o];
          found = SameOutcome(pair_outcomes[i], e.next_state, base_terms[e.reward_id], e.terminal);
        }
        agrees = found;
      }
      if (agrees) {
        for (uint32_t o = base.outcome_begin(pair); o < base.outcome_end(pair); ++o) {
          const envs::Transition& e = base.transitions()[o];
          const double pseudo = prior_weight_ * base.probability(o);
          bool merged = false;
          for (size_t i = 0; i < pair_outcomes.size() && !merged; ++i) {
            if (SameOutcome(pair_outcomes[i], e.next_state, base_terms[e.reward_id], e.terminal)) {
              pair_outcomes[i].weight += pseudo;
              merged = true;
            }
          }
          if (!merged) pair_outcomes.push_back(ModelOutcome{e.next_state, base_terms[e.reward_id], e.terminal, pseudo});
        }
      }
    }
    if (pair_outcomes.empty()) return;
    pair_key.push_back(pair);
    outcomes.insert(outcomes.end(), pair_outcomes.begin(), pair_outcomes.end());
    outcome_begin.push_back(static_cast<int32_t>(outcomes.size()));
  };
  if (prior_mdp_ != nullptr && FullPrior()) {
    for (int32_t pair = 0; pair < mdp.num_pairs(); ++pair) add_pair(pair);
  } else if (prior_mdp_ != nullptr) {
    // Too large for the whole prior every iteration: its pairs of the states observed so far
    // (acted in, or reached), in pair order.
    std::vector<int32_t> observed;
    observed.reserve(2 * counts_.size());
    for (const rollout::TransitionCount& t : counts_) {
      observed.push_back(t.pair / num_actions);
      observed.push_back(t.next_state);
    }
    std::sort(observed.begin(), observed.end());
    observed.erase(std::unique(observed.begin(), observed.end()), observed.end());
    for (const int32_t state : observed) {
      for (int a = 0; a < num_actions; ++a) add_pair(state * num_actions + a);
    }
  } else {
    while (c < counts_.size()) add_pair(counts_[c].pair);
  }
  const int32_t num_model_pairs = static_cast<int32_t>(pair_key.size());

  // 2. The model's states: those with a model pair, in state order.
  std::vector<int32_t> state_key;
  std::vector<int32_t> state_pairs_begin;  // state i's model pairs [begin[i], begin[i + 1])
  for (int32_t j = 0; j < num_model_pairs; ++j) {
    const int32_t s = pair_key[j] / num_actions;
    if (state_key.empty() || state_key.back() != s) {
      state_key.push_back(s);
      state_pairs_begin.push_back(j);
    }
  }
  state_pairs_begin.push_back(num_model_pairs);
  const int32_t num_model_states = static_cast<int32_t>(state_key.size());
  auto state_index = [&](int32_t s) -> int32_t {
    const auto it = std::lower_bound(state_key.begin(), state_key.end(), s);
    return it != state_key.end() && *it == s ? static_cast<int32_t>(it - state_key.begin()) : -1;
  };

  // 3. The estimated table: P (pairs x states, continuing outcomes only; a state outside the
  // model is worth 0), the expected reward's constant and per-step parts, and the policy Pi
  // (states x pairs) renormalised over the tried actions.
  Eigen::VectorXd reward_constant(num_model_pairs);
  Eigen::VectorXd reward_per_step(num_model_pairs);
  std::vector<Eigen::Triplet<double, int32_t>> entries;
  entries.reserve(outcomes.size());
  for (int32_t j = 0; j < num_model_pairs; ++j) {
    double total = 0.0;
    for (int32_t o = outcome_begin[j]; o < outcome_begin[j + 1]; ++o) total += outcomes[o].weight;
    double rc = 0.0;
    double rd = 0.0;
    for (int32_t o = outcome_begin[j]; o < outcome_begin[j + 1]; ++o) {
      const ModelOutcome& m = outcomes[o];
      const double p = m.weight / total;
      rc += p * m.reward.constant;
      rd += p * m.reward.per_step;
      if (m.terminal) continue;
      const int32_t next = state_index(m.next_state);
      if (next >= 0) entries.emplace_back(j, next, p);
    }
    reward_constant[j] = rc;
    reward_per_step[j] = rd;
  }
  SparseRows transition(num_model_pairs, num_model_states);
  transition.setFromTriplets(entries.begin(), entries.end());
  entries.clear();
  for (int32_t i = 0; i < num_model_states; ++i) {
    const absl::Span<const double> old_row = pi_old.row(state_key[i]);
    const absl::Span<const double> new_row = pi_new.row(state_key[i]);
    double total = 0.0;
    for (int32_t j = state_pairs_begin[i]; j < state_pairs_begin[i + 1]; ++j) {
      const int a = pair_key[j] % num_actions;
      total += w * old_row[a] + (1.0 - w) * new_row[a];
    }
    for (int32_t j = state_pairs_begin[i]; j < state_pairs_begin[i + 1]; ++j) {
      const int a = pair_key[j] % num_actions;
      const double p = w * old_row[a] + (1.0 - w) * new_row[a];
      // Tried actions the policy never takes: split evenly, so the state still has a value.
      entries.emplace_back(i, j, total > 0.0 ? p / total : 1.0 / (state_pairs_begin[i + 1] - state_pairs_begin[i]));
    }
  }
  SparseRows policy(num_model_states, num_model_pairs);
  policy.setFromTriplets(entries.begin(), entries.end());

  // 4. What the update asks for: for each state of the batch, at its mean first-visit step,
  // its value and the value of every action the model has for it (tried in any iteration, not
  // only this batch's: an action that was good once keeps its estimate while it is rare).
  // Visited from the last step down.
  struct Request {
    int32_t step;
    int32_t state;   // model state
    size_t output;   // position in the batch's state list
  };
  std::vector<Request> requests;
  requests.reserve(batch.states.size());
  const int max_steps = mdp.max_steps();
  for (size_t i = 0; i < batch.states.size(); ++i) {
    const rollout::VisitStat& v = batch.states[i];
    const int32_t step = static_cast<int32_t>(
        std::clamp(std::lround(v.sum.Mean(v.count)), 0L, static_cast<long>(max_steps - 1)));
    const int32_t index = state_index(v.key);
    if (index >= 0) requests.push_back(Request{step, index, i});
  }
  std::sort(requests.begin(), requests.end(), [](const Request& a, const Request& b) {
    return a.step != b.step ? a.step > b.step : a.output < b.output;
  });

  // 5. Backward induction over the model: q_t = r(t + 1) + gamma P v_{t+1}, v_t = Pi q_t,
  // v_T = 0, down to the earliest step asked for.
  std::vector<double> state_x(batch.states.size(), 0.0);
  std::vector<double> pair_x(static_cast<size_t>(num_model_pairs), 0.0);
  std::vector<int32_t> state_of_output(batch.states.size(), -1);
  Eigen::VectorXd value = Eigen::VectorXd::Zero(num_model_states);
  Eigen::VectorXd q(num_model_pairs);
  Eigen::VectorXd continuation(num_model_pairs);
  size_t next_request = 0;
  const int32_t lowest_step = requests.empty() ? max_steps : requests.back().step;
  for (int32_t t = max_steps - 1; t >= lowest_step; --t) {
    // Into buffers sized once: no allocation a step.
    continuation.noalias() = transition * value;
    q = reward_constant + static_cast<double>(t + 1) * reward_per_step + gamma_ * continuation;
    value.noalias() = policy * q;
    for (; next_request < requests.size() && requests[next_request].step == t; ++next_request) {
      const Request& r = requests[next_request];
      state_x[r.output] = value[r.state];
      state_of_output[r.output] = r.state;
      for (int32_t j = state_pairs_begin[r.state]; j < state_pairs_begin[r.state + 1]; ++j) pair_x[j] = q[j];
    }
  }

  rollout::BatchStatistics out;
  out.episodes = batch.episodes;
  out.steps = batch.steps;
  out.return_sum = batch.return_sum;
  out.return_square_sum = batch.return_square_sum;
  out.states.reserve(batch.states.size());
  for (size_t i = 0; i < batch.states.size(); ++i) {
    rollout::VisitStat state{batch.states[i].key, 1, {}};
    state.sum.Add(state_x[i]);
    out.states.push_back(state);
    const int32_t m = state_of_output[i];
    if (m < 0) continue;
    for (int32_t j = state_pairs_begin[m]; j < state_pairs_begin[m + 1]; ++j) {
      rollout::VisitStat pair{pair_key[j], 1, {}};
      pair.sum.Add(pair_x[j]);
      out.pairs.push_back(pair);
      out.min_value = std::min(out.min_value, pair_x[j]);
      out.max_value = std::max(out.max_value, pair_x[j]);
    }
  }
  return out;
}

void EmpiricalModel::AppendTo(std::string* out) const {
  const uint64_t n = counts_.size();
  out->append(reinterpret_cast<const char*>(&n), sizeof(n));
  for (const rollout::TransitionCount& t : counts_) {
    const uint32_t outcome = (static_cast<uint32_t>(t.reward_id) << 1) | static_cast<uint32_t>(t.terminal);
    out->append(reinterpret_cast<const char*>(&t.pair), sizeof(t.pair));
    out->append(reinterpret_cast<const char*>(&t.next_state), sizeof(t.next_state));
    out->append(reinterpret_cast<const char*>(&outcome), sizeof(outcome));
    out->append(reinterpret_cast<const char*>(&t.count), sizeof(t.count));
  }
}

absl::Status EmpiricalModel::Restore(absl::string_view* in) {
  const auto bad = [](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat("not a model of this job: ", what));
  };
  uint64_t n = 0;
  if (in->size() < sizeof(n)) return bad("truncated");
  std::memcpy(&n, in->data(), sizeof(n));
  in->remove_prefix(sizeof(n));
  if (n > in->size() / kCountBytes) return bad("truncated counts");
  std::vector<rollout::TransitionCount> counts(static_cast<size_t>(n));
  const size_t terms = mdp_->reward_terms().size();
  for (rollout::TransitionCount& t : counts) {
    uint32_t outcome = 0;
    std::memcpy(&t.pair, in->data(), 4);
    std::memcpy(&t.next_state, in->data() + 4, 4);
    std::memcpy(&outcome, in->data() + 8, 4);
    std::memcpy(&t.count, in->data() + 12, 8);
    in->remove_prefix(kCountBytes);
    t.reward_id = static_cast<uint16_t>(outcome >> 1);
    t.terminal = (outcome & 1u) != 0;
    if (t.pair < 0 || t.pair >= mdp_->num_pairs() || t.next_state < 0 || t.next_state >= mdp_->num_states() ||
        (outcome >> 1) >= terms || t.count < 1) {
      return bad("a count out of range");
    }
  }
  for (size_t i = 1; i < counts.size(); ++i) {
    if (!rollout::TransitionCount::KeyLess(counts[i - 1], counts[i])) return bad("counts out of order");
  }
  counts_ = std::move(counts);
  return absl::OkStatus();
}

}  // namespace erpo::core
