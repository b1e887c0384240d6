#include "envs/shift_metrics.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace erpo::envs {
namespace {

// (next state, terminal) as one sortable key.
using Key = int64_t;
Key KeyOf(const Outcome& o) { return int64_t{o.next_state} * 2 + (o.terminal ? 1 : 0); }

void Distribution(const OutcomeRange& outcomes, std::vector<std::pair<Key, double>>* out) {
  out->clear();
  for (const Outcome& o : outcomes) out->emplace_back(KeyOf(o), o.probability);
  std::sort(out->begin(), out->end());
  // Outcomes differing only in reward share a key: merge them.
  size_t w = 0;
  for (size_t r = 0; r < out->size(); ++r) {
    if (w > 0 && (*out)[w - 1].first == (*out)[r].first) {
      (*out)[w - 1].second += (*out)[r].second;
    } else {
      (*out)[w++] = (*out)[r];
    }
  }
  out->resize(w);
}

double TotalVariation(const std::vector<std::pair<Key, double>>& p,
                      const std::vector<std::pair<Key, double>>& q) {
  double sum = 0.0;
  size_t i = 0;
  size_t j = 0;
  while (i < p.size() || j < q.size()) {
    if (j == q.size() || (i < p.size() && p[i].first < q[j].first)) {
      sum += p[i++].second;
    } else if (i == p.size() || q[j].first < p[i].first) {
      sum += q[j++].second;
    } else {
      sum += std::abs(p[i++].second - q[j++].second);
    }
  }
  // Rounding can push a sum of disjoint probabilities a hair past 2; TV is at most 1.
  return std::min(1.0, 0.5 * sum);
}

}  // namespace

absl::StatusOr<ShiftDistance> MeasureShift(const TabularMdp& base, const TabularMdp& shifted) {
  if (base.num_states() != shifted.num_states() || base.num_actions() != shifted.num_actions()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "cannot compare dynamics of different shapes: base has ", base.num_states(), " states x ",
        base.num_actions(), " actions, shifted has ", shifted.num_states(), " x ",
        shifted.num_actions()));
  }
  // Rounding in merged probabilities (1/3 + 1/3) is not a shift.
  constexpr double kNoChange = 1e-12;
  ShiftDistance result;
  double total = 0.0;
  std::vector<std::pair<Key, double>> p;
  std::vector<std::pair<Key, double>> q;
  for (int s = 0; s < base.num_states(); ++s) {
    if (!base.is_live(s) && !shifted.is_live(s)) continue;
    for (int a = 0; a < base.num_actions(); ++a) {
      Distribution(base.outcomes(s, a), &p);
      Distribution(shifted.outcomes(s, a), &q);
      double tv = TotalVariation(p, q);
      if (tv < kNoChange) tv = 0.0;
      total += tv;
      result.max_tv = std::max(result.max_tv, tv);
      ++result.pairs_compared;
      if (tv > 0.0) ++result.pairs_changed;
    }
  }
  if (result.pairs_compared > 0) result.mean_tv = total / result.pairs_compared;
  return result;
}

}  // namespace erpo::envs
