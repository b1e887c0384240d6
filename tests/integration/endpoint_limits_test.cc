// The coordinator's endpoints against clients that misbehave on purpose (issue 19's
// hardening): streams that never say hello or never read, oversized credentials, large specs in
// job listings, forged page tokens; and that a lease carries a job's environment only once.

#include <chrono>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/match.h"
#include "absl/time/clock.h"
#include "erpo/v1/jobs.grpc.pb.h"
#include "erpo/v1/worker.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/wire.h"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

// The "Threads:" line of /proc/PID/status.
int ThreadsOf(pid_t pid) {
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  std::string line;
  while (std::getline(status, line)) {
    int threads = 0;
    if (absl::StartsWith(line, "Threads:") && absl::SimpleAtoi(absl::StripAsciiWhitespace(line.substr(8)), &threads)) {
      return threads;
    }
  }
  return -1;
}

// A WorkerService.Connect stream that sends only what the test says.
struct SilentWorkerStream {
  explicit SilentWorkerStream(v1::WorkerService::Stub& stub, absl::Duration deadline = absl::Seconds(30)) {
    context.set_deadline(absl::ToChronoTime(absl::Now() + deadline));
    stream = stub.Connect(&context);
  }
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<v1::WorkerMessage, v1::CoordinatorMessage>> stream;
};

JobParams SmallJob(int iterations) {
  JobParams job;
  job.env = "frozenlake/level1";
  job.base = "frozenlake/base";
  job.params = {{"max_iterations", absl::StrCat(iterations)}, {"batch_size", "40"}, {"shard_size", "10"}};
  job.seed = 3;
  return job;
}

// Worker streams that never say hello: at most 16 from one host wait (the rest are refused at
// once, RESOURCE_EXHAUSTED), each is ended at --hello-timeout, the coordinator's threads stay
// bounded, and a real job runs on meanwhile, bit-identical to erpo run.
TEST(IntegrationEndpointLimits, SilentWorkerStreamsAreBoundedAndEnded) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator(0, "127.0.0.1:0", {"--hello-timeout", "2"}));
  const pid_t coordinator = cluster.coordinator().process().pid();
  IT_ASSERT_OK(cluster.AddWorkers(1));
  IT_ASSERT_OK(cluster.WaitForWorkers(1, absl::Seconds(20)));
  const int threads_before = ThreadsOf(coordinator);
  auto stub = v1::WorkerService::NewStub(
      grpc::CreateChannel(cluster.coordinator().address(), grpc::InsecureChannelCredentials()));
  constexpr int kStreams = 60;
  std::vector<std::unique_ptr<SilentWorkerStream>> silent;
  for (int i = 0; i < kStreams; ++i) silent.push_back(std::make_unique<SilentWorkerStream>(*stub));
  const JobParams job = SmallJob(6);
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  absl::SleepFor(absl::Milliseconds(500));  // every stream has reached the coordinator
  EXPECT_LE(ThreadsOf(coordinator), threads_before + 16 + 8) << "a thread per waiting stream, and none more";

  // The refused ones end at once; the 16 that wait, at the hello deadline.
  const absl::Time opened = absl::Now();
  int refused = 0, ended_at_deadline = 0;
  for (auto& s : silent) {
    v1::CoordinatorMessage message;
    while (s->stream->Read(&message)) {
    }
    const grpc::Status status = s->stream->Finish();
    if (status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
      ++refused;
      EXPECT_TRUE(absl::StrContains(status.error_message(), "16 worker streams awaiting their hello open"))
          << status.error_message();
    } else {
      ++ended_at_deadline;
      EXPECT_EQ(status.error_code(), grpc::StatusCode::CANCELLED) << status.error_message();
    }
  }
  EXPECT_EQ(refused, kStreams - 16);
  EXPECT_EQ(ended_at_deadline, 16);
  EXPECT_LT(absl::Now() - opened, absl::Seconds(15)) << "the waiting streams were ended at the 2 s deadline";

  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, absl::Seconds(60)));
  EXPECT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  IT_ASSERT_OK_AND_ASSIGN(const Policy served, FetchPolicy(cluster.stub(), id));
  IT_ASSERT_OK_AND_ASSIGN(const Policy local, RunInProcess(job, cluster.dir()));
  EXPECT_EQ(DifferingEntries(served, local), 0);
  // The places are free again: a worker stream is served as before.
  SilentWorkerStream late(*stub);
  v1::WorkerMessage hello;
  hello.mutable_hello()->set_worker_id("late");
  hello.mutable_hello()->set_slots(1);
  hello.mutable_hello()->set_protocol(wire::kWorkerProtocol);
  ASSERT_TRUE(late.stream->Write(hello));
  late.context.TryCancel();
  EXPECT_EQ(late.stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
}

// WatchJob streams that are never read: 64 from one host are served, the next is refused at
// once with RESOURCE_EXHAUSTED, and one closed makes room for another.
TEST(IntegrationEndpointLimits, WatchStreamsPerHostAreCapped) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());  // no worker: the job waits, and so do its watchers
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), SmallJob(5).ToSpec()));
  struct Watch {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReader<v1::JobEvent>> reader;
  };
  auto open = [&](absl::Duration deadline) {
    auto watch = std::make_unique<Watch>();
    watch->context.set_deadline(absl::ToChronoTime(absl::Now() + deadline));
    v1::WatchJobRequest request;
    request.set_job_id(id);
    watch->reader = cluster.stub().WatchJob(&watch->context, request);
    return watch;
  };
  std::vector<std::unique_ptr<Watch>> watches;
  for (int i = 0; i < 64; ++i) watches.push_back(open(absl::Seconds(60)));
  // Let every one reach its handler before the 65th.
  absl::SleepFor(absl::Seconds(1));
  auto over = open(absl::Seconds(20));
  v1::JobEvent event;
  EXPECT_FALSE(over->reader->Read(&event));
  const grpc::Status refused = over->reader->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_TRUE(absl::StrContains(refused.error_message(), "64 WatchJob streams open, the limit per host"))
      << refused.error_message();

  watches.front()->context.TryCancel();
  watches.front()->reader->Finish();
  absl::SleepFor(absl::Seconds(1.5));  // the handler sees the cancel within its 1 s wait
  auto room = open(absl::Seconds(2));
  EXPECT_FALSE(room->reader->Read(&event));  // nothing to read: the job has no iteration yet
  EXPECT_EQ(room->reader->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << "served, not refused";
  for (auto& watch : watches) watch->context.TryCancel();
}

// A credential of any size up to the header limit (64 KiB) is answered UNAUTHENTICATED, by
// unary and streaming RPCs alike (8 KiB used to pass gRPC's 8 KiB header limit, and the
// transport answered RESOURCE_EXHAUSTED or UNAVAILABLE depending on the RPC).
TEST(IntegrationEndpointLimits, OversizedBearerTokensAreUnauthenticatedOnEveryKindOfRpc) {
  Cluster cluster;
  const std::string client_token = cluster.dir() + "/client.token", worker_token = cluster.dir() + "/worker.token";
  std::ofstream(client_token) << "client-secret\n";
  std::ofstream(worker_token) << "worker-secret\n";
  IT_ASSERT_OK(cluster.StartCoordinator(0, "127.0.0.1:0",
                                        {"--client-token-file", client_token, "--worker-token-file", worker_token}));
  auto channel = grpc::CreateChannel(cluster.coordinator().address(), grpc::InsecureChannelCredentials());
  auto jobs = v1::ErpoService::NewStub(channel);
  auto workers = v1::WorkerService::NewStub(channel);
  for (const size_t size : {size_t{8} << 10, size_t{48} << 10}) {
    const std::string bearer = absl::StrCat("Bearer ", std::string(size, 'x'));
    auto prepare = [&](grpc::ClientContext& context) {
      context.AddMetadata("authorization", bearer);
      context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(10)));
    };
    {
      grpc::ClientContext context;
      prepare(context);
      v1::GetJobRequest request;
      request.set_job_id("job-0000000000000000");
      v1::Job job;
      const grpc::Status status = jobs->GetJob(&context, request, &job);
      EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << size << ": " << status.error_message();
    }
    {
      grpc::ClientContext context;
      prepare(context);
      v1::WatchJobRequest request;
      request.set_job_id("job-0000000000000000");
      auto reader = jobs->WatchJob(&context, request);
      v1::JobEvent event;
      while (reader->Read(&event)) {
      }
      const grpc::Status status = reader->Finish();
      EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << size << ": " << status.error_message();
    }
    {
      grpc::ClientContext context;
      prepare(context);
      auto stream = workers->Connect(&context);
      v1::CoordinatorMessage message;
      while (stream->Read(&message)) {
      }
      const grpc::Status status = stream->Finish();
      EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << size << ": " << status.error_message();
    }
  }
}

// A spec text of 1 MiB (a 4x4 map padded with a comment) stays out of listings and of GetJob,
// whose answers stay small; its size is given instead. A worker gets it with the job's first
// lease only.
TEST(IntegrationEndpointLimits, LargeSpecsStayOutOfJobsListingsAndLaterLeases) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  const std::string spec = absl::StrCat("family: frozenlake\nslippery: false\n# ", std::string(1 << 20, 'p'),
                                        "\nmap:\nSFFF\nFHFH\nFFFH\nHFFG\n");
  std::vector<std::string> ids;
  for (int seed = 1; seed <= 3; ++seed) {
    v1::JobSpec job = SmallJob(3).ToSpec();
    job.mutable_env()->set_spec_text(spec);
    job.mutable_base_env()->set_spec_text(spec);
    job.set_seed(static_cast<uint64_t>(seed));
    IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job));
    ids.push_back(id);
  }
  {
    grpc::ClientContext context;
    v1::ListJobsRequest request;
    v1::ListJobsResponse response;
    ASSERT_TRUE(cluster.stub().ListJobs(&context, request, &response).ok());
    ASSERT_EQ(response.jobs_size(), 3);
    EXPECT_LT(response.ByteSizeLong(), size_t{16} << 10);
    for (const v1::Job& job : response.jobs()) {
      EXPECT_EQ(job.spec().env().source_case(), v1::EnvironmentRef::SOURCE_NOT_SET);
      EXPECT_EQ(job.env_spec_text_bytes(), static_cast<int64_t>(spec.size()));
      EXPECT_EQ(job.base_spec_text_bytes(), static_cast<int64_t>(spec.size()));
    }
  }
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job got, GetJob(cluster.stub(), ids[0]));
  EXPECT_LT(got.ByteSizeLong(), size_t{16} << 10);
  EXPECT_EQ(got.env_spec_text_bytes(), static_cast<int64_t>(spec.size()));
  EXPECT_EQ(got.spec().seed(), 1u);

  // A worker with two slots gets two leases of the first job (the others cancelled): the
  // environment comes once.
  for (size_t i = 1; i < ids.size(); ++i) {
    grpc::ClientContext context;
    v1::CancelJobRequest request;
    request.set_job_id(ids[i]);
    v1::CancelJobResponse response;
    ASSERT_TRUE(cluster.stub().CancelJob(&context, request, &response).ok());
  }
  auto stub = v1::WorkerService::NewStub(
      grpc::CreateChannel(cluster.coordinator().address(), grpc::InsecureChannelCredentials()));
  SilentWorkerStream worker(*stub);
  v1::WorkerMessage hello;
  hello.mutable_hello()->set_worker_id("two-slots");
  hello.mutable_hello()->set_slots(2);
  hello.mutable_hello()->set_protocol(wire::kWorkerProtocol);
  ASSERT_TRUE(worker.stream->Write(hello));
  std::vector<v1::Lease> leases;
  v1::CoordinatorMessage message;
  while (leases.size() < 2 && worker.stream->Read(&message)) {
    if (message.has_lease()) leases.push_back(message.lease());
  }
  ASSERT_EQ(leases.size(), 2u);
  EXPECT_EQ(leases[0].job_id(), leases[1].job_id());
  EXPECT_EQ(leases[0].env().spec_text(), spec);
  EXPECT_EQ(leases[1].env().source_case(), v1::EnvironmentRef::SOURCE_NOT_SET);
  EXPECT_LT(message.ByteSizeLong(), size_t{1} << 10);
  worker.context.TryCancel();
  worker.stream->Finish();
}

std::string OpenMap(int rows, int columns) {
  std::string map = "family: gridworld\nmap:\nS" + std::string(static_cast<size_t>(columns - 1), '.') + "\n";
  for (int row = 1; row < rows - 1; ++row) map += std::string(static_cast<size_t>(columns), '.') + "\n";
  return map + std::string(static_cast<size_t>(columns - 1), '.') + "G\n";
}

v1::JobSpec LargeSpec(const std::string& env, const std::string& base, uint64_t seed) {
  v1::JobSpec spec;
  spec.mutable_env()->set_spec_text(env);
  spec.mutable_base_env()->set_spec_text(base);
  (*spec.mutable_params())["max_iterations"] = "1";
  spec.set_seed(seed);
  return spec;
}

// Large submissions (here 700x700 maps, 490,000 states, each its own base) are acknowledged
// once stored, as queued jobs "preparing", and prepared off the RPC thread two at a time; past
// eight waiting, another is refused at once with RESOURCE_EXHAUSTED. Prepared, a job runs; one
// whose preparation fails ends failed saying why; one cancelled while waiting ends cancelled; a
// spec that does not parse is still refused by SubmitJob itself.
TEST(IntegrationEndpointLimits, LargeSubmissionsArePreparedOffTheRpcThreadAndBounded) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());  // no worker: prepared jobs wait, running
  const std::string map = OpenMap(700, 700);
  std::vector<grpc::Status> answers(12);
  std::vector<std::string> ids(answers.size());
  std::vector<std::thread> submitters;
  for (size_t i = 0; i < answers.size(); ++i) {
    submitters.emplace_back([&, i] {
      v1::SubmitJobRequest request;
      *request.mutable_spec() = LargeSpec(map, map, i + 1);
      grpc::ClientContext context;
      context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(60)));
      v1::SubmitJobResponse response;
      answers[i] = cluster.stub().SubmitJob(&context, request, &response);
      ids[i] = response.job_id();
    });
  }
  for (std::thread& t : submitters) t.join();
  std::vector<std::string> accepted;
  int refused = 0;
  for (size_t i = 0; i < answers.size(); ++i) {
    if (answers[i].ok()) {
      accepted.push_back(ids[i]);
      continue;
    }
    ++refused;
    EXPECT_EQ(answers[i].error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << answers[i].error_message();
    EXPECT_TRUE(absl::StrContains(answers[i].error_message(), "waiting to be prepared, its limit; retry"))
        << answers[i].error_message();
  }
  EXPECT_GE(accepted.size(), 8u);
  EXPECT_GE(refused, 1) << "twelve large submissions at once were all taken";
  ASSERT_FALSE(accepted.empty());
  // Most wait for a preparation slot, queued and saying so: one is cancelled.
  std::string cancelled;
  for (const std::string& id : accepted) {
    IT_ASSERT_OK_AND_ASSIGN(const v1::Job waiting, GetJob(cluster.stub(), id));
    if (absl::StartsWith(waiting.message(), "preparing: ")) cancelled = id;
  }
  ASSERT_FALSE(cancelled.empty()) << "no job was preparing";
  {
    grpc::ClientContext context;
    v1::CancelJobRequest request;
    request.set_job_id(cancelled);
    v1::CancelJobResponse response;
    ASSERT_TRUE(cluster.stub().CancelJob(&context, request, &response).ok());
  }
  // A small submission is not held back by the large ones.
  IT_ASSERT_OK(SubmitJob(cluster.stub(), SmallJob(2).ToSpec()).status());
  // A base of another shape fails in preparation, and the job says why. (Sent as the refusal
  // says: again until there is room.)
  absl::StatusOr<std::string> submitted;
  for (const absl::Time until = absl::Now() + absl::Seconds(60); absl::Now() < until;) {
    submitted = SubmitJob(cluster.stub(), LargeSpec(map, OpenMap(699, 700), 99));
    if (!absl::IsResourceExhausted(submitted.status())) break;
    absl::SleepFor(absl::Milliseconds(200));
  }
  IT_ASSERT_OK_AND_ASSIGN(const std::string mismatched, submitted);
  // Syntax is checked before the job is acknowledged.
  {
    grpc::ClientContext context;
    v1::SubmitJobRequest request;
    *request.mutable_spec() = LargeSpec("colour: blue\n" + map, map, 98);
    v1::SubmitJobResponse response;
    const grpc::Status status = cluster.stub().SubmitJob(&context, request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
    EXPECT_TRUE(absl::StartsWith(status.error_message(), "spec.env: line 1: unknown key 'colour'"))
        << status.error_message();
  }

  for (const std::string& id : accepted) {
    const absl::Time until = absl::Now() + absl::Seconds(90);
    v1::Job job;
    while (absl::Now() < until) {
      IT_ASSERT_OK_AND_ASSIGN(job, GetJob(cluster.stub(), id));
      if (job.state() != v1::JOB_STATE_QUEUED) break;
      absl::SleepFor(absl::Milliseconds(100));
    }
    if (id == cancelled) {
      EXPECT_EQ(job.state(), v1::JOB_STATE_CANCELLED) << job.message();
    } else {
      EXPECT_EQ(job.state(), v1::JOB_STATE_RUNNING) << job.message();
      EXPECT_EQ(job.message(), "");
      EXPECT_EQ(job.max_iterations(), 1) << "the prepared job's parameters";
      EXPECT_TRUE(job.has_optimal_return());
    }
  }
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job failed, WaitForFinal(cluster.stub(), mismatched, absl::Seconds(60)));
  EXPECT_EQ(failed.state(), v1::JOB_STATE_FAILED);
  EXPECT_TRUE(absl::StartsWith(failed.message(), "preparing: ")) << failed.message();
}

// A page token must be one the coordinator gave: well-formed ones naming no job, or a job at
// another time, are refused like malformed ones.
TEST(IntegrationEndpointLimits, PageTokensTheCoordinatorNeverGaveAreRefused) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  for (int seed = 1; seed <= 2; ++seed) {
    JobParams job = SmallJob(2);
    job.seed = static_cast<uint64_t>(seed);
    IT_ASSERT_OK(SubmitJob(cluster.stub(), job.ToSpec()).status());
  }
  std::string issued;
  {
    grpc::ClientContext context;
    v1::ListJobsRequest request;
    request.set_page_size(1);
    v1::ListJobsResponse response;
    ASSERT_TRUE(cluster.stub().ListJobs(&context, request, &response).ok());
    issued = response.next_page_token();
    ASSERT_FALSE(issued.empty());
  }
  const std::string job_id = issued.substr(issued.find(':') + 1);
  for (const std::string& token : {absl::StrCat("0:", job_id), std::string("1797591723456:job-0000000000000000"),
                                   std::string("not a token")}) {
    grpc::ClientContext context;
    v1::ListJobsRequest request;
    request.set_page_token(token);
    v1::ListJobsResponse response;
    const grpc::Status status = cluster.stub().ListJobs(&context, request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << token;
    EXPECT_TRUE(absl::StrContains(status.error_message(), "is not one this coordinator gave")) << status.error_message();
  }
  grpc::ClientContext context;
  v1::ListJobsRequest request;
  request.set_page_token(issued);
  v1::ListJobsResponse response;
  ASSERT_TRUE(cluster.stub().ListJobs(&context, request, &response).ok());
  EXPECT_EQ(response.jobs_size(), 1);
}

}  // namespace
}  // namespace erpo::integration
