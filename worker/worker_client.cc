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
#include "proto/channel.h"
#include "spdlog/spdlog.h"
#include "worker/worker_stream.h"

namespace erpo::worker {

WorkerClient::WorkerClient(WorkerOptions options) : options_(std::move(options)) {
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
  WorkerStream worker_stream(options_, incarnation, stopping_, *stream);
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
