// DESIGN.md "Contracts: Determinism" on a real cluster: a job's policy is a function of its
// spec and seed alone, not of how many workers served it, nor of other jobs running beside it,
// and equals `erpo run`'s in-process result bit for bit.
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

constexpr absl::Duration kJobTimeout = absl::Seconds(60);

JobParams Level1Job() {
  JobParams job;
  job.env = "frozenlake/level1";
  job.base = "frozenlake/base";
  // 200 episodes an iteration in shards of 20: ten shards, a count no worker number divides
  // evenly, so shards really do land on different workers in different orders.
  job.params = {{"max_iterations", "30"}, {"shard_size", "20"}};
  job.seed = 7;
  return job;
}

// Runs `job` to completion on `cluster` and returns its final policy.
void RunToPolicy(Cluster& cluster, const JobParams& job, Policy* out, v1::Job* final_job = nullptr) {
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, kJobTimeout));
  ASSERT_EQ(done.state(), v1::JOB_STATE_DONE) << id << ": " << done.message();
  IT_ASSERT_OK_AND_ASSIGN(*out, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(out->iteration, done.iterations());
  if (final_job != nullptr) *final_job = done;
}

TEST(IntegrationDeterminism, SamePolicyWithOneTwoFourWorkersAndInProcess) {
  const JobParams job = Level1Job();
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const Policy in_process, RunInProcess(job, cluster.dir()));
  ASSERT_EQ(in_process.states, 64);
  ASSERT_EQ(in_process.actions, 4);

  for (const int workers : {1, 2, 4}) {
    SCOPED_TRACE(testing::Message() << workers << " workers");
    cluster.KillWorkers();
    IT_ASSERT_OK(cluster.AddWorkers(workers, /*threads=*/1));
    Policy policy;
    v1::Job done;
    ASSERT_NO_FATAL_FAILURE(RunToPolicy(cluster, job, &policy, &done));
    EXPECT_EQ(done.iterations(), 30);
    EXPECT_EQ(DifferingEntries(policy, in_process), 0)
        << "the cluster's policy is not bit-identical to erpo run's";
  }
}

TEST(IntegrationDeterminism, ExponentialTransformWholeEpisodesOneAndTwoWorkers) {
  // transform=exp needs whole episodes (no per-pair sufficient statistics), so this exercises
  // the EpisodeBatch path of the worker protocol.
  JobParams job = Level1Job();
  job.params["transform"] = "exp";
  job.params["max_iterations"] = "20";
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const Policy in_process, RunInProcess(job, cluster.dir()));

  std::vector<Policy> policies;
  for (const int workers : {1, 2}) {
    SCOPED_TRACE(testing::Message() << workers << " workers");
    cluster.KillWorkers();
    IT_ASSERT_OK(cluster.AddWorkers(workers, /*threads=*/1));
    Policy policy;
    ASSERT_NO_FATAL_FAILURE(RunToPolicy(cluster, job, &policy));
    policies.push_back(policy);
  }
  EXPECT_EQ(DifferingEntries(policies[0], policies[1]), 0) << "1 vs 2 workers";
  EXPECT_EQ(DifferingEntries(policies[0], in_process), 0) << "cluster vs erpo run";
  // And the transform mattered: the policy differs from the default (minmax) transform's.
  Policy minmax;
  JobParams plain = job;
  plain.params.erase("transform");
  ASSERT_NO_FATAL_FAILURE(RunToPolicy(cluster, plain, &minmax));
  EXPECT_GT(DifferingEntries(policies[0], minmax), 0);
}

TEST(IntegrationConcurrency, FourConcurrentJobsMatchSingleJobRuns) {
  std::vector<JobParams> jobs;
  for (const char* level : {"frozenlake/level1", "frozenlake/level2", "frozenlake/level3"}) {
    JobParams job = Level1Job();
    job.env = level;
    job.params["max_iterations"] = "25";
    jobs.push_back(job);
  }
  JobParams taxi;
  taxi.env = "taxi/level1";
  taxi.base = "taxi/base";
  taxi.params = {{"max_iterations", "40"}};
  taxi.seed = 3;
  jobs.push_back(taxi);

  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK(cluster.AddWorkers(2, /*threads=*/1));
  // Each alone first.
  std::vector<Policy> alone(jobs.size());
  for (size_t i = 0; i < jobs.size(); ++i) {
    SCOPED_TRACE(jobs[i].env);
    ASSERT_NO_FATAL_FAILURE(RunToPolicy(cluster, jobs[i], &alone[i]));
  }
  // Then all at once, sharing the workers.
  std::vector<std::string> ids;
  for (const JobParams& job : jobs) {
    IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
    ids.push_back(id);
  }
  for (size_t i = 0; i < jobs.size(); ++i) {
    SCOPED_TRACE(jobs[i].env);
    IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), ids[i], kJobTimeout));
    EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
    IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), ids[i]));
    EXPECT_EQ(DifferingEntries(policy, alone[i]), 0) << "concurrent run differs from the job alone";
  }
}

}  // namespace
}  // namespace erpo::integration
