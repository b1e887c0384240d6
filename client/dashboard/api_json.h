#ifndef ERPO_CLIENT_DASHBOARD_API_JSON_H_
#define ERPO_CLIENT_DASHBOARD_API_JSON_H_

// The dashboard's JSON: what its HTTP API answers (docs/DASHBOARD.md lists the fields), made
// from the client API's messages. Pure functions.

#include <optional>
#include <string>

#include "client/job_labels.h"
#include "erpo/v1/jobs.pb.h"
#include "grpcpp/support/status.h"
#include "nlohmann/json.hpp"

namespace erpo::client::dashboard {

// StateName and EnvLabel (client/job_labels.h) name states and environments as the CLI does.
// StateName's inverse, for the jobs filter; unset for any other name.
std::optional<v1::JobState> ParseState(const std::string& name);
bool IsFinal(v1::JobState state);

// A job's base: EnvLabel of its base environment, or "policy S x A" for a table.
std::string BaseLabel(const v1::JobSpec& spec);

// One row of the jobs table: job_id, env, base, state, message, iteration (iterations
// committed), max_iterations, env_steps, optimality (pi_train's exact one, null if none yet),
// greedy_optimality, steps_per_second, eta_seconds (at most this long: the iterations left of
// max_iterations at the mean pace so far; null unless running), created_unix_ms,
// updated_unix_ms.
nlohmann::json JobRowJson(const v1::Job& job);

// One job in full: its row, plus spec (env, base, preset, seed, evaluate, params: the
// overrides given), params (the resolved parameters, key -> value), optimal_return,
// batch_return, result and warning of a finished job.
nlohmann::json JobDetailJson(const v1::Job& job);

// One point of the learning curve: iteration, env_steps (total so far), w, batch_return and
// batch_return_ci95, batch_optimality (the batch return against `optimal_return`, by the
// same measure as the exact one; null without an optimum), optimality and greedy_optimality
// (exact, null if not evaluated), evaluated_iteration (the iteration the exact figures are
// of), wall_seconds.
nlohmann::json CurvePointJson(const v1::IterationEvent& event,
                              std::optional<double> optimal_return);

// A job as a listing shows it after `event`, its newest committed iteration: what WatchJob
// tells between two ListJobs. A queued job that reports an iteration is running.
void ApplyIteration(const v1::IterationEvent& event, v1::Job* job);

// Whether `incoming` (from a ListJobs or a CancelJob) should replace `known` (which a
// WatchJob may have brought further): unless it is an older view of the same running job, or
// a view from before the job ended.
bool ReplacesKnownView(const v1::Job& incoming, const v1::Job& known);

// The HTTP status for a failed call: 400 INVALID_ARGUMENT, 401 UNAUTHENTICATED, 403
// PERMISSION_DENIED, 404 NOT_FOUND, 409 FAILED_PRECONDITION, 503 UNAVAILABLE or
// DEADLINE_EXCEEDED (the coordinator is not reachable), 502 otherwise.
int HttpStatusFor(grpc::StatusCode code);
// {"error": message, "code": "INVALID_ARGUMENT", ...}: the coordinator's own message, or for
// an unreachable coordinator one that names `address`.
nlohmann::json ErrorJson(const grpc::Status& status, const std::string& address);

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_API_JSON_H_
