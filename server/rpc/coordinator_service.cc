#include "server/rpc/coordinator_service.h"

#include <algorithm>
#include <mutex>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "proto/wire.h"
#include "server/metrics.h"
#include "server/rpc/conversions.h"
#include "server/rpc/coordinator_worker_stream.h"
#include "spdlog/spdlog.h"

namespace erpo::server::rpc {
namespace {

// A status message travels in a header, and gRPC drops an answer whose headers pass its
// metadata limit (8 KiB by default): the client then waits for its deadline. A message that
// echoes a client's value (a 200,000-character environment name, say) is cut in the middle to
// this many characters, saying how many were left out.
constexpr size_t kMaxStatusMessage = 1024;
constexpr size_t kStatusHead = 700;
constexpr size_t kStatusTail = 200;

std::string Bounded(absl::string_view message) {
  if (message.size() <= kMaxStatusMessage) return std::string(message);
  return absl::StrCat(message.substr(0, kStatusHead), " ... (", message.size() - kStatusHead - kStatusTail,
                      " characters left out) ... ", message.substr(message.size() - kStatusTail));
}

// absl and gRPC share the canonical status codes.
grpc::Status ToGrpc(const absl::Status& status) {
  return status.ok() ? grpc::Status::OK
                     : grpc::Status(static_cast<grpc::StatusCode>(status.code()), Bounded(status.message()));
}

grpc::Status Invalid(const std::string& message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, Bounded(message));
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
    case v1::EnvironmentRef::kUploadDigest:
      return core::EnvironmentSource{"", "", ref.upload_digest()};
    default:
      return absl::InvalidArgumentError(absl::StrCat(field, ": set catalogue_name, spec_text or upload_digest"));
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
  if (r.evaluated_iteration) out->set_evaluated_iteration(*r.evaluated_iteration);
  out->set_mean_return_ci95(r.return_ci95);
  out->set_wall_seconds(report.wall_seconds);
  out->set_result(r.result);
  out->set_warning(r.warning);
  out->set_nothing_learnt(r.nothing_learnt);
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
  if (spec.eval_every() < 0 || spec.eval_every() > 1'000'000'000) {
    return absl::InvalidArgumentError(absl::StrCat(
        "spec.eval_every must be 0 (auto: exact evaluations within the budget) or an iteration count in "
        "[1, 1e9]; got ", spec.eval_every()));
  }
  request.eval_every = spec.eval_every();
  return request;
}

void JobViewToProto(const JobView& view, v1::Job* out, size_t max_spec_text) {
  out->set_job_id(view.job_id);
  v1::JobSpec* spec = out->mutable_spec();
  // An empty EnvironmentRef stands for a spec text left out.
  if (view.request.env.spec_text.size() > max_spec_text) {
    out->set_env_spec_text_bytes(static_cast<int64_t>(view.request.env.spec_text.size()));
    spec->mutable_env();
  } else {
    SourceToProto(view.request.env, spec->mutable_env());
  }
  if (view.request.base_env && view.request.base_env->spec_text.size() > max_spec_text) {
    out->set_base_spec_text_bytes(static_cast<int64_t>(view.request.base_env->spec_text.size()));
    spec->mutable_base_env();
  } else if (view.request.base_env) {
    SourceToProto(*view.request.base_env, spec->mutable_base_env());
  }
  if (view.base_policy_shape) {  // the shape only: a table can be large
    spec->mutable_base_policy()->set_states(view.base_policy_shape->first);
    spec->mutable_base_policy()->set_actions(view.base_policy_shape->second);
  }
  spec->set_preset(view.request.preset);
  spec->mutable_params()->insert(view.request.params.begin(), view.request.params.end());
  spec->set_seed(view.request.seed);
  spec->set_evaluate(view.request.evaluate);
  spec->set_eval_every(view.request.eval_every);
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
  const RpcTimer timer(manager_->metrics(), Rpc::kSubmitJob);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  const std::string& request_id = request->request_id();
  if (request_id.size() > 128 ||
      !std::all_of(request_id.begin(), request_id.end(),
                   [](char c) { return absl::ascii_isalnum(c) || c == '.' || c == '_' || c == ':' || c == '-'; })) {
    return Invalid("request_id: 1 to 128 of A-Z a-z 0-9 . _ : - (or empty)");
  }
  auto job_request = JobRequestFromProto(request->spec());
  if (!job_request.ok()) return ToGrpc(job_request.status());
  auto id = manager_->Submit(*std::move(job_request), request_id);
  if (!id.ok()) return ToGrpc(id.status());
  spdlog::info("job {} submitted", *id);
  response->set_job_id(*id);
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::GetJob(grpc::ServerContext* context, const v1::GetJobRequest* request, v1::Job* response) {
  const RpcTimer timer(manager_->metrics(), Rpc::kGetJob);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  auto view = manager_->GetJob(request->job_id());
  if (!view.ok()) return ToGrpc(view.status());
  JobViewToProto(*view, response);
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::ListJobs(grpc::ServerContext* context, const v1::ListJobsRequest* request,
                                       v1::ListJobsResponse* response) {
  const RpcTimer timer(manager_->metrics(), Rpc::kListJobs);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  if (request->page_size() < 0 || request->page_size() > 10000) {
    return ToGrpc(absl::InvalidArgumentError(
        absl::StrCat("page_size must be in [0, 10000] (0: every job); got ", request->page_size())));
  }
  auto page = manager_->ListJobs(request->page_size(), request->page_token());
  if (!page.ok()) return ToGrpc(page.status());
  // Summaries: no spec text, and a page cut short once it holds kMaxListBytes.
  constexpr size_t kMaxListBytes = 2 << 20;
  size_t bytes = 0;
  response->set_next_page_token(page->next_page_token);
  for (const JobView& view : page->jobs) {
    if (bytes >= kMaxListBytes) {
      const v1::Job& last = response->jobs(response->jobs_size() - 1);
      response->set_next_page_token(JobManager::PageTokenAfter(last.created_unix_ms(), last.job_id()));
      break;
    }
    v1::Job* job = response->add_jobs();
    JobViewToProto(view, job, /*max_spec_text=*/0);
    bytes += job->ByteSizeLong();
  }
  const ManagerCounters counters = manager_->counters();
  v1::ServiceCounters* out = response->mutable_counters();
  out->set_leases_offered(counters.leases_offered);
  out->set_leases_reoffered(counters.leases_reoffered);
  out->set_leases_duplicated(counters.leases_duplicated);
  out->set_results_accepted(counters.results_accepted);
  out->set_results_stale(counters.results_stale);
  out->set_results_rejected(counters.results_rejected);
  out->set_workers(counters.workers);
  out->set_slots(counters.slots);
  out->set_jobs_evicted(counters.jobs_evicted);
  out->set_iterations_sampled_here(counters.iterations_sampled_here);
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::CancelJob(grpc::ServerContext* context, const v1::CancelJobRequest* request,
                                        v1::CancelJobResponse* response) {
  const RpcTimer timer(manager_->metrics(), Rpc::kCancelJob);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  auto view = manager_->Cancel(request->job_id());
  if (!view.ok()) return ToGrpc(view.status());
  JobViewToProto(*view, response->mutable_job());
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::WatchJob(grpc::ServerContext* context, const v1::WatchJobRequest* request,
                                       grpc::ServerWriter<v1::JobEvent>* writer) {
  const RpcTimer timer(manager_->metrics(), Rpc::kWatchJob);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  if (request->from_iteration() < 0) return Invalid("from_iteration: must be >= 0");
  absl::StatusOr<StreamLimiter::Slot> slot = watch_streams_.Acquire(context->peer());
  if (!slot.ok()) return ToGrpc(slot.status());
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
  const RpcTimer timer(manager_->metrics(), Rpc::kGetPolicy);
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
  const RpcTimer timer(manager_->metrics(), Rpc::kListEnvironments);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  // The first call computes what `erpo envs` shows, optima included (about 1.5 s on this
  // machine), once for the process.
  std::call_once(catalogue_once_, [this] {
    auto summaries = envs::SummarizeLevels(envs::BuiltinCatalogue());
    if (!summaries.ok()) {
      catalogue_status_ = summaries.status();
      return;
    }
    for (const envs::LevelSummary& level : *summaries) {
      v1::EnvironmentSummary* s = catalogue_.add_environments();
      s->set_name(level.name);
      s->set_family(level.family);
      s->set_description(level.description);
      s->set_base(level.base);
      s->set_states(level.states);
      s->set_actions(level.actions);
      s->set_max_steps(level.max_steps);
      if (level.shift) {
        s->mutable_shift()->set_mean_tv(level.shift->mean_tv);
        s->mutable_shift()->set_max_tv(level.shift->max_tv);
        s->mutable_shift()->set_pairs_compared(level.shift->pairs_compared);
        s->mutable_shift()->set_pairs_changed(level.shift->pairs_changed);
      }
      if (level.optimal_return) s->set_optimal_return(*level.optimal_return);
      if (level.base_policy_return) s->set_base_policy_return(*level.base_policy_return);
      s->set_oracle_note(level.oracle_note);
    }
  });
  if (!catalogue_status_.ok()) return ToGrpc(catalogue_status_);
  *response = catalogue_;
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::UploadEnvironment(grpc::ServerContext* context,
                                                grpc::ServerReader<v1::UploadEnvironmentChunk>* reader,
                                                v1::UploadEnvironmentResponse* response) {
  const RpcTimer timer(manager_->metrics(), Rpc::kUploadEnvironment);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  v1::UploadEnvironmentChunk chunk;
  std::optional<StoredUpload> upload;
  bool first = true;
  bool already_stored = false;
  while (reader->Read(&chunk)) {
    if (!first && (chunk.digest() != upload->digest || chunk.total_bytes() != upload->total_bytes)) {
      return Invalid("every chunk of an upload carries the same digest and total_bytes");
    }
    if (first) {
      absl::StatusOr<StoredUpload> before = manager_->uploads().Get(chunk.digest());
      already_stored = before.ok() && before->complete;
    }
    absl::StatusOr<StoredUpload> stored =
        manager_->uploads().Append(chunk.digest(), chunk.total_bytes(), chunk.offset(), chunk.data());
    if (!stored.ok()) return ToGrpc(stored.status());
    first = false;
    upload = *std::move(stored);
    if (upload->complete) break;  // deduplicated, or the last piece: the rest is not needed
  }
  if (!upload) return Invalid("an upload needs at least one chunk");
  if (!upload->complete) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                        Bounded(absl::StrCat("upload ", upload->digest, " has ", upload->received_bytes, " of ",
                                     upload->total_bytes, " bytes; send the rest from offset ",
                                     upload->received_bytes)));
  }
  response->set_digest(upload->digest);
  response->set_bytes(upload->total_bytes);
  response->set_states(static_cast<int32_t>(upload->states));
  response->set_actions(static_cast<int32_t>(upload->actions));
  response->set_already_stored(already_stored);
  return grpc::Status::OK;
}

grpc::Status ErpoServiceImpl::GetUpload(grpc::ServerContext* context, const v1::GetUploadRequest* request,
                                        v1::GetUploadResponse* response) {
  const RpcTimer timer(manager_->metrics(), Rpc::kGetUpload);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kClient); !st.ok()) return st;
  absl::StatusOr<StoredUpload> upload = manager_->uploads().Get(request->digest());
  if (!upload.ok()) return ToGrpc(upload.status());
  response->set_digest(upload->digest);
  response->set_total_bytes(upload->total_bytes);
  response->set_received_bytes(upload->received_bytes);
  response->set_complete(upload->complete);
  return grpc::Status::OK;
}

grpc::Status WorkerServiceImpl::GetEnvironment(grpc::ServerContext* context, const v1::GetEnvironmentRequest* request,
                                               grpc::ServerWriter<v1::EnvironmentPiece>* writer) {
  const RpcTimer timer(manager_->metrics(), Rpc::kGetEnvironment);
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kWorker); !st.ok()) return st;
  absl::StatusOr<std::string> bytes = manager_->uploads().Bytes(request->digest());
  if (!bytes.ok()) return ToGrpc(bytes.status());
  constexpr size_t kPiece = size_t{1} << 20;
  v1::EnvironmentPiece piece;
  for (size_t at = 0; at < bytes->size(); at += kPiece) {
    piece.set_total_bytes(static_cast<int64_t>(bytes->size()));
    piece.set_offset(static_cast<int64_t>(at));
    piece.set_data(bytes->substr(at, kPiece));
    if (!writer->Write(piece)) break;
  }
  return grpc::Status::OK;
}

grpc::Status WorkerServiceImpl::Connect(
    grpc::ServerContext* context, grpc::ServerReaderWriter<v1::CoordinatorMessage, v1::WorkerMessage>* stream) {
  if (grpc::Status st = auth_->Check(*context, Authenticator::Role::kWorker); !st.ok()) return st;
  absl::StatusOr<StreamLimiter::Slot> slot = worker_streams_.Acquire(context->peer());
  if (!slot.ok()) return ToGrpc(slot.status());
  absl::StatusOr<StreamLimiter::Slot> awaiting = awaiting_hello_.Acquire(context->peer());
  if (!awaiting.ok()) return ToGrpc(awaiting.status());
  std::optional<StreamLimiter::Slot> awaiting_slot(*std::move(awaiting));
  const uint64_t watch = hello_deadlines_.Watch(context);
  CoordinatorWorkerStream worker_stream(*manager_, *context, *stream, [&] {
    hello_deadlines_.Done(watch);
    awaiting_slot.reset();
  });
  return ToGrpc(worker_stream.Run());
}

}  // namespace erpo::server::rpc
