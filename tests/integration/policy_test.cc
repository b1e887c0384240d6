// Fetching policies from a real coordinator: the CLI's file formats and --which, and a 10^6-state
// policy streamed in chunks under gRPC's default 4 MiB message limit.
#include <sys/resource.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The JSON file's table, checking its keys.
void ParseJsonPolicy(const std::string& path, int states, int actions, std::vector<double>* out) {
  const nlohmann::json j = nlohmann::json::parse(ReadFile(path), nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << path << " is not JSON";
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j.value("format", ""), "erpo-policy-v1");
  EXPECT_EQ(j.value("states", -1), states);
  EXPECT_EQ(j.value("actions", -1), actions);
  ASSERT_TRUE(j.contains("probabilities") && j["probabilities"].is_array());
  ASSERT_EQ(j["probabilities"].size(), static_cast<size_t>(states));
  out->clear();
  for (const auto& row : j["probabilities"]) {
    ASSERT_TRUE(row.is_array());
    ASSERT_EQ(row.size(), static_cast<size_t>(actions));
    for (const auto& v : row) out->push_back(v.get<double>());
  }
}

TEST(IntegrationPolicyCli, FormatsAndWhich) {
  JobParams job;
  job.env = "frozenlake/level1";
  job.base = "frozenlake/base";
  // pi_old still weighs in pi_train; no guard, so the result is pi_train and watch exits 0.
  job.params = {{"max_iterations", "3"}, {"guard", "0"}};
  job.seed = 2;
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK(cluster.AddWorkers(1));
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), job.ToSpec()));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, absl::Seconds(60)));
  ASSERT_EQ(done.state(), v1::JOB_STATE_DONE);
  IT_ASSERT_OK_AND_ASSIGN(const Policy train, FetchPolicy(cluster.stub(), id, v1::POLICY_WHICH_TRAIN));
  constexpr int kStates = 64, kActions = 4;
  const std::string address = cluster.coordinator().address();
  auto policy_get = [&](const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"--coordinator", address, "policy", "get", id};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunCli(args, cluster.dir());
  };

  // JSON: the exact doubles of GetPolicy.
  const std::string json_path = cluster.dir() + "/train.json";
  CommandResult r = policy_get({"-o", json_path});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<double> from_json;
  ASSERT_NO_FATAL_FAILURE(ParseJsonPolicy(json_path, kStates, kActions, &from_json));
  EXPECT_EQ(from_json, train.probabilities);

  // CSV: a comment line, then one line per state.
  const std::string csv_path = cluster.dir() + "/train.csv";
  r = policy_get({"-o", csv_path});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  {
    std::vector<std::string> lines = absl::StrSplit(ReadFile(csv_path), '\n', absl::SkipEmpty());
    ASSERT_EQ(lines.size(), static_cast<size_t>(kStates + 1));
    EXPECT_EQ(lines[0][0], '#');
    for (int s = 0; s < kStates; ++s) {
      std::vector<std::string> cells = absl::StrSplit(lines[static_cast<size_t>(s + 1)], ',');
      ASSERT_EQ(cells.size(), static_cast<size_t>(kActions)) << "row " << s;
      for (int a = 0; a < kActions; ++a) {
        double v = 0;
        ASSERT_TRUE(absl::SimpleAtod(cells[static_cast<size_t>(a)], &v)) << cells[static_cast<size_t>(a)];
        EXPECT_NEAR(v, train.probabilities[static_cast<size_t>(s * kActions + a)], 1e-9);
      }
    }
  }

  // NPY: version 1.0, little-endian float64, C order, shape (64, 4): the doubles themselves.
  const std::string npy_path = cluster.dir() + "/train.npy";
  r = policy_get({"-o", npy_path});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  {
    const std::string bytes = ReadFile(npy_path);
    ASSERT_GE(bytes.size(), 10u);
    ASSERT_EQ(bytes.substr(0, 6), "\x93NUMPY");
    EXPECT_EQ(bytes[6], 1);
    EXPECT_EQ(bytes[7], 0);
    const size_t header_len = static_cast<unsigned char>(bytes[8]) | (static_cast<size_t>(static_cast<unsigned char>(bytes[9])) << 8);
    ASSERT_GE(bytes.size(), 10 + header_len);
    const std::string header = bytes.substr(10, header_len);
    EXPECT_NE(header.find("'descr': '<f8'"), std::string::npos) << header;
    EXPECT_NE(header.find("'fortran_order': False"), std::string::npos) << header;
    EXPECT_NE(header.find("'shape': (64, 4)"), std::string::npos) << header;
    EXPECT_EQ((10 + header_len) % 16, 0u) << "NumPy wants the data aligned";
    ASSERT_EQ(bytes.size(), 10 + header_len + sizeof(double) * kStates * kActions);
    for (int i = 0; i < kStates * kActions; ++i) {
      double v = 0;
      std::memcpy(&v, bytes.data() + 10 + header_len + sizeof(double) * static_cast<size_t>(i), sizeof v);
      EXPECT_EQ(v, train.probabilities[static_cast<size_t>(i)]) << "entry " << i;
    }
  }

  // --which: train mixes pi_old into pi_new, so they differ; greedy is one-hot on train's
  // most probable action (lowest id on ties).
  std::vector<double> train_cli, new_cli, greedy_cli;
  r = policy_get({"--which", "train", "--format", "json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  {
    std::ofstream(cluster.dir() + "/stdout-train.json") << r.out;
    ASSERT_NO_FATAL_FAILURE(ParseJsonPolicy(cluster.dir() + "/stdout-train.json", kStates, kActions, &train_cli));
  }
  const std::string new_path = cluster.dir() + "/new.json";
  const std::string greedy_path = cluster.dir() + "/greedy.json";
  r = policy_get({"--which", "new", "-o", new_path});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = policy_get({"--which", "greedy", "-o", greedy_path});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_NO_FATAL_FAILURE(ParseJsonPolicy(new_path, kStates, kActions, &new_cli));
  ASSERT_NO_FATAL_FAILURE(ParseJsonPolicy(greedy_path, kStates, kActions, &greedy_cli));
  EXPECT_EQ(train_cli, train.probabilities);
  IT_ASSERT_OK_AND_ASSIGN(const Policy new_rpc, FetchPolicy(cluster.stub(), id, v1::POLICY_WHICH_NEW));
  EXPECT_EQ(new_cli, new_rpc.probabilities);
  EXPECT_NE(new_cli, train_cli) << "pi_new equals pi_train after 3 iterations";
  for (int s = 0; s < kStates; ++s) {
    const auto row = train_cli.begin() + s * kActions;
    const int best = static_cast<int>(std::max_element(row, row + kActions) - row);
    for (int a = 0; a < kActions; ++a) {
      EXPECT_EQ(greedy_cli[static_cast<size_t>(s * kActions + a)], a == best ? 1.0 : 0.0)
          << "state " << s << " action " << a;
    }
  }
  // watch of a finished job: every committed iteration, then the final state.
  r = RunCli({"--coordinator", address, "watch", id, "--output", "json"}, cluster.dir());
  EXPECT_EQ(r.exit_code, 0) << r.err;
  {
    std::vector<std::string> lines = absl::StrSplit(r.out, '\n', absl::SkipEmpty());
    ASSERT_EQ(lines.size(), 4u) << r.out;
    for (int i = 0; i < 3; ++i) {
      const nlohmann::json e = nlohmann::json::parse(lines[static_cast<size_t>(i)], nullptr, false);
      EXPECT_EQ(e.value("type", ""), "iteration");
      EXPECT_EQ(e.value("iteration", -1), i);
    }
    const nlohmann::json last = nlohmann::json::parse(lines[3], nullptr, false);
    EXPECT_EQ(last.value("state", ""), "done") << lines[3];
    EXPECT_EQ(last.value("job_id", ""), id);
  }
  r = RunCli({"--coordinator", address, "list"}, cluster.dir());
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find(id), std::string::npos) << r.out;
  // A bad --which is a usage error, not a request.
  r = policy_get({"--which", "best"});
  EXPECT_EQ(r.exit_code, 2);
}

// Peak resident memory of a process (kB), from /proc; -1 if unreadable.
int64_t PeakRssKb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmHWM:", 0) == 0) {
      int64_t kb = -1;
      std::istringstream(line.substr(6)) >> kb;
      return kb;
    }
  }
  return -1;
}

// `submit --job FILE` is the same job as the flags it mirrors: the same policy bit for bit.
TEST(IntegrationPolicyCli, JobFileSubmitsTheSameJobAsFlags) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK(cluster.AddWorkers(1));
  const std::string address = cluster.coordinator().address();
  const std::string job_file = cluster.dir() + "/job.json";
  std::ofstream(job_file) << R"({"env": "cliffwalking/level2", "base": "cliffwalking/base", "seed": 7,
                                 "set": {"max_iterations": 6, "alpha": "3"}})";
  auto submit = [&](std::vector<std::string> args) {
    args.insert(args.begin(), {"--coordinator", address, "submit"});
    args.insert(args.end(), {"--wait", "--output", "json"});
    const CommandResult r = RunCli(args, cluster.dir());
    EXPECT_EQ(r.exit_code, 0) << r.err;
    const std::string last = r.out.substr(r.out.rfind('{'));
    return nlohmann::json::parse(last, nullptr, false).value("job_id", std::string());
  };
  const std::string from_file = submit({"--job", job_file});
  const std::string from_flags = submit({"--env", "cliffwalking/level2", "--base", "cliffwalking/base", "--seed", "7",
                                         "--set", "max_iterations=6", "--set", "alpha=3"});
  ASSERT_FALSE(from_file.empty());
  ASSERT_FALSE(from_flags.empty());
  IT_ASSERT_OK_AND_ASSIGN(const Policy a, FetchPolicy(cluster.stub(), from_file));
  IT_ASSERT_OK_AND_ASSIGN(const Policy b, FetchPolicy(cluster.stub(), from_flags));
  EXPECT_EQ(a.iteration, 6);
  EXPECT_EQ(DifferingEntries(a, b), 0);
  // A key the file does not know is a usage error naming it.
  std::ofstream(cluster.dir() + "/bad.json") << R"({"env": "cliffwalking/level2", "bas": "x"})";
  const CommandResult bad = RunCli({"--coordinator", address, "submit", "--job", cluster.dir() + "/bad.json"}, cluster.dir());
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("'bas'"), std::string::npos) << bad.err;
}

TEST(IntegrationLargePolicy, MillionStatePolicyStreamsInChunks) {
  constexpr int kStates = 1000 * 1000, kActions = 4;
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK(cluster.AddWorkers(1, /*threads=*/2));
  v1::JobSpec spec;
  spec.mutable_env()->set_catalogue_name("gridworld/1000x1000");
  v1::PolicyTable* base = spec.mutable_base_policy();
  base->set_states(kStates);
  base->set_actions(kActions);
  base->mutable_probabilities()->Resize(kStates * kActions, 1.0 / kActions);
  (*spec.mutable_params())["max_iterations"] = "1";
  spec.set_evaluate(false);
  ASSERT_LT(spec.ByteSizeLong(), 64u << 20) << "the request must fit the coordinator's 64 MiB limit";

  const absl::Time t0 = absl::Now();
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), spec));
  spec.Clear();
  const absl::Time t1 = absl::Now();
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, absl::Seconds(90)));
  const absl::Time t2 = absl::Now();
  ASSERT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  EXPECT_EQ(done.iterations(), 1);

  // Fetch over a channel with gRPC's default 4 MiB receive limit: the chunks must respect it.
  auto channel = grpc::CreateChannel(cluster.coordinator().address(), grpc::InsecureChannelCredentials());
  auto stub = v1::ErpoService::NewStub(channel);
  IT_ASSERT_OK_AND_ASSIGN(const Policy policy, FetchPolicy(*stub, id));
  const absl::Time t3 = absl::Now();
  EXPECT_EQ(policy.states, kStates);
  EXPECT_EQ(policy.actions, kActions);
  EXPECT_EQ(policy.iteration, 1);
  EXPECT_GT(policy.chunks, 8) << "32 MB cannot come in few messages under 4 MiB";
  ASSERT_EQ(policy.probabilities.size(), static_cast<size_t>(kStates) * kActions);
  int64_t bad_rows = 0;
  for (int s = 0; s < kStates; ++s) {
    double sum = 0;
    for (int a = 0; a < kActions; ++a) sum += policy.probabilities[static_cast<size_t>(s) * kActions + a];
    if (!(std::abs(sum - 1.0) <= 1e-9)) ++bad_rows;
  }
  EXPECT_EQ(bad_rows, 0) << "rows that do not sum to 1";

  // The CLI writes an .npy as the chunks arrive: the same doubles, after the header; a fetch
  // that fails leaves neither the file nor a temporary one behind.
  const std::string npy_path = cluster.dir() + "/large.npy";
  CommandResult r = RunCli({"--coordinator", cluster.coordinator().address(), "policy", "get", id, "-o", npy_path},
                           cluster.dir());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  {
    const std::string bytes = ReadFile(npy_path);
    const size_t data = bytes.size() - sizeof(double) * policy.probabilities.size();
    ASSERT_GE(bytes.size(), sizeof(double) * policy.probabilities.size() + 64);
    EXPECT_NE(bytes.substr(0, data).find("'shape': (1000000, 4)"), std::string::npos);
    EXPECT_EQ(std::memcmp(bytes.data() + data, policy.probabilities.data(), bytes.size() - data), 0);
  }
  const std::string missing_path = cluster.dir() + "/missing.npy";
  r = RunCli({"--coordinator", cluster.coordinator().address(), "policy", "get", "job-00000000000000ff", "-o",
              missing_path},
             cluster.dir());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("job-00000000000000ff"), std::string::npos) << r.err;
  for (const auto& entry : std::filesystem::directory_iterator(cluster.dir())) {
    EXPECT_EQ(entry.path().filename().string().rfind("missing.npy", 0), std::string::npos) << entry.path();
  }

  const int64_t coordinator_kb = PeakRssKb(cluster.coordinator().process().pid());
  const int64_t worker_kb = PeakRssKb(cluster.worker(0).pid());
  std::cout << "[large policy] submit " << absl::FormatDuration(t1 - t0) << ", run "
            << absl::FormatDuration(t2 - t1) << ", fetch " << absl::FormatDuration(t3 - t2) << " in "
            << policy.chunks << " chunks; peak RSS coordinator " << coordinator_kb / 1024 << " MiB, worker "
            << worker_kb / 1024 << " MiB\n";
  ::testing::Test::RecordProperty("coordinator_peak_rss_kb", std::to_string(coordinator_kb));
  ::testing::Test::RecordProperty("worker_peak_rss_kb", std::to_string(worker_kb));
}

}  // namespace
}  // namespace erpo::integration
