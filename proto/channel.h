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

}  // namespace erpo::wire

#endif  // ERPO_PROTO_CHANNEL_H_
