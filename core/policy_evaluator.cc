#include "core/policy_evaluator.h"

#include <utility>

#include "base/cpu_time.h"

namespace erpo::core {

PolicyEvaluator::PolicyEvaluator(std::shared_ptr<const envs::TabularMdp> mdp, double optimal_return,
                                 envs::OracleOptions oracle)
    : mdp_(std::move(mdp)), optimal_return_(optimal_return), oracle_(oracle) {}

PolicyEvaluator::~PolicyEvaluator() {
  {
    base::MutexLock lock(mu_);
    stopping_ = true;
    waiting_.reset();
  }
  changed_.NotifyAll();
  if (thread_.joinable()) thread_.join();
}

PolicyEvaluation PolicyEvaluator::Evaluate(int64_t iteration, const envs::PolicyTable& policy,
                                           bool train) const {
  const int64_t began = base::ThreadCpuNanos();
  PolicyEvaluation out;
  out.iteration = iteration;
  if (train) {
    if (auto r = envs::ExpectedReturn(*mdp_, policy, oracle_); r.ok()) {
      out.train_return = *r;
      out.train_optimality = envs::Optimality(*r, optimal_return_);
    }
  }
  if (auto r = envs::ExpectedReturn(*mdp_, policy.GreedyActions(), oracle_); r.ok()) {
    out.greedy_return = *r;
    out.greedy_optimality = envs::Optimality(*r, optimal_return_);
  }
  cpu_ns_ += base::ThreadCpuNanos() - began;
  return out;
}

void PolicyEvaluator::Offer(int64_t iteration, envs::PolicyTable policy, bool train) {
  {
    base::MutexLock lock(mu_);
    // A waiting request that asked for pi_train's return is replaced only by another that does:
    // the greedy-only ones come every iteration and would starve it.
    if (waiting_ && waiting_->train && !train) return;
    waiting_ = Request{iteration, std::move(policy), train};
  }
  if (!thread_.joinable()) thread_ = std::thread([this] { Loop(); });
  changed_.NotifyAll();
}

void PolicyEvaluator::Loop() {
  base::MutexLock lock(mu_);
  while (true) {
    changed_.Wait(lock, [this] {
      mu_.AssertHeld();
      return stopping_ || waiting_.has_value();
    });
    if (stopping_) return;
    Request request = std::move(*waiting_);
    waiting_.reset();
    busy_ = true;
    lock.Unlock();
    PolicyEvaluation done = Evaluate(request.iteration, request.policy, request.train);
    lock.Lock();
    busy_ = false;
    // pi_train's return is the rarer figure: a greedy-only evaluation does not push out one
    // nobody has taken yet.
    if (!finished_ || !finished_->train_return || done.train_return) finished_ = std::move(done);
    changed_.NotifyAll();
  }
}

std::optional<PolicyEvaluation> PolicyEvaluator::Take() {
  base::MutexLock lock(mu_);
  return std::exchange(finished_, std::nullopt);
}

std::optional<PolicyEvaluation> PolicyEvaluator::Finish() {
  base::MutexLock lock(mu_);
  changed_.Wait(lock, [this] {
    mu_.AssertHeld();
    return stopping_ || (!busy_ && !waiting_.has_value());
  });
  return std::exchange(finished_, std::nullopt);
}

}  // namespace erpo::core
