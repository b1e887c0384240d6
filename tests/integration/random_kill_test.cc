// DESIGN.md "Contracts: Failure" under many faults at once: workers SIGKILLed at random moments
// (right after a job starts, while its first leases and policy are on the way; in the middle
// of iterations, with leases outstanding and results streaming) across several concurrent
// jobs, some submitted while the kills go on; every killed worker is replaced by a new one.
// Every job must end done with the policy `erpo run` computes in process, bit for bit.
//
// The schedule (when jobs are submitted, when which worker dies, how long its replacement
// takes) is a function of a seed: $ERPO_FAULT_SEED, or a fixed default. The seed is printed
// with every failure, so a failing schedule can be run again; the moments a kill lands on
// still depend on the machine's speed, which is the point.
#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "erpo/v1/worker.grpc.pb.h"
#include "gtest/gtest.h"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

constexpr uint64_t kDefaultSeed = 20261213;

uint64_t ScheduleSeed() {
  const char* text = std::getenv("ERPO_FAULT_SEED");
  uint64_t seed = 0;
  if (text != nullptr && absl::SimpleAtoi(text, &seed)) return seed;
  return kDefaultSeed;
}

// Five small catalogue jobs of a few hundred iterations: a few seconds each with five sharing
// three single-thread workers on two cores, so every one of them is hit by several kills.
// Small shards make many leases per iteration, so a kill nearly always finds some outstanding.
std::vector<JobParams> Jobs() {
  auto job = [](const char* env, const char* base, int iterations, uint64_t seed) {
    JobParams j;
    j.env = env;
    j.base = base;
    j.params = {{"max_iterations", std::to_string(iterations)}, {"shard_size", "25"}};
    j.seed = seed;
    return j;
  };
  return {job("frozenlake/level1", "frozenlake/base", 1000, 3),
          job("frozenlake/level3", "frozenlake/base", 1000, 5),
          job("taxi/level1", "taxi/base", 800, 7),
          job("cliffwalking/level2", "cliffwalking/base", 800, 9),
          job("frozenlake/level2", "frozenlake/base", 1000, 11)};
}

// What happens when, in milliseconds from the start. Worker and delay choices are raw draws,
// reduced against the live workers when the event runs.
struct FaultSchedule {
  struct Submission {
    int64_t at_ms = 0;
    size_t job = 0;
    std::optional<int64_t> kill_after_ms;  // a kill aimed at the job's first leases and policy
    uint64_t victim = 0;
  };
  struct Kill {
    int64_t at_ms = 0;
    uint64_t victim = 0;
    int64_t replace_after_ms = 0;  // the replacement worker starts this long after the kill
  };
  std::vector<Submission> submissions;
  std::vector<Kill> kills;  // run only while some job is unfinished
};

FaultSchedule MakeSchedule(uint64_t seed, size_t jobs) {
  // mt19937_64's output sequence is fixed by the standard; the draws are reduced by hand, not
  // through <random>'s distributions (whose results differ between standard libraries).
  std::mt19937_64 rng(seed);
  auto uniform = [&rng](int64_t lo, int64_t hi) {
    return lo + static_cast<int64_t>(rng() % static_cast<uint64_t>(hi - lo + 1));
  };
  FaultSchedule schedule;
  // Two jobs at once, the others while the kills are going on.
  for (size_t j = 0; j < jobs; ++j) {
    FaultSchedule::Submission s;
    s.job = j;
    s.at_ms = j < 2 ? 0 : uniform(500, 6000);
    if (j >= 2 || uniform(0, 1) == 1) s.kill_after_ms = uniform(0, 30);
    s.victim = rng();
    schedule.submissions.push_back(s);
  }
  std::sort(schedule.submissions.begin(), schedule.submissions.end(),
            [](const auto& a, const auto& b) { return a.at_ms < b.at_ms; });
  // Mid-iteration kills every 0.3 to 1.2 s, for longer than the jobs can last.
  int64_t at = 0;
  for (int i = 0; i < 200; ++i) {
    at += uniform(300, 1200);
    schedule.kills.push_back({at, rng(), uniform(0, 400)});
  }
  return schedule;
}

TEST(IntegrationFailure, RandomWorkerKillsAcrossConcurrentJobs) {
  const uint64_t seed = ScheduleSeed();
  SCOPED_TRACE(testing::Message() << "fault schedule seed " << seed
                                  << " (run again with ERPO_FAULT_SEED=" << seed << ")");
  const std::vector<JobParams> jobs = Jobs();
  const FaultSchedule schedule = MakeSchedule(seed, jobs.size());
  constexpr int kWorkers = 3;
  constexpr absl::Duration kTimeout = absl::Seconds(90);

  Cluster cluster;
  // SIGKILL closes the worker's connection, so its leases are offered again at once; the 1 s
  // deadline covers a kill the coordinator notices late.
  IT_ASSERT_OK(cluster.StartCoordinator(/*lease_timeout_seconds=*/1.0));
  std::vector<Policy> expected(jobs.size());
  for (size_t j = 0; j < jobs.size(); ++j) {
    IT_ASSERT_OK_AND_ASSIGN(expected[j], RunInProcess(jobs[j], cluster.dir()));
  }
  IT_ASSERT_OK(cluster.AddWorkers(kWorkers));
  std::vector<size_t> live;  // indices into the cluster's workers
  for (size_t i = 0; i < cluster.worker_count(); ++i) live.push_back(i);

  std::vector<std::string> ids(jobs.size());
  std::vector<bool> final_state(jobs.size(), false);
  struct PendingKill {
    int64_t at_ms;
    uint64_t victim;
    int64_t replace_after_ms;
  };
  std::vector<PendingKill> aimed;     // kills that follow a submission
  std::vector<int64_t> replacements;  // when to start a worker, ms
  int kills_mid_job = 0;
  int aimed_kills = 0;
  std::string log;

  auto kill_one = [&](uint64_t victim, int64_t now_ms, int64_t replace_after_ms, const char* why) {
    if (live.empty()) return false;
    const size_t pick = victim % live.size();
    const size_t index = live[pick];
    cluster.worker(index).Signal(SIGKILL);
    EXPECT_TRUE(cluster.worker(index).WaitForExit(absl::Seconds(10)).has_value());
    live.erase(live.begin() + static_cast<std::ptrdiff_t>(pick));
    replacements.push_back(now_ms + replace_after_ms);
    absl::StrAppend(&log, "  ", now_ms, " ms: killed worker ", index, " (", why, ")\n");
    return true;
  };

  const absl::Time start = absl::Now();
  const absl::Time deadline = start + kTimeout;
  size_t next_submission = 0;
  size_t next_kill = 0;
  absl::Time next_poll = start;
  for (;;) {
    ASSERT_LT(absl::Now(), deadline) << "jobs not final after " << kTimeout << "; schedule:\n"
                                     << log;
    const int64_t now_ms = absl::ToInt64Milliseconds(absl::Now() - start);
    // 1. Submissions due, each perhaps followed closely by a kill.
    while (next_submission < schedule.submissions.size() &&
           schedule.submissions[next_submission].at_ms <= now_ms) {
      const FaultSchedule::Submission& s = schedule.submissions[next_submission++];
      IT_ASSERT_OK_AND_ASSIGN(ids[s.job], SubmitJob(cluster.stub(), jobs[s.job].ToSpec()));
      absl::StrAppend(&log, "  ", now_ms, " ms: submitted ", jobs[s.job].env, " as ", ids[s.job],
                      "\n");
      if (s.kill_after_ms) aimed.push_back({now_ms + *s.kill_after_ms, s.victim, 0});
    }
    // 2. Kills due: those aimed at a job's start, then the mid-iteration ones.
    for (auto it = aimed.begin(); it != aimed.end();) {
      if (it->at_ms > now_ms) {
        ++it;
        continue;
      }
      if (kill_one(it->victim, now_ms, it->replace_after_ms, "just after a submission"))
        ++aimed_kills;
      it = aimed.erase(it);
    }
    const bool all_submitted = next_submission == schedule.submissions.size();
    const bool all_final = all_submitted && std::all_of(final_state.begin(), final_state.end(),
                                                        [](bool f) { return f; });
    if (all_final) break;
    while (next_kill < schedule.kills.size() && schedule.kills[next_kill].at_ms <= now_ms) {
      const FaultSchedule::Kill& k = schedule.kills[next_kill++];
      if (kill_one(k.victim, now_ms, k.replace_after_ms, "mid-iteration")) ++kills_mid_job;
    }
    // 3. Replacements due.
    for (auto it = replacements.begin(); it != replacements.end();) {
      if (*it > now_ms) {
        ++it;
        continue;
      }
      IT_ASSERT_OK(cluster.AddWorkers(1));
      live.push_back(cluster.worker_count() - 1);
      it = replacements.erase(it);
    }
    // 4. Which jobs are final (every 50 ms).
    if (absl::Now() >= next_poll) {
      next_poll = absl::Now() + absl::Milliseconds(50);
      for (size_t j = 0; j < jobs.size(); ++j) {
        if (ids[j].empty() || final_state[j]) continue;
        IT_ASSERT_OK_AND_ASSIGN(const v1::Job job, GetJob(cluster.stub(), ids[j]));
        final_state[j] = job.state() == v1::JOB_STATE_DONE || job.state() == v1::JOB_STATE_FAILED ||
                         job.state() == v1::JOB_STATE_CANCELLED;
        if (final_state[j]) {
          absl::StrAppend(&log, "  ", now_ms, " ms: ", ids[j], " final after ", job.iterations(),
                          " iterations\n");
        }
      }
    }
    absl::SleepFor(absl::Milliseconds(2));
  }
  const int64_t elapsed_ms = absl::ToInt64Milliseconds(absl::Now() - start);
  std::cerr << "[random kills] seed " << seed << ": " << aimed_kills
            << " kills just after a submission, " << kills_mid_job
            << " mid-iteration, jobs done after " << elapsed_ms << " ms\n";

  for (size_t j = 0; j < jobs.size(); ++j) {
    SCOPED_TRACE(testing::Message() << jobs[j].env << " (" << ids[j] << ")");
    IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, GetJob(cluster.stub(), ids[j]));
    EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message() << "\nschedule:\n" << log;
    IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), ids[j]));
    EXPECT_EQ(policy.iteration, done.iterations());
    EXPECT_EQ(DifferingEntries(policy, expected[j]), 0)
        << "the job's policy is not bit-identical to erpo run's; schedule:\n"
        << log;
  }
  // The schedule really disturbed the jobs: kills landed while they ran, and the coordinator
  // offered the dead workers' leases again (ListJobs carries its counters).
  EXPECT_GE(kills_mid_job + aimed_kills, 5) << log;
  grpc::ClientContext context;
  v1::ListJobsResponse list;
  IT_ASSERT_OK(FromGrpc(cluster.stub().ListJobs(&context, v1::ListJobsRequest(), &list)));
  EXPECT_GT(list.counters().leases_reoffered(), 0)
      << "no lease was offered again: the kills found no work";
  EXPECT_EQ(list.counters().results_rejected(), 0);
  std::cerr << log << "[random kills] counters: " << list.counters().leases_offered()
            << " leases offered, " << list.counters().leases_reoffered() << " re-offered, "
            << list.counters().leases_duplicated() << " duplicated, "
            << list.counters().results_stale() << " results stale\n";
}

// Found by the soak (tests/soak/, 32 jobs on 4 workers, 23 of 2301 jobs off): a worker that had
// forgotten a job (it keeps 16) and was then sent the rows changed since a version it no longer
// had stored a table of just those rows, zeros elsewhere, as the new version. Once pi_old was
// resent, a lease served between that and the resent pi_new sampled the wrong policy, and the
// coordinator accepted its result. A fake coordinator sends a real worker exactly that: pi_old,
// changes to version 5 from version 4 (which it never had), and a lease at version 5. The lease
// must fail (so the coordinator resends whole tables), not come back with a result.
class FakeCoordinator final : public v1::WorkerService::Service {
 public:
  grpc::Status Connect(
      grpc::ServerContext* /*context*/,
      grpc::ServerReaderWriter<v1::CoordinatorMessage, v1::WorkerMessage>* stream) override {
    if (connections_.fetch_add(1) > 0) return grpc::Status::OK;  // the scenario runs once
    v1::WorkerMessage hello;
    if (!stream->Read(&hello) || !hello.has_hello()) return grpc::Status::OK;
    constexpr int kStates = 64;
    constexpr int kActions = 4;
    v1::CoordinatorMessage old_rows;
    v1::PolicyRows* rows = old_rows.mutable_policy_rows();
    rows->set_job_id("job-regression");
    rows->set_kind(v1::POLICY_KIND_OLD);
    rows->set_version(0);
    rows->set_from_version(-1);
    rows->set_states(kStates);
    rows->set_actions(kActions);
    for (int s = 0; s < kStates; ++s) {
      rows->add_rows(s);
      for (int a = 0; a < kActions; ++a) rows->add_probabilities(0.25);
    }
    rows->set_last(true);
    v1::CoordinatorMessage delta;
    rows = delta.mutable_policy_rows();
    rows->set_job_id("job-regression");
    rows->set_kind(v1::POLICY_KIND_NEW);
    rows->set_version(5);
    rows->set_from_version(4);  // never sent
    rows->set_states(kStates);
    rows->set_actions(kActions);
    rows->add_rows(0);
    for (int a = 0; a < kActions; ++a) rows->add_probabilities(0.25);
    rows->set_last(true);
    v1::CoordinatorMessage lease_message;
    v1::Lease* lease = lease_message.mutable_lease();
    lease->set_lease_id(7);
    lease->set_job_id("job-regression");
    lease->mutable_env()->set_catalogue_name("frozenlake/level1");
    lease->set_iteration(5);
    lease->set_first_episode(0);
    lease->set_count(10);
    lease->set_seed(1);
    lease->set_w(0.5);
    lease->set_policy_version(5);
    lease->set_fitness_mode(v1::FITNESS_MODE_EPISODE_RETURN);
    lease->set_gamma(1.0);
    lease->set_deadline_ms(10000);
    if (!stream->Write(old_rows) || !stream->Write(delta) || !stream->Write(lease_message))
      return grpc::Status::OK;
    v1::WorkerMessage reply;
    while (stream->Read(&reply)) {
      if (reply.has_result() || reply.has_lease_failed()) {
        {
          std::lock_guard lock(mu_);
          answer_ =
              reply.has_result() ? "a result" : "lease failed: " + reply.lease_failed().message();
        }
        answered_.notify_all();
        return grpc::Status::OK;
      }
    }
    return grpc::Status::OK;
  }

  // What the worker answered to the lease; empty until it did.
  std::string Answer(absl::Duration timeout) {
    std::unique_lock lock(mu_);
    answered_.wait_for(lock, absl::ToChronoMilliseconds(timeout), [this] { return !answer_.empty(); });
    return answer_;
  }

 private:
  std::atomic<int> connections_{0};
  std::mutex mu_;
  std::condition_variable answered_;
  std::string answer_;  // guarded by mu_
};

TEST(IntegrationWorker, ChangesToAVersionTheWorkerLacksFailTheLease) {
  Cluster cluster;  // for its directory: no coordinator, the fake one takes the worker
  FakeCoordinator fake;
  int port = 0;
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&fake);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  ASSERT_NE(server, nullptr);
  ASSERT_GT(port, 0);
  ChildProcess::Options options;
  options.argv = {
      WorkerBinary(), "--coordinator",    absl::StrCat("127.0.0.1:", port), "--threads", "1",
      "--name",       "regression-worker"};
  options.log_path = cluster.dir() + "/worker.log";
  IT_ASSERT_OK_AND_ASSIGN(std::unique_ptr<ChildProcess> worker, ChildProcess::Start(options));
  const std::string answer = fake.Answer(absl::Seconds(30));
  EXPECT_NE(answer.find("lease failed"), std::string::npos)
      << "the worker answered " << (answer.empty() ? "nothing" : answer)
      << ": it sampled a version it was never sent whole";
  worker.reset();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
}

}  // namespace
}  // namespace erpo::integration
