#include "client/policy_files.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "base/file_write.h"
#include "base/npy.h"
#include "base/status_macros.h"
#include "nlohmann/json.hpp"

namespace erpo::client {
namespace {

// Policies bigger than this are refused on read: 2^28 entries is 2 GiB of float64.
constexpr int64_t kMaxEntries = int64_t{1} << 28;

// float64, so each row sums to 1 in float64 as the coordinator's does (float32 rows summed to 1
// only within float32's precision, and numpy's rng.choice(p=row) refused many of them).
std::string EncodeNpy(const envs::PolicyTable& policy) {
  return base::FormatNpy(base::NpyOfDoubles(std::vector<double>(policy.data().begin(), policy.data().end()),
                                            {policy.num_states(), policy.num_actions()}));
}

// float64 or float32 (older exports), [states, actions].
absl::StatusOr<envs::PolicyTable> DecodeNpy(const std::string& bytes) {
  ERPO_ASSIGN_OR_RETURN(const base::NpyArray array, base::ParseNpy(bytes));
  if (array.type != base::NpyType::kFloat64 && array.type != base::NpyType::kFloat32) {
    return absl::InvalidArgumentError(absl::StrCat(".npy policy must be float64 or float32; it is '",
                                                   base::NpyDescr(array), "'"));
  }
  if (array.shape.size() != 2 || array.shape[0] < 1 || array.shape[1] < 1 || array.size() > kMaxEntries) {
    return absl::InvalidArgumentError(".npy policy must have a 2-D shape [states, actions]");
  }
  ERPO_ASSIGN_OR_RETURN(const std::vector<double> values, base::NpyToDoubles(array));
  const auto actions = static_cast<int>(array.shape[1]);
  envs::PolicyTable policy(static_cast<int>(array.shape[0]), actions);
  for (size_t i = 0; i < values.size(); ++i) {
    policy(static_cast<int>(i / static_cast<size_t>(actions)), static_cast<int>(i % static_cast<size_t>(actions))) =
        values[i];
  }
  return policy;
}

std::string EncodeCsv(const envs::PolicyTable& policy) {
  std::string out = absl::StrCat("# erpo policy: ", policy.num_states(), " states x ",
                                 policy.num_actions(), " actions; row = state, column = action\n");
  for (int s = 0; s < policy.num_states(); ++s) {
    for (int a = 0; a < policy.num_actions(); ++a) {
      absl::StrAppend(&out, a ? "," : "", absl::StrFormat("%.17g", policy(s, a)));
    }
    out.push_back('\n');
  }
  return out;
}

absl::StatusOr<envs::PolicyTable> DecodeCsv(const std::string& text) {
  std::vector<std::vector<double>> rows;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    std::vector<double> row;
    for (absl::string_view field : absl::StrSplit(line, ',')) {
      double x = 0;
      if (!absl::SimpleAtod(absl::StripAsciiWhitespace(field), &x)) {
        return absl::InvalidArgumentError(absl::StrCat("CSV line ", line_number, ": '", field, "' is not a number"));
      }
      row.push_back(x);
    }
    if (!rows.empty() && row.size() != rows.front().size()) {
      return absl::InvalidArgumentError(absl::StrCat("CSV line ", line_number, " has ", row.size(),
                                                     " columns; the first row has ", rows.front().size()));
    }
    rows.push_back(std::move(row));
    if (static_cast<int64_t>(rows.size() * rows.front().size()) > kMaxEntries) {
      return absl::InvalidArgumentError("CSV policy is too large");
    }
  }
  if (rows.empty()) return absl::InvalidArgumentError("CSV policy has no rows");
  envs::PolicyTable policy(static_cast<int>(rows.size()), static_cast<int>(rows.front().size()));
  for (size_t s = 0; s < rows.size(); ++s) {
    for (size_t a = 0; a < rows[s].size(); ++a) policy(static_cast<int>(s), static_cast<int>(a)) = rows[s][a];
  }
  return policy;
}

std::string EncodeJson(const envs::PolicyTable& policy) {
  nlohmann::json j;
  j["format"] = "erpo-policy-v1";
  j["states"] = policy.num_states();
  j["actions"] = policy.num_actions();
  nlohmann::json rows = nlohmann::json::array();
  for (int s = 0; s < policy.num_states(); ++s) {
    const auto row = policy.row(s);
    rows.push_back(std::vector<double>(row.begin(), row.end()));
  }
  j["probabilities"] = std::move(rows);
  return j.dump() + "\n";
}

absl::StatusOr<envs::PolicyTable> DecodeJson(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return absl::InvalidArgumentError("policy file is not valid JSON");
  const nlohmann::json* rows = &j;
  if (j.is_object()) {
    if (!j.contains("probabilities")) {
      return absl::InvalidArgumentError("JSON policy needs a \"probabilities\" array of rows");
    }
    rows = &j["probabilities"];
  }
  if (!rows->is_array() || rows->empty() || !(*rows)[0].is_array() || (*rows)[0].empty()) {
    return absl::InvalidArgumentError("JSON policy must be a non-empty array of rows of numbers");
  }
  const size_t num_actions = (*rows)[0].size();
  if (static_cast<int64_t>(rows->size() * num_actions) > kMaxEntries) {
    return absl::InvalidArgumentError("JSON policy is too large");
  }
  envs::PolicyTable policy(static_cast<int>(rows->size()), static_cast<int>(num_actions));
  for (size_t s = 0; s < rows->size(); ++s) {
    const nlohmann::json& row = (*rows)[s];
    if (!row.is_array() || row.size() != num_actions) {
      return absl::InvalidArgumentError(absl::StrCat("JSON policy row ", s, " has ",
                                                     row.is_array() ? row.size() : 0,
                                                     " entries; the first row has ", num_actions));
    }
    for (size_t a = 0; a < num_actions; ++a) {
      if (!row[a].is_number()) {
        return absl::InvalidArgumentError(absl::StrCat("JSON policy row ", s, " entry ", a, " is not a number"));
      }
      policy(static_cast<int>(s), static_cast<int>(a)) = row[a].get<double>();
    }
  }
  if (j.is_object() && j.contains("states") && j["states"] != rows->size()) {
    return absl::InvalidArgumentError("JSON policy's \"states\" disagrees with its rows");
  }
  return policy;
}

// Every format can spell a number that is not finite (.npy bits, CSV "nan", JSON 1e999), so the
// header's promise is kept here, once for all three.
absl::StatusOr<envs::PolicyTable> RefuseNonFinite(absl::StatusOr<envs::PolicyTable> policy) {
  if (!policy.ok()) return policy;
  for (int s = 0; s < policy->num_states(); ++s) {
    for (int a = 0; a < policy->num_actions(); ++a) {
      if (!std::isfinite((*policy)(s, a))) {
        return absl::InvalidArgumentError(
            absl::StrCat("policy entry of state ", s, ", action ", a, " is not a finite number"));
      }
    }
  }
  return policy;
}

}  // namespace

absl::StatusOr<std::string> PolicyFormatOf(const std::string& path) {
  for (const char* ext : {"json", "csv", "npy"}) {
    if (absl::EndsWith(path, absl::StrCat(".", ext))) return std::string(ext);
  }
  return absl::InvalidArgumentError(
      absl::StrCat("cannot tell the policy format of '", path, "'; use a .json, .csv or .npy file name"));
}

absl::StatusOr<std::string> EncodePolicy(const envs::PolicyTable& policy, const std::string& format) {
  if (format == "json") return EncodeJson(policy);
  if (format == "csv") return EncodeCsv(policy);
  if (format == "npy") return EncodeNpy(policy);
  return absl::InvalidArgumentError(absl::StrCat("unknown policy format '", format, "'; formats: json, csv, npy"));
}

absl::StatusOr<envs::PolicyTable> DecodePolicy(const std::string& bytes, const std::string& format) {
  if (format == "json") return RefuseNonFinite(DecodeJson(bytes));
  if (format == "csv") return RefuseNonFinite(DecodeCsv(bytes));
  if (format == "npy") return RefuseNonFinite(DecodeNpy(bytes));
  return absl::InvalidArgumentError(absl::StrCat("unknown policy format '", format, "'; formats: json, csv, npy"));
}

absl::Status WritePolicyFile(const std::string& path, const envs::PolicyTable& policy) {
  auto format = PolicyFormatOf(path);
  if (!format.ok()) return format.status();
  auto bytes = EncodePolicy(policy, *format);
  if (!bytes.ok()) return bytes.status();
  return base::WriteFileWhole(path, *bytes);
}

absl::StatusOr<envs::PolicyTable> ReadPolicyFile(const std::string& path) {
  auto format = PolicyFormatOf(path);
  if (!format.ok()) return format.status();
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read policy file ", path));
  std::stringstream buffer;
  buffer << in.rdbuf();
  auto policy = DecodePolicy(buffer.str(), *format);
  if (!policy.ok()) {
    return absl::Status(policy.status().code(), absl::StrCat(path, ": ", policy.status().message()));
  }
  return policy;
}

}  // namespace erpo::client
