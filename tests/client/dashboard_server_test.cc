// erpo dashboard's HTTP API against a real cluster: this build's erpo-coordinator and an
// erpo-worker on loopback (tests/integration/cluster.h), the DashboardServer in-process on a free
// port, and cpp-httplib's client. The browser test (tests/dashboard/) drives the page itself.
#include "client/dashboard/dashboard_server.h"

#include <httplib.h>

#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "client/dashboard/coordinator_client.h"
#include "client/policy_files.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/integration/cluster.h"

namespace erpo::client::dashboard {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

// A dashboard over `address`, serving on a free loopback port until destroyed.
class RunningDashboard {
 public:
  explicit RunningDashboard(const std::string& address) {
    auto client = CoordinatorClient::Create(wire::ChannelOptions{address, "", "", "", ""});
    EXPECT_TRUE(client.ok()) << client.status();
    DashboardServer::Options options;
    options.port = 0;
    options.board.poll_interval = absl::Milliseconds(200);
    auto server = DashboardServer::Create(*std::move(client), options);
    EXPECT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    thread_ = std::thread([this] { server_->Run(); });
    http_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    http_->set_read_timeout(60, 0);
  }
  ~RunningDashboard() {
    server_->Stop();
    thread_.join();
  }

  httplib::Client& http() { return *http_; }
  std::string origin() const { return absl::StrCat("http://127.0.0.1:", server_->port()); }
  // A POST as the page sends it.
  httplib::Result Post(const std::string& path, const json& body) {
    return http_->Post(path.c_str(), httplib::Headers{{"Origin", origin()}}, body.dump(),
                       "application/json");
  }

 private:
  std::unique_ptr<DashboardServer> server_;
  std::thread thread_;
  std::unique_ptr<httplib::Client> http_;
};

json Body(const httplib::Result& result) { return json::parse(result->body, nullptr, false); }

// The data lines of every `name` event in an event stream.
std::vector<json> EventsNamed(const std::string& stream, const std::string& name) {
  std::vector<json> events;
  for (absl::string_view frame : absl::StrSplit(stream, "\n\n")) {
    if (!absl::StrContains(frame, absl::StrCat("event: ", name, "\n"))) continue;
    for (absl::string_view line : absl::StrSplit(frame, '\n')) {
      if (absl::ConsumePrefix(&line, "data: ")) events.push_back(json::parse(line, nullptr, false));
    }
  }
  return events;
}

TEST(DashboardServerTest, SubmitFollowInspectDownload) {
  integration::Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK(cluster.AddWorkers(1));
  IT_ASSERT_OK(cluster.WaitForWorkers(1, absl::Seconds(20)));
  RunningDashboard dashboard(cluster.coordinator().address());

  auto page = dashboard.http().Get("/");
  ASSERT_TRUE(page) << httplib::to_string(page.error());
  EXPECT_EQ(page->status, 200);
  EXPECT_THAT(page->body, HasSubstr("<title>erpo dashboard</title>"));
  EXPECT_THAT(page->get_header_value("Content-Security-Policy"), HasSubstr("default-src 'none'"));

  auto submitted = dashboard.Post("/api/jobs", json{{"env", {{"catalogue", "frozenlake/level1"}}},
                                                    {"base", {{"catalogue", "frozenlake/base"}}},
                                                    {"seed", 2},
                                                    {"set", {"max_iterations=30"}}});
  ASSERT_TRUE(submitted);
  ASSERT_EQ(submitted->status, 201) << submitted->body;
  const std::string job_id = Body(submitted)["job_id"].get<std::string>();

  // The curve's stream: every iteration once, in order, then the final job; then it ends.
  auto stream = dashboard.http().Get(absl::StrCat("/api/jobs/", job_id, "/events").c_str());
  ASSERT_TRUE(stream);
  EXPECT_EQ(stream->get_header_value("Content-Type"), "text/event-stream");
  int64_t next = 0;
  for (const json& frame : EventsNamed(stream->body, "iterations")) {
    for (const json& point : frame) EXPECT_EQ(point["iteration"], next++);
  }
  EXPECT_EQ(next, 30);
  const std::vector<json> final_job = EventsNamed(stream->body, "job");
  ASSERT_EQ(final_job.size(), 1u) << stream->body;
  EXPECT_EQ(final_job[0]["state"], "done");
  EXPECT_EQ(final_job[0]["params"]["max_iterations"], "30");

  // A reconnecting browser resumes after the last id it saw.
  auto resumed = dashboard.http().Get(absl::StrCat("/api/jobs/", job_id, "/events").c_str(),
                                      httplib::Headers{{"Last-Event-ID", "27"}});
  ASSERT_TRUE(resumed);
  std::vector<int64_t> resumed_iterations;
  for (const json& frame : EventsNamed(resumed->body, "iterations")) {
    for (const json& point : frame) resumed_iterations.push_back(point["iteration"].get<int64_t>());
  }
  EXPECT_EQ(resumed_iterations, (std::vector<int64_t>{28, 29}));

  // The table: the job, done, under its filter (the board may take a listing to see the end).
  json done_page;
  for (const absl::Time deadline = absl::Now() + absl::Seconds(10); absl::Now() < deadline;) {
    done_page = Body(dashboard.http().Get("/api/jobs?state=done"));
    if (done_page["matching"] == 1) break;
    absl::SleepFor(absl::Milliseconds(50));
  }
  ASSERT_EQ(done_page["matching"], 1) << done_page.dump();
  EXPECT_EQ(done_page["jobs"][0]["job_id"], job_id);
  EXPECT_EQ(done_page["jobs"][0]["iteration"], 30);
  EXPECT_EQ(Body(dashboard.http().Get("/api/jobs?state=running"))["matching"], 0);
  EXPECT_EQ(dashboard.http().Get("/api/jobs?state=finished")->status, 400);

  // The downloads are the policy the coordinator streams, in the CLI's encoding.
  IT_ASSERT_OK_AND_ASSIGN(
      const integration::Policy fetched,
      integration::FetchPolicy(cluster.stub(), job_id, v1::POLICY_WHICH_GREEDY));
  envs::PolicyTable greedy(fetched.states, fetched.actions);
  for (int s = 0; s < fetched.states; ++s) {
    for (int a = 0; a < fetched.actions; ++a) {
      greedy(s, a) = fetched.probabilities[static_cast<size_t>(s * fetched.actions + a)];
    }
  }
  for (const std::string format : {"npy", "json", "csv"}) {
    auto download = dashboard.http().Get(
        absl::StrCat("/api/jobs/", job_id, "/policy.", format, "?which=greedy").c_str());
    ASSERT_TRUE(download);
    EXPECT_EQ(download->status, 200);
    EXPECT_EQ(download->body, *EncodePolicy(greedy, format)) << format;
    EXPECT_THAT(download->get_header_value("Content-Disposition"),
                HasSubstr(absl::StrCat(job_id, "-greedy.", format)));
  }
  EXPECT_EQ(dashboard.http()
                .Get(absl::StrCat("/api/jobs/", job_id, "/policy.npy?which=best").c_str())
                ->status,
            400);

  auto map = dashboard.http().Get(absl::StrCat("/api/jobs/", job_id, "/map.svg").c_str());
  ASSERT_TRUE(map);
  EXPECT_EQ(map->status, 200);
  EXPECT_EQ(map->get_header_value("Content-Type"), "image/svg+xml");
  EXPECT_THAT(map->body,
              HasSubstr("greedy actions of " + job_id + "&apos;s pi_train after 30 iterations"));
  EXPECT_THAT(map->body, HasSubstr("<use class=\"arrow\""));

  auto detail = Body(dashboard.http().Get(absl::StrCat("/api/jobs/", job_id).c_str()));
  EXPECT_EQ(detail["spec"]["seed"], 2);
  EXPECT_EQ(detail["spec"]["params"], (json{{"max_iterations", "30"}}));

  auto cluster_view = Body(dashboard.http().Get("/api/cluster"));
  EXPECT_EQ(cluster_view["reachable"], true);
  EXPECT_EQ(cluster_view["counters"]["workers"], 1);
  EXPECT_EQ(cluster_view["counters"]["slots"], 1);
  auto environments = Body(dashboard.http().Get("/api/environments"));
  EXPECT_GT(environments["environments"].size(), 10u);
}

TEST(DashboardServerTest, PassesOnTheCoordinatorsRefusals) {
  integration::Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  RunningDashboard dashboard(cluster.coordinator().address());

  auto bad = dashboard.Post("/api/jobs", json{{"env", {{"catalogue", "frozenlake/level1"}}},
                                              {"base", {{"catalogue", "frozenlake/base"}}},
                                              {"set", {"alpha=-3"}}});
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_THAT(Body(bad)["error"].get<std::string>(), HasSubstr("alpha = -3 is out of range"));
  EXPECT_EQ(Body(bad)["code"], "INVALID_ARGUMENT");

  auto unknown = dashboard.http().Get("/api/jobs/job-0000000000000000");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404);
  EXPECT_FALSE(Body(unknown)["error"].get<std::string>().empty());
  EXPECT_EQ(dashboard.Post("/api/jobs/job-0000000000000000/cancel", json::object())->status, 404);
  // State changes are POSTs: the cancel path answers nothing to a GET.
  EXPECT_EQ(dashboard.http().Get("/api/jobs/job-0000000000000000/cancel")->status, 404);
  EXPECT_EQ(dashboard.http().Delete("/api/jobs/job-0000000000000000")->status, 400);
}

TEST(DashboardServerTest, SaysWhenTheCoordinatorIsAway) {
  // A port nothing listens on: a coordinator that was never started.
  RunningDashboard dashboard("127.0.0.1:1");
  auto view = Body(dashboard.http().Get("/api/cluster"));
  EXPECT_EQ(view["reachable"], false);
  EXPECT_THAT(view["error"].get<std::string>(),
              HasSubstr("cannot reach the coordinator at 127.0.0.1:1"));
  auto job = dashboard.http().Get("/api/jobs/job-0000000000000000");
  ASSERT_TRUE(job);
  EXPECT_EQ(job->status, 503);
}

}  // namespace
}  // namespace erpo::client::dashboard
