#include "client/dashboard/api_json.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "envs/oracle.h"

namespace erpo::client::dashboard {
namespace {

using nlohmann::json;

json OptionalJson(bool has, double value) { return has ? json(value) : json(nullptr); }

std::string CodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    default:
      return absl::StrCat("CODE_", static_cast<int>(code));
  }
}

}  // namespace

std::optional<v1::JobState> ParseState(const std::string& name) {
  for (v1::JobState state : {v1::JOB_STATE_QUEUED, v1::JOB_STATE_RUNNING, v1::JOB_STATE_DONE,
                             v1::JOB_STATE_FAILED, v1::JOB_STATE_CANCELLED}) {
    if (StateName(state) == name) return state;
  }
  return std::nullopt;
}

bool IsFinal(v1::JobState state) {
  return state == v1::JOB_STATE_DONE || state == v1::JOB_STATE_FAILED ||
         state == v1::JOB_STATE_CANCELLED;
}

std::string BaseLabel(const v1::JobSpec& spec) {
  if (spec.has_base_env()) return EnvLabel(spec.base_env());
  if (spec.has_base_policy()) {
    return absl::StrCat("policy ", spec.base_policy().states(), " x ",
                        spec.base_policy().actions());
  }
  return "";
}

json JobRowJson(const v1::Job& job) {
  const v1::IterationEvent& last = job.last();
  const bool has_iterations = job.iterations() > 0;
  const double seconds = last.wall_seconds();
  json steps_per_second = has_iterations && seconds > 0
                              ? json(static_cast<double>(last.total_env_steps()) / seconds)
                              : json(nullptr);
  json eta = nullptr;
  if (job.state() == v1::JOB_STATE_RUNNING && has_iterations && job.max_iterations() > 0) {
    const double per_iteration = seconds / static_cast<double>(job.iterations());
    eta = per_iteration *
          static_cast<double>(std::max<int64_t>(0, job.max_iterations() - job.iterations()));
  }
  return json{{"job_id", job.job_id()},
              {"env", EnvLabel(job.spec().env())},
              {"base", BaseLabel(job.spec())},
              {"state", StateName(job.state())},
              {"message", job.message()},
              {"iteration", job.iterations()},
              {"max_iterations", job.max_iterations()},
              {"env_steps", job.total_env_steps()},
              {"optimality", OptionalJson(has_iterations && last.has_train_optimality(),
                                          last.train_optimality())},
              {"greedy_optimality", OptionalJson(has_iterations && last.has_greedy_optimality(),
                                                 last.greedy_optimality())},
              {"steps_per_second", steps_per_second},
              {"eta_seconds", eta},
              {"created_unix_ms", job.created_unix_ms()},
              {"updated_unix_ms", job.updated_unix_ms()}};
}

json JobDetailJson(const v1::Job& job) {
  json detail = JobRowJson(job);
  const v1::JobSpec& spec = job.spec();
  json overrides = json::object();
  for (const auto& [key, value] : spec.params()) overrides[key] = value;
  detail["spec"] = json{{"env", EnvLabel(spec.env())},
                        {"env_is_spec_text", spec.env().has_spec_text()},
                        {"base", BaseLabel(spec)},
                        {"preset", spec.preset().empty() ? "default" : spec.preset()},
                        {"seed", spec.seed() == 0 ? 1 : spec.seed()},
                        {"evaluate", spec.evaluate()},
                        {"params", overrides}};
  json resolved = json::object();
  for (absl::string_view pair : absl::StrSplit(job.params(), ' ', absl::SkipEmpty())) {
    const size_t eq = pair.find('=');
    if (eq == absl::string_view::npos) continue;  // not a key=value: nothing to show
    resolved[std::string(pair.substr(0, eq))] = std::string(pair.substr(eq + 1));
  }
  detail["params"] = resolved;
  detail["optimal_return"] = OptionalJson(job.has_optimal_return(), job.optimal_return());
  const v1::IterationEvent& last = job.last();
  detail["batch_return"] = job.iterations() > 0 ? json(last.mean_return()) : json(nullptr);
  detail["evaluated_iteration"] =
      last.has_evaluated_iteration() ? json(last.evaluated_iteration()) : json(nullptr);
  detail["result"] = last.result().empty() ? json(nullptr) : json(last.result());
  detail["warning"] = last.warning().empty() ? json(nullptr) : json(last.warning());
  return detail;
}

json CurvePointJson(const v1::IterationEvent& event, std::optional<double> optimal_return) {
  const bool has_optimum = optimal_return && envs::OptimalityDefined(*optimal_return);
  return json{
      {"iteration", event.iteration()},
      {"env_steps", event.total_env_steps()},
      {"w", event.w()},
      {"batch_return", event.mean_return()},
      {"batch_return_ci95", event.mean_return_ci95()},
      {"batch_optimality",
       has_optimum ? json(envs::Optimality(event.mean_return(), *optimal_return)) : json(nullptr)},
      {"optimality", OptionalJson(event.has_train_optimality(), event.train_optimality())},
      {"greedy_optimality", OptionalJson(event.has_greedy_optimality(), event.greedy_optimality())},
      {"evaluated_iteration",
       event.has_evaluated_iteration() ? json(event.evaluated_iteration()) : json(nullptr)},
      {"wall_seconds", event.wall_seconds()}};
}

void ApplyIteration(const v1::IterationEvent& event, v1::Job* job) {
  if (event.iteration() + 1 < job->iterations()) return;  // older than what the job shows
  v1::IterationEvent merged = event;
  // An event without an evaluation keeps the newest one so far, as Job.last does.
  if (!event.has_train_optimality() && job->last().has_train_optimality()) {
    merged.set_train_return(job->last().train_return());
    merged.set_train_optimality(job->last().train_optimality());
    if (job->last().has_evaluated_iteration())
      merged.set_evaluated_iteration(job->last().evaluated_iteration());
  }
  if (!event.has_greedy_optimality() && job->last().has_greedy_optimality()) {
    merged.set_greedy_optimality(job->last().greedy_optimality());
  }
  *job->mutable_last() = std::move(merged);
  job->set_iterations(event.iteration() + 1);
  job->set_total_env_steps(event.total_env_steps());
  if (job->state() == v1::JOB_STATE_QUEUED) job->set_state(v1::JOB_STATE_RUNNING);
}

bool ReplacesKnownView(const v1::Job& incoming, const v1::Job& known) {
  // A job never leaves a final state; CancelJob answers before the job has stopped.
  if (IsFinal(known.state()) && !IsFinal(incoming.state())) return false;
  return IsFinal(incoming.state()) || incoming.state() != known.state() ||
         incoming.iterations() >= known.iterations();
}

int HttpStatusFor(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::INVALID_ARGUMENT:
      return 400;
    case grpc::StatusCode::UNAUTHENTICATED:
      return 401;
    case grpc::StatusCode::PERMISSION_DENIED:
      return 403;
    case grpc::StatusCode::NOT_FOUND:
      return 404;
    case grpc::StatusCode::FAILED_PRECONDITION:
      return 409;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return 503;
    default:
      return 502;
  }
}

json ErrorJson(const grpc::Status& status, const std::string& address) {
  std::string message = status.error_message();
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      message = absl::StrCat("cannot reach the coordinator at ", address, " (",
                             status.error_message(), ")");
      break;
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
      message =
          absl::StrCat("the coordinator refused the dashboard's token: ", status.error_message(),
                       " (erpo --token-file FILE dashboard gives it a client token)");
      break;
    default:
      break;
  }
  return json{{"error", message}, {"code", CodeName(status.error_code())}};
}

}  // namespace erpo::client::dashboard
