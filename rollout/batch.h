#ifndef ERPO_ROLLOUT_BATCH_H_
#define ERPO_ROLLOUT_BATCH_H_

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "envs/random.h"
#include "envs/tabular_mdp.h"

namespace erpo::rollout {

// What workers and the coordinator exchange about a batch of sampled episodes, in two forms:
// whole episodes (EpisodeBatch) and per-(state, action) first-visit sufficient statistics
// (BatchStatistics). Both live here, below the rollout engine and the replicator update,
// because both sides speak them.

// An exact, order-independent sum of doubles: each value is rounded once to a multiple of
// 2^-32 and added as a 128-bit integer. Integer addition is associative, so a batch's sums do
// not depend on how it was cut into shards or in which order shards arrive: the contract that
// makes a job's policy bit-identical for any number of workers.
class FixedSum {
 public:
  // Values must satisfy |x| < kMaxMagnitude (2^30, about 1.07e9); returns are far smaller.
  static constexpr double kMaxMagnitude = 1073741824.0;
  static constexpr double kScale = 4294967296.0;  // 2^32

  // Rounds x * 2^32 half away from zero (as llround, which is not inlined: this sits in the
  // rollout loop). The scaling is exact, and so is v - trunc(v).
  void Add(double x) {
    const double v = x * kScale;
    int64_t rounded = static_cast<int64_t>(v);
    const double fraction = v - static_cast<double>(rounded);
    rounded += static_cast<int64_t>(fraction >= 0.5) - static_cast<int64_t>(fraction <= -0.5);
    raw_ += static_cast<Int128>(rounded);
  }
  void Add(const FixedSum& other) { raw_ += other.raw_; }
  double value() const { return static_cast<double>(raw_) / kScale; }
  // value() / n, rounded once.
  double Mean(int64_t n) const { return static_cast<double>(raw_) / kScale / static_cast<double>(n); }

  // The raw integer as two 64-bit halves, for the wire.
  uint64_t low() const { return static_cast<uint64_t>(static_cast<envs::Uint128>(raw_)); }
  int64_t high() const { return static_cast<int64_t>(raw_ >> 64); }
  static FixedSum FromHalves(int64_t high, uint64_t low) {
    FixedSum s;
    s.raw_ = static_cast<Int128>((static_cast<envs::Uint128>(static_cast<uint64_t>(high)) << 64) | low);
    return s;
  }
  friend bool operator==(const FixedSum&, const FixedSum&) = default;

 private:
  __extension__ using Int128 = __int128;
  Int128 raw_ = 0;
};

// Whole episodes in flat form. Episode e's steps are [episode_offsets[e], episode_offsets[e+1]).
// Step j is (states[j], actions[j]) and earns the MDP's reward term reward_ids[j] at the step's
// 1-based time in its episode: rewards are not stored (8 bytes a step), but computed from the
// MDP by whoever needs them, bit for bit the sampler's.
// Thread-compatible.
struct EpisodeBatch {
  int64_t first_episode = 0;  // global index k of the first episode in this batch
  std::vector<int32_t> states;
  std::vector<int32_t> actions;
  std::vector<uint16_t> reward_ids;
  std::vector<int64_t> episode_offsets = {0};
  std::vector<double> returns;  // per episode, discounted with the job's gamma

  int64_t num_episodes() const { return static_cast<int64_t>(returns.size()); }
  int64_t num_steps() const { return static_cast<int64_t>(states.size()); }
  void Clear(int64_t first) {
    first_episode = first;
    states.clear();
    actions.clear();
    reward_ids.clear();
    episode_offsets.assign(1, 0);
    returns.clear();
  }
};

// First-visit statistics of one key (a (state, action) pair, or a state): the sum of the
// fitness inputs x (episode return or return-to-go) over the episodes that visit it, and
// their number.
struct VisitStat {
  int32_t key = 0;  // pair index s * num_actions + a, or a state
  int32_t count = 0;
  FixedSum sum;
  friend bool operator==(const VisitStat&, const VisitStat&) = default;
};

// How often one observed transition happened: pair (state * num_actions + action) led to
// next_state, earning reward term reward_id, and ended the episode or not. The model fitness
// mode's sufficient statistic.
struct TransitionCount {
  int32_t pair = 0;
  int32_t next_state = 0;
  uint16_t reward_id = 0;
  bool terminal = false;
  int64_t count = 0;
  // Order of the list: by pair, then by what the outcome was.
  static bool KeyLess(const TransitionCount& a, const TransitionCount& b) {
    if (a.pair != b.pair) return a.pair < b.pair;
    if (a.next_state != b.next_state) return a.next_state < b.next_state;
    if (a.reward_id != b.reward_id) return a.reward_id < b.reward_id;
    return a.terminal < b.terminal;
  }
  static bool SameKey(const TransitionCount& a, const TransitionCount& b) {
    return a.pair == b.pair && a.next_state == b.next_state && a.reward_id == b.reward_id &&
           a.terminal == b.terminal;
  }
  friend bool operator==(const TransitionCount&, const TransitionCount&) = default;
};

// Merges two TransitionCount lists sorted by KeyLess, adding the counts of equal keys.
std::vector<TransitionCount> MergeTransitionCounts(const std::vector<TransitionCount>& a,
                                                   const std::vector<TransitionCount>& b);

// Sufficient statistics of a batch or a shard of it: enough for the replicator update when the
// fitness transform is affine in x (ALGORITHM.md). Lists are sorted by key, keys unique.
struct BatchStatistics {
  std::vector<VisitStat> pairs;
  std::vector<VisitStat> states;
  int64_t episodes = 0;
  int64_t steps = 0;
  // Sum of the episodes' undiscounted returns: the batch mean eta_i estimates the training
  // policy's expected return whatever gamma the fitness uses.
  FixedSum return_sum;
  // Sum of the squared undiscounted returns, each scaled by kSquareScale and capped at
  // kMaxSquare (returns beyond 2^22 in magnitude are undercounted): with return_sum, the
  // batch's variance, for the test that the result is no worse than the start.
  static constexpr double kSquareScale = 1.0 / 65536.0;  // (g / 256)^2
  static constexpr double kMaxSquare = FixedSum::kMaxMagnitude / 2;
  FixedSum return_square_sum;
  // Model fitness mode only (empty otherwise): every step's transition, counted; sorted by
  // TransitionCount::KeyLess, keys unique.
  std::vector<TransitionCount> transitions;
  double min_value = std::numeric_limits<double>::infinity();   // over all fitness inputs x
  double max_value = -std::numeric_limits<double>::infinity();

  // Adds `other` (any order of merging gives the same result).
  void Merge(const BatchStatistics& other);
  friend bool operator==(const BatchStatistics&, const BatchStatistics&) = default;
};

// How an episode's steps become fitness inputs.
enum class FitnessMode {
  kEpisodeReturn,  // x = the episode's (discounted) return, for every pair it visits
  kReturnToGo,     // x = the (discounted) return from the pair's first visit on
  // x = the step (from 0) of the pair's, or the state's, first visit, and every transition is
  // counted: the coordinator builds an empirical model from the counts of all iterations and
  // takes as fitness the model's return-to-go at the pair's mean first-visit step
  // (core/model_fitness.h).
  kModel,
};

// The batch's mean and variance of undiscounted returns from its sums.
double ReturnVariance(const BatchStatistics& stats);

// Accumulates first-visit statistics of whole episodes, the same way the rollout engine does
// when it streams statistics, so both forms of a batch give identical BatchStatistics.
// Scratch memory is sized once for the MDP (4 bytes a pair and a state, which matters at 1e6
// states) plus what the shard touches; no allocation per step once the shard has seen its
// keys. Thread-compatible.
class FirstVisitAccumulator {
 public:
  FirstVisitAccumulator(int num_states, int num_actions, FitnessMode mode, double gamma);

  // Adds one episode given as parallel arrays of its steps.
  void AddEpisode(absl::Span<const int32_t> states, absl::Span<const int32_t> actions,
                  absl::Span<const double> rewards, double episode_return);

  // The same in three parts, for a caller that samples episodes itself (the rollout engine,
  // where marking overlaps the sampling): BeginEpisode, then MarkStep for every step in order,
  // then EndEpisode with the steps' rewards. Up to kLanes episodes can be under way at once,
  // one per lane, so a sampler can interleave independent episodes; the statistics do not
  // depend on the order in which episodes end.
  static constexpr int kLanes = 2;
  void BeginEpisode(int lane, int max_steps) {
    LaneMarks& marks = lanes_[lane];
    if (static_cast<size_t>(max_steps) > marks.pair_steps.size()) marks.Grow(max_steps);
    marks.num_pairs = 0;
    marks.num_states = 0;
  }
  // Step t takes `pair` (state * num_actions + action) from `state`. Records, branch-free,
  // whether t is the episode's first visit of the pair and of the state.
  void MarkStep(int lane, int32_t t, int32_t state, int32_t pair) {
    LaneMarks& marks = lanes_[lane];
    const int32_t pair_slot = pairs_.SlotFor(pair);
    marks.pair_steps[marks.num_pairs] = t;
    marks.pair_slots[marks.num_pairs] = pair_slot;
    marks.num_pairs += pairs_.Visit(pair_slot, lane, marks.episode) ? 1 : 0;
    const int32_t state_slot = states_.SlotFor(state);
    marks.state_steps[marks.num_states] = t;
    marks.state_slots[marks.num_states] = state_slot;
    marks.num_states += states_.Visit(state_slot, lane, marks.episode) ? 1 : 0;
  }
  // Model mode: counts the transition `pair` -> `outcome` (call after the step's MarkStep).
  void CountTransition(int32_t pair, const envs::Transition& outcome) {
    Slot& slot = pairs_.slots[pairs_.slot_of[pair]];
    int32_t* link = &slot.first_outcome;
    while (*link >= 0) {
      OutcomeNode& node = outcomes_[*link];
      if (node.outcome.next_state == outcome.next_state && node.outcome.reward_id == outcome.reward_id &&
          node.outcome.terminal == outcome.terminal) {
        ++node.count;
        return;
      }
      link = &node.next;
    }
    *link = static_cast<int32_t>(outcomes_.size());
    outcomes_.push_back(OutcomeNode{outcome, 1, -1});
  }
  bool counts_transitions() const { return mode_ == FitnessMode::kModel; }
  // `undiscounted_return` must be the rewards summed in step order from 0.0, as AddEpisode
  // sums them.
  void EndEpisode(int lane, absl::Span<const double> rewards, double episode_return,
                  double undiscounted_return);

  // Whole episodes of an MDP whose reward palette is `reward_terms` (ids already checked
  // against it).
  void AddBatch(const EpisodeBatch& batch, absl::Span<const envs::RewardTerm> reward_terms);
  // From now on record exp(beta * (x - mean) / std) instead of x (the exponential fitness
  // transform, which is not affine and so is applied per visit). std <= 0 records 1.
  void SetExponentialTransform(double mean, double std, double beta);
  // Moves out what was accumulated (sorted) and resets for the next shard.
  BatchStatistics Take();

 private:
  struct Slot {
    // Per lane, the last episode that visited the key (free: the FixedSum's alignment pads
    // the slot to 32 bytes anyway).
    static_assert(kLanes == 2, "one -1 per lane below");
    int32_t last_episode[kLanes] = {-1, -1};
    int32_t count = 0;
    int32_t first_outcome = -1;  // model mode, pairs: head of the pair's list in outcomes_
    FixedSum sum;
  };
  static_assert(sizeof(Slot) == 32, "the slot fits in the FixedSum's alignment");
  // The keys of one kind (pairs, or states) that this shard touched.
  struct Keys {
    explicit Keys(size_t num_keys) : slot_of(num_keys, -1) {}
    int32_t SlotFor(int32_t key) {
      const int32_t slot = slot_of[key];
      return slot >= 0 ? slot : Open(key);
    }
    int32_t Open(int32_t key);
    bool Visit(int32_t slot, int lane, int32_t episode) {
      Slot& s = slots[slot];
      const bool first = s.last_episode[lane] != episode;
      s.last_episode[lane] = episode;
      return first;
    }
    void Credit(int32_t slot, double x) {
      ++slots[slot].count;
      slots[slot].sum.Add(x);
    }
    // Moves the slots out sorted by key and forgets them.
    void Drain(std::vector<VisitStat>* out);

    std::vector<int32_t> slot_of;  // per key of the whole MDP: its slot, or -1
    std::vector<Slot> slots;
    std::vector<int32_t> key_of;   // per slot
  };
  // One lane's episode under way: its number (the slots' visit stamps) and its first visits,
  // of pairs (step, slot) and of states (step, slot).
  struct LaneMarks {
    void Grow(int max_steps);
    int32_t episode = 0;
    std::vector<int32_t> pair_steps;
    std::vector<int32_t> pair_slots;
    std::vector<int32_t> state_steps;
    std::vector<int32_t> state_slots;
    int num_pairs = 0;
    int num_states = 0;
  };
  double FitnessInput(double x) const;
  // Model mode: the transition lists of the pairs' slots, sorted, into totals_.
  void DrainTransitions();
  struct OutcomeNode {
    envs::Transition outcome;
    int64_t count = 0;
    int32_t next = -1;
  };

  int num_actions_;
  FitnessMode mode_;
  double gamma_;
  Keys pairs_;
  Keys states_;
  LaneMarks lanes_[kLanes];
  std::vector<double> to_go_;         // return-to-go per step of the current episode
  std::vector<double> inputs_;        // fitness input per step that first visits its pair
  std::vector<double> episode_rewards_;  // AddBatch: the rewards of the episode being added
  std::vector<OutcomeNode> outcomes_;  // model mode: per pair slot, a list of its outcomes
  BatchStatistics totals_;
  bool exponential_ = false;
  double exp_mean_ = 0.0;
  double exp_scale_ = 0.0;  // beta / std
};

}  // namespace erpo::rollout

#endif  // ERPO_ROLLOUT_BATCH_H_
