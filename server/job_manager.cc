#include "server/job_manager.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <random>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/mutex.h"
#include "base/sha256.h"
#include "base/status_macros.h"
#include "envs/catalogue.h"
#include "envs/environment_spec.h"
#include "rollout/parallel_sampler.h"
#include "server/job_codec.h"
#include "server/job_manager_internal.h"
#include "server/metrics.h"

namespace erpo::server {
bool IsFinal(JobState state) {
  return state == JobState::kDone || state == JobState::kFailed || state == JobState::kCancelled;
}

JobManager::JobManager(std::unique_ptr<JobStore> store, ManagerOptions options)
    : store_(std::move(store)),
      uploads_(std::make_unique<TableUploads>(store_.get(), options.uploads)),
      options_(options),
      metrics_(options.metrics != nullptr ? options.metrics : std::make_shared<CoordinatorMetrics>()),
      scheduler_(options.lease_timeout) {
  metrics_->SetStateSource([this] { return MetricsState(); });
}

JobManager::~JobManager() {
  metrics_->SetStateSource(nullptr);  // waits for a scrape in progress
  Shutdown();
  base::MutexLock lock(threads_mu_);
  for (JobThread& t : threads_) t.thread.join();
}

absl::StatusOr<std::unique_ptr<JobManager>> JobManager::Open(const std::string& state_dir,
                                                             ManagerOptions options) {
  ERPO_ASSIGN_OR_RETURN(std::unique_ptr<JobStore> store, JobStore::Open(state_dir));
  auto manager = std::unique_ptr<JobManager>(new JobManager(std::move(store), options));
  ERPO_ASSIGN_OR_RETURN(std::vector<StoredJob> stored, manager->store_->ListJobs(/*with_specs=*/false));
  std::array<int64_t, 5> by_state{};  // what each stored job ends up as here
  auto count = [&by_state](JobState state) { ++by_state[static_cast<size_t>(state)]; };
  for (StoredJob& s : stored) {
    // An ended job stays in the store: GetJob, Watch and GetPolicy read it from there. One
    // stored by an older coordinator gets its summary first.
    if (IsFinal(s.state) && !s.summary.empty()) {
      count(s.state);
      continue;
    }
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
    if (IsFinal(s.state)) {
      count(s.state);
      continue;
    }
    std::shared_ptr<Job> j;
    if (job.ok()) {
      j = *job;
      ERPO_ASSIGN_OR_RETURN(std::optional<std::string> snapshot, manager->store_->LatestSnapshot(s.job_id));
      absl::Status restored = snapshot ? j->adaptation->Restore(*snapshot) : absl::OkStatus();
      {
        base::WriterMutexLock lock(j->policy_mu);  // not shared yet: uncontended
        j->committed_pi_new = j->adaptation->ResultPiNew();
        j->committed_w = j->adaptation->ResultWeight();
        j->committed_iterations = j->adaptation->iteration();
      }
      j->snapshot_current = restored.ok() && j->adaptation->iteration() == s.iterations;
      ERPO_ASSIGN_OR_RETURN(std::vector<StoredIteration> iterations, manager->store_->ListIterations(s.job_id, 0));
      for (const StoredIteration& it : iterations) {
        auto report = DecodeReport(it.record);
        if (report.ok()) j->AddReport(*std::move(report));
      }
      if (!restored.ok()) {
        ERPO_RETURN_IF_ERROR(manager->store_->SetState(s.job_id, JobState::kFailed,
                                                       absl::StrCat("cannot resume: ", restored.message())));
        count(JobState::kFailed);
        continue;
      }
    } else {
      // A job that no longer resolves (say its catalogue level was removed) is kept, failed.
      ERPO_RETURN_IF_ERROR(manager->store_->SetState(s.job_id, JobState::kFailed,
                                                     absl::StrCat("cannot resume: ", job.status().message())));
      count(JobState::kFailed);
      continue;
    }
    j->state = s.state;
    j->message = s.message;
    j->created_unix_ms = s.created_unix_ms;
    j->updated_unix_ms = s.updated_unix_ms;
    count(s.state);
    {
      base::MutexLock lock(manager->mu_);
      manager->jobs_[j->id] = j;
      manager->scheduler_.AddJob(j->id);
      // Before the job's thread can move it: the counts so far, this job's included.
      for (size_t i = 0; i < by_state.size(); ++i) manager->jobs_by_state_[i] += by_state[i];
      by_state = {};
    }
    manager->StartJob(j);
  }
  {
    base::MutexLock lock(manager->mu_);
    for (size_t i = 0; i < by_state.size(); ++i) manager->jobs_by_state_[i] += by_state[i];
  }
  return manager;
}

absl::StatusOr<core::AdaptationSetup> PrepareJob(const JobRequest& request, const envs::OracleOptions& oracle) {
  core::AdaptationRequest adaptation;
  adaptation.env_name = !request.env.catalogue_name.empty() ? request.env.catalogue_name
                        : !request.env.upload_digest.empty() ? request.env.upload_digest
                                                             : "environment spec";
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
    adaptation.base_name = !request.base_env->catalogue_name.empty() ? request.base_env->catalogue_name
                           : !request.base_env->upload_digest.empty() ? request.base_env->upload_digest
                                                                      : "base spec";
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
  // Uploaded tables by digest: parsed once, shared by the jobs that name them.
  for (auto [source, field] : {std::pair(&request.env, "spec.env"),
                               std::pair(request.base_env ? &*request.base_env : nullptr, "spec.base_env")}) {
    if (source == nullptr || source->upload_digest.empty()) continue;
    auto table = uploads_->Table(source->upload_digest);
    if (!table.ok()) return absl::InvalidArgumentError(absl::StrCat(field, ".upload_digest: ", table.status().message()));
    source->table = *std::move(table);
  }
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
  job->memory_bytes = static_cast<int64_t>(setup.mdp->TableBytes()) +
                      (setup.base_mdp != nullptr ? static_cast<int64_t>(setup.base_mdp->TableBytes()) : 0) +
                      int64_t{5} * setup.mdp->num_pairs() * static_cast<int64_t>(sizeof(double));
  job->params_text = core::FormatErpoParams(setup.params);
  core::AdaptationJob::Options options;
  options.params = setup.params;
  options.mdp = setup.mdp;
  options.pi_old = std::move(setup.pi_old);  // the adaptation job keeps the only copy
  options.base_mdp = setup.base_mdp;
  if (job->request.evaluate) options.optimal_return = setup.optimal_return;
  // 0: within 10% of the sampling (AdaptationJob::Options::eval_every).
  options.eval_every = job->request.eval_every;
  options.background_evaluation = true;  // iterations never wait for the oracle
  options.oracle = options_.oracle;
  ERPO_ASSIGN_OR_RETURN(job->adaptation, core::AdaptationJob::Create(std::move(options)));
  {
    base::WriterMutexLock lock(job->policy_mu);  // not shared yet: uncontended
    job->committed_pi_new = job->adaptation->pi_new();
    job->committed_w = job->adaptation->CurrentWeight();
  }
  setup.pi_old = envs::PolicyTable();
  // Only compare's warm starts use them; clear() would keep their 8 bytes a pair allocated.
  setup.base_q_values = std::vector<double>();
  job->setup = std::move(setup);
  return job;
}

namespace {

// Whether the request names an environment whose tables and optimum can take seconds and
// hundreds of MB to build: a map or a generated GridWorld of over 2^16 cells (a catalogue level
// or a spec text), a spec text over 64 KiB, or an uploaded table. (A base policy is not: its
// shape is checked against the environment at once, in SubmitJob.) INVALID_ARGUMENT, naming
// the field, for a spec text that does not parse.
absl::StatusOr<bool> IsLargeRequest(const JobRequest& request) {
  constexpr size_t kLargeSpecText = 64 << 10;
  constexpr int64_t kLargeCells = int64_t{1} << 16;
  bool large = false;
  for (const core::EnvironmentSource* source : {&request.env, request.base_env ? &*request.base_env : nullptr}) {
    if (source == nullptr) continue;
    const char* field = source == &request.env ? "spec.env" : "spec.base_env";
    std::optional<envs::EnvironmentSpec> spec;
    if (!source->upload_digest.empty()) {
      large = true;
    } else if (!source->spec_text.empty()) {
      large |= source->spec_text.size() > kLargeSpecText;
      absl::StatusOr<envs::EnvironmentSpec> parsed = envs::ParseEnvironmentSpec(source->spec_text);
      if (!parsed.ok()) return absl::InvalidArgumentError(absl::StrCat(field, ": ", parsed.status().message()));
      spec = *std::move(parsed);
    } else if (auto entry = envs::FindCatalogueEntry(source->catalogue_name); entry.ok()) {
      spec = (*entry)->spec;  // an unknown name is refused by CreateJob, in SubmitJob
    }
    if (spec && spec->generator) {
      large |= int64_t{spec->generator->width} * spec->generator->height > kLargeCells;
    } else if (spec) {
      large |= static_cast<int64_t>(spec->map_text.size()) > kLargeCells;  // about a character a cell
    }
  }
  return large;
}

}  // namespace

absl::StatusOr<std::string> JobManager::Submit(JobRequest request, absl::string_view request_id) {
  std::string id;
  if (request_id.empty()) {
    std::random_device random;
    const uint64_t bits = (uint64_t{random()} << 32) ^ random();
    id = absl::StrFormat("job-%016x", bits);
  } else {
    // The first 16 hex digits of the request id's SHA-256: the same id for every retry.
    id = absl::StrCat("job-", base::Sha256Digest(request_id).substr(7, 16));
  }
  // A retry of a stored submission: the same job, nothing started.
  auto same_request = [&]() -> absl::StatusOr<std::string> {
    ERPO_ASSIGN_OR_RETURN(const StoredJob earlier, store_->GetJob(id));
    if (earlier.spec != EncodeJobRequest(request)) {
      return absl::InvalidArgumentError(absl::StrCat("request_id '", request_id, "' was used for job ", id,
                                                     " with another spec; choose a new request_id"));
    }
    return id;
  };
  if (!request_id.empty() && store_->GetJob(id, /*with_spec=*/false).ok()) return same_request();
  std::shared_ptr<Job> job;
  ERPO_ASSIGN_OR_RETURN(const bool large, IsLargeRequest(request));  // its spec texts parse
  if (large) {
    // Acknowledged once stored, prepared on its thread: a placeholder until then. The cheap
    // checks stay here: an upload that is not there is a bad request.
    for (const core::EnvironmentSource* source : {&request.env, request.base_env ? &*request.base_env : nullptr}) {
      if (source == nullptr) continue;
      const char* field = source == &request.env ? "spec.env" : "spec.base_env";
      if (!source->upload_digest.empty()) {
        absl::StatusOr<StoredUpload> upload = uploads_->Get(source->upload_digest);
        if (!upload.ok() || !upload->complete) {
          return absl::InvalidArgumentError(absl::StrCat(field, ".upload_digest: ",
                                                         upload.ok() ? "the upload is not complete" : upload.status().message()));
        }
      }
    }
    {
      base::MutexLock lock(mu_);
      if (large_pending_ >= options_.max_large_pending) {
        return absl::ResourceExhaustedError(absl::StrCat(
            "the coordinator has ", options_.max_large_pending,
            " large submissions (an environment of over 2^16 cells, a spec text over 64 KiB or an uploaded table) "
            "waiting to be prepared, its limit; retry in a few seconds"));
      }
      ++large_pending_;
    }
    job = std::make_shared<Job>();
    job->id = id;
    job->request = request;
    if (request.base_policy) {
      job->base_policy_shape.emplace(request.base_policy->num_states(), request.base_policy->num_actions());
    }
    job->message = "preparing: building the environments and the base's optimum";
    job->snapshot_current = true;  // nothing to snapshot before it has an adaptation
  } else {
    ERPO_ASSIGN_OR_RETURN(job, CreateJob(id, request));
  }
  auto unpend = [&] {
    if (!large) return;
    base::MutexLock lock(mu_);
    --large_pending_;
  };
  StoredJob stored;
  stored.job_id = id;
  // Encoded once the request is known good: a base policy of 60 MB of the wrong shape was
  // turned into text before it was refused.
  stored.spec = EncodeJobRequest(request);
  stored.state = JobState::kQueued;
  {
    base::MutexLock lock(mu_);  // the job is not shared yet; ViewOf's contract all the same
    stored.summary = EncodeSummary(ViewOf(*job));
  }
  if (absl::Status created = store_->CreateJob(stored); !created.ok()) {  // acknowledged only once durable
    unpend();
    // Two submissions with one request id at once: the first stored wins, both get its job.
    if (absl::IsAlreadyExists(created) && !request_id.empty()) return same_request();
    return created;
  }
  // The store's stamp, so the job shows the same time once it is answered for from there.
  const absl::StatusOr<StoredJob> created = store_->GetJob(id, /*with_spec=*/false);
  job->created_unix_ms = job->updated_unix_ms = created.ok() ? created->created_unix_ms : NowUnixMs();
  {
    base::MutexLock lock(mu_);
    if (shutdown_) {
      if (large) --large_pending_;
      return absl::UnavailableError("the coordinator is shutting down");
    }
    jobs_[id] = job;
    ++jobs_by_state_[static_cast<size_t>(job->state)];  // queued
    if (!large) scheduler_.AddJob(id);  // a placeholder's is added once it is prepared
  }
  StartJob(job);
  return id;
}

void JobManager::PrepareAndRun(std::shared_ptr<Job> placeholder) {
  {
    base::MutexLock lock(mu_);
    preparation_slot_.Wait(lock, [&] {
      mu_.AssertHeld();
      return large_preparing_ < options_.max_large_preparing || shutdown_;
    });
    if (shutdown_ || placeholder->cancel_requested) {  // shut down: stored as queued, the next start prepares it
      --large_pending_;
      if (shutdown_) return;
    } else {
      ++large_preparing_;
    }
  }
  if (placeholder->cancel_requested) {  // read under mu_ above; only Cancel sets it, never back
    FinishJob(placeholder, JobState::kCancelled, "cancelled while preparing");
    return;
  }
  absl::StatusOr<std::shared_ptr<Job>> prepared = CreateJob(placeholder->id, placeholder->request);
  bool cancelled = false;
  {
    base::MutexLock lock(mu_);
    --large_preparing_;
    --large_pending_;
    preparation_slot_.NotifyOne();
    if (shutdown_) return;
    cancelled = placeholder->cancel_requested;
    if (prepared.ok() && !cancelled) {
      std::shared_ptr<Job>& job = *prepared;
      job->created_unix_ms = placeholder->created_unix_ms;
      job->updated_unix_ms = NowUnixMs();
      jobs_[job->id] = job;  // queued, like the placeholder: the counts stay
      scheduler_.AddJob(job->id);
      job_progress_.NotifyAll();
    }
  }
  if (cancelled) {
    FinishJob(placeholder, JobState::kCancelled, "cancelled while preparing");
    return;
  }
  if (!prepared.ok()) {
    FinishJob(placeholder, JobState::kFailed, absl::StrCat("preparing: ", prepared.status().message()));
    return;
  }
  std::string summary;
  {
    base::MutexLock lock(mu_);
    summary = EncodeSummary(ViewOf(**prepared));
  }
  // The listing's summary gains what preparing found (max_iterations, parameters, optimum).
  // Should the store fail here, the job's first commit fails it and says why.
  store_->SetSummary((*prepared)->id, summary).IgnoreError();
  RunJob(*std::move(prepared));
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
                        if (job->adaptation == nullptr) {
                          PrepareAndRun(job);
                        } else {
                          RunJob(job);
                        }
                        ended->store(true);
                      }),
                      ended});
}

void JobManager::FinishJob(const std::shared_ptr<Job>& job, JobState state, const std::string& message) {
  // A job with a policy stores it as its result with its final state, so the store alone
  // answers for it once it leaves memory (ReadResult); a placeholder that never prepared has none.
  absl::Status stored = absl::UnknownError("no result");
  if (job->adaptation != nullptr) {  // set before the job thread runs, and this is that thread
    base::ReaderMutexLock policy_lock(job->policy_mu);
    const auto bytes = [](const envs::PolicyTable& table) {
      const absl::Span<const double> data = table.data();
      return absl::string_view(reinterpret_cast<const char*>(data.data()), data.size() * sizeof(double));
    };
    StoredResult result;
    result.iterations = job->committed_iterations;
    result.states = job->committed_pi_new.num_states();
    result.actions = job->committed_pi_new.num_actions();
    result.w = job->committed_w;
    result.pi_old = bytes(job->adaptation->pi_old());
    result.pi_new = bytes(job->committed_pi_new);
    stored = store_->EndJob(job->id, state, message, result);
  }
  const bool result_stored = stored.ok();
  if (!result_stored) {
    // No policy, or its result could not be written (a table over SQLite's blob limit, say):
    // the state alone, with the last committed state saved as a snapshot, as Reload reads it.
    bool save_snapshot = false;
    {
      base::MutexLock lock(mu_);
      save_snapshot = job->adaptation && !job->snapshot_current &&
                      job->adaptation->iteration() == static_cast<int64_t>(job->reports.size());
    }
    const bool saved = save_snapshot && store_->SaveSnapshot(job->id, job->adaptation->iteration(),
                                                             job->adaptation->Snapshot()).ok();
    stored = store_->SetState(job->id, state, message);
    if (saved) {
      base::MutexLock lock(mu_);
      job->snapshot_current = true;
    }
  }
  base::MutexLock lock(mu_);
  SetJobState(*job, stored.ok() ? state : JobState::kFailed);
  job->message = stored.ok() ? message : absl::StrCat("store: ", stored.message(), " (recording: ", message, ")");
  job->updated_unix_ms = NowUnixMs();
  // Where the store does not say what memory does (its write failed), the job stays here.
  if (stored.ok() && (result_stored || job->snapshot_current)) KeepEnded(job);
  job_progress_.NotifyAll();
}

void JobManager::KeepEnded(const std::shared_ptr<Job>& job) {
  ended_in_memory_.push_back(job);
  ended_in_memory_bytes_ += job->memory_bytes;
  while (!ended_in_memory_.empty() &&
         (static_cast<int>(ended_in_memory_.size()) > std::max(0, options_.ended_jobs_in_memory) ||
          ended_in_memory_bytes_ > options_.ended_jobs_memory_bytes)) {
    const std::string id = ended_in_memory_.front()->id;
    ended_in_memory_bytes_ -= ended_in_memory_.front()->memory_bytes;
    ended_in_memory_.pop_front();
    // Those still holding it (its thread's last steps, an old lease, a GetPolicy) free it.
    jobs_.erase(id);
    scheduler_.RemoveJob(id);
    policy_sync_.ForgetJob(id);
    ++counters_.jobs_evicted;
  }
}

JobView JobManager::ViewOf(const Job& job) const {
  JobView view;
  view.job_id = job.id;
  view.request = job.request;
  view.base_policy_shape = job.base_policy_shape;
  view.state = job.state;
  view.message = job.message;
  view.iterations = static_cast<int64_t>(job.reports.size());
  if (!job.reports.empty()) {
    view.last = job.reports.back();
    // The newest evaluation so far: with background evaluation most records carry none.
    core::IterationRecord& last = view.last->record;
    if (!last.evaluated_iteration && job.last_evaluated) {
      const core::IterationRecord& r = job.reports[*job.last_evaluated].record;
      last.evaluated_iteration = r.evaluated_iteration;
      last.train_return = r.train_return;
      last.train_optimality = r.train_optimality;
      last.greedy_return = r.greedy_return;
      last.greedy_optimality = r.greedy_optimality;
    }
  }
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

std::string JobManager::PageTokenAfter(int64_t created_unix_ms, absl::string_view job_id) {
  return absl::StrCat(created_unix_ms, ":", job_id);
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
    // A well-formed token must still name a job, at its created time, that this store has.
    absl::StatusOr<StoredJob> named = store_->GetJob(key.job_id, /*with_spec=*/false);
    if (!named.ok() || named->created_unix_ms != key.created_unix_ms) {
      return absl::InvalidArgumentError(
          absl::StrCat("page_token '", page_token, "' is not one this coordinator gave (use next_page_token)"));
    }
    after = std::move(key);
  }
  ERPO_ASSIGN_OR_RETURN(std::vector<StoredJob> stored,
                        store_->ListJobs(/*with_specs=*/false, after, page_size > 0 ? page_size + 1 : 0));
  JobPage page;
  if (page_size > 0 && static_cast<int>(stored.size()) > page_size) {
    stored.resize(static_cast<size_t>(page_size));
    page.next_page_token = PageTokenAfter(stored.back().created_unix_ms, stored.back().job_id);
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
  envs::PolicyTable pi_old, pi_new;
  int64_t iterations = 0;
  double w = 1.0;
  if (job == nullptr) {  // ended: its result from the store
    const bool with_pi_old = which != PolicyWhich::kNew;
    ERPO_ASSIGN_OR_RETURN(
        const bool found, store_->ReadResult(job_id, with_pi_old, [&](const StoredResult& result) {
          const auto table = [&result](absl::string_view bytes) {
            envs::PolicyTable t(result.states, result.actions);
            if (!bytes.empty()) std::memcpy(&t(0, 0), bytes.data(), bytes.size());
            return t;
          };
          pi_new = table(result.pi_new);
          if (with_pi_old) pi_old = table(result.pi_old);
          iterations = result.iterations;
          w = result.w;
        }));
    if (!found) {  // ended under a coordinator older than results: rebuilt from its spec
      ERPO_ASSIGN_OR_RETURN(job, Reload(job_id));
      base::MutexLock lock(mu_);
      ++counters_.ended_jobs_rebuilt;
    }
  }
  if (job != nullptr) {
    if (job->adaptation == nullptr) {
      return absl::FailedPreconditionError(absl::StrCat("job '", job_id, "' has no policy: ", job->message));
    }
    base::ReaderMutexLock lock(job->policy_mu);
    pi_new = job->committed_pi_new;
    iterations = job->committed_iterations;
    w = job->committed_w;
  }
  if (which == PolicyWhich::kNew) return std::make_pair(std::move(pi_new), iterations);
  // pi_old does not change.
  envs::PolicyTable train =
      core::AdaptationJob::MixPolicies(job != nullptr ? job->adaptation->pi_old() : pi_old, std::move(pi_new), w);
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
    job->committed_pi_new = job->adaptation->ResultPiNew();
    job->committed_w = job->adaptation->ResultWeight();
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
  worker->slots = slots;
  workers_[id] = std::move(worker);
  scheduler_.AddWorker(id, slots);
  counters_.workers = static_cast<int>(workers_.size());
  counters_.slots += slots;
  WorkChanged();
  return id;
}

void JobManager::UnregisterWorker(uint64_t worker) {
  base::MutexLock lock(mu_);
  scheduler_.RemoveWorker(worker);  // its leases are offered again
  policy_sync_.ForgetWorker(worker);
  if (auto it = workers_.find(worker); it != workers_.end()) counters_.slots -= it->second->slots;
  workers_.erase(worker);
  counters_.workers = static_cast<int>(workers_.size());
  WorkChanged();
}

LeaseOffer JobManager::MakeOffer(const LeaseScheduler::Lease& lease, const Job& job) {
  LeaseOffer offer;
  offer.lease_id = lease.id;
  offer.job_id = job.id;
  if (policy_sync_.SendEnvironment(lease.worker, job.id)) offer.env = job.request.env;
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
  offer.policy_updates = policy_sync_.UpdatesFor(lease.worker, job.id, job.adaptation->pi_old(),
                                                 job.adaptation->pi_new(), job.version, job.delta,
                                                 job.all_changed);
  return offer;
}

void JobManager::SetJobState(Job& job, JobState state) {
  --jobs_by_state_[static_cast<size_t>(job.state)];
  job.state = state;
  ++jobs_by_state_[static_cast<size_t>(state)];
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
  return MakeOffer(*lease, *jobs_.at(lease->job_id));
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
  rollout::FitnessMode mode = rollout::FitnessMode::kReturnToGo;
  {
    base::MutexLock lock(mu_);
    if (const LeaseScheduler::Lease* lease = scheduler_.Current(worker_id, lease_id)) {
      const Job& job = *jobs_.at(lease->job_id);
      mdp = job.setup.mdp;
      first = lease->first;
      count = lease->count;
      want_episodes = job.want_episodes;
      mode = job.adaptation->params().fitness_mode;
    }
  }
  const bool episodes = std::holds_alternative<rollout::EpisodeBatch>(batch);
  const absl::Status valid = mdp == nullptr ? absl::OkStatus()  // stale: dropped below
                             : episodes != want_episodes
                                 ? absl::InvalidArgumentError("result is in the wrong form for the lease")
                                 : CheckBatch(batch, first, count, *mdp, mode);

  base::MutexLock lock(mu_);
  LeaseScheduler::Lease lease;
  const LeaseScheduler::Outcome outcome =
      scheduler_.Complete(worker_id, lease_id, policy_version, valid.ok(), absl::Now(), &lease);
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
  const std::shared_ptr<Job> job = jobs_.at(lease.job_id);
  const int64_t iteration = lease.iteration;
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
    job->results[lease.shard] = std::move(batch);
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
  // Resend its policies: the worker may have lost them (not for a stale lease: nullopt).
  if (job_id) policy_sync_.Forget(worker_id, *job_id);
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
  preparation_slot_.NotifyAll();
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

CoordinatorState JobManager::MetricsState() {
  base::MutexLock lock(mu_);
  CoordinatorState state;
  state.jobs_by_state = jobs_by_state_;
  state.workers = static_cast<int64_t>(workers_.size());
  for (const auto& [id, worker] : workers_) state.slots += worker->slots;
  state.shards_pending = scheduler_.pending_shards();
  state.leases_outstanding = static_cast<int64_t>(scheduler_.outstanding_leases());
  const LeaseScheduler::Counters& leases = scheduler_.counters();
  state.leases_offered = leases.leases_offered;
  state.leases_reoffered = leases.leases_reoffered;
  state.leases_duplicated = leases.leases_duplicated;
  state.results_accepted = counters_.results_accepted;
  state.results_stale = counters_.results_stale;
  state.results_rejected = counters_.results_rejected;
  state.jobs_evicted = counters_.jobs_evicted;
  state.ended_jobs_rebuilt = counters_.ended_jobs_rebuilt;
  state.iterations_sampled_here = counters_.iterations_sampled_here;
  return state;
}

}  // namespace erpo::server
