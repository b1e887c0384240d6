// A job's thread (JobManager::RunJob): the ERPO loop over a RemoteSource, whose shards the
// lease scheduler hands to workers, and a Committer that makes each iteration durable while
// the next one samples.

#include <algorithm>
#include <chrono>
#include <utility>
#include <vector>

#include "base/status_macros.h"
#include "rollout/local_batch_source.h"
#include "rollout/parallel_sampler.h"
#include "server/job_codec.h"
#include "server/job_manager.h"
#include "server/job_manager_internal.h"
#include "server/metrics.h"

namespace erpo::server {

class JobManager::RemoteSource : public rollout::BatchSource {
 public:
  RemoteSource(JobManager* manager, std::shared_ptr<Job> job) : manager_(manager), job_(std::move(job)) {}

  absl::StatusOr<rollout::BatchStatistics> SampleStatistics(const rollout::SampleRequest& request) override {
    if (rollout::BatchSource* here = HereFor(request)) {
      const LocalSlot slot(manager_, cores_here_);
      ERPO_ASSIGN_OR_RETURN(rollout::BatchStatistics total, here->SampleStatistics(Resynced(request)));
      Sampled(total.steps);
      return total;
    }
    ERPO_RETURN_IF_ERROR(Sample(request, false).status());
    rollout::BatchStatistics total;
    base::MutexLock lock(job_->merge_mu);
    std::swap(total, job_->merged);
    Sampled(total.steps);
    return total;
  }

  absl::StatusOr<std::vector<rollout::EpisodeBatch>> SampleEpisodes(const rollout::SampleRequest& request) override {
    std::vector<rollout::EpisodeBatch> batches;
    if (rollout::BatchSource* here = HereFor(request)) {
      const LocalSlot slot(manager_, cores_here_);
      ERPO_ASSIGN_OR_RETURN(batches, here->SampleEpisodes(Resynced(request)));
    } else {
      ERPO_ASSIGN_OR_RETURN(std::vector<ShardBatch> results, Sample(request, true));
      batches.reserve(results.size());
      for (ShardBatch& r : results) batches.push_back(std::get<rollout::EpisodeBatch>(std::move(r)));
    }
    int64_t steps = 0;
    for (const rollout::EpisodeBatch& b : batches) steps += b.num_steps();
    Sampled(steps);
    return batches;
  }

 private:
  // The coordinator's cores sampling a job's iteration here (HereFor claimed them).
  class LocalSlot {
   public:
    LocalSlot(JobManager* manager, int cores) : manager_(manager), cores_(cores) {}
    ~LocalSlot() {
      base::MutexLock lock(manager_->mu_);
      manager_->sampling_here_now_ -= cores_;
    }
    LocalSlot(const LocalSlot&) = delete;
    LocalSlot& operator=(const LocalSlot&) = delete;

   private:
    JobManager* manager_;
    int cores_;
  };

  // The coordinator's own sampler for this request, when its estimated steps (the last
  // iteration's, or the batch's bound before the first) are at most
  // ManagerOptions::local_sampling_steps and sampling them here costs less than leasing them
  // (ClaimLocalSlot). The episodes are the same whoever samples them (their streams depend on
  // the seed, iteration and episode index alone), so this changes no result.
  rollout::BatchSource* HereFor(const rollout::SampleRequest& request) {
    const int64_t limit = manager_->options_.local_sampling_steps;
    const envs::TabularMdp& mdp = *job_->setup.mdp;
    const int64_t estimate = last_steps_ >= 0 ? last_steps_ : request.batch_size * mdp.max_steps();
    cores_here_ = limit > 0 && estimate <= limit && mdp.num_pairs() <= kLocalSamplingMaxPairs
                      ? ClaimLocalCores(request, estimate)
                      : 0;
    if (cores_here_ == 0) return nullptr;
    if (here_ == nullptr) {
      // A thread per core; each iteration uses as many as it claimed.
      auto source = rollout::LocalBatchSource::Create(
          job_->setup.mdp, {job_->setup.params.fitness_mode, job_->setup.params.gamma},
          manager_->local_sampling_cores_);
      if (!source.ok()) {
        base::MutexLock lock(manager_->mu_);
        manager_->sampling_here_now_ -= std::exchange(cores_here_, 0);
        return nullptr;
      }
      here_ = *std::move(source);
      here_in_sync_ = false;
    }
    here_->set_threads_in_use(cores_here_);
    return here_.get();
  }
  // How many of the coordinator's cores to sample `steps` here on, 0 for none: those not
  // sampling another job's iteration already (so many jobs at once go to the workers; with no
  // worker connected, one even so, since nothing else would sample it), at most one a shard,
  // when no worker is connected or leasing costs more (LeasingCostsLess: the rows
  // an update changed go to the workers; whole tables, on a job's first iteration, once a
  // worker, or after iterations sampled here, are not charged, since a job's iterations
  // amortise them: charged, a 10^6-state job sampled its first iteration here, and the
  // coordinator built 90 MB of sampling tables for it). The cores claimed are the caller's
  // until a LocalSlot gives them back.
  int ClaimLocalCores(const rollout::SampleRequest& request, int64_t steps) const {
    const envs::TabularMdp& mdp = *job_->setup.mdp;
    const int64_t rows = request.all_states_changed ? 0 : static_cast<int64_t>(request.changed_states.size());
    const int64_t shards = rollout::ShardCount(request.batch_size, request.shard_size);
    base::MutexLock lock(manager_->mu_);
    const bool no_worker = manager_->workers_.empty();
    const int cores = std::max<int>(
        no_worker ? 1 : 0,
        static_cast<int>(std::min<int64_t>(manager_->local_sampling_cores_ - manager_->sampling_here_now_, shards)));
    if (cores < 1) return 0;
    if (LeasingCostsLess(steps, rows, mdp.num_actions(), static_cast<int>(manager_->workers_.size()),
                         static_cast<int>(manager_->counters_.slots), cores)) {
      return 0;
    }
    manager_->sampling_here_now_ += cores;
    return cores;
  }
  // The request for the coordinator's sampler: its tables miss the updates of iterations the
  // workers sampled, so after those it rebuilds them whole.
  rollout::SampleRequest Resynced(rollout::SampleRequest request) const {
    if (!here_in_sync_) request.all_states_changed = true;
    return request;
  }
  void Sampled(int64_t steps) {
    last_steps_ = steps;
    here_in_sync_ = cores_here_ > 0;  // this iteration was sampled here
    if (here_in_sync_) {
      base::MutexLock lock(manager_->mu_);
      ++manager_->counters_.iterations_sampled_here;
    }
  }

  absl::StatusOr<std::vector<ShardBatch>> Sample(const rollout::SampleRequest& request, bool episodes) {
    std::vector<ShardBatch> results;
    {
      base::MutexLock lock(manager_->mu_);
      Job& job = *job_;
      job.sampling = true;
      job.want_episodes = episodes;
      job.iteration = request.iteration;
      job.w = request.w;
      job.version = request.iteration;
      job.all_changed = request.all_states_changed;
      job.done_shards = 0;
      {
        base::MutexLock merge_lock(job.merge_mu);
        job.merged = rollout::BatchStatistics();
        job.merged_iteration = request.iteration;
      }
      const std::vector<rollout::Shard> shards = rollout::CutShards(request.batch_size, request.shard_size);
      job.results.assign(episodes ? shards.size() : 0, std::nullopt);
      manager_->scheduler_.BeginIteration(job.id, request.iteration, shards);
      manager_->WorkChanged();
      const int total = static_cast<int>(shards.size());
      job.total_shards = total;
      while (job.done_shards < total && !job.cancel_requested && !manager_->shutdown_) {
        manager_->job_progress_.WaitFor(lock, std::chrono::milliseconds(100));
        manager_->scheduler_.Expire(absl::Now());
        manager_->WorkChanged();
      }
      job.sampling = false;
      manager_->scheduler_.EndIteration(job.id);
      if (job.done_shards < total) {
        job.results.clear();
        return absl::CancelledError(job.cancel_requested ? "cancelled" : "coordinator shutting down");
      }
      if (episodes) {
        results.reserve(job.results.size());
        for (std::optional<ShardBatch>& r : job.results) results.push_back(*std::move(r));
      }
      job.results.clear();
    }
    return results;
  }

  // Tables of this many (state, action) pairs or fewer: the coordinator's copy of the sampling
  // tables (16 bytes a pair, made on first use) stays within what it holds of the job anyway
  // (pi_old, pi_new, GetPolicy's copy, the best: 32 bytes a pair). Up to 2^18 before: a 10^5-
  // state GridWorld's iterations of 45000 steps were then leased at 1.7 times the time.
  static constexpr int64_t kLocalSamplingMaxPairs = int64_t{1} << 24;

  JobManager* manager_;
  std::shared_ptr<Job> job_;
  std::unique_ptr<rollout::LocalBatchSource> here_;  // created on first use
  bool here_in_sync_ = false;  // here_'s tables are of the last iteration's policies
  int cores_here_ = 0;  // claimed for the iteration sampled here; 0: leased
  int64_t last_steps_ = -1;
};

// Commits a job's iterations in order on a thread of its own, those queued meanwhile together,
// so the fsyncs overlap the sampling of the next iterations; announces each (watchers,
// GetPolicy) once durable.
class JobManager::Committer {
 public:
  Committer(JobManager* manager, std::shared_ptr<Job> job)
      : manager_(manager), job_(std::move(job)), thread_([this] { Loop(); }) {}
  ~Committer() {
    Drain().IgnoreError();  // the job thread has taken any error from Submit or Drain
    {
      base::MutexLock lock(mu_);
      stop_ = true;
    }
    changed_.NotifyAll();
    thread_.join();
  }

  // Queues this commit behind the ones not yet durable (waiting while kMaxQueued are); the
  // error of an earlier one, if any.
  absl::Status Submit(Commit commit) {
    base::MutexLock lock(mu_);
    changed_.Wait(lock, [this] {
      mu_.AssertHeld();
      return queue_.size() < kMaxQueued || !error_.ok();
    });
    if (!error_.ok()) return error_;
    queue_.push_back(std::move(commit));
    changed_.NotifyAll();
    return absl::OkStatus();
  }

  absl::Status Drain() {
    base::MutexLock lock(mu_);
    ++draining_;
    changed_.NotifyAll();
    changed_.Wait(lock, [this] {
      mu_.AssertHeld();
      return Idle();
    });
    --draining_;
    return error_;
  }

 private:
  // Commits queued while the previous transaction ran go in one transaction (one fsync): on a
  // small map an iteration takes less than an fsync, which bounded the job's pace. A job runs at
  // most this many iterations ahead of its durable ones (their records and pi_new rows held).
  static constexpr size_t kMaxQueued = 64;
  // And a transaction begins at most this often unless kMaxQueued / 2 are waiting (or a Drain
  // is): a 100-state job's iterations of 0.2 ms were otherwise committed 1.75 at a time, and
  // the committer's SQLite work on the core beside the job thread's slowed it by a fifth.
  // Iterations are announced up to this much later; none is acknowledged before it is durable.
  static constexpr absl::Duration kMinCommitInterval = absl::Milliseconds(10);

  bool Idle() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return queue_.empty() && !busy_; }
  bool HasWork() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !queue_.empty() || stop_; }

  void Loop() {
    while (true) {
      std::vector<Commit> commits;
      {
        base::MutexLock lock(mu_);
        changed_.Wait(lock, [this] {
          mu_.AssertHeld();
          return HasWork();
        });
        if (queue_.empty()) return;
        const absl::Time due = last_began_ + kMinCommitInterval;
        while (!stop_ && draining_ == 0 && queue_.size() < kMaxQueued / 2 && absl::Now() < due) {
          changed_.WaitFor(lock, absl::ToChronoNanoseconds(due - absl::Now()));
        }
        last_began_ = absl::Now();
        commits.assign(std::make_move_iterator(queue_.begin()), std::make_move_iterator(queue_.end()));
        queue_.clear();
        busy_ = true;
      }
      std::vector<std::string> records;
      std::vector<JobStore::IterationCommit> rows;
      records.reserve(commits.size());
      rows.reserve(commits.size());
      for (const Commit& commit : commits) {
        records.push_back(EncodeReport(commit.report));
        rows.push_back({commit.report.record.iteration, records.back(), commit.snapshot});
      }
      const absl::Time began = absl::Now();
      absl::Status st = manager_->store_->CommitIterations(job_->id, rows);
      manager_->metrics_->ObserveStoreCommit(absl::Now() - began);
      if (st.ok()) {
        // Counted before it is announced: whoever sees the iteration sees it counted.
        for (const Commit& commit : commits) {
          manager_->metrics_->IterationCommitted(commit.report.record.episodes, commit.report.record.env_steps);
        }
        {
          base::WriterMutexLock lock(job_->policy_mu);
          for (Commit& commit : commits) {
            if (commit.pi_new) {
              job_->committed_pi_new = *std::move(commit.pi_new);
            } else {
              const PolicyRowsUpdate& changed = *commit.changed;
              const int actions = changed.num_actions;
              for (size_t i = 0; i < changed.rows.size(); ++i) {
                std::copy_n(changed.probabilities.begin() + static_cast<std::ptrdiff_t>(i * actions), actions,
                            job_->committed_pi_new.row(changed.rows[i]).begin());
              }
            }
          }
          job_->committed_w = commits.back().w;
          job_->committed_iterations = commits.back().report.record.iteration + 1;
        }
        base::MutexLock lock(manager_->mu_);
        for (const Commit& commit : commits) job_->AddReport(commit.report);
        job_->snapshot_current = commits.back().snapshot.has_value();
        job_->updated_unix_ms = NowUnixMs();
        manager_->job_progress_.NotifyAll();
      }
      base::MutexLock lock(mu_);
      if (!st.ok()) error_ = st;
      busy_ = false;
      changed_.NotifyAll();
    }
  }

  JobManager* manager_;
  std::shared_ptr<Job> job_;
  base::Mutex mu_;
  base::CondVar changed_;  // queue_, busy_, error_ or stop_ changed
  std::vector<Commit> queue_ ABSL_GUARDED_BY(mu_);
  bool busy_ ABSL_GUARDED_BY(mu_) = false;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  int draining_ ABSL_GUARDED_BY(mu_) = 0;  // callers waiting in Drain: commit at once
  absl::Time last_began_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  absl::Status error_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;
};

void JobManager::RunJob(std::shared_ptr<Job> job) {
  if (job->state != JobState::kRunning) {
    if (absl::Status st = store_->SetState(job->id, JobState::kRunning, ""); !st.ok()) {
      FinishJob(job, JobState::kFailed, absl::StrCat("store: ", st.message()));
      return;
    }
    base::MutexLock lock(mu_);
    SetJobState(*job, JobState::kRunning);
    job->updated_unix_ms = NowUnixMs();
  }
  job->started = absl::Now();
  // Small policies are snapshotted with every iteration; large ones (a 10^6-state table is 32
  // MB) at most every few seconds, and not at the end: the job's result replaces its snapshot
  // as it ends (FinishJob, which saves one itself if the result cannot be stored), and a final
  // 64 MB snapshot written only to be dropped raised the coordinator's peak by its size. A
  // restart resumes from the last snapshot and replays the iterations after it:
  // deterministic, so they come out as committed.
  const size_t snapshot_bytes = job->adaptation->pi_new().data().size() * sizeof(double);
  const bool snapshot_always = snapshot_bytes <= options_.snapshot_every_iteration_bytes;
  // And no more often than keeps their writing (about 100 MB/s with the fsync) near a tenth of
  // the time: a 10^7-state table's 320 MB every 5 s took most of the coordinator's time.
  const absl::Duration snapshot_interval =
      std::max(options_.snapshot_interval, absl::Seconds(10.0 * static_cast<double>(snapshot_bytes) / 100e6));
  absl::Time last_snapshot = absl::Now();
  RemoteSource source(this, job);
  Committer committer(this, job);
  bool committed_here = false;  // this run has submitted a commit (rows since are deltas)
  while (!job->adaptation->done()) {
    {
      base::MutexLock lock(mu_);
      if (job->cancel_requested || shutdown_) break;
    }
    const absl::Time began = absl::Now();
    absl::StatusOr<core::IterationRecord> record = job->adaptation->RunIteration(source);
    if (!record.ok()) {
      if (absl::IsCancelled(record.status())) break;
      committer.Drain().IgnoreError();  // the job fails with the iteration's own error
      FinishJob(job, JobState::kFailed, std::string(record.status().message()));
      return;
    }
    metrics_->ObserveIteration(absl::Now() - began);  // replayed ones too: they were sampled again
    IterationReport report{*record, absl::ToDoubleSeconds(absl::Now() - job->started)};
    // The changed rows, copied once: the next iteration's leases carry them (replayed ones
    // too), and the commit applies them to GetPolicy's copy.
    auto changed = std::make_shared<const PolicyRowsUpdate>(
        DeltaRows(job->adaptation->pi_new(), record->iteration + 1, job->adaptation->last_changed_states()));
    std::optional<IterationReport> replayed;
    {
      base::MutexLock lock(mu_);
      job->delta = changed;
      if (record->iteration < static_cast<int64_t>(job->reports.size())) {
        replayed = job->reports[static_cast<size_t>(record->iteration)];
      }
    }
    if (replayed) {  // committed before a restart: check it came out the same, and go on
      if (replayed->record.mean_return != record->mean_return ||
          replayed->record.total_env_steps != record->total_env_steps) {
        FinishJob(job, JobState::kFailed,
                  absl::StrCat("replaying iteration ", record->iteration,
                               " after a restart gave a different batch than was committed"));
        return;
      }
      continue;
    }
    std::optional<std::string> snapshot;
    if (snapshot_always || (!job->adaptation->done() && absl::Now() - last_snapshot >= snapshot_interval)) {
      snapshot = job->adaptation->Snapshot();
      last_snapshot = absl::Now();
    }
    // Committed (while the next iteration samples) before it is announced. GetPolicy's copy of
    // pi_new takes the rows the update changed; whole (32 MB on 10^6 states, a fifth of an
    // iteration's time copied) only on this run's first commit and a result other than pi_new.
    Commit commit{report, std::move(snapshot), std::nullopt, std::move(changed), job->adaptation->ResultWeight()};
    const envs::PolicyTable& pi_new = job->adaptation->ResultPiNew();
    if (!committed_here || &pi_new != &job->adaptation->pi_new()) commit.pi_new = pi_new;
    committed_here = true;
    const absl::Status committed = committer.Submit(std::move(commit));
    if (!committed.ok()) {
      FinishJob(job, JobState::kFailed, absl::StrCat("store: ", committed.message()));
      return;
    }
  }
  if (absl::Status st = committer.Drain(); !st.ok()) {
    FinishJob(job, JobState::kFailed, absl::StrCat("store: ", st.message()));
    return;
  }
  bool cancelled = false;
  {
    base::MutexLock lock(mu_);
    cancelled = job->cancel_requested;
  }
  if (job->adaptation->done()) {
    FinishJob(job, JobState::kDone, job->adaptation->stop_reason());
  } else if (cancelled) {
    FinishJob(job, JobState::kCancelled, "cancelled by a client");
  }
  // Otherwise the coordinator is shutting down: the job stays running in the store.
}

}  // namespace erpo::server
