#include "worker/rollout_engine.h"

#include <algorithm>
#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "envs/random.h"

namespace erpo::worker {
namespace {

// floor(c * 2^32) clamped to [0, 2^32 - 1]: a draw u32 < threshold has probability c.
uint32_t Threshold(double cumulative) {
  const double scaled = std::floor(cumulative * 4294967296.0);
  if (!(scaled > 0.0)) return 0;
  if (scaled >= 4294967295.0) return 0xFFFFFFFFu;
  return static_cast<uint32_t>(scaled);
}

}  // namespace

absl::StatusOr<std::shared_ptr<const CompiledMdp>> CompiledMdp::Create(
    std::shared_ptr<const envs::TabularMdp> mdp) {
  if (mdp == nullptr || mdp->num_states() == 0) {
    return absl::InvalidArgumentError("CompiledMdp needs a built MDP");
  }
  auto compiled = std::shared_ptr<CompiledMdp>(new CompiledMdp());
  const auto outcomes = mdp->all_outcomes();
  const auto offsets = mdp->outcome_offsets();
  uint32_t stride = 1;
  for (int p = 0; p < mdp->num_pairs(); ++p) stride = std::max(stride, offsets[p + 1] - offsets[p]);
  // Rows of 2 to 4 outcomes are padded to 4, which the sampler unrolls.
  if (stride > 1 && stride < 4) stride = 4;
  compiled->stride_ = static_cast<int>(stride);
  compiled->entries_.resize(static_cast<size_t>(mdp->num_pairs()) * stride);
  for (int p = 0; p < mdp->num_pairs(); ++p) {
    double cumulative = 0.0;
    Entry* row = compiled->entries_.data() + static_cast<size_t>(p) * stride;
    uint32_t j = 0;
    for (uint32_t i = offsets[p]; i < offsets[p + 1]; ++i, ++j) {
      cumulative += outcomes[i].probability;
      row[j] = Entry{Threshold(cumulative), outcomes[i].next_state, outcomes[i].reward_id,
                     outcomes[i].terminal ? uint8_t{1} : uint8_t{0}};
    }
    // Pad with copies of the last outcome: a draw that counts past it lands on the same one.
    for (; j < stride; ++j) row[j] = row[j - 1];
  }
  double cumulative = 0.0;
  for (const double p : mdp->start_probabilities()) {
    cumulative += p;
    compiled->start_thresholds_.push_back(Threshold(cumulative));
  }
  compiled->mdp_ = std::move(mdp);
  return std::shared_ptr<const CompiledMdp>(std::move(compiled));
}

void PolicyCdf::Assign(const envs::PolicyTable& policy) {
  Resize(policy.num_states(), policy.num_actions());
  for (int s = 0; s < num_states_; ++s) SetRow(s, policy.row(s));
}

void PolicyCdf::UpdateRows(const envs::PolicyTable& policy, absl::Span<const int32_t> states) {
  for (const int32_t s : states) SetRow(s, policy.row(s));
}

void PolicyCdf::Resize(int num_states, int num_actions) {
  num_states_ = num_states;
  num_actions_ = num_actions;
  cdf_.assign(static_cast<size_t>(num_states_) * num_actions_, 0.0);
}

void PolicyCdf::SetRow(int state, absl::Span<const double> p) {
  double total = 0.0;
  for (const double x : p) total += x;
  double* out = cdf_.data() + static_cast<size_t>(state) * num_actions_;
  double partial = 0.0;
  for (int a = 0; a + 1 < num_actions_; ++a) {
    partial += p[a];
    out[a] = partial / total;
  }
  out[num_actions_ - 1] = 1.0;
}

RolloutEngine::RolloutEngine(std::shared_ptr<const CompiledMdp> mdp, const RolloutOptions& options)
    : mdp_(std::move(mdp)),
      options_(options),
      accumulator_(mdp_->mdp().num_states(), mdp_->mdp().num_actions(), options.fitness_mode,
                   options.gamma) {
  for (const envs::RewardTerm& term : mdp_->mdp().reward_terms()) {
    reward_constant_.push_back(term.constant);
    reward_per_step_.push_back(term.per_step);
  }
  const size_t cap = static_cast<size_t>(mdp_->mdp().max_steps());
  states_.resize(cap);
  actions_.resize(cap);
  rewards_.resize(cap);
}

absl::StatusOr<std::unique_ptr<RolloutEngine>> RolloutEngine::Create(
    std::shared_ptr<const CompiledMdp> mdp, const RolloutOptions& options) {
  if (mdp == nullptr) return absl::InvalidArgumentError("RolloutEngine needs a compiled MDP");
  if (!(options.gamma > 0.0 && options.gamma <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat("gamma must be in (0, 1]; got ", options.gamma));
  }
  return std::unique_ptr<RolloutEngine>(new RolloutEngine(std::move(mdp), options));
}

absl::Status RolloutEngine::CheckPolicy(const PolicyMixture& policy) const {
  const envs::TabularMdp& mdp = mdp_->mdp();
  for (const PolicyCdf* p : {policy.old_policy, policy.new_policy}) {
    if (p == nullptr || p->num_states() != mdp.num_states() || p->num_actions() != mdp.num_actions()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "policy shape does not match the environment's [", mdp.num_states(), ", ",
          mdp.num_actions(), "]"));
    }
  }
  if (!(policy.w >= 0.0 && policy.w <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat("mixture weight w must be in [0, 1]; got ", policy.w));
  }
  return absl::OkStatus();
}

template <bool kMarkVisits>
double RolloutEngine::SampleOne(const PolicyMixture& policy, const EpisodeRange& range, int64_t k) {
  // w = 0 (the schedule's end with w_floor 0) and w = 1 give the same thresholds as the general
  // w * old + (1 - w) * new (0 * x + y == y exactly), with half the loads.
  if (policy.w == 0.0) return SampleOneWithStride<MixtureKind::kNewOnly, kMarkVisits>(policy, range, k);
  if (policy.w == 1.0) return SampleOneWithStride<MixtureKind::kOldOnly, kMarkVisits>(policy, range, k);
  return SampleOneWithStride<MixtureKind::kMixed, kMarkVisits>(policy, range, k);
}

template <RolloutEngine::MixtureKind kKind, bool kMarkVisits>
double RolloutEngine::SampleOneWithStride(const PolicyMixture& policy, const EpisodeRange& range,
                                          int64_t k) {
  // A compile-time stride unrolls the outcome count: deterministic levels (1) and the padded
  // rows of slippery ones (up to 4); any other branching takes the loop.
  switch (mdp_->stride_) {
    case 1: return SampleOneWith<kKind, kMarkVisits, 1>(policy, range, k);
    case 4: return SampleOneWith<kKind, kMarkVisits, 4>(policy, range, k);
    default: return SampleOneWith<kKind, kMarkVisits, 0>(policy, range, k);
  }
}

template <RolloutEngine::MixtureKind kKind, bool kMarkVisits, int kStride>
double RolloutEngine::SampleOneWith(const PolicyMixture& policy, const EpisodeRange& range,
                                    int64_t k) {
  const envs::TabularMdp& mdp = mdp_->mdp();
  const int num_actions = mdp.num_actions();
  const int max_steps = mdp.max_steps();
  const CompiledMdp::Entry* entries = mdp_->entries_.data();
  const int stride = kStride > 0 ? kStride : mdp_->stride_;
  const double* old_cdf = policy.old_policy->row(0);
  const double* new_cdf = policy.new_policy->row(0);
  const double w_old = policy.w;
  const double w_new = 1.0 - policy.w;
  const double gamma = options_.gamma;
  const double* reward_constant = reward_constant_.data();
  const double* reward_per_step = reward_per_step_.data();
  int32_t* states = states_.data();
  int32_t* actions = actions_.data();
  double* rewards = rewards_.data();
  if constexpr (kMarkVisits) accumulator_.BeginEpisode(max_steps);

  envs::CounterRng rng(envs::StreamKey(range.seed, static_cast<uint64_t>(range.iteration),
                                       static_cast<uint64_t>(k)));
  const auto starts = mdp.start_states();
  int32_t state = starts[0];
  if (starts.size() > 1) {  // one draw for the start, only when there is a choice
    const uint32_t u = static_cast<uint32_t>(rng.NextU64() >> 32);
    size_t i = 0;
    while (i + 1 < starts.size() && u >= mdp_->start_thresholds_[i]) ++i;
    state = starts[i];
  }
  double episode_return = 0.0;
  double undiscounted_return = 0.0;
  double discount = 1.0;
  int t = 0;
  while (t < max_steps) {
    // One 64-bit draw a step: the high half picks the action, the low half the outcome. Both
    // picks count the cumulative thresholds at or below the draw instead of searching: the
    // same index (the thresholds are non-decreasing) without a data-dependent branch, which a
    // stochastic policy or slippery floor would mispredict every step.
    const uint64_t r = rng.NextU64();
    const double u = static_cast<double>(r >> 32) * 0x1.0p-32;
    const size_t row = static_cast<size_t>(state) * num_actions;
    int a = 0;
    for (int j = 0; j + 1 < num_actions; ++j) {
      double threshold;
      if constexpr (kKind == MixtureKind::kNewOnly) {
        threshold = new_cdf[row + j];
      } else if constexpr (kKind == MixtureKind::kOldOnly) {
        threshold = old_cdf[row + j];
      } else {
        threshold = w_old * old_cdf[row + j] + w_new * new_cdf[row + j];
      }
      a += static_cast<int>(u >= threshold);
    }
    const int pair = state * num_actions + a;
    // Fixed stride, so no offsets lookup on the state chain; the last outcome always matches.
    const CompiledMdp::Entry* outcomes = entries + static_cast<size_t>(pair) * stride;
    const uint32_t u_outcome = static_cast<uint32_t>(r);
    int i = 0;
    for (int j = 0; j + 1 < stride; ++j) i += static_cast<int>(u_outcome >= outcomes[j].threshold);
    const CompiledMdp::Entry& e = outcomes[i];
    states[t] = state;
    actions[t] = a;
    // Branch-free and off the state chain, so it overlaps it.
    if constexpr (kMarkVisits) accumulator_.MarkStep(t, state, pair);
    ++t;
    // Same expression as envs::RewardTerm::At, so returns match the oracle's rewards exactly.
    const double reward = reward_constant[e.reward_id] + reward_per_step[e.reward_id] * t;
    rewards[t - 1] = reward;
    episode_return += discount * reward;
    undiscounted_return += reward;
    discount *= gamma;
    if (e.terminal) break;
    state = e.next_state;
  }
  length_ = t;
  undiscounted_return_ = undiscounted_return;
  return episode_return;
}

absl::Status RolloutEngine::SampleEpisodes(const PolicyMixture& policy, const EpisodeRange& range,
                                           envs::EpisodeBatch* out) {
  if (absl::Status st = CheckPolicy(policy); !st.ok()) return st;
  out->Clear(range.first);
  out->returns.reserve(static_cast<size_t>(range.count));
  out->episode_offsets.reserve(static_cast<size_t>(range.count) + 1);
  for (int64_t k = range.first; k < range.first + range.count; ++k) {
    const double g = SampleOne<false>(policy, range, k);
    out->states.insert(out->states.end(), states_.begin(), states_.begin() + length_);
    out->actions.insert(out->actions.end(), actions_.begin(), actions_.begin() + length_);
    out->rewards.insert(out->rewards.end(), rewards_.begin(), rewards_.begin() + length_);
    out->episode_offsets.push_back(out->num_steps());
    out->returns.push_back(g);
  }
  return absl::OkStatus();
}

absl::StatusOr<envs::BatchStatistics> RolloutEngine::SampleStatistics(const PolicyMixture& policy,
                                                                      const EpisodeRange& range) {
  if (absl::Status st = CheckPolicy(policy); !st.ok()) return st;
  for (int64_t k = range.first; k < range.first + range.count; ++k) {
    const double g = SampleOne<true>(policy, range, k);
    const size_t n = static_cast<size_t>(length_);
    accumulator_.EndEpisode(absl::MakeConstSpan(rewards_.data(), n), g, undiscounted_return_);
  }
  return accumulator_.Take();
}

}  // namespace erpo::worker
