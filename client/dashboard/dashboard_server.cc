#include "client/dashboard/dashboard_server.h"

#include <httplib.h>

#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "client/dashboard/api_json.h"
#include "client/dashboard/assets.h"
#include "client/dashboard/event_streams.h"
#include "client/dashboard/job_follower.h"
#include "client/dashboard/sse.h"
#include "client/dashboard/submission.h"
#include "client/policy_files.h"

namespace erpo::client::dashboard {
namespace {

using nlohmann::json;

// Each open page holds two event streams, each a thread of the pool for as long as it is open.
constexpr size_t kHttpThreads = 64;
// A submitted file travels as base64 in the JSON body: 64 MiB of it is a 48 MB file (larger
// ones: erpo submit, which streams them).
constexpr size_t kMaxBodyBytes = size_t{64} << 20;
constexpr int64_t kMaxPageSize = 1000;

// Headers on every answer: nothing of the page comes from elsewhere, nothing frames it, and
// API answers are not cached.
const httplib::Headers& SecurityHeaders() {
  static const auto* headers =
      new httplib::Headers{{"Content-Security-Policy",
                            "default-src 'none'; script-src 'self'; style-src 'self'; img-src "
                            "'self' data:; connect-src 'self'; "
                            "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"},
                           {"X-Content-Type-Options", "nosniff"},
                           {"X-Frame-Options", "DENY"},
                           {"Referrer-Policy", "no-referrer"},
                           {"Cache-Control", "no-store"}};
  return *headers;
}

void SendJson(httplib::Response& res, const json& body, int status = 200) {
  res.status = status;
  res.set_content(body.dump(), "application/json");
}

void SendError(httplib::Response& res, const grpc::Status& status, const std::string& address) {
  SendJson(res, ErrorJson(status, address), HttpStatusFor(status.error_code()));
}

void SendRefusal(httplib::Response& res, const absl::Status& status) {
  const int http = status.code() == absl::StatusCode::kPermissionDenied     ? 403
                   : status.code() == absl::StatusCode::kNotFound           ? 404
                   : status.code() == absl::StatusCode::kFailedPrecondition ? 409
                                                                            : 400;
  SendJson(res,
           json{{"error", std::string(status.message())},
                {"code", absl::StatusCodeToString(status.code())}},
           http);
}

RequestHeaders HeadersOf(const httplib::Request& req) {
  return RequestHeaders{req.get_header_value("Host"), req.get_header_value("Origin"),
                        req.get_header_value("Sec-Fetch-Site"),
                        req.get_header_value("Content-Type")};
}

int64_t IntParam(const httplib::Request& req, const std::string& name, int64_t fallback) {
  int64_t value = 0;
  if (!req.has_param(name.c_str()) || !absl::SimpleAtoi(req.get_param_value(name.c_str()), &value))
    return fallback;
  return value;
}

bool Write(httplib::DataSink& sink, const std::string& frame) {
  return sink.write(frame.data(), frame.size());
}

std::optional<v1::PolicyWhich> ParseWhich(const std::string& which) {
  if (which.empty() || which == "train") return v1::POLICY_WHICH_TRAIN;
  if (which == "new") return v1::POLICY_WHICH_NEW;
  if (which == "greedy") return v1::POLICY_WHICH_GREEDY;
  return std::nullopt;
}

}  // namespace

DashboardServer::DashboardServer(std::unique_ptr<CoordinatorClient> coordinator,
                                 const Options& options)
    : coordinator_(std::move(coordinator)),
      board_(coordinator_.get(), options.board),
      guard_(RequestGuard::ForListenAddress(options.host, options.port)),
      http_(std::make_unique<httplib::Server>()) {}

DashboardServer::~DashboardServer() = default;

absl::StatusOr<std::unique_ptr<DashboardServer>> DashboardServer::Create(
    std::unique_ptr<CoordinatorClient> coordinator, const Options& options) {
  std::unique_ptr<DashboardServer> server(new DashboardServer(std::move(coordinator), options));
  httplib::Server& http = *server->http_;
  http.new_task_queue = [] { return new httplib::ThreadPool(kHttpThreads); };
  http.set_payload_max_length(kMaxBodyBytes);
  if (options.port == 0) {
    server->port_ = http.bind_to_any_port(options.host);
    if (server->port_ < 0) server->port_ = 0;
  } else if (http.bind_to_port(options.host, options.port)) {
    server->port_ = options.port;
  }
  if (server->port_ == 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", options.host, ":", options.port,
                                               " (in use, or not an address of this machine)"));
  }
  server->guard_ = RequestGuard::ForListenAddress(options.host, server->port_);
  server->Route();
  server->board_.Start();
  return server;
}

void DashboardServer::Run() { http_->listen_after_bind(); }

void DashboardServer::Stop() { http_->stop(); }

void DashboardServer::Route() {
  httplib::Server& http = *http_;
  const std::string& address = coordinator_->address();
  http.set_default_headers(SecurityHeaders());
  // Every request: a Host of this dashboard's; every POST: from its own page, with JSON.
  http.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    const RequestHeaders headers = HeadersOf(req);
    absl::Status allowed =
        req.method == "POST" ? guard_.CheckStateChange(headers) : guard_.CheckHost(headers);
    if (allowed.ok() && req.method != "GET" && req.method != "HEAD" && req.method != "POST") {
      allowed = absl::InvalidArgumentError(
          absl::StrCat(req.method, " is not served: GET reads, POST changes"));
    }
    if (allowed.ok()) return httplib::Server::HandlerResponse::Unhandled;
    SendRefusal(res, allowed);
    return httplib::Server::HandlerResponse::Handled;
  });

  // The page.
  http.Get("/", [](const httplib::Request&, httplib::Response& res) {
    const Asset* page = FindAsset("index.html");
    res.set_content(page->bytes.data(), page->bytes.size(),
                    std::string(page->content_type).c_str());
  });
  http.Get(R"(/assets/([A-Za-z0-9._-]+))", [](const httplib::Request& req, httplib::Response& res) {
    const Asset* asset = FindAsset(req.matches[1].str());
    if (asset == nullptr) {
      SendRefusal(res, absl::NotFoundError(absl::StrCat("no asset ", req.matches[1].str())));
      return;
    }
    res.set_content(asset->bytes.data(), asset->bytes.size(),
                    std::string(asset->content_type).c_str());
  });

  // The jobs table: a page of rows, and the rows that changed since.
  http.Get("/api/jobs", [this](const httplib::Request& req, httplib::Response& res) {
    std::optional<v1::JobState> state;
    if (const std::string name = req.get_param_value("state"); !name.empty() && name != "all") {
      state = ParseState(name);
      if (!state) {
        SendRefusal(res, absl::InvalidArgumentError(absl::StrCat(
                             "state: '", name,
                             "' is none of all, queued, running, done, failed, cancelled")));
        return;
      }
    }
    const int64_t offset = std::max<int64_t>(0, IntParam(req, "offset", 0));
    const int64_t limit = std::clamp<int64_t>(IntParam(req, "limit", 50), 1, kMaxPageSize);
    const JobBoard::Page page = board_.List(state, offset, limit);
    SendJson(res, json{{"jobs", page.rows},
                       {"matching", page.matching},
                       {"offset", offset},
                       {"states", page.states},
                       {"version", page.version}});
  });
  http.Get("/api/events", [this, address](const httplib::Request& req, httplib::Response& res) {
    // From the version of the page the browser loaded (?since=), or where a reconnecting
    // stream left off (Last-Event-ID); else only what changes from now on.
    const uint64_t now = board_.List(std::nullopt, 0, 0).version;
    uint64_t since = static_cast<uint64_t>(
        std::max<int64_t>(0, IntParam(req, "since", static_cast<int64_t>(now))));
    if (auto last = ParseLastEventId(req.get_header_value("Last-Event-ID")))
      since = static_cast<uint64_t>(*last);
    // A restarted dashboard counts versions from 0 again: then everything is news.
    if (since > now) since = 0;
    auto stream = std::make_shared<BoardEventStream>(&board_, address, since);
    res.set_chunked_content_provider("text/event-stream",
                                     [stream](size_t, httplib::DataSink& sink) {
                                       const std::string frames = stream->Next();
                                       return frames.empty() || Write(sink, frames);
                                     });
  });

  // One job.
  http.Get(R"(/api/jobs/([A-Za-z0-9._:-]+))",
           [this, address](const httplib::Request& req, httplib::Response& res) {
             v1::Job job;
             if (grpc::Status st = coordinator_->GetJob(req.matches[1].str(), &job); !st.ok()) {
               SendError(res, st, address);
               return;
             }
             SendJson(res, JobDetailJson(job));
           });
  // Its learning curve: the committed iterations, then each new one, then the final job.
  http.Get(R"(/api/jobs/([A-Za-z0-9._:-]+)/events)", [this, address](const httplib::Request& req,
                                                                     httplib::Response& res) {
    const std::string job_id = req.matches[1].str();
    v1::Job job;
    if (grpc::Status st = coordinator_->GetJob(job_id, &job); !st.ok()) {
      SendError(res, st, address);
      return;
    }
    int64_t from = 0;
    if (auto last = ParseLastEventId(req.get_header_value("Last-Event-ID"))) from = *last + 1;
    const std::optional<double> optimum =
        job.has_optimal_return() ? std::optional<double>(job.optimal_return()) : std::nullopt;
    auto stream = std::make_shared<CurveEventStream>(
        std::make_unique<JobFollower>(coordinator_.get(), job_id, from), optimum, address);
    res.set_chunked_content_provider("text/event-stream",
                                     [stream](size_t, httplib::DataSink& sink) {
                                       const std::optional<std::string> frame = stream->Next();
                                       if (!frame) {
                                         sink.done();
                                         return true;
                                       }
                                       return frame->empty() || Write(sink, *frame);
                                     });
  });
  http.Get(R"(/api/jobs/([A-Za-z0-9._:-]+)/map\.svg)",
           [this, address](const httplib::Request& req, httplib::Response& res) {
             const std::string job_id = req.matches[1].str();
             v1::Job job;
             envs::PolicyTable policy;
             int64_t iteration = 0;
             grpc::Status st = coordinator_->GetJob(job_id, &job);
             if (st.ok())
               st = coordinator_->GetPolicy(job_id, v1::POLICY_WHICH_TRAIN, &policy, &iteration);
             if (!st.ok()) {
               SendError(res, st, address);
               return;
             }
             auto svg = maps_.Render(job, policy, iteration);
             if (!svg.ok()) {
               SendRefusal(res, svg.status());
               return;
             }
             res.set_content(*svg, "image/svg+xml");
           });
  http.Get(R"(/api/jobs/([A-Za-z0-9._:-]+)/policy\.(npy|json|csv))",
           [this, address](const httplib::Request& req, httplib::Response& res) {
             const std::string job_id = req.matches[1].str();
             const std::string format = req.matches[2].str();
             const std::string which_name = req.get_param_value("which");
             const std::optional<v1::PolicyWhich> which = ParseWhich(which_name);
             if (!which) {
               SendRefusal(res, absl::InvalidArgumentError(absl::StrCat(
                                    "which: '", which_name, "' is none of train, new, greedy")));
               return;
             }
             envs::PolicyTable policy;
             int64_t iteration = 0;
             if (grpc::Status st = coordinator_->GetPolicy(job_id, *which, &policy, &iteration);
                 !st.ok()) {
               SendError(res, st, address);
               return;
             }
             auto bytes = EncodePolicy(policy, format);
             if (!bytes.ok()) {
               SendRefusal(res, bytes.status());
               return;
             }
             res.set_header(
                 "Content-Disposition",
                 absl::StrCat("attachment; filename=\"", job_id, "-",
                              which_name.empty() ? "train" : which_name, ".", format, "\""));
             res.set_content(*bytes, format == "json"  ? "application/json"
                                     : format == "csv" ? "text/csv"
                                                       : "application/octet-stream");
           });

  // The cluster and the catalogue.
  http.Get("/api/cluster", [this, address](const httplib::Request&, httplib::Response& res) {
    SendJson(res, ClusterJson(board_.Cluster(), address));
  });
  http.Get("/api/environments", [this, address](const httplib::Request&, httplib::Response& res) {
    v1::ListEnvironmentsResponse response;
    if (grpc::Status st = coordinator_->ListEnvironments(&response); !st.ok()) {
      SendError(res, st, address);
      return;
    }
    json levels = json::array();
    for (const v1::EnvironmentSummary& env : response.environments()) {
      levels.push_back(json{{"name", env.name()},
                            {"family", env.family()},
                            {"base", env.base()},
                            {"description", env.description()},
                            {"states", env.states()},
                            {"actions", env.actions()}});
    }
    SendJson(res, json{{"environments", levels}});
  });

  // Changes: POST only, past the pre-routing guard.
  http.Post("/api/jobs", [this, address](const httplib::Request& req, httplib::Response& res) {
    const json body = json::parse(req.body, nullptr, /*allow_exceptions=*/false);
    if (body.is_discarded()) {
      SendRefusal(res, absl::InvalidArgumentError("the body is not valid JSON"));
      return;
    }
    auto submission = ParseSubmission(body);
    if (!submission.ok()) {
      SendRefusal(res, submission.status());
      return;
    }
    std::string job_id;
    if (grpc::Status st =
            coordinator_->SubmitJob(submission->request, submission->uploads, &job_id);
        !st.ok()) {
      SendError(res, st, address);
      return;
    }
    v1::Job job;
    json answer = {{"job_id", job_id}};
    if (coordinator_->GetJob(job_id, &job).ok()) {
      board_.Track(job);
      answer["job"] = JobDetailJson(job);
    }
    SendJson(res, answer, 201);
  });
  http.Post(R"(/api/jobs/([A-Za-z0-9._:-]+)/cancel)",
            [this, address](const httplib::Request& req, httplib::Response& res) {
              v1::Job job;
              if (grpc::Status st = coordinator_->CancelJob(req.matches[1].str(), &job); !st.ok()) {
                SendError(res, st, address);
                return;
              }
              board_.Track(job);
              SendJson(res, JobDetailJson(job));
            });
  http.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (res.status == 404 && res.body.empty()) {
      SendRefusal(res, absl::NotFoundError(
                           absl::StrCat("no such page: ", req.path, " (see docs/DASHBOARD.md)")));
    }
  });
}

}  // namespace erpo::client::dashboard
