// erpo-worker: takes rollout leases from a coordinator and streams the sampled batches back.
#include <algorithm>
#include <csignal>
#include <iostream>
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
#include "spdlog/spdlog.h"
#include "worker/worker_client.h"
#include "worker/worker_metrics.h"

namespace {

constexpr char kUsage[] =
    "erpo-worker [--coordinator HOST:PORT] [--threads N] [--name NAME] [--token-file F]\n"
    "                   [--tls-ca F [--tls-cert F --tls-key F]] [--metrics-listen HOST:PORT]";
constexpr char kSummary[] =
    "Connects to an erpo coordinator (reconnecting with backoff when it is away), samples the\n"
    "episodes of the leases it is given and streams them back. SIGTERM or SIGINT: it stops\n"
    "taking leases, finishes those it holds and exits.";

const std::vector<erpo::base::FlagSpec>& WorkerFlags() {
  static const auto* flags = new std::vector<erpo::base::FlagSpec>{
      {"coordinator", "HOST:PORT", "coordinator address (default 127.0.0.1:7431)"},
      {"threads", "N", "leases sampled at once, in [1, 256] (default: the machine's cores)"},
      {"name", "NAME", "worker name in the coordinator's logs (default host:pid)"},
      {"token-file", "F", "bearer token of the worker API (first line of F)"},
      {"tls-ca", "F", "connect with TLS, trusting this CA (PEM)"},
      {"tls-cert", "F", "client certificate for mutual TLS (PEM), with --tls-key"},
      {"tls-key", "F", "private key of --tls-cert (PEM)"},
      {"slow", "MS", "fault tests: hold every result MS milliseconds before sending it"},
      {"metrics-listen", "HOST:PORT",
       "serve Prometheus metrics at http://HOST:PORT/metrics (default: no\n"
       "endpoint; HOST an IPv4 address or localhost; docs/METRICS.md)"},
      {"log-format", "text|json",
       "standard error as spdlog's text lines (default) or one JSON object\n"
       "per line: time, level, component, job, message (docs/OPERATIONS.md)"},
      {"help", "", "show this help"},
  };
  return *flags;
}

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
  auto line = erpo::base::CommandLine::ParseProgram("erpo-worker", argc, argv, WorkerFlags());
  if (!line.ok()) return UsageError(std::string(line.status().message()));
  if (line->Has("help")) {
    std::cout << erpo::base::FormatHelp(kUsage, kSummary, WorkerFlags());
    return 0;
  }
  options.coordinator = line->Get("coordinator").value_or(options.coordinator);
  if (auto threads = line->Get("threads")) {
    if (!absl::SimpleAtoi(*threads, &options.threads) || options.threads < 1 ||
        options.threads > 256) {
      return UsageError("--threads must be an integer in [1, 256]");
    }
  }
  options.name = line->Get("name").value_or(options.name);
  options.token_file = line->Get("token-file").value_or(options.token_file);
  options.tls_ca = line->Get("tls-ca").value_or(options.tls_ca);
  options.tls_cert = line->Get("tls-cert").value_or(options.tls_cert);
  options.tls_key = line->Get("tls-key").value_or(options.tls_key);
  if (auto slow = line->Get("slow")) {
    if (!absl::SimpleAtoi(*slow, &options.result_delay_ms) || options.result_delay_ms < 0 ||
        options.result_delay_ms > 600000) {
      return UsageError("--slow must be milliseconds in [0, 600000]");
    }
  }
  auto log_format = erpo::base::ParseLogFormat(line->Get("log-format").value_or("text"));
  if (!log_format.ok()) return UsageError(std::string(log_format.status().message()));
  std::optional<erpo::base::MetricsAddress> metrics_address;
  if (auto text = line->Get("metrics-listen")) {
    auto parsed = erpo::base::ParseMetricsAddress(*text);
    if (!parsed.ok()) return UsageError(absl::StrCat("--metrics-listen: ", parsed.status().message()));
    metrics_address = *parsed;
  }
  erpo::base::WarmHeapForService();  // before any thread starts, so all share the one arena
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);  // see the coordinator
  erpo::base::StartLogging("worker", *log_format);
  options.metrics = std::make_shared<erpo::worker::WorkerMetrics>(options.threads);
  std::unique_ptr<erpo::base::MetricsEndpoint> metrics_endpoint;
  if (metrics_address) {
    auto endpoint = erpo::base::MetricsEndpoint::Start(*metrics_address, {options.metrics->registry()});
    if (!endpoint.ok()) {
      std::cerr << "erpo-worker: --metrics-listen: " << endpoint.status().message() << "\n";
      return 1;
    }
    metrics_endpoint = *std::move(endpoint);
    erpo::base::MetricsAddress bound = *metrics_address;
    bound.port = metrics_endpoint->port();
    spdlog::info("metrics at http://{}/metrics", bound.ToString());
  }
  erpo::worker::WorkerClient client(options);
  g_client = &client;
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGINT, OnSignal);
  return client.Run();
}
