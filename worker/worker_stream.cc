#include "worker/worker_stream.h"

#include <chrono>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/table_environment.h"
#include "base/sha256.h"
#include "proto/wire.h"
#include "spdlog/spdlog.h"

namespace erpo::worker {
namespace {

absl::StatusOr<std::shared_ptr<const envs::Environment>> BuildFromRef(
    const v1::EnvironmentRef& ref, const WorkerStream::TableFetcher& fetch_table) {
  envs::EnvironmentSpec spec;
  if (ref.has_upload_digest()) {
    if (!fetch_table) return absl::UnavailableError("this worker cannot fetch uploaded tables");
    auto bytes = fetch_table(ref.upload_digest());
    if (!bytes.ok()) return bytes.status();
    if (base::Sha256Digest(*bytes) != ref.upload_digest()) {
      return absl::DataLossError(absl::StrCat("the table fetched for ", ref.upload_digest(), " has another digest"));
    }
    auto table = envs::ReadTable(*bytes);
    if (!table.ok()) return table.status();
    spec.family = envs::Family::kTable;
    spec.table = std::make_shared<const envs::TableEnvironment>(*std::move(table));
  } else if (ref.has_catalogue_name()) {
    auto entry = envs::FindCatalogueEntry(ref.catalogue_name());
    if (!entry.ok()) return entry.status();
    spec = (*entry)->spec;
  } else if (ref.source_case() == v1::EnvironmentRef::SOURCE_NOT_SET) {
    // Sent with an earlier lease, and forgotten since: failing this lease makes the
    // coordinator send it again.
    return absl::FailedPreconditionError("the lease names no environment and this worker no longer holds the job's");
  } else {
    auto parsed = envs::ParseEnvironmentSpec(ref.spec_text());
    if (!parsed.ok()) return parsed.status();
    spec = *std::move(parsed);
  }
  auto env = envs::BuildEnvironment(spec);
  if (!env.ok()) return env.status();
  return std::shared_ptr<const envs::Environment>(
      std::make_shared<const envs::Environment>(*std::move(env)));
}

// A lease's environment and its compiled MDP, each null when it did not build.
struct JobEnvironment {
  std::shared_ptr<const envs::Environment> env;
  std::shared_ptr<const rollout::CompiledMdp> compiled;
};

JobEnvironment BuildJobEnvironment(const v1::Lease& lease, const WorkerStream::TableFetcher& fetch_table) {
  JobEnvironment built;
  auto env = BuildFromRef(lease.env(), fetch_table);
  if (!env.ok()) {
    spdlog::warn("job {}: {}", lease.job_id(), std::string(env.status().message()));
    return built;
  }
  built.env = *std::move(env);
  auto compiled = rollout::CompiledMdp::Create(
      std::shared_ptr<const envs::TabularMdp>(built.env, &built.env->mdp));
  if (compiled.ok()) built.compiled = *std::move(compiled);
  return built;
}

PolicyRowsChunk ChunkOf(const v1::PolicyRows& rows) {
  return PolicyRowsChunk{
      .old_policy = rows.kind() == v1::POLICY_KIND_OLD,
      .version = rows.version(),
      .from_version = rows.from_version(),
      .num_states = rows.states(),
      .num_actions = rows.actions(),
      .rows = absl::MakeConstSpan(rows.rows().data(), static_cast<size_t>(rows.rows_size())),
      .probabilities = absl::MakeConstSpan(rows.probabilities().data(),
                                           static_cast<size_t>(rows.probabilities_size())),
      .last = rows.last(),
  };
}

}  // namespace

WorkerStream::WorkerStream(const WorkerOptions& options, uint64_t incarnation,
                           const std::atomic<bool>& stopping, Stream& stream, TableFetcher fetch_table)
    : options_(options),
      incarnation_(incarnation),
      stopping_(stopping),
      fetch_table_(std::move(fetch_table)),
      stream_(stream),
      metrics_(options.metrics != nullptr ? options.metrics : std::make_shared<WorkerMetrics>(options.threads)) {}

std::optional<grpc::Status> WorkerStream::Run() {
  // 1. Hello.
  v1::WorkerMessage hello;
  hello.mutable_hello()->set_worker_id(options_.name);
  hello.mutable_hello()->set_incarnation(incarnation_);
  hello.mutable_hello()->set_slots(options_.threads);
  hello.mutable_hello()->set_protocol(wire::kWorkerProtocol);
  metrics_->SetConnected(true);  // the stream is open; the hello goes first on it
  if (!Write(hello)) {
    metrics_->SetConnected(false);
    return std::nullopt;
  }
  spdlog::info("connected to {} as {} with {} slots", options_.coordinator, options_.name,
               options_.threads);

  // 2 and 3: the slots and the watcher run while this thread reads.
  std::vector<std::thread> slots;
  for (int t = 0; t < options_.threads; ++t) slots.emplace_back([this] { RunSlot(); });
  std::thread watcher([this] { RunWatcher(); });
  ReadUntilClosed();

  // 4. Closed.
  Close();
  metrics_->SetConnected(false);
  for (std::thread& t : slots) t.join();
  watcher.join();
  return stream_.Finish();
}

void WorkerStream::ReadUntilClosed() {
  v1::CoordinatorMessage message;
  while (stream_.Read(&message)) {
    metrics_->WireReceived(message.ByteSizeLong());
    if (message.has_lease()) {
      QueueLease(message.lease());
    } else if (message.has_policy_rows()) {
      ApplyPolicyRows(message.policy_rows());
    }
    // Heartbeats need no answer: results and our own heartbeats keep the stream alive.
  }
}

void WorkerStream::QueueLease(const v1::Lease& lease) {
  base::MutexLock lock(mu_);
  if (!cache_.MarkUsed(lease.job_id())) {
    lock.Unlock();  // building a large environment takes a while
    JobEnvironment built = BuildJobEnvironment(lease, fetch_table_);
    lock.Lock();
    cache_.SetEnvironment(lease.job_id(), std::move(built.env), std::move(built.compiled));
  }
  queue_.push_back(lease);
  cache_.EvictLeastRecentlyUsed(lease.job_id());  // never this lease's job
  lease_queued_.NotifyOne();                      // one lease, one slot
}

void WorkerStream::ApplyPolicyRows(const v1::PolicyRows& rows) {
  absl::Status applied;
  {
    base::MutexLock lock(mu_);
    applied = cache_.ApplyPolicyRows(rows.job_id(), ChunkOf(rows));
  }
  if (!applied.ok()) spdlog::warn("{}", std::string(applied.message()));
}

void WorkerStream::Close() {
  {
    base::MutexLock lock(mu_);
    closed_ = true;
    queue_.clear();  // leases of a broken stream are offered again by the coordinator
  }
  lease_queued_.NotifyAll();
  watcher_wake_.NotifyAll();
}

void WorkerStream::RunSlot() {
  EnginesByJob engines;
  while (true) {
    v1::Lease lease;
    {
      base::MutexLock lock(mu_);
      lease_queued_.Wait(lock, [this] {
        mu_.AssertHeld();
        return closed_ || !queue_.empty();
      });
      if (queue_.empty()) return;
      lease = std::move(queue_.front());
      queue_.pop_front();
      ++busy_;
    }
    ServeLease(lease, engines, std::chrono::steady_clock::now());
    base::MutexLock lock(mu_);
    // An engine holds its job's compiled tables: forgotten jobs' go with them.
    std::erase_if(engines, [this](const auto& e) {
      mu_.AssertHeld();
      return !cache_.Contains(e.first);
    });
    --busy_;
    if (busy_ == 0 && queue_.empty()) watcher_wake_.NotifyAll();
  }
}

void WorkerStream::ServeLease(const v1::Lease& lease, EnginesByJob& engines,
                              std::chrono::steady_clock::time_point taken) {
  v1::WorkerMessage reply;
  int64_t env_steps = 0;
  auto busy = [taken] { return absl::FromChrono(std::chrono::steady_clock::now() - taken); };
  if (absl::Status sampled = SampleLease(lease, engines, reply.mutable_result(), &env_steps); !sampled.ok()) {
    reply.mutable_lease_failed()->set_lease_id(lease.lease_id());
    reply.mutable_lease_failed()->set_message(std::string(sampled.message()));
    metrics_->LeaseFailed(busy());
    Write(reply);
    return;
  }
  if (options_.result_delay_ms > 0)
    std::this_thread::sleep_for(std::chrono::milliseconds(options_.result_delay_ms));
  // Counted before the write, so that once the coordinator has the result this worker's
  // counters have it too.
  metrics_->ShardServed(lease.count(), env_steps, busy());
  Write(reply);
}

absl::Status WorkerStream::SampleLease(const v1::Lease& lease, EnginesByJob& engines,
                                       v1::Result* result, int64_t* env_steps) {
  std::optional<LeaseTables> tables;
  {
    base::MutexLock lock(mu_);
    tables = cache_.Find(lease.job_id(), lease.policy_version());
  }
  if (!tables.has_value()) {
    return absl::FailedPreconditionError(
        "the worker forgot the job (it was over its table budget)");
  }
  if (tables->compiled == nullptr)
    return absl::FailedPreconditionError("the worker could not build the environment");
  if (tables->old_policy == nullptr || tables->new_policy == nullptr) {
    return absl::FailedPreconditionError(
        absl::StrCat("the worker lacks policy version ", lease.policy_version()));
  }
  std::unique_ptr<rollout::RolloutEngine>& engine = engines[lease.job_id()];
  if (engine == nullptr || &engine->compiled() != tables->compiled.get()) {
    rollout::RolloutOptions options;
    switch (lease.fitness_mode()) {
      case v1::FITNESS_MODE_RETURN_TO_GO: options.fitness_mode = rollout::FitnessMode::kReturnToGo; break;
      case v1::FITNESS_MODE_MODEL: options.fitness_mode = rollout::FitnessMode::kModel; break;
      default: options.fitness_mode = rollout::FitnessMode::kEpisodeReturn; break;
    }
    options.gamma = lease.gamma();
    auto created = rollout::RolloutEngine::Create(tables->compiled, options);
    if (!created.ok()) return created.status();
    engine = *std::move(created);
  }
  const rollout::PolicyMixture mixture{tables->old_policy.get(), tables->new_policy.get(),
                                       lease.w()};
  const rollout::EpisodeRange range{lease.seed(), lease.iteration(), lease.first_episode(),
                                    lease.count()};
  result->set_lease_id(lease.lease_id());
  result->set_job_id(lease.job_id());
  result->set_policy_version(lease.policy_version());
  if (lease.whole_episodes()) {
    rollout::EpisodeBatch batch;
    if (absl::Status st = engine->SampleEpisodes(mixture, range, &batch); !st.ok()) return st;
    *env_steps = batch.num_steps();
    wire::ToProto(batch, result->mutable_episodes());
  } else {
    auto stats = engine->SampleStatistics(mixture, range);
    if (!stats.ok()) return stats.status();
    *env_steps = stats->steps;
    wire::ToProto(*stats, result->mutable_statistics());
  }
  return absl::OkStatus();
}

void WorkerStream::RunWatcher() {
  if (HeartbeatUntilStopping()) Drain();
}

bool WorkerStream::HeartbeatUntilStopping() {
  auto last_beat = std::chrono::steady_clock::now();
  while (!stopping_) {
    {
      base::MutexLock lock(mu_);
      if (closed_) return false;
      watcher_wake_.WaitFor(lock, std::chrono::milliseconds(50));
    }
    // A heartbeat twice a second tells the coordinator this worker is alive while it
    // samples a long shard (and clears a "silent" mark after an expired lease).
    if (std::chrono::steady_clock::now() - last_beat > std::chrono::milliseconds(500)) {
      v1::WorkerMessage beat;
      beat.mutable_heartbeat();
      Write(beat);
      last_beat = std::chrono::steady_clock::now();
    }
  }
  return true;
}

void WorkerStream::Drain() {
  v1::WorkerMessage drain;
  drain.mutable_drain();
  Write(drain);
  absl::SleepFor(absl::Milliseconds(300));  // leases already on the wire still arrive
  {
    base::MutexLock lock(mu_);
    watcher_wake_.Wait(lock, [this] {
      mu_.AssertHeld();
      return closed_ || (queue_.empty() && busy_ == 0);
    });
  }
  base::MutexLock lock(write_mu_);
  stream_.WritesDone();
}

bool WorkerStream::Write(const v1::WorkerMessage& message) {
  {
    base::MutexLock lock(write_mu_);
    if (!stream_.Write(message)) return false;
  }
  metrics_->WireSent(message.ByteSizeLong());
  return true;
}

}  // namespace erpo::worker
