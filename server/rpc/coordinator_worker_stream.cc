#include "server/rpc/coordinator_worker_stream.h"

#include <algorithm>
#include <cstddef>
#include <optional>
#include <string>
#include <thread>
#include <utility>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "proto/wire.h"
#include "server/metrics.h"
#include "server/rpc/conversions.h"
#include "spdlog/spdlog.h"

namespace erpo::server::rpc {
namespace {

// Writes a message and counts its bytes; false once the stream broke.
bool WriteCounted(CoordinatorWorkerStream::Stream& stream, CoordinatorMetrics& metrics,
                  const v1::CoordinatorMessage& message) {
  if (!stream.Write(message)) return false;
  metrics.WireSent(message.ByteSizeLong());
  return true;
}

// Writes a lease, after the policy rows the worker lacks for it; false once the stream broke.
bool WriteOffer(CoordinatorWorkerStream::Stream& stream, CoordinatorMetrics& metrics, const LeaseOffer& offer) {
  bool written = true;
  for (const auto& shared : offer.policy_updates) {
    const PolicyRowsUpdate& update = *shared;
    const int per_chunk = RowsPerChunk(update.num_actions, kWorkerRowsChunkBytes);
    const int total = static_cast<int>(update.rows.size());
    for (int begin = 0; written && (begin < total || (total == 0 && begin == 0));
         begin += per_chunk) {
      const int end = std::min(total, begin + per_chunk);
      v1::CoordinatorMessage message;
      v1::PolicyRows* rows = message.mutable_policy_rows();
      rows->set_job_id(offer.job_id);
      rows->set_kind(update.old_policy ? v1::POLICY_KIND_OLD : v1::POLICY_KIND_NEW);
      rows->set_version(update.version);
      rows->set_from_version(update.from_version);
      rows->set_states(update.num_states);
      rows->set_actions(update.num_actions);
      rows->mutable_rows()->Add(update.rows.begin() + begin, update.rows.begin() + end);
      const auto values =
          update.probabilities.begin() + static_cast<ptrdiff_t>(begin) * update.num_actions;
      rows->mutable_probabilities()->Add(
          values, values + static_cast<ptrdiff_t>(end - begin) * update.num_actions);
      rows->set_last(end == total);
      written = WriteCounted(stream, metrics, message);
      if (total == 0) break;
    }
  }
  v1::CoordinatorMessage message;
  v1::Lease* lease = message.mutable_lease();
  lease->set_lease_id(offer.lease_id);
  lease->set_job_id(offer.job_id);
  if (offer.env) SourceToProto(*offer.env, lease->mutable_env());
  lease->set_iteration(offer.iteration);
  lease->set_first_episode(offer.first_episode);
  lease->set_count(offer.count);
  lease->set_seed(offer.seed);
  lease->set_w(offer.w);
  lease->set_policy_version(offer.policy_version);
  switch (offer.fitness_mode) {
    case rollout::FitnessMode::kEpisodeReturn: lease->set_fitness_mode(v1::FITNESS_MODE_EPISODE_RETURN); break;
    case rollout::FitnessMode::kReturnToGo: lease->set_fitness_mode(v1::FITNESS_MODE_RETURN_TO_GO); break;
    case rollout::FitnessMode::kModel: lease->set_fitness_mode(v1::FITNESS_MODE_MODEL); break;
  }
  lease->set_gamma(offer.gamma);
  lease->set_whole_episodes(offer.whole_episodes);
  lease->set_deadline_ms(offer.deadline_ms);
  return written && WriteCounted(stream, metrics, message);
}

}  // namespace

CoordinatorWorkerStream::CoordinatorWorkerStream(JobManager& manager, grpc::ServerContext& context,
                                                 Stream& stream, absl::AnyInvocable<void()> hello_read)
    : manager_(manager), hello_read_(std::move(hello_read)), context_(context), stream_(stream) {}

absl::Status CoordinatorWorkerStream::Run() {
  // 1. Hello.
  if (absl::Status accepted = AcceptHello(); !accepted.ok()) return accepted;

  // 2 and 3: the reader reads while this thread waits for work.
  {
    base::MutexLock lock(send_mu_);  // uncontended: the reader has not started
    last_write_ = absl::Now();
  }
  std::thread reader([this] { ReadUntilClosed(); });
  ServeUntilClosed();

  // 4. Closed.
  context_.TryCancel();  // ends the reader's Read if the worker is still there
  reader.join();
  manager_.UnregisterWorker(worker_);
  spdlog::info("worker {} disconnected", name_);
  return absl::OkStatus();
}

absl::Status CoordinatorWorkerStream::AcceptHello() {
  v1::WorkerMessage first;
  const bool read = stream_.Read(&first);
  hello_read_();
  if (!read && context_.IsCancelled()) {
    return absl::DeadlineExceededError("no hello in time: the stream was ended");
  }
  if (!read || !first.has_hello()) {
    return absl::InvalidArgumentError("the first message must be hello");
  }
  manager_.metrics().WireReceived(first.ByteSizeLong());
  const v1::Hello& hello = first.hello();
  if (hello.slots() < 1 || hello.slots() > 256) {
    return absl::InvalidArgumentError("hello.slots: must be in [1, 256]");
  }
  if (hello.protocol() != wire::kWorkerProtocol) {
    return absl::FailedPreconditionError(
        absl::StrCat("hello.protocol: the worker speaks worker protocol ", hello.protocol(),
                     ", this coordinator ", wire::kWorkerProtocol,
                     "; run an erpo-worker of the coordinator's build"));
  }
  name_ = absl::StrCat(hello.worker_id(), "#", hello.incarnation());
  worker_ = manager_.RegisterWorker(name_, hello.slots());
  spdlog::info("worker {} connected with {} slots", name_, hello.slots());
  return absl::OkStatus();
}

void CoordinatorWorkerStream::ServeUntilClosed() {
  // No IsCancelled() here: on a sync stream it polls the call's completion queue, about ten
  // futex calls an iteration, and a cancelled call ends the reader's Read anyway.
  while (reading_ && !manager_.shutting_down()) {
    const uint64_t generation = SendLeases(/*wait=*/true);
    if (!HeartbeatIfSilent()) break;
    if (more_) continue;  // a slot came free while the heartbeat held the lock
    if (draining_) {
      absl::SleepFor(absl::Milliseconds(50));  // it takes no more leases; wait for it to close
    } else {
      manager_.WaitForWork(generation, absl::Milliseconds(200));
    }
  }
}

void CoordinatorWorkerStream::ReadUntilClosed() {
  v1::WorkerMessage message;
  while (stream_.Read(&message)) {
    manager_.metrics().WireReceived(message.ByteSizeLong());
    manager_.Heard(worker_);
    switch (message.message_case()) {
      case v1::WorkerMessage::kResult:
        if (absl::Status st = SubmitResult(message.result()); !st.ok()) {
          // A worker that sends malformed data is not trusted with more: it is disconnected
          // and its leases are offered again.
          spdlog::warn("worker {}: result of lease {} rejected, disconnecting it: {}", name_,
                       message.result().lease_id(), std::string(st.message()));
          context_.TryCancel();
          reading_ = false;
          return;
        }
        SendLeases(/*wait=*/false);
        break;
      case v1::WorkerMessage::kLeaseFailed:
        spdlog::warn("worker {}: lease {} failed: {}", name_, message.lease_failed().lease_id(),
                     message.lease_failed().message());
        manager_.LeaseFailed(worker_, message.lease_failed().lease_id(),
                             message.lease_failed().message());
        SendLeases(/*wait=*/false);
        break;
      case v1::WorkerMessage::kDrain:
        draining_ = true;
        break;
      default:
        break;  // heartbeats and repeated hellos carry nothing to act on
    }
  }
  reading_ = false;
}

absl::Status CoordinatorWorkerStream::SubmitResult(const v1::Result& result) {
  absl::StatusOr<ShardBatch> batch =
      result.has_statistics() ? absl::StatusOr<ShardBatch>(wire::FromProto(result.statistics()))
                              : absl::StatusOr<ShardBatch>(wire::FromProto(result.episodes()));
  if (!batch.ok()) return batch.status();
  return manager_.SubmitResult(worker_, result.lease_id(), result.policy_version(),
                               *std::move(batch));
}

uint64_t CoordinatorWorkerStream::SendLeases(bool wait) {
  uint64_t generation = 0;
  more_ = true;
  while (more_) {
    if (wait) {
      send_mu_.Lock();
    } else if (!send_mu_.TryLock()) {
      break;
    }
    more_ = false;
    while (!broken_ && !draining_) {
      std::optional<LeaseOffer> offer = manager_.TryLease(worker_, &generation);
      if (!offer) break;
      broken_ = !WriteOffer(stream_, manager_.metrics(), *offer);
      last_write_ = absl::Now();
    }
    send_mu_.Unlock();
  }
  return generation;
}

bool CoordinatorWorkerStream::HeartbeatIfSilent() {
  base::MutexLock lock(send_mu_);
  if (broken_) return false;
  if (absl::Now() - last_write_ > absl::Seconds(5)) {
    v1::CoordinatorMessage beat;
    beat.mutable_heartbeat();
    if (!WriteCounted(stream_, manager_.metrics(), beat)) return false;
    last_write_ = absl::Now();
  }
  return true;
}

}  // namespace erpo::server::rpc
