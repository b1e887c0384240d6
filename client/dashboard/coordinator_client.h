#ifndef ERPO_CLIENT_DASHBOARD_COORDINATOR_CLIENT_H_
#define ERPO_CLIENT_DASHBOARD_COORDINATOR_CLIENT_H_

#include <functional>
#include <map>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "envs/policy_table.h"
#include "erpo/v1/jobs.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "proto/channel.h"

namespace erpo::client::dashboard {

// The dashboard's one way to the coordinator: the public client API (ErpoService) over the
// channel the CLI opens (address, token, TLS), one method per call the dashboard makes. Every
// call carries the token; unary calls have a 10 s deadline. Thread-safe (gRPC stubs are).
class CoordinatorClient {
 public:
  // INVALID_ARGUMENT naming an unreadable token or certificate file.
  static absl::StatusOr<std::unique_ptr<CoordinatorClient>> Create(
      const wire::ChannelOptions& options);

  const std::string& address() const { return address_; }

  grpc::Status GetJob(const std::string& job_id, v1::Job* job) const;
  // Every job, oldest first, one page of 1000 at a time (`on_page` gets each page's jobs);
  // the counters come with the last page.
  grpc::Status ListAllJobs(const std::function<void(const v1::ListJobsResponse&)>& on_page) const;
  // One page of one job: the counters, cheaply.
  grpc::Status GetCounters(v1::ServiceCounters* counters) const;
  grpc::Status CancelJob(const std::string& job_id, v1::Job* job) const;
  grpc::Status ListEnvironments(v1::ListEnvironmentsResponse* response) const;
  // Uploads each table file (digest -> bytes; skipping one already stored, resuming a partial
  // one), then submits `request`.
  grpc::Status SubmitJob(const v1::SubmitJobRequest& request,
                         const std::map<std::string, std::string>& uploads,
                         std::string* job_id) const;
  // The whole policy of the last committed iteration, checked for a well-formed stream;
  // `iteration` gets the number of iterations committed when it was taken.
  grpc::Status GetPolicy(const std::string& job_id, v1::PolicyWhich which,
                         envs::PolicyTable* policy, int64_t* iteration) const;
  // WatchJob without a deadline: `context` is the caller's, so it can TryCancel the stream.
  std::unique_ptr<grpc::ClientReader<v1::JobEvent>> WatchJob(grpc::ClientContext* context,
                                                             const std::string& job_id,
                                                             int64_t from_iteration) const;

 private:
  CoordinatorClient() = default;
  void Prepare(grpc::ClientContext& context, int deadline_seconds) const;
  grpc::Status Upload(const std::string& digest, const std::string& bytes) const;

  std::string address_;
  wire::CoordinatorChannel channel_;
  std::unique_ptr<v1::ErpoService::Stub> stub_;
};

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_COORDINATOR_CLIENT_H_
