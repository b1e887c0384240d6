#include "server/rpc/auth.h"

#include <fstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace erpo::server::rpc {
namespace {

// Compares in time independent of where the strings differ.
bool SameToken(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

}  // namespace

absl::StatusOr<std::string> ReadTokenFile(const std::string& path) {
  std::ifstream in(path);
  std::string token;
  if (!in || !std::getline(in, token)) {
    return absl::InvalidArgumentError(absl::StrCat("cannot read a token from '", path, "'"));
  }
  token = std::string(absl::StripAsciiWhitespace(token));
  if (token.empty()) return absl::InvalidArgumentError(absl::StrCat("token file '", path, "' is empty"));
  return token;
}

absl::StatusOr<Authenticator> Authenticator::FromFiles(const std::string& client_token_file,
                                                       const std::string& worker_token_file) {
  Authenticator auth;
  if (!client_token_file.empty()) {
    auto token = ReadTokenFile(client_token_file);
    if (!token.ok()) return token.status();
    auth.client_token_ = *token;
  }
  if (!worker_token_file.empty()) {
    auto token = ReadTokenFile(worker_token_file);
    if (!token.ok()) return token.status();
    auth.worker_token_ = *token;
  }
  if (auth.client_token_.empty() != auth.worker_token_.empty()) {
    return absl::InvalidArgumentError("give both token files or neither");
  }
  if (!auth.client_token_.empty() && SameToken(auth.client_token_, auth.worker_token_)) {
    return absl::InvalidArgumentError("the client and worker tokens must differ");
  }
  return auth;
}

grpc::Status Authenticator::Check(const grpc::ServerContext& context, Role role) const {
  if (!enabled()) return grpc::Status::OK;
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "missing authorization: Bearer token");
  }
  const std::string value(it->second.data(), it->second.size());
  if (!absl::StartsWith(value, "Bearer ")) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "authorization must be 'Bearer <token>'");
  }
  const std::string token = value.substr(7);
  const std::string& mine = role == Role::kClient ? client_token_ : worker_token_;
  const std::string& other = role == Role::kClient ? worker_token_ : client_token_;
  if (SameToken(token, mine)) return grpc::Status::OK;
  if (SameToken(token, other)) {
    return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                        role == Role::kClient ? "a worker token cannot use the client API"
                                              : "a client token cannot open a worker stream");
  }
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "unknown token");
}

}  // namespace erpo::server::rpc
