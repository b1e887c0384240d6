#include "proto/channel.h"

#include <fstream>
#include <iterator>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace erpo::wire {
namespace {

absl::StatusOr<std::string> ReadWhole(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::InvalidArgumentError(absl::StrCat("cannot read the ", what, " file '", path, "'"));
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

void CoordinatorChannel::Prepare(grpc::ClientContext& context) const {
  if (!token.empty()) context.AddMetadata("authorization", absl::StrCat("Bearer ", token));
}

absl::StatusOr<CoordinatorChannel> OpenChannel(const ChannelOptions& options) {
  CoordinatorChannel result;
  if (!options.token_file.empty()) {
    auto token = ReadWhole(options.token_file, "token");
    if (!token.ok()) return token.status();
    const std::string first_line = token->substr(0, token->find('\n'));
    result.token = std::string(absl::StripAsciiWhitespace(first_line));
    if (result.token.empty()) return absl::InvalidArgumentError(absl::StrCat("token file '", options.token_file, "' is empty"));
  }
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(64 << 20);
  arguments.SetMaxSendMessageSize(64 << 20);
  // gRPC's reconnect backoff grows to 120 s by default: a coordinator back after a restart
  // would wait that long for its workers and for `erpo watch`.
  arguments.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, kKeepaliveTimeMs);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, kKeepaliveTimeoutMs);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);  // an idle worker's stream too
  arguments.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);    // a quiet stream is no reason to stop
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (!options.tls_ca.empty()) {
    grpc::SslCredentialsOptions ssl;
    auto ca = ReadWhole(options.tls_ca, "TLS CA");
    if (!ca.ok()) return ca.status();
    ssl.pem_root_certs = *ca;
    if (!options.tls_cert.empty() || !options.tls_key.empty()) {
      auto cert = ReadWhole(options.tls_cert, "TLS certificate");
      if (!cert.ok()) return cert.status();
      auto key = ReadWhole(options.tls_key, "TLS key");
      if (!key.ok()) return key.status();
      ssl.pem_cert_chain = *cert;
      ssl.pem_private_key = *key;
    }
    credentials = grpc::SslCredentials(ssl);
  } else if (!options.tls_cert.empty() || !options.tls_key.empty()) {
    return absl::InvalidArgumentError("a TLS client certificate needs the CA (--tls-ca) as well");
  }
  result.channel = grpc::CreateCustomChannel(options.address, credentials, arguments);
  return result;
}

void ConfigureServerKeepalive(grpc::ServerBuilder& builder) {
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, kKeepaliveTimeMs);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, kKeepaliveTimeoutMs);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, kKeepaliveTimeMs / 2);
}

}  // namespace erpo::wire
