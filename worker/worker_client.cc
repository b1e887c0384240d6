#include "worker/worker_client.h"

#include <unistd.h>

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "erpo/v1/worker.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "proto/channel.h"
#include "proto/wire.h"
#include "spdlog/spdlog.h"
#include "rollout/rollout_engine.h"

namespace erpo::worker {
namespace {

absl::StatusOr<std::shared_ptr<const envs::Environment>> BuildFromRef(const v1::EnvironmentRef& ref) {
  envs::EnvironmentSpec spec;
  if (ref.has_catalogue_name()) {
    auto entry = envs::FindCatalogueEntry(ref.catalogue_name());
    if (!entry.ok()) return entry.status();
    spec = (*entry)->spec;
  } else {
    auto parsed = envs::ParseEnvironmentSpec(ref.spec_text());
    if (!parsed.ok()) return parsed.status();
    spec = *std::move(parsed);
  }
  auto env = envs::BuildEnvironment(spec);
  if (!env.ok()) return env.status();
  return std::shared_ptr<const envs::Environment>(std::make_shared<const envs::Environment>(*std::move(env)));
}

// What the worker knows of one job: its environment and the policy versions it was sent.
struct JobTables {
  std::shared_ptr<const envs::Environment> env;
  std::shared_ptr<const rollout::CompiledMdp> compiled;
  std::shared_ptr<const rollout::PolicyCdf> old_cdf;
  std::map<int64_t, std::shared_ptr<const rollout::PolicyCdf>> new_cdfs;  // the latest few versions
  std::shared_ptr<rollout::PolicyCdf> receiving;  // a version arriving in several messages
  bool receiving_lacks_base = false;     // its from_version is not here: dropped at `last`
  int64_t last_used = 0;
};

// A worker keeps the tables of the jobs it serves and forgets the least recently used one
// while it holds more than kMaxJobs jobs or kMaxTableBytes of tables. (With a count alone, 16,
// a worker serving 32 small jobs kept forgetting them, and a third of its leases failed for
// want of a policy it had dropped: the soak, docs/RELIABILITY.md.)
constexpr size_t kMaxJobs = 256;
constexpr int64_t kMaxTableBytes = int64_t{2} << 30;
constexpr size_t kVersionsKept = 3;

// What a job's tables take: its MDP, their compiled form, and 8 bytes a pair per policy table.
int64_t TableBytes(const JobTables& t) {
  if (t.env == nullptr) return 0;
  const int64_t pairs = int64_t{t.env->mdp.num_states()} * t.env->mdp.num_actions();
  const int64_t tables = (t.old_cdf ? 1 : 0) + static_cast<int64_t>(t.new_cdfs.size()) + (t.receiving ? 1 : 0);
  const int64_t compiled = t.compiled != nullptr ? static_cast<int64_t>(t.compiled->TableBytes()) : 0;
  return static_cast<int64_t>(t.env->mdp.TableBytes()) + compiled + pairs * 8 * tables;
}

}  // namespace

WorkerClient::WorkerClient(WorkerOptions options) : options_(std::move(options)) {
  if (options_.name.empty()) {
    char host[256] = {};
    gethostname(host, sizeof(host) - 1);
    options_.name = absl::StrCat(host, ":", getpid());
  }
}

WorkerClient::~WorkerClient() = default;

int WorkerClient::Run() {
  const uint64_t incarnation =
      static_cast<uint64_t>(absl::ToUnixNanos(absl::Now())) ^ (static_cast<uint64_t>(getpid()) << 48);
  absl::Duration backoff = absl::Milliseconds(100);
  while (!stopping_) {
    const absl::Time started = absl::Now();
    if (Serve(incarnation)) return 0;
    if (stopping_) break;
    if (absl::Now() - started > absl::Seconds(10)) backoff = absl::Milliseconds(100);  // it had worked
    spdlog::warn("coordinator {} unreachable or gone; retrying in {} ms", options_.coordinator,
                 absl::ToInt64Milliseconds(backoff));
    for (absl::Time until = absl::Now() + backoff; absl::Now() < until && !stopping_;) {
      absl::SleepFor(absl::Milliseconds(20));
    }
    backoff = std::min(backoff * 2, absl::Seconds(5));
  }
  return 0;
}

bool WorkerClient::Serve(uint64_t incarnation) {
  auto opened = wire::OpenChannel({options_.coordinator, options_.token_file, options_.tls_ca,
                                   options_.tls_cert, options_.tls_key});
  if (!opened.ok()) {
    spdlog::error("{}", std::string(opened.status().message()));
    stopping_ = true;  // a missing file does not fix itself by retrying
    return true;
  }
  auto channel = opened->channel;
  if (!channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(2))) return false;
  auto stub = v1::WorkerService::NewStub(channel);
  grpc::ClientContext context;
  opened->Prepare(context);
  auto stream = stub->Connect(&context);
  std::mutex write_mu;  // the slot threads and the drain watcher write
  auto write = [&](const v1::WorkerMessage& message) {
    std::lock_guard<std::mutex> lock(write_mu);
    return stream->Write(message);
  };
  {
    v1::WorkerMessage hello;
    hello.mutable_hello()->set_worker_id(options_.name);
    hello.mutable_hello()->set_incarnation(incarnation);
    hello.mutable_hello()->set_slots(options_.threads);
    hello.mutable_hello()->set_protocol(wire::kWorkerProtocol);
    if (!write(hello)) return false;
  }
  spdlog::info("connected to {} as {} with {} slots", options_.coordinator, options_.name, options_.threads);

  std::mutex mu;  // guards jobs, queue, busy, closing
  std::condition_variable cv;        // slots wait on it for leases
  std::condition_variable drain_cv;  // the drainer waits on it (waking it every shard cost a switch)
  std::map<std::string, JobTables> jobs;
  std::deque<v1::Lease> queue;
  int busy = 0;
  bool closing = false;
  int64_t clock = 0;

  auto serve_lease = [&](const v1::Lease& lease,
                         std::map<std::string, std::unique_ptr<rollout::RolloutEngine>>& engines) {
    std::shared_ptr<const rollout::CompiledMdp> compiled;
    std::shared_ptr<const rollout::PolicyCdf> old_cdf;
    std::shared_ptr<const rollout::PolicyCdf> new_cdf;
    bool known = false;
    {
      std::lock_guard<std::mutex> lock(mu);
      if (auto found = jobs.find(lease.job_id()); found != jobs.end()) {
        known = true;
        const JobTables& tables = found->second;
        compiled = tables.compiled;
        old_cdf = tables.old_cdf;
        if (auto it = tables.new_cdfs.find(lease.policy_version()); it != tables.new_cdfs.end()) new_cdf = it->second;
      }
    }
    v1::WorkerMessage reply;
    auto fail = [&](const std::string& why) {
      reply.mutable_lease_failed()->set_lease_id(lease.lease_id());
      reply.mutable_lease_failed()->set_message(why);
      write(reply);
    };
    if (!known) return fail("the worker forgot the job (it was over its table budget)");
    if (compiled == nullptr) return fail("the worker could not build the environment");
    if (old_cdf == nullptr || new_cdf == nullptr) {
      return fail(absl::StrCat("the worker lacks policy version ", lease.policy_version()));
    }
    std::unique_ptr<rollout::RolloutEngine>& engine = engines[lease.job_id()];
    if (engine == nullptr || &engine->compiled() != compiled.get()) {
      rollout::RolloutOptions options;
      options.fitness_mode = lease.fitness_mode() == v1::FITNESS_MODE_RETURN_TO_GO ? rollout::FitnessMode::kReturnToGo
                                                                                   : rollout::FitnessMode::kEpisodeReturn;
      options.gamma = lease.gamma();
      auto created = rollout::RolloutEngine::Create(compiled, options);
      if (!created.ok()) return fail(std::string(created.status().message()));
      engine = *std::move(created);
    }
    const rollout::PolicyMixture mixture{old_cdf.get(), new_cdf.get(), lease.w()};
    const rollout::EpisodeRange range{lease.seed(), lease.iteration(), lease.first_episode(), lease.count()};
    v1::Result* result = reply.mutable_result();
    result->set_lease_id(lease.lease_id());
    result->set_job_id(lease.job_id());
    result->set_policy_version(lease.policy_version());
    if (lease.whole_episodes()) {
      rollout::EpisodeBatch batch;
      if (absl::Status st = engine->SampleEpisodes(mixture, range, &batch); !st.ok()) {
        return fail(std::string(st.message()));
      }
      wire::ToProto(batch, result->mutable_episodes());
    } else {
      auto stats = engine->SampleStatistics(mixture, range);
      if (!stats.ok()) return fail(std::string(stats.status().message()));
      wire::ToProto(*stats, result->mutable_statistics());
    }
    if (options_.result_delay_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(options_.result_delay_ms));
    write(reply);
  };

  std::vector<std::thread> slots;
  for (int t = 0; t < options_.threads; ++t) {
    slots.emplace_back([&] {
      std::map<std::string, std::unique_ptr<rollout::RolloutEngine>> engines;  // this thread's
      while (true) {
        v1::Lease lease;
        {
          std::unique_lock<std::mutex> lock(mu);
          cv.wait(lock, [&] { return closing || !queue.empty(); });
          if (queue.empty()) return;
          lease = std::move(queue.front());
          queue.pop_front();
          ++busy;
        }
        serve_lease(lease, engines);
        std::lock_guard<std::mutex> lock(mu);
        // An engine holds its job's compiled tables: forgotten jobs' go with them.
        std::erase_if(engines, [&](const auto& e) { return !jobs.contains(e.first); });
        --busy;
        if (busy == 0 && queue.empty()) drain_cv.notify_all();
      }
    });
  }

  // Stop: tell the coordinator, finish what is held, then close our side of the stream.
  std::thread drainer([&] {
    auto last_beat = std::chrono::steady_clock::now();
    while (!stopping_) {
      {
        std::unique_lock<std::mutex> lock(mu);
        if (closing) return;
        drain_cv.wait_for(lock, std::chrono::milliseconds(50));
      }
      // A heartbeat twice a second tells the coordinator this worker is alive while it
      // samples a long shard (and clears a "silent" mark after an expired lease).
      if (std::chrono::steady_clock::now() - last_beat > std::chrono::milliseconds(500)) {
        v1::WorkerMessage beat;
        beat.mutable_heartbeat();
        write(beat);
        last_beat = std::chrono::steady_clock::now();
      }
    }
    v1::WorkerMessage drain;
    drain.mutable_drain();
    write(drain);
    absl::SleepFor(absl::Milliseconds(300));  // leases already on the wire still arrive
    {
      std::unique_lock<std::mutex> lock(mu);
      drain_cv.wait(lock, [&] { return closing || (queue.empty() && busy == 0); });
    }
    std::lock_guard<std::mutex> lock(write_mu);
    stream->WritesDone();
  });

  v1::CoordinatorMessage message;
  while (stream->Read(&message)) {
    if (message.has_lease()) {
      const v1::Lease& lease = message.lease();
      std::unique_lock<std::mutex> lock(mu);
      JobTables& tables = jobs[lease.job_id()];
      tables.last_used = ++clock;
      if (tables.env == nullptr) {
        lock.unlock();  // building a large environment takes a while
        auto env = BuildFromRef(lease.env());
        std::shared_ptr<const rollout::CompiledMdp> compiled;
        if (env.ok()) {
          auto c = rollout::CompiledMdp::Create(std::shared_ptr<const envs::TabularMdp>(*env, &(*env)->mdp));
          if (c.ok()) compiled = *c;
        } else {
          spdlog::warn("job {}: {}", lease.job_id(), std::string(env.status().message()));
        }
        lock.lock();
        JobTables& t = jobs[lease.job_id()];
        if (env.ok()) t.env = *env;
        t.compiled = compiled;
      }
      queue.push_back(lease);
      while (jobs.size() > 1) {  // forget least recently used jobs, never this lease's
        int64_t bytes = 0;
        for (const auto& [id, t] : jobs) bytes += TableBytes(t);
        if (jobs.size() <= kMaxJobs && bytes <= kMaxTableBytes) break;
        auto oldest = std::min_element(jobs.begin(), jobs.end(),
                                       [](const auto& a, const auto& b) { return a.second.last_used < b.second.last_used; });
        if (oldest->first == lease.job_id()) break;  // it alone is over the budget
        jobs.erase(oldest);
      }
      cv.notify_one();  // one lease, one slot
    } else if (message.has_policy_rows()) {
      const v1::PolicyRows& rows = message.policy_rows();
      std::lock_guard<std::mutex> lock(mu);
      JobTables& tables = jobs[rows.job_id()];
      if (tables.receiving == nullptr) {
        if (rows.from_version() < 0) {
          tables.receiving = std::make_shared<rollout::PolicyCdf>();
          tables.receiving->Resize(rows.states(), rows.actions());
        } else if (auto base = tables.new_cdfs.find(rows.from_version()); base != tables.new_cdfs.end()) {
          tables.receiving = std::make_shared<rollout::PolicyCdf>(*base->second);
        } else {
          // Changes to a version this worker does not have (it forgot the job, say): the
          // result is not that version, so it is not kept; the lease fails and the
          // coordinator resends whole tables. (Kept, it would pass for the version once
          // pi_old came back, and a lease served then sampled a wrong policy.)
          tables.receiving = std::make_shared<rollout::PolicyCdf>();
          tables.receiving->Resize(rows.states(), rows.actions());
          tables.receiving_lacks_base = true;
        }
      }
      rollout::PolicyCdf& cdf = *tables.receiving;
      const int actions = rows.actions();
      if (actions == cdf.num_actions() && rows.probabilities_size() == rows.rows_size() * actions) {
        for (int i = 0; i < rows.rows_size(); ++i) {
          const int s = rows.rows(i);
          if (s < 0 || s >= cdf.num_states()) continue;
          cdf.SetRow(s, absl::MakeConstSpan(rows.probabilities().data() + static_cast<ptrdiff_t>(i) * actions,
                                            static_cast<size_t>(actions)));
        }
      }
      if (rows.last()) {
        if (tables.receiving_lacks_base) {
          tables.new_cdfs.erase(rows.version());
        } else if (rows.kind() == v1::POLICY_KIND_OLD) {
          tables.old_cdf = std::move(tables.receiving);
        } else {
          tables.new_cdfs[rows.version()] = std::move(tables.receiving);
          while (tables.new_cdfs.size() > kVersionsKept) tables.new_cdfs.erase(tables.new_cdfs.begin());
        }
        tables.receiving.reset();
        tables.receiving_lacks_base = false;
      }
    }
    // Heartbeats need no answer: results and our own heartbeats keep the stream alive.
  }
  {
    std::lock_guard<std::mutex> lock(mu);
    closing = true;
    queue.clear();  // leases of a broken stream are offered again by the coordinator
  }
  cv.notify_all();
  drain_cv.notify_all();
  for (std::thread& t : slots) t.join();
  drainer.join();
  const grpc::Status status = stream->Finish();
  if (stopping_) {
    spdlog::info("drained and disconnected");
    return true;
  }
  spdlog::warn("stream to {} ended: {}", options_.coordinator,
               status.ok() ? std::string("closed by the coordinator") : status.error_message());
  return false;
}

}  // namespace erpo::worker
