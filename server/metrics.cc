#include "server/metrics.h"

#include <string>
#include <utility>

#include "prometheus/family.h"

namespace erpo::server {
namespace {

// Bucket bounds in seconds, from the project's measurements (docs/BENCHMARKS.md):
// an iteration takes about 1 ms on frozenlake, 13-20 ms on gridworld/100x100 and 2.6-3.1 s on
// 10^6 states;
const prometheus::Histogram::BucketBoundaries kIterationBuckets = {
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 25, 60};
// a commit (one transaction, of every iteration queued meanwhile) is an fsync or two (about a
// millisecond here), more with a large policy's snapshot (32 MB at 10^6 states);
const prometheus::Histogram::BucketBoundaries kCommitBuckets = {
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5};
// a GetJob answers in about 100 us; ListEnvironments' first call takes 1.5 s, a large table's
// upload or GetPolicy seconds, a WatchJob as long as its job.
const prometheus::Histogram::BucketBoundaries kRpcBuckets = {
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30};

prometheus::Counter& NewCounter(prometheus::Registry& registry, const std::string& name, const std::string& help,
                                const prometheus::Labels& labels = {}) {
  return prometheus::BuildCounter().Name(name).Help(help).Register(registry).Add(labels);
}

prometheus::Gauge& NewGauge(prometheus::Registry& registry, const std::string& name, const std::string& help) {
  return prometheus::BuildGauge().Name(name).Help(help).Register(registry).Add({});
}

prometheus::Histogram& NewHistogram(prometheus::Registry& registry, const std::string& name, const std::string& help,
                                    const prometheus::Histogram::BucketBoundaries& buckets) {
  return prometheus::BuildHistogram().Name(name).Help(help).Register(registry).Add({}, buckets);
}

// A counter that mirrors a total kept elsewhere (the JobManager's): moved up to it.
void AdvanceTo(prometheus::Counter& counter, int64_t total) {
  const double delta = static_cast<double>(total) - counter.Value();
  if (delta > 0) counter.Increment(delta);
}

}  // namespace

absl::string_view RpcName(Rpc rpc) {
  switch (rpc) {
    case Rpc::kSubmitJob: return "SubmitJob";
    case Rpc::kGetJob: return "GetJob";
    case Rpc::kListJobs: return "ListJobs";
    case Rpc::kCancelJob: return "CancelJob";
    case Rpc::kWatchJob: return "WatchJob";
    case Rpc::kGetPolicy: return "GetPolicy";
    case Rpc::kListEnvironments: return "ListEnvironments";
    case Rpc::kUploadEnvironment: return "UploadEnvironment";
    case Rpc::kGetUpload: return "GetUpload";
    case Rpc::kGetEnvironment: return "GetEnvironment";
  }
  return "unknown";
}

CoordinatorMetrics::CoordinatorMetrics() : registry_(std::make_shared<prometheus::Registry>()) {
  prometheus::Registry& r = *registry_;
  iterations_ = &NewCounter(r, "erpo_iterations_total", "Iterations committed to the store, over all jobs.");
  episodes_ = &NewCounter(r, "erpo_episodes_total", "Episodes in the batches of the committed iterations.");
  env_steps_ = &NewCounter(r, "erpo_env_steps_total", "Environment steps in the batches of the committed iterations.");
  iterations_sampled_here_ =
      &NewCounter(r, "erpo_iterations_sampled_here_total",
                  "Iterations the coordinator sampled itself (--local-sampling-steps) rather than leased.");
  leases_offered_ = &NewCounter(r, "erpo_leases_offered_total", "Leases of shards given to workers.");
  leases_reoffered_ = &NewCounter(r, "erpo_leases_reoffered_total",
                                  "Shards offered again after a lease ended without a result (deadline, lost "
                                  "worker, failure, stale or rejected result).");
  leases_duplicated_ = &NewCounter(r, "erpo_leases_duplicated_total",
                                   "Second copies of straggling shards given to idle workers.");
  auto& results = prometheus::BuildCounter()
                      .Name("erpo_results_total")
                      .Help("Worker results by outcome: accepted (first valid result of its shard), stale "
                            "(lease expired or not current, shard done, iteration over, other policy "
                            "version) or rejected (malformed).")
                      .Register(r);
  results_accepted_ = &results.Add({{"outcome", "accepted"}});
  results_stale_ = &results.Add({{"outcome", "stale"}});
  results_rejected_ = &results.Add({{"outcome", "rejected"}});
  jobs_evicted_ = &NewCounter(r, "erpo_jobs_evicted_total",
                              "Ended jobs dropped from memory (the store answers for them).");
  ended_jobs_rebuilt_ = &NewCounter(r, "erpo_ended_jobs_rebuilt_total",
                                    "Ended jobs rebuilt from their spec to answer GetPolicy (those ended before the "
                                    "store kept results).");
  auto& wire = prometheus::BuildCounter()
                   .Name("erpo_wire_bytes_total")
                   .Help("Bytes of worker-stream messages (serialised size), by direction from the coordinator.")
                   .Register(r);
  wire_received_ = &wire.Add({{"direction", "received"}});
  wire_sent_ = &wire.Add({{"direction", "sent"}});
  auto& jobs = prometheus::BuildGauge()
                   .Name("erpo_jobs")
                   .Help("Jobs by state, ended ones in the store included.")
                   .Register(r);
  for (JobState state : {JobState::kQueued, JobState::kRunning, JobState::kDone, JobState::kFailed,
                         JobState::kCancelled}) {
    jobs_by_state_[static_cast<size_t>(state)] = &jobs.Add({{"state", std::string(JobStateName(state))}});
  }
  workers_ = &NewGauge(r, "erpo_workers_connected", "Workers with an open stream.");
  slots_ = &NewGauge(r, "erpo_slots_connected", "Sampling slots of the connected workers.");
  shards_pending_ = &NewGauge(r, "erpo_shards_pending",
                              "Shards of the iterations being sampled that wait for a worker (every connected "
                              "slot holds its four leases): the autoscaling signal.");
  leases_outstanding_ = &NewGauge(r, "erpo_leases_outstanding", "Leases held by workers, not yet returned.");
  iteration_duration_ = &NewHistogram(r, "erpo_iteration_duration_seconds",
                                      "Time an iteration took to sample and update, its commit not included.",
                                      kIterationBuckets);
  store_commit_duration_ = &NewHistogram(r, "erpo_store_commit_duration_seconds",
                                         "Time the store took to commit a transaction of iterations (records, snapshots, fsync).",
                                         kCommitBuckets);
  auto& rpcs = prometheus::BuildHistogram()
                   .Name("erpo_rpc_duration_seconds")
                   .Help("Time the coordinator's handlers took, by method (not WorkerService.Connect).")
                   .Register(r);
  for (int i = 0; i < kRpcCount; ++i) {
    rpc_duration_[static_cast<size_t>(i)] =
        &rpcs.Add({{"method", std::string(RpcName(static_cast<Rpc>(i)))}}, kRpcBuckets);
  }
}

CoordinatorMetrics::~CoordinatorMetrics() = default;

void CoordinatorMetrics::IterationCommitted(int64_t episodes, int64_t env_steps) {
  episodes_->Increment(static_cast<double>(episodes));
  env_steps_->Increment(static_cast<double>(env_steps));
  iterations_->Increment();  // last: a scrape that sees the iteration sees its steps
}

void CoordinatorMetrics::ObserveIteration(absl::Duration took) {
  iteration_duration_->Observe(absl::ToDoubleSeconds(took));
}

void CoordinatorMetrics::ObserveStoreCommit(absl::Duration took) {
  store_commit_duration_->Observe(absl::ToDoubleSeconds(took));
}

void CoordinatorMetrics::ObserveRpc(Rpc rpc, absl::Duration took) {
  rpc_duration_[static_cast<size_t>(rpc)]->Observe(absl::ToDoubleSeconds(took));
}

void CoordinatorMetrics::SetStateSource(StateSource source) {
  base::MutexLock lock(source_mu_);
  source_ = std::move(source);
}

void CoordinatorMetrics::Publish(const CoordinatorState& state) const {
  for (size_t i = 0; i < jobs_by_state_.size(); ++i) jobs_by_state_[i]->Set(static_cast<double>(state.jobs_by_state[i]));
  workers_->Set(static_cast<double>(state.workers));
  slots_->Set(static_cast<double>(state.slots));
  shards_pending_->Set(static_cast<double>(state.shards_pending));
  leases_outstanding_->Set(static_cast<double>(state.leases_outstanding));
  AdvanceTo(*leases_offered_, state.leases_offered);
  AdvanceTo(*leases_reoffered_, state.leases_reoffered);
  AdvanceTo(*leases_duplicated_, state.leases_duplicated);
  AdvanceTo(*results_accepted_, state.results_accepted);
  AdvanceTo(*results_stale_, state.results_stale);
  AdvanceTo(*results_rejected_, state.results_rejected);
  AdvanceTo(*jobs_evicted_, state.jobs_evicted);
  AdvanceTo(*ended_jobs_rebuilt_, state.ended_jobs_rebuilt);
  AdvanceTo(*iterations_sampled_here_, state.iterations_sampled_here);
}

std::vector<prometheus::MetricFamily> CoordinatorMetrics::Collect() const {
  base::MutexLock lock(source_mu_);
  if (source_) Publish(source_());
  return registry_->Collect();
}

}  // namespace erpo::server
