#ifndef ERPO_CLIENT_DASHBOARD_SSE_H_
#define ERPO_CLIENT_DASHBOARD_SSE_H_

// Server-sent events (the WHATWG HTML "text/event-stream" format): the frames the dashboard
// writes and the one header it reads back. Pure functions.

#include <cstdint>
#include <optional>
#include <string>

#include "absl/strings/string_view.h"

namespace erpo::client::dashboard {

// One event: "id: <id>\n" when given, "event: <name>\n", one "data: " line per line of
// `data`, then the blank line that ends it. `name` must not hold a line break (a programmer
// error: it is one of the dashboard's constants); '\r' in `data` is dropped, since the format
// would read it as a line end.
std::string SseEvent(absl::string_view name, absl::string_view data,
                     std::optional<int64_t> id = std::nullopt);

// A comment line, which the browser ignores: keeps an idle connection from timing out.
std::string SseComment(absl::string_view text);

// How long the browser waits before it reconnects a stream that ended.
std::string SseRetry(int milliseconds);

// The Last-Event-ID header of a reconnecting browser, when it is a non-negative integer (the
// dashboard's ids are iteration numbers); unset otherwise.
std::optional<int64_t> ParseLastEventId(absl::string_view header);

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_SSE_H_
