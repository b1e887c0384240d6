#include "client/dashboard/event_streams.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/dashboard/api_json.h"
#include "client/dashboard/sse.h"

namespace erpo::client::dashboard {

using nlohmann::json;

json ClusterJson(const JobBoard::ClusterView& view, const std::string& address) {
  json counters = nullptr;
  if (view.counters) {
    const v1::ServiceCounters& c = *view.counters;
    counters = json{{"workers", c.workers()},
                    {"slots", c.slots()},
                    {"leases_offered", c.leases_offered()},
                    {"leases_reoffered", c.leases_reoffered()},
                    {"leases_duplicated", c.leases_duplicated()},
                    {"results_accepted", c.results_accepted()},
                    {"results_stale", c.results_stale()},
                    {"results_rejected", c.results_rejected()},
                    {"jobs_evicted", c.jobs_evicted()},
                    {"iterations_sampled_here", c.iterations_sampled_here()}};
  }
  return json{
      {"coordinator", address},
      {"reachable", view.error.empty() && view.counters.has_value()},
      {"error", view.error.empty() ? json(nullptr) : json(view.error)},
      {"counters", counters},
      {"jobs", view.states},
      {"watched_jobs", view.watched_jobs},
      {"polled_unix_ms",
       view.polled_at == absl::Time() ? json(nullptr) : json(absl::ToUnixMillis(view.polled_at))}};
}

BoardEventStream::BoardEventStream(const JobBoard* board, std::string coordinator_address,
                                   uint64_t since, const StreamPacing& pacing)
    : board_(board), address_(std::move(coordinator_address)), pacing_(pacing), since_(since) {}

std::string BoardEventStream::Next() {
  if (!started_) {
    started_ = true;
    quiet_since_ = absl::Now();
    return SseRetry(pacing_.reconnect_milliseconds);
  }
  absl::SleepFor(pacing_.pace);
  std::string frames;
  const JobBoard::Changes changes = board_->WaitForChanges(since_, pacing_.wait);
  if (!changes.rows.empty()) {
    since_ = changes.version;
    const JobBoard::Page totals = board_->List(std::nullopt, 0, 0);
    frames += SseEvent("jobs", json{{"rows", changes.rows}, {"states", totals.states}}.dump(),
                       static_cast<int64_t>(changes.version));
  }
  const JobBoard::ClusterView cluster = board_->Cluster();
  if (cluster.polled_at != last_cluster_) {
    last_cluster_ = cluster.polled_at;
    frames += SseEvent("cluster", ClusterJson(cluster, address_).dump());
  }
  if (frames.empty() && absl::Now() - quiet_since_ > pacing_.keep_alive) {
    frames = SseComment("keep-alive");
  }
  if (!frames.empty()) quiet_since_ = absl::Now();
  return frames;
}

CurveEventStream::CurveEventStream(std::unique_ptr<JobFollower> follower,
                                   std::optional<double> optimal_return,
                                   std::string coordinator_address, const StreamPacing& pacing,
                                   size_t max_points)
    : follower_(std::move(follower)),
      optimal_return_(optimal_return),
      address_(std::move(coordinator_address)),
      pacing_(pacing),
      max_points_(max_points) {}

std::optional<std::string> CurveEventStream::Next() {
  if (ended_) return std::nullopt;
  if (!started_) {
    started_ = true;
    quiet_since_ = absl::Now();
    return SseRetry(pacing_.reconnect_milliseconds);
  }
  // The page redraws the curve for each frame: a fast job's new iterations go a few frames a
  // second.
  if (caught_up_) absl::SleepFor(pacing_.pace);
  JobFollower::Batch batch = follower_->Take(pacing_.wait, max_points_);
  caught_up_ = batch.iterations.size() < max_points_;
  if (!batch.iterations.empty()) {
    json points = json::array();
    for (const v1::IterationEvent& event : batch.iterations) {
      points.push_back(CurvePointJson(event, optimal_return_));
    }
    quiet_since_ = absl::Now();
    return SseEvent("iterations", points.dump(), batch.iterations.back().iteration());
  }
  if (batch.final_job) {
    ended_ = true;
    return SseEvent("job", JobDetailJson(*batch.final_job).dump());
  }
  if (batch.error) {
    ended_ = true;
    return SseEvent("failure", ErrorJson(*batch.error, address_).dump());
  }
  if (absl::Now() - quiet_since_ > pacing_.keep_alive) {
    quiet_since_ = absl::Now();
    return SseComment("keep-alive");
  }
  return std::string();
}

}  // namespace erpo::client::dashboard
