// Fuzz target: a worker's message to the coordinator (erpo.v1.WorkerMessage). A Result goes
// through what the coordinator does with it (server/rpc/coordinator_service.cc, then
// JobManager::SubmitResult): wire::FromProto, the form check, CheckBatch against the lease's
// shard, and, when accepted, the job's iteration on it (merge, fitness, replicator update) in
// the form the job asked for. The job is fixed and small: FrozenLake 4x4, a batch of
// kEpisodes episodes in one shard, one job taking sufficient statistics (min-max fitness) and
// one taking whole episodes (exponential fitness). Properties: no crash or sanitizer report;
// after an accepted batch, pi_new is still a policy (finite rows summing to 1), since workers
// would sample from it.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <variant>
#include <vector>

#include "absl/status/statusor.h"
#include "core/adaptation_job.h"
#include "core/erpo_params.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/policy_table.h"
#include "erpo/v1/worker.pb.h"
#include "google/protobuf/stubs/logging.h"
#include "proto/wire.h"
#include "server/job_manager.h"
#include "tests/fuzz/fuzz_check.h"

namespace erpo::server {
namespace {

constexpr int64_t kEpisodes = 4;

const char kSpecText[] =
    "family: frozenlake\n"
    "slippery: true\n"
    "map:\n"
    "SFFF\n"
    "FHFH\n"
    "FFFH\n"
    "HFFG\n";

const envs::Environment& FixedEnvironment() {
  static const envs::Environment* env = [] {
    auto spec = envs::ParseEnvironmentSpec(kSpecText);
    ERPO_FUZZ_CHECK(spec.ok(), "the fixed spec does not parse");
    auto built = envs::BuildEnvironment(*spec);
    ERPO_FUZZ_CHECK(built.ok(), "the fixed spec does not build");
    return new envs::Environment(*std::move(built));
  }();
  return *env;
}

// A batch source that hands the job one shard: the worker's accepted batch.
class OneShardSource final : public rollout::BatchSource {
 public:
  explicit OneShardSource(ShardBatch batch) : batch_(std::move(batch)) {}
  absl::StatusOr<rollout::BatchStatistics> SampleStatistics(const rollout::SampleRequest&) override {
    rollout::BatchStatistics total;
    total.Merge(std::get<rollout::BatchStatistics>(batch_));
    return total;
  }
  absl::StatusOr<std::vector<rollout::EpisodeBatch>> SampleEpisodes(const rollout::SampleRequest&) override {
    return std::vector<rollout::EpisodeBatch>{std::get<rollout::EpisodeBatch>(batch_)};
  }

 private:
  ShardBatch batch_;
};

void RunIterationOn(ShardBatch batch, bool whole_episodes) {
  const envs::Environment& env = FixedEnvironment();
  core::AdaptationJob::Options options;
  options.params.batch_size = kEpisodes;
  options.params.shard_size = kEpisodes;
  if (whole_episodes) options.params.transform = core::FitnessTransformKind::kExponential;
  options.mdp = std::shared_ptr<const envs::TabularMdp>(&env.mdp, [](const envs::TabularMdp*) {});
  options.pi_old = envs::PolicyTable::Uniform(env.mdp.num_states(), env.mdp.num_actions());
  absl::StatusOr<std::unique_ptr<core::AdaptationJob>> job = core::AdaptationJob::Create(std::move(options));
  ERPO_FUZZ_CHECK(job.ok(), "the fixed job is invalid");
  ERPO_FUZZ_CHECK((*job)->params().AllowsSufficientStatistics() != whole_episodes,
                  "the fixed job asks for the other form");
  OneShardSource source(std::move(batch));
  absl::StatusOr<core::IterationRecord> record = (*job)->RunIteration(source);
  if (!record.ok()) return;
  ERPO_FUZZ_CHECK((*job)->pi_new().Validate(env.mdp.num_states(), env.mdp.num_actions()).ok(),
                  "an accepted batch left pi_new not a policy");
}

void FuzzWorkerMessage(const uint8_t* data, size_t size) {
  v1::WorkerMessage message;
  if (!message.ParseFromArray(data, static_cast<int>(size))) return;
  if (message.message_case() != v1::WorkerMessage::kResult) return;  // nothing else is checked
  const v1::Result& result = message.result();
  ShardBatch batch;
  if (result.has_statistics()) {
    auto stats = wire::FromProto(result.statistics());
    if (!stats.ok()) return;
    batch = *std::move(stats);
  } else {
    auto episodes = wire::FromProto(result.episodes());
    if (!episodes.ok()) return;
    batch = *std::move(episodes);
  }
  // The lease is for episodes [0, kEpisodes) of the fixed job; its form is the one the
  // message has (the manager rejects the other form before CheckBatch).
  const bool whole_episodes = std::holds_alternative<rollout::EpisodeBatch>(batch);
  if (!CheckBatch(batch, 0, kEpisodes, FixedEnvironment().mdp, rollout::FitnessMode::kReturnToGo).ok()) return;
  RunIterationOn(std::move(batch), whole_episodes);
}

}  // namespace
}  // namespace erpo::server

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Protobuf logs every string field with invalid UTF-8 it parses; fuzzed bytes are full of
  // them and the rejection is what is tested, so its logs only slow the run down.
  static const bool quiet = [] {
    google::protobuf::SetLogHandler(nullptr);
    return true;
  }();
  (void)quiet;
  erpo::server::FuzzWorkerMessage(data, size);
  return 0;
}
