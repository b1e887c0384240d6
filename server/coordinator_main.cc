// erpo-coordinator: holds the jobs and their policies, leases shards to workers, runs the
// replicator updates, and serves the client and worker APIs (proto/erpo/v1).
#include <fcntl.h>
#include <malloc.h>
#include <sys/file.h>
#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "base/batch_memory.h"
#include "base/command_line.h"
#include "base/log_format.h"
#include "base/metrics_endpoint.h"
#include "base/mutex.h"
#include "envs/oracle.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "server/job_manager.h"
#include "server/job_store.h"
#include "proto/channel.h"
#include "server/metrics.h"
#include "server/rpc/coordinator_service.h"
#include "spdlog/spdlog.h"

namespace {

constexpr char kUsage[] =
    "erpo-coordinator [--listen HOST:PORT] [--state-dir DIR] [--lease-timeout SECONDS]\n"
    "                        [--oracle-limit N] [--client-token-file F --worker-token-file F]\n"
    "                        [--tls-cert F --tls-key F [--tls-client-ca F]] [--metrics-listen HOST:PORT]";
constexpr char kSummary[] =
    "Serves the erpo client API (submit, watch, fetch policies) and the worker API on one port.\n"
    "Jobs, their per-iteration records and policy snapshots are kept in DIR/erpo.db; a restart on\n"
    "the same DIR resumes every running job from its last committed iteration.";

const std::vector<erpo::base::FlagSpec>& CoordinatorFlags() {
  static const auto* flags = new std::vector<erpo::base::FlagSpec>{
      {"listen", "HOST:PORT",
       "address to listen on (default 127.0.0.1:7431; port 0 picks one,\n"
       "printed on the first line of standard output)"},
      {"state-dir", "DIR", "state directory (default ./erpo-state)"},
      {"lease-timeout", "SECONDS",
       "a shard not returned within this is offered again (default 60)"},
      {"hello-timeout", "SECONDS",
       "a worker stream that has not said hello within this is ended (default 10)"},
      {"oracle-limit", "N", "skip exact evaluation above N outcome evaluations (default 2e9)"},
      {"upload-quota", "BYTES", "uploaded table files kept in all, complete or not (default 4 GiB)"},
      {"client-token-file", "F", "bearer token clients must send (first line of F)"},
      {"worker-token-file", "F",
       "bearer token workers must send (first line of F); give both token\n"
       "files or neither, and the two must differ"},
      {"tls-cert", "F", "serve TLS with this certificate chain (PEM), with --tls-key"},
      {"tls-key", "F", "private key of --tls-cert (PEM)"},
      {"tls-client-ca", "F", "mutual TLS: require client certificates signed by this CA"},
      {"local-sampling-steps", "N",
       "sample an iteration here rather than lease it when its last one took at most N env\n"
       "steps and that costs less than leasing it to the connected workers (on tables of up\n"
       "to 2^24 pairs, on the cores other jobs' iterations leave free; default 1000000;\n"
       "0: always lease; docs/SERVICE.md)"},
      {"metrics-listen", "HOST:PORT",
       "serve Prometheus metrics at http://HOST:PORT/metrics (default: no\n"
       "endpoint; HOST an IPv4 address or localhost; docs/METRICS.md)"},
      {"log-format", "text|json",
       "standard error as spdlog's text lines (default) or one JSON object\n"
       "per line: time, level, component, job, message (docs/OPERATIONS.md)"},
      {"backup-to", "FILE",
       "copy DIR's database to FILE (a new file) and exit, without serving;\n"
       "online: the coordinator running on DIR goes on (docs/OPERATIONS.md)"},
      {"help", "", "show this help"},
  };
  return *flags;
}

std::optional<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (path.empty() || !in) return std::nullopt;
  return std::string(std::istreambuf_iterator<char>(in), {});
}

int UsageError(const std::string& message) {
  std::cerr << "erpo-coordinator: " << message << "\n(see erpo-coordinator --help)\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  erpo::base::KeepBatchMemoryForReuse();
  // Signals are taken by one thread with sigwait, so shutdown runs outside a signal handler.
  // Blocked first of all: threads started later (gRPC starts some as soon as credentials are
  // made) inherit the mask, so none of them can take a SIGTERM's default action.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  // A full disk or a file-size limit must fail the write (SQLite reports it, the job fails
  // with that error, the database stays intact), not kill the coordinator with SIGXFSZ.
  std::signal(SIGXFSZ, SIG_IGN);
  // Abseil's lock-order checking costs a graph lookup per lock; the locking here is simple.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  auto line =
      erpo::base::CommandLine::ParseProgram("erpo-coordinator", argc, argv, CoordinatorFlags());
  if (!line.ok()) return UsageError(std::string(line.status().message()));
  if (line->Has("help")) {
    std::cout << erpo::base::FormatHelp(kUsage, kSummary, CoordinatorFlags());
    return 0;
  }
  auto log_format = erpo::base::ParseLogFormat(line->Get("log-format").value_or("text"));
  if (!log_format.ok()) return UsageError(std::string(log_format.status().message()));
  erpo::base::StartLogging("coordinator", *log_format);  // on standard error; stdout: the address
  const std::string listen = line->Get("listen").value_or("127.0.0.1:7431");
  const std::string state_dir = line->Get("state-dir").value_or("erpo-state");
  if (auto to_file = line->Get("backup-to")) {
    auto backup = erpo::server::BackupStateDatabase(state_dir, *to_file);
    if (!backup.ok()) {
      std::cerr << "erpo-coordinator: --backup-to: " << backup.status().message() << "\n";
      return 1;
    }
    std::cout << "backed up " << state_dir << "/erpo.db to " << *to_file << ": " << backup->jobs << " jobs, "
              << backup->iterations << " iterations, " << backup->bytes << " bytes\n";
    return 0;
  }
  erpo::server::ManagerOptions options;
  if (auto text = line->Get("lease-timeout")) {
    double seconds = 0;
    if (!absl::SimpleAtod(*text, &seconds) || !(seconds >= 0.1 && seconds <= 86400)) {
      return UsageError("--lease-timeout must be seconds in [0.1, 86400]");
    }
    options.lease_timeout = absl::Seconds(seconds);
  }
  erpo::server::rpc::StreamBounds stream_bounds;
  if (auto text = line->Get("hello-timeout")) {
    double seconds = 0;
    if (!absl::SimpleAtod(*text, &seconds) || !(seconds >= 0.1 && seconds <= 3600)) {
      return UsageError("--hello-timeout must be seconds in [0.1, 3600]");
    }
    stream_bounds.hello_timeout = absl::Seconds(seconds);
  }
  if (auto text = line->Get("oracle-limit")) {
    auto max_work = erpo::envs::ParseOracleLimit(*text);
    if (!max_work.ok()) return UsageError(std::string(max_work.status().message()));
    options.oracle.max_work = *max_work;
  }
  options.local_sampling_steps = 1000000;
  if (auto text = line->Get("local-sampling-steps")) {
    int64_t steps = 0;
    if (!absl::SimpleAtoi(*text, &steps) || steps < 0 || steps > 1000000000) {
      return UsageError("--local-sampling-steps must be an integer in [0, 1e9]");
    }
    options.local_sampling_steps = steps;
  }
  if (auto text = line->Get("upload-quota")) {
    int64_t bytes = 0;
    if (!absl::SimpleAtoi(*text, &bytes) || bytes < 1 || bytes > (int64_t{1} << 50)) {
      return UsageError("--upload-quota must be a number of bytes in [1, 2^50]");
    }
    options.uploads.max_total_bytes = bytes;
  }
  std::optional<erpo::base::MetricsAddress> metrics_address;
  if (auto text = line->Get("metrics-listen")) {
    auto parsed = erpo::base::ParseMetricsAddress(*text);
    if (!parsed.ok()) return UsageError(absl::StrCat("--metrics-listen: ", parsed.status().message()));
    metrics_address = *parsed;
  }
  const std::string client_token_file = line->Get("client-token-file").value_or("");
  const std::string worker_token_file = line->Get("worker-token-file").value_or("");
  const std::string tls_cert = line->Get("tls-cert").value_or("");
  const std::string tls_key = line->Get("tls-key").value_or("");
  const std::string tls_client_ca = line->Get("tls-client-ca").value_or("");
  // Before any thread starts (gRPC starts some as soon as credentials are made), so all of
  // them share the one arena. It also keeps RSS flat: with glibc's default of up to 8 arenas
  // a core, whose freed memory it seldom returns, the soak saw RSS grow ~20 KiB per job run
  // (docs/RELIABILITY.md).
  const size_t warm_heap_bytes = erpo::base::WarmHeapForService();

  auto auth = erpo::server::rpc::Authenticator::FromFiles(client_token_file, worker_token_file);
  if (!auth.ok()) return UsageError(std::string(auth.status().message()));
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (!tls_cert.empty() || !tls_key.empty() || !tls_client_ca.empty()) {
    auto cert = ReadFile(tls_cert), key = ReadFile(tls_key);
    if (!cert || !key) return UsageError("--tls-cert and --tls-key must name readable PEM files");
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({*key, *cert});
    if (!tls_client_ca.empty()) {
      auto ca = ReadFile(tls_client_ca);
      if (!ca) return UsageError("--tls-client-ca must name a readable PEM file");
      ssl.pem_root_certs = *ca;
      ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    credentials = grpc::SslServerCredentials(ssl);
  }

  // One coordinator per state directory: two would run the same jobs and both write their
  // results. The lock is released when the process ends, however it ends.
  std::error_code ec;
  std::filesystem::create_directories(state_dir, ec);
  const std::string lock_path = state_dir + "/coordinator.lock";
  const int lock_fd = open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd < 0 || flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
    std::cerr << "erpo-coordinator: state directory '" << state_dir << "' is "
              << (lock_fd < 0 ? "not writable" : "in use by another coordinator") << "\n";
    return 1;
  }
  // The metrics endpoint before the store: resuming large jobs can take minutes, and a port in
  // use should not be found only after them.
  auto metrics = std::make_shared<erpo::server::CoordinatorMetrics>();
  options.metrics = metrics;
  std::unique_ptr<erpo::base::MetricsEndpoint> metrics_endpoint;
  if (metrics_address) {
    auto endpoint = erpo::base::MetricsEndpoint::Start(*metrics_address, {metrics});
    if (!endpoint.ok()) {
      std::cerr << "erpo-coordinator: --metrics-listen: " << endpoint.status().message() << "\n";
      return 1;
    }
    metrics_endpoint = *std::move(endpoint);
  }
  auto manager = erpo::server::JobManager::Open(state_dir, options);
  if (!manager.ok()) {
    std::cerr << "erpo-coordinator: state directory '" << state_dir << "': " << manager.status().message() << "\n";
    return 1;
  }
  erpo::server::rpc::ErpoServiceImpl client_api(manager->get(), &*auth, stream_bounds);
  erpo::server::rpc::WorkerServiceImpl worker_api(manager->get(), &*auth, stream_bounds);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(listen, credentials, &port);
  builder.SetMaxReceiveMessageSize(64 << 20);  // a submitted base policy may be large
  erpo::wire::ConfigureServerKeepalive(builder);
  // Headers of up to 64 KiB reach the handlers (gRPC's default is 8 KiB), so that an oversized
  // credential is answered UNAUTHENTICATED like any other bad one, not RESOURCE_EXHAUSTED or
  // UNAVAILABLE by the transport, depending on the RPC.
  builder.AddChannelArgument(GRPC_ARG_MAX_METADATA_SIZE, 64 << 10);
  builder.RegisterService(&client_api);
  builder.RegisterService(&worker_api);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    std::cerr << "erpo-coordinator: cannot listen on " << listen << "\n";
    return 1;
  }
  // The health service answers for the whole server ("") and, by name, for each API; all turn
  // NOT_SERVING once a drain begins, so a load balancer or readiness probe stops sending.
  grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
  health->SetServingStatus(erpo::v1::ErpoService::service_full_name(), true);
  health->SetServingStatus(erpo::v1::WorkerService::service_full_name(), true);
  const std::string host = listen.substr(0, listen.rfind(':'));
  std::cout << "erpo-coordinator listening on " << host << ":" << port << std::endl;
  spdlog::info("state in {}; {}, {}", state_dir, auth->enabled() ? "bearer tokens required" : "no tokens",
               tls_cert.empty() ? "plaintext" : (tls_client_ca.empty() ? "TLS" : "mutual TLS"));
  if (metrics_endpoint != nullptr) {
    erpo::base::MetricsAddress bound = *metrics_address;
    bound.port = metrics_endpoint->port();
    spdlog::info("metrics at http://{}/metrics", bound.ToString());
  }

  // Even with one arena, free memory between live blocks stays mapped: the soak's RSS grew
  // some 4.6 KiB a job while the live heap did not grow. Every 10 s it is given back, all but
  // the warm top of the heap.
  erpo::base::Mutex trim_mu;
  erpo::base::CondVar trim_stop;
  bool stopping = false;  // guarded by trim_mu (a local, which the analysis cannot annotate)
  std::thread trimmer([&] {
    erpo::base::MutexLock lock(trim_mu);
    while (!trim_stop.WaitFor(lock, std::chrono::seconds(10), [&] { return stopping; })) malloc_trim(warm_heap_bytes);
  });
  std::thread waiter([&] {
    int signal = 0;
    sigwait(&signals, &signal);
    spdlog::info("signal {}: shutting down; running jobs resume at the next start", signal);
    health->SetServingStatus(false);
    (*manager)->Shutdown();
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  });
  server->Wait();
  waiter.join();
  {
    erpo::base::MutexLock lock(trim_mu);
    stopping = true;
  }
  trim_stop.NotifyAll();
  trimmer.join();
  metrics_endpoint.reset();  // no scrape reads the manager as it goes
  manager->reset();
  return 0;
}
