#include "base/log_format.h"

#include <chrono>
#include <cstdio>
#include <ctime>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "spdlog/sinks/stdout_color_sinks.h"
#include "spdlog/sinks/stdout_sinks.h"
#include "spdlog/spdlog.h"

namespace erpo::base {
namespace {

void Append(absl::string_view text, spdlog::memory_buf_t& dest) { dest.append(text.data(), text.data() + text.size()); }

void AppendJsonString(absl::string_view text, spdlog::memory_buf_t& dest) {
  dest.push_back('"');
  for (const char c : text) {
    switch (c) {
      case '"': Append("\\\"", dest); break;
      case '\\': Append("\\\\", dest); break;
      case '\n': Append("\\n", dest); break;
      case '\r': Append("\\r", dest); break;
      case '\t': Append("\\t", dest); break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char escaped[8];
          std::snprintf(escaped, sizeof escaped, "\\u%04x", static_cast<unsigned>(c));
          Append(escaped, dest);
        } else {
          dest.push_back(c);  // UTF-8 passes through as it is
        }
    }
  }
  dest.push_back('"');
}

// The first "job-" and 16 lowercase hex digits in `text` (JobManager's ids), or empty.
absl::string_view FirstJobId(absl::string_view text) {
  constexpr size_t kLength = 4 + 16;
  for (size_t at = text.find("job-"); at != absl::string_view::npos; at = text.find("job-", at + 1)) {
    if (at + kLength > text.size()) break;
    const absl::string_view candidate = text.substr(at, kLength);
    bool hex = true;
    for (const char c : candidate.substr(4)) hex &= absl::ascii_isxdigit(c) && !absl::ascii_isupper(c);
    const bool ends = at + kLength == text.size() || !absl::ascii_isalnum(text[at + kLength]);
    if (hex && ends) return candidate;
  }
  return {};
}

}  // namespace

absl::StatusOr<LogFormat> ParseLogFormat(absl::string_view name) {
  if (name == "text") return LogFormat::kText;
  if (name == "json") return LogFormat::kJson;
  return absl::InvalidArgumentError(absl::StrCat("--log-format must be text or json; got '", name, "'"));
}

void JsonLogFormatter::format(const spdlog::details::log_msg& msg, spdlog::memory_buf_t& dest) {
  const auto since_epoch = msg.time.time_since_epoch();
  const std::time_t seconds = std::chrono::duration_cast<std::chrono::seconds>(since_epoch).count();
  const auto millis = std::chrono::duration_cast<std::chrono::milliseconds>(since_epoch).count() % 1000;
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char time[80];  // room for any int fields, so no truncation is possible
  std::snprintf(time, sizeof time, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", utc.tm_year + 1900, utc.tm_mon + 1,
                utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec, static_cast<int>(millis));
  const absl::string_view message(msg.payload.data(), msg.payload.size());
  const spdlog::string_view_t level = spdlog::level::to_string_view(msg.level);
  Append("{\"time\":\"", dest);
  Append(time, dest);
  Append("\",\"level\":", dest);
  AppendJsonString(absl::string_view(level.data(), level.size()), dest);
  Append(",\"component\":", dest);
  AppendJsonString(absl::string_view(msg.logger_name.data(), msg.logger_name.size()), dest);
  if (const absl::string_view job = FirstJobId(message); !job.empty()) {
    Append(",\"job\":", dest);
    AppendJsonString(job, dest);
  }
  Append(",\"message\":", dest);
  AppendJsonString(message, dest);
  Append("}\n", dest);
}

std::unique_ptr<spdlog::formatter> JsonLogFormatter::clone() const { return std::make_unique<JsonLogFormatter>(); }

void StartLogging(const std::string& component, LogFormat format) {
  auto logger = format == LogFormat::kJson ? spdlog::stderr_logger_mt(component) : spdlog::stderr_color_mt(component);
  if (format == LogFormat::kJson) logger->set_formatter(std::make_unique<JsonLogFormatter>());
  spdlog::set_default_logger(std::move(logger));
}

}  // namespace erpo::base
