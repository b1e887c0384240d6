#include "client/dashboard/sse.h"

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace erpo::client::dashboard {

std::string SseEvent(absl::string_view name, absl::string_view data, std::optional<int64_t> id) {
  std::string frame;
  if (id) absl::StrAppend(&frame, "id: ", *id, "\n");
  absl::StrAppend(&frame, "event: ", name, "\n");
  for (absl::string_view line : absl::StrSplit(data, '\n')) {
    std::string clean(line);
    std::erase(clean, '\r');
    absl::StrAppend(&frame, "data: ", clean, "\n");
  }
  frame.push_back('\n');
  return frame;
}

std::string SseComment(absl::string_view text) {
  std::string line = absl::StrCat(": ", text);
  std::erase(line, '\n');
  std::erase(line, '\r');
  return line + "\n\n";
}

std::string SseRetry(int milliseconds) { return absl::StrCat("retry: ", milliseconds, "\n\n"); }

std::optional<int64_t> ParseLastEventId(absl::string_view header) {
  int64_t id = 0;
  if (header.empty() || !absl::SimpleAtoi(header, &id) || id < 0) return std::nullopt;
  return id;
}

}  // namespace erpo::client::dashboard
