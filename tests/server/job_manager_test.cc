// JobManager without gRPC: workers here are threads that take leases from the manager and
// sample them with the real rollout engine, as erpo-worker does over its stream.
#include "server/job_manager.h"

#include <fcntl.h>
#include <linux/fs.h>
#include <sqlite3.h>
#include <sys/ioctl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <csignal>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "base/metrics_endpoint.h"
#include "core/adaptation_job.h"
#include "core/job_setup.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rollout/local_batch_source.h"
#include "rollout/rollout_engine.h"
#include "server/job_codec.h"
#include "server/job_store.h"
#include "server/metrics.h"

namespace erpo::server {
namespace {

using ::testing::HasSubstr;
using base::SampleValue;

std::string FreshDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/job_manager_test_" + name + "_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  return dir;
}

JobRequest FrozenLakeRequest(int iterations, uint64_t seed = 3) {
  JobRequest r;
  r.env.catalogue_name = "frozenlake/level1";
  r.base_env = core::EnvironmentSource{"frozenlake/base", ""};
  r.params["max_iterations"] = std::to_string(iterations);
  r.params["batch_size"] = "40";
  r.params["shard_size"] = "7";
  r.seed = seed;
  return r;
}

// A lease for the worker, waiting up to `timeout`: TryLease, then WaitForWork on the generation
// it saw, as the RPC layer's stream loop does.
std::optional<LeaseOffer> NextLease(JobManager& manager, uint64_t worker, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (true) {
    uint64_t generation = 0;
    if (auto offer = manager.TryLease(worker, &generation)) return offer;
    const absl::Duration left = deadline - absl::Now();
    if (left <= absl::ZeroDuration() || manager.shutting_down()) return std::nullopt;
    manager.WaitForWork(generation, left);
  }
}

// A worker: leases from the manager, sampled with the rollout engine.
class ThreadWorker {
 public:
  ThreadWorker(JobManager* manager, int slots = 1) : manager_(manager) {
    id_ = manager_->RegisterWorker("test", slots);
    thread_ = std::thread([this] { Loop(); });
  }
  ~ThreadWorker() { Stop(); }
  void Stop() {
    if (!thread_.joinable()) return;
    stop_ = true;
    thread_.join();
    manager_->UnregisterWorker(id_);
  }
  uint64_t id() const { return id_; }

 private:
  struct Tables {
    std::shared_ptr<const envs::Environment> env;
    std::shared_ptr<const rollout::CompiledMdp> compiled;
    rollout::PolicyCdf old_cdf;
    std::map<int64_t, rollout::PolicyCdf> new_cdfs;
  };

  void Loop() {
    while (!stop_) {
      std::optional<LeaseOffer> offer = NextLease(*manager_, id_, absl::Milliseconds(10));
      if (!offer) continue;
      Tables& t = tables_[offer->job_id];
      if (t.env == nullptr) {
        ASSERT_TRUE(offer->env.has_value()) << "the first lease of a job carries its environment";
        t.env = *core::BuildEnvironmentFrom(*offer->env);
        t.compiled = *rollout::CompiledMdp::Create(std::shared_ptr<const envs::TabularMdp>(t.env, &t.env->mdp));
      }
      for (const auto& shared : offer->policy_updates) {
        const PolicyRowsUpdate& u = *shared;
        rollout::PolicyCdf* cdf = &t.old_cdf;
        if (!u.old_policy) {
          rollout::PolicyCdf next = u.from_version < 0 ? rollout::PolicyCdf() : t.new_cdfs.at(u.from_version);
          t.new_cdfs[u.version] = next;
          cdf = &t.new_cdfs[u.version];
        }
        if (u.from_version < 0) cdf->Resize(u.num_states, u.num_actions);
        for (size_t i = 0; i < u.rows.size(); ++i) {
          cdf->SetRow(u.rows[i], absl::MakeConstSpan(u.probabilities.data() + i * u.num_actions,
                                                      static_cast<size_t>(u.num_actions)));
        }
      }
      auto engine = *rollout::RolloutEngine::Create(t.compiled, {offer->fitness_mode, offer->gamma});
      const rollout::PolicyMixture mixture{&t.old_cdf, &t.new_cdfs.at(offer->policy_version), offer->w};
      const rollout::EpisodeRange range{offer->seed, offer->iteration, offer->first_episode, offer->count};
      ShardBatch batch;
      if (offer->whole_episodes) {
        rollout::EpisodeBatch episodes;
        ASSERT_TRUE(engine->SampleEpisodes(mixture, range, &episodes).ok());
        batch = std::move(episodes);
      } else {
        batch = *engine->SampleStatistics(mixture, range);
      }
      EXPECT_TRUE(manager_->SubmitResult(id_, offer->lease_id, offer->policy_version, std::move(batch)).ok());
    }
  }

  JobManager* manager_;
  uint64_t id_ = 0;
  std::atomic<bool> stop_{false};
  std::map<std::string, Tables> tables_;
  std::thread thread_;
};

JobView WaitFinal(JobManager& manager, const std::string& id) {
  const absl::Time deadline = absl::Now() + absl::Seconds(60);
  int64_t seen = 0;
  while (absl::Now() < deadline) {
    auto watched = manager.Watch(id, seen, absl::Milliseconds(200));
    if (!watched.ok()) break;
    if (IsFinal(watched->job.state)) return watched->job;
    seen = watched->job.iterations;
  }
  ADD_FAILURE() << "job " << id << " did not finish";
  return *manager.GetJob(id);
}

// The same job run in-process, as erpo run does.
// erpo run's result for the request; with `iterations` >= 0, its policy after that many.
envs::PolicyTable InProcessPolicy(const JobRequest& request, int iterations = -1) {
  core::AdaptationRequest a;
  a.env_name = request.env.catalogue_name;
  a.env = *core::BuildEnvironmentFrom(request.env);
  a.base_name = request.base_env->catalogue_name;
  a.base_env = *core::BuildEnvironmentFrom(*request.base_env);
  a.seed = std::to_string(request.seed);
  for (const auto& [k, v] : request.params) a.settings.push_back(k + "=" + v);
  core::AdaptationSetup setup = *core::PrepareAdaptation(std::move(a));
  core::AdaptationJob::Options options;
  options.params = setup.params;
  options.mdp = setup.mdp;
  options.pi_old = setup.pi_old;
  options.base_mdp = setup.base_mdp;  // the model fitness mode's prior, as erpo run passes it
  auto job = *core::AdaptationJob::Create(std::move(options));
  auto source = *rollout::LocalBatchSource::Create(setup.mdp, {setup.params.fitness_mode, setup.params.gamma}, 2);
  while (!job->done() && iterations-- != 0) EXPECT_TRUE(job->RunIteration(*source).ok());
  return job->ResultPolicy();
}

void ExpectBitIdentical(const envs::PolicyTable& a, const envs::PolicyTable& b) {
  ASSERT_EQ(a.num_states(), b.num_states());
  ASSERT_EQ(a.num_actions(), b.num_actions());
  for (size_t i = 0; i < a.data().size(); ++i) ASSERT_EQ(a.data()[i], b.data()[i]) << "entry " << i;
}

TEST(JobManagerTest, BadRequestsAreRejectedAndNothingIsStored) {
  auto manager = *JobManager::Open(FreshDir("bad"), {});
  JobRequest unknown_env = FrozenLakeRequest(3);
  unknown_env.env.catalogue_name = "frozenlake/level9";
  EXPECT_THAT(manager->Submit(unknown_env).status().message(), HasSubstr("frozenlake/level9"));
  JobRequest bad_key = FrozenLakeRequest(3);
  bad_key.params["lakes"] = "2";
  auto st = manager->Submit(bad_key).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("unknown parameter 'lakes'"));
  JobRequest no_base = FrozenLakeRequest(3);
  no_base.base_env.reset();
  EXPECT_EQ(manager->Submit(no_base).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(manager->ListJobs()->jobs.empty());
  EXPECT_EQ(manager->GetJob("job-nope").status().code(), absl::StatusCode::kNotFound);
}

TEST(JobManagerTest, JobThroughWorkersMatchesTheInProcessRun) {
  auto manager = *JobManager::Open(FreshDir("match"), {});
  const JobRequest request = FrozenLakeRequest(12);
  const std::string id = *manager->Submit(request);
  {
    ThreadWorker a(manager.get()), b(manager.get(), 2);
    const JobView done = WaitFinal(*manager, id);
    EXPECT_EQ(done.state, JobState::kDone);
    EXPECT_EQ(done.iterations, 12);
  }
  auto [policy, iterations] = *manager->GetPolicy(id, PolicyWhich::kTrain);
  EXPECT_EQ(iterations, 12);
  ExpectBitIdentical(policy, InProcessPolicy(request));
  const ManagerCounters counters = manager->counters();
  EXPECT_EQ(counters.results_accepted, 12 * 6);  // 40 episodes in shards of 7
  EXPECT_LE(counters.results_stale, counters.leases_duplicated);  // only a straggler's copy
}

TEST(JobManagerTest, ExpiredLeaseIsOfferedAgainAndTheLateResultIsStale) {
  ManagerOptions options;
  options.lease_timeout = absl::Milliseconds(100);
  auto manager = *JobManager::Open(FreshDir("expire"), options);
  const JobRequest request = FrozenLakeRequest(3);
  const std::string id = *manager->Submit(request);
  // A worker that takes one lease and sits on it.
  const uint64_t sleeper = manager->RegisterWorker("sleeper", 1);
  std::optional<LeaseOffer> held;
  for (int i = 0; i < 100 && !held; ++i) held = NextLease(*manager, sleeper, absl::Milliseconds(20));
  ASSERT_TRUE(held.has_value());
  {
    ThreadWorker worker(manager.get());
    EXPECT_EQ(WaitFinal(*manager, id).state, JobState::kDone);
  }
  // The held shard went to the other worker: as a straggler's copy or after the deadline.
  const ManagerCounters counters = manager->counters();
  EXPECT_GE(counters.leases_reoffered + counters.leases_duplicated, 1);
  // Its result, long after the deadline, is dropped.
  const int64_t stale_before = manager->counters().results_stale;
  rollout::BatchStatistics late;
  late.episodes = held->count;
  EXPECT_TRUE(manager->SubmitResult(sleeper, held->lease_id, held->policy_version, late).ok());
  EXPECT_EQ(manager->counters().results_stale, stale_before + 1);
  auto [policy, iterations] = *manager->GetPolicy(id, PolicyWhich::kTrain);
  ExpectBitIdentical(policy, InProcessPolicy(request));
}

// A worker that holds a shard far longer than the others (here: forever, with a deadline of a
// minute) does not stall the job: the straggling shard is copied to an idle worker.
TEST(JobManagerTest, SlowWorkerDoesNotStallTheJob) {
  ManagerOptions options;
  options.lease_timeout = absl::Seconds(60);
  auto manager = *JobManager::Open(FreshDir("slow"), options);
  const JobRequest request = FrozenLakeRequest(4);
  const std::string id = *manager->Submit(request);
  const uint64_t sleeper = manager->RegisterWorker("sleeper", 1);
  std::optional<LeaseOffer> held;
  for (int i = 0; i < 100 && !held; ++i) held = NextLease(*manager, sleeper, absl::Milliseconds(20));
  ASSERT_TRUE(held.has_value());
  const absl::Time start = absl::Now();
  {
    ThreadWorker worker(manager.get());
    EXPECT_EQ(WaitFinal(*manager, id).state, JobState::kDone);
  }
  EXPECT_LT(absl::Now() - start, absl::Seconds(10));
  EXPECT_GE(manager->counters().leases_duplicated, 1);
  EXPECT_EQ(manager->counters().leases_reoffered, 0);
  auto [policy, iterations] = *manager->GetPolicy(id, PolicyWhich::kTrain);
  ExpectBitIdentical(policy, InProcessPolicy(request));
}

TEST(JobManagerTest, MalformedResultIsRejectedAndItsShardOfferedAgain) {
  auto manager = *JobManager::Open(FreshDir("malformed"), {});
  const std::string id = *manager->Submit(FrozenLakeRequest(2));
  const uint64_t liar = manager->RegisterWorker("liar", 1);
  std::optional<LeaseOffer> offer;
  for (int i = 0; i < 100 && !offer; ++i) offer = NextLease(*manager, liar, absl::Milliseconds(20));
  ASSERT_TRUE(offer.has_value());
  rollout::BatchStatistics wrong;
  wrong.episodes = offer->count + 1;
  const absl::Status st = manager->SubmitResult(liar, offer->lease_id, offer->policy_version, wrong);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(manager->counters().results_rejected, 1);
  EXPECT_EQ(SampleValue(manager->metrics().Collect(), "erpo_results_total", {{"outcome", "rejected"}}), 1);
  manager->UnregisterWorker(liar);
  ThreadWorker worker(manager.get());
  EXPECT_EQ(WaitFinal(*manager, id).state, JobState::kDone);
  EXPECT_EQ(SampleValue(manager->metrics().Collect(), "erpo_results_total", {{"outcome", "rejected"}}), 1);
  EXPECT_GE(SampleValue(manager->metrics().Collect(), "erpo_leases_reoffered_total"), 1);
}

// Regression: a result for another policy version than its lease's (here one above it, from a
// worker that then leaves) ended the lease without offering its shard again, and the job
// stayed at iteration 0 for good. Every lease that ends without an accepted result is offered
// again.
TEST(JobManagerTest, ResultForAnotherPolicyVersionIsStaleAndItsShardOfferedAgain) {
  auto manager = *JobManager::Open(FreshDir("wrong_version"), {});
  const JobRequest request = FrozenLakeRequest(2);
  const std::string id = *manager->Submit(request);
  const uint64_t liar = manager->RegisterWorker("liar", 1);
  std::optional<LeaseOffer> offer = NextLease(*manager, liar, absl::Seconds(2));
  ASSERT_TRUE(offer.has_value());
  rollout::BatchStatistics batch;
  batch.episodes = offer->count;
  EXPECT_TRUE(manager->SubmitResult(liar, offer->lease_id, offer->policy_version + 1, batch).ok());
  EXPECT_EQ(manager->counters().results_stale, 1);
  EXPECT_EQ(manager->counters().leases_reoffered, 1);
  manager->UnregisterWorker(liar);
  ThreadWorker worker(manager.get());
  EXPECT_EQ(WaitFinal(*manager, id).state, JobState::kDone);
  auto [policy, iterations] = *manager->GetPolicy(id, PolicyWhich::kTrain);
  ExpectBitIdentical(policy, InProcessPolicy(request));
}

// The metrics a known job must move (docs/METRICS.md): 12 iterations of 40 episodes in shards
// of 7, that is 6 shards an iteration, through two workers of 1 and 2 slots.
TEST(JobManagerTest, MetricsFollowAKnownJob) {
  ManagerOptions options;
  options.metrics = std::make_shared<CoordinatorMetrics>();
  const std::string dir = FreshDir("metrics");
  auto manager = *JobManager::Open(dir, options);
  EXPECT_EQ(&manager->metrics(), options.metrics.get());
  auto value = [&](const std::string& name, const prometheus::Labels& labels = {}) {
    return SampleValue(options.metrics->Collect(), name, labels).value_or(-1);
  };
  const std::string id = *manager->Submit(FrozenLakeRequest(12));
  EXPECT_EQ(value("erpo_jobs", {{"state", "queued"}}) + value("erpo_jobs", {{"state", "running"}}), 1);
  // No worker yet: the first iteration's six shards wait.
  const absl::Time deadline = absl::Now() + absl::Seconds(10);
  while (value("erpo_shards_pending") != 6 && absl::Now() < deadline) absl::SleepFor(absl::Milliseconds(5));
  EXPECT_EQ(value("erpo_shards_pending"), 6);
  EXPECT_EQ(value("erpo_jobs", {{"state", "running"}}), 1);
  EXPECT_EQ(value("erpo_leases_offered_total"), 0);
  JobView done;
  {
    ThreadWorker a(manager.get(), 1), b(manager.get(), 2);
    EXPECT_EQ(value("erpo_workers_connected"), 2);
    EXPECT_EQ(value("erpo_slots_connected"), 3);
    done = WaitFinal(*manager, id);
  }
  ASSERT_EQ(done.state, JobState::kDone);
  ASSERT_EQ(done.iterations, 12);
  EXPECT_EQ(value("erpo_iterations_total"), 12);
  EXPECT_EQ(value("erpo_episodes_total"), 12 * 40);
  EXPECT_EQ(value("erpo_env_steps_total"), static_cast<double>(done.total_env_steps));
  EXPECT_EQ(value("erpo_iteration_duration_seconds_count"), 12);
  // One observation a transaction: the commits queued while one ran go in the next together.
  EXPECT_GE(value("erpo_store_commit_duration_seconds_count"), 1);
  EXPECT_LE(value("erpo_store_commit_duration_seconds_count"), 12);
  EXPECT_EQ(value("erpo_results_total", {{"outcome", "accepted"}}), 12 * 6);
  EXPECT_EQ(value("erpo_results_total", {{"outcome", "rejected"}}), 0);
  EXPECT_EQ(value("erpo_leases_offered_total") - value("erpo_leases_duplicated_total"), 12 * 6);
  EXPECT_EQ(value("erpo_leases_reoffered_total"), 0);
  EXPECT_EQ(value("erpo_shards_pending"), 0);
  EXPECT_EQ(value("erpo_workers_connected"), 0);
  EXPECT_EQ(value("erpo_slots_connected"), 0);
  EXPECT_EQ(value("erpo_jobs", {{"state", "done"}}), 1);
  EXPECT_EQ(value("erpo_jobs", {{"state", "running"}}), 0);
  EXPECT_EQ(value("erpo_jobs", {{"state", "queued"}}), 0);
  EXPECT_EQ(value("erpo_iterations_sampled_here_total"), 0);

  // A manager reopened on the store counts the ended job too, with metrics of its own; the old
  // one is no longer read once its manager is gone.
  manager.reset();
  ManagerOptions reopened_options;
  reopened_options.metrics = std::make_shared<CoordinatorMetrics>();
  auto reopened = *JobManager::Open(dir, reopened_options);
  const auto f = reopened_options.metrics->Collect();
  EXPECT_EQ(SampleValue(f, "erpo_jobs", {{"state", "done"}}), 1);
  EXPECT_EQ(SampleValue(f, "erpo_iterations_total"), 0);  // nothing committed by this one
}

// A job the coordinator samples itself (under --local-sampling-steps) moves the iteration
// counters and erpo_iterations_sampled_here_total, and leases nothing.
TEST(JobManagerTest, MetricsCountIterationsSampledHere) {
  ManagerOptions options;
  options.local_sampling_steps = 1000000;
  auto manager = *JobManager::Open(FreshDir("metrics_here"), options);
  const JobView done = WaitFinal(*manager, *manager->Submit(FrozenLakeRequest(5)));
  ASSERT_EQ(done.state, JobState::kDone);
  const auto f = manager->metrics().Collect();
  EXPECT_EQ(SampleValue(f, "erpo_iterations_total"), 5);
  EXPECT_EQ(SampleValue(f, "erpo_iterations_sampled_here_total"), 5);
  EXPECT_EQ(SampleValue(f, "erpo_env_steps_total"), static_cast<double>(done.total_env_steps));
  EXPECT_EQ(SampleValue(f, "erpo_leases_offered_total"), 0);
}

// With no worker connected, more jobs than the coordinator has cores all run to the end, each
// sampled here (a job claims every free core, so the later ones find none free).
TEST(JobManagerTest, JobsBeyondTheCoresAreSampledHereWhenNoWorkerIsConnected) {
  ManagerOptions options;
  options.local_sampling_steps = 1000000;  // as erpo-coordinator's default
  auto manager = *JobManager::Open(FreshDir("beyond_cores"), options);
  const int jobs = 2 * static_cast<int>(std::max(1u, std::thread::hardware_concurrency())) + 1;
  std::vector<std::string> ids;
  for (int j = 0; j < jobs; ++j) ids.push_back(*manager->Submit(FrozenLakeRequest(30, 10 + static_cast<uint64_t>(j))));
  for (const std::string& id : ids) EXPECT_EQ(WaitFinal(*manager, id).state, JobState::kDone) << id;
  EXPECT_EQ(manager->counters().iterations_sampled_here, 30 * jobs);
  EXPECT_EQ(manager->counters().leases_offered, 0);
}

// The scheduler's own rules (round-robin, slots, back-off, expiry, copies) are unit-tested on a
// fake clock in lease_scheduler_test.cc; the tests here run them through real job threads.

// The RPC layer's lease loop: TryLease, and when it finds none, WaitForWork on the generation
// it saw. Work that appears between the two (here a job submitted in between) must not be
// missed until the timeout, and nothing new must not wake it.
TEST(JobManagerTest, WaitForWorkWakesForWorkThatAppearedAfterTryLeaseFoundNone) {
  auto manager = *JobManager::Open(FreshDir("generation"), {});
  const uint64_t w = manager->RegisterWorker("w", 1);
  uint64_t generation = 0;
  EXPECT_FALSE(manager->TryLease(w, &generation).has_value());  // no job yet

  absl::Time started = absl::Now();
  manager->WaitForWork(generation, absl::Milliseconds(300));
  EXPECT_GE(absl::Now() - started, absl::Milliseconds(250)) << "woke with nothing new";

  const std::string id = *manager->Submit(FrozenLakeRequest(1));  // posts shards: a new generation
  absl::SleepFor(absl::Milliseconds(200));
  started = absl::Now();
  manager->WaitForWork(generation, absl::Seconds(10));
  EXPECT_LT(absl::Now() - started, absl::Seconds(5)) << "missed the shards posted after TryLease";
  std::optional<LeaseOffer> offer = manager->TryLease(w, &generation);
  ASSERT_TRUE(offer.has_value());
  EXPECT_EQ(offer->job_id, id);
  // At its limit (four leases a slot: one running, three queued) the worker gets no more.
  for (int i = 1; i < 4; ++i) EXPECT_TRUE(manager->TryLease(w, &generation).has_value());
  EXPECT_FALSE(manager->TryLease(w, &generation).has_value());
  manager->UnregisterWorker(w);
  ThreadWorker worker(manager.get());
  EXPECT_EQ(WaitFinal(*manager, id).state, JobState::kDone);
}

TEST(JobManagerTest, CancelledJobKeepsItsCommittedPolicy) {
  auto manager = *JobManager::Open(FreshDir("cancel"), {});
  const std::string id = *manager->Submit(FrozenLakeRequest(100000));
  ThreadWorker worker(manager.get());
  ASSERT_TRUE(manager->Watch(id, 2, absl::Seconds(20)).ok());
  ASSERT_TRUE(manager->Cancel(id).ok());
  const JobView view = WaitFinal(*manager, id);
  EXPECT_EQ(view.state, JobState::kCancelled);
  auto policy = manager->GetPolicy(id, PolicyWhich::kGreedy);
  ASSERT_TRUE(policy.ok());
  EXPECT_EQ(policy->second, view.iterations);
}

// Ended jobs also leave memory once those kept hold more than ended_jobs_memory_bytes, however
// few they are; they are then answered for from the store.
TEST(JobManagerTest, EndedJobsAreEvictedByTheirBytesToo) {
  const std::string dir = FreshDir("evict_bytes");
  ManagerOptions options;
  options.ended_jobs_in_memory = 16;
  options.ended_jobs_memory_bytes = 5000;  // a FrozenLake job holds about 8 KB of tables
  auto manager = *JobManager::Open(dir, options);
  std::vector<std::pair<std::string, envs::PolicyTable>> done;
  {
    ThreadWorker worker(manager.get());
    for (uint64_t seed = 1; seed <= 2; ++seed) {
      const std::string id = *manager->Submit(FrozenLakeRequest(4, seed));
      ASSERT_EQ(WaitFinal(*manager, id).state, JobState::kDone);
      done.emplace_back(id, manager->GetPolicy(id, PolicyWhich::kTrain)->first);
    }
  }
  EXPECT_EQ(manager->counters().jobs_evicted, 2);
  for (const auto& [id, train] : done) {
    auto again = manager->GetPolicy(id, PolicyWhich::kTrain);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_TRUE(again->first.data() == train.data());
  }
  EXPECT_EQ(manager->counters().ended_jobs_rebuilt, 0);  // read from their stored results
}

// A job that ended under a coordinator older than stored results has none: GetPolicy rebuilds
// it from its spec (and snapshot, here none: it ended before its first iteration) and counts it.
TEST(JobManagerTest, AJobEndedBeforeResultsWereStoredIsRebuiltToAnswer) {
  const std::string dir = FreshDir("legacy_result");
  const JobRequest request = FrozenLakeRequest(5);
  const std::string id = "job-0123456789abcdef";
  {
    auto store = *JobStore::Open(dir);
    StoredJob old;
    old.job_id = id;
    old.spec = EncodeJobRequest(request);
    old.state = JobState::kCancelled;
    old.message = "cancelled by a client";
    ASSERT_TRUE(store->CreateJob(old).ok());
  }
  auto manager = *JobManager::Open(dir, {});
  auto policy = manager->GetPolicy(id, PolicyWhich::kTrain);
  ASSERT_TRUE(policy.ok()) << policy.status();
  EXPECT_EQ(policy->second, 0);
  ExpectBitIdentical(policy->first, InProcessPolicy(request, /*iterations=*/0));
  EXPECT_EQ(manager->counters().ended_jobs_rebuilt, 1);
}

// Ended jobs beyond ManagerOptions::ended_jobs_in_memory leave memory; what the manager then
// answers for them comes from the store and must be what it answered before, also after a
// restart (which loads no ended job).
TEST(JobManagerTest, EvictedEndedJobsAnswerFromTheStoreAsBefore) {
  const std::string dir = FreshDir("evict");
  ManagerOptions options;
  options.ended_jobs_in_memory = 1;
  auto manager = *JobManager::Open(dir, options);
  struct Answers {
    std::string id;
    JobView view;
    std::vector<IterationReport> reports;
    envs::PolicyTable train, fresh, greedy;
  };
  std::vector<Answers> jobs;
  {
    ThreadWorker worker(manager.get());
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      Answers a;
      a.id = *manager->Submit(FrozenLakeRequest(6, seed));
      a.view = WaitFinal(*manager, a.id);
      ASSERT_EQ(a.view.state, JobState::kDone);
      a.reports = manager->Watch(a.id, 0, absl::ZeroDuration())->iterations;
      a.train = manager->GetPolicy(a.id, PolicyWhich::kTrain)->first;
      a.fresh = manager->GetPolicy(a.id, PolicyWhich::kNew)->first;
      a.greedy = manager->GetPolicy(a.id, PolicyWhich::kGreedy)->first;
      jobs.push_back(std::move(a));
    }
  }
  EXPECT_EQ(manager->counters().jobs_evicted, 2);  // the first two; the last stays
  auto expect_same_answers = [&](JobManager& m) {
    const std::vector<JobView> listed = m.ListJobs()->jobs;
    ASSERT_EQ(listed.size(), jobs.size());
    for (size_t k = 0; k < jobs.size(); ++k) {
      const Answers& a = jobs[k];
      SCOPED_TRACE(a.id);
      for (const JobView& view : {*m.GetJob(a.id), listed[k]}) {
        EXPECT_EQ(view.job_id, a.id);
        EXPECT_EQ(view.state, JobState::kDone);
        EXPECT_EQ(view.message, a.view.message);
        EXPECT_EQ(view.request.env.catalogue_name, "frozenlake/level1");
        ASSERT_TRUE(view.request.base_env.has_value());
        EXPECT_EQ(view.request.base_env->catalogue_name, "frozenlake/base");
        EXPECT_EQ(view.request.seed, a.view.request.seed);
        EXPECT_EQ(view.request.params, a.view.request.params);
        EXPECT_EQ(view.iterations, a.view.iterations);
        EXPECT_EQ(view.total_env_steps, a.view.total_env_steps);
        ASSERT_TRUE(view.last.has_value());
        EXPECT_EQ(view.last->record.mean_return, a.view.last->record.mean_return);
        EXPECT_EQ(view.optimal_return, a.view.optimal_return);
        EXPECT_EQ(view.params_text, a.view.params_text);
        EXPECT_EQ(view.max_iterations, a.view.max_iterations);
        EXPECT_EQ(view.created_unix_ms, a.view.created_unix_ms);
      }
      auto watched = m.Watch(a.id, 2, absl::Seconds(1));
      ASSERT_TRUE(watched.ok()) << watched.status();
      ASSERT_EQ(watched->iterations.size(), a.reports.size() - 2);
      for (size_t i = 0; i < watched->iterations.size(); ++i) {
        EXPECT_EQ(watched->iterations[i].record.iteration, a.reports[i + 2].record.iteration);
        EXPECT_EQ(watched->iterations[i].record.mean_return, a.reports[i + 2].record.mean_return);
      }
      auto train = m.GetPolicy(a.id, PolicyWhich::kTrain);
      ASSERT_TRUE(train.ok()) << train.status();
      EXPECT_EQ(train->second, a.view.iterations);
      ExpectBitIdentical(train->first, a.train);
      ExpectBitIdentical(m.GetPolicy(a.id, PolicyWhich::kNew)->first, a.fresh);
      ExpectBitIdentical(m.GetPolicy(a.id, PolicyWhich::kGreedy)->first, a.greedy);
      EXPECT_EQ(m.Cancel(a.id)->state, JobState::kDone);
    }
    EXPECT_EQ(m.counters().ended_jobs_rebuilt, 0);  // read from their stored results
    EXPECT_EQ(m.GetJob("job-unknown").status().code(), absl::StatusCode::kNotFound);
    EXPECT_EQ(m.GetPolicy("job-unknown", PolicyWhich::kNew).status().code(), absl::StatusCode::kNotFound);
    EXPECT_EQ(m.Watch("job-unknown", 0, absl::ZeroDuration()).status().code(), absl::StatusCode::kNotFound);
  };
  expect_same_answers(*manager);
  // Pages of 2 give the same jobs in the same order; a token it did not give is refused.
  auto first = manager->ListJobs(2);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_EQ(first->jobs.size(), 2u);
  EXPECT_EQ(first->jobs[0].job_id, jobs[0].id);
  EXPECT_EQ(first->jobs[1].job_id, jobs[1].id);
  ASSERT_FALSE(first->next_page_token.empty());
  auto second = manager->ListJobs(2, first->next_page_token);
  ASSERT_TRUE(second.ok()) << second.status();
  ASSERT_EQ(second->jobs.size(), 1u);
  EXPECT_EQ(second->jobs[0].job_id, jobs[2].id);
  EXPECT_TRUE(second->next_page_token.empty());
  EXPECT_EQ(manager->ListJobs(3)->next_page_token, "");
  for (const std::string bad : {"nonsense", "12:", ":job-1", "x:job-1"}) {
    EXPECT_EQ(manager->ListJobs(2, bad).status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  EXPECT_EQ(manager->ListJobs(-1).status().code(), absl::StatusCode::kInvalidArgument);
  ExpectBitIdentical(jobs[0].train, InProcessPolicy(FrozenLakeRequest(6, 1)));
  manager.reset();
  auto reopened = *JobManager::Open(dir, options);
  expect_same_answers(*reopened);
}

// A job cancelled between snapshots saves its last committed state when it ends, so its
// eviction loses nothing.
TEST(JobManagerTest, JobCancelledBetweenSnapshotsIsEvictedWithItsCommittedPolicy) {
  ManagerOptions options;
  options.ended_jobs_in_memory = 0;
  options.snapshot_every_iteration_bytes = 0;
  options.snapshot_interval = absl::Hours(1);
  auto manager = *JobManager::Open(FreshDir("release_cancel"), options);
  const std::string id = *manager->Submit(FrozenLakeRequest(100000));
  ThreadWorker worker(manager.get());
  ASSERT_TRUE(manager->Watch(id, 3, absl::Seconds(20)).ok());
  ASSERT_TRUE(manager->Cancel(id).ok());
  const JobView view = WaitFinal(*manager, id);
  EXPECT_EQ(view.state, JobState::kCancelled);
  EXPECT_EQ(manager->counters().jobs_evicted, 1);
  auto policy = manager->GetPolicy(id, PolicyWhich::kNew);
  ASSERT_TRUE(policy.ok()) << policy.status();
  EXPECT_EQ(policy->second, view.iterations);
  // The same job run to that many iterations in one go.
  const std::string again = *manager->Submit(FrozenLakeRequest(static_cast<int>(view.iterations)));
  ASSERT_EQ(WaitFinal(*manager, again).state, JobState::kDone);
  ExpectBitIdentical(policy->first, manager->GetPolicy(again, PolicyWhich::kNew)->first);
}

// Lines of /proc/self/maps: every thread stack that is still mapped is one or two of them.
int MappingCount() {
  std::ifstream maps("/proc/self/maps");
  int lines = 0;
  for (std::string line; std::getline(maps, line);) ++lines;
  return lines;
}

// The soak (tests/soak/) found the coordinator never joined a job's thread before it stopped:
// each job it ever ran left a dead thread's stack mapped (two mappings, 8 MiB of address
// space), so a long-lived coordinator would run out of mappings after some 30000 jobs.
TEST(JobManagerTest, EndedJobThreadsAreJoinedWhenTheNextJobStarts) {
#if defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "ThreadSanitizer maps memory of its own for every thread";
#endif
  auto manager = *JobManager::Open(FreshDir("threads"), {});
  ThreadWorker worker(manager.get());
  constexpr int kJobs = 40;
  int before = 0;
  for (int i = 0; i < kJobs; ++i) {
    const std::string id = *manager->Submit(FrozenLakeRequest(1, static_cast<uint64_t>(i + 1)));
    EXPECT_EQ(WaitFinal(*manager, id).state, JobState::kDone);
    if (i == 1) before = MappingCount();  // after the first jobs' one-time allocations
  }
  // A leak would add about 2 * 38 mappings; allocator arenas and the last thread a few.
  EXPECT_LT(MappingCount() - before, 20) << "the threads of ended jobs are still mapped";
}

TEST(JobManagerTest, ReopenedManagerResumesTheJobAndEndsWithTheSamePolicy) {
  const std::string dir = FreshDir("resume");
  // Long enough that it cannot end before the manager stops: a job runs up to 64 iterations
  // ahead of its durable ones (the committer's queue), which a 30-iteration job sometimes did.
  JobRequest request = FrozenLakeRequest(200);
  request.params["patience"] = "10000";  // to max_iterations
  std::string id;
  {
    auto manager = *JobManager::Open(dir, {});
    id = *manager->Submit(request);
    ThreadWorker worker(manager.get());
    ASSERT_TRUE(manager->Watch(id, 5, absl::Seconds(20)).ok());
    worker.Stop();
  }  // the manager stops mid-job; the job stays running in the store
  auto manager = *JobManager::Open(dir, {});
  const JobView reopened = *manager->GetJob(id);
  EXPECT_EQ(reopened.state, JobState::kRunning);
  EXPECT_GE(reopened.iterations, 5);
  EXPECT_LT(reopened.iterations, 200);
  ThreadWorker worker(manager.get());
  const JobView done = WaitFinal(*manager, id);
  EXPECT_EQ(done.state, JobState::kDone);
  EXPECT_EQ(done.iterations, 200);
  auto [policy, iterations] = *manager->GetPolicy(id, PolicyWhich::kTrain);
  ExpectBitIdentical(policy, InProcessPolicy(request));
}

// Regression: a stored iteration record with a field of the wrong type made the JSON reader throw
// inside JobManager::Open, terminating the coordinator. Now the record is skipped.
TEST(JobManagerTest, ReopenedManagerSurvivesADamagedIterationRecord) {
  const std::string dir = FreshDir("damaged-record");
  std::string id;
  {
    auto manager = *JobManager::Open(dir, {});
    id = *manager->Submit(FrozenLakeRequest(30));
    ThreadWorker worker(manager.get());
    ASSERT_TRUE(manager->Watch(id, 3, absl::Seconds(20)).ok());
    worker.Stop();
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((std::filesystem::path(dir) / "erpo.db").c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  ASSERT_EQ(sqlite3_exec(db, "UPDATE iterations SET record = '{\"iteration\": \"two\", \"w\": []}' WHERE iteration = 1",
                         nullptr, nullptr, &error),
            SQLITE_OK)
      << (error ? error : "");
  EXPECT_EQ(sqlite3_changes(db), 1);
  sqlite3_close(db);
  auto manager = JobManager::Open(dir, {});
  ASSERT_TRUE(manager.ok()) << manager.status();
  EXPECT_TRUE((*manager)->GetJob(id).ok());
}

int64_t FileSize(const std::filesystem::path& path) {
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  return error ? 0 : static_cast<int64_t>(size);
}

std::string IntegrityCheck(const std::string& dir) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open((std::filesystem::path(dir) / "erpo.db").c_str(), &db), SQLITE_OK);
  std::string result;
  sqlite3_exec(
      db, "PRAGMA integrity_check",
      [](void* out, int, char** values, char**) {
        *static_cast<std::string*>(out) += values[0] ? values[0] : "";
        return 0;
      },
      &result, nullptr);
  sqlite3_close(db);
  return result;
}

// A full disk, as a file-size limit (RLIMIT_FSIZE, with SIGXFSZ ignored as erpo-coordinator
// does, so writes fail with EFBIG instead of killing the process): the job that cannot commit
// fails with the store's error, the manager stays up, and the database is intact; reopened, the
// job is at its last commit. (ctest runs each test in its own process, so the limit touches
// nothing else.)
TEST(JobManagerTest, DiskFullFailsTheJobClearlyAndKeepsTheDatabaseIntact) {
  const std::string dir = FreshDir("disk-full");
  std::string id;
  JobView failed;
  rlimit unlimited{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &unlimited), 0);
  std::signal(SIGXFSZ, SIG_IGN);
  {
    auto manager = *JobManager::Open(dir, {});
    id = *manager->Submit(FrozenLakeRequest(400));
    ThreadWorker worker(manager.get());
    ASSERT_TRUE(manager->Watch(id, 3, absl::Seconds(20)).ok());
    // Room for a few more commits only: every file may grow 16 KiB past the largest now.
    const auto db = std::filesystem::path(dir) / "erpo.db";
    const int64_t largest = std::max(FileSize(db), FileSize(db.string() + "-wal"));
    rlimit full = unlimited;
    full.rlim_cur = static_cast<rlim_t>(largest + 16 * 1024);
    ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &full), 0);
    failed = WaitFinal(*manager, id);
    ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &unlimited), 0);
    worker.Stop();
    EXPECT_EQ(failed.state, JobState::kFailed);
    EXPECT_THAT(failed.message, ::testing::HasSubstr("store"));
    EXPECT_LT(failed.iterations, 400);
    // The manager still answers, and other jobs can be submitted once there is room.
    EXPECT_TRUE(manager->GetJob(id).ok());
    EXPECT_TRUE(manager->Submit(FrozenLakeRequest(2)).ok());
  }
  EXPECT_EQ(IntegrityCheck(dir), "ok");
  // Reopened with room, the job is at its last commit. Whether its failure was stored depends
  // on whether that small write still fitted: if it did, the job stays failed and serves the
  // committed policy; if not, the store still says running and the job resumes, ending with an
  // uninterrupted run's policy.
  auto manager = *JobManager::Open(dir, {});
  const JobView reopened = *manager->GetJob(id);
  EXPECT_EQ(reopened.iterations, failed.iterations);
  if (reopened.state == JobState::kFailed) {
    auto policy = manager->GetPolicy(id, PolicyWhich::kNew);
    ASSERT_TRUE(policy.ok()) << policy.status();
    EXPECT_EQ(policy->second, failed.iterations);
  } else {
    ThreadWorker worker(manager.get());
    const JobView done = WaitFinal(*manager, id);
    ASSERT_EQ(done.state, JobState::kDone) << done.message;
    auto [policy, iterations] = *manager->GetPolicy(id, PolicyWhich::kTrain);
    ExpectBitIdentical(policy, InProcessPolicy(FrozenLakeRequest(400)));
  }
}

// Sets or clears a file's immutable attribute (chattr +i). Writes to an immutable file fail
// with EPERM, for root too and through descriptors already open: the one way to make a state
// directory unwritable under a running process without mounting. False where the file system
// or the process's capabilities (CAP_LINUX_IMMUTABLE) do not allow it.
bool SetImmutable(const std::filesystem::path& path, bool on) {
  const int fd = open(path.c_str(), O_RDONLY | O_NONBLOCK);
  if (fd < 0) return false;
  int flags = 0;
  bool ok = ioctl(fd, FS_IOC_GETFLAGS, &flags) == 0;
  if (ok) {
    flags = on ? (flags | FS_IMMUTABLE_FL) : (flags & ~FS_IMMUTABLE_FL);
    ok = ioctl(fd, FS_IOC_SETFLAGS, &flags) == 0;
  }
  close(fd);
  return ok;
}

// The state directory turns unwritable mid-job (its files immutable): the job that cannot
// commit fails with the store's error, a new submission is refused with it and leaves nothing,
// the manager keeps answering, and the database stays intact. Writable again and reopened, the
// job resumes from its last commit and ends with an uninterrupted run's policy.
TEST(JobManagerTest, StateDirBecomingUnwritableFailsTheJobAndKeepsTheDatabaseIntact) {
  const std::string dir = FreshDir("unwritable");
  const std::filesystem::path db = std::filesystem::path(dir) / "erpo.db";
  // Not the -shm file: SQLite maps it shared, and the kernel answers a write to a mapping of
  // an immutable file with SIGBUS (docs/RELIABILITY.md).
  const std::vector<std::filesystem::path> paths = {db, db.string() + "-wal", dir};
  struct Writable {  // on every way out, so the directory can be removed
    const std::vector<std::filesystem::path>& paths;
    ~Writable() {
      for (const auto& p : paths) SetImmutable(p, false);
    }
  } writable{paths};
  std::string id;
  JobView failed;
  {
    auto manager = *JobManager::Open(dir, {});
    id = *manager->Submit(FrozenLakeRequest(400));
    ThreadWorker worker(manager.get());
    ASSERT_TRUE(manager->Watch(id, 3, absl::Seconds(20)).ok());
    if (!SetImmutable(db, true)) GTEST_SKIP() << "cannot make files immutable here (needs CAP_LINUX_IMMUTABLE on ext4 or similar)";
    for (const auto& p : paths) ASSERT_TRUE(SetImmutable(p, true)) << p;
    failed = WaitFinal(*manager, id);
    EXPECT_EQ(failed.state, JobState::kFailed);
    EXPECT_THAT(failed.message, HasSubstr("CommitIteration"));  // the first error, not only the last
    EXPECT_LT(failed.iterations, 400);
    auto refused = manager->Submit(FrozenLakeRequest(2));
    ASSERT_FALSE(refused.ok());
    EXPECT_THAT(refused.status().message(), HasSubstr("JobStore"));
    auto listed = manager->ListJobs();
    ASSERT_TRUE(listed.ok()) << listed.status();
    EXPECT_EQ(listed->jobs.size(), 1u);
    EXPECT_EQ(manager->GetJob(id)->state, JobState::kFailed);
    worker.Stop();
    for (const auto& p : paths) ASSERT_TRUE(SetImmutable(p, false)) << p;
  }
  EXPECT_EQ(IntegrityCheck(dir), "ok");
  auto manager = *JobManager::Open(dir, {});
  const JobView reopened = *manager->GetJob(id);
  EXPECT_EQ(reopened.iterations, failed.iterations);
  EXPECT_EQ(reopened.state, JobState::kRunning) << "its failure could not have been stored";
  ThreadWorker worker(manager.get());
  const JobView done = WaitFinal(*manager, id);
  ASSERT_EQ(done.state, JobState::kDone) << done.message;
  auto [policy, iterations] = *manager->GetPolicy(id, PolicyWhich::kTrain);
  ExpectBitIdentical(policy, InProcessPolicy(FrozenLakeRequest(400)));
}

// With snapshots only at the end, a restart replays every committed iteration from the start:
// the replay must reproduce them (it is checked) and the job end as if never interrupted.
TEST(JobManagerTest, ResumeReplaysIterationsCommittedWithoutASnapshot) {
  const std::string dir = FreshDir("replay");
  ManagerOptions options;
  options.snapshot_every_iteration_bytes = 0;
  options.snapshot_interval = absl::Hours(1);
  const JobRequest request = FrozenLakeRequest(30);
  std::string id;
  {
    auto manager = *JobManager::Open(dir, options);
    id = *manager->Submit(request);
    ThreadWorker worker(manager.get());
    ASSERT_TRUE(manager->Watch(id, 8, absl::Seconds(20)).ok());
    worker.Stop();
  }
  auto manager = *JobManager::Open(dir, options);
  const int64_t committed = manager->GetJob(id)->iterations;
  EXPECT_GE(committed, 8);
  ThreadWorker worker(manager.get());
  const JobView done = WaitFinal(*manager, id);
  EXPECT_EQ(done.state, JobState::kDone) << done.message;
  EXPECT_EQ(done.iterations, 30);
  auto [policy, iterations] = *manager->GetPolicy(id, PolicyWhich::kTrain);
  ExpectBitIdentical(policy, InProcessPolicy(request));
}

}  // namespace
}  // namespace erpo::server
