#ifndef ERPO_SERVER_RPC_AUTH_H_
#define ERPO_SERVER_RPC_AUTH_H_

#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"

namespace erpo::server::rpc {

// Bearer tokens, one for clients and another for workers: a worker token cannot submit jobs
// and a client token cannot open a worker stream. Without tokens configured every caller is
// let in (the coordinator then listens on 127.0.0.1 unless told otherwise).
class Authenticator {
 public:
  enum class Role { kClient, kWorker };

  // Tokens from files (their first line; empty path: that role needs no token). An unreadable
  // or empty file is an error naming it.
  static absl::StatusOr<Authenticator> FromFiles(const std::string& client_token_file,
                                                 const std::string& worker_token_file);
  Authenticator() = default;

  // OK, UNAUTHENTICATED (no or unknown token) or PERMISSION_DENIED (the other role's token).
  grpc::Status Check(const grpc::ServerContext& context, Role role) const;
  bool enabled() const { return !client_token_.empty() || !worker_token_.empty(); }

 private:
  std::string client_token_;
  std::string worker_token_;
};

// A token file's first line, for the clients and workers that send it.
absl::StatusOr<std::string> ReadTokenFile(const std::string& path);

}  // namespace erpo::server::rpc

#endif  // ERPO_SERVER_RPC_AUTH_H_
