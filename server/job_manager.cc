#include "base/mutex.h"
#include "server/job_manager.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <random>
#include <shared_mutex>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/status_macros.h"
#include "nlohmann/json.hpp"
#include "rollout/parallel_sampler.h"

namespace erpo::server {
namespace {

using nlohmann::json;

int64_t NowUnixMs() { return absl::ToUnixMillis(absl::Now()); }

json SourceJson(const core::EnvironmentSource& source) {
  return source.catalogue_name.empty() ? json{{"spec_text", source.spec_text}}
                                       : json{{"catalogue_name", source.catalogue_name}};
}

core::EnvironmentSource SourceFromJson(const json& j) {
  return core::EnvironmentSource{j.value("catalogue_name", std::string()), j.value("spec_text", std::string())};
}

json OptionalJson(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
std::optional<double> OptionalFromJson(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return std::nullopt;
  return j[key].get<double>();
}

std::string EncodeReport(const IterationReport& report) {
  const core::IterationRecord& r = report.record;
  return json{{"iteration", r.iteration},
              {"w", r.w},
              {"mean_return", r.mean_return},
              {"episodes", r.episodes},
              {"env_steps", r.env_steps},
              {"total_env_steps", r.total_env_steps},
              {"states_updated", r.states_updated},
              {"train_return", OptionalJson(r.train_return)},
              {"greedy_return", OptionalJson(r.greedy_return)},
              {"train_optimality", OptionalJson(r.train_optimality)},
              {"greedy_optimality", OptionalJson(r.greedy_optimality)},
              {"wall_seconds", report.wall_seconds}}
      .dump();
}

absl::StatusOr<IterationReport> DecodeReport(absl::string_view text) {
  const json j = json::parse(text.begin(), text.end(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) return absl::DataLossError("an iteration record is not JSON");
  // As in DecodeJobRequest: a field of the wrong type throws; a damaged record is DATA_LOSS.
  IterationReport report;
  core::IterationRecord& r = report.record;
  try {
    r.iteration = j.value("iteration", int64_t{0});
    r.w = j.value("w", 0.0);
    r.mean_return = j.value("mean_return", 0.0);
    r.episodes = j.value("episodes", int64_t{0});
    r.env_steps = j.value("env_steps", int64_t{0});
    r.total_env_steps = j.value("total_env_steps", int64_t{0});
    r.states_updated = j.value("states_updated", int64_t{0});
    r.train_return = OptionalFromJson(j, "train_return");
    r.greedy_return = OptionalFromJson(j, "greedy_return");
    r.train_optimality = OptionalFromJson(j, "train_optimality");
    r.greedy_optimality = OptionalFromJson(j, "greedy_optimality");
    report.wall_seconds = j.value("wall_seconds", 0.0);
  } catch (const json::exception& e) {
    return absl::DataLossError(absl::StrCat("an iteration record is damaged: ", e.what()));
  }
  return report;
}

// What a listing shows of a job beyond the store's own columns: the request without its base
// policy's table, that table's shape, and what came from resolving the request.
std::string EncodeSummary(const JobView& view) {
  JobRequest request = view.request;
  request.base_policy.reset();
  json j = {{"request", json::parse(EncodeJobRequest(request))},
            {"optimal_return", OptionalJson(view.optimal_return)},
            {"max_iterations", view.max_iterations},
            {"params", view.params_text}};
  if (view.base_policy_shape) j["base_policy_shape"] = {view.base_policy_shape->first, view.base_policy_shape->second};
  return j.dump();
}

// A view of a job from the store alone. What cannot be read (a damaged summary or record) is
// left out: a listing shows the rest.
JobView ViewOfStored(const StoredJob& stored) {
  JobView view;
  view.job_id = stored.job_id;
  view.state = stored.state;
  view.message = stored.message;
  view.iterations = stored.iterations;
  view.created_unix_ms = stored.created_unix_ms;
  view.updated_unix_ms = stored.updated_unix_ms;
  if (!stored.last_record.empty()) {
    if (auto last = DecodeReport(stored.last_record); last.ok()) {
      view.last = *last;
      view.total_env_steps = last->record.total_env_steps;
    }
  }
  if (stored.summary.empty()) {  // stored by a version without summaries: the spec has the request
    if (auto request = DecodeJobRequest(stored.spec); request.ok()) {
      view.request = *std::move(request);
      if (view.request.base_policy) {
        view.base_policy_shape.emplace(view.request.base_policy->num_states(), view.request.base_policy->num_actions());
        view.request.base_policy.reset();
      }
    }
    return view;
  }
  const json j = json::parse(stored.summary, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return view;
  try {
    if (j.contains("request")) {
      if (auto request = DecodeJobRequest(j["request"].dump()); request.ok()) view.request = *std::move(request);
    }
    view.optimal_return = OptionalFromJson(j, "optimal_return");
    view.max_iterations = j.value("max_iterations", 0);
    view.params_text = j.value("params", std::string());
    if (j.contains("base_policy_shape")) {
      view.base_policy_shape.emplace(j["base_policy_shape"].at(0).get<int>(), j["base_policy_shape"].at(1).get<int>());
    }
  } catch (const json::exception&) {
    // A damaged summary: the fields read so far stand.
  }
  return view;
}

PolicyRowsUpdate FullRows(const envs::PolicyTable& table, bool old_policy, int64_t version) {
  PolicyRowsUpdate update;
  update.old_policy = old_policy;
  update.version = version;
  update.from_version = -1;
  update.num_states = table.num_states();
  update.num_actions = table.num_actions();
  update.rows.resize(static_cast<size_t>(table.num_states()));
  for (int s = 0; s < table.num_states(); ++s) update.rows[static_cast<size_t>(s)] = s;
  update.probabilities.assign(table.data().begin(), table.data().end());
  return update;
}

}  // namespace

std::string EncodeJobRequest(const JobRequest& request) {
  json j = {{"env", SourceJson(request.env)},
            {"preset", request.preset},
            {"params", request.params},
            {"seed", request.seed},
            {"evaluate", request.evaluate}};
  if (request.base_env) j["base_env"] = SourceJson(*request.base_env);
  if (request.base_policy) {
    const envs::PolicyTable& p = *request.base_policy;
    j["base_policy"] = {{"states", p.num_states()},
                        {"actions", p.num_actions()},
                        {"probabilities", std::vector<double>(p.data().begin(), p.data().end())}};
  }
  return j.dump();
}

absl::StatusOr<JobRequest> DecodeJobRequest(absl::string_view text) {
  const json j = json::parse(text.begin(), text.end(), nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("env")) {
    return absl::DataLossError("a stored job spec is not a job request");
  }
  // json's typed reads throw on a field of the wrong type; a damaged record must fail its job
  // (JobManager::Open), not terminate the coordinator.
  try {
    JobRequest request;
    request.env = SourceFromJson(j["env"]);
    if (j.contains("base_env")) request.base_env = SourceFromJson(j["base_env"]);
    if (j.contains("base_policy")) {
      const json& p = j["base_policy"];
      const int states = p.value("states", 0);
      const int actions = p.value("actions", 0);
      const auto values = p.value("probabilities", std::vector<double>());
      if (states < 1 || actions < 1 || values.size() != static_cast<size_t>(states) * actions) {
        return absl::DataLossError("a stored base policy has the wrong size");
      }
      envs::PolicyTable table(states, actions);
      for (int s = 0; s < states; ++s) {
        std::copy_n(values.begin() + static_cast<std::ptrdiff_t>(s) * actions, actions, table.row(s).begin());
      }
      request.base_policy = std::move(table);
    }
    request.preset = j.value("preset", std::string());
    request.params = j.value("params", std::map<std::string, std::string>());
    request.seed = j.value("seed", uint64_t{0});
    request.evaluate = j.value("evaluate", false);
    return request;
  } catch (const json::exception& e) {
    return absl::DataLossError(absl::StrCat("a stored job spec is not a job request: ", e.what()));
  }
}

bool IsFinal(JobState state) {
  return state == JobState::kDone || state == JobState::kFailed || state == JobState::kCancelled;
}

// A job and, while it samples an iteration, that iteration's shards. `adaptation` belongs to
// the job thread (TakeLease reads its policies while the job waits for its shards);
// `committed_pi_new` and `committed_iterations` are guarded by `policy_mu`; the rest by the
// manager's mu_.
struct JobManager::Job {
  std::string id;
  JobRequest request;  // without base_policy, which only CreateJob needs (the store keeps it)
  core::AdaptationSetup setup;
  std::shared_ptr<core::AdaptationJob> adaptation;
  base::SharedMutex policy_mu;
  envs::PolicyTable committed_pi_new ABSL_GUARDED_BY(policy_mu);  // pi_new as of the last committed iteration: GetPolicy's
  int64_t committed_iterations ABSL_GUARDED_BY(policy_mu) = 0;

  // What views show, fixed at creation so that it outlives a release.
  std::optional<std::pair<int, int>> base_policy_shape;
  std::optional<double> optimal_return;
  int max_iterations = 0;
  std::string params_text;
  // The store's latest snapshot is of the last committed iteration, so the store alone can
  // answer for the job once it has ended.
  bool snapshot_current = false;

  JobState state = JobState::kQueued;
  std::string message;
  int64_t created_unix_ms = 0;
  int64_t updated_unix_ms = 0;
  std::vector<IterationReport> reports;  // committed, in order
  bool cancel_requested = false;
  absl::Time started = absl::Now();

  // The iteration being sampled (the scheduler has its shards): what offers carry.
  bool sampling = false;
  bool want_episodes = false;
  int64_t iteration = 0;
  double w = 0.0;
  int64_t version = 0;
  std::vector<std::optional<ShardBatch>> results;  // whole episodes, per shard
  int total_shards = 0;
  int done_shards = 0;  // accepted and, for statistics, merged
  // The iteration's statistics, merged by the streams as their shards arrive (outside mu_), so
  // the job thread is left with no merging of its own: merging ten shards of gridworld/100x100
  // took it 0.4 ms of each 13 ms iteration, while the workers waited for their next policy.
  base::Mutex merge_mu;
  rollout::BatchStatistics merged ABSL_GUARDED_BY(merge_mu);
  int64_t merged_iteration ABSL_GUARDED_BY(merge_mu) = -1;
  std::vector<int32_t> changed_rows;  // rows of pi_new changed by the last update
  bool all_changed = true;
};

// A connected worker as policy sync sees it (the scheduler keeps its slots and leases).
struct JobManager::Worker {
  std::string name;
  struct Known {
    bool has_old = false;
    int64_t new_version = -1;
  };
  std::map<std::string, Known> known;  // per job: what the worker has been sent
};

// The job thread's batch source: puts the iteration's shards up for lease and waits for them.
class JobManager::RemoteSource : public rollout::BatchSource {
 public:
  RemoteSource(JobManager* manager, std::shared_ptr<Job> job) : manager_(manager), job_(std::move(job)) {}

  absl::StatusOr<rollout::BatchStatistics> SampleStatistics(const rollout::SampleRequest& request) override {
    ERPO_RETURN_IF_ERROR(Sample(request, false).status());
    rollout::BatchStatistics total;
    base::MutexLock lock(job_->merge_mu);
    std::swap(total, job_->merged);
    return total;
  }

  absl::StatusOr<std::vector<rollout::EpisodeBatch>> SampleEpisodes(const rollout::SampleRequest& request) override {
    ERPO_ASSIGN_OR_RETURN(std::vector<ShardBatch> results, Sample(request, true));
    std::vector<rollout::EpisodeBatch> batches;
    batches.reserve(results.size());
    for (ShardBatch& r : results) batches.push_back(std::get<rollout::EpisodeBatch>(std::move(r)));
    return batches;
  }

 private:
  absl::StatusOr<std::vector<ShardBatch>> Sample(const rollout::SampleRequest& request, bool episodes) {
    std::vector<ShardBatch> results;
    {
      base::MutexLock lock(manager_->mu_);
      Job& job = *job_;
      job.sampling = true;
      job.want_episodes = episodes;
      job.iteration = request.iteration;
      job.w = request.w;
      job.version = request.iteration;
      job.all_changed = request.all_states_changed;
      job.changed_rows.assign(request.changed_states.begin(), request.changed_states.end());
      job.done_shards = 0;
      {
        base::MutexLock merge_lock(job.merge_mu);
        job.merged = rollout::BatchStatistics();
        job.merged_iteration = request.iteration;
      }
      const std::vector<rollout::Shard> shards = rollout::CutShards(request.batch_size, request.shard_size);
      job.results.assign(episodes ? shards.size() : 0, std::nullopt);
      manager_->scheduler_.BeginIteration(job.id, request.iteration, shards);
      manager_->WorkChanged();
      const int total = static_cast<int>(shards.size());
      job.total_shards = total;
      while (job.done_shards < total && !job.cancel_requested && !manager_->shutdown_) {
        manager_->job_progress_.WaitFor(lock, std::chrono::milliseconds(100));
        manager_->scheduler_.Expire(absl::Now());
        manager_->WorkChanged();
      }
      job.sampling = false;
      manager_->scheduler_.EndIteration(job.id);
      if (job.done_shards < total) {
        job.results.clear();
        return absl::CancelledError(job.cancel_requested ? "cancelled" : "coordinator shutting down");
      }
      if (episodes) {
        results.reserve(job.results.size());
        for (std::optional<ShardBatch>& r : job.results) results.push_back(*std::move(r));
      }
      job.results.clear();
    }
    return results;
  }

  JobManager* manager_;
  std::shared_ptr<Job> job_;
};

JobManager::JobManager(std::unique_ptr<JobStore> store, ManagerOptions options)
    : store_(std::move(store)), options_(options), scheduler_(options.lease_timeout) {}

JobManager::~JobManager() {
  Shutdown();
  base::MutexLock lock(threads_mu_);
  for (JobThread& t : threads_) t.thread.join();
}

absl::StatusOr<std::unique_ptr<JobManager>> JobManager::Open(const std::string& state_dir,
                                                             ManagerOptions options) {
  ERPO_ASSIGN_OR_RETURN(std::unique_ptr<JobStore> store, JobStore::Open(state_dir));
  auto manager = std::unique_ptr<JobManager>(new JobManager(std::move(store), options));
  ERPO_ASSIGN_OR_RETURN(std::vector<StoredJob> stored, manager->store_->ListJobs(/*with_specs=*/false));
  for (StoredJob& s : stored) {
    // An ended job stays in the store: GetJob, Watch and GetPolicy read it from there. One
    // stored by an older coordinator gets its summary first.
    if (IsFinal(s.state) && !s.summary.empty()) continue;
    ERPO_ASSIGN_OR_RETURN(s, manager->store_->GetJob(s.job_id));
    auto request = DecodeJobRequest(s.spec);
    absl::StatusOr<std::shared_ptr<Job>> job =
        request.ok() ? manager->CreateJob(s.job_id, *request) : request.status();
    if (job.ok() && s.summary.empty()) {
      std::string summary;
      {
        base::MutexLock lock(manager->mu_);
        summary = EncodeSummary(manager->ViewOf(**job));
      }
      ERPO_RETURN_IF_ERROR(manager->store_->SetSummary(s.job_id, summary));
    }
    if (IsFinal(s.state)) continue;
    std::shared_ptr<Job> j;
    if (job.ok()) {
      j = *job;
      ERPO_ASSIGN_OR_RETURN(std::optional<std::string> snapshot, manager->store_->LatestSnapshot(s.job_id));
      absl::Status restored = snapshot ? j->adaptation->Restore(*snapshot) : absl::OkStatus();
      {
        base::WriterMutexLock lock(j->policy_mu);  // not shared yet: uncontended
        j->committed_pi_new = j->adaptation->pi_new();
        j->committed_iterations = j->adaptation->iteration();
      }
      j->snapshot_current = restored.ok() && j->adaptation->iteration() == s.iterations;
      ERPO_ASSIGN_OR_RETURN(std::vector<StoredIteration> iterations, manager->store_->ListIterations(s.job_id, 0));
      for (const StoredIteration& it : iterations) {
        auto report = DecodeReport(it.record);
        if (report.ok()) j->reports.push_back(*report);
      }
      if (!restored.ok()) {
        ERPO_RETURN_IF_ERROR(manager->store_->SetState(s.job_id, JobState::kFailed,
                                                       absl::StrCat("cannot resume: ", restored.message())));
        continue;
      }
    } else {
      // A job that no longer resolves (say its catalogue level was removed) is kept, failed.
      ERPO_RETURN_IF_ERROR(manager->store_->SetState(s.job_id, JobState::kFailed,
                                                     absl::StrCat("cannot resume: ", job.status().message())));
      continue;
    }
    j->state = s.state;
    j->message = s.message;
    j->created_unix_ms = s.created_unix_ms;
    j->updated_unix_ms = s.updated_unix_ms;
    {
      base::MutexLock lock(manager->mu_);
      manager->jobs_[j->id] = j;
      manager->scheduler_.AddJob(j->id);
    }
    manager->StartJob(j);
  }
  return manager;
}

absl::StatusOr<core::AdaptationSetup> PrepareJob(const JobRequest& request, const envs::OracleOptions& oracle) {
  core::AdaptationRequest adaptation;
  const bool named = !request.env.catalogue_name.empty();
  adaptation.env_name = named ? request.env.catalogue_name : "environment spec";
  auto field_error = [](const char* field, const absl::Status& st) {
    // A name the catalogue lacks or a spec that does not parse is a bad request.
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", st.message()));
  };
  auto env = core::BuildEnvironmentFrom(request.env);
  if (!env.ok()) return field_error("spec.env", env.status());
  adaptation.env = *std::move(env);
  if (request.base_env.has_value() == request.base_policy.has_value()) {
    return absl::InvalidArgumentError("spec.base: give exactly one of base_env and base_policy");
  }
  if (request.base_env) {
    adaptation.base_name = request.base_env->catalogue_name.empty() ? "base spec" : request.base_env->catalogue_name;
    auto base = core::BuildEnvironmentFrom(*request.base_env);
    if (!base.ok()) return field_error("spec.base_env", base.status());
    adaptation.base_env = *std::move(base);
  } else {
    adaptation.base_policy = request.base_policy;
    adaptation.base_policy_label = "the submitted policy";
  }
  adaptation.preset = request.preset.empty() ? "default" : request.preset;
  if (request.seed != 0) adaptation.seed = absl::StrCat(request.seed);
  for (const auto& [key, value] : request.params) adaptation.settings.push_back(absl::StrCat(key, "=", value));
  adaptation.oracle = oracle;
  return core::PrepareAdaptation(std::move(adaptation));
}

absl::StatusOr<std::shared_ptr<JobManager::Job>> JobManager::CreateJob(std::string job_id,
                                                                       JobRequest request) {
  ERPO_ASSIGN_OR_RETURN(core::AdaptationSetup setup, PrepareJob(request, options_.oracle));

  auto job = std::make_shared<Job>();
  job->id = std::move(job_id);
  job->request = std::move(request);
  if (job->request.base_policy) {
    job->base_policy_shape.emplace(job->request.base_policy->num_states(),
                                   job->request.base_policy->num_actions());
    job->request.base_policy.reset();
  }
  job->max_iterations = setup.params.max_iterations;
  job->optimal_return = setup.optimal_return;
  job->params_text = core::FormatErpoParams(setup.params);
  core::AdaptationJob::Options options;
  options.params = setup.params;
  options.mdp = setup.mdp;
  options.pi_old = setup.pi_old;
  if (job->request.evaluate) options.optimal_return = setup.optimal_return;
  options.oracle = options_.oracle;
  ERPO_ASSIGN_OR_RETURN(job->adaptation, core::AdaptationJob::Create(std::move(options)));
  {
    base::WriterMutexLock lock(job->policy_mu);  // not shared yet: uncontended
    job->committed_pi_new = job->adaptation->pi_new();
  }
  setup.pi_old = envs::PolicyTable();  // the adaptation job holds pi_old
  setup.base_q_values.clear();
  job->setup = std::move(setup);
  return job;
}

absl::StatusOr<std::string> JobManager::Submit(JobRequest request) {
  std::random_device random;
  const uint64_t bits = (uint64_t{random()} << 32) ^ random();
  std::string id = absl::StrFormat("job-%016x", bits);
  const std::string spec = EncodeJobRequest(request);
  ERPO_ASSIGN_OR_RETURN(std::shared_ptr<Job> job, CreateJob(id, std::move(request)));
  StoredJob stored;
  stored.job_id = id;
  stored.spec = spec;
  stored.state = JobState::kQueued;
  {
    base::MutexLock lock(mu_);  // the job is not shared yet; ViewOf's contract all the same
    stored.summary = EncodeSummary(ViewOf(*job));
  }
  ERPO_RETURN_IF_ERROR(store_->CreateJob(stored));  // acknowledged only once durable
  // The store's stamp, so the job shows the same time once it is answered for from there.
  const absl::StatusOr<StoredJob> created = store_->GetJob(id, /*with_spec=*/false);
  job->created_unix_ms = job->updated_unix_ms = created.ok() ? created->created_unix_ms : NowUnixMs();
  {
    base::MutexLock lock(mu_);
    if (shutdown_) return absl::UnavailableError("the coordinator is shutting down");
    jobs_[id] = job;
    scheduler_.AddJob(id);
  }
  StartJob(job);
  return id;
}

void JobManager::StartJob(const std::shared_ptr<Job>& job) {
  base::MutexLock lock(threads_mu_);
  // Without this a coordinator kept one dead thread's stack (8 MiB of address space, two
  // mappings) per job it ever ran, until it stopped (found by the soak, tests/soak/).
  std::erase_if(threads_, [](JobThread& t) {
    if (!t.ended->load()) return false;
    t.thread.join();  // at most the last instructions of a thread already out of RunJob
    return true;
  });
  auto ended = std::make_shared<std::atomic<bool>>(false);
  threads_.push_back({std::thread([this, job, ended] {
                        RunJob(job);
                        ended->store(true);
                      }),
                      ended});
}

void JobManager::FinishJob(const std::shared_ptr<Job>& job, JobState state, const std::string& message) {
  // Ended between snapshots: save the last committed state, so the store can answer for it.
  bool save_snapshot = false;
  {
    base::MutexLock lock(mu_);
    save_snapshot = job->adaptation && !job->snapshot_current &&
                    job->adaptation->iteration() == static_cast<int64_t>(job->reports.size());
  }
  const bool saved = save_snapshot && store_->SaveSnapshot(job->id, job->adaptation->iteration(),
                                                           job->adaptation->Snapshot()).ok();
  const absl::Status stored = store_->SetState(job->id, state, message);
  base::MutexLock lock(mu_);
  if (saved) job->snapshot_current = true;
  job->state = stored.ok() ? state : JobState::kFailed;
  job->message = stored.ok() ? message : absl::StrCat("store: ", stored.message(), " (recording: ", message, ")");
  job->updated_unix_ms = NowUnixMs();
  // Where the store does not say what memory does (its write failed), the job stays here.
  if (stored.ok() && job->snapshot_current) KeepEnded(job);
  job_progress_.NotifyAll();
}

void JobManager::KeepEnded(const std::shared_ptr<Job>& job) {
  ended_in_memory_.push_back(job);
  while (static_cast<int>(ended_in_memory_.size()) > std::max(0, options_.ended_jobs_in_memory)) {
    const std::string id = ended_in_memory_.front()->id;
    ended_in_memory_.pop_front();
    // Those still holding it (its thread's last steps, an old lease, a GetPolicy) free it.
    jobs_.erase(id);
    scheduler_.RemoveJob(id);
    for (auto& [worker_id, worker] : workers_) worker->known.erase(id);
    ++counters_.jobs_evicted;
  }
}

// One iteration's durable record, and what GetPolicy serves once it is committed.
struct JobManager::Commit {
  IterationReport report;
  std::optional<std::string> snapshot;
  envs::PolicyTable pi_new;
};

// Commits a job's iterations in order on a thread of its own, one at a time, so iteration i's
// fsync overlaps the sampling of i + 1; announces each (watchers, GetPolicy) once durable.
class JobManager::Committer {
 public:
  Committer(JobManager* manager, std::shared_ptr<Job> job)
      : manager_(manager), job_(std::move(job)), thread_([this] { Loop(); }) {}
  ~Committer() {
    Drain().IgnoreError();  // the job thread has taken any error from Submit or Drain
    {
      base::MutexLock lock(mu_);
      stop_ = true;
    }
    changed_.NotifyAll();
    thread_.join();
  }

  // Waits for the previous commit, then hands this one over; the previous one's error if any.
  absl::Status Submit(Commit commit) {
    base::MutexLock lock(mu_);
    changed_.Wait(lock, [this] {
      mu_.AssertHeld();
      return Idle();
    });
    if (!error_.ok()) return error_;
    next_ = std::move(commit);
    changed_.NotifyAll();
    return absl::OkStatus();
  }

  absl::Status Drain() {
    base::MutexLock lock(mu_);
    changed_.Wait(lock, [this] {
      mu_.AssertHeld();
      return Idle();
    });
    return error_;
  }

 private:
  bool Idle() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !next_.has_value() && !busy_; }
  bool HasWork() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return next_.has_value() || stop_; }

  void Loop() {
    while (true) {
      Commit commit;
      {
        base::MutexLock lock(mu_);
        changed_.Wait(lock, [this] {
          mu_.AssertHeld();
          return HasWork();
        });
        if (!next_) return;
        commit = *std::move(next_);
        next_.reset();
        busy_ = true;
      }
      const int64_t iteration = commit.report.record.iteration;
      absl::Status st = manager_->store_->CommitIteration(job_->id, iteration, EncodeReport(commit.report),
                                                          commit.snapshot);
      if (st.ok()) {
        {
          base::WriterMutexLock lock(job_->policy_mu);
          job_->committed_pi_new = std::move(commit.pi_new);
          job_->committed_iterations = iteration + 1;
        }
        base::MutexLock lock(manager_->mu_);
        job_->reports.push_back(commit.report);
        job_->snapshot_current = commit.snapshot.has_value();
        job_->updated_unix_ms = NowUnixMs();
        manager_->job_progress_.NotifyAll();
      }
      base::MutexLock lock(mu_);
      if (!st.ok()) error_ = st;
      busy_ = false;
      changed_.NotifyAll();
    }
  }

  JobManager* manager_;
  std::shared_ptr<Job> job_;
  base::Mutex mu_;
  base::CondVar changed_;  // next_, busy_ or stop_ changed
  std::optional<Commit> next_ ABSL_GUARDED_BY(mu_);
  bool busy_ ABSL_GUARDED_BY(mu_) = false;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status error_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;
};

void JobManager::RunJob(std::shared_ptr<Job> job) {
  if (job->state != JobState::kRunning) {
    if (absl::Status st = store_->SetState(job->id, JobState::kRunning, ""); !st.ok()) {
      FinishJob(job, JobState::kFailed, absl::StrCat("store: ", st.message()));
      return;
    }
    base::MutexLock lock(mu_);
    job->state = JobState::kRunning;
    job->updated_unix_ms = NowUnixMs();
  }
  job->started = absl::Now();
  // Small policies are snapshotted with every iteration; large ones (a 10^6-state table is 32
  // MB) at most every few seconds and at the end. A restart resumes from the last snapshot
  // and replays the iterations after it: deterministic, so they come out as committed.
  const size_t snapshot_bytes = job->adaptation->pi_new().data().size() * sizeof(double);
  const bool snapshot_always = snapshot_bytes <= options_.snapshot_every_iteration_bytes;
  absl::Time last_snapshot = absl::Now();
  RemoteSource source(this, job);
  Committer committer(this, job);
  while (!job->adaptation->done()) {
    {
      base::MutexLock lock(mu_);
      if (job->cancel_requested || shutdown_) break;
    }
    absl::StatusOr<core::IterationRecord> record = job->adaptation->RunIteration(source);
    if (!record.ok()) {
      if (absl::IsCancelled(record.status())) break;
      committer.Drain().IgnoreError();  // the job fails with the iteration's own error
      FinishJob(job, JobState::kFailed, std::string(record.status().message()));
      return;
    }
    IterationReport report{*record, absl::ToDoubleSeconds(absl::Now() - job->started)};
    std::optional<IterationReport> replayed;
    {
      base::MutexLock lock(mu_);
      if (record->iteration < static_cast<int64_t>(job->reports.size())) {
        replayed = job->reports[static_cast<size_t>(record->iteration)];
      }
    }
    if (replayed) {  // committed before a restart: check it came out the same, and go on
      if (replayed->record.mean_return != record->mean_return ||
          replayed->record.total_env_steps != record->total_env_steps) {
        FinishJob(job, JobState::kFailed,
                  absl::StrCat("replaying iteration ", record->iteration,
                               " after a restart gave a different batch than was committed"));
        return;
      }
      continue;
    }
    std::optional<std::string> snapshot;
    if (snapshot_always || job->adaptation->done() || absl::Now() - last_snapshot >= options_.snapshot_interval) {
      snapshot = job->adaptation->Snapshot();
      last_snapshot = absl::Now();
    }
    // Committed (while the next iteration samples) before it is announced.
    const absl::Status committed =
        committer.Submit(Commit{report, std::move(snapshot), job->adaptation->pi_new()});
    if (!committed.ok()) {
      FinishJob(job, JobState::kFailed, absl::StrCat("store: ", committed.message()));
      return;
    }
  }
  if (absl::Status st = committer.Drain(); !st.ok()) {
    FinishJob(job, JobState::kFailed, absl::StrCat("store: ", st.message()));
    return;
  }
  bool cancelled = false;
  {
    base::MutexLock lock(mu_);
    cancelled = job->cancel_requested;
  }
  if (job->adaptation->done()) {
    FinishJob(job, JobState::kDone, job->adaptation->stop_reason());
  } else if (cancelled) {
    FinishJob(job, JobState::kCancelled, "cancelled by a client");
  }
  // Otherwise the coordinator is shutting down: the job stays running in the store.
}

JobView JobManager::ViewOf(const Job& job) const {
  JobView view;
  view.job_id = job.id;
  view.request = job.request;
  view.base_policy_shape = job.base_policy_shape;
  view.state = job.state;
  view.message = job.message;
  view.iterations = static_cast<int64_t>(job.reports.size());
  if (!job.reports.empty()) view.last = job.reports.back();
  if (view.last) view.total_env_steps = view.last->record.total_env_steps;
  view.optimal_return = job.optimal_return;
  view.created_unix_ms = job.created_unix_ms;
  view.updated_unix_ms = job.updated_unix_ms;
  view.max_iterations = job.max_iterations;
  view.params_text = job.params_text;
  return view;
}

absl::StatusOr<JobView> JobManager::GetJob(absl::string_view job_id) {
  {
    base::MutexLock lock(mu_);
    if (auto it = jobs_.find(std::string(job_id)); it != jobs_.end()) return ViewOf(*it->second);
  }
  return StoredView(job_id);
}

absl::StatusOr<JobView> JobManager::StoredView(absl::string_view job_id) {
  absl::StatusOr<StoredJob> stored = store_->GetJob(job_id, /*with_spec=*/false);
  if (absl::IsNotFound(stored.status())) return absl::NotFoundError(absl::StrCat("no job '", job_id, "'"));
  if (!stored.ok()) return stored.status();
  if (stored->summary.empty()) stored = store_->GetJob(job_id);  // an older job: its spec has the request
  if (!stored.ok()) return stored.status();
  return ViewOfStored(*stored);
}

absl::StatusOr<JobManager::JobPage> JobManager::ListJobs(int page_size, absl::string_view page_token) {
  if (page_size < 0) return absl::InvalidArgumentError(absl::StrCat("page_size must be >= 0; got ", page_size));
  std::optional<JobStore::ListAfter> after;
  if (!page_token.empty()) {  // "<created_unix_ms>:<job id>" of the last job of the page before
    const size_t colon = page_token.find(':');
    JobStore::ListAfter key;
    if (colon == absl::string_view::npos || colon + 1 == page_token.size() ||
        !absl::SimpleAtoi(page_token.substr(0, colon), &key.created_unix_ms)) {
      return absl::InvalidArgumentError(
          absl::StrCat("page_token '", page_token, "' is not one this coordinator gave (use next_page_token)"));
    }
    key.job_id = std::string(page_token.substr(colon + 1));
    after = std::move(key);
  }
  ERPO_ASSIGN_OR_RETURN(std::vector<StoredJob> stored,
                        store_->ListJobs(/*with_specs=*/false, after, page_size > 0 ? page_size + 1 : 0));
  JobPage page;
  if (page_size > 0 && static_cast<int>(stored.size()) > page_size) {
    stored.resize(static_cast<size_t>(page_size));
    page.next_page_token = absl::StrCat(stored.back().created_unix_ms, ":", stored.back().job_id);
  }
  std::vector<JobView>& views = page.jobs;
  views.reserve(stored.size());
  std::vector<size_t> older;  // stored without a summary: their specs are read below
  {
    base::MutexLock lock(mu_);
    for (const StoredJob& s : stored) {
      if (auto it = jobs_.find(s.job_id); it != jobs_.end()) {
        views.push_back(ViewOf(*it->second));  // in memory: newer than the store
      } else {
        if (s.summary.empty()) older.push_back(views.size());
        views.push_back(ViewOfStored(s));
      }
    }
  }
  for (const size_t i : older) {
    if (auto full = store_->GetJob(views[i].job_id); full.ok()) views[i] = ViewOfStored(*full);
  }
  return page;
}

absl::StatusOr<JobView> JobManager::Cancel(absl::string_view job_id) {
  {
    base::MutexLock lock(mu_);
    if (auto it = jobs_.find(std::string(job_id)); it != jobs_.end()) {
      Job& job = *it->second;
      if (!IsFinal(job.state)) {
        job.cancel_requested = true;
        job_progress_.NotifyAll();
      }
      return ViewOf(job);
    }
  }
  return StoredView(job_id);  // every job not in memory has ended
}

absl::StatusOr<JobManager::WatchResult> JobManager::Watch(absl::string_view job_id,
                                                          int64_t from_iteration, absl::Duration timeout) {
  if (from_iteration < 0) return absl::InvalidArgumentError("from_iteration must be >= 0");
  std::shared_ptr<Job> job;
  {
    base::MutexLock lock(mu_);
    if (auto it = jobs_.find(std::string(job_id)); it != jobs_.end()) job = it->second;
    if (job != nullptr) {
      job_progress_.WaitFor(lock, absl::ToChronoMilliseconds(timeout), [&] {
        mu_.AssertHeld();
        return static_cast<int64_t>(job->reports.size()) > from_iteration || IsFinal(job->state) || shutdown_;
      });
      WatchResult result;
      for (size_t i = static_cast<size_t>(from_iteration); i < job->reports.size(); ++i) {
        result.iterations.push_back(job->reports[i]);
      }
      result.job = ViewOf(*job);
      return result;
    }
  }
  // Not in memory: ended, so its reports are in the store and no more will come.
  WatchResult result;
  ERPO_ASSIGN_OR_RETURN(result.job, StoredView(job_id));
  ERPO_ASSIGN_OR_RETURN(std::vector<StoredIteration> stored, store_->ListIterations(job_id, from_iteration));
  for (const StoredIteration& it : stored) {
    ERPO_ASSIGN_OR_RETURN(IterationReport report, DecodeReport(it.record));
    result.iterations.push_back(std::move(report));
  }
  return result;
}

absl::StatusOr<std::pair<envs::PolicyTable, int64_t>> JobManager::GetPolicy(absl::string_view job_id,
                                                                            PolicyWhich which) {
  std::shared_ptr<Job> job;
  {
    base::MutexLock lock(mu_);
    if (auto it = jobs_.find(std::string(job_id)); it != jobs_.end()) job = it->second;
  }
  if (job == nullptr) {  // ended: from the store
    ERPO_ASSIGN_OR_RETURN(job, Reload(job_id));
  }
  if (job->adaptation == nullptr) {
    return absl::FailedPreconditionError(absl::StrCat("job '", job_id, "' has no policy: ", job->message));
  }
  envs::PolicyTable pi_new;
  int64_t iterations = 0;
  {
    base::ReaderMutexLock lock(job->policy_mu);
    pi_new = job->committed_pi_new;
    iterations = job->committed_iterations;
  }
  if (which == PolicyWhich::kNew) return std::make_pair(std::move(pi_new), iterations);
  const core::AdaptationJob& a = *job->adaptation;  // pi_old and the parameters do not change
  envs::PolicyTable train = core::AdaptationJob::MixPolicies(a.pi_old(), std::move(pi_new), a.params().WeightAt(iterations));
  if (which == PolicyWhich::kGreedy) {
    train = envs::PolicyTable::Deterministic(train.num_actions(), train.GreedyActions());
  }
  return std::make_pair(std::move(train), iterations);
}

absl::StatusOr<std::shared_ptr<JobManager::Job>> JobManager::Reload(absl::string_view job_id) {
  absl::StatusOr<StoredJob> found = store_->GetJob(job_id);
  if (absl::IsNotFound(found.status())) return absl::NotFoundError(absl::StrCat("no job '", job_id, "'"));
  ERPO_ASSIGN_OR_RETURN(StoredJob stored, std::move(found));
  auto request = DecodeJobRequest(stored.spec);
  auto created = request.ok() ? CreateJob(stored.job_id, *std::move(request)) : request.status();
  if (!created.ok()) {  // failed at a restart, say, because its level no longer resolves
    return absl::FailedPreconditionError(absl::StrCat("job '", job_id, "' has no policy: ", stored.message));
  }
  std::shared_ptr<Job> job = *std::move(created);
  ERPO_ASSIGN_OR_RETURN(std::optional<std::string> snapshot, store_->LatestSnapshot(job_id));
  if (snapshot) ERPO_RETURN_IF_ERROR(job->adaptation->Restore(*snapshot));
  if (job->adaptation->iteration() != stored.iterations) {
    return absl::DataLossError(absl::StrCat("job '", job_id, "': the stored snapshot is of iteration ",
                                            job->adaptation->iteration(), ", not of the last committed (",
                                            stored.iterations, ")"));
  }
  {
    base::WriterMutexLock lock(job->policy_mu);  // not shared yet: uncontended
    job->committed_pi_new = job->adaptation->pi_new();
    job->committed_iterations = stored.iterations;
  }
  job->message = stored.message;
  return job;
}

uint64_t JobManager::RegisterWorker(absl::string_view name, int slots) {
  base::MutexLock lock(mu_);
  const uint64_t id = next_worker_++;
  auto worker = std::make_unique<Worker>();
  worker->name = std::string(name);
  workers_[id] = std::move(worker);
  scheduler_.AddWorker(id, slots);
  counters_.workers = static_cast<int>(workers_.size());
  WorkChanged();
  return id;
}

void JobManager::UnregisterWorker(uint64_t worker) {
  base::MutexLock lock(mu_);
  scheduler_.RemoveWorker(worker);  // its leases are offered again
  workers_.erase(worker);
  counters_.workers = static_cast<int>(workers_.size());
  WorkChanged();
}

LeaseOffer JobManager::MakeOffer(const LeaseScheduler::Lease& lease, Worker& worker, const Job& job) {
  LeaseOffer offer;
  offer.lease_id = lease.id;
  offer.job_id = job.id;
  offer.env = job.request.env;
  offer.iteration = lease.iteration;
  offer.first_episode = lease.first;
  offer.count = lease.count;
  const core::ErpoParams& params = job.adaptation->params();
  offer.seed = params.seed;
  offer.w = job.w;
  offer.policy_version = job.version;
  offer.fitness_mode = params.fitness_mode;
  offer.gamma = params.gamma;
  offer.whole_episodes = job.want_episodes;
  offer.deadline_ms = absl::ToInt64Milliseconds(options_.lease_timeout);
  // While a job samples, its policies do not change (the update waits for every shard), so
  // reading them here needs no policy lock.
  Worker::Known& known = worker.known[job.id];
  if (!known.has_old) {
    offer.policy_updates.push_back(FullRows(job.adaptation->pi_old(), true, 0));
    known.has_old = true;
  }
  if (known.new_version != job.version) {
    const envs::PolicyTable& pi_new = job.adaptation->pi_new();
    if (known.new_version == job.version - 1 && !job.all_changed) {
      PolicyRowsUpdate delta;
      delta.version = job.version;
      delta.from_version = known.new_version;
      delta.num_states = pi_new.num_states();
      delta.num_actions = pi_new.num_actions();
      delta.rows = job.changed_rows;
      std::sort(delta.rows.begin(), delta.rows.end());
      for (const int32_t s : delta.rows) {
        const auto row = pi_new.row(s);
        delta.probabilities.insert(delta.probabilities.end(), row.begin(), row.end());
      }
      offer.policy_updates.push_back(std::move(delta));
    } else {
      offer.policy_updates.push_back(FullRows(pi_new, false, job.version));
    }
    known.new_version = job.version;
  }
  return offer;
}

void JobManager::WorkChanged() {
  if (scheduler_.work_generation() == notified_generation_) return;
  notified_generation_ = scheduler_.work_generation();
  work_available_.NotifyAll();
}

std::optional<LeaseOffer> JobManager::TryLease(uint64_t worker_id, uint64_t* generation) {
  base::MutexLock lock(mu_);
  *generation = scheduler_.work_generation();
  auto w = workers_.find(worker_id);
  if (shutdown_ || w == workers_.end()) return std::nullopt;
  std::optional<LeaseScheduler::Lease> lease = scheduler_.Take(worker_id, absl::Now());
  if (!lease) return std::nullopt;
  return MakeOffer(*lease, *w->second, *jobs_.at(lease->job_id));
}

void JobManager::WaitForWork(uint64_t generation, absl::Duration timeout) {
  base::MutexLock lock(mu_);
  work_available_.WaitFor(lock, absl::ToChronoMilliseconds(timeout), [&] {
    mu_.AssertHeld();
    return shutdown_ || scheduler_.work_generation() != generation;
  });
}

absl::Status JobManager::SubmitResult(uint64_t worker_id, uint64_t lease_id, int64_t policy_version,
                                      ShardBatch batch) {
  // Checked outside the lock, which every RPC takes: a shard of whole episodes has millions of
  // steps. What the check needs is immutable, and the lease is looked up again afterwards.
  std::shared_ptr<const envs::TabularMdp> mdp;
  int64_t first = 0;
  int64_t count = 0;
  bool want_episodes = false;
  {
    base::MutexLock lock(mu_);
    if (const LeaseScheduler::Lease* lease = scheduler_.Current(worker_id, lease_id)) {
      const Job& job = *jobs_.at(lease->job_id);
      mdp = job.setup.mdp;
      first = lease->first;
      count = lease->count;
      want_episodes = job.want_episodes;
    }
  }
  const bool episodes = std::holds_alternative<rollout::EpisodeBatch>(batch);
  const absl::Status valid = mdp == nullptr ? absl::OkStatus()  // stale: dropped below
                             : episodes != want_episodes
                                 ? absl::InvalidArgumentError("result is in the wrong form for the lease")
                                 : CheckBatch(batch, first, count, *mdp);

  base::MutexLock lock(mu_);
  // The lease as it was, for the job and shard, before Complete ends it.
  const LeaseScheduler::Lease* current = scheduler_.Current(worker_id, lease_id);
  const std::shared_ptr<Job> job = current != nullptr ? jobs_.at(current->job_id) : nullptr;
  const int shard = current != nullptr ? current->shard : -1;
  const int64_t iteration = current != nullptr ? current->iteration : -1;
  const LeaseScheduler::Outcome outcome =
      scheduler_.Complete(worker_id, lease_id, policy_version, valid.ok(), absl::Now());
  // The worker's stream takes its next lease itself once this returns; others are woken only
  // where the result gave them work (a re-offered shard, copies of stragglers).
  WorkChanged();
  if (outcome == LeaseScheduler::Outcome::kStale) {
    ++counters_.results_stale;  // expired, re-offered to someone else, or never this worker's
    return absl::OkStatus();
  }
  if (outcome == LeaseScheduler::Outcome::kRejected) {
    ++counters_.results_rejected;
    return valid;
  }
  ++counters_.results_accepted;
  if (auto* stats = std::get_if<rollout::BatchStatistics>(&batch)) {
    // Merged outside mu_, which every RPC takes. The shard counts as done only once merged, so
    // the job thread cannot take the iteration's statistics, and start the next, before then.
    lock.Unlock();  // `job` holds the job
    {
      base::MutexLock merge_lock(job->merge_mu);
      if (job->merged_iteration == iteration) job->merged.Merge(*stats);
    }
    lock.Lock();
    if (!job->sampling || job->iteration != iteration) return absl::OkStatus();  // ended meanwhile
  } else {
    job->results[shard] = std::move(batch);
  }
  ++job->done_shards;
  // The job thread waits for the whole iteration; waking it for every shard cost a context
  // switch each.
  if (job->done_shards == job->total_shards) job_progress_.NotifyAll();
  return absl::OkStatus();
}

void JobManager::LeaseFailed(uint64_t worker_id, uint64_t lease_id, absl::string_view /*message*/) {
  base::MutexLock lock(mu_);
  const std::optional<std::string> job_id = scheduler_.Fail(worker_id, lease_id, absl::Now());
  if (!job_id) return;
  // Resend its policies: the worker may have lost them.
  if (auto w = workers_.find(worker_id); w != workers_.end()) w->second->known.erase(*job_id);
  WorkChanged();
}

void JobManager::Heard(uint64_t worker) {
  base::MutexLock lock(mu_);
  scheduler_.Heard(worker);
  WorkChanged();
}

bool JobManager::shutting_down() {
  base::MutexLock lock(mu_);
  return shutdown_;
}

void JobManager::Shutdown() {
  base::MutexLock lock(mu_);
  shutdown_ = true;
  work_available_.NotifyAll();
  job_progress_.NotifyAll();
}

ManagerCounters JobManager::counters() {
  base::MutexLock lock(mu_);
  ManagerCounters counters = counters_;
  const LeaseScheduler::Counters& leases = scheduler_.counters();
  counters.leases_offered = leases.leases_offered;
  counters.leases_reoffered = leases.leases_reoffered;
  counters.leases_duplicated = leases.leases_duplicated;
  return counters;
}

}  // namespace erpo::server
