#include "server/job_store.h"

#include <poll.h>
#include <sqlite3.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::server {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

StoredJob Job(std::string id, std::string spec = R"({"env":"frozenlake/level1"})") {
  StoredJob job;
  job.job_id = std::move(id);
  job.spec = std::move(spec);
  return job;
}

std::string Record(int64_t iteration) { return absl::StrCat("{\"iteration\":", iteration, "}"); }

// A snapshot whose bytes depend on the iteration and include NULs, `size` bytes long.
std::string SnapshotFor(int64_t iteration, size_t size = 4096) {
  std::string bytes(size, '\0');
  std::mt19937_64 rng(static_cast<uint64_t>(iteration) + 1);
  for (size_t i = 0; i < size; ++i) {
    bytes[i] = static_cast<char>(i % 7 == 0 ? 0 : static_cast<unsigned char>(rng()));
  }
  return bytes;
}

std::vector<int64_t> IterationNumbers(const std::vector<StoredIteration>& iterations) {
  std::vector<int64_t> numbers;
  numbers.reserve(iterations.size());
  for (const StoredIteration& it : iterations) numbers.push_back(it.iteration);
  return numbers;
}

// Runs one SQL text on a second, raw connection to the store's file: how the tests look at
// and tamper with the database behind the store's back.
class RawDatabase {
 public:
  explicit RawDatabase(const std::string& path) {
    EXPECT_EQ(sqlite3_open(path.c_str(), &db_), SQLITE_OK) << path;
  }
  ~RawDatabase() { sqlite3_close(db_); }
  RawDatabase(const RawDatabase&) = delete;
  RawDatabase& operator=(const RawDatabase&) = delete;

  void Exec(const std::string& sql) {
    char* error = nullptr;
    EXPECT_EQ(sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
        << sql << ": " << (error != nullptr ? error : "");
    sqlite3_free(error);
  }
  // The first column of the first row as text.
  std::string Query(const std::string& sql) {
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
    std::string value;
    if (stmt != nullptr && sqlite3_step(stmt) == SQLITE_ROW) {
      const unsigned char* text = sqlite3_column_text(stmt, 0);
      if (text != nullptr) value = reinterpret_cast<const char*>(text);
    }
    sqlite3_finalize(stmt);
    return value;
  }

 private:
  sqlite3* db_ = nullptr;
};

class JobStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = (std::filesystem::path(::testing::TempDir()) /
            absl::StrCat("job_store_test_", getpid(), "_", info->name()))
               .string();
    std::filesystem::remove_all(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // Opens the store in dir_ on the fake clock.
  std::unique_ptr<JobStore> OpenStore(int busy_timeout_ms = 5000) {
    JobStoreOptions options;
    options.now_unix_ms = [this] { return now_ms_.load(); };
    options.busy_timeout_ms = busy_timeout_ms;
    auto store = JobStore::Open(dir_, std::move(options));
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? *std::move(store) : nullptr;
  }
  std::string DbPath() const { return (std::filesystem::path(dir_) / "erpo.db").string(); }

  std::string dir_;
  std::atomic<int64_t> now_ms_{1'700'000'000'000};
};

TEST_F(JobStoreTest, JobStateNamesRoundTripAndUnknownNamesAreRejected) {
  for (JobState state : {JobState::kQueued, JobState::kRunning, JobState::kDone, JobState::kFailed,
                         JobState::kCancelled}) {
    auto parsed = ParseJobState(JobStateName(state));
    ASSERT_TRUE(parsed.ok()) << parsed.status();
    EXPECT_EQ(*parsed, state);
  }
  EXPECT_EQ(JobStateName(JobState::kCancelled), "cancelled");
  const auto bad = ParseJobState("Running");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("queued, running"));
}

// Uploads: pieces in order only, survive a reopen, read back whole; complete and delete.
TEST_F(JobStoreTest, UploadPiecesAppendInOrderAndSurviveAReopen) {
  const std::string digest = "sha256:" + std::string(64, 'a');
  {
    auto store = OpenStore();
    ASSERT_NE(store, nullptr);
    EXPECT_EQ(store->GetUpload(digest).status().code(), absl::StatusCode::kNotFound);
    EXPECT_EQ(store->AppendUpload(digest, 10, 3, "abc").code(), absl::StatusCode::kFailedPrecondition);
    ASSERT_TRUE(store->AppendUpload(digest, 10, 0, "0123").ok());
    EXPECT_EQ(store->AppendUpload(digest, 10, 0, "0123").code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_EQ(store->AppendUpload(digest, 11, 4, "45").code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(store->AppendUpload(digest, 10, 4, "4567890").code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(store->CompleteUpload(digest, 1, 1).code(), absl::StatusCode::kFailedPrecondition);
    auto stored = store->UploadedBytes();
    ASSERT_TRUE(stored.ok());
    EXPECT_EQ(*stored, 10);
  }
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  auto partial = store->GetUpload(digest);
  ASSERT_TRUE(partial.ok()) << partial.status();
  EXPECT_EQ(partial->received_bytes, 4);
  EXPECT_FALSE(partial->complete);
  ASSERT_TRUE(store->AppendUpload(digest, 10, 4, "456789").ok());
  EXPECT_EQ(*store->ReadUpload(digest), "0123456789");
  ASSERT_TRUE(store->CompleteUpload(digest, 7, 2).ok());
  auto complete = store->GetUpload(digest);
  ASSERT_TRUE(complete.ok());
  EXPECT_TRUE(complete->complete);
  EXPECT_EQ(complete->states, 7);
  EXPECT_EQ(store->AppendUpload(digest, 10, 10, "").code(), absl::StatusCode::kAlreadyExists);
  ASSERT_TRUE(store->DeleteUpload(digest).ok());
  EXPECT_EQ(store->GetUpload(digest).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(*store->UploadedBytes(), 0);
}

TEST_F(JobStoreTest, CreateGetListRoundTrip) {
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(std::filesystem::exists(DbPath()));
  StoredJob b = Job("b", R"({"spec":"b"})");
  b.state = JobState::kRunning;
  b.message = "resumed";
  b.created_unix_ms = 5;  // ignored: the store stamps its own clock
  ASSERT_TRUE(store->CreateJob(b).ok());
  ASSERT_TRUE(store->CreateJob(Job("a")).ok());  // same created time as b: ordered by id
  now_ms_ += 10;
  ASSERT_TRUE(store->CreateJob(Job("0-later")).ok());  // sorts first by id, last by time

  auto got = store->GetJob("b");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->job_id, "b");
  EXPECT_EQ(got->spec, R"({"spec":"b"})");
  EXPECT_EQ(got->state, JobState::kRunning);
  EXPECT_EQ(got->message, "resumed");
  EXPECT_EQ(got->iterations, 0);
  EXPECT_EQ(got->created_unix_ms, 1'700'000'000'000);
  EXPECT_EQ(got->updated_unix_ms, got->created_unix_ms);

  auto jobs = store->ListJobs();
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->size(), 3u);
  EXPECT_EQ((*jobs)[0].job_id, "a");
  EXPECT_EQ((*jobs)[1].job_id, "b");
  EXPECT_EQ((*jobs)[2].job_id, "0-later");
  EXPECT_EQ((*jobs)[2].created_unix_ms, 1'700'000'000'010);
  EXPECT_EQ((*jobs)[0].state, JobState::kQueued);
  EXPECT_EQ((*jobs)[1].message, "resumed");
}

TEST_F(JobStoreTest, DuplicateIdIsAlreadyExistsAndKeepsTheFirst) {
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateJob(Job("j", "first")).ok());
  const absl::Status again = store->CreateJob(Job("j", "second"));
  EXPECT_EQ(again.code(), absl::StatusCode::kAlreadyExists) << again;
  EXPECT_THAT(again.message(), HasSubstr("'j'"));
  EXPECT_EQ(store->GetJob("j")->spec, "first");
  EXPECT_EQ(store->ListJobs()->size(), 1u);
}

TEST_F(JobStoreTest, CreateRejectsAnEmptyIdAndCommittedIterations) {
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->CreateJob(Job("")).code(), absl::StatusCode::kInvalidArgument);
  StoredJob with_iterations = Job("j");
  with_iterations.iterations = 3;
  EXPECT_EQ(store->CreateJob(with_iterations).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(store->ListJobs()->empty());
}

TEST_F(JobStoreTest, UnknownJobIsNotFoundForEveryCall) {
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateJob(Job("known")).ok());
  EXPECT_EQ(store->SetState("nope", JobState::kDone, "").code(), absl::StatusCode::kNotFound);
  const absl::Status commit = store->CommitIteration("nope", 0, Record(0), "snap");
  EXPECT_EQ(commit.code(), absl::StatusCode::kNotFound) << commit;
  EXPECT_THAT(commit.message(), HasSubstr("nope"));
  EXPECT_EQ(store->GetJob("nope").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->ListIterations("nope", 0).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->LatestSnapshot("nope").status().code(), absl::StatusCode::kNotFound);
  // The failed commit created nothing.
  EXPECT_EQ(store->ListJobs()->size(), 1u);
  // A known job without iterations is not an error.
  EXPECT_TRUE(store->ListIterations("known", 0)->empty());
  EXPECT_EQ(*store->LatestSnapshot("known"), std::nullopt);
}

TEST_F(JobStoreTest, SetStateRecordsTransitionsMessagesAndMovesUpdatedTime) {
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  ASSERT_TRUE(store->CreateJob(Job("other")).ok());
  const int64_t created = store->GetJob("j")->created_unix_ms;

  now_ms_ += 250;
  ASSERT_TRUE(store->SetState("j", JobState::kRunning, "").ok());
  auto job = store->GetJob("j");
  EXPECT_EQ(job->state, JobState::kRunning);
  EXPECT_EQ(job->updated_unix_ms, created + 250);
  EXPECT_EQ(job->created_unix_ms, created);

  now_ms_ += 250;
  ASSERT_TRUE(store->SetState("j", JobState::kFailed, "worker stream broke: unavailable").ok());
  job = store->GetJob("j");
  EXPECT_EQ(job->state, JobState::kFailed);
  EXPECT_EQ(job->message, "worker stream broke: unavailable");
  EXPECT_EQ(job->updated_unix_ms, created + 500);

  // The store does not police transitions; the coordinator does.
  ASSERT_TRUE(store->SetState("j", JobState::kCancelled, "cancelled by client").ok());
  EXPECT_EQ(store->GetJob("j")->state, JobState::kCancelled);
  EXPECT_EQ(store->GetJob("j")->message, "cancelled by client");
  // The other job is untouched.
  EXPECT_EQ(store->GetJob("other")->state, JobState::kQueued);
  EXPECT_EQ(store->GetJob("other")->updated_unix_ms, created);
}

TEST_F(JobStoreTest, CommitIterationAppendsInOrderAndReplacesTheSnapshot) {
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  const int64_t created = store->GetJob("j")->created_unix_ms;
  for (int64_t i = 0; i < 5; ++i) {
    now_ms_ += 1;
    ASSERT_TRUE(store->CommitIteration("j", i, Record(i), SnapshotFor(i)).ok()) << i;
    auto latest = store->LatestSnapshot("j");
    ASSERT_TRUE(latest.ok()) << latest.status();
    ASSERT_TRUE(latest->has_value());
    EXPECT_EQ(**latest, SnapshotFor(i)) << "snapshot after iteration " << i;
  }
  auto job = store->GetJob("j");
  EXPECT_EQ(job->iterations, 5);
  EXPECT_EQ(job->updated_unix_ms, created + 5);

  // Skipping ahead, or a negative number, changes nothing.
  const absl::Status ahead = store->CommitIteration("j", 7, Record(7), "x");
  EXPECT_EQ(ahead.code(), absl::StatusCode::kFailedPrecondition) << ahead;
  EXPECT_THAT(ahead.message(), HasSubstr("next is 5"));
  EXPECT_EQ(store->CommitIteration("j", -1, Record(0), "x").code(),
            absl::StatusCode::kInvalidArgument);
  // A duplicate of the last iteration, or a replay of an older one, is ALREADY_EXISTS.
  EXPECT_EQ(store->CommitIteration("j", 4, "changed", "x").code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(store->CommitIteration("j", 0, "changed", "x").code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(store->GetJob("j")->iterations, 5);
  EXPECT_EQ(**store->LatestSnapshot("j"), SnapshotFor(4));

  auto all = store->ListIterations("j", 0);
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_THAT(IterationNumbers(*all), ElementsAre(0, 1, 2, 3, 4));
  EXPECT_EQ((*all)[0].record, Record(0));  // not "changed"
  EXPECT_EQ((*all)[4].record, Record(4));
  auto suffix = store->ListIterations("j", 3);
  ASSERT_TRUE(suffix.ok()) << suffix.status();
  EXPECT_THAT(IterationNumbers(*suffix), ElementsAre(3, 4));
  EXPECT_EQ((*suffix)[0].record, Record(3));
  EXPECT_TRUE(store->ListIterations("j", 5)->empty());
  EXPECT_EQ(store->ListIterations("j", -1).status().code(), absl::StatusCode::kInvalidArgument);

  // An empty snapshot is a snapshot, not "none yet".
  ASSERT_TRUE(store->CommitIteration("j", 5, "", "").ok());
  auto empty = store->LatestSnapshot("j");
  ASSERT_TRUE(empty.ok() && empty->has_value());
  EXPECT_EQ(**empty, "");
  EXPECT_EQ(store->ListIterations("j", 5)->at(0).record, "");
}

// A commit without a snapshot keeps the previous one (a job replays from it after a restart).
TEST_F(JobStoreTest, CommitWithoutASnapshotKeepsThePreviousOne) {
  auto store = OpenStore();
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  ASSERT_TRUE(store->CommitIteration("j", 0, Record(0), std::nullopt).ok());
  EXPECT_FALSE(store->LatestSnapshot("j")->has_value());
  ASSERT_TRUE(store->CommitIteration("j", 1, Record(1), "one").ok());
  ASSERT_TRUE(store->CommitIteration("j", 2, Record(2), std::nullopt).ok());
  EXPECT_EQ(store->LatestSnapshot("j")->value(), "one");
  EXPECT_EQ(store->GetJob("j")->iterations, 3);
}

TEST_F(JobStoreTest, SaveSnapshotReplacesItOnlyAtTheCommittedCount) {
  auto store = OpenStore();
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  EXPECT_TRUE(store->SaveSnapshot("j", 0, "nothing yet").ok());  // nothing to save
  EXPECT_FALSE(store->LatestSnapshot("j")->has_value());
  ASSERT_TRUE(store->CommitIteration("j", 0, Record(0), "zero").ok());
  ASSERT_TRUE(store->CommitIteration("j", 1, Record(1), std::nullopt).ok());
  const absl::Status behind = store->SaveSnapshot("j", 1, "stale");
  EXPECT_EQ(behind.code(), absl::StatusCode::kFailedPrecondition) << behind;
  EXPECT_THAT(behind.message(), HasSubstr("2 iterations committed"));
  EXPECT_EQ(store->SaveSnapshot("j", 3, "ahead").code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(store->LatestSnapshot("j")->value(), "zero");  // the failed saves changed nothing
  ASSERT_TRUE(store->SaveSnapshot("j", 2, "two").ok());
  EXPECT_EQ(store->LatestSnapshot("j")->value(), "two");
  EXPECT_EQ(store->GetJob("j")->iterations, 2);
  EXPECT_EQ(store->SaveSnapshot("nope", 0, "x").code(), absl::StatusCode::kNotFound);
}

// The tables of a 3 x 2 result whose doubles depend on `seed`, as bytes.
std::string ResultTable(double seed) {
  std::vector<double> values(6);
  for (size_t i = 0; i < values.size(); ++i) values[i] = seed + 0.125 * static_cast<double>(i);
  return std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(double));
}

TEST_F(JobStoreTest, EndJobStoresTheResultWithTheStateAndDropsTheSnapshot) {
  auto store = OpenStore();
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  ASSERT_TRUE(store->CreateJob(Job("other")).ok());
  ASSERT_TRUE(store->CommitIteration("j", 0, Record(0), "snap").ok());
  ASSERT_TRUE(store->CommitIteration("other", 0, Record(0), "other's snap").ok());
  const auto no_read = [](const StoredResult&) { ADD_FAILURE() << "read a result that is not there"; };
  EXPECT_FALSE(*store->ReadResult("j", true, no_read));  // still running: none

  const std::string pi_old = ResultTable(1.0), pi_new = ResultTable(2.0);
  StoredResult result{/*iterations=*/1, /*states=*/3, /*actions=*/2, /*w=*/0.375, pi_old, pi_new};
  ASSERT_TRUE(store->EndJob("j", JobState::kDone, "converged", result).ok());
  const StoredJob ended = *store->GetJob("j");
  EXPECT_EQ(ended.state, JobState::kDone);
  EXPECT_EQ(ended.message, "converged");
  EXPECT_FALSE(store->LatestSnapshot("j")->has_value());
  EXPECT_EQ(store->LatestSnapshot("other")->value(), "other's snap");  // another job's is kept

  int reads = 0;
  ASSERT_TRUE(*store->ReadResult("j", /*with_pi_old=*/true, [&](const StoredResult& r) {
    ++reads;
    EXPECT_EQ(r.iterations, 1);
    EXPECT_EQ(r.states, 3);
    EXPECT_EQ(r.actions, 2);
    EXPECT_EQ(r.w, 0.375);
    EXPECT_EQ(r.pi_old, pi_old);
    EXPECT_EQ(r.pi_new, pi_new);
  }));
  ASSERT_TRUE(*store->ReadResult("j", /*with_pi_old=*/false, [&](const StoredResult& r) {
    ++reads;
    EXPECT_TRUE(r.pi_old.empty());
    EXPECT_EQ(r.pi_new, pi_new);
  }));
  EXPECT_EQ(reads, 2);
  EXPECT_FALSE(*store->ReadResult("other", true, no_read));
  EXPECT_EQ(store->ReadResult("nope", true, no_read).status().code(), absl::StatusCode::kNotFound);

  // Ending again (a cancel racing the end, say) replaces the result.
  const std::string later = ResultTable(3.0);
  result.pi_new = later;
  ASSERT_TRUE(store->EndJob("j", JobState::kCancelled, "cancelled", result).ok());
  ASSERT_TRUE(*store->ReadResult("j", false, [&](const StoredResult& r) { EXPECT_EQ(r.pi_new, later); }));
  EXPECT_EQ(store->GetJob("j")->state, JobState::kCancelled);
}

TEST_F(JobStoreTest, EndJobRefusesAResultOfAnotherIterationOrShapeAndChangesNothing) {
  auto store = OpenStore();
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  ASSERT_TRUE(store->CommitIteration("j", 0, Record(0), "snap").ok());
  const std::string table = ResultTable(1.0);
  StoredResult behind{/*iterations=*/0, 3, 2, 0.5, table, table};
  const absl::Status stale = store->EndJob("j", JobState::kDone, "x", behind);
  EXPECT_EQ(stale.code(), absl::StatusCode::kFailedPrecondition) << stale;
  EXPECT_THAT(stale.message(), HasSubstr("1 iterations committed; the result is of 0"));
  StoredResult misshapen{/*iterations=*/1, 2, 2, 0.5, table, table};
  const absl::Status shape = store->EndJob("j", JobState::kDone, "x", misshapen);
  EXPECT_EQ(shape.code(), absl::StatusCode::kInvalidArgument) << shape;
  EXPECT_THAT(shape.message(), HasSubstr("2 x 2 needs two tables of 32 bytes; got 48 and 48"));
  StoredResult unknown{/*iterations=*/0, 3, 2, 0.5, table, table};
  EXPECT_EQ(store->EndJob("nope", JobState::kDone, "x", unknown).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->GetJob("j")->state, JobState::kQueued);
  EXPECT_EQ(store->LatestSnapshot("j")->value(), "snap");
  EXPECT_FALSE(*store->ReadResult("j", true, [](const StoredResult&) {}));
}

TEST_F(JobStoreTest, AResultWhoseTablesAreNotOfItsShapeIsDataLoss) {
  auto store = OpenStore();
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  const std::string table = ResultTable(1.0);
  ASSERT_TRUE(store->EndJob("j", JobState::kDone, "x", StoredResult{0, 3, 2, 0.5, table, table}).ok());
  RawDatabase(DbPath()).Exec("UPDATE results SET pi_new = X'0011' WHERE job_id = 'j'");
  const auto read = store->ReadResult("j", true, [](const StoredResult&) { ADD_FAILURE() << "read a torn result"; });
  EXPECT_EQ(read.status().code(), absl::StatusCode::kDataLoss) << read.status();
  EXPECT_THAT(read.status().message(), HasSubstr("48 and 2 bytes, not 48 (3 x 2)"));
}

TEST_F(JobStoreTest, ThirtyTwoMegabyteSnapshotRoundTripsByteForByte) {
  constexpr size_t kSize = size_t{32} << 20;
  std::string big(kSize, '\0');
  std::mt19937_64 rng(42);
  for (size_t i = 0; i + 8 <= kSize; i += 8) {
    const uint64_t word = rng();
    for (size_t b = 0; b < 8; ++b) big[i + b] = static_cast<char>((word >> (8 * b)) & 0xff);
  }
  {
    auto store = OpenStore();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->CreateJob(Job("big")).ok());
    ASSERT_TRUE(store->CommitIteration("big", 0, Record(0), big).ok());
    auto latest = store->LatestSnapshot("big");
    ASSERT_TRUE(latest.ok()) << latest.status();
    ASSERT_TRUE(latest->has_value());
    ASSERT_EQ((*latest)->size(), kSize);
    EXPECT_TRUE(**latest == big);  // not EXPECT_EQ: a failure would print 32 MB
  }
  // And from the file after a reopen, with a second snapshot replacing it.
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  auto latest = store->LatestSnapshot("big");
  ASSERT_TRUE(latest.ok() && latest->has_value());
  EXPECT_TRUE(**latest == big);
  ASSERT_TRUE(store->CommitIteration("big", 1, Record(1), "small").ok());
  EXPECT_EQ(**store->LatestSnapshot("big"), "small");
}

TEST_F(JobStoreTest, ReopeningTheDirectoryKeepsEverything) {
  {
    auto store = OpenStore();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->CreateJob(Job("a", "spec-a")).ok());
    ASSERT_TRUE(store->CreateJob(Job("b", "spec-b")).ok());
    for (int64_t i = 0; i < 3; ++i) {
      ASSERT_TRUE(store->CommitIteration("a", i, Record(i), SnapshotFor(i)).ok());
    }
    now_ms_ += 7;
    ASSERT_TRUE(store->SetState("b", JobState::kDone, "converged").ok());
  }
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  auto jobs = store->ListJobs();
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->size(), 2u);
  EXPECT_EQ((*jobs)[0].job_id, "a");
  EXPECT_EQ((*jobs)[0].spec, "spec-a");
  EXPECT_EQ((*jobs)[0].iterations, 3);
  EXPECT_EQ((*jobs)[1].state, JobState::kDone);
  EXPECT_EQ((*jobs)[1].message, "converged");
  EXPECT_EQ((*jobs)[1].updated_unix_ms, (*jobs)[1].created_unix_ms + 7);
  EXPECT_THAT(IterationNumbers(*store->ListIterations("a", 0)), ElementsAre(0, 1, 2));
  EXPECT_EQ(**store->LatestSnapshot("a"), SnapshotFor(2));
  // A commit replayed after the restart is detected; the next one continues the job.
  EXPECT_EQ(store->CommitIteration("a", 2, Record(2), "again").code(),
            absl::StatusCode::kAlreadyExists);
  ASSERT_TRUE(store->CommitIteration("a", 3, Record(3), SnapshotFor(3)).ok());
  EXPECT_EQ(store->GetJob("a")->iterations, 4);
}

TEST_F(JobStoreTest, OpensInWalModeAtTheCurrentSchemaVersion) {
  ASSERT_NE(OpenStore(), nullptr);
  RawDatabase raw(DbPath());
  EXPECT_EQ(raw.Query("PRAGMA journal_mode"), "wal");  // persistent in the file
  EXPECT_EQ(raw.Query("PRAGMA user_version"), "5");
}

// A database written by a version-1 coordinator (no summaries) opens, keeps its jobs and
// iterations, and takes summaries from then on.
TEST_F(JobStoreTest, VersionOneDatabaseIsMigratedAndKeepsItsJobs) {
  std::filesystem::create_directories(dir_);
  {
    RawDatabase raw(DbPath());
    raw.Exec(R"sql(
      PRAGMA journal_mode = WAL;
      CREATE TABLE jobs (
        job_id TEXT PRIMARY KEY NOT NULL, spec TEXT NOT NULL,
        state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done', 'failed', 'cancelled')),
        message TEXT NOT NULL, iterations INTEGER NOT NULL CHECK (iterations >= 0),
        created_unix_ms INTEGER NOT NULL, updated_unix_ms INTEGER NOT NULL) STRICT;
      CREATE TABLE iterations (
        job_id TEXT NOT NULL REFERENCES jobs (job_id),
        iteration INTEGER NOT NULL CHECK (iteration >= 0), record TEXT NOT NULL,
        PRIMARY KEY (job_id, iteration)) STRICT;
      CREATE TABLE snapshots (
        job_id TEXT PRIMARY KEY NOT NULL REFERENCES jobs (job_id),
        iteration INTEGER NOT NULL, data BLOB NOT NULL) STRICT;
      INSERT INTO jobs VALUES ('old', '{"v":1}', 'done', 'converged', 2, 5, 6);
      INSERT INTO iterations VALUES ('old', 0, 'r0'), ('old', 1, 'r1');
      PRAGMA user_version = 1;
    )sql");
  }
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  RawDatabase migrated(DbPath());
  EXPECT_EQ(migrated.Query("PRAGMA user_version"), "5");
  // Version 4: the spec moved out of the row every commit rewrites.
  EXPECT_EQ(migrated.Query("SELECT COUNT(*) FROM pragma_table_info('jobs') WHERE name = 'spec'"), "0");
  EXPECT_EQ(migrated.Query("SELECT spec FROM job_specs WHERE job_id = 'old'"), "{\"v\":1}");
  // Version 5: results, none for the jobs ended before it (GetPolicy rebuilds those).
  EXPECT_EQ(migrated.Query("SELECT COUNT(*) FROM results"), "0");
  auto old = store->GetJob("old");
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_EQ(old->spec, "{\"v\":1}");
  EXPECT_EQ(old->state, JobState::kDone);
  EXPECT_EQ(old->iterations, 2);
  EXPECT_EQ(old->summary, "");
  EXPECT_EQ(old->last_record, "r1");
  ASSERT_TRUE(store->SetSummary("old", "now summarised").ok());
  EXPECT_EQ(store->GetJob("old")->summary, "now summarised");
  EXPECT_EQ(store->SetSummary("nope", "x").code(), absl::StatusCode::kNotFound);
}

TEST_F(JobStoreTest, SummaryAndLastRecordComeWithTheJobAndTheSpecOnlyWhenAsked) {
  auto store = OpenStore();
  StoredJob a = Job("a", "a large spec");
  a.summary = "a's summary";
  ASSERT_TRUE(store->CreateJob(a).ok());
  ASSERT_TRUE(store->CreateJob(Job("b")).ok());
  EXPECT_EQ(store->GetJob("a")->last_record, "");  // no iteration yet
  ASSERT_TRUE(store->CommitIteration("a", 0, Record(0), std::nullopt).ok());
  ASSERT_TRUE(store->CommitIteration("a", 1, Record(1), std::nullopt).ok());
  const StoredJob full = *store->GetJob("a");
  EXPECT_EQ(full.spec, "a large spec");
  EXPECT_EQ(full.summary, "a's summary");
  EXPECT_EQ(full.last_record, Record(1));
  EXPECT_EQ(store->GetJob("a", /*with_spec=*/false)->spec, "");
  const std::vector<StoredJob> listed = *store->ListJobs(/*with_specs=*/false);
  ASSERT_EQ(listed.size(), 2u);
  EXPECT_EQ(listed[0].job_id, "a");
  EXPECT_EQ(listed[0].spec, "");
  EXPECT_EQ(listed[0].summary, "a's summary");
  EXPECT_EQ(listed[0].last_record, Record(1));
  EXPECT_EQ(listed[1].last_record, "");
  EXPECT_EQ((*store->ListJobs())[0].spec, "a large spec");
}

TEST_F(JobStoreTest, NewerSchemaVersionIsRefused) {
  ASSERT_NE(OpenStore(), nullptr);
  RawDatabase(DbPath()).Exec("PRAGMA user_version = 6");
  auto store = JobStore::Open(dir_);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr("schema version 6, newer"));
}

TEST_F(JobStoreTest, StateDirUnderARegularFileIsAClearError) {
  std::filesystem::create_directories(dir_);
  const std::string file = (std::filesystem::path(dir_) / "plain-file").string();
  std::ofstream(file) << "not a directory\n";
  const std::string under_file = file + "/state";
  auto store = JobStore::Open(under_file);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr(under_file));
  EXPECT_THAT(store.status().message(), HasSubstr("cannot create state directory"));

  auto on_file = JobStore::Open(file);
  ASSERT_FALSE(on_file.ok());
  EXPECT_EQ(on_file.status().code(), absl::StatusCode::kFailedPrecondition) << on_file.status();
  EXPECT_THAT(on_file.status().message(), HasSubstr(file));

  EXPECT_EQ(JobStore::Open("").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(JobStoreTest, FileThatIsNotADatabaseIsDataLoss) {
  std::filesystem::create_directories(dir_);
  std::ofstream(DbPath()) << std::string(8192, 'x');
  auto store = JobStore::Open(dir_);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kDataLoss) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr("not a database"));
  EXPECT_THAT(store.status().message(), HasSubstr(DbPath()));
}

// A write that fails half-way through CommitIteration (here: a trigger planted on the
// snapshots table, after the iteration row is inserted) leaves no trace.
TEST_F(JobStoreTest, CommitIterationIsAtomicWhenAWriteFailsHalfWay) {
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  RawDatabase raw(DbPath());
  raw.Exec(
      "CREATE TRIGGER fail_snapshot BEFORE INSERT ON snapshots "
      "BEGIN SELECT RAISE(ABORT, 'injected failure'); END");
  const absl::Status failed = store->CommitIteration("j", 0, Record(0), "snap");
  ASSERT_FALSE(failed.ok());
  EXPECT_THAT(failed.message(), HasSubstr("CommitIteration: write snapshot"));
  EXPECT_THAT(failed.message(), HasSubstr("injected failure"));
  EXPECT_EQ(store->GetJob("j")->iterations, 0);
  EXPECT_TRUE(store->ListIterations("j", 0)->empty());
  EXPECT_EQ(*store->LatestSnapshot("j"), std::nullopt);

  raw.Exec("DROP TRIGGER fail_snapshot");
  ASSERT_TRUE(store->CommitIteration("j", 0, Record(0), "snap").ok());
  EXPECT_EQ(store->GetJob("j")->iterations, 1);
}

// Another connection holding the write lock (a second process on the same state directory)
// makes writes fail with UNAVAILABLE after busy_timeout, while reads go on (WAL).
TEST_F(JobStoreTest, WriteLockHeldElsewhereIsUnavailableThenRecovers) {
  auto store = OpenStore(/*busy_timeout_ms=*/50);
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateJob(Job("j")).ok());
  RawDatabase raw(DbPath());
  raw.Exec("BEGIN IMMEDIATE");
  const absl::Status commit = store->CommitIteration("j", 0, Record(0), "snap");
  EXPECT_EQ(commit.code(), absl::StatusCode::kUnavailable) << commit;
  EXPECT_THAT(commit.message(), HasSubstr("CommitIteration"));
  EXPECT_THAT(commit.message(), HasSubstr("locked"));
  EXPECT_EQ(store->SetState("j", JobState::kRunning, "").code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(store->CreateJob(Job("k")).code(), absl::StatusCode::kUnavailable);
  auto job = store->GetJob("j");
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->state, JobState::kQueued);

  raw.Exec("ROLLBACK");
  ASSERT_TRUE(store->CommitIteration("j", 0, Record(0), "snap").ok());
  ASSERT_TRUE(store->SetState("j", JobState::kRunning, "").ok());
  EXPECT_EQ(store->GetJob("j")->iterations, 1);
}

// The child commits iterations as fast as it can and reports each acknowledged one on a pipe;
// the parent SIGKILLs it mid-way and checks that every acknowledged iteration is in the file.
[[noreturn]] void CommitUntilKilled(const std::string& dir, int ack_fd) {
  alarm(30);  // if the parent dies without killing us
  auto store = JobStore::Open(dir);
  if (!store.ok()) {
    const std::string line = absl::StrCat("E ", store.status().ToString(), "\n");
    (void)!write(ack_fd, line.data(), line.size());
    _exit(2);
  }
  for (int64_t i = 0; i < 1'000'000; ++i) {
    const absl::Status status = (*store)->CommitIteration("crash", i, Record(i), SnapshotFor(i));
    const std::string line =
        status.ok() ? absl::StrCat(i, "\n") : absl::StrCat("E ", status.ToString(), "\n");
    if (write(ack_fd, line.data(), line.size()) != static_cast<ssize_t>(line.size())) _exit(3);
    if (!status.ok()) _exit(2);
  }
  _exit(0);
}

TEST_F(JobStoreTest, AcknowledgedCommitsSurviveSigkill) {
  constexpr int64_t kKillAfterAcks = 25;
  {
    auto store = OpenStore();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->CreateJob(Job("crash")).ok());
  }  // closed: no SQLite connection crosses the fork
  std::array<int, 2> fds{};
  ASSERT_EQ(pipe(fds.data()), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0) << "fork: " << errno;
  if (pid == 0) {
    close(fds[0]);
    CommitUntilKilled(dir_, fds[1]);
  }
  close(fds[1]);
  // Kill and reap the child on every way out of this test.
  bool reaped = false;
  int wait_status = 0;
  auto reap = [&] {
    if (reaped) return;
    kill(pid, SIGKILL);
    waitpid(pid, &wait_status, 0);
    reaped = true;
  };
  struct Cleanup {
    std::function<void()> f;
    ~Cleanup() { f(); }
  } cleanup{[&] {
    reap();
    close(fds[0]);
  }};

  int64_t acked = 0;  // acknowledged iterations: 0 .. acked - 1
  std::string pending;
  std::array<char, 4096> buffer{};
  while (true) {
    pollfd pfd{fds[0], POLLIN, 0};
    ASSERT_GT(poll(&pfd, 1, 10'000), 0) << "child silent for 10 s";
    const ssize_t n = read(fds[0], buffer.data(), buffer.size());
    ASSERT_GE(n, 0);
    if (n == 0) break;  // EOF: the child is dead and everything it wrote is read
    pending.append(buffer.data(), static_cast<size_t>(n));
    size_t eol;
    while ((eol = pending.find('\n')) != std::string::npos) {
      const std::string line = pending.substr(0, eol);
      pending.erase(0, eol + 1);
      int64_t iteration = -1;
      ASSERT_TRUE(absl::SimpleAtoi(line, &iteration)) << "child: " << line;
      ASSERT_EQ(iteration, acked);
      ++acked;
    }
    if (acked >= kKillAfterAcks) reap();  // mid-way: the child is in its next commit
  }
  reap();
  ASSERT_TRUE(WIFSIGNALED(wait_status)) << "child exited with " << wait_status;
  EXPECT_EQ(WTERMSIG(wait_status), SIGKILL);
  ASSERT_GE(acked, kKillAfterAcks);

  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  auto job = store->GetJob("crash");
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_GE(job->iterations, acked);  // the commit in flight at the kill may have landed too
  auto iterations = store->ListIterations("crash", 0);
  ASSERT_TRUE(iterations.ok()) << iterations.status();
  ASSERT_EQ(static_cast<int64_t>(iterations->size()), job->iterations);
  for (int64_t i = 0; i < job->iterations; ++i) {
    EXPECT_EQ((*iterations)[static_cast<size_t>(i)].iteration, i);
    EXPECT_EQ((*iterations)[static_cast<size_t>(i)].record, Record(i));
  }
  auto latest = store->LatestSnapshot("crash");
  ASSERT_TRUE(latest.ok() && latest->has_value());
  EXPECT_TRUE(**latest == SnapshotFor(job->iterations - 1));
  RawDatabase raw(DbPath());
  EXPECT_EQ(raw.Query("PRAGMA integrity_check"), "ok");
  // The job carries on from where it stopped.
  EXPECT_TRUE(store->CommitIteration("crash", job->iterations, Record(0), "next").ok());
}

TEST_F(JobStoreTest, ConcurrentUseFromFourThreadsOnDifferentJobs) {
  constexpr int kThreads = 4;
  constexpr int64_t kCommits = 15;
  auto store = OpenStore();
  ASSERT_NE(store, nullptr);
  std::vector<absl::Status> results(kThreads);
  std::vector<std::thread> threads;
  threads.reserve(kThreads);
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&store, &results, t] {
      const std::string id = absl::StrCat("job-", t);
      absl::Status& result = results[static_cast<size_t>(t)];
      result = store->CreateJob(Job(id));
      if (result.ok()) result = store->SetState(id, JobState::kRunning, "");
      for (int64_t i = 0; result.ok() && i < kCommits; ++i) {
        result = store->CommitIteration(id, i, Record(i), SnapshotFor(i * kThreads + t));
        if (!result.ok()) break;
        auto job = store->GetJob(id);
        if (!job.ok()) {
          result = job.status();
        } else if (job->iterations != i + 1) {
          result = absl::InternalError(absl::StrCat(id, " has ", job->iterations));
        } else {
          result = store->ListJobs().status();
        }
      }
      if (result.ok()) result = store->SetState(id, JobState::kDone, absl::StrCat("t", t));
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_TRUE(results[static_cast<size_t>(t)].ok())
        << t << ": " << results[static_cast<size_t>(t)];
  }
  auto jobs = store->ListJobs();
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->size(), static_cast<size_t>(kThreads));
  for (int t = 0; t < kThreads; ++t) {
    const std::string id = absl::StrCat("job-", t);
    auto job = store->GetJob(id);
    ASSERT_TRUE(job.ok()) << job.status();
    EXPECT_EQ(job->iterations, kCommits);
    EXPECT_EQ(job->state, JobState::kDone);
    EXPECT_EQ(job->message, absl::StrCat("t", t));
    EXPECT_EQ(store->ListIterations(id, 0)->size(), static_cast<size_t>(kCommits));
    EXPECT_TRUE(**store->LatestSnapshot(id) == SnapshotFor((kCommits - 1) * kThreads + t));
  }
}

// Several iterations in one transaction: all written, the last snapshot given kept; a batch that
// does not follow the committed ones, or skips, changes nothing.
TEST_F(JobStoreTest, CommitIterationsWritesConsecutiveIterationsAllOrNothing) {
  auto store = OpenStore();
  ASSERT_TRUE(store->CreateJob(Job("a")).ok());
  ASSERT_TRUE(store->CommitIteration("a", 0, Record(0), SnapshotFor(0)).ok());
  const std::string r1 = Record(1), r2 = Record(2), r3 = Record(3), s2 = SnapshotFor(2);
  ASSERT_TRUE(store->CommitIterations("a", {{1, r1, std::nullopt}, {2, r2, s2}, {3, r3, std::nullopt}}).ok());
  EXPECT_EQ(store->GetJob("a")->iterations, 4);
  EXPECT_THAT(IterationNumbers(*store->ListIterations("a", 0)), ElementsAre(0, 1, 2, 3));
  EXPECT_EQ(**store->LatestSnapshot("a"), s2);  // the newest given, of iteration 2
  EXPECT_EQ(store->GetJob("a")->last_record, r3);

  const std::string r4 = Record(4), r6 = Record(6);
  EXPECT_EQ(store->CommitIterations("a", {{4, r4, std::nullopt}, {6, r6, std::nullopt}}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store->CommitIterations("a", {{3, r3, std::nullopt}, {4, r4, std::nullopt}}).code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(store->CommitIterations("a", {{5, Record(5), std::nullopt}}).code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(store->GetJob("a")->iterations, 4);
  EXPECT_THAT(IterationNumbers(*store->ListIterations("a", 0)), ElementsAre(0, 1, 2, 3));
}

}  // namespace
}  // namespace erpo::server
