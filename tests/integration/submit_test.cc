// Idempotent submission (SubmitJobRequest.request_id): a retry returns the same job and starts
// nothing, another spec under the same id is refused, a malformed id is refused; the CLI's
// --request-id does the same. And eval_every, the spec's choice of exactly evaluated iterations.
#include <algorithm>
#include <set>
#include <string>

#include "absl/strings/str_join.h"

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

// JobSpec.eval_every: which iterations the coordinator evaluates exactly (the first and the
// last always); stored with the job; out of range refused, as the CLI's --eval-every.
TEST(IntegrationSubmit, EvalEveryChoosesTheIterationsEvaluatedExactly) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator(0, "127.0.0.1:0", {"--local-sampling-steps", "1000000"}));
  JobParams job;
  job.env = "cliffwalking/level1";
  job.base = "cliffwalking/base";
  job.params = {{"max_iterations", "30"}};
  job.evaluate = true;
  v1::JobSpec spec = job.ToSpec();
  spec.set_eval_every(10);
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), spec));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job final, WaitForFinal(cluster.stub(), id, absl::Seconds(60)));
  ASSERT_EQ(final.state(), v1::JOB_STATE_DONE) << final.message();
  EXPECT_EQ(final.spec().eval_every(), 10);
  grpc::ClientContext context;
  v1::WatchJobRequest request;
  request.set_job_id(id);
  auto reader = cluster.stub().WatchJob(&context, request);
  std::set<int64_t> evaluated;
  int64_t events = 0;
  for (v1::JobEvent event; reader->Read(&event);) {
    if (!event.has_iteration()) continue;
    ++events;
    const v1::IterationEvent& e = event.iteration();
    if (e.has_train_optimality()) {
      // Evaluated on a thread of its own: an event carries the newest evaluation done.
      EXPECT_LE(e.evaluated_iteration(), e.iteration());
      evaluated.insert(e.evaluated_iteration());
    }
  }
  ASSERT_TRUE(reader->Finish().ok());
  EXPECT_EQ(events, 30);
  // Only those iterations, some possibly skipped while the evaluator lagged; the last waited for.
  const std::set<int64_t> chosen = {0, 10, 20, 29};
  EXPECT_TRUE(std::includes(chosen.begin(), chosen.end(), evaluated.begin(), evaluated.end()))
      << absl::StrJoin(evaluated, ",");
  EXPECT_TRUE(evaluated.contains(29));
  EXPECT_EQ(final.last().evaluated_iteration(), 29);

  spec.set_eval_every(-1);
  auto refused = SubmitJob(cluster.stub(), spec);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("spec.eval_every must be 0 (auto"), std::string::npos) << refused.status();

  const CommandResult cli = RunCli({"--coordinator", cluster.coordinator().address(), "submit", "--env",
                                    "cliffwalking/level1", "--base", "cliffwalking/base", "--eval-every", "0"},
                                   cluster.dir());
  EXPECT_EQ(cli.exit_code, 2) << cli.err;
  EXPECT_NE(cli.err.find("--eval-every must be auto or an iteration count in [1, 1e9]; got '0'"), std::string::npos)
      << cli.err;
  EXPECT_EQ(JobCount(cluster.stub()), 1) << "refusals start nothing";
}

}  // namespace
}  // namespace erpo::integration
