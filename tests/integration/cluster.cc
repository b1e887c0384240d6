#include "tests/integration/cluster.h"

#include <algorithm>
#include <fcntl.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "client/policy_files.h"
#include "gtest/gtest.h"

namespace erpo::integration {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

int DecodeWaitStatus(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

}  // namespace

const char* CoordinatorBinary() { return ERPO_COORDINATOR_BINARY; }
const char* WorkerBinary() { return ERPO_WORKER_BINARY; }
const char* CliBinary() { return ERPO_CLI_BINARY; }

absl::StatusOr<std::unique_ptr<ChildProcess>> ChildProcess::Start(const Options& options) {
  if (options.argv.empty()) return absl::InvalidArgumentError("empty argv");
  // Everything the child needs is prepared before fork: between fork and exec only
  // async-signal-safe calls are allowed (the test process has gRPC threads).
  std::vector<char*> argv;
  for (const std::string& a : options.argv) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const int log_fd = open(options.log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log_fd < 0) return absl::InternalError(absl::StrCat("open ", options.log_path, ": ", std::strerror(errno)));
  int out_fd = log_fd;
  if (!options.pipe_stdout && !options.stdout_path.empty()) {
    out_fd = open(options.stdout_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (out_fd < 0) {
      close(log_fd);
      return absl::InternalError(absl::StrCat("open ", options.stdout_path, ": ", std::strerror(errno)));
    }
  }
  const int null_fd = open("/dev/null", O_RDONLY | O_CLOEXEC);
  int pipe_fds[2] = {-1, -1};
  if (options.pipe_stdout && pipe2(pipe_fds, O_CLOEXEC) != 0) {
    return absl::InternalError(absl::StrCat("pipe: ", std::strerror(errno)));
  }
  // exec's outcome: the child writes errno here if execv fails; a successful exec closes the
  // write end (O_CLOEXEC), so the parent reads EOF. (The build directory is shared: a binary
  // being relinked at that moment fails with ETXTBSY, which should not look like a hang.)
  int exec_fds[2] = {-1, -1};
  if (pipe2(exec_fds, O_CLOEXEC) != 0) return absl::InternalError(absl::StrCat("pipe: ", std::strerror(errno)));
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) return absl::InternalError(absl::StrCat("fork: ", std::strerror(errno)));
  if (pid == 0) {
    // The child dies with the test process, however that ends.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);
    dup2(null_fd, 0);
    dup2(options.pipe_stdout ? pipe_fds[1] : out_fd, 1);
    dup2(log_fd, 2);
    execv(argv[0], argv.data());
    const int error = errno;
    [[maybe_unused]] const ssize_t written = write(exec_fds[1], &error, sizeof error);
    _exit(127);
  }
  close(exec_fds[1]);
  int exec_error = 0;
  ssize_t got = 0;
  do {
    got = read(exec_fds[0], &exec_error, sizeof exec_error);
  } while (got < 0 && errno == EINTR);
  close(exec_fds[0]);
  if (got > 0) {
    int status = 0;
    waitpid(pid, &status, 0);
    close(log_fd);
    if (out_fd != log_fd) close(out_fd);
    if (null_fd >= 0) close(null_fd);
    if (options.pipe_stdout) {
      close(pipe_fds[0]);
      close(pipe_fds[1]);
    }
    return absl::InternalError(absl::StrCat("exec ", options.argv[0], ": ", std::strerror(exec_error)));
  }
  close(log_fd);
  if (out_fd != log_fd) close(out_fd);
  if (null_fd >= 0) close(null_fd);
  auto child = std::unique_ptr<ChildProcess>(new ChildProcess());
  child->pid_ = pid;
  if (options.pipe_stdout) {
    close(pipe_fds[1]);
    child->stdout_fd_ = pipe_fds[0];
  }
  return child;
}

ChildProcess::~ChildProcess() {
  if (pid_ > 0 && !exit_code_) {
    kill(pid_, SIGKILL);
    int status = 0;
    while (waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
  }
  if (stdout_fd_ >= 0) close(stdout_fd_);
}

void ChildProcess::Signal(int signal) {
  if (pid_ > 0 && !exit_code_) kill(pid_, signal);
}

void ChildProcess::Reaped(int status) { exit_code_ = DecodeWaitStatus(status); }

bool ChildProcess::Running() {
  if (exit_code_) return false;
  int status = 0;
  const pid_t r = waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    Reaped(status);
    return false;
  }
  return true;
}

std::optional<int> ChildProcess::WaitForExit(absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  while (Running()) {
    if (absl::Now() >= deadline) return std::nullopt;
    absl::SleepFor(absl::Milliseconds(10));
  }
  return exit_code_;
}

absl::StatusOr<std::unique_ptr<Coordinator>> Coordinator::Start(const Options& options) {
  std::vector<std::string> argv = {CoordinatorBinary(), "--listen", options.listen, "--state-dir", options.state_dir};
  argv.insert(argv.end(), options.extra_flags.begin(), options.extra_flags.end());
  // Leases for every iteration unless a test asks otherwise: the tests of workers, faults and
  // leases need their jobs' iterations leased, small as they are.
  if (std::find(argv.begin(), argv.end(), "--local-sampling-steps") == argv.end()) {
    argv.push_back("--local-sampling-steps");
    argv.push_back("0");
  }
  if (options.lease_timeout_seconds > 0) {
    argv.push_back("--lease-timeout");
    argv.push_back(absl::StrCat(options.lease_timeout_seconds));
  }
  ChildProcess::Options child_options;
  child_options.argv = argv;
  child_options.log_path = options.log_path;
  child_options.pipe_stdout = true;
  auto child = ChildProcess::Start(child_options);
  if (!child.ok()) return child.status();
  auto coordinator = std::unique_ptr<Coordinator>(new Coordinator());
  coordinator->process_ = *std::move(child);

  // The first line: "erpo-coordinator listening on 127.0.0.1:PORT".
  const int fd = coordinator->process_->stdout_fd();
  std::string line;
  const absl::Time deadline = absl::Now() + options.startup_timeout;
  while (line.find('\n') == std::string::npos) {
    const int64_t left_ms = absl::ToInt64Milliseconds(deadline - absl::Now());
    if (left_ms <= 0) return absl::DeadlineExceededError("the coordinator printed no listening line");
    pollfd p{fd, POLLIN, 0};
    const int ready = poll(&p, 1, static_cast<int>(std::min<int64_t>(left_ms, 100)));
    if (ready <= 0) continue;
    char c = 0;
    const ssize_t n = read(fd, &c, 1);
    if (n <= 0) {
      return absl::InternalError(absl::StrCat("the coordinator exited before listening; log:\n",
                                              ReadFile(options.log_path)));
    }
    line.push_back(c);
  }
  constexpr absl::string_view kPrefix = "erpo-coordinator listening on ";
  if (!absl::StartsWith(line, kPrefix)) return absl::InternalError(absl::StrCat("unexpected first line: ", line));
  coordinator->address_ = line.substr(kPrefix.size(), line.size() - kPrefix.size() - 1);
  int port = 0;
  if (!absl::SimpleAtoi(coordinator->address_.substr(coordinator->address_.rfind(':') + 1), &port) || port <= 0) {
    return absl::InternalError(absl::StrCat("no port in: ", line));
  }
  // The rest of stdout (spdlog's default sink) must keep flowing, or the coordinator would
  // block on a full pipe: copy it to the log until the process closes it.
  const std::string log_path = options.log_path;
  coordinator->log_copier_ = std::thread([fd, log_path] {
    std::ofstream log(log_path, std::ios::app | std::ios::binary);
    char buffer[4096];
    for (;;) {
      const ssize_t n = read(fd, buffer, sizeof buffer);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      log.write(buffer, n);
      log.flush();
    }
  });
  grpc::ChannelArguments arguments;
  arguments.SetMaxSendMessageSize(-1);     // a 10^6-state base policy is 32 MB
  arguments.SetMaxReceiveMessageSize(-1);
  coordinator->channel_ =
      grpc::CreateCustomChannel(coordinator->address_, grpc::InsecureChannelCredentials(), arguments);
  coordinator->stub_ = v1::ErpoService::NewStub(coordinator->channel_);
  return coordinator;
}

Coordinator::~Coordinator() {
  stub_.reset();
  channel_.reset();
  if (process_) {
    process_->Signal(SIGKILL);
    process_->WaitForExit(absl::Seconds(30));
  }
  if (log_copier_.joinable()) log_copier_.join();  // EOF once the process is gone
}

Cluster::Cluster() {
  const char* tmp = std::getenv("TMPDIR");
  std::string pattern = absl::StrCat(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp", "/erpo-integration-XXXXXX");
  std::vector<char> buffer(pattern.begin(), pattern.end());
  buffer.push_back('\0');
  const char* made = mkdtemp(buffer.data());
  if (made == nullptr) {
    ADD_FAILURE() << "mkdtemp failed: " << std::strerror(errno);
    return;
  }
  dir_ = made;
  std::filesystem::create_directories(state_dir());
}

Cluster::~Cluster() {
  workers_.clear();
  coordinator_.reset();
  if (dir_.empty()) return;
  if (::testing::Test::HasFailure() || std::getenv("ERPO_IT_KEEP") != nullptr) {
    std::cerr << "[cluster] logs and state kept in " << dir_ << "\n";
  } else {
    std::error_code ignored;
    std::filesystem::remove_all(dir_, ignored);
  }
}

absl::Status Cluster::StartCoordinator(double lease_timeout_seconds, const std::string& listen,
                                       const std::vector<std::string>& extra_flags) {
  Coordinator::Options options;
  options.extra_flags = extra_flags;
  options.listen = listen;
  options.state_dir = state_dir();
  options.log_path = absl::StrCat(dir_, "/coordinator-", coordinator_runs_++, ".log");
  options.lease_timeout_seconds = lease_timeout_seconds;
  auto coordinator = Coordinator::Start(options);
  if (!coordinator.ok()) return coordinator.status();
  coordinator_ = *std::move(coordinator);
  return absl::OkStatus();
}

void Cluster::StopCoordinator(int signal) {
  if (!coordinator_) return;
  coordinator_->process().Signal(signal);
  coordinator_->process().WaitForExit(absl::Seconds(30));
  coordinator_.reset();
}

absl::Status Cluster::AddWorkers(int count, int threads, const std::vector<std::string>& extra_flags) {
  if (!coordinator_) return absl::FailedPreconditionError("no coordinator");
  for (int i = 0; i < count; ++i) {
    const int serial = worker_serial_++;
    ChildProcess::Options options;
    options.argv = {WorkerBinary(), "--coordinator", coordinator_->address(), "--threads", absl::StrCat(threads),
                    "--name", absl::StrCat("it-worker-", serial)};
    options.argv.insert(options.argv.end(), extra_flags.begin(), extra_flags.end());
    options.log_path = absl::StrCat(dir_, "/worker-", serial, ".log");
    auto child = ChildProcess::Start(options);
    if (!child.ok()) return child.status();
    workers_.push_back(*std::move(child));
  }
  return absl::OkStatus();
}

absl::Status Cluster::WaitForWorkers(int connected, absl::Duration timeout) {
  if (!coordinator_) return absl::FailedPreconditionError("no coordinator");
  const absl::Time deadline = absl::Now() + timeout;
  int seen = 0;
  while (absl::Now() < deadline) {
    grpc::ClientContext context;
    v1::ListJobsResponse list;
    if (stub().ListJobs(&context, v1::ListJobsRequest(), &list).ok()) {
      seen = list.counters().workers();
      if (seen >= connected) return absl::OkStatus();
    }
    absl::SleepFor(absl::Milliseconds(20));
  }
  return absl::DeadlineExceededError(absl::StrCat(seen, " of ", connected, " workers connected"));
}

void Cluster::KillWorkers() { workers_.clear(); }

v1::JobSpec JobParams::ToSpec() const {
  v1::JobSpec spec;
  spec.mutable_env()->set_catalogue_name(env);
  spec.mutable_base_env()->set_catalogue_name(base);
  spec.set_preset("default");
  for (const auto& [key, value] : params) (*spec.mutable_params())[key] = value;
  spec.set_seed(seed);
  spec.set_evaluate(evaluate);
  return spec;
}

absl::Status FromGrpc(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

namespace {
void SetDeadline(grpc::ClientContext& context, absl::Duration timeout) {
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(absl::ToInt64Milliseconds(timeout)));
}
}  // namespace

absl::StatusOr<std::string> SubmitJob(v1::ErpoService::Stub& stub, const v1::JobSpec& spec) {
  grpc::ClientContext context;
  SetDeadline(context, absl::Seconds(60));
  v1::SubmitJobRequest request;
  *request.mutable_spec() = spec;
  v1::SubmitJobResponse response;
  if (absl::Status st = FromGrpc(stub.SubmitJob(&context, request, &response)); !st.ok()) return st;
  return response.job_id();
}

absl::StatusOr<v1::Job> GetJob(v1::ErpoService::Stub& stub, const std::string& job_id) {
  grpc::ClientContext context;
  SetDeadline(context, absl::Seconds(10));
  v1::GetJobRequest request;
  request.set_job_id(job_id);
  v1::Job job;
  if (absl::Status st = FromGrpc(stub.GetJob(&context, request, &job)); !st.ok()) return st;
  return job;
}

namespace {
bool IsFinalState(v1::JobState state) {
  return state == v1::JOB_STATE_DONE || state == v1::JOB_STATE_FAILED || state == v1::JOB_STATE_CANCELLED;
}
}  // namespace

absl::StatusOr<v1::Job> WaitForIterations(v1::ErpoService::Stub& stub, const std::string& job_id,
                                          int64_t iterations, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  for (;;) {
    auto job = GetJob(stub, job_id);
    if (!job.ok()) return job.status();
    if (job->iterations() >= iterations || IsFinalState(job->state())) return job;
    if (absl::Now() >= deadline) {
      return absl::DeadlineExceededError(absl::StrCat(job_id, ": ", job->iterations(), " iterations after ",
                                                      absl::FormatDuration(timeout), ", wanted ", iterations));
    }
    absl::SleepFor(absl::Milliseconds(10));
  }
}

absl::StatusOr<v1::Job> WaitForFinal(v1::ErpoService::Stub& stub, const std::string& job_id,
                                     absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  for (;;) {
    auto job = GetJob(stub, job_id);
    if (!job.ok()) return job.status();
    if (IsFinalState(job->state())) return job;
    if (absl::Now() >= deadline) {
      return absl::DeadlineExceededError(absl::StrCat(job_id, " not final after ", absl::FormatDuration(timeout),
                                                      ": state ", v1::JobState_Name(job->state()), ", ",
                                                      job->iterations(), " iterations"));
    }
    absl::SleepFor(absl::Milliseconds(20));
  }
}

absl::StatusOr<Policy> FetchPolicy(v1::ErpoService::Stub& stub, const std::string& job_id, v1::PolicyWhich which) {
  grpc::ClientContext context;
  SetDeadline(context, absl::Seconds(60));
  v1::GetPolicyRequest request;
  request.set_job_id(job_id);
  request.set_which(which);
  auto reader = stub.GetPolicy(&context, request);
  v1::PolicyChunk chunk;
  Policy policy;
  int next_row = 0;
  std::string error;
  while (reader->Read(&chunk)) {
    if (policy.chunks == 0) {
      policy.states = chunk.states();
      policy.actions = chunk.actions();
      policy.iteration = chunk.iteration();
      policy.probabilities.reserve(static_cast<size_t>(policy.states) * static_cast<size_t>(policy.actions));
    }
    ++policy.chunks;
    if (error.empty() &&
        (chunk.states() != policy.states || chunk.actions() != policy.actions ||
         chunk.iteration() != policy.iteration || chunk.first_row() != next_row || chunk.rows() < 1 ||
         next_row + chunk.rows() > policy.states ||
         chunk.probabilities_size() != static_cast<int64_t>(chunk.rows()) * policy.actions)) {
      error = absl::StrCat("malformed chunk ", policy.chunks, ": first_row ", chunk.first_row(), " rows ",
                           chunk.rows(), " values ", chunk.probabilities_size(), " (expected first_row ",
                           next_row, ")");
    }
    if (error.empty()) {
      policy.probabilities.insert(policy.probabilities.end(), chunk.probabilities().begin(),
                                  chunk.probabilities().end());
      next_row += chunk.rows();
    }
  }
  if (absl::Status st = FromGrpc(reader->Finish()); !st.ok()) return st;
  if (!error.empty()) return absl::DataLossError(error);
  if (policy.chunks == 0 || next_row != policy.states) {
    return absl::DataLossError(absl::StrCat("policy stream covered ", next_row, " of ", policy.states, " rows"));
  }
  return policy;
}

CommandResult RunCli(const std::vector<std::string>& args, const std::string& dir, absl::Duration timeout) {
  static int serial = 0;
  const int n = serial++;
  const std::string out_path = absl::StrCat(dir, "/cli-", n, ".out");
  const std::string err_path = absl::StrCat(dir, "/cli-", n, ".err");
  ChildProcess::Options options;
  options.argv = {CliBinary()};
  options.argv.insert(options.argv.end(), args.begin(), args.end());
  options.log_path = err_path;
  options.stdout_path = out_path;
  CommandResult result;
  auto child = ChildProcess::Start(options);
  if (!child.ok()) {
    result.err = std::string(child.status().message());
    return result;
  }
  const std::optional<int> code = (*child)->WaitForExit(timeout);
  result.exit_code = code.value_or(-1);  // a timeout: killed by the destructor
  child->reset();
  result.out = ReadFile(out_path);
  result.err = ReadFile(err_path);
  return result;
}

absl::StatusOr<Policy> RunInProcess(const JobParams& job, const std::string& dir) {
  static int serial = 0;
  const std::string policy_path = absl::StrCat(dir, "/run-", serial++, ".json");
  std::vector<std::string> args = {"run", "--env", job.env, "--base", job.base, "--policy-out", policy_path};
  if (job.seed != 0) {
    args.push_back("--seed");
    args.push_back(absl::StrCat(job.seed));
  }
  for (const auto& [key, value] : job.params) {
    args.push_back("--set");
    args.push_back(absl::StrCat(key, "=", value));
  }
  if (!job.evaluate) args.push_back("--no-eval");
  CommandResult run = RunCli(args, dir, absl::Seconds(120));
  // 5: the run ended with nothing learnt (a short test job often does); its policy is written.
  if (run.exit_code != 0 && run.exit_code != 5) {
    return absl::InternalError(absl::StrCat("erpo run exited ", run.exit_code, ": ", run.err));
  }
  auto table = client::ReadPolicyFile(policy_path);
  if (!table.ok()) return table.status();
  Policy policy;
  policy.states = table->num_states();
  policy.actions = table->num_actions();
  policy.probabilities.assign(table->data().begin(), table->data().end());
  return policy;
}

int64_t DifferingEntries(const Policy& a, const Policy& b) {
  if (a.states != b.states || a.actions != b.actions || a.probabilities.size() != b.probabilities.size()) return -1;
  int64_t differing = 0;
  for (size_t i = 0; i < a.probabilities.size(); ++i) {
    // Bit-identical, not approximately equal: memcmp also tells -0.0 from 0.0.
    if (std::memcmp(&a.probabilities[i], &b.probabilities[i], sizeof(double)) != 0) ++differing;
  }
  return differing;
}

}  // namespace erpo::integration
