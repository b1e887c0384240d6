// DESIGN.md "Contracts: Determinism" on a real cluster: a job's policy is a function of its
// spec and seed alone, not of how many workers served it, nor of other jobs running beside it,
// and equals `erpo run`'s in-process result bit for bit.
#include <algorithm>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/time/time.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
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

// Model fitness: the workers' transition counts merge in any order to the same model, so the
// policy is erpo run's for any worker count and shard size.
TEST(IntegrationDeterminism, ModelFitnessSamePolicyWithOneAndThreeWorkersAndInProcess) {
  JobParams job = Level1Job();
  job.params["fitness_mode"] = "model";
  job.params["model_prior"] = "2";
  job.params["batch_size"] = "60";
  job.params["shard_size"] = "7";
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const Policy in_process, RunInProcess(job, cluster.dir()));
  for (const int workers : {1, 3}) {
    SCOPED_TRACE(testing::Message() << workers << " workers");
    cluster.KillWorkers();
    IT_ASSERT_OK(cluster.AddWorkers(workers, /*threads=*/workers == 1 ? 2 : 1));
    Policy policy;
    ASSERT_NO_FATAL_FAILURE(RunToPolicy(cluster, job, &policy));
    EXPECT_EQ(DifferingEntries(policy, in_process), 0) << "the cluster's policy is not bit-identical to erpo run's";
  }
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
  job.params["fitness_mode"] = "to-go";  // the model mode sends no episodes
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

// Workers by slots: one erpo-worker per entry, started with `--threads` of that entry. A
// worker samples as many leases at once as it has slots and returns each result as soon as
// its slot finishes it, so with several slots results arrive out of shard order even from one
// worker; a mix of slot counts also makes workers of different speeds.
using SlotLayout = std::vector<int>;

std::string LayoutName(const SlotLayout& layout) {
  return absl::StrCat(layout.size(), layout.size() == 1 ? " worker" : " workers", " with ",
                      absl::StrJoin(layout, "+"), " slots");
}

// The layouts every multi-slot test serves its job on: 2 and 3 slots alone, and a 1-slot worker
// beside a 3-slot one.
const std::vector<SlotLayout>& MultiSlotLayouts() {
  static const auto* const layouts = new std::vector<SlotLayout>{{2}, {3}, {1, 3}};
  return *layouts;
}

// Polls the coordinator until it counts exactly `connected` workers. Cluster::WaitForWorkers
// accepts at least that many, which workers killed a moment ago may still make up.
absl::Status WaitForExactlyWorkers(Cluster& cluster, int connected, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  int seen = -1;
  while (absl::Now() < deadline) {
    grpc::ClientContext context;
    v1::ListJobsResponse list;
    if (cluster.stub().ListJobs(&context, v1::ListJobsRequest(), &list).ok()) {
      seen = list.counters().workers();
      if (seen == connected) return absl::OkStatus();
    }
    absl::SleepFor(absl::Milliseconds(20));
  }
  return absl::DeadlineExceededError(
      absl::StrCat(seen, " workers connected, wanted exactly ", connected));
}

// Replaces the cluster's workers with `layout` and waits until all of them are connected, so
// the next job's shards are spread over every slot from its first iteration on rather than
// all taken by whichever worker connected first.
void StartLayout(Cluster& cluster, const SlotLayout& layout) {
  cluster.KillWorkers();
  IT_ASSERT_OK(WaitForExactlyWorkers(cluster, 0, absl::Seconds(10)));
  for (const int slots : layout) IT_ASSERT_OK(cluster.AddWorkers(1, /*threads=*/slots));
  IT_ASSERT_OK(WaitForExactlyWorkers(cluster, static_cast<int>(layout.size()), absl::Seconds(20)));
  // The counters' slots are the connected workers' (the dead ones' taken off).
  grpc::ClientContext context;
  v1::ListJobsResponse list;
  ASSERT_TRUE(cluster.stub().ListJobs(&context, v1::ListJobsRequest(), &list).ok());
  int slots = 0;
  for (const int s : layout) slots += s;
  EXPECT_EQ(list.counters().slots(), slots);
}

// Serves `job` on each of MultiSlotLayouts() in turn and expects every final policy to be
// bit-identical to `erpo run`'s of the same job; `last_done`, if given, gets the last layout's
// final job.
void ExpectMultiSlotLayoutsMatchInProcess(const JobParams& job, int iterations,
                                          v1::Job* last_done = nullptr) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const Policy in_process, RunInProcess(job, cluster.dir()));
  for (const SlotLayout& layout : MultiSlotLayouts()) {
    SCOPED_TRACE(LayoutName(layout));
    ASSERT_NO_FATAL_FAILURE(StartLayout(cluster, layout));
    Policy policy;
    v1::Job done;
    ASSERT_NO_FATAL_FAILURE(RunToPolicy(cluster, job, &policy, &done));
    EXPECT_EQ(done.iterations(), iterations);
    EXPECT_EQ(DifferingEntries(policy, in_process), 0)
        << "the policy of " << LayoutName(layout) << " is not bit-identical to erpo run's";
    if (last_done != nullptr) *last_done = done;
  }
}

TEST(IntegrationDeterminism, TwoAndThreeSlotWorkersAndAMixMatchInProcess) {
  // Level1Job's ten shards an iteration against 8 to 16 leases held at once: every slot has a
  // shard to sample in every iteration.
  ASSERT_NO_FATAL_FAILURE(ExpectMultiSlotLayoutsMatchInProcess(Level1Job(), 30));
}

TEST(IntegrationDeterminism, TwoAndThreeSlotWorkersAndAMixMatchInProcessWithWholeEpisodes) {
  // transform=exp: the workers send whole episodes (the EpisodeBatch path), which the
  // coordinator must take in shard order whatever order the slots finish them in.
  JobParams job = Level1Job();
  job.params["transform"] = "exp";
  job.params["fitness_mode"] = "to-go";  // the model mode sends no episodes
  job.params["max_iterations"] = "20";
  ASSERT_NO_FATAL_FAILURE(ExpectMultiSlotLayoutsMatchInProcess(job, 20));
}

// Taxi in the paper's rewards (2500 a delivery, a 2000-step cap): returns in the thousands, and
// a batch of 2000 episodes cut into 40 shards, so a 3-slot worker samples three at once and
// holds twelve, and the sums the coordinator merges are large.
JobParams TaxiLargeBatchJob() {
  JobParams job;
  job.env = "taxi/level2";
  job.base = "taxi/base";
  job.params = {{"batch_size", "2000"}, {"shard_size", "50"}, {"max_iterations", "12"}};
  job.seed = 11;
  return job;
}

TEST(IntegrationDeterminism, TaxiLargeBatchOnMultiSlotWorkersMatchesInProcess) {
  v1::Job done;
  ASSERT_NO_FATAL_FAILURE(ExpectMultiSlotLayoutsMatchInProcess(TaxiLargeBatchJob(), 12, &done));
  // The level is what this test is about: large returns over a large batch.
  EXPECT_EQ(done.last().episodes(), 2000);
  EXPECT_GT(done.last().mean_return(), 1000.0);
}

TEST(IntegrationDeterminism, TaxiLargeBatchOnMultiSlotWorkersMatchesInProcessWithWholeEpisodes) {
  // The exponential transform standardises the batch's returns: a mean and spread of
  // thousands, taken over 2000 episodes that arrive in 40 shards in any order.
  JobParams job = TaxiLargeBatchJob();
  job.params["transform"] = "exp";
  job.params["fitness_mode"] = "to-go";  // the model mode sends no episodes
  v1::Job done;
  ASSERT_NO_FATAL_FAILURE(ExpectMultiSlotLayoutsMatchInProcess(job, 12, &done));
  EXPECT_EQ(done.last().episodes(), 2000);
  EXPECT_GT(done.last().mean_return(), 1000.0);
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

v1::ServiceCounters CountersOf(Cluster& cluster) {
  grpc::ClientContext context;
  v1::ListJobsResponse list;
  EXPECT_TRUE(cluster.stub().ListJobs(&context, v1::ListJobsRequest(), &list).ok());
  return list.counters();
}

// Iterations small enough are sampled by the coordinator itself (--local-sampling-steps), the
// rest leased: the policy is erpo run's bit for bit either way, also when a job switches between
// the two (the coordinator's sampling tables then miss updates and are rebuilt).
TEST(IntegrationDeterminism, CoordinatorSamplesSmallIterationsItselfWithTheSameResult) {
  const JobParams job = Level1Job();
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator(0, "127.0.0.1:0", {"--local-sampling-steps", "1000000"}));
  IT_ASSERT_OK_AND_ASSIGN(const Policy in_process, RunInProcess(job, cluster.dir()));
  // No worker at all: every iteration (at most 200 x 500 steps) is sampled by the coordinator.
  Policy here;
  ASSERT_NO_FATAL_FAILURE(RunToPolicy(cluster, job, &here));
  EXPECT_EQ(DifferingEntries(here, in_process), 0) << "sampled by the coordinator";
  EXPECT_EQ(CountersOf(cluster).iterations_sampled_here(), 30);
  EXPECT_EQ(CountersOf(cluster).leases_offered(), 0);

  // A threshold at the median of the iterations' env steps (erpo run's JSON lines), so that the
  // job goes back and forth between its coordinator and its worker.
  std::vector<std::string> args = {"run", "--env", job.env, "--base", job.base, "--seed", absl::StrCat(job.seed),
                                   "--no-eval", "--output", "json"};
  for (const auto& [key, value] : job.params) {
    args.push_back("--set");
    args.push_back(absl::StrCat(key, "=", value));
  }
  const CommandResult run = RunCli(args, cluster.dir());
  ASSERT_TRUE(run.exit_code == 0 || run.exit_code == 5) << run.err;
  std::vector<int64_t> steps;
  int64_t previous = 0;
  for (const absl::string_view line : absl::StrSplit(run.out, '\n', absl::SkipEmpty())) {
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || j.value("type", "") != "iteration") continue;
    steps.push_back(j.at("env_steps").get<int64_t>() - previous);
    previous = j.at("env_steps").get<int64_t>();
  }
  ASSERT_EQ(steps.size(), 30u);
  int switches = 0;
  std::vector<int64_t> sorted = steps;
  std::sort(sorted.begin(), sorted.end());
  const int64_t median = sorted[sorted.size() / 2];
  for (size_t i = 2; i < steps.size(); ++i) switches += (steps[i - 1] <= median) != (steps[i - 2] <= median);
  ASSERT_GE(switches, 2) << "the iterations' steps do not cross their median back and forth";

  Cluster mixed;
  IT_ASSERT_OK(mixed.StartCoordinator(0, "127.0.0.1:0", {"--local-sampling-steps", absl::StrCat(median)}));
  IT_ASSERT_OK(mixed.AddWorkers(1, /*threads=*/2));
  Policy policy;
  ASSERT_NO_FATAL_FAILURE(RunToPolicy(mixed, job, &policy));
  EXPECT_EQ(DifferingEntries(policy, in_process), 0) << "sampled partly by the coordinator, partly by a worker";
  const v1::ServiceCounters counters = CountersOf(mixed);
  EXPECT_GT(counters.iterations_sampled_here(), 0);
  EXPECT_LT(counters.iterations_sampled_here(), 30);
  EXPECT_GT(counters.leases_offered(), 0);
}

}  // namespace
}  // namespace erpo::integration
