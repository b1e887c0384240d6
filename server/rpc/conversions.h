#ifndef ERPO_SERVER_RPC_CONVERSIONS_H_
#define ERPO_SERVER_RPC_CONVERSIONS_H_

// Domain -> wire pieces that more than one part of the RPC layer writes: an environment
// reference (jobs and leases) and the split of policy tables into messages (GetPolicy and the
// PolicyRows before a lease). Pure functions: thread-safe.

#include "core/job_setup.h"
#include "erpo/v1/environment.pb.h"

namespace erpo::server::rpc {

void SourceToProto(const core::EnvironmentSource& source, v1::EnvironmentRef* out);

// Rows of a table of `actions` columns that one message carries.
int RowsPerChunk(int actions);

}  // namespace erpo::server::rpc

#endif  // ERPO_SERVER_RPC_CONVERSIONS_H_
