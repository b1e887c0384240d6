#include "experiments/baselines/table_optimizers.h"

#include <cmath>

namespace erpo::baselines {

double SparseGradient::Norm() const {
  double sum = 0.0;
  for (const int64_t i : indices_) sum += values_[i] * values_[i];
  return std::sqrt(sum);
}

void SparseGradient::Scale(double factor) {
  for (const int64_t i : indices_) values_[i] *= factor;
}

void SparseGradient::Clear() {
  for (const int64_t i : indices_) {
    values_[i] = 0.0;
    touched_[i] = 0;
  }
  indices_.clear();
}

double ClipGradientNorm(SparseGradient& gradient, double max_norm) {
  const double norm = gradient.Norm();
  // PyTorch's constant: keeps the factor finite for a zero gradient.
  const double factor = max_norm / (norm + 1e-6);
  if (factor < 1.0) gradient.Scale(factor);
  return norm;
}

SparseAdam::SparseAdam(int64_t size, const Options& options)
    : options_(options), m_(static_cast<size_t>(size), 0.0), v_(static_cast<size_t>(size), 0.0) {}

void SparseAdam::Step(absl::Span<double> params, const SparseGradient& gradient) {
  ++step_;
  const double b1 = options_.beta1;
  const double b2 = options_.beta2;
  const double bias_correction1 = 1.0 - std::pow(b1, static_cast<double>(step_));
  const double sqrt_bias_correction2 = std::sqrt(1.0 - std::pow(b2, static_cast<double>(step_)));
  const double step_size = options_.learning_rate / bias_correction1;
  for (const int64_t i : gradient.indices()) {
    const double g = gradient.value(i);
    m_[i] = b1 * m_[i] + (1.0 - b1) * g;
    v_[i] = b2 * v_[i] + (1.0 - b2) * g * g;
    params[i] -= step_size * m_[i] / (std::sqrt(v_[i]) / sqrt_bias_correction2 + options_.eps);
  }
}

LazyRmsprop::LazyRmsprop(int64_t size, const Options& options)
    : options_(options),
      square_avg_(static_cast<size_t>(size), 0.0),
      last_step_(static_cast<size_t>(size), 0) {}

void LazyRmsprop::Step(absl::Span<double> params, const SparseGradient& gradient) {
  ++step_;
  const double alpha = options_.alpha;
  for (const int64_t i : gradient.indices()) {
    const int64_t missed = step_ - 1 - last_step_[i];
    double avg = square_avg_[i];
    if (missed > 0 && avg != 0.0) avg *= std::pow(alpha, static_cast<double>(missed));
    const double g = gradient.value(i);
    avg = alpha * avg + (1.0 - alpha) * g * g;
    square_avg_[i] = avg;
    last_step_[i] = step_;
    params[i] -= options_.learning_rate * g / (std::sqrt(avg) + options_.eps);
  }
}

double LazyRmsprop::square_average(int64_t index) const {
  const int64_t missed = step_ - last_step_[index];
  return square_avg_[index] * std::pow(options_.alpha, static_cast<double>(missed));
}

}  // namespace erpo::baselines
