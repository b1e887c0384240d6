#include "worker/worker_client.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "erpo/v1/worker.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "envs/table_environment.h"
#include "proto/channel.h"
#include "spdlog/spdlog.h"
#include "worker/worker_metrics.h"
#include "worker/worker_stream.h"

namespace erpo::worker {

WorkerClient::WorkerClient(WorkerOptions options) : options_(std::move(options)) {
  if (options_.metrics == nullptr) options_.metrics = std::make_shared<WorkerMetrics>(options_.threads);
  if (options_.name.empty()) {
    char host[256] = {};
    gethostname(host, sizeof(host) - 1);
    options_.name = absl::StrCat(host, ":", getpid());
  }
}

WorkerClient::~WorkerClient() = default;

int WorkerClient::Run() {
  const uint64_t incarnation = static_cast<uint64_t>(absl::ToUnixNanos(absl::Now())) ^
                               (static_cast<uint64_t>(getpid()) << 48);
  absl::Duration backoff = absl::Milliseconds(100);
  while (!stopping_) {
    const absl::Time started = absl::Now();
    if (Serve(incarnation)) return 0;
    if (stopping_) break;
    if (absl::Now() - started > absl::Seconds(10))
      backoff = absl::Milliseconds(100);  // it had worked
    spdlog::warn("coordinator {} unreachable or gone; retrying in {} ms", options_.coordinator,
                 absl::ToInt64Milliseconds(backoff));
    for (absl::Time until = absl::Now() + backoff; absl::Now() < until && !stopping_;) {
      absl::SleepFor(absl::Milliseconds(20));
    }
    backoff = std::min(backoff * 2, absl::Seconds(5));
  }
  return 0;
}

bool WorkerClient::Serve(uint64_t incarnation) {
  auto opened = wire::OpenChannel({options_.coordinator, options_.token_file, options_.tls_ca,
                                   options_.tls_cert, options_.tls_key});
  if (!opened.ok()) {
    spdlog::error("{}", std::string(opened.status().message()));
    stopping_ = true;  // a missing file does not fix itself by retrying
    return true;
  }
  auto channel = opened->channel;
  if (!channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(2)))
    return false;
  auto stub = v1::WorkerService::NewStub(channel);
  grpc::ClientContext context;
  opened->Prepare(context);
  auto stream = stub->Connect(&context);
  // Uploaded tables come over the same channel, one GetEnvironment call each.
  auto fetch_table = [&](const std::string& digest) -> absl::StatusOr<std::string> {
    grpc::ClientContext call;
    opened->Prepare(call);
    v1::GetEnvironmentRequest request;
    request.set_digest(digest);
    auto reader = stub->GetEnvironment(&call, request);
    std::string bytes;
    v1::EnvironmentPiece piece;
    while (reader->Read(&piece)) {
      if (piece.offset() != static_cast<int64_t>(bytes.size()) || piece.total_bytes() > envs::kMaxTableFileBytes) {
        return absl::DataLossError(absl::StrCat("upload ", digest, ": pieces out of order"));
      }
      if (bytes.empty()) bytes.reserve(static_cast<size_t>(piece.total_bytes()));
      bytes += piece.data();
    }
    const grpc::Status status = reader->Finish();
    if (!status.ok()) {
      return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                          absl::StrCat("fetching upload ", digest, ": ", status.error_message()));
    }
    spdlog::info("fetched uploaded table {} ({} bytes)", digest, bytes.size());
    return bytes;
  };
  WorkerStream worker_stream(options_, incarnation, stopping_, *stream, fetch_table);
  const std::optional<grpc::Status> status = worker_stream.Run();
  if (!status.has_value()) return false;  // the hello could not be written
  if (stopping_) {
    spdlog::info("drained and disconnected");
    return true;
  }
  spdlog::warn("stream to {} ended: {}", options_.coordinator,
               status->ok() ? std::string("closed by the coordinator") : status->error_message());
  return false;
}

}  // namespace erpo::worker
