#include "rollout/rollout_engine.h"

#include <algorithm>
#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "envs/random.h"

namespace erpo::rollout {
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
  const auto transitions = mdp->transitions();
  uint32_t stride = static_cast<uint32_t>(mdp->max_branching());
  // Rows of 2 to 4 outcomes are padded to 4, which the sampler unrolls.
  if (stride > 1 && stride < 4) stride = 4;
  compiled->stride_ = static_cast<int>(stride);
  const size_t size = static_cast<size_t>(mdp->num_pairs()) * stride;
  if (stride > 1) {
    compiled->entries_.resize(size);
    compiled->thresholds_.resize(size);
  }
  for (int p = 0; stride > 1 && p < mdp->num_pairs(); ++p) {
    double cumulative = 0.0;
    const size_t row = static_cast<size_t>(p) * stride;
    envs::Transition* entries = compiled->entries_.data() + row;
    uint32_t j = 0;
    for (uint32_t i = mdp->outcome_begin(p); i < mdp->outcome_end(p); ++i, ++j) {
      cumulative += mdp->probability(i);
      entries[j] = transitions[i];
      compiled->thresholds_[row + j] = Threshold(cumulative);
    }
    // Pad with copies of the last outcome: a draw that counts past it lands on the same one.
    for (; j < stride; ++j) {
      entries[j] = entries[j - 1];
      compiled->thresholds_[row + j] = compiled->thresholds_[row + j - 1];
    }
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
  for (EpisodeScratch& scratch : scratch_) {
    scratch.states.resize(cap);
    scratch.actions.resize(cap);
    scratch.rewards.resize(cap);
    scratch.reward_ids.resize(cap);
  }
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

struct RolloutEngine::StepTables {
  const envs::Transition* outcomes;  // CompiledMdp::outcomes()
  const uint32_t* thresholds;
  int stride;
  int num_actions;
  int max_steps;
  const double* old_cdf;
  const double* new_cdf;
  double w_old;
  double w_new;
  double gamma;
  const double* reward_constant;
  const double* reward_per_step;
};

struct RolloutEngine::Lane {
  envs::CounterRng rng{0};
  int32_t state = 0;
  int t = 0;
  double episode_return = 0.0;  // discounted
  double undiscounted_return = 0.0;
  double discount = 1.0;
  int32_t* states = nullptr;
  int32_t* actions = nullptr;
  double* rewards = nullptr;
  uint16_t* reward_ids = nullptr;
};

RolloutEngine::StepTables RolloutEngine::Tables(const PolicyMixture& policy) const {
  return StepTables{mdp_->outcomes(),           mdp_->thresholds_.data(), mdp_->stride_,
                    mdp_->mdp().num_actions(), mdp_->mdp().max_steps(),
                    policy.old_policy->row(0), policy.new_policy->row(0),
                    policy.w,                  1.0 - policy.w,
                    options_.gamma,            reward_constant_.data(),
                    reward_per_step_.data()};
}

template <typename Sample>
void RolloutEngine::Dispatch(const PolicyMixture& policy, Sample&& sample) {
  // w = 0 (the schedule's end with w_floor 0) and w = 1 give the same thresholds as the general
  // w * old + (1 - w) * new (0 * x + y == y exactly), with half the loads. A compile-time
  // stride unrolls the outcome count: deterministic levels (1) and the padded rows of slippery
  // ones (4); any other branching takes the loop.
  auto with_kind = [&]<MixtureKind kKind>() {
    switch (mdp_->stride_) {
      case 1: return sample.template operator()<kKind, 1>();
      case 4: return sample.template operator()<kKind, 4>();
      default: return sample.template operator()<kKind, 0>();
    }
  };
  if (policy.w == 0.0) return with_kind.template operator()<MixtureKind::kNewOnly>();
  if (policy.w == 1.0) return with_kind.template operator()<MixtureKind::kOldOnly>();
  return with_kind.template operator()<MixtureKind::kMixed>();
}

void RolloutEngine::StartEpisode(const EpisodeRange& range, int64_t k, int lane_index, Lane* lane) {
  *lane = Lane{};
  lane->rng = envs::CounterRng(envs::StreamKey(range.seed, static_cast<uint64_t>(range.iteration),
                                               static_cast<uint64_t>(k)));
  const auto starts = mdp_->mdp().start_states();
  lane->state = starts[0];
  if (starts.size() > 1) {  // one draw for the start, only when there is a choice
    const uint32_t u = static_cast<uint32_t>(lane->rng.NextU64() >> 32);
    size_t i = 0;
    while (i + 1 < starts.size() && u >= mdp_->start_thresholds_[i]) ++i;
    lane->state = starts[i];
  }
  EpisodeScratch& scratch = scratch_[lane_index];
  lane->states = scratch.states.data();
  lane->actions = scratch.actions.data();
  lane->rewards = scratch.rewards.data();
  lane->reward_ids = scratch.reward_ids.data();
  accumulator_.BeginEpisode(lane_index, mdp_->mdp().max_steps());
}

template <RolloutEngine::MixtureKind kKind, int kStride, bool kMarkVisits, int kLane>
[[gnu::always_inline]] inline bool RolloutEngine::Step(const StepTables& tables, Lane& lane) {
  // One 64-bit draw a step: the high half picks the action, the low half the outcome. Both
  // picks count the cumulative thresholds at or below the draw instead of searching: the same
  // index (the thresholds are non-decreasing) without a data-dependent branch, which a
  // stochastic policy or slippery floor would mispredict every step.
  const uint64_t r = lane.rng.NextU64();
  const double u = static_cast<double>(r >> 32) * 0x1.0p-32;
  const int32_t state = lane.state;
  const int num_actions = tables.num_actions;
  const size_t row = static_cast<size_t>(state) * num_actions;
  int a = 0;
  for (int j = 0; j + 1 < num_actions; ++j) {
    double threshold;
    if constexpr (kKind == MixtureKind::kNewOnly) {
      threshold = tables.new_cdf[row + j];
    } else if constexpr (kKind == MixtureKind::kOldOnly) {
      threshold = tables.old_cdf[row + j];
    } else {
      threshold = tables.w_old * tables.old_cdf[row + j] + tables.w_new * tables.new_cdf[row + j];
    }
    a += static_cast<int>(u >= threshold);
  }
  const int pair = state * num_actions + a;
  // Fixed stride, so no offsets lookup on the state chain; the last outcome always matches.
  const int stride = kStride > 0 ? kStride : tables.stride;
  // With stride 1 (a deterministic MDP) the loop is empty and pair p's outcome is the MDP's
  // transition p.
  const size_t outcome_row = static_cast<size_t>(pair) * stride;
  const uint32_t u_outcome = static_cast<uint32_t>(r);
  int i = 0;
  for (int j = 0; j + 1 < stride; ++j) i += static_cast<int>(u_outcome >= tables.thresholds[outcome_row + j]);
  const envs::Transition& e = tables.outcomes[outcome_row + i];
  const int32_t next_state = e.next_state;
  const uint16_t reward_id = e.reward_id;
  const bool terminal = e.terminal;
  const int t = lane.t;
  if constexpr (kMarkVisits) {
    // Branch-free and off the state chain, so it overlaps it. Statistics keep no states or
    // actions: the marks hold what the episode's end needs.
    accumulator_.MarkStep(kLane, t, state, pair);
    // The model fitness mode's transition counts: a predictable branch off the state chain.
    if (accumulator_.counts_transitions()) accumulator_.CountTransition(pair, e);
  } else {
    lane.states[t] = state;
    lane.actions[t] = a;
  }
  // Same expression as envs::RewardTerm::At (step t + 1), so returns match the oracle's
  // rewards exactly.
  const double reward = tables.reward_constant[reward_id] + tables.reward_per_step[reward_id] * (t + 1);
  // Statistics need the rewards at the episode's end (returns-to-go); whole episodes keep
  // the ids, from which anyone computes the same rewards.
  if constexpr (kMarkVisits) {
    lane.rewards[t] = reward;
  } else {
    lane.reward_ids[t] = reward_id;
  }
  lane.episode_return += lane.discount * reward;
  lane.undiscounted_return += reward;
  lane.discount *= tables.gamma;
  lane.t = t + 1;
  lane.state = next_state;
  return terminal || t + 1 == tables.max_steps;
}

template <RolloutEngine::MixtureKind kKind, int kStride>
void RolloutEngine::SampleEpisodesWith(const StepTables& tables, const EpisodeRange& range,
                                       EpisodeBatch* out) {
  Lane lane;
  for (int64_t k = range.first; k < range.first + range.count; ++k) {
    StartEpisode(range, k, 0, &lane);
    while (!Step<kKind, kStride, false, 0>(tables, lane)) {
    }
    const size_t n = static_cast<size_t>(lane.t);
    out->states.insert(out->states.end(), lane.states, lane.states + n);
    out->actions.insert(out->actions.end(), lane.actions, lane.actions + n);
    out->reward_ids.insert(out->reward_ids.end(), lane.reward_ids, lane.reward_ids + n);
    out->episode_offsets.push_back(out->num_steps());
    out->returns.push_back(lane.episode_return);
  }
}

void RolloutEngine::EndEpisode(int lane_index, const Lane& lane) {
  accumulator_.EndEpisode(lane_index,
                          absl::MakeConstSpan(lane.rewards, static_cast<size_t>(lane.t)),
                          lane.episode_return, lane.undiscounted_return);
}

template <RolloutEngine::MixtureKind kKind, int kStride>
void RolloutEngine::SampleStatisticsWith(const StepTables& tables, const EpisodeRange& range) {
  // Two episodes at a time while there are two to sample, then the last alone. Statistics do
  // not depend on the order in which episodes end (FixedSum sums; counts; min and max).
  const int64_t end = range.first + range.count;
  int64_t next = range.first;
  Lane lanes[2];
  bool running[2] = {false, false};
  for (int i = 0; i < 2 && next < end; ++i) {
    StartEpisode(range, next++, i, &lanes[i]);
    running[i] = true;
  }
  // Ends lane i's episode; starts the next one in it, if any is left.
  auto finish = [&](int i) {
    EndEpisode(i, lanes[i]);
    if (next == end) return false;
    StartEpisode(range, next++, i, &lanes[i]);
    return true;
  };
  while (running[0] && running[1]) {
    const bool done0 = Step<kKind, kStride, true, 0>(tables, lanes[0]);
    const bool done1 = Step<kKind, kStride, true, 1>(tables, lanes[1]);
    if (done0) running[0] = finish(0);
    if (done1) running[1] = finish(1);
  }
  if (running[0]) {
    while (!Step<kKind, kStride, true, 0>(tables, lanes[0])) {
    }
    EndEpisode(0, lanes[0]);
  }
  if (running[1]) {
    while (!Step<kKind, kStride, true, 1>(tables, lanes[1])) {
    }
    EndEpisode(1, lanes[1]);
  }
}

absl::Status RolloutEngine::SampleEpisodes(const PolicyMixture& policy, const EpisodeRange& range,
                                           EpisodeBatch* out) {
  if (absl::Status st = CheckPolicy(policy); !st.ok()) return st;
  out->Clear(range.first);
  out->returns.reserve(static_cast<size_t>(range.count));
  out->episode_offsets.reserve(static_cast<size_t>(range.count) + 1);
  // Room for the steps the last call's episodes took on average, and a tenth more: growing by
  // doubling instead copied every step about once more and faulted in fresh pages each call.
  const size_t expected = static_cast<size_t>(
      static_cast<double>(range.count) * steps_per_episode_ * 1.1 + mdp_->mdp().max_steps());
  out->states.reserve(expected);
  out->actions.reserve(expected);
  out->reward_ids.reserve(expected);
  const StepTables tables = Tables(policy);
  Dispatch(policy, [&]<MixtureKind kKind, int kStride>() {
    SampleEpisodesWith<kKind, kStride>(tables, range, out);
  });
  if (range.count > 0) {
    steps_per_episode_ = static_cast<double>(out->num_steps()) / static_cast<double>(range.count);
  }
  return absl::OkStatus();
}

absl::StatusOr<BatchStatistics> RolloutEngine::SampleStatistics(const PolicyMixture& policy,
                                                                      const EpisodeRange& range) {
  if (absl::Status st = CheckPolicy(policy); !st.ok()) return st;
  const StepTables tables = Tables(policy);
  Dispatch(policy, [&]<MixtureKind kKind, int kStride>() {
    SampleStatisticsWith<kKind, kStride>(tables, range);
  });
  return accumulator_.Take();
}

}  // namespace erpo::rollout
