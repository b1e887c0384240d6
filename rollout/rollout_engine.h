#ifndef ERPO_ROLLOUT_ROLLOUT_ENGINE_H_
#define ERPO_ROLLOUT_ROLLOUT_ENGINE_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"
#include "rollout/batch.h"

namespace erpo::rollout {

// Sampling tables of an MDP. A deterministic MDP (one outcome a pair) is sampled from its own
// outcome table, so it costs nothing more. Otherwise every pair's outcomes sit at a fixed
// stride (the largest branching, rows of 2 to 4 padded to 4; shorter rows padded with copies
// of their last outcome), each with a 32-bit cumulative threshold, so drawing an outcome is
// one integer compare per candidate. Built once per environment; immutable; safe for
// concurrent access.
class CompiledMdp {
 public:
  static absl::StatusOr<std::shared_ptr<const CompiledMdp>> Create(
      std::shared_ptr<const envs::TabularMdp> mdp);

  const envs::TabularMdp& mdp() const { return *mdp_; }
  // Bytes of this object's own tables (the MDP's not included).
  size_t TableBytes() const {
    return entries_.capacity() * sizeof(envs::Transition) + thresholds_.capacity() * sizeof(uint32_t) +
           start_thresholds_.capacity() * sizeof(uint32_t);
  }

 private:
  friend class RolloutEngine;
  CompiledMdp() = default;

  std::shared_ptr<const envs::TabularMdp> mdp_;
  // Pair p's outcomes at [p * stride_, (p + 1) * stride_): the MDP's own transitions when
  // stride_ is 1, else entries_.
  const envs::Transition* outcomes() const { return stride_ == 1 ? mdp_->transitions().data() : entries_.data(); }
  // When stride_ > 1: the padded outcome rows, and in parallel their thresholds: a draw u32 <
  // threshold selects the outcome (the last of a row always matches, so it is never
  // compared). Empty when stride_ is 1.
  std::vector<envs::Transition> entries_;
  std::vector<uint32_t> thresholds_;
  int stride_ = 1;
  std::vector<uint32_t> start_thresholds_;
};

// Cumulative action probabilities of a policy, row by row (last entry of a row exactly 1), for
// sampling. Rows can be refreshed one by one, so an update that touched k states costs O(k A).
// Thread-compatible.
class PolicyCdf {
 public:
  PolicyCdf() = default;
  explicit PolicyCdf(const envs::PolicyTable& policy) { Assign(policy); }

  void Assign(const envs::PolicyTable& policy);
  void UpdateRows(const envs::PolicyTable& policy, absl::Span<const int32_t> states);
  // Row by row, for a policy that arrives in pieces (the worker): Resize, then SetRow with
  // each row's probabilities (the same cumulative values as Assign of the table).
  void Resize(int num_states, int num_actions);
  void SetRow(int state, absl::Span<const double> probabilities);
  int num_states() const { return num_states_; }
  int num_actions() const { return num_actions_; }
  const double* row(int state) const { return cdf_.data() + static_cast<size_t>(state) * num_actions_; }

 private:

  int num_states_ = 0;
  int num_actions_ = 0;
  std::vector<double> cdf_;
};

// The training policy w * pi_old + (1 - w) * pi_new, sampled without materialising it: each
// step compares one uniform draw with w * cdf_old + (1 - w) * cdf_new.
struct PolicyMixture {
  const PolicyCdf* old_policy = nullptr;
  const PolicyCdf* new_policy = nullptr;
  double w = 0.0;
};

// Which episodes to sample: episode k (first <= k < first + count) of `iteration` draws from
// the counter-based stream StreamKey(seed, iteration, k), so any worker produces the same
// episode k.
struct EpisodeRange {
  uint64_t seed = 0;
  int64_t iteration = 0;
  int64_t first = 0;
  int64_t count = 0;
};

struct RolloutOptions {
  FitnessMode fitness_mode = FitnessMode::kEpisodeReturn;
  double gamma = 1.0;
};

// Samples episodes of one MDP under a policy mixture. Holds per-thread scratch sized once, so
// the step loop allocates nothing, takes no lock and makes no virtual call.
// Thread-compatible: one engine per thread; engines share the CompiledMdp.
class RolloutEngine {
 public:
  static absl::StatusOr<std::unique_ptr<RolloutEngine>> Create(
      std::shared_ptr<const CompiledMdp> mdp, const RolloutOptions& options);

  // Whole episodes, appended to `out` after clearing it (out->first_episode = range.first).
  absl::Status SampleEpisodes(const PolicyMixture& policy, const EpisodeRange& range,
                              EpisodeBatch* out);
  // First-visit sufficient statistics of the range.
  absl::StatusOr<BatchStatistics> SampleStatistics(const PolicyMixture& policy,
                                                         const EpisodeRange& range);

  const CompiledMdp& compiled() const { return *mdp_; }

 private:
  RolloutEngine(std::shared_ptr<const CompiledMdp> mdp, const RolloutOptions& options);
  absl::Status CheckPolicy(const PolicyMixture& policy) const;
  enum class MixtureKind { kNewOnly, kOldOnly, kMixed };
  struct StepTables;  // what every step reads (rollout_engine.cc)
  struct Lane;        // one episode under way (rollout_engine.cc)
  StepTables Tables(const PolicyMixture& policy) const;
  // Calls sample.template operator()<kKind, kStride>() with the policy's mixture kind and the
  // compiled stride (0: read at run time) as compile-time constants.
  template <typename Sample>
  void Dispatch(const PolicyMixture& policy, Sample&& sample);
  // Begins episode k of the range in `lane`, which writes into scratch lane `lane_index`.
  void StartEpisode(const EpisodeRange& range, int64_t k, int lane_index, Lane* lane);
  // One step of the lane; true when its episode has ended. With kMarkVisits it also marks
  // first visits in the accumulator's lane kLane.
  template <MixtureKind kKind, int kStride, bool kMarkVisits, int kLane>
  bool Step(const StepTables& tables, Lane& lane);
  template <MixtureKind kKind, int kStride>
  void SampleEpisodesWith(const StepTables& tables, const EpisodeRange& range,
                          EpisodeBatch* out);
  template <MixtureKind kKind, int kStride>
  void SampleStatisticsWith(const StepTables& tables, const EpisodeRange& range);
  void EndEpisode(int lane_index, const Lane& lane);

  std::shared_ptr<const CompiledMdp> mdp_;
  RolloutOptions options_;
  FirstVisitAccumulator accumulator_;
  std::vector<double> reward_constant_;
  std::vector<double> reward_per_step_;
  // Scratch for one episode per lane, max_steps long: statistics interleave two episodes,
  // whose state chains (state -> policy row -> outcome -> next state) are serial loads, so
  // the core overlaps them.
  struct EpisodeScratch {
    std::vector<int32_t> states;
    std::vector<int32_t> actions;
    std::vector<double> rewards;
    std::vector<uint16_t> reward_ids;
  };
  EpisodeScratch scratch_[FirstVisitAccumulator::kLanes];
  double steps_per_episode_ = 0.0;  // of the last SampleEpisodes call, to size the next one
};

}  // namespace erpo::rollout

#endif  // ERPO_ROLLOUT_ROLLOUT_ENGINE_H_
