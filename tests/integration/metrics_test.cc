// The Prometheus metrics of docs/METRICS.md on a real cluster: a coordinator and two workers
// with --metrics-listen, a real Prometheus (Debian's `prometheus`) scraping the three every
// second, and a job whose counts are known in advance: 10 iterations of 40 episodes in shards
// of 7 (6 shards each), every one leased (the harness passes --local-sampling-steps 0). The
// counters are read back through Prometheus' HTTP query API and must be what the job says;
// `promtool check metrics` must pass on each process's /metrics. Also: no metrics port without
// the flag, a bad address is a usage error, a port in use a clear error.
#include <arpa/inet.h>
#include <curl/curl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

constexpr int kIterations = 10;
constexpr int kBatchSize = 40;
constexpr int kShardSize = 7;
constexpr int kShards = (kBatchSize + kShardSize - 1) / kShardSize;  // 6

std::string ReadWhole(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// A TCP port free on 127.0.0.1 just now (bound, read back and closed), and not given before
// by this process. The processes bind it a moment later; another process taking it in between
// would fail the test loudly, not wrongly.
int FreePort() {
  static std::set<int> given;
  for (;;) {
    const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t length = sizeof address;
    int port = 0;
    if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0 &&
        getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
      port = ntohs(address.sin_port);
    }
    close(fd);
    if (port == 0 || given.insert(port).second) return port;
  }
}

// A program on PATH, or "" (deploy/setup.sh installs prometheus, which has promtool too).
std::string OnPath(const std::string& program) {
  const char* path = std::getenv("PATH");
  for (absl::string_view dir : absl::StrSplit(path != nullptr ? path : "/usr/bin:/bin", ':')) {
    const std::string candidate = absl::StrCat(dir, "/", program);
    if (!dir.empty() && access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return "";
}

size_t AppendBody(char* data, size_t size, size_t count, void* body) {
  static_cast<std::string*>(body)->append(data, size * count);
  return size * count;
}

// GET `url` with libcurl: the body of a 200 answer.
absl::StatusOr<std::string> HttpGet(const std::string& url) {
  CURL* curl = curl_easy_init();
  if (curl == nullptr) return absl::InternalError("curl_easy_init failed");
  std::string body;
  curl_easy_setopt(curl, CURLOPT_URL, url.c_str());
  curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, AppendBody);
  curl_easy_setopt(curl, CURLOPT_WRITEDATA, &body);
  curl_easy_setopt(curl, CURLOPT_TIMEOUT_MS, 5000L);
  curl_easy_setopt(curl, CURLOPT_NOSIGNAL, 1L);
  const CURLcode code = curl_easy_perform(curl);
  long status = 0;
  curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &status);
  curl_easy_cleanup(curl);
  if (code != CURLE_OK) return absl::UnavailableError(absl::StrCat("GET ", url, ": ", curl_easy_strerror(code)));
  if (status != 200) return absl::UnavailableError(absl::StrCat("GET ", url, ": HTTP ", status, ": ", body));
  return body;
}

std::string UrlEscape(const std::string& text) {
  char* escaped = curl_easy_escape(nullptr, text.c_str(), static_cast<int>(text.size()));
  std::string out = escaped != nullptr ? escaped : "";
  curl_free(escaped);
  return out;
}

// A real Prometheus server scraping `targets` (job name -> HOST:PORT list) every second, its
// TSDB in `dir`. Killed with its ChildProcess.
class PrometheusServer {
 public:
  static absl::StatusOr<std::unique_ptr<PrometheusServer>> Start(
      const std::string& binary, const std::string& dir, const std::map<std::string, std::vector<std::string>>& targets) {
    auto server = std::unique_ptr<PrometheusServer>(new PrometheusServer());
    server->port_ = FreePort();
    const std::string config = dir + "/prometheus.yml";
    {
      std::ofstream out(config);
      out << "global:\n  scrape_interval: 1s\n  scrape_timeout: 1s\n  evaluation_interval: 1s\n"
          << "scrape_configs:\n";
      for (const auto& [job, addresses] : targets) {
        out << "  - job_name: " << job << "\n    static_configs:\n      - targets:\n";
        for (const std::string& a : addresses) out << "          - '" << a << "'\n";
      }
    }
    ChildProcess::Options options;
    options.argv = {binary,
                    "--config.file=" + config,
                    "--storage.tsdb.path=" + dir + "/prometheus-data",
                    absl::StrCat("--web.listen-address=127.0.0.1:", server->port_),
                    "--log.level=warn"};
    options.log_path = dir + "/prometheus.log";
    auto child = ChildProcess::Start(options);
    if (!child.ok()) return child.status();
    server->process_ = *std::move(child);
    const absl::Time deadline = absl::Now() + absl::Seconds(20);
    while (!HttpGet(server->url("/-/ready")).ok()) {
      if (!server->process_->Running()) {
        return absl::InternalError(absl::StrCat("prometheus exited; log:\n", ReadWhole(options.log_path)));
      }
      if (absl::Now() > deadline) return absl::DeadlineExceededError("prometheus was not ready after 20 s");
      absl::SleepFor(absl::Milliseconds(50));
    }
    return server;
  }

  std::string url(const std::string& path) const { return absl::StrCat("http://127.0.0.1:", port_, path); }

  // The instant vector `expr` evaluates to now: each sample's labels and value.
  absl::StatusOr<std::vector<std::pair<std::map<std::string, std::string>, double>>> Query(const std::string& expr) {
    auto body = HttpGet(url("/api/v1/query?query=" + UrlEscape(expr)));
    if (!body.ok()) return body.status();
    const nlohmann::json answer = nlohmann::json::parse(*body, nullptr, /*allow_exceptions=*/false);
    if (answer.is_discarded() || answer.value("status", "") != "success" ||
        answer["data"].value("resultType", "") != "vector") {
      return absl::InternalError(absl::StrCat("query ", expr, ": ", *body));
    }
    std::vector<std::pair<std::map<std::string, std::string>, double>> samples;
    for (const nlohmann::json& r : answer["data"]["result"]) {
      double value = 0;
      if (!absl::SimpleAtod(r["value"][1].get<std::string>(), &value)) {
        return absl::InternalError(absl::StrCat("query ", expr, ": value in ", *body));
      }
      samples.emplace_back(r["metric"].get<std::map<std::string, std::string>>(), value);
    }
    return samples;
  }

  // The one sample `expr` evaluates to.
  absl::StatusOr<double> QueryOne(const std::string& expr) {
    auto samples = Query(expr);
    if (!samples.ok()) return samples.status();
    if (samples->size() != 1) {
      return absl::NotFoundError(absl::StrCat("query ", expr, ": ", samples->size(), " samples, wanted 1"));
    }
    return samples->front().second;
  }

 private:
  PrometheusServer() = default;
  std::unique_ptr<ChildProcess> process_;
  int port_ = 0;
};

// `promtool check metrics` on `text` (its lint: names, units, help, types): exit code and output.
std::pair<int, std::string> PromtoolCheck(const std::string& promtool, const std::string& text, const std::string& dir,
                                          const std::string& name) {
  const std::string input = absl::StrCat(dir, "/", name, ".metrics");
  const std::string log = absl::StrCat(dir, "/", name, ".promtool");
  std::ofstream(input, std::ios::binary) << text;
  ChildProcess::Options options;
  options.argv = {"/bin/sh", "-c", "exec \"$0\" check metrics < \"$1\"", promtool, input};
  options.log_path = log;
  auto child = ChildProcess::Start(options);
  if (!child.ok()) return {-1, std::string(child.status().message())};
  const std::optional<int> code = (*child)->WaitForExit(absl::Seconds(20));
  return {code.value_or(-1), ReadWhole(log)};
}

// The TCP ports process `pid` listens on (its sockets in /proc/PID/fd against /proc/net/tcp*).
std::set<int> ListeningPorts(pid_t pid) {
  std::set<std::string> inodes;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(absl::StrCat("/proc/", pid, "/fd"), ec)) {
    const std::string target = std::filesystem::read_symlink(entry.path(), ec).string();
    if (absl::StartsWith(target, "socket:[")) inodes.insert(target.substr(8, target.size() - 9));
  }
  std::set<int> ports;
  for (const char* table : {"/proc/net/tcp", "/proc/net/tcp6"}) {
    std::istringstream lines(ReadWhole(table));
    std::string line;
    std::getline(lines, line);  // the header
    while (std::getline(lines, line)) {
      std::vector<std::string> fields = absl::StrSplit(line, ' ', absl::SkipEmpty());
      // sl local_address rem_address st tx_queue:rx_queue tr:tm->when retrnsmt uid timeout inode
      if (fields.size() < 10 || fields[3] != "0A" || !inodes.count(fields[9])) continue;  // 0A: LISTEN
      ports.insert(static_cast<int>(std::stoul(fields[1].substr(fields[1].rfind(':') + 1), nullptr, 16)));
    }
  }
  return ports;
}

int PortOf(const std::string& address) { return std::stoi(address.substr(address.rfind(':') + 1)); }

TEST(IntegrationMetrics, PrometheusScrapesWhatAKnownJobMustCount) {
  const std::string prometheus = OnPath("prometheus");
  const std::string promtool = OnPath("promtool");
  ASSERT_FALSE(prometheus.empty() || promtool.empty())
      << "prometheus or promtool not on PATH: deploy/setup.sh installs Debian's prometheus package";
  Cluster cluster;
  const int coordinator_port = FreePort();
  const int worker_ports[2] = {FreePort(), FreePort()};
  IT_ASSERT_OK(cluster.StartCoordinator(0, "127.0.0.1:0",
                                        {"--metrics-listen", absl::StrCat("127.0.0.1:", coordinator_port)}));
  IT_ASSERT_OK(cluster.AddWorkers(1, 2, {"--metrics-listen", absl::StrCat("127.0.0.1:", worker_ports[0])}));
  IT_ASSERT_OK(cluster.AddWorkers(1, 1, {"--metrics-listen", absl::StrCat("localhost:", worker_ports[1])}));
  IT_ASSERT_OK_AND_ASSIGN(
      auto server, PrometheusServer::Start(prometheus, cluster.dir(),
                                           {{"erpo-coordinator", {absl::StrCat("127.0.0.1:", coordinator_port)}},
                                            {"erpo-worker",
                                             {absl::StrCat("127.0.0.1:", worker_ports[0]),
                                              absl::StrCat("127.0.0.1:", worker_ports[1])}}}));
  IT_ASSERT_OK(cluster.WaitForWorkers(2, absl::Seconds(20)));

  JobParams job;
  job.env = "frozenlake/level1";
  job.base = "frozenlake/base";
  job.params = {{"max_iterations", absl::StrCat(kIterations)},
                {"batch_size", absl::StrCat(kBatchSize)},
                {"shard_size", absl::StrCat(kShardSize)}};
  job.seed = 7;
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, absl::Seconds(60)));
  ASSERT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  ASSERT_EQ(done.iterations(), kIterations);
  const double ended = absl::ToDoubleSeconds(absl::Now() - absl::UnixEpoch());

  // Until every target is up and has been scraped since the job ended, and three times in the
  // last minute (rate() below wants two samples). timestamp() of the selector itself: of an
  // expression it would be the evaluation's time.
  const absl::Time deadline = absl::Now() + absl::Seconds(20);
  while (true) {
    auto oldest = server->QueryOne(
        "min(timestamp(up)) and on() (count(up == 1) == 3) and on() (min(count_over_time(up[1m])) >= 3)");
    if (oldest.ok() && *oldest > ended) break;
    ASSERT_LT(absl::Now(), deadline) << "Prometheus has not scraped all three targets since the job ended: "
                                     << (oldest.ok() ? absl::StrCat(*oldest) : oldest.status().ToString())
                                     << "; its log: " << ReadWhole(cluster.dir() + "/prometheus.log");
    absl::SleepFor(absl::Milliseconds(200));
  }
  auto value = [&](const std::string& expr) -> double {
    auto v = server->QueryOne(expr);
    EXPECT_TRUE(v.ok()) << v.status();
    return v.ok() ? *v : -1;
  };
  // What the job says, exactly.
  EXPECT_EQ(value("erpo_iterations_total"), kIterations);
  EXPECT_EQ(value("erpo_episodes_total"), kIterations * kBatchSize);
  EXPECT_EQ(value("erpo_env_steps_total"), static_cast<double>(done.total_env_steps()));
  EXPECT_GT(done.total_env_steps(), kIterations * kBatchSize);  // the steps are not the episodes
  EXPECT_EQ(value("erpo_results_total{outcome=\"accepted\"}"), kIterations * kShards);
  EXPECT_EQ(value("erpo_results_total{outcome=\"rejected\"}"), 0);
  EXPECT_EQ(value("erpo_iterations_sampled_here_total"), 0);
  EXPECT_EQ(value("erpo_iteration_duration_seconds_count"), kIterations);
  // A transaction each; iterations queued while one ran are committed together.
  EXPECT_GE(value("erpo_store_commit_duration_seconds_count"), 1);
  EXPECT_LE(value("erpo_store_commit_duration_seconds_count"), kIterations);
  EXPECT_EQ(value("erpo_rpc_duration_seconds_count{method=\"SubmitJob\"}"), 1);
  EXPECT_GE(value("erpo_rpc_duration_seconds_count{method=\"GetJob\"}"), 1);
  EXPECT_EQ(value("erpo_jobs{state=\"done\"}"), 1);
  EXPECT_EQ(value("sum(erpo_jobs)"), 1);
  EXPECT_EQ(value("erpo_workers_connected"), 2);
  EXPECT_EQ(value("erpo_slots_connected"), 3);
  EXPECT_EQ(value("erpo_shards_pending"), 0);
  EXPECT_EQ(value("erpo_leases_outstanding"), 0);
  // Every shard leased at least once; copies and re-offers only add.
  EXPECT_GE(value("erpo_leases_offered_total"), kIterations * kShards);
  EXPECT_EQ(value("erpo_leases_offered_total - erpo_leases_duplicated_total - erpo_leases_reoffered_total"),
            kIterations * kShards);
  // The workers served every accepted result, sampled every committed step, and were busy.
  EXPECT_GE(value("sum(erpo_worker_shards_served_total)"), kIterations * kShards);
  EXPECT_GE(value("sum(erpo_worker_env_steps_total)"), static_cast<double>(done.total_env_steps()));
  EXPECT_GE(value("sum(erpo_worker_episodes_total)"), kIterations * kBatchSize);
  EXPECT_GT(value("sum(erpo_worker_busy_seconds_total)"), 0);
  EXPECT_EQ(value("sum(erpo_worker_slots)"), 3);
  EXPECT_EQ(value("sum(erpo_worker_connected)"), 2);
  EXPECT_EQ(value("sum(erpo_worker_leases_failed_total)"), 0);
  EXPECT_GT(value("erpo_wire_bytes_total{direction=\"received\"}"), 0);
  EXPECT_GT(value("erpo_wire_bytes_total{direction=\"sent\"}"), 0);
  EXPECT_GT(value("min(erpo_worker_wire_bytes_total{direction=\"sent\"})"), 0);
  // The busy fraction as docs/METRICS.md computes it: a share of the slots' time.
  const double busy = value(
      "sum(rate(erpo_worker_busy_seconds_total[1m])) / sum(erpo_worker_slots)");
  EXPECT_GE(busy, 0);
  EXPECT_LE(busy, 1);

  // Each process's /metrics passes promtool's checks.
  for (const auto& [name, port] : {std::pair<std::string, int>("coordinator", coordinator_port),
                                   std::pair<std::string, int>("worker", worker_ports[0])}) {
    IT_ASSERT_OK_AND_ASSIGN(const std::string text, HttpGet(absl::StrCat("http://127.0.0.1:", port, "/metrics")));
    EXPECT_TRUE(absl::StrContains(text, name == "coordinator" ? "# TYPE erpo_iterations_total counter"
                                                              : "# TYPE erpo_worker_busy_seconds_total counter"))
        << text;
    const auto [code, output] = PromtoolCheck(promtool, text, cluster.dir(), name);
    EXPECT_EQ(code, 0) << "promtool check metrics on the " << name << "'s /metrics:\n" << output;
  }
}

TEST(IntegrationMetrics, NoMetricsPortWithoutTheFlag) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK(cluster.AddWorkers(1));
  IT_ASSERT_OK(cluster.WaitForWorkers(1, absl::Seconds(20)));
  // gRPC's own listeners only (it opens two for 127.0.0.1:0, on two ports); none answers HTTP.
  const std::set<int> plain = ListeningPorts(cluster.coordinator().process().pid());
  EXPECT_TRUE(plain.count(PortOf(cluster.coordinator().address()))) << cluster.coordinator().address();
  for (const int port : plain) {
    EXPECT_FALSE(HttpGet(absl::StrCat("http://127.0.0.1:", port, "/metrics")).ok()) << port;
  }
  EXPECT_EQ(ListeningPorts(cluster.worker(0).pid()), std::set<int>());

  // With it, the metrics port besides (and the listing above is not blind to it).
  Cluster with;
  const int coordinator_metrics = FreePort();
  const int worker_metrics = FreePort();
  IT_ASSERT_OK(with.StartCoordinator(0, "127.0.0.1:0", {"--metrics-listen", absl::StrCat("127.0.0.1:", coordinator_metrics)}));
  IT_ASSERT_OK(with.AddWorkers(1, 1, {"--metrics-listen", absl::StrCat("127.0.0.1:", worker_metrics)}));
  IT_ASSERT_OK(with.WaitForWorkers(1, absl::Seconds(20)));
  const std::set<int> metered = ListeningPorts(with.coordinator().process().pid());
  EXPECT_EQ(metered.size(), plain.size() + 1);
  EXPECT_TRUE(metered.count(coordinator_metrics));
  EXPECT_TRUE(HttpGet(absl::StrCat("http://127.0.0.1:", coordinator_metrics, "/metrics")).ok());
  // The worker's endpoint starts before it connects; WaitForWorkers saw it connected.
  EXPECT_EQ(ListeningPorts(with.worker(0).pid()), std::set<int>({worker_metrics}));
}

// Runs `argv` to its exit: the code and what it wrote.
std::pair<int, std::string> RunToExit(const std::vector<std::string>& argv, const std::string& log) {
  ChildProcess::Options options;
  options.argv = argv;
  options.log_path = log;
  auto child = ChildProcess::Start(options);
  if (!child.ok()) return {-1, std::string(child.status().message())};
  const std::optional<int> code = (*child)->WaitForExit(absl::Seconds(20));
  return {code.value_or(-1), ReadWhole(log)};
}

TEST(IntegrationMetrics, BadAddressIsAUsageErrorAndAPortInUseAClearError) {
  Cluster cluster;
  int n = 0;
  for (const char* bad : {"9431", "127.0.0.1", "127.0.0.1:65536", "metrics.example:9431", "[::1]9431", "1.2.3:80"}) {
    for (const std::vector<std::string>& argv :
         {std::vector<std::string>{CoordinatorBinary(), "--state-dir", cluster.state_dir(), "--metrics-listen", bad},
          std::vector<std::string>{WorkerBinary(), "--metrics-listen", bad}}) {
      const std::string& binary = argv[0];
      const auto [code, output] = RunToExit(argv, absl::StrCat(cluster.dir(), "/bad-", n++, ".log"));
      EXPECT_EQ(code, 2) << binary << " --metrics-listen " << bad << ": " << output;
      EXPECT_TRUE(absl::StrContains(output, "--metrics-listen") && absl::StrContains(output, "HOST:PORT"))
          << output;
    }
  }
  // A port another socket listens on.
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof address;
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
  ASSERT_EQ(listen(fd, 1), 0);
  ASSERT_EQ(getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length), 0);
  const std::string taken = absl::StrCat("127.0.0.1:", ntohs(address.sin_port));
  const auto [coordinator_code, coordinator_output] =
      RunToExit({CoordinatorBinary(), "--listen", "127.0.0.1:0", "--state-dir", cluster.state_dir(), "--metrics-listen", taken},
                cluster.dir() + "/taken-coordinator.log");
  EXPECT_EQ(coordinator_code, 1) << coordinator_output;
  EXPECT_TRUE(absl::StrContains(coordinator_output, "cannot serve metrics on " + taken + ": Address already in use"))
      << coordinator_output;
  const auto [worker_code, worker_output] =
      RunToExit({WorkerBinary(), "--coordinator", "127.0.0.1:1", "--metrics-listen", taken},
                cluster.dir() + "/taken-worker.log");
  EXPECT_EQ(worker_code, 1) << worker_output;
  EXPECT_TRUE(absl::StrContains(worker_output, "cannot serve metrics on " + taken + ": Address already in use"))
      << worker_output;
  close(fd);
}

}  // namespace
}  // namespace erpo::integration
