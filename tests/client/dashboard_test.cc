// The dashboard's logic without a network: the JSON it answers, the SSE frames and streams (against
// a coordinator that is not there), the request guard, the submission form's parsing, the
// embedded page and the map it draws. dashboard_server_test.cc runs it against a real one.
#include <string>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_split.h"
#include "client/dashboard/api_json.h"
#include "client/dashboard/assets.h"
#include "client/dashboard/coordinator_client.h"
#include "client/dashboard/event_streams.h"
#include "client/dashboard/job_board.h"
#include "client/dashboard/job_follower.h"
#include "client/dashboard/job_map.h"
#include "client/dashboard/request_guard.h"
#include "client/dashboard/sse.h"
#include "client/dashboard/submission.h"
#include "client/policy_files.h"
#include "envs/catalogue.h"
#include "envs/environment_loader.h"
#include "envs/environment_spec.h"
#include "envs/table_environment.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::client::dashboard {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;
using ::testing::Not;

v1::Job RunningJob() {
  v1::Job job;
  job.set_job_id("job-0123456789abcdef");
  job.mutable_spec()->mutable_env()->set_catalogue_name("frozenlake/level3");
  job.mutable_spec()->mutable_base_env()->set_catalogue_name("frozenlake/base");
  job.mutable_spec()->set_preset("default");
  (*job.mutable_spec()->mutable_params())["alpha"] = "2";
  job.set_state(v1::JOB_STATE_RUNNING);
  job.set_iterations(10);
  job.set_max_iterations(110);
  job.set_total_env_steps(5000);
  job.set_optimal_return(200);
  job.set_params("alpha=2 batch_size=50");
  v1::IterationEvent* last = job.mutable_last();
  last->set_iteration(9);
  last->set_total_env_steps(5000);
  last->set_wall_seconds(2.0);
  last->set_train_optimality(0.5);
  last->set_evaluated_iteration(8);
  return job;
}

TEST(DashboardJsonTest, StatesRoundTrip) {
  for (auto state : {v1::JOB_STATE_QUEUED, v1::JOB_STATE_RUNNING, v1::JOB_STATE_DONE,
                     v1::JOB_STATE_FAILED, v1::JOB_STATE_CANCELLED}) {
    EXPECT_EQ(ParseState(StateName(state)), state);
  }
  EXPECT_FALSE(ParseState("finished").has_value());
}

TEST(DashboardJsonTest, RowHasRateAndEtaWhileRunning) {
  const json row = JobRowJson(RunningJob());
  EXPECT_EQ(row["job_id"], "job-0123456789abcdef");
  EXPECT_EQ(row["env"], "frozenlake/level3");
  EXPECT_EQ(row["base"], "frozenlake/base");
  EXPECT_EQ(row["state"], "running");
  EXPECT_EQ(row["iteration"], 10);
  EXPECT_EQ(row["env_steps"], 5000);
  EXPECT_DOUBLE_EQ(row["optimality"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(row["steps_per_second"].get<double>(), 2500.0);
  // 0.2 s an iteration, 100 iterations left of max_iterations.
  EXPECT_DOUBLE_EQ(row["eta_seconds"].get<double>(), 20.0);
}

TEST(DashboardJsonTest, RowOfQueuedAndFinishedJobsHasNoEta) {
  v1::Job queued;
  queued.set_job_id("job-1");
  queued.set_state(v1::JOB_STATE_QUEUED);
  queued.mutable_spec()->mutable_base_policy()->set_states(16);
  queued.mutable_spec()->mutable_base_policy()->set_actions(4);
  const json row = JobRowJson(queued);
  EXPECT_TRUE(row["optimality"].is_null());
  EXPECT_TRUE(row["steps_per_second"].is_null());
  EXPECT_TRUE(row["eta_seconds"].is_null());
  EXPECT_EQ(row["base"], "policy 16 x 4");
  v1::Job done = RunningJob();
  done.set_state(v1::JOB_STATE_DONE);
  EXPECT_TRUE(JobRowJson(done)["eta_seconds"].is_null());
}

TEST(DashboardJsonTest, DetailSplitsResolvedParameters) {
  const json detail = JobDetailJson(RunningJob());
  EXPECT_EQ(detail["params"], (json{{"alpha", "2"}, {"batch_size", "50"}}));
  EXPECT_EQ(detail["spec"]["params"], (json{{"alpha", "2"}}));
  EXPECT_EQ(detail["spec"]["seed"], 1);  // 0 means the preset's seed, 1
  EXPECT_DOUBLE_EQ(detail["optimal_return"].get<double>(), 200.0);
  EXPECT_EQ(detail["evaluated_iteration"], 8);
}

TEST(DashboardJsonTest, CurvePointMeasuresTheBatchAsTheExactFigure) {
  v1::IterationEvent event;
  event.set_iteration(3);
  event.set_total_env_steps(1234);
  event.set_mean_return(50);
  EXPECT_DOUBLE_EQ(CurvePointJson(event, 200.0)["batch_optimality"].get<double>(), 0.25);
  // A cost: optimum -10, batch -20, optimality 0.5 (envs::Optimality).
  event.set_mean_return(-20);
  EXPECT_DOUBLE_EQ(CurvePointJson(event, -10.0)["batch_optimality"].get<double>(), 0.5);
  EXPECT_TRUE(CurvePointJson(event, std::nullopt)["batch_optimality"].is_null());
  EXPECT_TRUE(CurvePointJson(event, 0.0)["batch_optimality"].is_null());
  EXPECT_TRUE(CurvePointJson(event, 200.0)["optimality"].is_null());
  EXPECT_EQ(CurvePointJson(event, 200.0)["env_steps"], 1234);
}

TEST(DashboardJsonTest, ApplyIterationKeepsTheNewestEvaluation) {
  v1::Job job = RunningJob();
  v1::IterationEvent event;
  event.set_iteration(10);
  event.set_total_env_steps(5500);
  event.set_wall_seconds(2.2);
  ApplyIteration(event, &job);
  EXPECT_EQ(job.iterations(), 11);
  EXPECT_EQ(job.total_env_steps(), 5500);
  EXPECT_DOUBLE_EQ(job.last().train_optimality(), 0.5);
  EXPECT_EQ(job.last().evaluated_iteration(), 8);
  // An older event changes nothing.
  event.set_iteration(2);
  event.set_total_env_steps(1);
  ApplyIteration(event, &job);
  EXPECT_EQ(job.iterations(), 11);
  // A queued job that reports an iteration is running.
  v1::Job queued;
  queued.set_state(v1::JOB_STATE_QUEUED);
  event.set_iteration(0);
  ApplyIteration(event, &queued);
  EXPECT_EQ(queued.state(), v1::JOB_STATE_RUNNING);
}

TEST(DashboardJsonTest, AListingDoesNotUndoAWatchOrAnEnd) {
  v1::Job known = RunningJob();
  v1::Job older = known;
  older.set_iterations(5);
  EXPECT_FALSE(ReplacesKnownView(older, known));
  v1::Job newer = known;
  newer.set_iterations(12);
  EXPECT_TRUE(ReplacesKnownView(newer, known));
  v1::Job cancelled = known;
  cancelled.set_state(v1::JOB_STATE_CANCELLED);
  EXPECT_TRUE(ReplacesKnownView(cancelled, known));
  // CancelJob answers "running" before the job has stopped; the final event came first.
  EXPECT_FALSE(ReplacesKnownView(known, cancelled));
}

TEST(DashboardJsonTest, ErrorsSayWhatWentWrong) {
  EXPECT_EQ(HttpStatusFor(grpc::StatusCode::INVALID_ARGUMENT), 400);
  EXPECT_EQ(HttpStatusFor(grpc::StatusCode::PERMISSION_DENIED), 403);
  EXPECT_EQ(HttpStatusFor(grpc::StatusCode::NOT_FOUND), 404);
  EXPECT_EQ(HttpStatusFor(grpc::StatusCode::UNAVAILABLE), 503);
  const json invalid =
      ErrorJson(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "alpha: out of range"), "h:1");
  EXPECT_EQ(invalid["error"], "alpha: out of range");
  EXPECT_EQ(invalid["code"], "INVALID_ARGUMENT");
  EXPECT_THAT(
      ErrorJson(grpc::Status(grpc::StatusCode::UNAVAILABLE, "connect failed"), "h:1")["error"]
          .get<std::string>(),
      HasSubstr("cannot reach the coordinator at h:1"));
  EXPECT_THAT(
      ErrorJson(grpc::Status(grpc::StatusCode::PERMISSION_DENIED, "worker token"), "h:1")["error"]
          .get<std::string>(),
      HasSubstr("refused the dashboard's token: worker token"));
}

TEST(DashboardSseTest, FramesEvents) {
  EXPECT_EQ(SseEvent("jobs", "{\"a\":1}"), "event: jobs\ndata: {\"a\":1}\n\n");
  EXPECT_EQ(SseEvent("iterations", "one\ntwo\r", 41),
            "id: 41\nevent: iterations\ndata: one\ndata: two\n\n");
  EXPECT_EQ(SseComment("keep\nalive"), ": keepalive\n\n");
  EXPECT_EQ(SseRetry(2000), "retry: 2000\n\n");
  EXPECT_EQ(ParseLastEventId("17"), 17);
  EXPECT_FALSE(ParseLastEventId("").has_value());
  EXPECT_FALSE(ParseLastEventId("-1").has_value());
  EXPECT_FALSE(ParseLastEventId("x").has_value());
}

// A port nothing listens on: a coordinator that was never started.
std::unique_ptr<CoordinatorClient> AbsentCoordinator() {
  auto client = CoordinatorClient::Create(wire::ChannelOptions{"127.0.0.1:1", "", "", "", ""});
  EXPECT_TRUE(client.ok()) << client.status();
  return *std::move(client);
}

constexpr StreamPacing kNoPacing{absl::ZeroDuration(), absl::Milliseconds(50), absl::Seconds(15), 1500};

TEST(DashboardEventStreamTest, BoardStreamSaysTheCoordinatorIsAway) {
  const auto coordinator = AbsentCoordinator();
  JobBoard board(coordinator.get(), JobBoard::Options());
  board.Start();
  BoardEventStream stream(&board, "127.0.0.1:1", 0, kNoPacing);
  EXPECT_EQ(stream.Next(), "retry: 1500\n\n");
  const std::string frames = stream.Next();
  ASSERT_TRUE(absl::StartsWith(frames, "event: cluster\ndata: ")) << frames;
  const json cluster = json::parse(frames.substr(std::string("event: cluster\ndata: ").size()));
  EXPECT_EQ(cluster["reachable"], false);
  EXPECT_THAT(cluster["error"].get<std::string>(),
              HasSubstr("cannot reach the coordinator at 127.0.0.1:1"));
  EXPECT_TRUE(board.List(std::nullopt, 0, 50).rows.empty());
}

TEST(DashboardEventStreamTest, CurveStreamEndsWithTheFailure) {
  const auto coordinator = AbsentCoordinator();
  CurveEventStream stream(std::make_unique<JobFollower>(coordinator.get(), "job-1", 0), 100.0,
                          "127.0.0.1:1", kNoPacing);
  EXPECT_EQ(stream.Next(), "retry: 1500\n\n");
  std::optional<std::string> failure = stream.Next();
  // "" while the watch has not failed yet: nothing to write.
  for (int i = 0; i < 200 && failure && failure->empty(); ++i) failure = stream.Next();
  ASSERT_TRUE(failure.has_value());
  EXPECT_TRUE(absl::StartsWith(*failure, "event: failure\n")) << *failure;
  EXPECT_THAT(*failure, HasSubstr("cannot reach the coordinator"));
  EXPECT_FALSE(stream.Next().has_value());  // over: the page closes it
}

RequestHeaders Headers(std::string host, std::string origin, std::string site, std::string type) {
  return RequestHeaders{std::move(host), std::move(origin), std::move(site), std::move(type)};
}

TEST(DashboardRequestGuardTest, LoopbackServesItsNamesOnly) {
  const RequestGuard guard = RequestGuard::ForListenAddress("127.0.0.1", 8431);
  EXPECT_TRUE(guard.CheckHost(Headers("127.0.0.1:8431", "", "", "")).ok());
  EXPECT_TRUE(guard.CheckHost(Headers("localhost:8431", "", "", "")).ok());
  EXPECT_TRUE(guard.CheckHost(Headers("[::1]:8431", "", "", "")).ok());
  const absl::Status rebound = guard.CheckHost(Headers("attacker.example:8431", "", "", ""));
  EXPECT_EQ(rebound.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(std::string(rebound.message()), HasSubstr("127.0.0.1:8431"));
  EXPECT_FALSE(guard.CheckHost(Headers("127.0.0.1:9999", "", "", "")).ok());
  EXPECT_TRUE(RequestGuard::ForListenAddress("0.0.0.0", 8431)
                  .CheckHost(Headers("any.host:8431", "", "", ""))
                  .ok());
  EXPECT_TRUE(
      RequestGuard::ForListenAddress("::1", 80).CheckHost(Headers("[::1]:80", "", "", "")).ok());
}

TEST(DashboardRequestGuardTest, ChangesComeFromTheOwnPageWithJson) {
  const RequestGuard guard = RequestGuard::ForListenAddress("127.0.0.1", 8431);
  const std::string host = "127.0.0.1:8431";
  EXPECT_TRUE(guard
                  .CheckStateChange(
                      Headers(host, "http://127.0.0.1:8431", "same-origin", "application/json"))
                  .ok());
  EXPECT_TRUE(
      guard.CheckStateChange(Headers(host, "", "same-origin", "application/json; charset=utf-8"))
          .ok());
  const absl::Status cross = guard.CheckStateChange(
      Headers(host, "http://attacker.example", "cross-site", "application/json"));
  EXPECT_EQ(cross.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(std::string(cross.message()), HasSubstr("cross-site"));
  EXPECT_EQ(guard.CheckStateChange(Headers(host, "", "cross-site", "application/json")).code(),
            absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(guard.CheckStateChange(Headers(host, "", "", "application/json")).code(),
            absl::StatusCode::kPermissionDenied);
  // A form from another site can send text/plain without a preflight; JSON it cannot.
  const absl::Status form =
      guard.CheckStateChange(Headers(host, "http://127.0.0.1:8431", "", "text/plain"));
  EXPECT_EQ(form.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(form.message()), HasSubstr("application/json"));
  // The origin must be this very host, port included.
  EXPECT_FALSE(
      guard.CheckStateChange(Headers(host, "http://127.0.0.1:9999", "", "application/json")).ok());
}

json FileJson(const std::string& name, const std::string& bytes) {
  return json{{"name", name}, {"base64", absl::Base64Escape(bytes)}};
}

TEST(DashboardSubmissionTest, CatalogueLevels) {
  auto submission = ParseSubmission(json{{"env", {{"catalogue", "frozenlake/level3"}}},
                                         {"base", {{"catalogue", "frozenlake/base"}}},
                                         {"preset", "paper"},
                                         {"seed", 7},
                                         {"set", {"alpha=2", "max_iterations=40"}},
                                         {"evaluate", false},
                                         {"request_id", "form-1"}});
  ASSERT_TRUE(submission.ok()) << submission.status();
  const v1::JobSpec& spec = submission->request.spec();
  EXPECT_EQ(spec.env().catalogue_name(), "frozenlake/level3");
  EXPECT_EQ(spec.base_env().catalogue_name(), "frozenlake/base");
  EXPECT_EQ(spec.preset(), "paper");
  EXPECT_EQ(spec.seed(), 7u);
  EXPECT_EQ(spec.params().at("alpha"), "2");
  EXPECT_EQ(spec.params().at("max_iterations"), "40");
  EXPECT_FALSE(spec.evaluate());
  EXPECT_EQ(submission->request.request_id(), "form-1");
  EXPECT_TRUE(submission->uploads.empty());
}

TEST(DashboardSubmissionTest, FilesAsTheCliReadsThem) {
  const envs::CatalogueEntry& level = **envs::FindCatalogueEntry("frozenlake/level1");
  const std::string spec_text = envs::FormatEnvironmentSpec(level.spec);
  auto env = envs::LoadEnvironment("frozenlake/base");
  ASSERT_TRUE(env.ok()) << env.status();
  const std::string npz = envs::WriteTableNpz(envs::TableOf((*env)->mdp));
  auto policy = EncodePolicy(envs::PolicyTable::Uniform(64, 4), "npy");
  ASSERT_TRUE(policy.ok());

  auto spec_and_table = ParseSubmission(json{{"env", {{"file", FileJson("level1.env", spec_text)}}},
                                             {"base", {{"file", FileJson("base.npz", npz)}}}});
  ASSERT_TRUE(spec_and_table.ok()) << spec_and_table.status();
  EXPECT_EQ(spec_and_table->request.spec().env().spec_text(), spec_text);
  const std::string digest = spec_and_table->request.spec().base_env().upload_digest();
  EXPECT_TRUE(absl::StartsWith(digest, "sha256:")) << digest;
  ASSERT_EQ(spec_and_table->uploads.count(digest), 1u);
  EXPECT_EQ(spec_and_table->uploads.at(digest), npz);
  EXPECT_FALSE(spec_and_table->request.request_id().empty());  // made up when not given

  auto from_policy =
      ParseSubmission(json{{"env", {{"catalogue", "frozenlake/level1"}}},
                           {"base", {{"policy_file", FileJson("pi.npy", *policy)}}}});
  ASSERT_TRUE(from_policy.ok()) << from_policy.status();
  EXPECT_EQ(from_policy->request.spec().base_policy().states(), 64);
  EXPECT_EQ(from_policy->request.spec().base_policy().actions(), 4);
}

TEST(DashboardSubmissionTest, RefusesWithTheFieldAndWhatItMayBe) {
  const json level = {{"catalogue", "frozenlake/level1"}};
  const auto message = [](const json& body) {
    auto parsed = ParseSubmission(body);
    EXPECT_FALSE(parsed.ok());
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(parsed.status().message());
  };
  EXPECT_THAT(message(json{{"base", level}}), HasSubstr("env: required"));
  EXPECT_THAT(message(json{{"env", level}}), HasSubstr("base: required"));
  EXPECT_THAT(message(json{{"env", level}, {"base", level}, {"seed", 0}}),
              HasSubstr("seed: must be a positive"));
  EXPECT_THAT(message(json{{"env", level}, {"base", level}, {"seed", "3"}}), HasSubstr("seed"));
  EXPECT_THAT(message(json{{"env", level}, {"base", level}, {"set", {"alpha"}}}),
              HasSubstr("key=value"));
  EXPECT_THAT(message(json{{"env", level}, {"base", level}, {"colour", "red"}}),
              HasSubstr("unknown field 'colour'"));
  EXPECT_THAT(message(json{{"env", {{"file", FileJson("x.bin", std::string("\0\1\2", 3))}}},
                           {"base", level}}),
              HasSubstr("binary file"));
  EXPECT_THAT(
      message(json{{"env", {{"file", {{"name", "x.env"}, {"base64", "***"}}}}}, {"base", level}}),
      HasSubstr("not valid base64"));
  EXPECT_THAT(
      message(json{{"env", {{"file", FileJson("bad.env", "family: nowhere\n")}}}, {"base", level}}),
      HasSubstr("env.file: bad.env"));
  EXPECT_THAT(message(json{{"env", level}, {"base", {{"policy_file", FileJson("pi.txt", "1")}}}}),
              HasSubstr("base.policy_file"));
}

TEST(DashboardAssetsTest, ThePageIsBuiltIn) {
  const Asset* page = FindAsset("index.html");
  ASSERT_NE(page, nullptr);
  EXPECT_EQ(page->content_type, "text/html; charset=utf-8");
  EXPECT_THAT(std::string(page->bytes), HasSubstr("/assets/dashboard.js"));
  ASSERT_NE(FindAsset("dashboard.js"), nullptr);
  EXPECT_EQ(FindAsset("dashboard.css")->content_type, "text/css; charset=utf-8");
  EXPECT_EQ(FindAsset("../secret"), nullptr);
}

TEST(DashboardJobMapTest, DrawsTheRenderCommandsPicture) {
  v1::Job job = RunningJob();
  auto env = envs::LoadEnvironment("frozenlake/level3");
  ASSERT_TRUE(env.ok()) << env.status();
  const int states = (*env)->mdp.num_states();
  // Every state's greedy action "right": arrow-e in every free cell.
  const envs::PolicyTable policy = envs::PolicyTable::Deterministic(4, std::vector<int>(states, 2));
  JobMapRenderer maps;
  auto svg = maps.Render(job, policy, 10);
  ASSERT_TRUE(svg.ok()) << svg.status();
  EXPECT_TRUE(absl::StartsWith(*svg, "<svg"));
  EXPECT_THAT(*svg, HasSubstr("after 10 iterations"));
  EXPECT_THAT(*svg, HasSubstr("optimality 0.5000 (exact, of iteration 8)"));
  EXPECT_THAT(*svg, HasSubstr("xlink:href=\"#arrow-e\""));
  EXPECT_THAT(*svg, Not(HasSubstr("xlink:href=\"#arrow-w\"")));

  // The same spec as text draws the same picture.
  v1::Job from_text = job;
  from_text.mutable_spec()->mutable_env()->set_spec_text(
      envs::FormatEnvironmentSpec((**envs::FindCatalogueEntry("frozenlake/level3")).spec));
  auto svg_from_text = maps.Render(from_text, policy, 10);
  ASSERT_TRUE(svg_from_text.ok()) << svg_from_text.status();
  const auto arrows = [](const std::string& picture) {
    std::vector<std::string> uses;
    for (absl::string_view line : absl::StrSplit(picture, '\n')) {
      if (absl::StartsWith(line, "<use class=\"arrow\"")) uses.emplace_back(line);
    }
    return uses;
  };
  EXPECT_EQ(arrows(*svg_from_text), arrows(*svg));
  EXPECT_GT(arrows(*svg).size(), 40u);

  EXPECT_EQ(maps.Render(job, envs::PolicyTable::Uniform(3, 4), 10).status().code(),
            absl::StatusCode::kInvalidArgument);
  v1::Job uploaded = job;
  uploaded.mutable_spec()->mutable_env()->set_upload_digest("sha256:" + std::string(64, 'a'));
  EXPECT_EQ(maps.Render(uploaded, policy, 10).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace erpo::client::dashboard
