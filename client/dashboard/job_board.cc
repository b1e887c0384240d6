#include "client/dashboard/job_board.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include "absl/time/clock.h"
#include "client/dashboard/api_json.h"

namespace erpo::client::dashboard {

JobBoard::JobBoard(const CoordinatorClient* coordinator, const Options& options)
    : coordinator_(coordinator), options_(options) {}

JobBoard::~JobBoard() {
  {
    base::MutexLock lock(mu_);
    stopping_ = true;
    changed_.NotifyAll();
  }
  if (poller_.joinable()) poller_.join();
  std::map<std::string, std::unique_ptr<Watch>> watches;
  {
    base::MutexLock lock(watches_mu_);
    watches.swap(watches_);
  }
  for (auto& [id, watch] : watches) watch->context->TryCancel();
  for (auto& [id, watch] : watches) watch->thread.join();
}

void JobBoard::Start() {
  PollOnce();
  poller_ = std::thread([this] { PollLoop(); });
}

void JobBoard::PollLoop() {
  const auto interval = absl::ToChronoMilliseconds(options_.poll_interval);
  while (true) {
    {
      base::MutexLock lock(mu_);
      changed_.WaitFor(lock, interval, [&] { return stopping_.load(); });
      if (stopping_) return;
    }
    PollOnce();
  }
}

void JobBoard::PollOnce() {
  std::vector<v1::Job> jobs;
  v1::ServiceCounters counters;
  const grpc::Status status = coordinator_->ListAllJobs([&](const v1::ListJobsResponse& page) {
    jobs.insert(jobs.end(), page.jobs().begin(), page.jobs().end());
    counters = page.counters();
  });
  {
    base::MutexLock lock(mu_);
    polled_at_ = absl::Now();
    if (!status.ok()) {
      poll_error_ = ErrorJson(status, coordinator_->address())["error"].get<std::string>();
      return;
    }
    poll_error_.clear();
    counters_ = counters;
    for (const v1::Job& job : jobs) Upsert(job);
  }
  TendWatches();
}

void JobBoard::Upsert(const v1::Job& job) {
  auto it = entries_.find(job.job_id());
  if (it == entries_.end()) {
    order_.push_back(job.job_id());
    it = entries_.emplace(job.job_id(), Entry()).first;
  } else if (!ReplacesKnownView(job, it->second.job)) {
    return;
  }
  Entry& entry = it->second;
  entry.job = job;
  // A row needs the spec's names, not a spec text of up to 4 MiB or a base policy's table.
  v1::JobSpec& spec = *entry.job.mutable_spec();
  if (spec.env().has_spec_text()) spec.mutable_env()->set_spec_text("");
  if (spec.has_base_env() && spec.base_env().has_spec_text())
    spec.mutable_base_env()->set_spec_text("");
  if (spec.has_base_policy()) spec.mutable_base_policy()->clear_probabilities();
  nlohmann::json row = JobRowJson(job);
  if (entry.version != 0 && row == entry.row) return;
  entry.row = std::move(row);
  entry.version = ++version_;
  changed_.NotifyAll();
}

void JobBoard::TendWatches() {
  base::MutexLock watches_lock(watches_mu_);
  for (auto it = watches_.begin(); it != watches_.end();) {
    if (it->second->finished) {
      it->second->thread.join();
      it = watches_.erase(it);
    } else {
      ++it;
    }
  }
  if (stopping_) return;
  // The newest running jobs first: the ones a person just started and is looking at.
  std::vector<std::pair<std::string, int64_t>> to_watch;
  {
    base::MutexLock lock(mu_);
    for (auto id = order_.rbegin(); id != order_.rend(); ++id) {
      if (watches_.size() + to_watch.size() >= static_cast<size_t>(options_.max_watched_jobs))
        break;
      const v1::Job& job = entries_.at(*id).job;
      if ((job.state() == v1::JOB_STATE_RUNNING || job.state() == v1::JOB_STATE_QUEUED) &&
          !watches_.count(*id)) {
        to_watch.emplace_back(*id, job.iterations());
      }
    }
  }
  for (const auto& [id, from] : to_watch) {
    auto watch = std::make_unique<Watch>();
    watch->context = std::make_unique<grpc::ClientContext>();
    watch->thread =
        std::thread([this, id = id, from = from, context = watch->context.get(),
                     finished = &watch->finished] { WatchLoop(id, from, context, finished); });
    watches_.emplace(id, std::move(watch));
  }
}

void JobBoard::WatchLoop(const std::string& job_id, int64_t from_iteration,
                         grpc::ClientContext* context, std::atomic<bool>* finished) {
  auto reader = coordinator_->WatchJob(context, job_id, from_iteration);
  v1::JobEvent event;
  while (reader->Read(&event)) {
    base::MutexLock lock(mu_);
    if (event.has_job()) {
      Upsert(event.job());
      continue;
    }
    auto it = entries_.find(job_id);
    if (it == entries_.end()) continue;  // not listed yet: the next poll brings it
    v1::Job job = it->second.job;
    ApplyIteration(event.iteration(), &job);
    Upsert(job);
  }
  // Whatever ended it (the job, a cancelled context, a lost coordinator), the poll carries on
  // and a later TendWatches starts a new watch if the job still runs.
  reader->Finish();
  *finished = true;
}

JobBoard::Page JobBoard::List(std::optional<v1::JobState> state, int64_t offset,
                              int64_t limit) const {
  Page page;
  base::MutexLock lock(mu_);
  page.version = version_;
  for (auto id = order_.rbegin(); id != order_.rend(); ++id) {
    const Entry& entry = entries_.at(*id);
    ++page.states[StateName(entry.job.state())];
    if (state && entry.job.state() != *state) continue;
    if (page.matching >= offset && page.matching < offset + limit) page.rows.push_back(entry.row);
    ++page.matching;
  }
  return page;
}

JobBoard::Changes JobBoard::WaitForChanges(uint64_t since, absl::Duration timeout) const {
  Changes changes;
  base::MutexLock lock(mu_);
  changed_.WaitFor(lock, absl::ToChronoMilliseconds(timeout), [&] {
    mu_.AssertHeld();
    return version_ > since || stopping_.load();
  });
  changes.version = version_;
  if (version_ <= since) return changes;
  for (const auto& [id, entry] : entries_) {
    if (entry.version > since) changes.rows.push_back(entry.row);
  }
  return changes;
}

JobBoard::ClusterView JobBoard::Cluster() const {
  ClusterView view;
  {
    base::MutexLock watches_lock(watches_mu_);
    view.watched_jobs = static_cast<int>(watches_.size());
  }
  base::MutexLock lock(mu_);
  view.counters = counters_;
  view.error = poll_error_;
  view.polled_at = polled_at_;
  for (const auto& [id, entry] : entries_) ++view.states[StateName(entry.job.state())];
  return view;
}

void JobBoard::Track(const v1::Job& job) {
  {
    base::MutexLock lock(mu_);
    Upsert(job);
  }
  TendWatches();
}

}  // namespace erpo::client::dashboard
