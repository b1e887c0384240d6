// DESIGN.md "Contracts: Failure" and "Durability" on a real cluster: workers that join late,
// die (SIGKILL) or drain (SIGTERM) mid-job, a cancelled job, and a coordinator killed and
// restarted on its state directory. Each disturbed job must end with the policy of the
// undisturbed run, bit for bit.
#include <sys/syscall.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <optional>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

constexpr absl::Duration kJobTimeout = absl::Seconds(60);

constexpr int64_t kLongJobIterations = 600;

// About a second of work on two workers: long enough to disturb it part-way.
JobParams LongJob() {
  JobParams job;
  job.env = "frozenlake/level3";
  job.base = "frozenlake/base";
  job.params = {{"max_iterations", std::to_string(kLongJobIterations)}, {"shard_size", "25"}};
  job.seed = 5;
  return job;
}

// LongJob with model fitness: workers send transition counts, the coordinator keeps the model
// in the job's snapshot.
JobParams ModelJob() {
  JobParams job = LongJob();
  job.params["fitness_mode"] = "model";
  job.params["model_prior"] = "2";
  job.params["batch_size"] = "50";
  job.params["kappa"] = "0.01";
  job.params["shard_size"] = "7";
  job.params["patience"] = "10000";  // runs all kLongJobIterations
  return job;
}

JobParams ShortJob() {
  JobParams job;
  job.env = "frozenlake/level1";
  job.base = "frozenlake/base";
  job.params = {{"max_iterations", "10"}};
  job.seed = 11;
  return job;
}

// The committed event of `iteration`, read through WatchJob.
absl::StatusOr<v1::IterationEvent> IterationEventAt(v1::ErpoService::Stub& stub, const std::string& id,
                                                    int64_t iteration) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::WatchJobRequest request;
  request.set_job_id(id);
  request.set_from_iteration(iteration);
  auto reader = stub.WatchJob(&context, request);
  v1::JobEvent event;
  const bool got = reader->Read(&event);
  context.TryCancel();
  reader->Finish();
  if (!got || !event.has_iteration()) return absl::NotFoundError("no iteration event");
  return event.iteration();
}

TEST(IntegrationFailure, JobWaitsForItsFirstWorker) {
  const JobParams job = ShortJob();
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  absl::SleepFor(absl::Milliseconds(700));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job waiting, GetJob(cluster.stub(), id));
  EXPECT_EQ(waiting.state(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(waiting.iterations(), 0);

  IT_ASSERT_OK(cluster.AddWorkers(1));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, kJobTimeout));
  EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  EXPECT_EQ(done.iterations(), 10);
  IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), id));
  IT_ASSERT_OK_AND_ASSIGN(const Policy in_process, RunInProcess(job, cluster.dir()));
  EXPECT_EQ(DifferingEntries(policy, in_process), 0);
}

// Runs LongJob undisturbed and then again, sending `signal` to worker 0 once `kill_after`
// iterations are committed; both must give the same policy.
void DisturbedRunMatches(int signal, const JobParams& job = LongJob()) {
  constexpr int64_t kKillAfter = 30;
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator(/*lease_timeout_seconds=*/1.0));
  IT_ASSERT_OK(cluster.AddWorkers(2));
  IT_ASSERT_OK_AND_ASSIGN(const std::string undisturbed_id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job undisturbed, WaitForFinal(cluster.stub(), undisturbed_id, kJobTimeout));
  ASSERT_EQ(undisturbed.state(), v1::JOB_STATE_DONE) << undisturbed.message();
  IT_ASSERT_OK_AND_ASSIGN(const Policy expected, FetchPolicy(cluster.stub(), undisturbed_id));

  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job before, WaitForIterations(cluster.stub(), id, kKillAfter, kJobTimeout));
  ASSERT_EQ(before.state(), v1::JOB_STATE_RUNNING) << "the job ended before the worker could be disturbed";
  cluster.worker(0).Signal(signal);
  const std::optional<int> exit_code = cluster.worker(0).WaitForExit(absl::Seconds(20));
  ASSERT_TRUE(exit_code.has_value()) << "worker 0 did not exit after signal " << signal;
  if (signal == SIGTERM) {
    EXPECT_EQ(*exit_code, 0) << "a draining worker should exit cleanly";
  } else {
    EXPECT_EQ(*exit_code, 128 + signal);
  }
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job after_kill, GetJob(cluster.stub(), id));
  EXPECT_EQ(after_kill.state(), v1::JOB_STATE_RUNNING);

  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, kJobTimeout));
  EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  EXPECT_EQ(done.iterations(), undisturbed.iterations());
  EXPECT_EQ(done.total_env_steps(), undisturbed.total_env_steps());
  IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(DifferingEntries(policy, expected), 0) << "the disturbed job's policy differs";
}

TEST(IntegrationFailure, WorkerKilledMidJobSamePolicy) { DisturbedRunMatches(SIGKILL); }

TEST(IntegrationFailure, WorkerDrainedMidJobSamePolicy) { DisturbedRunMatches(SIGTERM); }

TEST(IntegrationFailure, WorkerKilledMidModelFitnessJobSamePolicy) { DisturbedRunMatches(SIGKILL, ModelJob()); }

// A slow worker (erpo-worker --slow: every result held 1 s) beside a fast one, with lease
// deadlines far off (60 s): each iteration would wait a second or more for the slow worker's
// shards, 40 s for the job; the fast worker takes second copies of them instead.
TEST(IntegrationFailure, SlowWorkerDoesNotStallTheJob) {
  JobParams job = LongJob();
  job.params["max_iterations"] = "40";
  // Eight shards an iteration (the default batch of 50 makes two): enough for the fast worker
  // to finish its own and copy the slow one's within the iteration, however loaded the machine.
  job.params["batch_size"] = "200";
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const Policy expected, RunInProcess(job, cluster.dir()));
  IT_ASSERT_OK(cluster.AddWorkers(1, 1, {"--slow", "1000"}));
  IT_ASSERT_OK(cluster.AddWorkers(1));
  // Both in from the first iteration: a job of 40 short iterations can end before a worker
  // that starts late (under a loaded suite) takes any shard, and nothing would be duplicated.
  IT_ASSERT_OK(cluster.WaitForWorkers(2, absl::Seconds(30)));
  const absl::Time start = absl::Now();
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, kJobTimeout));
  const absl::Duration took = absl::Now() - start;
  EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  EXPECT_EQ(done.iterations(), 40);
  EXPECT_LT(took, absl::Seconds(20)) << "the job waited for the slow worker";
  grpc::ClientContext context;
  v1::ListJobsResponse list;
  IT_ASSERT_OK(FromGrpc(cluster.stub().ListJobs(&context, v1::ListJobsRequest(), &list)));
  EXPECT_GT(list.counters().leases_duplicated(), 0);
  IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(DifferingEntries(policy, expected), 0) << "the policy differs from an undisturbed run";
}

// A worker that stops answering (SIGSTOP) but whose connection stays open: its leases must be
// offered again once the 1 s lease deadline passes; when it wakes, its late results are stale.
// (This test found that a silent worker kept being handed the shards offered again.)
TEST(IntegrationFailure, WorkerFrozenMidJobLeasesReoffered) {
  const JobParams job = LongJob();
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator(/*lease_timeout_seconds=*/1.0));
  IT_ASSERT_OK_AND_ASSIGN(const Policy expected, RunInProcess(job, cluster.dir()));
  IT_ASSERT_OK(cluster.AddWorkers(2));
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job before, WaitForIterations(cluster.stub(), id, 30, kJobTimeout));
  ASSERT_EQ(before.state(), v1::JOB_STATE_RUNNING);
  cluster.worker(0).Signal(SIGSTOP);
  // Progress continues on the other worker within a few lease deadlines.
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job progressed,
                          WaitForIterations(cluster.stub(), id, before.iterations() + 20, absl::Seconds(15)));
  cluster.worker(0).Signal(SIGCONT);
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, kJobTimeout));
  EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(DifferingEntries(policy, expected), 0);
  EXPECT_TRUE(cluster.worker(0).Running()) << "the woken worker should carry on";
}

TEST(IntegrationFailure, CancelWithoutWorkersEndsTheJob) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), ShortJob().ToSpec()));
  absl::SleepFor(absl::Milliseconds(200));
  grpc::ClientContext context;
  v1::CancelJobRequest request;
  request.set_job_id(id);
  v1::CancelJobResponse response;
  IT_ASSERT_OK(FromGrpc(cluster.stub().CancelJob(&context, request, &response)));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job cancelled, WaitForFinal(cluster.stub(), id, absl::Seconds(10)));
  EXPECT_EQ(cancelled.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(cancelled.iterations(), 0);
  // No iteration committed: either pi_train at iteration 0 or FAILED_PRECONDITION (jobs.proto).
  const auto policy = FetchPolicy(cluster.stub(), id);
  if (policy.ok()) {
    EXPECT_EQ(policy->iteration, 0);
  } else {
    EXPECT_EQ(policy.status().code(), absl::StatusCode::kFailedPrecondition) << policy.status();
  }
  // A late worker gets no lease of the cancelled job and the coordinator stays healthy.
  IT_ASSERT_OK(cluster.AddWorkers(1));
  IT_ASSERT_OK_AND_ASSIGN(const std::string next, SubmitJob(cluster.stub(), ShortJob().ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job next_done, WaitForFinal(cluster.stub(), next, kJobTimeout));
  EXPECT_EQ(next_done.state(), v1::JOB_STATE_DONE);
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job still, GetJob(cluster.stub(), id));
  EXPECT_EQ(still.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(still.iterations(), 0);
}

TEST(IntegrationFailure, CancelledJobKeepsItsCommittedPolicy) {
  JobParams job = ShortJob();
  job.params["max_iterations"] = "1000000";
  job.params["patience"] = "10000";  // the maximum: it does not stop by itself
  job.params["guard"] = "0";  // the prefix run below returns pi_train, as a cancelled job does
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK(cluster.AddWorkers(1));
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job running, WaitForIterations(cluster.stub(), id, 5, kJobTimeout));
  ASSERT_EQ(running.state(), v1::JOB_STATE_RUNNING);

  const CommandResult cancel = RunCli({"--coordinator", cluster.coordinator().address(), "cancel", id}, cluster.dir());
  EXPECT_EQ(cancel.exit_code, 0) << cancel.err;
  EXPECT_NE(cancel.out.find(id), std::string::npos) << cancel.out;

  IT_ASSERT_OK_AND_ASSIGN(const v1::Job cancelled, WaitForFinal(cluster.stub(), id, absl::Seconds(10)));
  EXPECT_EQ(cancelled.state(), v1::JOB_STATE_CANCELLED) << cancelled.message();
  EXPECT_GE(cancelled.iterations(), 5);
  absl::SleepFor(absl::Milliseconds(300));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job later, GetJob(cluster.stub(), id));
  EXPECT_EQ(later.iterations(), cancelled.iterations()) << "a cancelled job kept committing";
  EXPECT_EQ(later.state(), v1::JOB_STATE_CANCELLED);

  IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(policy.iteration, cancelled.iterations());
  ASSERT_EQ(policy.states, 64);
  for (int s = 0; s < policy.states; ++s) {
    double sum = 0;
    for (int a = 0; a < policy.actions; ++a) sum += policy.probabilities[static_cast<size_t>(s * policy.actions + a)];
    EXPECT_NEAR(sum, 1.0, 1e-9) << "row " << s;
  }
  // The committed policy is the one a job stopped at that iteration would have.
  JobParams prefix = job;
  prefix.params["max_iterations"] = std::to_string(cancelled.iterations());
  IT_ASSERT_OK_AND_ASSIGN(const Policy in_process, RunInProcess(prefix, cluster.dir()));
  EXPECT_EQ(DifferingEntries(policy, in_process), 0);

  // The worker is free again: a new job still runs.
  IT_ASSERT_OK_AND_ASSIGN(const std::string next, SubmitJob(cluster.stub(), ShortJob().ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job next_done, WaitForFinal(cluster.stub(), next, kJobTimeout));
  EXPECT_EQ(next_done.state(), v1::JOB_STATE_DONE);
}

void RestartResumes(int signal, const JobParams& job = LongJob()) {
  constexpr int64_t kKillAfter = 40;
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const Policy expected, RunInProcess(job, cluster.dir()));
  IT_ASSERT_OK(cluster.AddWorkers(2));

  // A finished job, then the long one.
  IT_ASSERT_OK_AND_ASSIGN(const std::string short_id, SubmitJob(cluster.stub(), ShortJob().ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job short_done, WaitForFinal(cluster.stub(), short_id, kJobTimeout));
  ASSERT_EQ(short_done.state(), v1::JOB_STATE_DONE);
  IT_ASSERT_OK_AND_ASSIGN(const Policy short_policy, FetchPolicy(cluster.stub(), short_id));
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job before, WaitForIterations(cluster.stub(), id, kKillAfter, kJobTimeout));
  ASSERT_EQ(before.state(), v1::JOB_STATE_RUNNING) << "the job ended before the coordinator was killed";
  const std::string old_address = cluster.coordinator().address();
  const int64_t probe = before.iterations() - 1;
  IT_ASSERT_OK_AND_ASSIGN(const v1::IterationEvent event_before, IterationEventAt(cluster.stub(), id, probe));
  EXPECT_EQ(event_before.iteration(), probe);

  if (signal == SIGTERM) {
    cluster.coordinator().process().Signal(SIGTERM);
    const std::optional<int> code = cluster.coordinator().process().WaitForExit(absl::Seconds(15));
    ASSERT_TRUE(code.has_value()) << "the coordinator did not exit within 15 s of SIGTERM";
    EXPECT_EQ(*code, 0);
  }
  cluster.StopCoordinator(SIGKILL);
  cluster.KillWorkers();
  IT_ASSERT_OK(cluster.StartCoordinator());
  EXPECT_NE(cluster.coordinator().address(), old_address) << "expected a new ephemeral port";

  // Before any worker is back: every acknowledged job is listed, the long one where it was.
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job resumed, GetJob(cluster.stub(), id));
  EXPECT_EQ(resumed.state(), v1::JOB_STATE_RUNNING);
  EXPECT_GE(resumed.iterations(), before.iterations()) << "committed iterations were lost";
  {
    grpc::ClientContext context;
    v1::ListJobsResponse list;
    IT_ASSERT_OK(FromGrpc(cluster.stub().ListJobs(&context, v1::ListJobsRequest(), &list)));
    std::vector<std::string> listed;
    for (const v1::Job& j : list.jobs()) listed.push_back(j.job_id());
    EXPECT_EQ(listed, (std::vector<std::string>{short_id, id})) << "ListJobs after the restart (oldest first)";
  }
  // The committed per-iteration statistics survived too.
  IT_ASSERT_OK_AND_ASSIGN(const v1::IterationEvent event_after, IterationEventAt(cluster.stub(), id, probe));
  EXPECT_EQ(event_after.iteration(), probe);
  EXPECT_EQ(event_after.w(), event_before.w());
  EXPECT_EQ(event_after.mean_return(), event_before.mean_return());
  EXPECT_EQ(event_after.env_steps(), event_before.env_steps());
  EXPECT_EQ(event_after.total_env_steps(), event_before.total_env_steps());
  EXPECT_EQ(event_after.states_updated(), event_before.states_updated());
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job short_after, GetJob(cluster.stub(), short_id));
  EXPECT_EQ(short_after.state(), v1::JOB_STATE_DONE);
  IT_ASSERT_OK_AND_ASSIGN(const Policy short_policy_after, FetchPolicy(cluster.stub(), short_id));
  EXPECT_EQ(DifferingEntries(short_policy_after, short_policy), 0) << "a finished job's policy changed";

  IT_ASSERT_OK(cluster.AddWorkers(2));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, kJobTimeout));
  EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  EXPECT_EQ(done.iterations(), kLongJobIterations);
  IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(DifferingEntries(policy, expected), 0) << "the resumed job's policy differs from an undisturbed run";
}

TEST(IntegrationRestart, CoordinatorKilledAndRestartedResumesJob) { RestartResumes(SIGKILL); }

TEST(IntegrationRestart, CoordinatorTerminatedAndRestartedResumesJob) { RestartResumes(SIGTERM); }

TEST(IntegrationRestart, CoordinatorKilledAndRestartedResumesModelFitnessJob) { RestartResumes(SIGKILL, ModelJob()); }

// An online backup (erpo-coordinator --backup-to) taken mid-job, while the coordinator commits,
// restores: the coordinator started on it resumes the job from the backup's last iteration
// and ends with the policy erpo run computes. The backed-up coordinator went on undisturbed.
TEST(IntegrationRestart, OnlineBackupRestoresAJobThatResumesBitIdentical) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  const JobParams job = LongJob();
  IT_ASSERT_OK_AND_ASSIGN(const Policy expected, RunInProcess(job, cluster.dir()));
  IT_ASSERT_OK(cluster.AddWorkers(2));
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK(WaitForIterations(cluster.stub(), id, 40, kJobTimeout).status());

  const std::string backup = cluster.dir() + "/erpo-backup.db";
  auto back_up = [&](const std::string& log) {
    ChildProcess::Options options;
    options.argv = {CoordinatorBinary(), "--state-dir", cluster.state_dir(), "--backup-to", backup};
    options.log_path = log;
    auto child = ChildProcess::Start(options);
    EXPECT_TRUE(child.ok()) << child.status();
    const std::optional<int> code = child.ok() ? (*child)->WaitForExit(absl::Seconds(30)) : std::nullopt;
    std::ifstream in(log);
    return std::pair{code.value_or(-1), std::string(std::istreambuf_iterator<char>(in), {})};
  };
  const auto [code, said] = back_up(cluster.dir() + "/backup.log");
  ASSERT_EQ(code, 0) << said;
  EXPECT_NE(said.find("1 jobs, "), std::string::npos) << said;
  const auto [again, refused] = back_up(cluster.dir() + "/backup-again.log");
  EXPECT_EQ(again, 1) << refused;
  EXPECT_NE(refused.find("exists; a backup is written to a new file"), std::string::npos) << refused;

  IT_ASSERT_OK_AND_ASSIGN(const v1::Job finished, WaitForFinal(cluster.stub(), id, kJobTimeout));
  EXPECT_EQ(finished.state(), v1::JOB_STATE_DONE) << finished.message();
  IT_ASSERT_OK_AND_ASSIGN(const Policy live, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(DifferingEntries(live, expected), 0) << "the backup disturbed the running coordinator";

  // Restore: the coordinator stopped, the backup in place of erpo.db (and no WAL beside it).
  cluster.StopCoordinator(SIGKILL);
  cluster.KillWorkers();
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(cluster.state_dir() + "/erpo.db" + suffix);
  std::filesystem::copy_file(backup, cluster.state_dir() + "/erpo.db");
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job restored, GetJob(cluster.stub(), id));
  EXPECT_EQ(restored.state(), v1::JOB_STATE_RUNNING);
  EXPECT_GE(restored.iterations(), 40);
  EXPECT_LT(restored.iterations(), finished.iterations()) << "the backup holds the job as it was mid-way";
  IT_ASSERT_OK(cluster.AddWorkers(2));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job resumed, WaitForFinal(cluster.stub(), id, kJobTimeout));
  EXPECT_EQ(resumed.state(), v1::JOB_STATE_DONE) << resumed.message();
  EXPECT_EQ(resumed.iterations(), finished.iterations());
  IT_ASSERT_OK_AND_ASSIGN(const Policy served, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(DifferingEntries(served, expected), 0);
}

// `erpo watch` goes on across a coordinator restart on the same address: it says it lost the
// coordinator, reconnects, and prints every iteration exactly once, in order, to the end.
TEST(IntegrationRestart, WatchFollowsTheJobAcrossACoordinatorRestart) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  const std::string address = cluster.coordinator().address();
  IT_ASSERT_OK(cluster.AddWorkers(2));
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), LongJob().ToSpec()));
  ChildProcess::Options watch_options;
  watch_options.argv = {CliBinary(), "--coordinator", address, "watch", id, "--output", "json"};
  watch_options.stdout_path = cluster.dir() + "/watch.out";
  watch_options.log_path = cluster.dir() + "/watch.err";
  IT_ASSERT_OK_AND_ASSIGN(std::unique_ptr<ChildProcess> watch, ChildProcess::Start(watch_options));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job before, WaitForIterations(cluster.stub(), id, 60, kJobTimeout));
  ASSERT_EQ(before.state(), v1::JOB_STATE_RUNNING);
  cluster.StopCoordinator(SIGKILL);
  cluster.KillWorkers();
  absl::SleepFor(absl::Seconds(1));  // the watch sees the coordinator gone
  IT_ASSERT_OK(cluster.StartCoordinator(0, address));
  IT_ASSERT_OK(cluster.AddWorkers(2));
  const std::optional<int> exit_code = watch->WaitForExit(kJobTimeout);
  ASSERT_TRUE(exit_code.has_value()) << "erpo watch did not end with the job";
  EXPECT_EQ(*exit_code, 0);

  std::ifstream out(watch_options.stdout_path);
  std::vector<int64_t> iterations;
  std::string last;
  for (std::string line; std::getline(out, line);) {
    last = line;
    const std::string kKey = "\"iteration\":";
    const size_t at = line.find(kKey);
    if (line.find("\"type\":\"iteration\"") == std::string::npos || at == std::string::npos) continue;
    iterations.push_back(std::stoll(line.substr(at + kKey.size())));
  }
  ASSERT_EQ(static_cast<int64_t>(iterations.size()), kLongJobIterations);
  for (int64_t i = 0; i < kLongJobIterations; ++i) ASSERT_EQ(iterations[static_cast<size_t>(i)], i);
  EXPECT_NE(last.find("\"state\":\"done\""), std::string::npos) << last;
  std::ifstream err(watch_options.log_path);
  const std::string notices((std::istreambuf_iterator<char>(err)), std::istreambuf_iterator<char>());
  EXPECT_NE(notices.find("lost the coordinator"), std::string::npos) << notices;
  EXPECT_NE(notices.find("reconnected"), std::string::npos) << notices;
}

// Polls until one of the process's threads is blocked in a system call that a SQLite commit
// makes (writing the WAL or syncing it); the coordinator makes no other such calls. Returns
// which, or nullopt if none was seen within `timeout`.
std::optional<std::string> WaitForAThreadInACommit(pid_t pid, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  const std::filesystem::path tasks = "/proc/" + std::to_string(pid) + "/task";
  while (absl::Now() < deadline) {
    std::error_code error;
    for (const auto& task : std::filesystem::directory_iterator(tasks, error)) {
      std::ifstream file(task.path() / "syscall");
      long number = -1;  // the file says "running" for a thread outside a system call
      if (!(file >> number)) continue;
      if (number == SYS_pwrite64) return "pwrite64";
      if (number == SYS_fdatasync) return "fdatasync";
      if (number == SYS_fsync) return "fsync";
    }
    if (error) return std::nullopt;  // the process is gone
  }
  return std::nullopt;
}

// The commit's own crash safety is the store's (JobStoreTest.AcknowledgedCommitsSurviveSigkill);
// this is the whole coordinator killed while one of its job's commits is writing or syncing.
TEST(IntegrationRestart, CoordinatorKilledDuringCommitsResumesJob) {
  const JobParams job = LongJob();
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const Policy expected, RunInProcess(job, cluster.dir()));
  IT_ASSERT_OK(cluster.AddWorkers(2));
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  int in_commit = 0;
  std::string seen;
  for (int kill = 1; kill <= 3; ++kill) {
    IT_ASSERT_OK_AND_ASSIGN(const v1::Job before,
                            WaitForIterations(cluster.stub(), id, 60 * kill, kJobTimeout));
    ASSERT_EQ(before.state(), v1::JOB_STATE_RUNNING) << "the job ended before kill " << kill;
    const std::optional<std::string> call =
        WaitForAThreadInACommit(cluster.coordinator().process().pid(), absl::Seconds(5));
    cluster.StopCoordinator(SIGKILL);
    if (call) {
      ++in_commit;
      seen += " " + *call;
    }
    cluster.KillWorkers();
    IT_ASSERT_OK(cluster.StartCoordinator());
    IT_ASSERT_OK_AND_ASSIGN(const v1::Job resumed, GetJob(cluster.stub(), id));
    EXPECT_EQ(resumed.state(), v1::JOB_STATE_RUNNING);
    EXPECT_GE(resumed.iterations(), before.iterations()) << "kill " << kill << " lost committed iterations";
    IT_ASSERT_OK(cluster.AddWorkers(2));
  }
  EXPECT_GE(in_commit, 2) << "the kills did not land in a commit's write or sync (seen:" << seen << ")";
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, kJobTimeout));
  EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  EXPECT_EQ(done.iterations(), kLongJobIterations);
  IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(cluster.stub(), id));
  EXPECT_EQ(DifferingEntries(policy, expected), 0) << "the resumed job's policy differs from an undisturbed run";
  std::cerr << "kills inside a commit: " << in_commit << " of 3 (" << seen << " )\n";
}

}  // namespace
}  // namespace erpo::integration
