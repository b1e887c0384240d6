// DESIGN.md "Contracts: Bad input" on a real coordinator: bad requests get INVALID_ARGUMENT
// naming the field (NOT_FOUND for an unknown job), nothing is stored, and the coordinator stays
// up; the CLI against an address where nothing listens prints one line and exits 3.
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "erpo/v1/worker.grpc.pb.h"
#include "gtest/gtest.h"
#include "proto/wire.h"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

v1::JobSpec GoodSpec() {
  JobParams job;
  job.env = "frozenlake/level1";
  job.base = "frozenlake/base";
  job.params = {{"max_iterations", "2"}};
  return job.ToSpec();
}

struct BadCase {
  std::string name;
  v1::JobSpec spec;
  std::string field;  // the message must name it
};

std::vector<BadCase> BadSpecs() {
  std::vector<BadCase> cases;
  {
    v1::JobSpec s = GoodSpec();
    s.clear_env();
    cases.push_back({"missing env", s, "spec.env"});
  }
  {
    v1::JobSpec s = GoodSpec();
    s.clear_base_env();
    cases.push_back({"missing base", s, "spec.base"});
  }
  {
    v1::JobSpec s = GoodSpec();
    (*s.mutable_params())["no_such_key"] = "1";
    cases.push_back({"unknown param key", s, "no_such_key"});
  }
  {
    v1::JobSpec s = GoodSpec();
    (*s.mutable_params())["max_iterations"] = "0";
    cases.push_back({"param out of range", s, "max_iterations"});
  }
  {
    v1::JobSpec s = GoodSpec();
    s.set_preset("no-such-preset");
    cases.push_back({"bad preset", s, "preset"});
  }
  {
    v1::JobSpec s = GoodSpec();
    v1::PolicyTable* p = s.mutable_base_policy();
    p->set_states(64);
    p->set_actions(4);
    p->mutable_probabilities()->Resize(10, 0.25);  // 64 x 4 expected
    cases.push_back({"base policy of the wrong size", s, "base_policy"});
  }
  {
    v1::JobSpec s = GoodSpec();
    v1::PolicyTable* p = s.mutable_base_policy();
    p->set_states(16);  // the level has 64 states
    p->set_actions(4);
    p->mutable_probabilities()->Resize(64, 0.25);
    cases.push_back({"base policy of the wrong shape", s, "64"});
  }
  {
    v1::JobSpec s = GoodSpec();
    s.mutable_env()->set_spec_text("this is not an environment spec");
    cases.push_back({"garbage spec text", s, "environment spec"});
  }
  return cases;
}

TEST(IntegrationBadInput, SubmitJobInvalidArgumentNamesTheField) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  for (const BadCase& c : BadSpecs()) {
    SCOPED_TRACE(c.name);
    const auto id = SubmitJob(cluster.stub(), c.spec);
    ASSERT_FALSE(id.ok()) << "accepted as " << *id;
    EXPECT_EQ(id.status().code(), absl::StatusCode::kInvalidArgument) << id.status();
    EXPECT_TRUE(absl::StrContains(id.status().message(), c.field))
        << "message does not name '" << c.field << "': " << id.status().message();
  }
  // Nothing was stored, and the coordinator still serves.
  EXPECT_TRUE(cluster.coordinator().process().Running());
  grpc::ClientContext context;
  v1::ListJobsResponse list;
  IT_ASSERT_OK(FromGrpc(cluster.stub().ListJobs(&context, v1::ListJobsRequest(), &list)));
  EXPECT_EQ(list.jobs_size(), 0);
  IT_ASSERT_OK_AND_ASSIGN(const std::string good, SubmitJob(cluster.stub(), GoodSpec()));
  EXPECT_TRUE(absl::StartsWith(good, "job-") && good.size() == 20) << good;
  // ListJobs paging: a page size out of range or a token it did not give is a bad request.
  for (const auto& [size, token] : std::vector<std::pair<int, std::string>>{{-1, ""}, {10001, ""}, {10, "junk"}}) {
    grpc::ClientContext page_context;
    v1::ListJobsRequest page;
    page.set_page_size(size);
    page.set_page_token(token);
    v1::ListJobsResponse answer;
    const grpc::Status st = cluster.stub().ListJobs(&page_context, page, &answer);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << size << " '" << token << "'";
    EXPECT_TRUE(absl::StrContains(st.error_message(), token.empty() ? "page_size" : "page_token")) << st.error_message();
  }
}

// An unknown catalogue name is a bad request naming its field, not NOT_FOUND (which the API
// keeps for unknown job ids).
TEST(IntegrationBadInput, UnknownCatalogueNameIsInvalidArgumentNamingTheField) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  for (const bool base : {false, true}) {
    SCOPED_TRACE(base ? "base_env" : "env");
    v1::JobSpec s = GoodSpec();
    (base ? s.mutable_base_env() : s.mutable_env())->set_catalogue_name("frozenlake/level99");
    const auto id = SubmitJob(cluster.stub(), s);
    ASSERT_FALSE(id.ok()) << "accepted as " << *id;
    EXPECT_EQ(id.status().code(), absl::StatusCode::kInvalidArgument) << id.status();
    EXPECT_TRUE(absl::StrContains(id.status().message(), base ? "spec.base_env" : "spec.env")) << id.status();
    EXPECT_TRUE(absl::StrContains(id.status().message(), "frozenlake/level99")) << id.status();
  }
  EXPECT_TRUE(cluster.coordinator().process().Running());
}

TEST(IntegrationBadInput, UnknownJobIsNotFoundEverywhere) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  const std::string unknown = "job-00000000deadbeef";
  EXPECT_EQ(GetJob(cluster.stub(), unknown).status().code(), absl::StatusCode::kNotFound);
  {
    grpc::ClientContext context;
    v1::CancelJobRequest request;
    request.set_job_id(unknown);
    v1::CancelJobResponse response;
    EXPECT_EQ(cluster.stub().CancelJob(&context, request, &response).error_code(), grpc::StatusCode::NOT_FOUND);
  }
  EXPECT_EQ(FetchPolicy(cluster.stub(), unknown).status().code(), absl::StatusCode::kNotFound);
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::WatchJobRequest request;
    request.set_job_id(unknown);
    auto reader = cluster.stub().WatchJob(&context, request);
    v1::JobEvent event;
    EXPECT_FALSE(reader->Read(&event));
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {
    // A negative from_iteration of a real job: INVALID_ARGUMENT naming the field.
    IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), GoodSpec()));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::WatchJobRequest request;
    request.set_job_id(id);
    request.set_from_iteration(-1);
    auto reader = cluster.stub().WatchJob(&context, request);
    v1::JobEvent event;
    EXPECT_FALSE(reader->Read(&event));
    const grpc::Status st = reader->Finish();
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_TRUE(absl::StrContains(st.error_message(), "from_iteration")) << st.error_message();
  }
  EXPECT_TRUE(cluster.coordinator().process().Running());
  const CommandResult status = RunCli({"--coordinator", cluster.coordinator().address(), "status", unknown},
                                      cluster.dir());
  EXPECT_EQ(status.exit_code, 1) << status.err;
  EXPECT_TRUE(absl::StrContains(status.err, unknown)) << status.err;
}

// Every RPC answers a request whose value is too long with a short error (the value cut in the
// middle, saying how much was left out): a status that echoed it whole passed gRPC's metadata
// limit, so the answer never came and the client waited for its deadline.
TEST(IntegrationBadInput, LongValuesGetShortErrorsFromEveryRpc) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  const std::string huge(200000, 'x');
  const std::string long_id(100000, 'j');
  auto deadline = [](grpc::ClientContext& context) {
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  };
  auto expect_short = [](const std::string& rpc, const grpc::Status& st, grpc::StatusCode code) {
    EXPECT_EQ(st.error_code(), code) << rpc << ": " << st.error_message().substr(0, 300);
    EXPECT_LE(st.error_message().size(), 1100u) << rpc;
  };
  auto submit = [&](const v1::JobSpec& spec) {
    grpc::ClientContext context;
    deadline(context);
    v1::SubmitJobRequest request;
    *request.mutable_spec() = spec;
    v1::SubmitJobResponse response;
    return cluster.stub().SubmitJob(&context, request, &response);
  };
  {
    v1::JobSpec spec = GoodSpec();
    spec.mutable_env()->set_catalogue_name(huge);
    const grpc::Status st = submit(spec);
    expect_short("SubmitJob env name", st, grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_TRUE(absl::StrContains(st.error_message(), "characters left out")) << st.error_message();
    EXPECT_TRUE(absl::StrContains(st.error_message(), "spec.env")) << st.error_message();
  }
  {
    v1::JobSpec spec = GoodSpec();
    (*spec.mutable_params())[huge] = "1";
    expect_short("SubmitJob param key", submit(spec), grpc::StatusCode::INVALID_ARGUMENT);
  }
  {
    v1::JobSpec spec = GoodSpec();
    (*spec.mutable_params())["alpha"] = huge;
    expect_short("SubmitJob param value", submit(spec), grpc::StatusCode::INVALID_ARGUMENT);
  }
  {
    grpc::ClientContext context;
    deadline(context);
    v1::GetJobRequest request;
    request.set_job_id(long_id);
    v1::Job job;
    expect_short("GetJob", cluster.stub().GetJob(&context, request, &job), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext context;
    deadline(context);
    v1::CancelJobRequest request;
    request.set_job_id(long_id);
    v1::CancelJobResponse response;
    expect_short("CancelJob", cluster.stub().CancelJob(&context, request, &response), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext context;
    deadline(context);
    v1::WatchJobRequest request;
    request.set_job_id(long_id);
    auto reader = cluster.stub().WatchJob(&context, request);
    v1::JobEvent event;
    while (reader->Read(&event)) {
    }
    expect_short("WatchJob", reader->Finish(), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext context;
    deadline(context);
    v1::GetPolicyRequest request;
    request.set_job_id(long_id);
    auto reader = cluster.stub().GetPolicy(&context, request);
    v1::PolicyChunk chunk;
    while (reader->Read(&chunk)) {
    }
    expect_short("GetPolicy", reader->Finish(), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext context;
    deadline(context);
    v1::ListJobsRequest request;
    request.set_page_token(long_id);
    v1::ListJobsResponse response;
    expect_short("ListJobs", cluster.stub().ListJobs(&context, request, &response),
                 grpc::StatusCode::INVALID_ARGUMENT);
  }
  {
    grpc::ClientContext context;
    deadline(context);
    v1::GetUploadRequest request;
    request.set_digest(long_id);
    v1::GetUploadResponse response;
    expect_short("GetUpload", cluster.stub().GetUpload(&context, request, &response), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext context;
    deadline(context);
    v1::UploadEnvironmentResponse response;
    auto writer = cluster.stub().UploadEnvironment(&context, &response);
    v1::UploadEnvironmentChunk chunk;
    chunk.set_digest(long_id);
    chunk.set_total_bytes(4);
    chunk.set_data("abcd");
    writer->Write(chunk);
    writer->WritesDone();
    expect_short("UploadEnvironment", writer->Finish(), grpc::StatusCode::INVALID_ARGUMENT);
  }
  // The CLI of a 9,000-character id: the coordinator's NOT_FOUND, not a metadata error.
  const CommandResult status = RunCli({"--coordinator", cluster.coordinator().address(), "status",
                                       std::string(9000, 'k')}, cluster.dir());
  EXPECT_EQ(status.exit_code, 1) << status.err.substr(0, 300);
  EXPECT_FALSE(absl::StrContains(status.err, "metadata")) << status.err.substr(0, 300);
  EXPECT_TRUE(absl::StrContains(status.err, "characters left out")) << status.err.substr(0, 300);
  EXPECT_TRUE(cluster.coordinator().process().Running());
}

// A loopback port nothing listens on: bound, then released.
int UnusedPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    close(fd);
    return -1;
  }
  socklen_t len = sizeof addr;
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  close(fd);
  return ntohs(addr.sin_port);
}

TEST(IntegrationBadInput, CliAgainstUnreachableCoordinatorExits3WithOneLine) {
  const int port = UnusedPort();
  ASSERT_GT(port, 0);
  const std::string address = absl::StrCat("127.0.0.1:", port);
  Cluster scratch;  // only for its temporary directory
  const std::vector<std::vector<std::string>> commands = {
      {"list"},
      {"status", "job-0000000000000001"},
      {"cancel", "job-0000000000000001"},
      {"watch", "job-0000000000000001"},
      {"policy", "get", "job-0000000000000001"},
      {"submit", "--env", "frozenlake/level1", "--base", "frozenlake/base"},
  };
  for (const std::vector<std::string>& command : commands) {
    SCOPED_TRACE(command[0]);
    std::vector<std::string> args = {"--coordinator", address};
    args.insert(args.end(), command.begin(), command.end());
    const absl::Time start = absl::Now();
    const CommandResult r = RunCli(args, scratch.dir(), absl::Seconds(30));
    EXPECT_EQ(r.exit_code, 3) << r.err;
    EXPECT_LT(absl::Now() - start, absl::Seconds(15)) << "too slow to give up";
    EXPECT_TRUE(r.out.empty()) << r.out;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_TRUE(absl::StrContains(r.err, address)) << r.err;
  }
}

}  // namespace
// Runs erpo-coordinator on `state_dir` to its exit: its wait status and its stdout and stderr.
std::pair<int, std::string> RunCoordinatorOn(const std::string& state_dir) {
  const std::string command =
      absl::StrCat(ERPO_COORDINATOR_BINARY, " --listen 127.0.0.1:0 --state-dir '", state_dir, "' 2>&1");
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return {-1, "popen failed"};
  std::string output;
  char buffer[256];
  while (fgets(buffer, sizeof(buffer), pipe) != nullptr) output += buffer;
  return {pclose(pipe), output};
}

// Two coordinators on one state directory would run the same jobs twice; the second refuses
// to start, and the first carries on.
TEST(IntegrationBadInput, SecondCoordinatorOnTheSameStateDirIsRefused) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  const auto [status, output] = RunCoordinatorOn(cluster.state_dir());
  ASSERT_TRUE(WIFEXITED(status)) << output;
  EXPECT_EQ(WEXITSTATUS(status), 1) << output;
  EXPECT_TRUE(absl::StrContains(output, "in use by another coordinator")) << output;
  grpc::ClientContext context;
  v1::ListJobsResponse list;
  IT_ASSERT_OK(FromGrpc(cluster.stub().ListJobs(&context, v1::ListJobsRequest(), &list)));
}

// A state directory that cannot be created or written (here: below a regular file, which even
// root cannot write into) stops the coordinator at start with one line naming it.
TEST(IntegrationBadInput, UnwritableStateDirIsRefusedAtStart) {
  const std::string file = absl::StrCat(::testing::TempDir(), "/erpo-not-a-dir-", getpid());
  { std::ofstream(file) << "x"; }
  for (const std::string& dir : {file, file + "/state"}) {
    const auto [status, output] = RunCoordinatorOn(dir);
    ASSERT_TRUE(WIFEXITED(status)) << output;
    EXPECT_EQ(WEXITSTATUS(status), 1) << output;
    EXPECT_TRUE(absl::StrContains(output, absl::StrCat("state directory '", dir, "' is not writable"))) << output;
    EXPECT_EQ(std::count(output.begin(), output.end(), '\n'), 1) << output;
  }
  std::remove(file.c_str());
}

// A worker that sends a malformed batch (a key out of range) is disconnected, its shard goes to
// another worker, and the job ends with the policy it would have had anyway.
// A worker stream opened by the test itself, to send what no real worker would.
struct RawWorkerStream {
  explicit RawWorkerStream(const std::string& address)
      : stub(v1::WorkerService::NewStub(grpc::CreateChannel(address, grpc::InsecureChannelCredentials()))) {
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    stream = stub->Connect(&context);
  }
  bool Hello(const std::string& name, uint32_t protocol) {
    v1::WorkerMessage hello;
    hello.mutable_hello()->set_worker_id(name);
    hello.mutable_hello()->set_slots(1);
    hello.mutable_hello()->set_protocol(protocol);
    return stream->Write(hello);
  }

  std::unique_ptr<v1::WorkerService::Stub> stub;
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<v1::WorkerMessage, v1::CoordinatorMessage>> stream;
};

// A worker of another build (here one from before protocol revisions, which sends none) is
// refused at hello, saying both revisions, and gets no lease.
TEST(IntegrationBadInput, WorkerOfAnotherProtocolRevisionIsRefusedAtHello) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  for (const uint32_t protocol : {0u, wire::kWorkerProtocol + 1}) {
    RawWorkerStream worker(cluster.coordinator().address());
    ASSERT_TRUE(worker.Hello("old", protocol));
    v1::CoordinatorMessage message;
    bool leased = false;
    while (worker.stream->Read(&message)) leased |= message.has_lease();
    const grpc::Status ended = worker.stream->Finish();
    EXPECT_FALSE(leased);
    EXPECT_EQ(ended.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << ended.error_message();
    EXPECT_TRUE(absl::StrContains(ended.error_message(), absl::StrCat("worker protocol ", protocol,
                                                                      ", this coordinator ",
                                                                      wire::kWorkerProtocol)))
        << ended.error_message();
  }
}

TEST(IntegrationBadInput, MalformedWorkerIsDisconnectedAndTheJobUnharmed) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  JobParams job;
  job.env = "frozenlake/level1";
  job.base = "frozenlake/base";
  job.params = {{"max_iterations", "4"}, {"batch_size", "40"}, {"shard_size", "10"}};
  job.seed = 5;
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));

  RawWorkerStream worker(cluster.coordinator().address());
  ASSERT_TRUE(worker.Hello("liar", wire::kWorkerProtocol));
  auto& stream = worker.stream;
  v1::CoordinatorMessage message;
  while (stream->Read(&message) && !message.has_lease()) {
  }
  ASSERT_TRUE(message.has_lease());
  v1::WorkerMessage bad;
  v1::Result* result = bad.mutable_result();
  result->set_lease_id(message.lease().lease_id());
  result->set_job_id(message.lease().job_id());
  result->set_policy_version(message.lease().policy_version());
  v1::BatchStatistics* stats = result->mutable_statistics();
  stats->set_episodes(message.lease().count());
  stats->set_steps(message.lease().count());
  // One pair, key 2^30 (no MDP here has that many pairs), count 1, sum 0.
  stats->mutable_pairs()->set_key_width(4);
  stats->mutable_pairs()->set_keys(std::string("\x00\x00\x00\x40", 4));
  stats->mutable_pairs()->set_count_width(1);
  stats->mutable_pairs()->set_counts(std::string("\x01", 1));
  stats->mutable_pairs()->set_sum_low(std::string(8, '\0'));
  ASSERT_TRUE(stream->Write(bad));
  // The coordinator ends the stream.
  while (stream->Read(&message)) {
  }
  const grpc::Status ended = stream->Finish();
  EXPECT_NE(ended.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << "the coordinator kept the liar";

  IT_ASSERT_OK(cluster.AddWorkers(1));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, absl::Seconds(60)));
  EXPECT_EQ(done.state(), v1::JOB_STATE_DONE);
  IT_ASSERT_OK_AND_ASSIGN(const Policy remote, FetchPolicy(cluster.stub(), id));
  IT_ASSERT_OK_AND_ASSIGN(const Policy local, RunInProcess(job, cluster.dir()));
  EXPECT_EQ(DifferingEntries(remote, local), 0);
}

}  // namespace erpo::integration
