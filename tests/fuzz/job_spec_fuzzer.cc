// Fuzz target: what a SubmitJob request goes through before the coordinator acknowledges it.
// The bytes are taken both as a serialized erpo.v1.SubmitJobRequest (the RPC's wire form:
// JobRequestFromProto, then PrepareJob, then AdaptationJob::Create, as JobManager::Submit does)
// and as the JSON text of a stored job request (DecodeJobRequest, as JobManager::Open reads the
// store, then the same checks). Properties: no crash, no exception, only error statuses; a
// request that passes is stored (EncodeJobRequest) as text that decodes to the same request,
// so an acknowledged job is never lost on a restart.

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/match.h"
#include "absl/strings/string_view.h"
#include "core/adaptation_job.h"
#include "envs/environment_spec.h"
#include "envs/oracle.h"
#include "erpo/v1/jobs.pb.h"
#include "google/protobuf/stubs/logging.h"
#include "server/job_codec.h"
#include "server/job_manager.h"
#include "server/rpc/coordinator_service.h"
#include "tests/fuzz/fuzz_check.h"

namespace erpo::server {
namespace {

// Bounds on the work one input may cause, so the search is not spent in one big build; the
// validation code still sees every size, it is only not built. The exact optimum over this
// much work takes about a millisecond; PrepareJob refuses or skips it beyond.
constexpr int64_t kMaxOracleWork = 2'000'000;
constexpr int64_t kMaxGeneratedCells = 64 * 64;
constexpr size_t kMaxSpecTextBytes = 64 << 10;

bool CheapToBuild(const core::EnvironmentSource& source) {
  if (!source.catalogue_name.empty()) {
    return !absl::StrContains(source.catalogue_name, "1000x1000");  // a million cells
  }
  if (source.spec_text.size() > kMaxSpecTextBytes) return false;
  auto spec = envs::ParseEnvironmentSpec(source.spec_text);
  return !spec.ok() || !spec->generator ||
         int64_t{spec->generator->width} * spec->generator->height <= kMaxGeneratedCells;
}

bool SameSource(const core::EnvironmentSource& a, const core::EnvironmentSource& b) {
  return a.catalogue_name == b.catalogue_name && a.spec_text == b.spec_text;
}

bool SamePolicy(const envs::PolicyTable& a, const envs::PolicyTable& b) {
  return a.num_states() == b.num_states() && a.num_actions() == b.num_actions() &&
         std::memcmp(a.data().data(), b.data().data(), a.data().size() * sizeof(double)) == 0;
}

bool SameRequest(const JobRequest& a, const JobRequest& b) {
  return SameSource(a.env, b.env) && a.base_env.has_value() == b.base_env.has_value() &&
         (!a.base_env || SameSource(*a.base_env, *b.base_env)) &&
         a.base_policy.has_value() == b.base_policy.has_value() &&
         (!a.base_policy || SamePolicy(*a.base_policy, *b.base_policy)) && a.preset == b.preset &&
         a.params == b.params && a.seed == b.seed && a.evaluate == b.evaluate;
}

// The checks JobManager::Submit makes (CreateJob): OK when it would acknowledge the job.
bool Accepted(const JobRequest& request) {
  if (!CheapToBuild(request.env) || (request.base_env && !CheapToBuild(*request.base_env))) {
    return false;
  }
  envs::OracleOptions oracle;
  oracle.max_work = kMaxOracleWork;
  absl::StatusOr<core::AdaptationSetup> setup = PrepareJob(request, oracle);
  if (!setup.ok()) return false;
  core::AdaptationJob::Options options;
  options.params = setup->params;
  options.mdp = setup->mdp;
  options.pi_old = setup->pi_old;
  if (request.evaluate) options.optimal_return = setup->optimal_return;
  options.oracle = oracle;
  return core::AdaptationJob::Create(std::move(options)).ok();
}

void FuzzSubmitJobRequest(const uint8_t* data, size_t size) {
  v1::SubmitJobRequest wire;
  if (!wire.ParseFromArray(data, static_cast<int>(size))) return;
  absl::StatusOr<JobRequest> request = rpc::JobRequestFromProto(wire.spec());
  if (!request.ok() || !Accepted(*request)) return;
  // Acknowledged: what the store keeps must give the same job back.
  absl::StatusOr<JobRequest> stored = DecodeJobRequest(EncodeJobRequest(*request));
  ERPO_FUZZ_CHECK(stored.ok(), "an accepted request's stored form does not decode");
  ERPO_FUZZ_CHECK(SameRequest(*stored, *request),
                  "an accepted request's stored form decodes differently");
}

void FuzzStoredRequest(absl::string_view text) {
  absl::StatusOr<JobRequest> request = DecodeJobRequest(text);
  if (!request.ok()) return;
  (void)Accepted(*request);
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
  erpo::server::FuzzSubmitJobRequest(data, size);
  erpo::server::FuzzStoredRequest(absl::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
