#include "server/lease_scheduler.h"

#include <algorithm>

namespace erpo::server {

void LeaseScheduler::AddWorker(uint64_t worker, int slots) {
  workers_[worker].slots = std::clamp(slots, 1, 256);
  WorkChanged();
}

void LeaseScheduler::RemoveWorker(uint64_t worker) {
  for (auto it = leases_.begin(); it != leases_.end();) {
    if (it->second.worker != worker) {
      ++it;
      continue;
    }
    OfferAgain(it->second);
    it = leases_.erase(it);
  }
  workers_.erase(worker);
  WorkChanged();
}

void LeaseScheduler::Heard(uint64_t worker) {
  auto w = workers_.find(worker);
  if (w == workers_.end() || !w->second.silent) return;
  w->second.silent = false;
  WorkChanged();
}

void LeaseScheduler::AddJob(const std::string& job_id) {
  if (jobs_.emplace(job_id, Job()).second) order_.push_back(job_id);
}

void LeaseScheduler::RemoveJob(const std::string& job_id) {
  const auto at = std::find(order_.begin(), order_.end(), job_id);
  if (at == order_.end()) return;
  if (static_cast<size_t>(at - order_.begin()) < next_job_) --next_job_;
  order_.erase(at);
  jobs_.erase(job_id);
  for (auto it = leases_.begin(); it != leases_.end();) {
    if (it->second.job_id != job_id) {
      ++it;
      continue;
    }
    Release(it->second);
    it = leases_.erase(it);
  }
  for (auto& [id, worker] : workers_) worker.refusals.erase(job_id);
}

void LeaseScheduler::BeginIteration(const std::string& job_id, int64_t iteration,
                                    const std::vector<rollout::Shard>& shards) {
  Job& job = jobs_.at(job_id);
  job.sampling = true;
  job.iteration = iteration;
  job.shards.clear();
  job.pending.clear();
  job.done_shards = 0;
  job.done_time = absl::ZeroDuration();
  for (const rollout::Shard& s : shards) {
    job.pending.push_back(static_cast<int>(job.shards.size()));
    job.shards.push_back(Shard{s.first, s.count, false, true, 0, absl::Time()});
  }
  WorkChanged();
}

void LeaseScheduler::EndIteration(const std::string& job_id) {
  Job& job = jobs_.at(job_id);
  job.sampling = false;
  job.shards.clear();
  job.pending.clear();
}

bool LeaseScheduler::BackingOff(const Worker& worker, const std::string& job_id, absl::Time now) const {
  auto refused = worker.refusals.find(job_id);
  return refused != worker.refusals.end() && now < refused->second.until;
}

std::optional<LeaseScheduler::Lease> LeaseScheduler::Take(uint64_t worker_id, absl::Time now) {
  auto w = workers_.find(worker_id);
  if (w == workers_.end()) return std::nullopt;
  Worker& worker = w->second;
  if (worker.silent || worker.outstanding >= 4 * worker.slots || order_.empty()) return std::nullopt;
  const bool slots_full = worker.outstanding >= worker.slots;
  const size_t n = order_.size();
  for (size_t k = 0; k < n; ++k) {
    const size_t index = (next_job_ + k) % n;
    const std::string& job_id = order_[index];
    Job& job = jobs_.at(job_id);
    if (!job.sampling || job.pending.empty() || BackingOff(worker, job_id, now)) continue;
    if (slots_full && AnotherHasAFreeSlot(worker_id, job_id, now)) continue;
    next_job_ = index + 1;  // round-robin: the next lease starts with the next job
    const int shard = job.pending.front();
    job.pending.pop_front();
    job.shards[shard].pending = false;
    Lease lease = Grant(worker_id, worker, job_id, job, shard, now);
    // The last free slot is taken: workers that held back for it may queue ahead now.
    if (worker.outstanding == worker.slots && !job.pending.empty() && workers_.size() > 1 &&
        !AnotherHasAFreeSlot(worker_id, job_id, now)) {
      WorkChanged();
    }
    return lease;
  }
  if (worker.outstanding > 0) return std::nullopt;  // only an idle worker takes copies
  return StragglerCopy(worker_id, now);
}

bool LeaseScheduler::AnotherHasAFreeSlot(uint64_t worker_id, const std::string& job_id, absl::Time now) const {
  for (const auto& [id, other] : workers_) {
    if (id != worker_id && !other.silent && other.outstanding < other.slots && !BackingOff(other, job_id, now)) {
      return true;
    }
  }
  return false;
}

std::optional<LeaseScheduler::Lease> LeaseScheduler::StragglerCopy(uint64_t worker_id, absl::Time now) {
  Worker& worker = workers_.at(worker_id);
  for (const std::string& job_id : order_) {
    Job& job = jobs_.at(job_id);
    if (!job.sampling || job.done_shards == 0 || BackingOff(worker, job_id, now) ||
        2 * job.done_shards < static_cast<int>(job.shards.size())) {
      continue;
    }
    // A shard is straggling once it has taken three times the iteration's mean so far.
    const absl::Duration patience = std::max(absl::Milliseconds(50), 3 * job.done_time / job.done_shards);
    for (int s = 0; s < static_cast<int>(job.shards.size()); ++s) {
      const Shard& shard = job.shards[s];
      if (shard.done || shard.pending || shard.copies >= 2 || now - shard.offered_at < patience) continue;
      bool held_here = false;
      for (const auto& [id, lease] : leases_) {
        held_here |= lease.job_id == job_id && lease.shard == s && lease.worker == worker_id;
      }
      if (held_here) continue;
      ++counters_.leases_duplicated;
      return Grant(worker_id, worker, job_id, job, s, now);
    }
  }
  return std::nullopt;
}

LeaseScheduler::Lease LeaseScheduler::Grant(uint64_t worker_id, Worker& worker, const std::string& job_id,
                                            Job& job, int shard_index, absl::Time now) {
  Shard& shard = job.shards[shard_index];
  if (shard.copies++ == 0) shard.offered_at = now;
  Lease lease;
  lease.id = next_lease_++;
  lease.worker = worker_id;
  lease.job_id = job_id;
  lease.iteration = job.iteration;
  lease.shard = shard_index;
  lease.first = shard.first;
  lease.count = shard.count;
  lease.deadline = now + lease_timeout_;
  leases_[lease.id] = lease;
  ++worker.outstanding;
  ++counters_.leases_offered;
  return lease;
}

const LeaseScheduler::Lease* LeaseScheduler::Current(uint64_t worker, uint64_t lease_id) const {
  auto it = leases_.find(lease_id);
  if (it == leases_.end() || it->second.worker != worker) return nullptr;
  const Lease& lease = it->second;
  auto job = jobs_.find(lease.job_id);
  if (job == jobs_.end() || !job->second.sampling || job->second.iteration != lease.iteration ||
      job->second.shards[lease.shard].done) {
    return nullptr;
  }
  return &lease;
}

LeaseScheduler::Outcome LeaseScheduler::Complete(uint64_t worker, uint64_t lease_id, int64_t version,
                                                 bool fits, absl::Time now, Lease* ended) {
  auto it = leases_.find(lease_id);
  if (it == leases_.end() || it->second.worker != worker) return Outcome::kStale;  // expired, or not its
  const Lease lease = std::move(it->second);
  leases_.erase(it);
  Release(lease);
  if (ended != nullptr) *ended = lease;
  Job& job = jobs_.at(lease.job_id);  // RemoveJob ends a job's leases
  // Copies of stragglers are possible once nothing is pending: a result may give idle
  // workers work.
  if (job.pending.empty()) WorkChanged();
  if (!job.sampling || job.iteration != lease.iteration || version != lease.iteration ||
      job.shards[lease.shard].done) {
    OfferAgain(lease);  // a result for another version left the shard with no lease at all
    return Outcome::kStale;
  }
  if (!fits) {
    OfferAgain(lease);
    return Outcome::kRejected;
  }
  Shard& shard = job.shards[lease.shard];
  shard.done = true;
  ++job.done_shards;
  job.done_time += now - shard.offered_at;
  workers_.at(worker).refusals.erase(lease.job_id);  // its back-off from the job ends
  return Outcome::kAccepted;
}

std::optional<std::string> LeaseScheduler::Fail(uint64_t worker, uint64_t lease_id, absl::Time now) {
  auto it = leases_.find(lease_id);
  if (it == leases_.end() || it->second.worker != worker) return std::nullopt;
  const bool stale = Current(worker, lease_id) == nullptr;
  const Lease lease = std::move(it->second);
  leases_.erase(it);
  OfferAgain(lease);
  Release(lease);
  if (stale) {
    WorkChanged();  // its slot is free
    return std::nullopt;
  }
  Worker::Refusals& refusals = workers_.at(worker).refusals[lease.job_id];
  refusals.until = now + std::min(absl::Milliseconds(10) * (int64_t{1} << std::min(refusals.failures, 9)),
                                  absl::Seconds(5));
  ++refusals.failures;
  WorkChanged();
  return lease.job_id;
}

void LeaseScheduler::Expire(absl::Time now) {
  for (auto it = leases_.begin(); it != leases_.end();) {
    if (it->second.deadline > now) {
      ++it;
      continue;
    }
    OfferAgain(it->second);
    Release(it->second);
    if (auto w = workers_.find(it->second.worker); w != workers_.end()) w->second.silent = true;
    it = leases_.erase(it);
  }
}

void LeaseScheduler::OfferAgain(const Lease& lease) {
  auto it = jobs_.find(lease.job_id);
  if (it == jobs_.end()) return;
  Job& job = it->second;
  if (!job.sampling || job.iteration != lease.iteration) return;  // that iteration is over
  Shard& shard = job.shards[lease.shard];
  if (shard.done || shard.pending) return;
  shard.pending = true;
  job.pending.push_front(lease.shard);
  ++counters_.leases_reoffered;
  WorkChanged();
}

int64_t LeaseScheduler::pending_shards() const {
  int64_t pending = 0;
  for (const auto& [id, job] : jobs_) {
    if (job.sampling) pending += static_cast<int64_t>(job.pending.size());
  }
  return pending;
}

void LeaseScheduler::Release(const Lease& lease) {
  if (auto w = workers_.find(lease.worker); w != workers_.end()) --w->second.outstanding;
}

bool LeasingCostsLess(int64_t steps, int64_t changed_rows, int actions, int workers, int slots, int here_threads) {
  if (workers < 1 || slots < 1) return false;
  constexpr double kStepNs = 60.0, kByteNs = 3.5, kRoundTripNs = 2.5e6;
  const double steps_ns = static_cast<double>(steps) * kStepNs;
  const double row_bytes = 8.0 * actions + 4.0;
  const double leased_ns = steps_ns / slots + kRoundTripNs + static_cast<double>(changed_rows) * row_bytes * kByteNs;
  return leased_ns < steps_ns / std::max(1, here_threads);
}

}  // namespace erpo::server
