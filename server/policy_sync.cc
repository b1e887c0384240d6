#include "server/policy_sync.h"

#include <algorithm>
#include <utility>

namespace erpo::server {
namespace {

PolicyRowsUpdate FullRows(const envs::PolicyTable& table, bool old_policy, int64_t version) {
  PolicyRowsUpdate update;
  update.old_policy = old_policy;
  update.version = version;
  update.from_version = -1;
  update.num_states = table.num_states();
  update.num_actions = table.num_actions();
  update.rows.resize(static_cast<size_t>(table.num_states()));
  for (int s = 0; s < table.num_states(); ++s) update.rows[static_cast<size_t>(s)] = s;
  update.probabilities.assign(table.data().begin(), table.data().end());
  return update;
}

}  // namespace

PolicyRowsUpdate DeltaRows(const envs::PolicyTable& pi_new, int64_t version, absl::Span<const int32_t> rows) {
  PolicyRowsUpdate delta;
  delta.version = version;
  delta.from_version = version - 1;
  delta.num_states = pi_new.num_states();
  delta.num_actions = pi_new.num_actions();
  delta.rows.assign(rows.begin(), rows.end());
  // The replicator update's rows come in increasing order; a sort of them each lease was 4.6%
  // of the coordinator's CPU on 10^6 states.
  if (!std::is_sorted(delta.rows.begin(), delta.rows.end())) std::sort(delta.rows.begin(), delta.rows.end());
  delta.probabilities.reserve(delta.rows.size() * static_cast<size_t>(delta.num_actions));
  for (const int32_t s : delta.rows) {
    const auto row = pi_new.row(s);
    delta.probabilities.insert(delta.probabilities.end(), row.begin(), row.end());
  }
  return delta;
}

std::vector<std::shared_ptr<const PolicyRowsUpdate>> PolicySync::UpdatesFor(
    uint64_t worker, const std::string& job_id, const envs::PolicyTable& pi_old,
    const envs::PolicyTable& pi_new, int64_t version,
    const std::shared_ptr<const PolicyRowsUpdate>& delta, bool all_changed) {
  std::vector<std::shared_ptr<const PolicyRowsUpdate>> updates;
  Sent& sent = sent_[worker][job_id];
  if (!sent.has_old) {
    updates.push_back(std::make_shared<const PolicyRowsUpdate>(FullRows(pi_old, true, 0)));
    sent.has_old = true;
  }
  if (sent.new_version != version) {
    const bool delta_fits = sent.new_version == version - 1 && !all_changed && delta != nullptr &&
                            delta->version == version && delta->from_version == version - 1;
    updates.push_back(delta_fits ? delta
                                 : std::make_shared<const PolicyRowsUpdate>(FullRows(pi_new, false, version)));
    sent.new_version = version;
  }
  return updates;
}

bool PolicySync::SendEnvironment(uint64_t worker, const std::string& job_id) {
  Sent& sent = sent_[worker][job_id];
  return !std::exchange(sent.has_env, true);
}

void PolicySync::Forget(uint64_t worker, const std::string& job_id) {
  if (auto w = sent_.find(worker); w != sent_.end()) w->second.erase(job_id);
}

void PolicySync::ForgetJob(const std::string& job_id) {
  for (auto& [worker, jobs] : sent_) jobs.erase(job_id);
}

void PolicySync::ForgetWorker(uint64_t worker) { sent_.erase(worker); }

}  // namespace erpo::server
