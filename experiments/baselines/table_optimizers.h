#ifndef ERPO_EXPERIMENTS_BASELINES_TABLE_OPTIMIZERS_H_
#define ERPO_EXPERIMENTS_BASELINES_TABLE_OPTIMIZERS_H_

#include <cstdint>
#include <vector>

#include "absl/types/span.h"

namespace erpo::baselines {

// First-order optimizers over one flat table of parameters (PPO's and A2C's logits and values),
// with the semantics of the PyTorch optimizers stable-baselines3 uses, but stepping only the
// entries a minibatch's gradient touches. A tabular minibatch touches the rows of the states in
// it, a small part of a table that may have 1e4-1e6 rows, so every step costs O(touched
// entries), never O(table).

// A gradient that is zero outside a set of touched entries: a dense value array (allocated once,
// size of the table) plus the list of touched indices, so clearing, norms and optimizer steps
// walk only the touched entries. An entry added with value 0 still counts as touched (PyTorch's
// sparse gradients of an embedding row behave the same). Thread-compatible.
class SparseGradient {
 public:
  explicit SparseGradient(int64_t size)
      : values_(static_cast<size_t>(size), 0.0), touched_(values_.size(), 0) {}

  int64_t size() const { return static_cast<int64_t>(values_.size()); }
  void Add(int64_t index, double g) {
    if (touched_[index] == 0) {
      touched_[index] = 1;
      indices_.push_back(index);
    }
    values_[index] += g;
  }
  double value(int64_t index) const { return values_[index]; }
  // The touched entries in the order they were first added.
  absl::Span<const int64_t> indices() const { return indices_; }

  // Euclidean norm over the touched entries (the others are zero).
  double Norm() const;
  void Scale(double factor);
  // Zeroes the touched entries and forgets them.
  void Clear();

 private:
  std::vector<double> values_;
  std::vector<uint8_t> touched_;
  std::vector<int64_t> indices_;
};

// torch.nn.utils.clip_grad_norm_ as SB3 calls it before every optimizer step: when the global
// norm exceeds `max_norm`, scales the gradient by max_norm / (norm + 1e-6). Returns the norm
// before clipping.
double ClipGradientNorm(SparseGradient& gradient, double max_norm);

// Adam with torch.optim.Adam's update formula (betas 0.9 / 0.999, bias correction, eps added to
// the bias-corrected sqrt of the second moment; SB3 passes eps = 1e-5) but with
// torch.optim.SparseAdam's treatment of sparsity: the step counter is global, and the moments
// and parameters of an entry change only in steps whose gradient touches it. Dense Adam would
// also decay the moments of untouched entries and keep moving their parameters along the old
// momentum; that has no exact O(touched) form, so this is not dense Adam: an entry seen in
// every step follows dense Adam exactly, an entry seen rarely keeps its moments from the last
// time it was seen. Thread-compatible.
class SparseAdam {
 public:
  struct Options {
    double learning_rate = 3e-4;
    double beta1 = 0.9;
    double beta2 = 0.999;
    double eps = 1e-8;
  };
  SparseAdam(int64_t size, const Options& options);

  // One step on the entries `gradient` touches.
  void Step(absl::Span<double> params, const SparseGradient& gradient);

  int64_t steps() const { return step_; }
  double first_moment(int64_t index) const { return m_[index]; }
  double second_moment(int64_t index) const { return v_[index]; }

 private:
  // Constant after construction.
  Options options_;
  std::vector<double> m_;
  std::vector<double> v_;
  int64_t step_ = 0;
};

// RMSprop with torch.optim.RMSprop's semantics as SB3's A2C configures it (alpha 0.99, eps
// 1e-5 added after the square root, no momentum, not centered, no weight decay). A dense step
// with a zero gradient leaves a parameter alone and multiplies its square average by alpha, so
// the lazy form is exact: an entry touched again after k untouched steps first decays its square
// average by alpha^k. Thread-compatible.
class LazyRmsprop {
 public:
  struct Options {
    double learning_rate = 7e-4;
    double alpha = 0.99;
    double eps = 1e-5;
  };
  LazyRmsprop(int64_t size, const Options& options);

  // One step on the entries `gradient` touches.
  void Step(absl::Span<double> params, const SparseGradient& gradient);

  int64_t steps() const { return step_; }
  // Entry `index`'s square average as dense RMSprop would hold it now.
  double square_average(int64_t index) const;

 private:
  // Constant after construction.
  Options options_;
  std::vector<double> square_avg_;
  std::vector<int64_t> last_step_;  // the step that last updated square_avg_[i] (0: never)
  int64_t step_ = 0;
};

}  // namespace erpo::baselines

#endif  // ERPO_EXPERIMENTS_BASELINES_TABLE_OPTIMIZERS_H_
