// erpo-soak: a real cluster (one erpo-coordinator, N erpo-worker processes on loopback) kept
// busy for a long time while workers are SIGKILLed at random and replaced. It keeps `--jobs`
// jobs running (a new one is submitted whenever one ends), kills a random worker every
// `--kill-every` seconds on average and starts a replacement at once, samples the
// coordinator's resident memory every second, and times every RPC it makes. At the end it
// lets the running jobs finish and prints what happened: jobs submitted, completed and
// failed, the coordinator's lease and result counters (ListJobs), resident memory at start,
// after warm-up, at the end of the load, after the drain and at its peak with a verdict on
// growth, and the latency percentiles of each RPC.
//
// Every job is one of a pool of `--specs` small catalogue jobs drawn from the seed; each
// spec's policy is first computed in process (`erpo run`), and every job that completes must
// end with exactly that policy (GetPolicy, bit for bit). Exit status: 0 when every job
// completed with its expected policy, 1 when one failed, differed or did not finish, 2 for a
// usage error. One thread: the processes are its children (they die with it).
//
// Usage: erpo-soak [--jobs N] [--workers N] [--threads T] [--minutes M | --seconds S]
//                  [--kill-every SECONDS] [--seed N] [--specs N] [--lease-timeout SECONDS]
//                  [--dir DIR] [--keep]
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "base/status_macros.h"
#include "tests/integration/cluster.h"

namespace erpo::soak {
namespace {

using integration::ChildProcess;
using integration::Coordinator;
using integration::JobParams;
using integration::Policy;

constexpr char kUsage[] =
    "Usage: erpo-soak [--jobs N] [--workers N] [--threads T] [--minutes M | --seconds S]\n"
    "                 [--kill-every SECONDS] [--seed N] [--specs N] [--lease-timeout SECONDS]\n"
    "                 [--dir DIR] [--keep]\n"
    "  --jobs N             jobs kept running at once (default 32)\n"
    "  --workers N          workers kept alive (default 4)\n"
    "  --threads T          threads per worker (default 1)\n"
    "  --minutes M          length of the load phase (default 10); or --seconds S\n"
    "  --kill-every S       mean seconds between worker kills, 0 for none (default 5)\n"
    "  --seed N             seeds the job mix, the kill times and the victims (default 1)\n"
    "  --specs N            distinct job specs in the pool, each checked in process (default 8)\n"
    "  --lease-timeout S    the coordinator's lease deadline (default 2)\n"
    "  --dir DIR            state and logs here (default a new directory under $TMPDIR)\n"
    "  --keep               keep the directory (it is always kept on failure)\n";

struct Options {
  int jobs = 32;
  int workers = 4;
  int threads = 1;
  double seconds = 600;
  double kill_every = 5;
  uint64_t seed = 1;
  int specs = 8;
  double lease_timeout = 2;
  std::string dir;
  bool keep = false;
};

int UsageError(const std::string& message) {
  std::cerr << "erpo-soak: " << message << "\n" << kUsage;
  return 2;
}

// Parses argv into `options`; nullopt when they are fine, else the exit code.
std::optional<int> ParseFlags(int argc, char** argv, Options& options) {
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (flag == "--keep") {
      options.keep = true;
      continue;
    }
    if (i + 1 >= argc) return UsageError(absl::StrCat(flag, " needs a value"));
    const std::string value = argv[++i];
    bool ok = true;
    double minutes = 0;
    if (flag == "--jobs") {
      ok = absl::SimpleAtoi(value, &options.jobs) && options.jobs >= 1 && options.jobs <= 1000;
    } else if (flag == "--workers") {
      ok = absl::SimpleAtoi(value, &options.workers) && options.workers >= 1 &&
           options.workers <= 64;
    } else if (flag == "--threads") {
      ok = absl::SimpleAtoi(value, &options.threads) && options.threads >= 1 &&
           options.threads <= 256;
    } else if (flag == "--minutes") {
      ok = absl::SimpleAtod(value, &minutes) && minutes > 0 && minutes <= 24 * 60;
      options.seconds = minutes * 60;
    } else if (flag == "--seconds") {
      ok = absl::SimpleAtod(value, &options.seconds) && options.seconds > 0 &&
           options.seconds <= 86400;
    } else if (flag == "--kill-every") {
      ok = absl::SimpleAtod(value, &options.kill_every) && options.kill_every >= 0;
    } else if (flag == "--seed") {
      ok = absl::SimpleAtoi(value, &options.seed);
    } else if (flag == "--specs") {
      ok = absl::SimpleAtoi(value, &options.specs) && options.specs >= 1 && options.specs <= 100;
    } else if (flag == "--lease-timeout") {
      ok = absl::SimpleAtod(value, &options.lease_timeout) && options.lease_timeout >= 0.1;
    } else if (flag == "--dir") {
      options.dir = value;
    } else {
      return UsageError(absl::StrCat("unknown flag ", flag));
    }
    if (!ok) return UsageError(absl::StrCat("bad value for ", flag, ": ", value));
  }
  return std::nullopt;
}

// Draws by hand from mt19937_64 (whose sequence the standard fixes), not through <random>'s
// distributions, so a seed means the same run everywhere.
class Draws {
 public:
  explicit Draws(uint64_t seed) : rng_(seed) {}
  uint64_t Below(uint64_t n) { return rng_() % n; }
  double Unit() { return static_cast<double>(rng_() >> 11) * 0x1.0p-53; }  // [0, 1)

 private:
  std::mt19937_64 rng_;
};

// The pool: small catalogue levels of the three fast families, with a seed and an iteration
// budget drawn per spec, so jobs last from under a second to several under load.
std::vector<JobParams> SpecPool(int count, Draws& draws) {
  struct Level {
    const char* env;
    const char* base;
  };
  static constexpr Level kLevels[] = {
      {"frozenlake/level1", "frozenlake/base"},
      {"frozenlake/level2", "frozenlake/base"},
      {"frozenlake/level3", "frozenlake/base"},
      {"cliffwalking/level1", "cliffwalking/base"},
      {"cliffwalking/level2", "cliffwalking/base"},
      {"cliffwalking/level3", "cliffwalking/base"},
      {"taxi/level1", "taxi/base"},
      {"taxi/level2", "taxi/base"},
      {"taxi/level3", "taxi/base"},
  };
  constexpr uint64_t kLevelCount = sizeof kLevels / sizeof kLevels[0];
  std::vector<JobParams> pool;
  for (int i = 0; i < count; ++i) {
    // The first nine go through every level in an order that mixes the families (4 is prime
    // to 9); the rest are drawn.
    const uint64_t index = static_cast<uint64_t>(i) < kLevelCount
                               ? (static_cast<uint64_t>(i) * 4) % kLevelCount
                               : draws.Below(kLevelCount);
    JobParams job;
    job.env = kLevels[index].env;
    job.base = kLevels[index].base;
    job.seed = 1 + draws.Below(1000);
    job.params = {{"max_iterations", std::to_string(40 + draws.Below(121))}, {"shard_size", "25"}};
    pool.push_back(job);
  }
  return pool;
}

// Round-trip times of one RPC method, in microseconds.
class LatencyLog {
 public:
  void Add(const std::string& method, absl::Duration d) {
    samples_[method].push_back(absl::ToInt64Microseconds(d));
  }

  void Print(std::ostream& out) const {
    std::vector<int64_t> all;
    out << absl::StrFormat("  %-12s %8s %10s %10s %10s\n", "rpc", "calls", "p50 ms", "p99 ms",
                           "max ms");
    for (const auto& [method, samples] : samples_) {
      PrintRow(out, method, samples);
      all.insert(all.end(), samples.begin(), samples.end());
    }
    PrintRow(out, "all", all);
  }

 private:
  static double Percentile(std::vector<int64_t> sorted, double p) {
    if (sorted.empty()) return 0;
    std::sort(sorted.begin(), sorted.end());
    // Nearest rank.
    const size_t rank = static_cast<size_t>(std::ceil(p * static_cast<double>(sorted.size())));
    return static_cast<double>(sorted[std::clamp<size_t>(rank, 1, sorted.size()) - 1]) / 1000.0;
  }
  static void PrintRow(std::ostream& out, const std::string& name,
                       const std::vector<int64_t>& samples) {
    out << absl::StrFormat("  %-12s %8d %10.2f %10.2f %10.2f\n", name, samples.size(),
                           Percentile(samples, 0.5), Percentile(samples, 0.99),
                           Percentile(samples, 1.0));
  }
  std::map<std::string, std::vector<int64_t>> samples_;
};

// VmRSS (or another field) of /proc/PID/status in KiB, 0 if unreadable.
int64_t ProcStatusKib(pid_t pid, const std::string& field) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/status"));
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(field + ":", 0) != 0) continue;
    int64_t kib = 0;
    std::string number;
    for (char c : line.substr(field.size() + 1)) {
      if (c >= '0' && c <= '9') number.push_back(c);
    }
    if (absl::SimpleAtoi(number, &kib)) return kib;
  }
  return 0;
}

std::string Mib(int64_t kib) {
  return absl::StrFormat("%.1f MiB", static_cast<double>(kib) / 1024.0);
}

bool IsFinal(v1::JobState state) {
  return state == v1::JOB_STATE_DONE || state == v1::JOB_STATE_FAILED ||
         state == v1::JOB_STATE_CANCELLED;
}

class Soak {
 public:
  explicit Soak(Options options) : options_(std::move(options)), draws_(options_.seed) {}

  int Run();

 private:
  struct Active {
    std::string id;
    size_t spec = 0;
  };

  absl::Status StartWorker();
  void KillWorker();
  absl::Status SubmitOne();
  // GetJob on every active job; the finished ones are checked and removed.
  absl::Status PollJobs();
  absl::StatusOr<v1::ServiceCounters> Counters();
  void SampleMemory(absl::Time now);
  void Progress(absl::Time now);

  Options options_;
  Draws draws_;
  std::vector<JobParams> pool_;
  std::vector<Policy> expected_;
  std::unique_ptr<Coordinator> coordinator_;
  std::vector<std::unique_ptr<ChildProcess>> workers_;
  int worker_serial_ = 0;
  std::vector<Active> active_;
  LatencyLog latency_;

  absl::Time start_;
  int64_t submitted_ = 0;
  int64_t completed_ = 0;
  int64_t failed_ = 0;
  int64_t mismatched_ = 0;
  int64_t kills_ = 0;
  std::vector<std::string> problems_;  // printed at the end
  int64_t rss_start_ = 0;
  int64_t rss_peak_ = 0;
  int64_t rss_warm_ = 0;        // the first sample after the warm-up
  int64_t completed_warm_ = 0;  // jobs completed by then
  int64_t rss_last_ = 0;
  // Every sample of the load phase: the verdict compares medians over windows, since the
  // coordinator's RSS swings by several MiB between its periodic heap trims.
  struct RssSample {
    absl::Time at;
    int64_t kib = 0;
    int64_t completed = 0;
  };
  std::vector<RssSample> load_samples_;
};

absl::Status Soak::StartWorker() {
  const int serial = worker_serial_++;
  ChildProcess::Options child;
  child.argv = {integration::WorkerBinary(),
                "--coordinator",
                coordinator_->address(),
                "--threads",
                absl::StrCat(options_.threads),
                "--name",
                absl::StrCat("soak-worker-", serial)};
  child.log_path = absl::StrCat(options_.dir, "/worker-", serial, ".log");
  ERPO_ASSIGN_OR_RETURN(std::unique_ptr<ChildProcess> process, ChildProcess::Start(child));
  workers_.push_back(std::move(process));
  return absl::OkStatus();
}

void Soak::KillWorker() {
  if (workers_.empty()) return;
  const size_t victim = draws_.Below(workers_.size());
  workers_[victim]->Signal(SIGKILL);
  workers_[victim]->WaitForExit(absl::Seconds(10));
  workers_.erase(workers_.begin() + static_cast<std::ptrdiff_t>(victim));
  ++kills_;
}

absl::Status Soak::SubmitOne() {
  const size_t spec = draws_.Below(pool_.size());
  const absl::Time t = absl::Now();
  ERPO_ASSIGN_OR_RETURN(std::string id,
                        integration::SubmitJob(coordinator_->stub(), pool_[spec].ToSpec()));
  latency_.Add("SubmitJob", absl::Now() - t);
  active_.push_back({std::move(id), spec});
  ++submitted_;
  return absl::OkStatus();
}

absl::Status Soak::PollJobs() {
  for (auto it = active_.begin(); it != active_.end();) {
    absl::Time t = absl::Now();
    ERPO_ASSIGN_OR_RETURN(const v1::Job job, integration::GetJob(coordinator_->stub(), it->id));
    latency_.Add("GetJob", absl::Now() - t);
    if (!IsFinal(job.state())) {
      ++it;
      continue;
    }
    if (job.state() != v1::JOB_STATE_DONE) {
      ++failed_;
      problems_.push_back(absl::StrCat(it->id, " (", pool_[it->spec].env, ") ended ",
                                       v1::JobState_Name(job.state()), ": ", job.message()));
    } else {
      t = absl::Now();
      ERPO_ASSIGN_OR_RETURN(const Policy policy,
                            integration::FetchPolicy(coordinator_->stub(), it->id));
      latency_.Add("GetPolicy", absl::Now() - t);
      ++completed_;
      const int64_t differing = integration::DifferingEntries(policy, expected_[it->spec]);
      if (differing != 0) {
        ++mismatched_;
        problems_.push_back(absl::StrCat(it->id, " (", pool_[it->spec].env, " seed ",
                                         pool_[it->spec].seed, "): ", differing,
                                         " policy entries differ from erpo run's"));
      }
    }
    it = active_.erase(it);
  }
  return absl::OkStatus();
}

// Lists every job, in pages of 1000 as a client of a long-lived coordinator would (the
// latency is the whole listing's), and returns the counters of the last page.
absl::StatusOr<v1::ServiceCounters> Soak::Counters() {
  const absl::Time t = absl::Now();
  v1::ListJobsRequest request;
  request.set_page_size(1000);
  v1::ListJobsResponse response;
  do {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    request.set_page_token(response.next_page_token());
    response.Clear();
    ERPO_RETURN_IF_ERROR(integration::FromGrpc(coordinator_->stub().ListJobs(&context, request, &response)));
  } while (!response.next_page_token().empty());
  latency_.Add("ListJobs", absl::Now() - t);
  return response.counters();
}

void Soak::SampleMemory(absl::Time now) {
  rss_last_ = ProcStatusKib(coordinator_->process().pid(), "VmRSS");
  rss_peak_ = std::max(rss_peak_, rss_last_);
  if (now - start_ <= absl::Seconds(options_.seconds)) load_samples_.push_back({now, rss_last_, completed_});
  // Warm-up: a fifth of the load phase, at least 10 s (the first jobs, thread and
  // allocator pools, SQLite's cache).
  const absl::Duration warm_up = std::max(absl::Seconds(10), absl::Seconds(options_.seconds / 5));
  if (rss_warm_ == 0 && now - start_ >= warm_up) {
    rss_warm_ = rss_last_;
    completed_warm_ = completed_;
  }
}

void Soak::Progress(absl::Time now) {
  std::cout
      << absl::StrFormat(
             "[soak %5.0f s] submitted %d, completed %d (%d differ), failed %d, running %d, kills %d, RSS %s\n",
             absl::ToDoubleSeconds(now - start_), submitted_, completed_, mismatched_, failed_, active_.size(),
             kills_, Mib(rss_last_))
      << std::flush;
}

int Soak::Run() {
  std::cout << absl::StrFormat(
      "erpo-soak: %d jobs, %d workers x %d threads, %.0f s, a kill every %.1f s on average, seed "
      "%d, in %s\n",
      options_.jobs, options_.workers, options_.threads, options_.seconds, options_.kill_every,
      options_.seed, options_.dir);
  pool_ = SpecPool(options_.specs, draws_);
  for (const JobParams& job : pool_) {
    auto policy = integration::RunInProcess(job, options_.dir);
    if (!policy.ok()) {
      std::cerr << "erpo-soak: erpo run " << job.env << ": " << policy.status() << "\n";
      return 1;
    }
    expected_.push_back(*std::move(policy));
  }
  Coordinator::Options coordinator_options;
  coordinator_options.state_dir = absl::StrCat(options_.dir, "/state");
  coordinator_options.log_path = absl::StrCat(options_.dir, "/coordinator.log");
  coordinator_options.lease_timeout_seconds = options_.lease_timeout;
  std::filesystem::create_directories(coordinator_options.state_dir);
  auto coordinator = Coordinator::Start(coordinator_options);
  if (!coordinator.ok()) {
    std::cerr << "erpo-soak: coordinator: " << coordinator.status() << "\n";
    return 1;
  }
  coordinator_ = *std::move(coordinator);
  rss_start_ = ProcStatusKib(coordinator_->process().pid(), "VmRSS");
  rss_peak_ = rss_start_;

  auto fail = [this](const absl::Status& status) {
    std::cerr << "erpo-soak: " << status << "\n";
    return 1;
  };
  for (int i = 0; i < options_.workers; ++i) {
    if (absl::Status st = StartWorker(); !st.ok()) return fail(st);
  }
  start_ = absl::Now();
  const absl::Time load_end = start_ + absl::Seconds(options_.seconds);
  // The mean interval, jittered to [0.5, 1.5) of it, so kills fall at every phase of a job.
  auto next_kill_after = [this] {
    return absl::Seconds(options_.kill_every * (0.5 + draws_.Unit()));
  };
  absl::Time next_kill =
      options_.kill_every > 0 ? start_ + next_kill_after() : absl::InfiniteFuture();
  absl::Time next_sample = start_;
  absl::Time next_poll = start_;
  absl::Time next_counters = start_ + absl::Seconds(5);
  absl::Time next_progress = start_ + absl::Seconds(30);
  v1::ServiceCounters counters;
  int64_t rss_load_end = 0;
  int64_t completed_load_end = 0;
  bool loading = true;
  const absl::Duration drain_limit = absl::Seconds(300);
  absl::Time drain_deadline = absl::InfiniteFuture();

  for (;;) {
    const absl::Time now = absl::Now();
    if (!coordinator_->process().Running()) {
      problems_.push_back("the coordinator exited (see coordinator.log)");
      break;
    }
    if (loading && now >= load_end) {
      loading = false;
      rss_load_end = rss_last_;
      completed_load_end = completed_;
      drain_deadline = now + drain_limit;
      std::cout << "[soak] load phase over; letting " << active_.size() << " running jobs finish\n";
    }
    if (now >= next_sample) {
      SampleMemory(now);
      next_sample += absl::Seconds(1);
    }
    if (loading && now >= next_kill) {
      KillWorker();
      if (absl::Status st = StartWorker(); !st.ok()) return fail(st);
      next_kill = now + next_kill_after();
    }
    if (now >= next_poll) {
      if (absl::Status st = PollJobs(); !st.ok()) return fail(st);
      next_poll = now + absl::Milliseconds(250);
    }
    while (loading && static_cast<int>(active_.size()) < options_.jobs) {
      if (absl::Status st = SubmitOne(); !st.ok()) return fail(st);
    }
    if (now >= next_counters) {
      auto got = Counters();
      if (!got.ok()) return fail(got.status());
      counters = *got;
      next_counters = now + absl::Seconds(5);
    }
    if (now >= next_progress) {
      Progress(now);
      next_progress += absl::Seconds(30);
    }
    if (!loading && active_.empty()) break;
    if (now >= drain_deadline) {
      problems_.push_back(absl::StrCat(active_.size(), " jobs still running ",
                                       absl::FormatDuration(drain_limit), " after the load phase"));
      break;
    }
    absl::SleepFor(absl::Milliseconds(20));
  }
  const double elapsed = absl::ToDoubleSeconds(absl::Now() - start_);
  if (coordinator_->process().Running()) {
    SampleMemory(absl::Now());
    if (auto got = Counters(); got.ok()) {
      counters = *got;
    } else {
      problems_.push_back(absl::StrCat("final ListJobs: ", got.status().ToString()));
    }
  }
  const int64_t rss_hwm = ProcStatusKib(coordinator_->process().pid(), "VmHWM");
  if (rss_load_end == 0) {
    rss_load_end = rss_last_;
    completed_load_end = completed_;
  }
  if (rss_warm_ == 0) {
    rss_warm_ = rss_load_end;
    completed_warm_ = completed_load_end;
  }

  std::cout << absl::StrFormat("\nerpo-soak report (%.0f s: %.0f s of load, then the drain)\n",
                               elapsed, options_.seconds);
  std::cout << absl::StrFormat("  jobs: %d submitted, %d completed, %d failed, %d unfinished\n",
                               submitted_, completed_, failed_, active_.size());
  std::cout << absl::StrFormat(
      "  policies: %d of %d completed jobs checked against erpo run (%d specs), %d differ\n",
      completed_, completed_, pool_.size(), mismatched_);
  std::cout << absl::StrFormat("  workers: %d killed (SIGKILL) and replaced\n", kills_);
  std::cout << absl::StrFormat(
      "  coordinator counters: %d leases offered, %d re-offered, %d duplicated; results %d "
      "accepted, %d stale "
      "(dropped), %d rejected; %d ended jobs evicted from memory\n",
      counters.leases_offered(), counters.leases_reoffered(), counters.leases_duplicated(),
      counters.results_accepted(), counters.results_stale(), counters.results_rejected(),
      counters.jobs_evicted());
  // The medians of RSS over a window just after the warm-up and over the load's last window
  // (a tenth of the load each, at least 5 s).
  const absl::Duration window = std::max(absl::Seconds(5), absl::Seconds(options_.seconds / 10));
  const absl::Time warm_at = start_ + std::max(absl::Seconds(10), absl::Seconds(options_.seconds / 5));
  const absl::Time load_end_at = start_ + absl::Seconds(options_.seconds);
  auto median_in = [&](absl::Time from, absl::Time to, int64_t* completed) {
    std::vector<int64_t> kib;
    for (const RssSample& r : load_samples_) {
      if (r.at < from || r.at > to) continue;
      kib.push_back(r.kib);
      *completed = r.completed;
    }
    if (kib.empty()) return rss_load_end;
    std::nth_element(kib.begin(), kib.begin() + static_cast<std::ptrdiff_t>(kib.size() / 2), kib.end());
    return kib[kib.size() / 2];
  };
  int64_t completed_early = completed_warm_, completed_late = completed_load_end;
  const int64_t rss_early = median_in(warm_at, warm_at + window, &completed_early);
  const int64_t rss_late = median_in(load_end_at - window, load_end_at, &completed_late);
  const double growth = static_cast<double>(rss_late - rss_early) / static_cast<double>(std::max<int64_t>(rss_early, 1));
  // Allowed: 10% or 8 MiB over the early median, whichever is larger (allocator noise).
  const bool grew = rss_late - rss_early > std::max<int64_t>(rss_early / 10, 8 * 1024);
  std::cout << "  coordinator RSS: start " << Mib(rss_start_) << ", after warm-up "
            << Mib(rss_warm_) << ", end of load " << Mib(rss_load_end) << ", after the drain "
            << Mib(rss_last_) << ", peak " << Mib(std::max(rss_peak_, rss_hwm)) << "\n"
            << absl::StrFormat(
                   "  memory verdict: %s (median RSS %s over the %.0f s after warm-up, %s over the "
                   "load's last %.0f s: %+.1f%%, %.2f KiB per job completed between)\n",
                   grew ? "GROWS" : "no growth", Mib(rss_early), absl::ToDoubleSeconds(window), Mib(rss_late),
                   absl::ToDoubleSeconds(window), 100.0 * growth,
                   static_cast<double>(rss_late - rss_early) /
                       static_cast<double>(std::max<int64_t>(completed_late - completed_early, 1)));
  std::cout << "  RPC latency (this client's calls, round trip):\n";
  latency_.Print(std::cout);
  for (const std::string& p : problems_) std::cout << "  PROBLEM: " << p << "\n";
  const bool ok = problems_.empty() && failed_ == 0 && mismatched_ == 0;
  std::cout << (ok ? "erpo-soak: OK\n" : "erpo-soak: FAILED\n");
  return ok ? 0 : 1;
}

}  // namespace
}  // namespace erpo::soak

int main(int argc, char** argv) {
  erpo::soak::Options options;
  if (std::optional<int> code = erpo::soak::ParseFlags(argc, argv, options)) return *code;
  bool made_dir = false;
  if (options.dir.empty()) {
    const char* tmp = std::getenv("TMPDIR");
    std::string pattern =
        absl::StrCat(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp", "/erpo-soak-XXXXXX");
    if (mkdtemp(pattern.data()) == nullptr) {
      std::cerr << "erpo-soak: mkdtemp: " << std::strerror(errno) << "\n";
      return 1;
    }
    options.dir = pattern;
    made_dir = true;
  } else {
    std::filesystem::create_directories(options.dir);
  }
  const std::string dir = options.dir;
  const bool keep = options.keep;
  int code = 0;
  {
    erpo::soak::Soak soak(std::move(options));
    code = soak.Run();
  }  // every child is killed here
  if (code == 0 && made_dir && !keep) {
    std::error_code ignored;
    std::filesystem::remove_all(dir, ignored);
  } else {
    std::cout << "erpo-soak: state and logs in " << dir << "\n";
  }
  return code;
}
