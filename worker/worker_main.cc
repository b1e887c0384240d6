// erpo-worker: takes rollout leases from a coordinator and streams the sampled batches back.
#include <algorithm>
#include <csignal>
#include <iostream>
#include <string>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "base/batch_memory.h"
#include "spdlog/sinks/stdout_color_sinks.h"
#include "spdlog/spdlog.h"
#include "worker/worker_client.h"

namespace {

constexpr char kUsage[] =
    "Usage: erpo-worker [--coordinator HOST:PORT] [--threads N] [--name NAME] [--token-file F]\n"
    "                   [--tls-ca F [--tls-cert F --tls-key F]]\n"
    "\n"
    "Connects to an erpo coordinator (reconnecting with backoff when it is away), samples the\n"
    "episodes of the leases it is given and streams them back. SIGTERM or SIGINT: it stops\n"
    "taking leases, finishes those it holds and exits.\n"
    "\n"
    "Flags:\n"
    "  --coordinator HOST:PORT  coordinator address (default 127.0.0.1:7431)\n"
    "  --threads N              leases sampled at once, in [1, 256] (default: the machine's cores)\n"
    "  --name NAME              worker name in the coordinator's logs (default host:pid)\n"
    "  --token-file F           bearer token of the worker API (first line of F)\n"
    "  --tls-ca F               connect with TLS, trusting this CA (PEM)\n"
    "  --tls-cert F, --tls-key F  client certificate and key for mutual TLS (PEM)\n"
    "  --slow MS                fault tests: hold every result MS milliseconds before sending it\n"
    "  --help                   show this help\n";

erpo::worker::WorkerClient* g_client = nullptr;

extern "C" void OnSignal(int) {
  if (g_client != nullptr) g_client->Stop();
}

int UsageError(const std::string& message) {
  std::cerr << "erpo-worker: " << message << "\n(see erpo-worker --help)\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  erpo::base::KeepBatchMemoryForReuse();
  erpo::worker::WorkerOptions options;
  options.threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (i + 1 >= argc) return UsageError(absl::StrCat(flag, " needs a value, or is unknown"));
    const std::string value = argv[++i];
    if (flag == "--coordinator") {
      options.coordinator = value;
    } else if (flag == "--threads") {
      if (!absl::SimpleAtoi(value, &options.threads) || options.threads < 1 || options.threads > 256) {
        return UsageError("--threads must be an integer in [1, 256]");
      }
    } else if (flag == "--name") {
      options.name = value;
    } else if (flag == "--token-file") {
      options.token_file = value;
    } else if (flag == "--tls-ca") {
      options.tls_ca = value;
    } else if (flag == "--tls-cert") {
      options.tls_cert = value;
    } else if (flag == "--tls-key") {
      options.tls_key = value;
    } else if (flag == "--slow") {
      if (!absl::SimpleAtoi(value, &options.result_delay_ms) || options.result_delay_ms < 0 ||
          options.result_delay_ms > 600000) {
        return UsageError("--slow must be milliseconds in [0, 600000]");
      }
    } else {
      return UsageError(absl::StrCat("unknown flag '", flag, "'"));
    }
  }
  erpo::base::WarmHeapForService();  // before any thread starts, so all share the one arena
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);  // see the coordinator
  spdlog::set_default_logger(spdlog::stderr_color_mt("worker"));
  erpo::worker::WorkerClient client(options);
  g_client = &client;
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGINT, OnSignal);
  return client.Run();
}
