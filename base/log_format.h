#ifndef ERPO_BASE_LOG_FORMAT_H_
#define ERPO_BASE_LOG_FORMAT_H_

// How erpo-coordinator and erpo-worker write their logs (standard error): spdlog's text lines,
// or, with --log-format json, one JSON object per line for a log collector (docs/OPERATIONS.md):
//   {"time":"2026-12-18T11:02:03.456Z","level":"info","component":"coordinator",
//    "job":"job-0123456789abcdef","message":"job job-0123456789abcdef submitted"}
// "time" is UTC with milliseconds; "component" is the process's role; "job" is the first job id
// the message names, and absent when it names none.

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "spdlog/formatter.h"

namespace erpo::base {

enum class LogFormat { kText, kJson };

// "text" or "json"; INVALID_ARGUMENT naming both otherwise.
absl::StatusOr<LogFormat> ParseLogFormat(absl::string_view name);

// spdlog's formatter for kJson.
class JsonLogFormatter final : public spdlog::formatter {
 public:
  void format(const spdlog::details::log_msg& msg, spdlog::memory_buf_t& dest) override;
  std::unique_ptr<spdlog::formatter> clone() const override;
};

// Makes a logger named `component` on standard error, in `format`, the default logger.
void StartLogging(const std::string& component, LogFormat format);

}  // namespace erpo::base

#endif  // ERPO_BASE_LOG_FORMAT_H_
