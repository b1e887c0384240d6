#ifndef ERPO_TESTS_INTEGRATION_CLUSTER_H_
#define ERPO_TESTS_INTEGRATION_CLUSTER_H_

// A test harness that runs a real erpo cluster on loopback: one erpo-coordinator on an
// ephemeral port with a temporary state directory, any number of erpo-worker processes, and
// the erpo CLI as a child process. Every child is killed (SIGKILL) and reaped when its owner is
// destroyed, so a failing test leaves no process behind; children also get PR_SET_PDEATHSIG so
// they die if the test process itself crashes. Thread-compatible: one test thread drives it.

#include <sys/types.h>

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "erpo/v1/jobs.grpc.pb.h"
#include "grpcpp/grpcpp.h"

namespace erpo::integration {

// Binary paths, compiled in by CMake ($<TARGET_FILE:...>).
const char* CoordinatorBinary();
const char* WorkerBinary();
const char* CliBinary();

// A child started with fork/exec. stdin is /dev/null; stdout goes to a pipe (pipe_stdout) or
// to `log_path`, stderr always to `log_path` (appended). Killed with SIGKILL and reaped on
// destruction unless it has already been reaped.
class ChildProcess {
 public:
  struct Options {
    std::vector<std::string> argv;  // argv[0] is the binary path
    std::string log_path;           // stdout (unless piped) and stderr
    std::string stdout_path;        // if set (and not piped), stdout goes here instead
    bool pipe_stdout = false;
  };
  static absl::StatusOr<std::unique_ptr<ChildProcess>> Start(const Options& options);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  // The read end of the stdout pipe (pipe_stdout), else -1. Owned by this object.
  int stdout_fd() const { return stdout_fd_; }
  void Signal(int signal);
  // True while the process has not exited (reaps it when it has).
  bool Running();
  // Waits for the exit; returns the exit code (128 + signal when killed by one), or nullopt on
  // timeout (the process is left running).
  std::optional<int> WaitForExit(absl::Duration timeout);

 private:
  ChildProcess() = default;
  void Reaped(int status);

  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  std::optional<int> exit_code_;
};

// An erpo-coordinator child: started with --listen (default 127.0.0.1:0), its port read from
// the first line of its stdout; the rest of its stdout is copied to its log by a thread.
class Coordinator {
 public:
  struct Options {
    std::string state_dir;
    std::string log_path;
    double lease_timeout_seconds = 0;  // 0: the coordinator's default
    absl::Duration startup_timeout = absl::Seconds(20);
    std::string listen = "127.0.0.1:0";  // an ephemeral port unless a restart must keep its own
    std::vector<std::string> extra_flags;
  };
  static absl::StatusOr<std::unique_ptr<Coordinator>> Start(const Options& options);
  ~Coordinator();

  const std::string& address() const { return address_; }
  v1::ErpoService::Stub& stub() { return *stub_; }
  ChildProcess& process() { return *process_; }

 private:
  Coordinator() = default;

  std::unique_ptr<ChildProcess> process_;
  std::thread log_copier_;
  std::string address_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::ErpoService::Stub> stub_;
};

// A coordinator and its workers over one temporary directory (state, logs). The directory is
// removed on destruction unless the current test failed or $ERPO_IT_KEEP is set (its path is
// then printed).
class Cluster {
 public:
  Cluster();
  ~Cluster();
  Cluster(const Cluster&) = delete;
  Cluster& operator=(const Cluster&) = delete;

  const std::string& dir() const { return dir_; }
  std::string state_dir() const { return dir_ + "/state"; }

  absl::Status StartCoordinator(double lease_timeout_seconds = 0, const std::string& listen = "127.0.0.1:0",
                                const std::vector<std::string>& extra_flags = {});
  // SIGKILL (or `signal`) the coordinator and wait for it to exit.
  void StopCoordinator(int signal = 9);
  Coordinator& coordinator() { return *coordinator_; }
  v1::ErpoService::Stub& stub() { return coordinator_->stub(); }

  // Starts `count` workers with --threads `threads` against the current coordinator.
  absl::Status AddWorkers(int count, int threads = 1, const std::vector<std::string>& extra_flags = {});
  // Waits until the coordinator counts `connected` workers (AddWorkers only starts processes).
  absl::Status WaitForWorkers(int connected, absl::Duration timeout);
  size_t worker_count() const { return workers_.size(); }
  ChildProcess& worker(size_t i) { return *workers_[i]; }
  // SIGKILLs and reaps every worker, and forgets them.
  void KillWorkers();

 private:
  std::string dir_;
  int coordinator_runs_ = 0;
  int worker_serial_ = 0;
  std::unique_ptr<Coordinator> coordinator_;
  std::vector<std::unique_ptr<ChildProcess>> workers_;
};

// A job as both the service and `erpo run` take it.
struct JobParams {
  std::string env;
  std::string base;  // catalogue name of the base environment
  std::map<std::string, std::string> params;
  uint64_t seed = 0;
  bool evaluate = false;
  v1::JobSpec ToSpec() const;
};

// A fetched policy table.
struct Policy {
  int states = 0;
  int actions = 0;
  int64_t iteration = -1;
  int chunks = 0;
  std::vector<double> probabilities;
};

absl::Status FromGrpc(const grpc::Status& status);
absl::StatusOr<std::string> SubmitJob(v1::ErpoService::Stub& stub, const v1::JobSpec& spec);
absl::StatusOr<v1::Job> GetJob(v1::ErpoService::Stub& stub, const std::string& job_id);
// Polls GetJob until the job is in a final state.
absl::StatusOr<v1::Job> WaitForFinal(v1::ErpoService::Stub& stub, const std::string& job_id,
                                     absl::Duration timeout);
// Polls GetJob until at least `iterations` are committed (or the job is final).
absl::StatusOr<v1::Job> WaitForIterations(v1::ErpoService::Stub& stub, const std::string& job_id,
                                          int64_t iterations, absl::Duration timeout);
// Assembles a GetPolicy stream, checking its chunk contract (row order, coverage, shapes).
absl::StatusOr<Policy> FetchPolicy(v1::ErpoService::Stub& stub, const std::string& job_id,
                                   v1::PolicyWhich which = v1::POLICY_WHICH_TRAIN);

// A CLI run: its exit code and what it printed.
struct CommandResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};
// Runs the erpo CLI with `args` (not including the binary), in `dir`'s files for output.
CommandResult RunCli(const std::vector<std::string>& args, const std::string& dir,
                     absl::Duration timeout = absl::Seconds(60));

// `erpo run` of the same job in-process (--no-eval unless evaluate, --policy-out JSON), read
// back with the client's policy file reader.
absl::StatusOr<Policy> RunInProcess(const JobParams& job, const std::string& dir);

// Count of probabilities that are not bit-identical (for messages), -1 on shape mismatch.
int64_t DifferingEntries(const Policy& a, const Policy& b);

}  // namespace erpo::integration

// Status assertions for the tests (Debian's GoogleTest has no absl matchers).
#define IT_CONCAT_INNER(a, b) a##b
#define IT_CONCAT(a, b) IT_CONCAT_INNER(a, b)
#define IT_ASSERT_OK(expr)                                   \
  do {                                                       \
    const ::absl::Status it_status_ = (expr);                \
    ASSERT_TRUE(it_status_.ok()) << #expr << ": " << it_status_; \
  } while (false)
#define IT_ASSERT_OK_AND_ASSIGN(lhs, expr) \
  IT_ASSERT_OK_AND_ASSIGN_IMPL(IT_CONCAT(it_statusor_, __LINE__), lhs, expr)
#define IT_ASSERT_OK_AND_ASSIGN_IMPL(var, lhs, expr)              \
  auto var = (expr);                                              \
  ASSERT_TRUE(var.ok()) << #expr << ": " << var.status();         \
  lhs = *std::move(var)

#endif  // ERPO_TESTS_INTEGRATION_CLUSTER_H_
