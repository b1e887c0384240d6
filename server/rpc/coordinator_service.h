#ifndef ERPO_SERVER_RPC_COORDINATOR_SERVICE_H_
#define ERPO_SERVER_RPC_COORDINATOR_SERVICE_H_

// The coordinator's RPC layer: each handler validates and converts the request, calls one
// JobManager method and converts the result and status back. No job logic lives here.

#include <mutex>
#include <optional>
#include <vector>

#include "erpo/v1/jobs.grpc.pb.h"
#include "erpo/v1/worker.grpc.pb.h"
#include "server/job_manager.h"
#include "server/rpc/auth.h"

namespace erpo::server::rpc {

class ErpoServiceImpl final : public v1::ErpoService::Service {
 public:
  ErpoServiceImpl(JobManager* manager, const Authenticator* auth) : manager_(manager), auth_(auth) {}

  grpc::Status SubmitJob(grpc::ServerContext* context, const v1::SubmitJobRequest* request,
                         v1::SubmitJobResponse* response) override;
  grpc::Status GetJob(grpc::ServerContext* context, const v1::GetJobRequest* request,
                      v1::Job* response) override;
  grpc::Status ListJobs(grpc::ServerContext* context, const v1::ListJobsRequest* request,
                        v1::ListJobsResponse* response) override;
  grpc::Status CancelJob(grpc::ServerContext* context, const v1::CancelJobRequest* request,
                         v1::CancelJobResponse* response) override;
  grpc::Status WatchJob(grpc::ServerContext* context, const v1::WatchJobRequest* request,
                        grpc::ServerWriter<v1::JobEvent>* writer) override;
  grpc::Status GetPolicy(grpc::ServerContext* context, const v1::GetPolicyRequest* request,
                         grpc::ServerWriter<v1::PolicyChunk>* writer) override;
  grpc::Status ListEnvironments(grpc::ServerContext* context,
                                const v1::ListEnvironmentsRequest* request,
                                v1::ListEnvironmentsResponse* response) override;
  grpc::Status UploadEnvironment(grpc::ServerContext* context, grpc::ServerReader<v1::UploadEnvironmentChunk>* reader,
                                 v1::UploadEnvironmentResponse* response) override;
  grpc::Status GetUpload(grpc::ServerContext* context, const v1::GetUploadRequest* request,
                         v1::GetUploadResponse* response) override;

 private:
  JobManager* manager_;
  const Authenticator* auth_;
  std::once_flag catalogue_once_;
  v1::ListEnvironmentsResponse catalogue_;  // built once, on first use
  absl::Status catalogue_status_;           // why it could not be, if so
};

class WorkerServiceImpl final : public v1::WorkerService::Service {
 public:
  WorkerServiceImpl(JobManager* manager, const Authenticator* auth) : manager_(manager), auth_(auth) {}

  // The protocol of worker.proto: Hello, then leases out and results in until either side
  // ends the stream. A CoordinatorWorkerStream runs it.
  grpc::Status Connect(grpc::ServerContext* context,
                       grpc::ServerReaderWriter<v1::CoordinatorMessage, v1::WorkerMessage>* stream) override;
  // An uploaded table a lease names, for the worker to build.
  grpc::Status GetEnvironment(grpc::ServerContext* context, const v1::GetEnvironmentRequest* request,
                              grpc::ServerWriter<v1::EnvironmentPiece>* writer) override;

 private:
  JobManager* manager_;
  const Authenticator* auth_;
};

// Wire <-> domain, exposed for tests.
absl::StatusOr<JobRequest> JobRequestFromProto(const v1::JobSpec& spec);
void JobViewToProto(const JobView& view, v1::Job* out);

}  // namespace erpo::server::rpc

#endif  // ERPO_SERVER_RPC_COORDINATOR_SERVICE_H_
