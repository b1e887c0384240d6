#include "base/mutex.h"
#include "server/rpc/coordinator_service.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "proto/wire.h"
#include "spdlog/spdlog.h"

namespace erpo::server::rpc {
namespace {

// absl and gRPC share the canonical status codes.
grpc::Status ToGrpc(const absl::Status& status) {
  return status.ok() ? grpc::Status::OK
                     : grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

grpc::Status Invalid(const std::string& message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, message);
}

absl::StatusOr<core::EnvironmentSource> SourceFromProto(const v1::EnvironmentRef& ref, const char* field) {
  switch (ref.source_case()) {
    case v1::EnvironmentRef::kCatalogueName:
      return core::EnvironmentSource{ref.catalogue_name(), ""};
    case v1::EnvironmentRef::kSpecText:
      if (ref.spec_text().size() > (4u << 20)) {
        return absl::InvalidArgumentError(absl::StrCat(field, ".spec_text: at most 4 MiB"));
      }
      return core::EnvironmentSource{"", ref.spec_text()};
    default:
      return absl::InvalidArgumentError(absl::StrCat(field, ": set catalogue_name or spec_text"));
  }
}

void SourceToProto(const core::EnvironmentSource& source, v1::EnvironmentRef* out) {
  if (!source.catalogue_name.empty()) {
    out->set_catalogue_name(source.catalogue_name);
  } else {
    out->set_spec_text(source.spec_text);
  }
}

v1::JobState StateToProto(JobState state) {
  switch (state) {
    case JobState::kQueued: return v1::JOB_STATE_QUEUED;
    case JobState::kRunning: return v1::JOB_STATE_RUNNING;
    case JobState::kDone: return v1::JOB_STATE_DONE;
    case JobState::kFailed: return v1::JOB_STATE_FAILED;
    case JobState::kCancelled: return v1::JOB_STATE_CANCELLED;
  }
  return v1::JOB_STATE_UNSPECIFIED;
}

void ReportToProto(const IterationReport& report, v1::IterationEvent* out) {
  const core::IterationRecord& r = report.record;
  out->set_iteration(r.iteration);
  out->set_w(r.w);
  out->set_mean_return(r.mean_return);
  out->set_episodes(r.episodes);
  out->set_env_steps(r.env_steps);
  out->set_total_env_steps(r.total_env_steps);
  out->set_states_updated(r.states_updated);
  if (r.train_return) out->set_train_return(*r.train_return);
  if (r.train_optimality) out->set_train_optimality(*r.train_optimality);
  if (r.greedy_optimality) out->set_greedy_optimality(*r.greedy_optimality);
  out->set_wall_seconds(report.wall_seconds);
}

// Messages stay well under gRPC's default 4 MiB.
constexpr size_t kChunkBytes = 2u << 20;

int RowsPerChunk(int actions) {
  return static_cast<int>(std::max<size_t>(1, kChunkBytes / (sizeof(double) * static_cast<size_t>(actions) + 4)));
}

}  // namespace

absl::StatusOr<JobRequest> JobRequestFromProto(const v1::JobSpec& spec) {
  JobRequest request;
  if (!spec.has_env()) return absl::InvalidArgumentError("spec.env: required");
  auto env = SourceFromProto(spec.env(), "spec.env");
  if (!env.ok()) return env.status();
  request.env = *env;
  switch (spec.base_case()) {
    case v1::JobSpec::kBaseEnv: {
      auto base = SourceFromProto(spec.base_env(), "spec.base_env");
      if (!base.ok()) return base.status();
      request.base_env = *base;
      break;
    }
    case v1::JobSpec::kBasePolicy: {
      auto policy = wire::FromProto(spec.base_policy(), "spec.base_policy");
      if (!policy.ok()) return policy.status();
      request.base_policy = *std::move(policy);
      break;
    }
    default:
      return absl::InvalidArgumentError("spec.base: set base_env or base_policy");
  }
  request.preset = spec.preset();
  request.params.insert(spec.params().begin(), spec.params().end());
  request.seed = spec.seed();
  request.evaluate = spec.evaluate();
  return request;
}

void JobViewToProto(const JobView& view, v1::Job* out) {
  out->set_job_id(view.job_id);
  v1::JobSpec* spec = out->mutable_spec();
  SourceToProto(view.request.env, spec->mutable_env());
  if (view.request.base_env) SourceToProto(*view.request.base_env, spec->mutable_base_env());
  if (view.base_policy_shape) {  // the shape only: a table can be large
    spec->mutable_base_policy()->set_states(view.base_policy_shape->first);
    spec->mutable_base_policy()->set_actions(view.base_policy_shape->second);
  }
  spec->set_preset(view.request.preset);
  spec->mutable_params()->insert(view.request.params.begin(), view.request.params.end());
  spec->set_seed(view.request.seed);
  spec->set_evaluate(view.request.evaluate);
  out->set_state(StateToProto(view.state));
  out->set_message(view.message);
  out->set_iterations(view.iterations);
  out->set_total_env_steps(view.total_env_steps);
  if (view.optimal_return) out->set_optimal_return(*view.optimal_return);
  if (view.last) ReportToProto(*view.last, out->mutable_last());
  out->set_created_unix_ms(view.created_unix_ms);
  out->set_updated_unix_ms(view.updated_unix_ms);
  out->set_max_iterations(view.max_iterations);
  out->set_params(view.params_text);
}

grpc::Status ErpoServiceImpl::SubmitJob(grpc::ServerContext* context, const v1::SubmitJobRequest* request,
                                        v1::SubmitJobResponse* response) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  auto job_request = JobRequestFromProto(request->spec());
  if (!job_request.ok()) return ToGrpc(job_request.status());
  auto id = manager_->Submit(*std::move(job_request));
  if (!id.ok()) return ToGrpc(id.status());
  spdlog::info("job {} submitted", *id);
  response->set_job_id(*id);
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::GetJob(grpc::ServerContext* context, const v1::GetJobRequest* request, v1::Job* response) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  auto view = manager_->GetJob(request->job_id());
  if (!view.ok()) return ToGrpc(view.status());
  JobViewToProto(*view, response);
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::ListJobs(grpc::ServerContext* context, const v1::ListJobsRequest* request,
                                       v1::ListJobsResponse* response) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  if (request->page_size() < 0 || request->page_size() > 10000) {
    return ToGrpc(absl::InvalidArgumentError(
        absl::StrCat("page_size must be in [0, 10000] (0: every job); got ", request->page_size())));
  }
  auto page = manager_->ListJobs(request->page_size(), request->page_token());
  if (!page.ok()) return ToGrpc(page.status());
  for (const JobView& view : page->jobs) JobViewToProto(view, response->add_jobs());
  response->set_next_page_token(page->next_page_token);
  const ManagerCounters counters = manager_->counters();
  v1::ServiceCounters* out = response->mutable_counters();
  out->set_leases_offered(counters.leases_offered);
  out->set_leases_reoffered(counters.leases_reoffered);
  out->set_leases_duplicated(counters.leases_duplicated);
  out->set_results_accepted(counters.results_accepted);
  out->set_results_stale(counters.results_stale);
  out->set_results_rejected(counters.results_rejected);
  out->set_workers(counters.workers);
  out->set_jobs_evicted(counters.jobs_evicted);
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::CancelJob(grpc::ServerContext* context, const v1::CancelJobRequest* request,
                                        v1::CancelJobResponse* response) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  auto view = manager_->Cancel(request->job_id());
  if (!view.ok()) return ToGrpc(view.status());
  JobViewToProto(*view, response->mutable_job());
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::WatchJob(grpc::ServerContext* context, const v1::WatchJobRequest* request,
                                       grpc::ServerWriter<v1::JobEvent>* writer) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  if (request->from_iteration() < 0) return Invalid("from_iteration: must be >= 0");
  int64_t next = request->from_iteration();
  while (!context->IsCancelled()) {
    auto watched = manager_->Watch(request->job_id(), next, absl::Seconds(1));
    if (!watched.ok()) return ToGrpc(watched.status());
    for (const IterationReport& report : watched->iterations) {
      v1::JobEvent event;
      ReportToProto(report, event.mutable_iteration());
      if (!writer->Write(event)) return grpc::Status::OK;  // the client went away
      ++next;
    }
    if (IsFinal(watched->job.state) && next >= watched->job.iterations) {
      v1::JobEvent event;
      JobViewToProto(watched->job, event.mutable_job());
      writer->Write(event);
      return grpc::Status::OK;
    }
  }
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::GetPolicy(grpc::ServerContext* context, const v1::GetPolicyRequest* request,
                                        grpc::ServerWriter<v1::PolicyChunk>* writer) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  PolicyWhich which = PolicyWhich::kTrain;
  switch (request->which()) {
    case v1::POLICY_WHICH_UNSPECIFIED:
    case v1::POLICY_WHICH_TRAIN: which = PolicyWhich::kTrain; break;
    case v1::POLICY_WHICH_NEW: which = PolicyWhich::kNew; break;
    case v1::POLICY_WHICH_GREEDY: which = PolicyWhich::kGreedy; break;
    default: return Invalid("which: TRAIN, NEW or GREEDY");
  }
  auto policy = manager_->GetPolicy(request->job_id(), which);
  if (!policy.ok()) return ToGrpc(policy.status());
  const envs::PolicyTable& table = policy->first;
  const int per_chunk = RowsPerChunk(table.num_actions());
  for (int first = 0; first < table.num_states() && !context->IsCancelled(); first += per_chunk) {
    const int rows = std::min(per_chunk, table.num_states() - first);
    v1::PolicyChunk chunk;
    chunk.set_states(table.num_states());
    chunk.set_actions(table.num_actions());
    chunk.set_iteration(policy->second);
    chunk.set_first_row(first);
    chunk.set_rows(rows);
    const auto begin = table.data().begin() + static_cast<ptrdiff_t>(first) * table.num_actions();
    chunk.mutable_probabilities()->Assign(begin, begin + static_cast<ptrdiff_t>(rows) * table.num_actions());
    if (!writer->Write(chunk)) break;
  }
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::ListEnvironments(grpc::ServerContext* context, const v1::ListEnvironmentsRequest*,
                                               v1::ListEnvironmentsResponse* response) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  std::call_once(catalogue_once_, [this] {
    for (const envs::CatalogueEntry& entry : envs::BuiltinCatalogue()) {
      v1::EnvironmentSummary* s = catalogue_.add_environments();
      s->set_name(entry.name);
      s->set_family(std::string(envs::FamilyName(entry.spec.family)));
      s->set_description(entry.spec.description);
      s->set_base(entry.spec.base);
      if (auto env = envs::BuildEnvironment(entry.spec); env.ok()) {
        s->set_states(env->mdp.num_states());
        s->set_actions(env->mdp.num_actions());
        s->set_max_steps(env->mdp.max_steps());
      }
    }
  });
  *response = catalogue_;
  return grpc::Status::OK;
}

namespace {

// Writes a lease, after the policy rows the worker lacks for it; false once the stream broke.
bool WriteOffer(grpc::ServerReaderWriter<v1::CoordinatorMessage, v1::WorkerMessage>* stream,
                const LeaseOffer& offer) {
  bool written = true;
  for (const PolicyRowsUpdate& update : offer.policy_updates) {
    const int per_chunk = RowsPerChunk(update.num_actions);
    const int total = static_cast<int>(update.rows.size());
    for (int begin = 0; written && (begin < total || (total == 0 && begin == 0)); begin += per_chunk) {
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
      const auto values = update.probabilities.begin() + static_cast<ptrdiff_t>(begin) * update.num_actions;
      rows->mutable_probabilities()->Add(values, values + static_cast<ptrdiff_t>(end - begin) * update.num_actions);
      rows->set_last(end == total);
      written = stream->Write(message);
      if (total == 0) break;
    }
  }
  v1::CoordinatorMessage message;
  v1::Lease* lease = message.mutable_lease();
  lease->set_lease_id(offer.lease_id);
  lease->set_job_id(offer.job_id);
  SourceToProto(offer.env, lease->mutable_env());
  lease->set_iteration(offer.iteration);
  lease->set_first_episode(offer.first_episode);
  lease->set_count(offer.count);
  lease->set_seed(offer.seed);
  lease->set_w(offer.w);
  lease->set_policy_version(offer.policy_version);
  lease->set_fitness_mode(offer.fitness_mode == rollout::FitnessMode::kReturnToGo ? v1::FITNESS_MODE_RETURN_TO_GO
                                                                             : v1::FITNESS_MODE_EPISODE_RETURN);
  lease->set_gamma(offer.gamma);
  lease->set_whole_episodes(offer.whole_episodes);
  lease->set_deadline_ms(offer.deadline_ms);
  return written && stream->Write(message);
}

}  // namespace

grpc::Status WorkerServiceImpl::Connect(
    grpc::ServerContext* context, grpc::ServerReaderWriter<v1::CoordinatorMessage, v1::WorkerMessage>* stream) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kWorker); !st.ok()) return st;
  v1::WorkerMessage first;
  if (!stream->Read(&first) || !first.has_hello()) return Invalid("the first message must be hello");
  const v1::Hello& hello = first.hello();
  if (hello.slots() < 1 || hello.slots() > 256) return Invalid("hello.slots: must be in [1, 256]");
  if (hello.protocol() != wire::kWorkerProtocol) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                        absl::StrCat("hello.protocol: the worker speaks worker protocol ", hello.protocol(),
                                     ", this coordinator ", wire::kWorkerProtocol,
                                     "; run an erpo-worker of the coordinator's build"));
  }
  const std::string name = absl::StrCat(hello.worker_id(), "#", hello.incarnation());
  const uint64_t worker = manager_->RegisterWorker(name, hello.slots());
  spdlog::info("worker {} connected with {} slots", name, hello.slots());

  std::atomic<bool> reading{true};
  std::atomic<bool> draining{false};
  // Leases are taken and written under send_mu, by the reader as soon as a result frees a slot
  // (no wake-up of another thread for it) and by this thread when new work appears, so each
  // worker gets its policy rows before the leases that need them.
  base::Mutex send_mu;
  bool broken = false;  // a write failed; guarded by send_mu
  absl::Time last_write = absl::Now();  // guarded by send_mu
  std::atomic<bool> more{false};  // a slot came free while send_mu was held
  // Writes every lease the worker can take now; returns the work generation that held for.
  // The reader does not wait for the lock (the stream's thread may be writing a large table):
  // it leaves `more` set, which the holder sees before it lets go, or after, and then the
  // reader's try_lock finds the lock free.
  auto send_leases = [&](bool wait) {
    uint64_t generation = 0;
    more = true;
    while (more) {
      if (wait) {
        send_mu.Lock();
      } else if (!send_mu.TryLock()) {
        break;
      }
      more = false;
      while (!broken && !draining) {
        std::optional<LeaseOffer> offer = manager_->TryLease(worker, &generation);
        if (!offer) break;
        broken = !WriteOffer(stream, *offer);
        last_write = absl::Now();
      }
      send_mu.Unlock();
    }
    return generation;
  };
  std::thread reader([&] {
    v1::WorkerMessage message;
    while (stream->Read(&message)) {
      manager_->Heard(worker);
      switch (message.message_case()) {
        case v1::WorkerMessage::kResult: {
          const v1::Result& r = message.result();
          absl::StatusOr<ShardBatch> batch =
              r.has_statistics() ? absl::StatusOr<ShardBatch>(wire::FromProto(r.statistics()))
                                 : absl::StatusOr<ShardBatch>(wire::FromProto(r.episodes()));
          absl::Status st = batch.ok() ? manager_->SubmitResult(worker, r.lease_id(), r.policy_version(),
                                                                *std::move(batch))
                                       : batch.status();
          if (!st.ok()) {
            // A worker that sends malformed data is not trusted with more: it is disconnected
            // and its leases are offered again.
            spdlog::warn("worker {}: result of lease {} rejected, disconnecting it: {}", name, r.lease_id(),
                         std::string(st.message()));
            context->TryCancel();
            reading = false;
            return;
          }
          send_leases(/*wait=*/false);
          break;
        }
        case v1::WorkerMessage::kLeaseFailed:
          spdlog::warn("worker {}: lease {} failed: {}", name, message.lease_failed().lease_id(),
                       message.lease_failed().message());
          manager_->LeaseFailed(worker, message.lease_failed().lease_id(), message.lease_failed().message());
          send_leases(/*wait=*/false);
          break;
        case v1::WorkerMessage::kDrain:
          draining = true;
          break;
        default:
          break;  // heartbeats and repeated hellos carry nothing to act on
      }
    }
    reading = false;
  });

  // No IsCancelled() here: on a sync stream it polls the call's completion queue, about ten
  // futex calls an iteration, and a cancelled call ends the reader's Read anyway.
  while (reading && !manager_->shutting_down()) {
    const uint64_t generation = send_leases(/*wait=*/true);
    {
      base::MutexLock lock(send_mu);
      if (broken) break;
      if (absl::Now() - last_write > absl::Seconds(5)) {
        v1::CoordinatorMessage beat;
        beat.mutable_heartbeat();
        if (!stream->Write(beat)) break;
        last_write = absl::Now();
      }
    }
    if (more) continue;  // a slot came free while the heartbeat held the lock
    if (draining) {
      absl::SleepFor(absl::Milliseconds(50));  // it takes no more leases; wait for it to close
    } else {
      manager_->WaitForWork(generation, absl::Milliseconds(200));
    }
  }
  context->TryCancel();  // ends the reader's Read if the worker is still there
  reader.join();
  manager_->UnregisterWorker(worker);
  spdlog::info("worker {} disconnected", name);
  return grpc::Status::OK;
}

}  // namespace erpo::server::rpc
