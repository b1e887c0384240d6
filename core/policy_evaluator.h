#ifndef ERPO_CORE_POLICY_EVALUATOR_H_
#define ERPO_CORE_POLICY_EVALUATOR_H_

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <thread>

#include "base/mutex.h"
#include "envs/oracle.h"
#include "envs/policy_table.h"
#include "envs/tabular_mdp.h"

namespace erpo::core {

// One iteration's training policy, evaluated exactly (the oracle).
struct PolicyEvaluation {
  int64_t iteration = 0;  // whose pi_train this is
  std::optional<double> train_return;  // unset when only the greedy policy was asked for
  std::optional<double> greedy_return;
  std::optional<double> train_optimality;
  std::optional<double> greedy_optimality;
};

// Evaluates training policies exactly, inline or on a thread of its own so that the job's
// iterations never wait for the oracle. In the background it holds at most one request
// waiting: a newer one replaces it (the evaluation skips iterations when it lags), and only
// the newest finished evaluation is kept for the next Take. Thread-safe.
class PolicyEvaluator {
 public:
  PolicyEvaluator(std::shared_ptr<const envs::TabularMdp> mdp, double optimal_return,
                  envs::OracleOptions oracle);
  ~PolicyEvaluator();  // waits for the evaluation under way, drops the waiting one
  PolicyEvaluator(const PolicyEvaluator&) = delete;
  PolicyEvaluator& operator=(const PolicyEvaluator&) = delete;

  // pi_train's return (when `train`) and its greedy policy's, now.
  PolicyEvaluation Evaluate(int64_t iteration, const envs::PolicyTable& policy, bool train) const;
  // The same on the evaluator's thread (started on the first call).
  void Offer(int64_t iteration, envs::PolicyTable policy, bool train);
  // The newest evaluation finished since the last Take, if any; does not wait.
  std::optional<PolicyEvaluation> Take();
  // Waits until nothing is under way or waiting, then Take().
  std::optional<PolicyEvaluation> Finish();
  // The CPU time its evaluations have taken, inline and in the background, in seconds.
  double cpu_seconds() const { return static_cast<double>(cpu_ns_.load()) * 1e-9; }

 private:
  struct Request {
    int64_t iteration = 0;
    envs::PolicyTable policy;
    bool train = false;
  };
  void Loop();

  const std::shared_ptr<const envs::TabularMdp> mdp_;
  const double optimal_return_;
  const envs::OracleOptions oracle_;
  base::Mutex mu_;
  base::CondVar changed_;
  std::optional<Request> waiting_ ABSL_GUARDED_BY(mu_);
  bool busy_ ABSL_GUARDED_BY(mu_) = false;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::optional<PolicyEvaluation> finished_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;  // started by the first Offer (one caller thread offers)
  mutable std::atomic<int64_t> cpu_ns_{0};
};

}  // namespace erpo::core

#endif  // ERPO_CORE_POLICY_EVALUATOR_H_
