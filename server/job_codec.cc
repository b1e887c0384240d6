#include "server/job_codec.h"

#include <utility>

#include "nlohmann/json.hpp"

namespace erpo::server {
namespace {

using nlohmann::json;

json SourceJson(const core::EnvironmentSource& source) {
  if (!source.upload_digest.empty()) return json{{"upload_digest", source.upload_digest}};
  return source.catalogue_name.empty() ? json{{"spec_text", source.spec_text}}
                                       : json{{"catalogue_name", source.catalogue_name}};
}

core::EnvironmentSource SourceFromJson(const json& j) {
  return core::EnvironmentSource{j.value("catalogue_name", std::string()), j.value("spec_text", std::string()),
                                 j.value("upload_digest", std::string()), nullptr};
}

json OptionalJson(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
std::optional<double> OptionalFromJson(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return std::nullopt;
  return j[key].get<double>();
}

}  // namespace

std::string EncodeJobRequest(const JobRequest& request) {
  json j = {{"env", SourceJson(request.env)},
            {"preset", request.preset},
            {"params", request.params},
            {"seed", request.seed},
            {"evaluate", request.evaluate},
            {"eval_every", request.eval_every}};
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
    request.eval_every = j.value("eval_every", int64_t{0});  // absent before it was on the wire
    return request;
  } catch (const json::exception& e) {
    return absl::DataLossError(absl::StrCat("a stored job spec is not a job request: ", e.what()));
  }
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
              {"evaluated_iteration", r.evaluated_iteration ? json(*r.evaluated_iteration) : json(nullptr)},
              {"return_ci95", r.return_ci95},
              {"wall_seconds", report.wall_seconds},
              {"result", r.result},
              {"warning", r.warning},
              {"nothing_learnt", r.nothing_learnt}}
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
    r.return_ci95 = j.value("return_ci95", 0.0);
    if (const auto it = j.find("evaluated_iteration"); it != j.end() && !it->is_null()) {
      r.evaluated_iteration = it->get<int64_t>();
    } else if (r.train_optimality || r.greedy_optimality) {
      r.evaluated_iteration = r.iteration;  // recorded before evaluations could lag
    }
    report.wall_seconds = j.value("wall_seconds", 0.0);
    r.result = j.value("result", std::string());
    r.warning = j.value("warning", std::string());
    r.nothing_learnt = j.value("nothing_learnt", false);
  } catch (const json::exception& e) {
    return absl::DataLossError(absl::StrCat("an iteration record is damaged: ", e.what()));
  }
  return report;
}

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

}  // namespace erpo::server
