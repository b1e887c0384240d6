// Uploaded table environments through a real coordinator (UploadEnvironment, GetUpload,
// EnvironmentRef.upload_digest): chunked, resumed after a restart, deduplicated, refused over
// the limits and when the bytes are not what they claim; a job on an upload is bit-identical to
// `erpo run` on the same file.
#include <fstream>
#include <iterator>
#include <string>

#include "absl/strings/str_cat.h"
#include "base/sha256.h"
#include "gtest/gtest.h"
#include "tests/integration/cluster.h"

namespace erpo::integration {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// `erpo envs --show LEVEL --export npz` into `dir`; the file's path.
std::string ExportTable(const std::string& level, const std::string& dir, const std::string& name) {
  const std::string path = dir + "/" + name;
  const CommandResult r = RunCli({"envs", "--show", level, "--export", "npz", "--out", path}, dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return path;
}

struct UploadResult {
  grpc::Status status;
  v1::UploadEnvironmentResponse response;
};

// Streams bytes [from, to) of `file` in `chunk`-byte pieces, claiming `digest` and `total`.
UploadResult Upload(v1::ErpoService::Stub& stub, const std::string& digest, int64_t total, const std::string& file,
                    size_t from, size_t to, size_t chunk) {
  UploadResult result;
  grpc::ClientContext context;
  auto writer = stub.UploadEnvironment(&context, &result.response);
  v1::UploadEnvironmentChunk piece;
  piece.set_digest(digest);
  piece.set_total_bytes(total);
  for (size_t at = from; at < to; at += chunk) {
    piece.set_offset(static_cast<int64_t>(at));
    piece.set_data(file.substr(at, std::min(chunk, to - at)));
    if (!writer->Write(piece)) break;
  }
  writer->WritesDone();
  result.status = writer->Finish();
  return result;
}

UploadResult UploadWhole(v1::ErpoService::Stub& stub, const std::string& file, size_t chunk = 4096) {
  return Upload(stub, base::Sha256Digest(file), static_cast<int64_t>(file.size()), file, 0, file.size(), chunk);
}

absl::StatusOr<v1::GetUploadResponse> GetUpload(v1::ErpoService::Stub& stub, const std::string& digest) {
  grpc::ClientContext context;
  v1::GetUploadRequest request;
  request.set_digest(digest);
  v1::GetUploadResponse response;
  if (grpc::Status st = stub.GetUpload(&context, request, &response); !st.ok()) return FromGrpc(st);
  return response;
}

TEST(IntegrationUpload, ChunkedUploadRunsBitIdenticalToErpoRun) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK(cluster.AddWorkers(2));
  const std::string path = ExportTable("frozenlake/level3", cluster.dir(), "level3.npz");
  const std::string file = ReadFile(path);
  const UploadResult up = UploadWhole(cluster.stub(), file);
  ASSERT_TRUE(up.status.ok()) << up.status.error_message();
  EXPECT_EQ(up.response.digest(), base::Sha256Digest(file));
  EXPECT_EQ(up.response.states(), 64);
  EXPECT_EQ(up.response.actions(), 4);
  EXPECT_FALSE(up.response.already_stored());

  JobParams job;
  job.env = path;
  job.base = "frozenlake/base";
  job.params = {{"max_iterations", "15"}, {"shard_size", "7"}};
  v1::JobSpec spec = job.ToSpec();
  spec.mutable_env()->set_upload_digest(up.response.digest());
  IT_ASSERT_OK_AND_ASSIGN(const std::string id, SubmitJob(cluster.stub(), spec));
  IT_ASSERT_OK_AND_ASSIGN(const v1::Job done, WaitForFinal(cluster.stub(), id, absl::Seconds(90)));
  ASSERT_EQ(done.state(), v1::JOB_STATE_DONE) << done.message();
  EXPECT_EQ(done.spec().env().upload_digest(), up.response.digest());
  IT_ASSERT_OK_AND_ASSIGN(const Policy service, FetchPolicy(cluster.stub(), id));
  IT_ASSERT_OK_AND_ASSIGN(const Policy local, RunInProcess(job, cluster.dir()));
  EXPECT_EQ(DifferingEntries(service, local), 0);

  // The same file again: stored once.
  const UploadResult again = UploadWhole(cluster.stub(), file);
  ASSERT_TRUE(again.status.ok()) << again.status.error_message();
  EXPECT_TRUE(again.response.already_stored());
}

TEST(IntegrationUpload, ResumesAfterACoordinatorRestart) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  const std::string file = ReadFile(ExportTable("taxi/level1", cluster.dir(), "taxi.npz"));
  const std::string digest = base::Sha256Digest(file);
  const auto total = static_cast<int64_t>(file.size());
  const size_t half = file.size() / 2;
  const UploadResult first = Upload(cluster.stub(), digest, total, file, 0, half, 8192);
  EXPECT_EQ(first.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << first.status.error_message();
  EXPECT_NE(first.status.error_message().find("send the rest from offset"), std::string::npos);

  cluster.StopCoordinator(SIGKILL);
  IT_ASSERT_OK(cluster.StartCoordinator());
  IT_ASSERT_OK_AND_ASSIGN(const v1::GetUploadResponse status, GetUpload(cluster.stub(), digest));
  EXPECT_FALSE(status.complete());
  EXPECT_EQ(status.total_bytes(), total);
  ASSERT_GT(status.received_bytes(), 0);
  ASSERT_LE(status.received_bytes(), static_cast<int64_t>(half));

  // A piece that does not start where the upload stands is refused, and changes nothing.
  const UploadResult gap = Upload(cluster.stub(), digest, total, file, status.received_bytes() + 1, file.size(), 8192);
  EXPECT_EQ(gap.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  const UploadResult rest =
      Upload(cluster.stub(), digest, total, file, static_cast<size_t>(status.received_bytes()), file.size(), 8192);
  ASSERT_TRUE(rest.status.ok()) << rest.status.error_message();
  EXPECT_EQ(rest.response.states(), 500);
  IT_ASSERT_OK_AND_ASSIGN(const v1::GetUploadResponse complete, GetUpload(cluster.stub(), digest));
  EXPECT_TRUE(complete.complete());
  EXPECT_EQ(complete.received_bytes(), total);
}

TEST(IntegrationUpload, RefusedOverTheLimitsAndWhenNotWhatItClaims) {
  Cluster cluster;
  const std::string level3 = ReadFile(ExportTable("frozenlake/level3", cluster.dir(), "level3.npz"));
  const std::string base = ReadFile(ExportTable("frozenlake/base", cluster.dir(), "base.npz"));
  // Room for one of the two files.
  IT_ASSERT_OK(cluster.StartCoordinator(0, "127.0.0.1:0", {"--upload-quota", std::to_string(level3.size() + 1000)}));

  // Over the file limit: refused on the first piece's claim, before any byte is kept.
  const UploadResult huge = Upload(cluster.stub(), base::Sha256Digest("x"), int64_t{2} << 30, level3, 0, 100, 100);
  EXPECT_EQ(huge.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(huge.status.error_message().find("1073741824"), std::string::npos) << huge.status.error_message();
  // A chunk over 1 MiB.
  const std::string big(size_t{2} << 20, 'x');
  const UploadResult chunky = Upload(cluster.stub(), base::Sha256Digest(big), static_cast<int64_t>(big.size()), big,
                                     0, big.size(), big.size());
  EXPECT_EQ(chunky.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // A malformed digest.
  const UploadResult named = Upload(cluster.stub(), "md5:1234", 10, level3, 0, 10, 10);
  EXPECT_EQ(named.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  // Bytes that do not have the digest they claim, and a valid digest of bytes that are no
  // table: both refused once the last piece is in, and forgotten.
  const std::string wrong_digest = base::Sha256Digest(base);
  const UploadResult liar = Upload(cluster.stub(), wrong_digest, static_cast<int64_t>(level3.size()), level3, 0,
                                   level3.size(), 4096);
  EXPECT_EQ(liar.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(liar.status.error_message().find("digest"), std::string::npos);
  EXPECT_EQ(GetUpload(cluster.stub(), wrong_digest).status().code(), absl::StatusCode::kNotFound);
  const std::string junk = "{\"P\": {\"0\": {\"0\": [[0.5, 0, 0.0, true]]}}, \"isd\": [1], \"max_steps\": 3}";
  const UploadResult bad_table = UploadWhole(cluster.stub(), junk);
  EXPECT_EQ(bad_table.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(bad_table.status.error_message().find("sum to 0.5"), std::string::npos) << bad_table.status.error_message();

  // The quota: the first file fits, the second does not.
  ASSERT_TRUE(UploadWhole(cluster.stub(), level3).status.ok());
  const UploadResult over = UploadWhole(cluster.stub(), base);
  EXPECT_EQ(over.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(over.status.error_message().find("quota"), std::string::npos);

  // A job naming an upload that is not there.
  JobParams job;
  job.env = "frozenlake/level3";
  job.base = "frozenlake/base";
  v1::JobSpec spec = job.ToSpec();
  spec.mutable_env()->set_upload_digest(wrong_digest);
  auto submitted = SubmitJob(cluster.stub(), spec);
  ASSERT_FALSE(submitted.ok());
  EXPECT_EQ(submitted.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(submitted.status().message().find("spec.env.upload_digest"), std::string::npos) << submitted.status();
}

// ListEnvironments carries what `erpo envs --output json` prints: the optima and the shift.
TEST(IntegrationEnvironments, ListingCarriesTheOptimaAndShift) {
  Cluster cluster;
  IT_ASSERT_OK(cluster.StartCoordinator());
  grpc::ClientContext context;
  v1::ListEnvironmentsResponse listing;
  ASSERT_TRUE(cluster.stub().ListEnvironments(&context, v1::ListEnvironmentsRequest(), &listing).ok());
  const CommandResult cli = RunCli({"envs", "--output", "json"}, cluster.dir());
  ASSERT_EQ(cli.exit_code, 0) << cli.err;
  bool seen = false;
  for (const v1::EnvironmentSummary& s : listing.environments()) {
    if (s.name() != "frozenlake/level3") continue;
    seen = true;
    ASSERT_TRUE(s.has_optimal_return());
    ASSERT_TRUE(s.has_base_policy_return());
    EXPECT_NEAR(s.optimal_return(), 383.13, 0.01);
    EXPECT_NEAR(s.base_policy_return(), 34.14, 0.01);
    EXPECT_NEAR(s.shift().mean_tv(), 0.1568, 1e-4);
    EXPECT_EQ(s.base(), "frozenlake/base");
    // The same numbers as the CLI's listing, to the digits it prints.
    EXPECT_NE(cli.out.find(absl::StrCat(s.optimal_return()).substr(0, 6)), std::string::npos);
  }
  EXPECT_TRUE(seen);
}

}  // namespace
}  // namespace erpo::integration
