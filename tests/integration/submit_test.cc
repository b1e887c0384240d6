// Idempotent submission (SubmitJobRequest.request_id): a retry returns the same job and starts
// nothing, another spec under the same id is refused, a malformed id is refused; the CLI's
// --request-id does the same.
#include <string>

#include "gtest/gtest.h"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

absl::StatusOr<std::string> Submit(v1::ErpoService::Stub& stub, const v1::JobSpec& spec, const std::string& request_id) {
  grpc::ClientContext context;
  v1::SubmitJobRequest request;
  *request.mutable_spec() = spec;
  request.set_request_id(request_id);
  v1::SubmitJobResponse response;
  if (grpc::Status st = stub.SubmitJob(&context, request, &response); !st.ok()) return FromGrpc(st);
  return response.job_id();
}

int JobCount(v1::ErpoService::Stub& stub) {
  grpc::ClientContext context;
  v1::ListJobsResponse listing;
  EXPECT_TRUE(stub.ListJobs(&context, v1::ListJobsRequest(), &listing).ok());
  return listing.jobs_size();
}

TEST(IntegrationSubmit, ARequestIdMakesRetriesReturnTheSameJob) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  JobParams job;
  job.env = "frozenlake/level1";
  job.base = "frozenlake/base";
  job.params = {{"max_iterations", "3"}};
  IT_ASSERT_OK_AND_ASSIGN(const std::string first, Submit(cluster.stub(), job.ToSpec(), "retry-1"));
  IT_ASSERT_OK_AND_ASSIGN(const std::string again, Submit(cluster.stub(), job.ToSpec(), "retry-1"));
  EXPECT_EQ(first, again);
  EXPECT_EQ(JobCount(cluster.stub()), 1);

  // Across a restart too: the id is derived from the request id and the job is in the store.
  cluster.StopCoordinator(SIGKILL);
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const std::string after_restart, Submit(cluster.stub(), job.ToSpec(), "retry-1"));
  EXPECT_EQ(after_restart, first);
  EXPECT_EQ(JobCount(cluster.stub()), 1);

  JobParams other = job;
  other.seed = 7;
  auto reused = Submit(cluster.stub(), other.ToSpec(), "retry-1");
  ASSERT_FALSE(reused.ok());
  EXPECT_EQ(reused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(reused.status().message().find("another spec"), std::string::npos) << reused.status();
  auto malformed = Submit(cluster.stub(), job.ToSpec(), "no spaces allowed");
  EXPECT_EQ(malformed.status().code(), absl::StatusCode::kInvalidArgument);
  auto fresh = Submit(cluster.stub(), job.ToSpec(), "");
  ASSERT_TRUE(fresh.ok());
  EXPECT_NE(*fresh, first);
  EXPECT_EQ(JobCount(cluster.stub()), 2);

  // The CLI's flag.
  auto cli = [&] {
    return RunCli({"--coordinator", cluster.coordinator().address(), "submit", "--env", "frozenlake/level1", "--base",
                   "frozenlake/base", "--set", "max_iterations=3", "--request-id", "cli-7"},
                  cluster.dir());
  };
  const CommandResult one = cli();
  const CommandResult two = cli();
  ASSERT_EQ(one.exit_code, 0) << one.err;
  ASSERT_EQ(two.exit_code, 0) << two.err;
  EXPECT_EQ(one.out, two.out);
  EXPECT_EQ(JobCount(cluster.stub()), 3);
}

}  // namespace
}  // namespace erpo::integration
