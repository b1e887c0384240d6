#include "server/rpc/stream_limits.h"

#include <chrono>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"

namespace erpo::server::rpc {

std::string PeerHost(absl::string_view peer) {
  const size_t colon = peer.rfind(':');
  // "unix:/path" has no port; "ipv6:[::1]:5000" keeps its brackets.
  if (colon == absl::string_view::npos || absl::StartsWith(peer, "unix")) return std::string(peer);
  return std::string(peer.substr(0, colon));
}

StreamLimiter::Slot::~Slot() {
  if (limiter_ != nullptr) limiter_->Release(host_);
}

absl::StatusOr<StreamLimiter::Slot> StreamLimiter::Acquire(absl::string_view peer) {
  std::string host = PeerHost(peer);
  base::MutexLock lock(mu_);
  if (total_ >= max_total_) {
    return absl::ResourceExhaustedError(absl::StrCat("the coordinator has ", max_total_, " ", what_,
                                                     " open, its limit; retry when some have ended"));
  }
  int& mine = by_host_[host];
  if (mine >= max_per_peer_) {
    return absl::ResourceExhaustedError(absl::StrCat("this host has ", max_per_peer_, " ", what_,
                                                     " open, the limit per host; retry when some have ended"));
  }
  ++mine;
  ++total_;
  return Slot(this, std::move(host));
}

int StreamLimiter::open() const {
  base::MutexLock lock(mu_);
  return total_;
}

void StreamLimiter::Release(const std::string& host) {
  base::MutexLock lock(mu_);
  --total_;
  auto it = by_host_.find(host);
  if (--it->second == 0) by_host_.erase(it);
}

HelloDeadlines::HelloDeadlines(absl::Duration timeout) : timeout_(timeout), thread_([this] { CancelExpired(); }) {}

HelloDeadlines::~HelloDeadlines() {
  {
    base::MutexLock lock(mu_);
    stopping_ = true;
  }
  wake_.NotifyAll();
  thread_.join();
}

uint64_t HelloDeadlines::Watch(grpc::ServerContext* context) {
  base::MutexLock lock(mu_);
  const uint64_t watch = next_++;
  watched_[watch] = {context, absl::Now() + timeout_};
  return watch;
}

void HelloDeadlines::Done(uint64_t watch) {
  base::MutexLock lock(mu_);  // so a TryCancel never runs on a context whose call has ended
  watched_.erase(watch);
}

void HelloDeadlines::CancelExpired() {
  base::MutexLock lock(mu_);
  while (!stopping_) {
    const absl::Time now = absl::Now();
    for (auto it = watched_.begin(); it != watched_.end();) {
      if (it->second.deadline <= now) {
        it->second.context->TryCancel();  // the handler's Read returns false
        it = watched_.erase(it);
      } else {
        ++it;
      }
    }
    wake_.WaitFor(lock, std::chrono::milliseconds(200));
  }
}

}  // namespace erpo::server::rpc
