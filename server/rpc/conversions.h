#ifndef ERPO_SERVER_RPC_CONVERSIONS_H_
#define ERPO_SERVER_RPC_CONVERSIONS_H_

// Domain -> wire pieces that more than one part of the RPC layer writes: an environment
// reference (jobs and leases) and the split of policy tables into messages (GetPolicy and the
// PolicyRows before a lease). Pure functions: thread-safe.

#include <cstddef>
#include "core/job_setup.h"
#include "erpo/v1/environment.pb.h"

namespace erpo::server::rpc {

// A GetPolicy chunk: messages stay well under gRPC's default 4 MiB.
inline constexpr size_t kPolicyChunkBytes = size_t{2} << 20;
// A worker's policy rows come in smaller pieces, so that it writes one into its tables while
// the next is on the way: a 10^6-state delta (2.6 MB) as 2 MiB and the rest took 9 ms from
// the lease to sampling, the last 5 ms of it writing rows after the transfer.
inline constexpr size_t kWorkerRowsChunkBytes = size_t{256} << 10;

void SourceToProto(const core::EnvironmentSource& source, v1::EnvironmentRef* out);

// Rows of a table of `actions` columns that one message of about `chunk_bytes` carries.
int RowsPerChunk(int actions, size_t chunk_bytes = kPolicyChunkBytes);

}  // namespace erpo::server::rpc

#endif  // ERPO_SERVER_RPC_CONVERSIONS_H_
