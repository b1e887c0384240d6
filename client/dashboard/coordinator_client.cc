#include "client/dashboard/coordinator_client.h"

#include <algorithm>
#include <chrono>
#include <utility>

namespace erpo::client::dashboard {
namespace {

constexpr int kUnaryDeadlineSeconds = 10;
// A submission may wait for the coordinator to prepare a large job (its base's exact optimum).
constexpr int kSubmitDeadlineSeconds = 60;
constexpr size_t kUploadChunkBytes = size_t{1} << 20;  // the API's limit per chunk

}  // namespace

absl::StatusOr<std::unique_ptr<CoordinatorClient>> CoordinatorClient::Create(
    const wire::ChannelOptions& options) {
  auto channel = wire::OpenChannel(options);
  if (!channel.ok()) return channel.status();
  std::unique_ptr<CoordinatorClient> client(new CoordinatorClient());
  client->address_ = options.address;
  client->channel_ = *std::move(channel);
  client->stub_ = v1::ErpoService::NewStub(client->channel_.channel);
  return client;
}

void CoordinatorClient::Prepare(grpc::ClientContext& context, int deadline_seconds) const {
  channel_.Prepare(context);
  if (deadline_seconds > 0) {
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(deadline_seconds));
  }
}

grpc::Status CoordinatorClient::GetJob(const std::string& job_id, v1::Job* job) const {
  grpc::ClientContext context;
  Prepare(context, kUnaryDeadlineSeconds);
  v1::GetJobRequest request;
  request.set_job_id(job_id);
  return stub_->GetJob(&context, request, job);
}

grpc::Status CoordinatorClient::ListAllJobs(
    const std::function<void(const v1::ListJobsResponse&)>& on_page) const {
  v1::ListJobsRequest request;
  request.set_page_size(1000);  // a long history does not fit one message
  v1::ListJobsResponse response;
  do {
    grpc::ClientContext context;
    Prepare(context, kUnaryDeadlineSeconds);
    request.set_page_token(response.next_page_token());
    response.Clear();
    if (grpc::Status st = stub_->ListJobs(&context, request, &response); !st.ok()) return st;
    on_page(response);
  } while (!response.next_page_token().empty());
  return grpc::Status::OK;
}

grpc::Status CoordinatorClient::GetCounters(v1::ServiceCounters* counters) const {
  grpc::ClientContext context;
  Prepare(context, kUnaryDeadlineSeconds);
  v1::ListJobsRequest request;
  request.set_page_size(1);
  v1::ListJobsResponse response;
  grpc::Status status = stub_->ListJobs(&context, request, &response);
  if (status.ok()) *counters = response.counters();
  return status;
}

grpc::Status CoordinatorClient::CancelJob(const std::string& job_id, v1::Job* job) const {
  grpc::ClientContext context;
  Prepare(context, kUnaryDeadlineSeconds);
  v1::CancelJobRequest request;
  request.set_job_id(job_id);
  v1::CancelJobResponse response;
  grpc::Status status = stub_->CancelJob(&context, request, &response);
  if (status.ok()) *job = response.job();
  return status;
}

grpc::Status CoordinatorClient::ListEnvironments(v1::ListEnvironmentsResponse* response) const {
  grpc::ClientContext context;
  Prepare(context, kUnaryDeadlineSeconds);
  return stub_->ListEnvironments(&context, v1::ListEnvironmentsRequest(), response);
}

grpc::Status CoordinatorClient::Upload(const std::string& digest, const std::string& bytes) const {
  int64_t offset = 0;
  {
    grpc::ClientContext context;
    Prepare(context, kUnaryDeadlineSeconds);
    v1::GetUploadRequest request;
    request.set_digest(digest);
    v1::GetUploadResponse response;
    const grpc::Status status = stub_->GetUpload(&context, request, &response);
    if (status.ok() && response.complete()) return grpc::Status::OK;
    if (status.ok()) {
      offset = response.received_bytes();
    } else if (status.error_code() != grpc::StatusCode::NOT_FOUND) {
      return status;
    }
  }
  grpc::ClientContext context;
  // A minute, and a minute more for each 100 MB.
  Prepare(context, 60 + static_cast<int>(bytes.size() / 100'000'000) * 60);
  v1::UploadEnvironmentResponse response;
  auto writer = stub_->UploadEnvironment(&context, &response);
  v1::UploadEnvironmentChunk chunk;
  chunk.set_digest(digest);
  chunk.set_total_bytes(static_cast<int64_t>(bytes.size()));
  // At least one chunk: an upload whose bytes are all in but not yet checked completes with an
  // empty one.
  const auto first = static_cast<size_t>(offset);
  for (size_t at = first; at < bytes.size() || at == first; at += kUploadChunkBytes) {
    chunk.set_offset(static_cast<int64_t>(at));
    chunk.set_data(bytes.substr(at, kUploadChunkBytes));
    if (!writer->Write(chunk)) break;  // Finish says why
  }
  writer->WritesDone();
  return writer->Finish();
}

grpc::Status CoordinatorClient::SubmitJob(const v1::SubmitJobRequest& request,
                                          const std::map<std::string, std::string>& uploads,
                                          std::string* job_id) const {
  for (const auto& [digest, bytes] : uploads) {
    if (grpc::Status st = Upload(digest, bytes); !st.ok()) return st;
  }
  grpc::ClientContext context;
  Prepare(context, kSubmitDeadlineSeconds);
  v1::SubmitJobResponse response;
  grpc::Status status = stub_->SubmitJob(&context, request, &response);
  if (status.ok()) *job_id = response.job_id();
  return status;
}

grpc::Status CoordinatorClient::GetPolicy(const std::string& job_id, v1::PolicyWhich which,
                                          envs::PolicyTable* policy, int64_t* iteration) const {
  grpc::ClientContext context;
  Prepare(context, 0);  // a large policy takes a while
  v1::GetPolicyRequest request;
  request.set_job_id(job_id);
  request.set_which(which);
  auto reader = stub_->GetPolicy(&context, request);
  v1::PolicyChunk chunk;
  int next_row = 0;
  bool started = false;
  bool malformed = false;
  while (!malformed && reader->Read(&chunk)) {
    if (!started) {
      *policy = envs::PolicyTable(chunk.states(), chunk.actions());
      *iteration = chunk.iteration();
      started = true;
    }
    malformed =
        chunk.first_row() != next_row || chunk.states() != policy->num_states() ||
        chunk.probabilities_size() != static_cast<int64_t>(chunk.rows()) * policy->num_actions() ||
        next_row + chunk.rows() > policy->num_states();
    if (malformed) break;
    for (int r = 0; r < chunk.rows(); ++r) {
      std::copy_n(chunk.probabilities().begin() + static_cast<ptrdiff_t>(r) * policy->num_actions(),
                  policy->num_actions(), policy->row(next_row + r).begin());
    }
    next_row += chunk.rows();
  }
  if (malformed) {
    context.TryCancel();
    reader->Finish();
    return grpc::Status(grpc::StatusCode::INTERNAL,
                        "the coordinator sent a malformed policy stream");
  }
  if (grpc::Status st = reader->Finish(); !st.ok()) return st;
  if (!started || next_row != policy->num_states()) {
    return grpc::Status(grpc::StatusCode::INTERNAL, "the policy stream ended early");
  }
  return grpc::Status::OK;
}

std::unique_ptr<grpc::ClientReader<v1::JobEvent>> CoordinatorClient::WatchJob(
    grpc::ClientContext* context, const std::string& job_id, int64_t from_iteration) const {
  Prepare(*context, 0);  // a watch lasts as long as the job
  v1::WatchJobRequest request;
  request.set_job_id(job_id);
  request.set_from_iteration(from_iteration);
  return stub_->WatchJob(context, request);
}

}  // namespace erpo::client::dashboard
