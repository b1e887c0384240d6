// Security with real processes: bearer tokens for the two roles, TLS and mutual TLS, with
// certificates made by openssl at test time.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

class SecurityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = absl::StrCat(::testing::TempDir(), "/erpo_security_", getpid(), "_",
                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    Write("client.token", "client-secret\n");
    Write("worker.token", "worker-secret\n");
  }
  void TearDown() override {
    workers_.clear();
    coordinator_.reset();
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  std::string Path(const std::string& name) const { return dir_ + "/" + name; }
  void Write(const std::string& name, const std::string& text) const { std::ofstream(Path(name)) << text; }

  // A CA, a server certificate for 127.0.0.1 signed by it, a client certificate signed by it,
  // and a client certificate signed by another CA.
  void MakeCertificates() {
    Write("san.cnf", "subjectAltName=DNS:localhost,IP:127.0.0.1\n");
    const std::string d = dir_;
    const std::string script = absl::StrCat(
        "cd '", d, "' && set -e; q() { \"$@\" > /dev/null 2>&1; };",
        " q openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=erpo-test-ca -keyout ca.key -out ca.pem;",
        " q openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=rogue-ca -keyout rogue.key -out rogue.pem;",
        " q openssl req -newkey rsa:2048 -nodes -subj /CN=localhost -keyout server.key -out server.csr;",
        " q openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 1 -out server.pem -extfile san.cnf;",
        " q openssl req -newkey rsa:2048 -nodes -subj /CN=client -keyout client.key -out client.csr;",
        " q openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 1 -out client.pem;",
        " q openssl req -newkey rsa:2048 -nodes -subj /CN=intruder -keyout intruder.key -out intruder.csr;",
        " q openssl x509 -req -in intruder.csr -CA rogue.pem -CAkey rogue.key -CAcreateserial -days 1 -out intruder.pem");
    ASSERT_EQ(std::system(script.c_str()), 0) << "openssl failed in " << d;
  }

  // Starts the coordinator with `flags`; its address comes from the first line it prints. Every
  // iteration is leased, so a job moves only with a worker the coordinator let in.
  void StartCoordinator(const std::vector<std::string>& flags) {
    ChildProcess::Options options;
    options.argv = {CoordinatorBinary(), "--listen", "127.0.0.1:0", "--state-dir", Path("state"),
                    "--local-sampling-steps", "0"};
    options.argv.insert(options.argv.end(), flags.begin(), flags.end());
    options.log_path = Path("coordinator.log");
    options.pipe_stdout = true;
    auto child = ChildProcess::Start(options);
    ASSERT_TRUE(child.ok()) << child.status();
    coordinator_ = *std::move(child);
    std::string line;
    char c = 0;
    while (read(coordinator_->stdout_fd(), &c, 1) == 1 && c != '\n') line += c;
    const std::string prefix = "erpo-coordinator listening on ";
    ASSERT_TRUE(absl::StartsWith(line, prefix)) << "coordinator printed '" << line << "'";
    address_ = line.substr(prefix.size());
  }

  void StartWorker(const std::vector<std::string>& flags) {
    ChildProcess::Options options;
    options.argv = {WorkerBinary(), "--coordinator", address_, "--threads", "1"};
    options.argv.insert(options.argv.end(), flags.begin(), flags.end());
    options.log_path = Path(absl::StrCat("worker-", workers_.size(), ".log"));
    auto child = ChildProcess::Start(options);
    ASSERT_TRUE(child.ok()) << child.status();
    workers_.push_back(*std::move(child));
  }

  // The CLI with the global `access` flags before `command`.
  CommandResult Cli(const std::vector<std::string>& access, const std::vector<std::string>& command,
                    absl::Duration timeout = absl::Seconds(60)) {
    std::vector<std::string> args = {"--coordinator", address_};
    args.insert(args.end(), access.begin(), access.end());
    args.insert(args.end(), command.begin(), command.end());
    return RunCli(args, dir_, timeout);
  }

  std::string dir_;
  std::string address_;
  std::unique_ptr<ChildProcess> coordinator_;
  std::vector<std::unique_ptr<ChildProcess>> workers_;
};

const std::vector<std::string> kSmallJob = {"submit", "--env", "frozenlake/level1", "--base", "frozenlake/base",
                                            "--set", "max_iterations=3", "--no-eval", "--output", "json"};

TEST_F(SecurityTest, TokensSeparateClientsFromWorkers) {
  StartCoordinator({"--client-token-file", Path("client.token"), "--worker-token-file", Path("worker.token")});
  const std::vector<std::string> client = {"--token-file", Path("client.token")};
  const std::vector<std::string> worker = {"--token-file", Path("worker.token")};

  const CommandResult none = Cli({}, {"list"});
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_TRUE(absl::StrContains(none.err, "missing authorization")) << none.err;
  const CommandResult wrong_role = Cli(worker, {"list"});
  EXPECT_EQ(wrong_role.exit_code, 1);
  EXPECT_TRUE(absl::StrContains(wrong_role.err, "a worker token cannot use the client API")) << wrong_role.err;
  Write("other.token", "guess\n");
  const CommandResult unknown = Cli({"--token-file", Path("other.token")}, {"list"});
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_TRUE(absl::StrContains(unknown.err, "unknown token")) << unknown.err;

  const CommandResult submitted = Cli(client, kSmallJob);
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string id = submitted.out.substr(submitted.out.find("job-"), 20);

  // A worker holding the client token is turned away: the job does not move.
  StartWorker(client);
  absl::SleepFor(absl::Seconds(1.5));
  const CommandResult stuck = Cli(client, {"status", id, "--output", "json"});
  EXPECT_TRUE(absl::StrContains(stuck.out, "\"iteration\":0")) << stuck.out;
  // With the worker token it is served.
  StartWorker(worker);
  const CommandResult watched = Cli(client, {"watch", id});
  EXPECT_EQ(watched.exit_code, 0) << watched.err;
  EXPECT_TRUE(absl::StrContains(watched.out, "done")) << watched.out;
}

TEST_F(SecurityTest, MutualTlsAdmitsOnlyCertificatesOfItsCa) {
  MakeCertificates();
  StartCoordinator({"--tls-cert", Path("server.pem"), "--tls-key", Path("server.key"), "--tls-client-ca",
                    Path("ca.pem"), "--client-token-file", Path("client.token"), "--worker-token-file",
                    Path("worker.token")});
  const std::vector<std::string> good = {"--tls-ca", Path("ca.pem"), "--tls-cert", Path("client.pem"), "--tls-key",
                                         Path("client.key"), "--token-file", Path("client.token")};
  StartWorker({"--tls-ca", Path("ca.pem"), "--tls-cert", Path("client.pem"), "--tls-key", Path("client.key"),
               "--token-file", Path("worker.token")});
  std::vector<std::string> wait_job = kSmallJob;
  wait_job.push_back("--wait");
  const CommandResult done = Cli(good, wait_job);
  EXPECT_EQ(done.exit_code, 0) << done.err;
  EXPECT_TRUE(absl::StrContains(done.out, "\"state\":\"done\"")) << done.out;

  // Plaintext, TLS without a client certificate, and a certificate of another CA are all
  // refused at the handshake: the CLI cannot reach the coordinator.
  const absl::Duration quick = absl::Seconds(30);
  EXPECT_EQ(Cli({"--token-file", Path("client.token")}, {"list"}, quick).exit_code, 3);
  EXPECT_EQ(Cli({"--tls-ca", Path("ca.pem"), "--token-file", Path("client.token")}, {"list"}, quick).exit_code, 3);
  const CommandResult intruder = Cli({"--tls-ca", Path("ca.pem"), "--tls-cert", Path("intruder.pem"), "--tls-key",
                                      Path("intruder.key"), "--token-file", Path("client.token")},
                                     {"list"}, quick);
  EXPECT_EQ(intruder.exit_code, 3) << intruder.err;
  // The right certificate still needs the right token.
  const CommandResult no_token = Cli({"--tls-ca", Path("ca.pem"), "--tls-cert", Path("client.pem"), "--tls-key",
                                      Path("client.key")},
                                     {"list"}, quick);
  EXPECT_EQ(no_token.exit_code, 1) << no_token.err;
}

TEST_F(SecurityTest, BadTokenConfigurationIsRefusedAtStartup) {
  ChildProcess::Options options;
  options.argv = {CoordinatorBinary(), "--listen", "127.0.0.1:0", "--state-dir", Path("state"),
                  "--client-token-file", Path("client.token"), "--worker-token-file", Path("client.token")};
  options.log_path = Path("refused.log");
  auto child = ChildProcess::Start(options);
  ASSERT_TRUE(child.ok());
  EXPECT_EQ((*child)->WaitForExit(absl::Seconds(20)), 2);
  std::ifstream log(Path("refused.log"));
  const std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_TRUE(absl::StrContains(text, "must differ")) << text;
}

}  // namespace
}  // namespace erpo::integration
