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
#include "server/rpc/stream_limits.h"

namespace erpo::server::rpc {

// How many streams may hold a coordinator thread at once (stream_limits.h; docs/SERVICE.md).
struct StreamBounds {
  int watch_streams = 512;  // WatchJob, in all
  int watch_streams_per_host = 64;
  int worker_streams = 1024;  // WorkerService.Connect after its hello, in all
  int worker_streams_per_host = 256;
  int awaiting_hello = 64;  // Connect before its hello, in all
  int awaiting_hello_per_host = 16;
  absl::Duration hello_timeout = absl::Seconds(10);
};

class ErpoServiceImpl final : public v1::ErpoService::Service {
 public:
  ErpoServiceImpl(JobManager* manager, const Authenticator* auth, const StreamBounds& bounds = {})
      : manager_(manager),
        auth_(auth),
        watch_streams_("WatchJob streams", bounds.watch_streams, bounds.watch_streams_per_host) {}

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
  StreamLimiter watch_streams_;
  std::once_flag catalogue_once_;
  v1::ListEnvironmentsResponse catalogue_;  // built once, on first use
  absl::Status catalogue_status_;           // why it could not be, if so
};

class WorkerServiceImpl final : public v1::WorkerService::Service {
 public:
  WorkerServiceImpl(JobManager* manager, const Authenticator* auth, const StreamBounds& bounds = {})
      : manager_(manager),
        auth_(auth),
        worker_streams_("worker streams", bounds.worker_streams, bounds.worker_streams_per_host),
        awaiting_hello_("worker streams awaiting their hello", bounds.awaiting_hello,
                        bounds.awaiting_hello_per_host),
        hello_deadlines_(bounds.hello_timeout) {}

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
  StreamLimiter worker_streams_;
  StreamLimiter awaiting_hello_;
  HelloDeadlines hello_deadlines_;
};

// Wire <-> domain, exposed for tests.
absl::StatusOr<JobRequest> JobRequestFromProto(const v1::JobSpec& spec);
// Spec texts over `max_spec_text` bytes are left out (their sizes set instead).
inline constexpr size_t kMaxSpecTextInJob = 64 << 10;
void JobViewToProto(const JobView& view, v1::Job* out, size_t max_spec_text = kMaxSpecTextInJob);

}  // namespace erpo::server::rpc

#endif  // ERPO_SERVER_RPC_COORDINATOR_SERVICE_H_
