#include "client/dashboard/submission.h"

#include <random>
#include <utility>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/sha256.h"
#include "client/policy_files.h"
#include "envs/environment_spec.h"
#include "envs/table_environment.h"
#include "proto/wire.h"

namespace erpo::client::dashboard {
namespace {

using nlohmann::json;

absl::Status Invalid(const std::string& field, const std::string& message) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", message));
}

// A {"name", "base64"} object's bytes, and its name.
absl::StatusOr<std::pair<std::string, std::string>> FileOf(const json& file,
                                                           const std::string& field) {
  if (!file.is_object() || !file.contains("base64") || !file["base64"].is_string()) {
    return Invalid(field, "must be {\"name\": string, \"base64\": the file's bytes in base64}");
  }
  const std::string name = file.value("name", std::string("upload"));
  std::string bytes;
  if (!absl::Base64Unescape(file["base64"].get<std::string>(), &bytes)) {
    return Invalid(field, absl::StrCat("'", name, "' is not valid base64"));
  }
  if (bytes.empty()) return Invalid(field, absl::StrCat("'", name, "' is empty"));
  return std::make_pair(name, std::move(bytes));
}

// An environment file as `erpo submit` reads one: a table is checked and uploaded, anything
// else must parse as a spec text.
absl::Status EnvFileRef(const std::string& name, std::string bytes, const std::string& field,
                        v1::EnvironmentRef* ref, std::map<std::string, std::string>* uploads) {
  if (envs::DetectTableFormat(bytes)) {
    auto table = envs::ReadTable(bytes);
    if (!table.ok()) return Invalid(field, absl::StrCat(name, ": ", table.status().message()));
    if (auto mdp = envs::CompileTable(*table); !mdp.ok()) {
      return Invalid(field, absl::StrCat(name, ": ", mdp.status().message()));
    }
    const std::string digest = base::Sha256Digest(bytes);
    ref->set_upload_digest(digest);
    (*uploads)[digest] = std::move(bytes);
    return absl::OkStatus();
  }
  if (bytes.find('\0') != std::string::npos) {
    return Invalid(
        field, absl::StrCat(name,
                            ": a binary file that is not an .npz table; an environment file is a "
                            "spec text (.env), an .npz table or Gymnasium's P as JSON"));
  }
  if (auto spec = envs::ParseEnvironmentSpec(bytes); !spec.ok()) {
    return Invalid(field, absl::StrCat(name, ": ", spec.status().message()));
  }
  ref->set_spec_text(std::move(bytes));
  return absl::OkStatus();
}

absl::Status EnvRefFrom(const json& body, const std::string& field, v1::EnvironmentRef* ref,
                        std::map<std::string, std::string>* uploads) {
  const json& value = body[field];
  if (value.contains("catalogue")) {
    if (!value["catalogue"].is_string() || value["catalogue"].get<std::string>().empty()) {
      return Invalid(field, "catalogue must be a level's name, such as frozenlake/level3");
    }
    ref->set_catalogue_name(value["catalogue"].get<std::string>());
    return absl::OkStatus();
  }
  if (value.contains("file")) {
    auto file = FileOf(value["file"], field + ".file");
    if (!file.ok()) return file.status();
    return EnvFileRef(file->first, std::move(file->second), field + ".file", ref, uploads);
  }
  return Invalid(field, "give {\"catalogue\": NAME} or {\"file\": {\"name\", \"base64\"}}");
}

}  // namespace

absl::StatusOr<Submission> ParseSubmission(const json& body) {
  if (!body.is_object()) return absl::InvalidArgumentError("the body must be a JSON object");
  for (const auto& [key, value] : body.items()) {
    if (key != "env" && key != "base" && key != "preset" && key != "seed" && key != "set" &&
        key != "evaluate" && key != "request_id") {
      return absl::InvalidArgumentError(absl::StrCat(
          "unknown field '", key, "'; fields: env, base, preset, seed, set, evaluate, request_id"));
    }
  }
  Submission submission;
  v1::JobSpec& spec = *submission.request.mutable_spec();
  if (!body.contains("env") || !body["env"].is_object()) {
    return Invalid("env", "required: {\"catalogue\": NAME} or {\"file\": {\"name\", \"base64\"}}");
  }
  if (absl::Status st = EnvRefFrom(body, "env", spec.mutable_env(), &submission.uploads); !st.ok())
    return st;
  if (!body.contains("base") || !body["base"].is_object()) {
    return Invalid("base",
                   "required: {\"catalogue\": NAME}, {\"file\": ...} or {\"policy_file\": ...}");
  }
  if (body["base"].contains("policy_file")) {
    auto file = FileOf(body["base"]["policy_file"], "base.policy_file");
    if (!file.ok()) return file.status();
    auto format = PolicyFormatOf(file->first);
    if (!format.ok()) return Invalid("base.policy_file", std::string(format.status().message()));
    auto policy = DecodePolicy(file->second, *format);
    if (!policy.ok())
      return Invalid("base.policy_file",
                     absl::StrCat(file->first, ": ", policy.status().message()));
    wire::ToProto(*policy, spec.mutable_base_policy());
  } else if (absl::Status st =
                 EnvRefFrom(body, "base", spec.mutable_base_env(), &submission.uploads);
             !st.ok()) {
    return st;
  }
  const json preset = body.value("preset", json("default"));
  if (!preset.is_string()) return Invalid("preset", "must be a string such as default or paper");
  spec.set_preset(preset.get<std::string>().empty() ? "default" : preset.get<std::string>());
  if (body.contains("seed") && !body["seed"].is_null()) {
    const json& seed = body["seed"];
    // Positive integers parse as unsigned; one built in C++ may be a signed integer.
    const bool positive = seed.is_number_unsigned()
                              ? seed.get<uint64_t>() > 0
                              : seed.is_number_integer() && seed.get<int64_t>() > 0;
    if (!positive)
      return Invalid("seed", absl::StrCat("must be a positive integer; got ", seed.dump()));
    spec.set_seed(seed.get<uint64_t>());
  }
  if (body.contains("set")) {
    if (!body["set"].is_array()) return Invalid("set", "must be a list of \"key=value\" strings");
    for (const json& item : body["set"]) {
      const std::string text = item.is_string() ? item.get<std::string>() : item.dump();
      const size_t eq = text.find('=');
      if (!item.is_string() || eq == std::string::npos || eq == 0) {
        return Invalid("set", absl::StrCat("each override is key=value; got '", text, "'"));
      }
      (*spec.mutable_params())[text.substr(0, eq)] = text.substr(eq + 1);
    }
  }
  const json evaluate = body.value("evaluate", json(true));
  if (!evaluate.is_boolean()) return Invalid("evaluate", "must be true or false");
  spec.set_evaluate(evaluate.get<bool>());
  if (body.contains("request_id")) {
    if (!body["request_id"].is_string()) return Invalid("request_id", "must be a string");
    submission.request.set_request_id(
        body["request_id"].get<std::string>());  // the coordinator checks it
  } else {
    std::random_device random;
    submission.request.set_request_id(
        absl::StrFormat("dashboard-%08x%08x%08x%08x", random(), random(), random(), random()));
  }
  return submission;
}

}  // namespace erpo::client::dashboard
