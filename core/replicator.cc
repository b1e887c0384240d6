#include "core/replicator.h"

#include <algorithm>
#include <cmath>

namespace erpo::core {

AffineFitness FitnessFor(const ErpoParams& params, const rollout::BatchStatistics& stats,
                         double return_lower_bound) {
  AffineFitness phi;
  switch (params.transform) {
    case FitnessTransformKind::kMinMax:
      if (!(stats.max_value > stats.min_value)) {
        phi.no_op = true;
        break;
      }
      phi.shift = stats.min_value;
      phi.scale = 1.0 / (stats.max_value - stats.min_value);
      phi.offset = params.kappa;
      break;
    case FitnessTransformKind::kFixedShift:
      phi.shift = return_lower_bound;
      phi.offset = params.kappa;
      break;
    case FitnessTransformKind::kExponential:
      break;  // applied per visit while accumulating
  }
  return phi;
}

ReplicatorResult ReplicatorUpdate(const rollout::BatchStatistics& stats, const AffineFitness& phi,
                                  double alpha, double p_floor, envs::PolicyTable* pi_new) {
  ReplicatorResult result;
  if (phi.no_op) return result;
  const int num_actions = pi_new->num_actions();
  std::vector<double> fitness(num_actions);
  std::vector<double> updated(num_actions);
  size_t pair_index = 0;
  const auto& pairs = stats.pairs;
  for (const rollout::VisitStat& state_stat : stats.states) {
    const int32_t s = state_stat.key;
    // phi is affine, so the mean of phi over visits is phi of the mean input.
    const double neutral = phi(state_stat.sum.Mean(state_stat.count));
    fitness.assign(num_actions, neutral);
    const int32_t first_pair = s * num_actions;
    while (pair_index < pairs.size() && pairs[pair_index].key < first_pair) ++pair_index;
    for (; pair_index < pairs.size() && pairs[pair_index].key < first_pair + num_actions; ++pair_index) {
      const rollout::VisitStat& p = pairs[pair_index];
      fitness[p.key - first_pair] = phi(p.sum.Mean(p.count));
      ++result.pairs_seen;
    }
    absl::Span<double> row = pi_new->row(s);
    double mean_fitness = 0.0;
    for (int a = 0; a < num_actions; ++a) mean_fitness += row[a] * fitness[a];
    if (!(mean_fitness > 0.0) || !std::isfinite(mean_fitness)) continue;
    double total = 0.0;
    for (int a = 0; a < num_actions; ++a) {
      updated[a] = row[a] * std::pow(fitness[a] / mean_fitness, alpha);
      total += updated[a];
    }
    if (!(total > 0.0) || !std::isfinite(total)) continue;  // leave the row as it was
    double floored_total = 0.0;
    for (int a = 0; a < num_actions; ++a) {
      updated[a] = std::max(updated[a] / total, p_floor);
      floored_total += updated[a];
    }
    for (int a = 0; a < num_actions; ++a) row[a] = updated[a] / floored_total;
    result.updated_states.push_back(s);
  }
  return result;
}

}  // namespace erpo::core
