#ifndef ERPO_PROTO_CHANNEL_H_
#define ERPO_PROTO_CHANNEL_H_

// How the CLI and the workers reach a coordinator: address, optional TLS (server CA, and a
// client certificate for mutual TLS) and an optional bearer token sent with every call.

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"

namespace erpo::wire {

struct ChannelOptions {
  std::string address;     // HOST:PORT
  std::string token_file;  // bearer token (first line); empty: none
  std::string tls_ca;      // PEM of the CA that signed the coordinator's certificate; empty: plaintext
  std::string tls_cert;    // client certificate and key (PEM), for mutual TLS
  std::string tls_key;
};

struct CoordinatorChannel {
  std::shared_ptr<grpc::Channel> channel;
  std::string token;
  // Adds the token to a call's metadata.
  void Prepare(grpc::ClientContext& context) const;
};

// INVALID_ARGUMENT naming the unreadable file.
absl::StatusOr<CoordinatorChannel> OpenChannel(const ChannelOptions& options);

// Keepalive, on both ends of every connection: each side pings after kKeepaliveTimeMs without
// traffic and closes the connection when no answer comes within kKeepaliveTimeoutMs. A peer that
// vanished without a FIN or RST (a frozen host, a cut link) is so found within 20 s at most
// (about 10.7 s measured with leases in flight: gRPC also sets TCP_USER_TIMEOUT to the timeout):
// the coordinator then re-offers its leases at once rather than at their deadline, and a worker
// or `erpo watch` reconnects rather than waiting on a dead connection forever.
inline constexpr int kKeepaliveTimeMs = 10'000;
inline constexpr int kKeepaliveTimeoutMs = 10'000;

// The coordinator's side of the keepalive, which also lets clients ping that often (gRPC's
// default minimum interval is 5 minutes; a client pinging more often is sent away).
void ConfigureServerKeepalive(grpc::ServerBuilder& builder);

}  // namespace erpo::wire

#endif  // ERPO_PROTO_CHANNEL_H_
