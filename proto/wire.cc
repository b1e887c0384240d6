#include "proto/wire.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>

#include "absl/strings/str_cat.h"
#include "base/status_macros.h"

namespace erpo::wire {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the wire's fixed-width step arrays are little-endian, copied as they are in memory");

// Writes `values` as unsigned integers of the narrowest width (1, 2 or 4 bytes) that holds
// them all and returns the width. (A negative value takes 4 bytes and comes back as itself.)
template <typename T>
uint32_t Pack(absl::Span<const T> values, std::string* out) {
  uint32_t bits = 0;  // the OR of all values: its highest bit is the largest value's
  for (const T v : values) bits |= static_cast<uint32_t>(v);
  const uint32_t width = bits < (1u << 8) ? 1 : bits < (1u << 16) ? 2 : 4;
  out->resize(values.size() * width);
  char* p = out->data();
  auto put = [&]<typename U>(U) {
    for (size_t i = 0; i < values.size(); ++i) {
      const U u = static_cast<U>(values[i]);
      std::memcpy(p + i * sizeof(U), &u, sizeof(U));
    }
  };
  if (width == 1) put(uint8_t{});
  if (width == 2) put(uint16_t{});
  if (width == 4) put(uint32_t{});
  return width;
}

// The inverse of Pack. INVALID_ARGUMENT, naming `field`, for a width other than 1, 2 or 4 or a
// payload that is not a whole number of values (an absent field, width 0 and no bytes, is
// empty). Values beyond T are clamped to its largest (uint16 reward ids: no palette has that
// many, so the coordinator's checks reject them).
template <typename T>
absl::Status Unpack(uint32_t width, const std::string& bytes, const char* field, std::vector<T>* out) {
  out->clear();
  if (width == 0 && bytes.empty()) return absl::OkStatus();
  if (width != 1 && width != 2 && width != 4) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": width ", width, "; widths are 1, 2 or 4 bytes"));
  }
  if (bytes.size() % width != 0) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", bytes.size(), " bytes is not a whole number of ",
                                                   width, "-byte values"));
  }
  const size_t n = bytes.size() / width;
  out->resize(n);
  const char* p = bytes.data();
  auto get = [&]<typename U>(U) {
    for (size_t i = 0; i < n; ++i) {
      U u;
      std::memcpy(&u, p + i * sizeof(U), sizeof(U));
      if constexpr (std::is_unsigned_v<T> && sizeof(T) < sizeof(U)) {
        (*out)[i] = static_cast<T>(std::min<U>(u, std::numeric_limits<T>::max()));
      } else {
        (*out)[i] = static_cast<T>(u);
      }
    }
  };
  if (width == 1) get(uint8_t{});
  if (width == 2) get(uint16_t{});
  if (width == 4) get(uint32_t{});
  return absl::OkStatus();
}

// Keys and counts as Pack's narrowest widths, each sum's low half as 8 bytes, and its high half
// only when some sum does not fit in 64 bits (elsewhere the high half is the low's sign).
void ToProto(const std::vector<rollout::VisitStat>& stats, v1::VisitStats* out) {
  const size_t n = stats.size();
  std::vector<int32_t> keys(n), counts(n);
  bool wide = false;
  for (size_t i = 0; i < n; ++i) {
    keys[i] = stats[i].key;
    counts[i] = stats[i].count;
    wide |= stats[i].sum.high() != (static_cast<int64_t>(stats[i].sum.low()) >> 63);
  }
  out->set_key_width(Pack(absl::MakeConstSpan(keys), out->mutable_keys()));
  out->set_count_width(Pack(absl::MakeConstSpan(counts), out->mutable_counts()));
  std::string* low = out->mutable_sum_low();
  low->resize(n * 8);
  for (size_t i = 0; i < n; ++i) {
    const uint64_t v = stats[i].sum.low();
    std::memcpy(low->data() + i * 8, &v, 8);
  }
  if (wide) {
    std::string* high = out->mutable_sum_high();
    high->resize(n * 8);
    for (size_t i = 0; i < n; ++i) {
      const int64_t v = stats[i].sum.high();
      std::memcpy(high->data() + i * 8, &v, 8);
    }
  }
}

// INVALID_ARGUMENT for arrays of unequal length or a payload that is not whole values.
absl::StatusOr<std::vector<rollout::VisitStat>> FromProto(const v1::VisitStats& stats, const char* field) {
  std::vector<int32_t> keys, counts;
  ERPO_RETURN_IF_ERROR(Unpack(stats.key_width(), stats.keys(), field, &keys));
  ERPO_RETURN_IF_ERROR(Unpack(stats.count_width(), stats.counts(), field, &counts));
  const size_t n = keys.size();
  const bool wide = !stats.sum_high().empty();
  if (counts.size() != n || stats.sum_low().size() != n * 8 || (wide && stats.sum_high().size() != n * 8)) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ", n, " keys, ", counts.size(), " counts, ", stats.sum_low().size(), " and ",
        stats.sum_high().size(), " bytes of sums (8 bytes a key, the high halves all or none)"));
  }
  std::vector<rollout::VisitStat> out(n);
  for (size_t i = 0; i < n; ++i) {
    uint64_t low = 0;
    std::memcpy(&low, stats.sum_low().data() + i * 8, 8);
    int64_t high = static_cast<int64_t>(low) >> 63;
    if (wide) std::memcpy(&high, stats.sum_high().data() + i * 8, 8);
    out[i] = rollout::VisitStat{keys[i], counts[i], rollout::FixedSum::FromHalves(high, low)};
  }
  return out;
}

}  // namespace

void ToProto(const rollout::BatchStatistics& stats, v1::BatchStatistics* out) {
  out->Clear();
  ToProto(stats.pairs, out->mutable_pairs());
  ToProto(stats.states, out->mutable_states());
  out->set_episodes(stats.episodes);
  out->set_steps(stats.steps);
  out->set_return_sum_high(stats.return_sum.high());
  out->set_return_sum_low(stats.return_sum.low());
  out->set_min_value(stats.min_value);
  out->set_max_value(stats.max_value);
  out->set_return_square_sum_high(stats.return_square_sum.high());
  out->set_return_square_sum_low(stats.return_square_sum.low());
  if (!stats.transitions.empty()) {
    v1::TransitionCounts* t = out->mutable_transitions();
    const int n = static_cast<int>(stats.transitions.size());
    t->mutable_pairs()->Reserve(n);
    t->mutable_next_states()->Reserve(n);
    t->mutable_outcomes()->Reserve(n);
    t->mutable_counts()->Reserve(n);
    for (const rollout::TransitionCount& c : stats.transitions) {
      t->add_pairs(c.pair);
      t->add_next_states(c.next_state);
      t->add_outcomes((static_cast<uint32_t>(c.reward_id) << 1) | static_cast<uint32_t>(c.terminal));
      t->add_counts(c.count);
    }
  }
}

absl::StatusOr<rollout::BatchStatistics> FromProto(const v1::BatchStatistics& stats) {
  rollout::BatchStatistics out;
  ERPO_ASSIGN_OR_RETURN(out.pairs, FromProto(stats.pairs(), "statistics.pairs"));
  ERPO_ASSIGN_OR_RETURN(out.states, FromProto(stats.states(), "statistics.states"));
  out.episodes = stats.episodes();
  out.steps = stats.steps();
  out.return_sum = rollout::FixedSum::FromHalves(stats.return_sum_high(), stats.return_sum_low());
  out.min_value = stats.min_value();
  out.max_value = stats.max_value();
  out.return_square_sum = rollout::FixedSum::FromHalves(stats.return_square_sum_high(), stats.return_square_sum_low());
  const v1::TransitionCounts& t = stats.transitions();
  const int n = t.pairs_size();
  if (t.next_states_size() != n || t.outcomes_size() != n || t.counts_size() != n) {
    return absl::InvalidArgumentError("statistics.transitions: arrays of unequal length");
  }
  out.transitions.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const uint32_t outcome = t.outcomes(i);
    if ((outcome >> 1) > 0xFFFFu) return absl::InvalidArgumentError("statistics.transitions: reward term out of range");
    out.transitions.push_back(rollout::TransitionCount{t.pairs(i), t.next_states(i), static_cast<uint16_t>(outcome >> 1),
                                                       (outcome & 1u) != 0, t.counts(i)});
  }
  return out;
}

void ToProto(const rollout::EpisodeBatch& batch, v1::EpisodeBatch* out) {
  out->Clear();
  out->set_first_episode(batch.first_episode);
  out->set_state_width(Pack(absl::MakeConstSpan(batch.states), out->mutable_states()));
  out->set_action_width(Pack(absl::MakeConstSpan(batch.actions), out->mutable_actions()));
  out->set_reward_id_width(Pack(absl::MakeConstSpan(batch.reward_ids), out->mutable_reward_ids()));
  out->mutable_episode_offsets()->Add(batch.episode_offsets.begin(), batch.episode_offsets.end());
  out->mutable_returns()->Add(batch.returns.begin(), batch.returns.end());
}

absl::StatusOr<rollout::EpisodeBatch> FromProto(const v1::EpisodeBatch& batch) {
  rollout::EpisodeBatch out;
  out.first_episode = batch.first_episode();
  ERPO_RETURN_IF_ERROR(Unpack(batch.state_width(), batch.states(), "episodes.states", &out.states));
  ERPO_RETURN_IF_ERROR(Unpack(batch.action_width(), batch.actions(), "episodes.actions", &out.actions));
  ERPO_RETURN_IF_ERROR(Unpack(batch.reward_id_width(), batch.reward_ids(), "episodes.reward_ids", &out.reward_ids));
  out.episode_offsets.assign(batch.episode_offsets().begin(), batch.episode_offsets().end());
  out.returns.assign(batch.returns().begin(), batch.returns().end());
  return out;
}

void ToProto(const envs::PolicyTable& policy, v1::PolicyTable* out) {
  out->set_states(policy.num_states());
  out->set_actions(policy.num_actions());
  out->mutable_probabilities()->Assign(policy.data().begin(), policy.data().end());
}

absl::StatusOr<envs::PolicyTable> FromProto(const v1::PolicyTable& policy, const char* field) {
  if (policy.states() < 1 || policy.actions() < 1 ||
      static_cast<int64_t>(policy.probabilities_size()) !=
          static_cast<int64_t>(policy.states()) * policy.actions()) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": needs states >= 1, actions >= 1 and states * actions probabilities; got ",
        policy.states(), " x ", policy.actions(), " and ", policy.probabilities_size(), " values"));
  }
  envs::PolicyTable table(policy.states(), policy.actions());
  for (int s = 0; s < policy.states(); ++s) {
    std::copy_n(policy.probabilities().begin() + static_cast<ptrdiff_t>(s) * policy.actions(),
                policy.actions(), table.row(s).begin());
  }
  return table;
}

}  // namespace erpo::wire
