#include "client/dashboard/job_follower.h"

#include <utility>

namespace erpo::client::dashboard {

JobFollower::JobFollower(const CoordinatorClient* coordinator, const std::string& job_id,
                         int64_t from_iteration)
    : coordinator_(coordinator),
      thread_([this, job_id, from_iteration] { Run(job_id, from_iteration); }) {}

JobFollower::~JobFollower() {
  {
    base::MutexLock lock(mu_);
    closing_ = true;
    taken_.NotifyAll();
  }
  context_.TryCancel();
  thread_.join();
}

void JobFollower::Run(const std::string& job_id, int64_t from_iteration) {
  auto reader = coordinator_->WatchJob(&context_, job_id, from_iteration);
  v1::JobEvent event;
  std::optional<v1::Job> final_job;
  while (reader->Read(&event)) {
    base::MutexLock lock(mu_);
    if (event.has_job()) {
      final_job = event.job();
    } else {
      taken_.Wait(lock, [&] {
        mu_.AssertHeld();
        return queued_.size() < kMaxQueued || closing_;
      });
      queued_.push_back(event.iteration());
    }
    arrived_.NotifyAll();
  }
  grpc::Status status = reader->Finish();
  base::MutexLock lock(mu_);
  if (status.ok() && final_job) {
    final_job_ = std::move(final_job);
  } else if (status.ok()) {
    error_ = grpc::Status(grpc::StatusCode::UNAVAILABLE, "the watch ended before the job did");
  } else {
    error_ = std::move(status);
  }
  arrived_.NotifyAll();
}

JobFollower::Batch JobFollower::Take(absl::Duration wait, size_t max_iterations) {
  Batch batch;
  base::MutexLock lock(mu_);
  arrived_.WaitFor(lock, absl::ToChronoMilliseconds(wait), [&] {
    mu_.AssertHeld();
    return !queued_.empty() || final_job_ || error_;
  });
  while (!queued_.empty() && batch.iterations.size() < max_iterations) {
    batch.iterations.push_back(std::move(queued_.front()));
    queued_.pop_front();
  }
  taken_.NotifyAll();
  if (queued_.empty()) {
    batch.final_job = final_job_;
    batch.error = error_;
  }
  return batch;
}

}  // namespace erpo::client::dashboard
