#ifndef ERPO_PROTO_WIRE_H_
#define ERPO_PROTO_WIRE_H_

// Conversions between the domain types of envs/ and their wire messages, shared by the
// coordinator, the worker and the CLI so each form has exactly one translation.

#include <cstdint>

#include "absl/status/statusor.h"
#include "envs/policy_table.h"
#include "erpo/v1/jobs.pb.h"
#include "erpo/v1/worker.pb.h"
#include "rollout/batch.h"

namespace erpo::wire {

// The worker protocol's revision (worker.proto Hello.protocol). Raised whenever a message
// changes so that one side would misread the other: a coordinator and a worker of different
// builds then refuse each other in so many words instead of rejecting every result.
// 3: a lease carries the job's environment only the first time it goes to a worker.
inline constexpr uint32_t kWorkerProtocol = 3;

void ToProto(const rollout::BatchStatistics& stats, v1::BatchStatistics* out);
// INVALID_ARGUMENT, naming the field, for a payload that is not whole values of its width or
// arrays of unequal length: nothing a worker sends is cut to fit.
absl::StatusOr<rollout::BatchStatistics> FromProto(const v1::BatchStatistics& stats);

// States, actions and reward ids travel as fixed-width little-endian arrays (worker.proto);
// rewards are not sent (an EpisodeBatch holds none: they follow from the ids).
void ToProto(const rollout::EpisodeBatch& batch, v1::EpisodeBatch* out);
absl::StatusOr<rollout::EpisodeBatch> FromProto(const v1::EpisodeBatch& batch);  // as above

void ToProto(const envs::PolicyTable& policy, v1::PolicyTable* out);
// INVALID_ARGUMENT naming `field` when the sizes do not fit (rows are not checked to be
// distributions: PolicyTable::Validate does that against an environment).
absl::StatusOr<envs::PolicyTable> FromProto(const v1::PolicyTable& policy, const char* field);

}  // namespace erpo::wire

#endif  // ERPO_PROTO_WIRE_H_
