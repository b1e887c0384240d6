#include "server/job_store.h"

#include <sqlite3.h>

#include <array>
#include <filesystem>
#include <system_error>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/types/span.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "base/status_macros.h"

namespace erpo::server {
namespace {

// The schema this binary writes, in PRAGMA user_version. A database at an older version is
// migrated on Open by running kMigrations[v] for each v from its version up; one at a newer
// version (written by a newer coordinator) is refused rather than misread.
constexpr int kSchemaVersion = 5;

// kMigrations[v] takes the schema from version v to v + 1.
//
// Version 1. Snapshots live in their own table so that a state change or a listing never
// rewrites or reads a row of tens of MB. The CHECK on `state` mirrors JobStateName: a new state
// needs a migration. STRICT tables (SQLite >= 3.37) refuse values of the wrong type.
//
// Version 2. jobs.summary: what a listing shows of a job that the coordinator no longer holds
// in memory (written with the job; empty for jobs of version 1).
//
// Version 3. Uploaded table environments (UploadEnvironment): one row each, and their bytes in
// pieces as received (an upload resumes after a restart from received_bytes; pieces also keep
// every blob under SQLite's 1e9-byte limit).
//
// Version 4. Specs in a table of their own: every commit updates the job's row, and SQLite
// rewrites a row whole, so a spec carrying a 16 MB base policy was read and written again with
// every iteration (30% of the coordinator's time an iteration on 10^6 states).
//
// Version 5. An ended job's result: pi_old, pi_new and the weight as last committed, so that a
// job no longer in memory is answered for by reading two tables rather than by rebuilding it
// from its spec (its environments and optima: 35 s at 10^7 states). The job's snapshot is
// deleted when its result is written, since an ended job never resumes.
constexpr std::array<const char*, kSchemaVersion> kMigrations = {
    R"sql(
CREATE TABLE jobs (
  job_id TEXT PRIMARY KEY NOT NULL,
  spec TEXT NOT NULL,
  state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done', 'failed', 'cancelled')),
  message TEXT NOT NULL,
  iterations INTEGER NOT NULL CHECK (iterations >= 0),
  created_unix_ms INTEGER NOT NULL,
  updated_unix_ms INTEGER NOT NULL
) STRICT;
CREATE TABLE iterations (
  job_id TEXT NOT NULL REFERENCES jobs (job_id),
  iteration INTEGER NOT NULL CHECK (iteration >= 0),
  record TEXT NOT NULL,
  PRIMARY KEY (job_id, iteration)
) STRICT;
CREATE TABLE snapshots (
  job_id TEXT PRIMARY KEY NOT NULL REFERENCES jobs (job_id),
  iteration INTEGER NOT NULL,
  data BLOB NOT NULL
) STRICT;
)sql",
    R"sql(
ALTER TABLE jobs ADD COLUMN summary TEXT NOT NULL DEFAULT '';
)sql",
    R"sql(
CREATE TABLE uploads (
  digest TEXT PRIMARY KEY NOT NULL,
  total_bytes INTEGER NOT NULL CHECK (total_bytes >= 0),
  received_bytes INTEGER NOT NULL CHECK (received_bytes >= 0 AND received_bytes <= total_bytes),
  complete INTEGER NOT NULL CHECK (complete IN (0, 1)),
  states INTEGER NOT NULL,
  actions INTEGER NOT NULL,
  created_unix_ms INTEGER NOT NULL
) STRICT;
CREATE TABLE upload_pieces (
  digest TEXT NOT NULL REFERENCES uploads (digest),
  offset INTEGER NOT NULL CHECK (offset >= 0),
  data BLOB NOT NULL,
  PRIMARY KEY (digest, offset)
) STRICT;
)sql",
    R"sql(
CREATE TABLE job_specs (
  job_id TEXT PRIMARY KEY NOT NULL REFERENCES jobs (job_id),
  spec TEXT NOT NULL
) STRICT;
INSERT INTO job_specs (job_id, spec) SELECT job_id, spec FROM jobs;
ALTER TABLE jobs DROP COLUMN spec;
)sql",
    R"sql(
CREATE TABLE results (
  job_id TEXT PRIMARY KEY NOT NULL REFERENCES jobs (job_id),
  iterations INTEGER NOT NULL CHECK (iterations >= 0),
  states INTEGER NOT NULL CHECK (states > 0),
  actions INTEGER NOT NULL CHECK (actions > 0),
  w REAL NOT NULL,
  pi_old BLOB NOT NULL,
  pi_new BLOB NOT NULL
) STRICT;
)sql",
};

// After a checkpoint SQLite truncates the WAL back to this size. One commit of a large
// snapshot grows the WAL by the snapshot's size; without a limit the file stays that big.
constexpr int64_t kJournalSizeLimitBytes = int64_t{64} << 20;

// SQLITE_STATIC is `((sqlite3_destructor_type)0)`, an old-style cast; this is the same null
// destructor. It tells SQLite not to copy a bound buffer: every Statement is stepped and
// finalised while the caller's arguments are alive.
constexpr sqlite3_destructor_type kBufferOutlivesStatement = nullptr;

// Maps an extended result code (the connection has them on) to a status code.
absl::StatusCode CodeForSqlite(int rc) {
  switch (rc & 0xff) {  // the primary result code
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_IOERR:
    case SQLITE_PROTOCOL:
      return absl::StatusCode::kUnavailable;
    case SQLITE_FULL:
    case SQLITE_NOMEM:
      return absl::StatusCode::kResourceExhausted;
    case SQLITE_TOOBIG:
    case SQLITE_RANGE:
      return absl::StatusCode::kInvalidArgument;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::StatusCode::kDataLoss;
    case SQLITE_CANTOPEN:
    case SQLITE_PERM:
    case SQLITE_READONLY:
    case SQLITE_AUTH:
      return absl::StatusCode::kFailedPrecondition;
    case SQLITE_CONSTRAINT:  // a duplicate key, or a value the schema's rules refuse
      return rc == SQLITE_CONSTRAINT_PRIMARYKEY || rc == SQLITE_CONSTRAINT_UNIQUE
                 ? absl::StatusCode::kAlreadyExists
                 : absl::StatusCode::kInvalidArgument;
    default:
      return absl::StatusCode::kInternal;
  }
}

// "JobStore <op>: <sqlite message> (sqlite code <rc>)". `db` may be null (no connection).
absl::Status SqliteError(sqlite3* db, int rc, absl::string_view op) {
  const char* text = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  return {CodeForSqlite(rc), absl::StrCat("JobStore ", op, ": ", text, " (sqlite code ", rc, ")")};
}

// Runs SQL without parameters (transaction control, PRAGMAs, the schema).
absl::Status Exec(sqlite3* db, const char* sql, absl::string_view op) {
  const int rc = sqlite3_exec(db, sql, nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) return SqliteError(db, rc, op);
  return absl::OkStatus();
}

// A prepared statement, finalised on destruction. Statements are prepared per call rather than
// cached: a call is dominated by its fsync, and a statement that lives only as long as the
// call cannot keep a pointer to a caller's buffer or a read transaction open.
//
// Bind* record the first failure instead of returning it, so a statement reads as a list of
// bindings; Step() reports it.
class Statement {
 public:
  static absl::StatusOr<Statement> Prepare(sqlite3* db, absl::string_view sql,
                                           absl::string_view op) {
    sqlite3_stmt* stmt = nullptr;
    const int rc = sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &stmt, nullptr);
    if (rc != SQLITE_OK) {
      sqlite3_finalize(stmt);
      return SqliteError(db, rc, op);
    }
    return Statement(db, stmt, op);
  }

  Statement(Statement&& other) noexcept
      : db_(other.db_),
        stmt_(std::exchange(other.stmt_, nullptr)),
        op_(other.op_),
        bind_status_(std::move(other.bind_status_)) {}
  Statement& operator=(Statement&&) = delete;
  ~Statement() { sqlite3_finalize(stmt_); }

  // Parameters are numbered from 1, as in the SQL text's ?1, ?2, ...
  void BindText(int index, absl::string_view value) {
    // A null pointer would bind SQL NULL; an empty view may have one.
    const char* data = value.data() != nullptr ? value.data() : "";
    Check(sqlite3_bind_text64(stmt_, index, data, value.size(), kBufferOutlivesStatement,
                              SQLITE_UTF8));
  }
  void BindBlob(int index, absl::string_view value) {
    const char* data = value.data() != nullptr ? value.data() : "";
    Check(sqlite3_bind_blob64(stmt_, index, data, value.size(), kBufferOutlivesStatement));
  }
  void BindInt64(int index, int64_t value) { Check(sqlite3_bind_int64(stmt_, index, value)); }
  void BindDouble(int index, double value) { Check(sqlite3_bind_double(stmt_, index, value)); }

  // True when a row is ready, false when the statement is done.
  absl::StatusOr<bool> Step() {
    ERPO_RETURN_IF_ERROR(bind_status_);
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    return SqliteError(db_, rc, op_);
  }
  // Makes the statement ready to run again, bindings kept until rebound.
  void Reset() { sqlite3_reset(stmt_); }
  // Steps a statement that returns no rows.
  absl::Status Run() {
    ERPO_ASSIGN_OR_RETURN(const bool row, Step());
    if (row) return absl::InternalError(absl::StrCat("JobStore ", op_, ": unexpected row"));
    return absl::OkStatus();
  }
  // Steps a statement that writes one row and returns its rowid (`... RETURNING rowid`).
  absl::StatusOr<int64_t> RunReturningRowid() {
    ERPO_ASSIGN_OR_RETURN(const bool row, Step());
    if (!row) return absl::InternalError(absl::StrCat("JobStore ", op_, ": no row written"));
    const int64_t rowid = ColumnInt64(0);
    ERPO_RETURN_IF_ERROR(Run());
    return rowid;
  }

  int64_t ColumnInt64(int column) { return sqlite3_column_int64(stmt_, column); }
  double ColumnDouble(int column) { return sqlite3_column_double(stmt_, column); }
  bool ColumnIsNull(int column) { return sqlite3_column_type(stmt_, column) == SQLITE_NULL; }
  // Text or blob, byte for byte (column_text/column_blob before column_bytes, as SQLite asks).
  std::string ColumnText(int column) {
    const unsigned char* data = sqlite3_column_text(stmt_, column);
    return Bytes(data, sqlite3_column_bytes(stmt_, column));
  }
  std::string ColumnBlob(int column) { return std::string(ColumnBlobView(column)); }
  // The blob in SQLite's buffer, valid until the statement steps again or is finalised.
  absl::string_view ColumnBlobView(int column) {
    const void* data = sqlite3_column_blob(stmt_, column);
    const int size = sqlite3_column_bytes(stmt_, column);
    if (data == nullptr || size <= 0) return {};
    return {static_cast<const char*>(data), static_cast<size_t>(size)};
  }

 private:
  Statement(sqlite3* db, sqlite3_stmt* stmt, absl::string_view op)
      : db_(db), stmt_(stmt), op_(op) {}

  void Check(int rc) {
    if (rc != SQLITE_OK && bind_status_.ok()) bind_status_ = SqliteError(db_, rc, op_);
  }
  static std::string Bytes(const void* data, int size) {
    if (data == nullptr || size <= 0) return {};  // empty text/blob comes back null
    return {static_cast<const char*>(data), static_cast<size_t>(size)};
  }

  sqlite3* db_;
  sqlite3_stmt* stmt_;
  absl::string_view op_;  // a string literal at every call site
  absl::Status bind_status_;
};

// A transaction rolled back on destruction unless committed. `Begin(true)` takes the write
// lock at once (BEGIN IMMEDIATE), so a writer never fails half-way on a lock upgrade.
class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) {}
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction() {
    // After some errors (SQLITE_FULL, IOERR) SQLite has rolled back already.
    if (open_ && sqlite3_get_autocommit(db_) == 0) {
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    }
  }

  absl::Status Begin(bool write, absl::string_view op) {
    ERPO_RETURN_IF_ERROR(Exec(db_, write ? "BEGIN IMMEDIATE" : "BEGIN", op));
    open_ = true;
    return absl::OkStatus();
  }
  absl::Status Commit(absl::string_view op) {
    ERPO_RETURN_IF_ERROR(Exec(db_, "COMMIT", op));
    open_ = false;
    return absl::OkStatus();
  }

 private:
  sqlite3* const db_;
  bool open_ = false;
};

int64_t SystemNowUnixMs() { return absl::ToUnixMillis(absl::Now()); }

absl::Status NotFound(absl::string_view job_id) {
  return absl::NotFoundError(absl::StrCat("no job '", job_id, "'"));
}

// Reads PRAGMA user_version.
absl::StatusOr<int64_t> SchemaVersion(sqlite3* db) {
  ERPO_ASSIGN_OR_RETURN(Statement stmt,
                        Statement::Prepare(db, "PRAGMA user_version", "Open: read user_version"));
  ERPO_ASSIGN_OR_RETURN(const bool row, stmt.Step());
  return row ? stmt.ColumnInt64(0) : 0;
}

// Brings the schema to kSchemaVersion in one write transaction, so a crash mid-migration
// leaves the old version intact and two processes opening at once do not both migrate.
absl::Status Migrate(sqlite3* db, const std::string& db_path) {
  Transaction txn(db);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/true, "Open: begin migration"));
  ERPO_ASSIGN_OR_RETURN(const int64_t version, SchemaVersion(db));
  if (version > kSchemaVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        "JobStore Open: ", db_path, " has schema version ", version,
        ", newer than this coordinator's ", kSchemaVersion, "; run a newer coordinator"));
  }
  if (version < 0) {
    return absl::DataLossError(
        absl::StrCat("JobStore Open: ", db_path, " has invalid schema version ", version));
  }
  if (version == kSchemaVersion) return absl::OkStatus();  // read-only; the rollback is a no-op
  for (int64_t v = version; v < kSchemaVersion; ++v) {
    ERPO_RETURN_IF_ERROR(Exec(db, kMigrations[static_cast<size_t>(v)], "Open: migrate schema"));
  }
  // PRAGMA takes no bound parameters; the value is this binary's constant, not input.
  const std::string set_version = absl::StrCat("PRAGMA user_version = ", kSchemaVersion);
  ERPO_RETURN_IF_ERROR(Exec(db, set_version.c_str(), "Open: set user_version"));
  return txn.Commit("Open: commit migration");
}

// Sets the connection up: WAL, synchronous=FULL, foreign keys, busy timeout, schema.
absl::Status Configure(sqlite3* db, const std::string& db_path, int busy_timeout_ms) {
  sqlite3_extended_result_codes(db, 1);
  const int rc = sqlite3_busy_timeout(db, busy_timeout_ms);
  if (rc != SQLITE_OK) return SqliteError(db, rc, "Open: set busy_timeout");
  {
    // Also the first read of the file, so a file that is not a database fails here.
    ERPO_ASSIGN_OR_RETURN(Statement stmt,
                          Statement::Prepare(db, "PRAGMA journal_mode = WAL", "Open: set WAL"));
    ERPO_ASSIGN_OR_RETURN(const bool row, stmt.Step());
    const std::string mode = row ? stmt.ColumnText(0) : "";
    if (mode != "wal") {
      return absl::FailedPreconditionError(
          absl::StrCat("JobStore Open: ", db_path, " cannot use WAL journal mode (got '", mode,
                       "'); is the state directory on a local filesystem?"));
    }
  }
  // In WAL mode FULL syncs the WAL on every commit: an acknowledged commit survives power loss.
  ERPO_RETURN_IF_ERROR(Exec(db, "PRAGMA synchronous = FULL", "Open: set synchronous"));
  ERPO_RETURN_IF_ERROR(Exec(db, "PRAGMA foreign_keys = ON", "Open: set foreign_keys"));
  const std::string limit = absl::StrCat("PRAGMA journal_size_limit = ", kJournalSizeLimitBytes);
  ERPO_RETURN_IF_ERROR(Exec(db, limit.c_str(), "Open: set journal_size_limit"));
  return Migrate(db, db_path);
}

// Reads a jobs row (as j) selected as JobColumns(), joined to its last iteration (as i) by
// kLastIterationJoin. Without the spec a listing never reads a large submitted policy.
std::string JobColumns(bool with_spec) {
  return absl::StrCat("j.job_id, ", with_spec ? "(SELECT s.spec FROM job_specs AS s WHERE s.job_id = j.job_id)" : "''",
                      ", j.state, j.message, j.iterations, j.created_unix_ms, j.updated_unix_ms, "
                      "j.summary, i.record");
}
constexpr const char* kLastIterationJoin =
    " FROM jobs AS j LEFT JOIN iterations AS i ON i.job_id = j.job_id AND i.iteration = j.iterations - 1";

absl::StatusOr<StoredJob> ReadJob(Statement& stmt) {
  StoredJob job;
  job.job_id = stmt.ColumnText(0);
  job.spec = stmt.ColumnText(1);
  const std::string state = stmt.ColumnText(2);
  absl::StatusOr<JobState> parsed = ParseJobState(state);
  if (!parsed.ok()) {
    return absl::DataLossError(
        absl::StrCat("JobStore: job '", job.job_id, "' has unknown stored state '", state, "'"));
  }
  job.state = *parsed;
  job.message = stmt.ColumnText(3);
  job.iterations = stmt.ColumnInt64(4);
  job.created_unix_ms = stmt.ColumnInt64(5);
  job.updated_unix_ms = stmt.ColumnInt64(6);
  job.summary = stmt.ColumnText(7);
  if (!stmt.ColumnIsNull(8)) job.last_record = stmt.ColumnText(8);
  return job;
}

// The job's committed iteration count; NOT_FOUND for an unknown job.
absl::StatusOr<int64_t> CommittedIterations(sqlite3* db, absl::string_view job_id, absl::string_view op) {
  ERPO_ASSIGN_OR_RETURN(Statement stmt,
                        Statement::Prepare(db, "SELECT iterations FROM jobs WHERE job_id = ?1", op));
  stmt.BindText(1, job_id);
  ERPO_ASSIGN_OR_RETURN(const bool found, stmt.Step());
  if (!found) return NotFound(job_id);
  return stmt.ColumnInt64(0);
}

// Sets the job's state and message (no row changes for an unknown job: callers check).
absl::Status WriteState(sqlite3* db, absl::string_view job_id, JobState state, absl::string_view message,
                        int64_t now_unix_ms, absl::string_view op) {
  ERPO_ASSIGN_OR_RETURN(Statement stmt,
                        Statement::Prepare(db,
                                           "UPDATE jobs SET state = ?2, message = ?3, updated_unix_ms = ?4 "
                                           "WHERE job_id = ?1",
                                           op));
  stmt.BindText(1, job_id);
  stmt.BindText(2, JobStateName(state));
  stmt.BindText(3, message);
  stmt.BindInt64(4, now_unix_ms);
  return stmt.Run();
}

// Fills the blob `column` of row `rowid` of `table`, made `data.size()` bytes long by the
// statement that wrote the row (zeroblob(n)). Writing through SQLite's incremental blob I/O
// keeps the bytes out of a record: a bound blob is first copied whole into one (64 MB more
// at the peak for a 10^6-state snapshot, the coordinator's largest allocation).
absl::Status FillBlob(sqlite3* db, const char* table, const char* column, int64_t rowid, absl::string_view data,
                      absl::string_view op) {
  if (data.empty()) return absl::OkStatus();
  sqlite3_blob* blob = nullptr;
  int rc = sqlite3_blob_open(db, "main", table, column, rowid, /*flags=*/1, &blob);
  if (rc == SQLITE_OK && sqlite3_blob_bytes(blob) != static_cast<int64_t>(data.size())) {
    const int size = sqlite3_blob_bytes(blob);
    sqlite3_blob_close(blob);
    return absl::InternalError(absl::StrCat("JobStore ", op, ": the ", table, ".", column, " blob is ", size,
                                            " bytes, not ", data.size()));
  }
  // The row's zeroblob(n) held n bytes, so n is within SQLite's limit (10^9), and an int.
  if (rc == SQLITE_OK) rc = sqlite3_blob_write(blob, data.data(), static_cast<int>(data.size()), 0);
  if (blob == nullptr) return SqliteError(db, rc, op);
  const int closed = sqlite3_blob_close(blob);
  if (rc == SQLITE_OK) rc = closed;
  if (rc != SQLITE_OK) return SqliteError(db, rc, op);
  return absl::OkStatus();
}

// Replaces the job's snapshot with `data`, taken after `iteration`.
absl::Status WriteSnapshot(sqlite3* db, absl::string_view job_id, int64_t iteration, absl::string_view data,
                           absl::string_view op) {
  int64_t rowid = 0;
  {
    ERPO_ASSIGN_OR_RETURN(Statement stmt,
                          Statement::Prepare(db,
                                             "INSERT INTO snapshots (job_id, iteration, data) "
                                             "VALUES (?1, ?2, zeroblob(?3)) "
                                             "ON CONFLICT (job_id) DO UPDATE SET iteration = excluded.iteration, "
                                             "data = excluded.data RETURNING rowid",
                                             op));
    stmt.BindText(1, job_id);
    stmt.BindInt64(2, iteration);
    stmt.BindInt64(3, static_cast<int64_t>(data.size()));
    ERPO_ASSIGN_OR_RETURN(rowid, stmt.RunReturningRowid());
  }
  return FillBlob(db, "snapshots", "data", rowid, data, op);
}

// True if the job exists; for calls that must tell an unknown job from an empty result.
absl::StatusOr<bool> JobExists(sqlite3* db, absl::string_view job_id, absl::string_view op) {
  ERPO_ASSIGN_OR_RETURN(Statement stmt,
                        Statement::Prepare(db, "SELECT 1 FROM jobs WHERE job_id = ?1", op));
  stmt.BindText(1, job_id);
  return stmt.Step();
}

}  // namespace

absl::string_view JobStateName(JobState state) {
  switch (state) {
    case JobState::kQueued:
      return "queued";
    case JobState::kRunning:
      return "running";
    case JobState::kDone:
      return "done";
    case JobState::kFailed:
      return "failed";
    case JobState::kCancelled:
      return "cancelled";
  }
  return "unknown";  // only for a value cast from outside the enum
}

absl::StatusOr<JobState> ParseJobState(absl::string_view name) {
  for (JobState state : {JobState::kQueued, JobState::kRunning, JobState::kDone, JobState::kFailed,
                         JobState::kCancelled}) {
    if (name == JobStateName(state)) return state;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown job state '", name, "'; expected queued, running, done, failed or cancelled"));
}

absl::StatusOr<std::unique_ptr<JobStore>> JobStore::Open(const std::string& state_dir) {
  return Open(state_dir, JobStoreOptions{});
}

absl::StatusOr<std::unique_ptr<JobStore>> JobStore::Open(const std::string& state_dir,
                                                         JobStoreOptions options) {
  if (state_dir.empty()) return absl::InvalidArgumentError("JobStore Open: state_dir is empty");
  if (options.busy_timeout_ms < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("JobStore Open: busy_timeout_ms must be >= 0, got ", options.busy_timeout_ms));
  }
  const std::filesystem::path dir(state_dir);
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    return absl::FailedPreconditionError(absl::StrCat(
        "JobStore Open: cannot create state directory '", state_dir, "': ", ec.message()));
  }
  if (!std::filesystem::is_directory(dir, ec)) {
    return absl::FailedPreconditionError(
        absl::StrCat("JobStore Open: state directory '", state_dir, "' is not a directory"));
  }
  const std::string db_path = (dir / "erpo.db").string();

  sqlite3* db = nullptr;
  // NOMUTEX: the store's own mutex serialises every use of the connection.
  const int rc =
      sqlite3_open_v2(db_path.c_str(), &db,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  absl::Status status = rc == SQLITE_OK ? Configure(db, db_path, options.busy_timeout_ms)
                                        : SqliteError(db, rc, absl::StrCat("Open ", db_path));
  if (!status.ok()) {
    sqlite3_close_v2(db);  // also frees the handle sqlite3_open_v2 returns on failure
    if (!absl::StrContains(status.message(), db_path)) {
      status = absl::Status(status.code(), absl::StrCat(status.message(), " [", db_path, "]"));
    }
    return status;
  }
  std::function<int64_t()> now =
      options.now_unix_ms ? std::move(options.now_unix_ms) : SystemNowUnixMs;
  return std::unique_ptr<JobStore>(new JobStore(db, std::move(now)));
}

JobStore::JobStore(sqlite3* db, std::function<int64_t()> now_unix_ms)
    : now_unix_ms_(std::move(now_unix_ms)), db_(db) {}

JobStore::~JobStore() {
  // Every Statement is finalised by the end of its call, so the close is immediate; the last
  // connection to close checkpoints the WAL into erpo.db.
  sqlite3_close_v2(db_);
}

absl::Status JobStore::CreateJob(const StoredJob& job) {
  if (job.job_id.empty()) return absl::InvalidArgumentError("CreateJob: job_id is empty");
  if (job.iterations != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "CreateJob: a new job has no committed iterations; got iterations = ", job.iterations));
  }
  base::MutexLock lock(mu_);
  const int64_t now = now_unix_ms_();
  Transaction txn(db_);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/true, "CreateJob: begin"));
  {
    ERPO_ASSIGN_OR_RETURN(
        Statement stmt,
        Statement::Prepare(db_,
                           "INSERT INTO jobs (job_id, state, message, iterations, "
                           "created_unix_ms, updated_unix_ms, summary) "
                           "VALUES (?1, ?2, ?3, 0, ?4, ?4, ?5)",
                           "CreateJob"));
    stmt.BindText(1, job.job_id);
    stmt.BindText(2, JobStateName(job.state));
    stmt.BindText(3, job.message);
    stmt.BindInt64(4, now);
    stmt.BindText(5, job.summary);
    absl::Status status = stmt.Run();
    if (status.code() == absl::StatusCode::kAlreadyExists) {  // the primary key: name the job
      return absl::AlreadyExistsError(
          absl::StrCat("CreateJob: job '", job.job_id, "' exists (", status.message(), ")"));
    }
    ERPO_RETURN_IF_ERROR(status);
  }
  {
    ERPO_ASSIGN_OR_RETURN(Statement stmt,
                          Statement::Prepare(db_, "INSERT INTO job_specs (job_id, spec) VALUES (?1, ?2)",
                                             "CreateJob: spec"));
    stmt.BindText(1, job.job_id);
    stmt.BindText(2, job.spec);
    ERPO_RETURN_IF_ERROR(stmt.Run());
  }
  return txn.Commit("CreateJob: commit");
}

absl::Status JobStore::SetState(absl::string_view job_id, JobState state,
                                absl::string_view message) {
  base::MutexLock lock(mu_);
  ERPO_RETURN_IF_ERROR(WriteState(db_, job_id, state, message, now_unix_ms_(), "SetState"));
  if (sqlite3_changes(db_) == 0) return NotFound(job_id);
  return absl::OkStatus();
}

absl::Status JobStore::EndJob(absl::string_view job_id, JobState state, absl::string_view message,
                              const StoredResult& result) {
  const int64_t table_bytes = int64_t{result.states} * result.actions * static_cast<int64_t>(sizeof(double));
  if (result.states <= 0 || result.actions <= 0 || static_cast<int64_t>(result.pi_old.size()) != table_bytes ||
      static_cast<int64_t>(result.pi_new.size()) != table_bytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        "EndJob: a result of ", result.states, " x ", result.actions, " needs two tables of ", table_bytes,
        " bytes; got ", result.pi_old.size(), " and ", result.pi_new.size()));
  }
  base::MutexLock lock(mu_);
  const int64_t now = now_unix_ms_();
  Transaction txn(db_);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/true, "EndJob: begin"));
  ERPO_ASSIGN_OR_RETURN(const int64_t committed, CommittedIterations(db_, job_id, "EndJob: read job"));
  if (committed != result.iterations) {
    return absl::FailedPreconditionError(absl::StrCat("EndJob: job '", job_id, "' has ", committed,
                                                      " iterations committed; the result is of ", result.iterations));
  }
  ERPO_RETURN_IF_ERROR(WriteState(db_, job_id, state, message, now, "EndJob: set state"));
  {
    ERPO_ASSIGN_OR_RETURN(
        Statement stmt,
        Statement::Prepare(db_,
                           "INSERT OR REPLACE INTO results (job_id, iterations, states, actions, w, pi_old, pi_new) "
                           "VALUES (?1, ?2, ?3, ?4, ?5, zeroblob(?6), zeroblob(?7)) RETURNING rowid",
                           "EndJob: write result"));
    stmt.BindText(1, job_id);
    stmt.BindInt64(2, result.iterations);
    stmt.BindInt64(3, result.states);
    stmt.BindInt64(4, result.actions);
    stmt.BindDouble(5, result.w);
    stmt.BindInt64(6, static_cast<int64_t>(result.pi_old.size()));
    stmt.BindInt64(7, static_cast<int64_t>(result.pi_new.size()));
    ERPO_ASSIGN_OR_RETURN(const int64_t rowid, stmt.RunReturningRowid());
    ERPO_RETURN_IF_ERROR(FillBlob(db_, "results", "pi_old", rowid, result.pi_old, "EndJob: write pi_old"));
    ERPO_RETURN_IF_ERROR(FillBlob(db_, "results", "pi_new", rowid, result.pi_new, "EndJob: write pi_new"));
  }
  {
    ERPO_ASSIGN_OR_RETURN(Statement stmt, Statement::Prepare(db_, "DELETE FROM snapshots WHERE job_id = ?1",
                                                             "EndJob: delete snapshot"));
    stmt.BindText(1, job_id);
    ERPO_RETURN_IF_ERROR(stmt.Run());
  }
  return txn.Commit("EndJob: commit");
}

absl::StatusOr<bool> JobStore::ReadResult(absl::string_view job_id, bool with_pi_old,
                                          absl::FunctionRef<void(const StoredResult&)> read) {
  base::MutexLock lock(mu_);
  // The LEFT JOIN tells an unknown job (no row) from a job without a result (NULL columns).
  ERPO_ASSIGN_OR_RETURN(
      Statement stmt,
      Statement::Prepare(db_,
                         absl::StrCat("SELECT r.iterations, r.states, r.actions, r.w, r.pi_new, ",
                                      with_pi_old ? "r.pi_old" : "NULL",
                                      " FROM jobs AS j LEFT JOIN results AS r ON r.job_id = j.job_id "
                                      "WHERE j.job_id = ?1"),
                         "ReadResult"));
  stmt.BindText(1, job_id);
  ERPO_ASSIGN_OR_RETURN(const bool found, stmt.Step());
  if (!found) return NotFound(job_id);
  if (stmt.ColumnIsNull(0)) return false;
  StoredResult result;
  result.iterations = stmt.ColumnInt64(0);
  result.states = static_cast<int32_t>(stmt.ColumnInt64(1));
  result.actions = static_cast<int32_t>(stmt.ColumnInt64(2));
  result.w = stmt.ColumnDouble(3);
  result.pi_new = stmt.ColumnBlobView(4);
  if (with_pi_old) result.pi_old = stmt.ColumnBlobView(5);
  const int64_t table_bytes = int64_t{result.states} * result.actions * static_cast<int64_t>(sizeof(double));
  if (static_cast<int64_t>(result.pi_new.size()) != table_bytes ||
      (with_pi_old && static_cast<int64_t>(result.pi_old.size()) != table_bytes)) {
    return absl::DataLossError(absl::StrCat("JobStore ReadResult: job '", job_id, "': the stored result's tables are ",
                                            result.pi_old.size(), " and ", result.pi_new.size(), " bytes, not ",
                                            table_bytes, " (", result.states, " x ", result.actions, ")"));
  }
  read(result);
  return true;
}

absl::Status JobStore::CommitIteration(absl::string_view job_id, int64_t iteration,
                                       absl::string_view record,
                                       std::optional<absl::string_view> snapshot) {
  const IterationCommit commit{iteration, record, snapshot};
  return CommitIterations(job_id, absl::MakeConstSpan(&commit, 1));
}

absl::Status JobStore::CommitIterations(absl::string_view job_id, absl::Span<const IterationCommit> commits) {
  if (commits.empty()) return absl::OkStatus();
  for (size_t i = 0; i < commits.size(); ++i) {
    if (commits[i].iteration < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("CommitIteration: iteration must be >= 0, got ", commits[i].iteration));
    }
    if (i > 0 && commits[i].iteration != commits[i - 1].iteration + 1) {
      return absl::InvalidArgumentError(absl::StrCat("CommitIterations: iterations must be consecutive; ",
                                                     commits[i].iteration, " follows ", commits[i - 1].iteration));
    }
  }
  const int64_t iteration = commits.front().iteration;
  const int64_t last = commits.back().iteration;
  base::MutexLock lock(mu_);
  const int64_t now = now_unix_ms_();
  Transaction txn(db_);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/true, "CommitIteration: begin"));
  {
    ERPO_ASSIGN_OR_RETURN(const int64_t committed,
                          CommittedIterations(db_, job_id, "CommitIteration: read job"));
    if (iteration < committed) {
      return absl::AlreadyExistsError(absl::StrCat("CommitIteration: iteration ", iteration,
                                                   " of job '", job_id, "' is already committed (",
                                                   committed, " committed)"));
    }
    if (iteration > committed) {
      return absl::FailedPreconditionError(
          absl::StrCat("CommitIteration: job '", job_id, "' has ", committed,
                       " iterations committed, so the next is ", committed, "; got ", iteration));
    }
  }
  {
    ERPO_ASSIGN_OR_RETURN(
        Statement stmt,
        Statement::Prepare(db_,
                           "INSERT INTO iterations (job_id, iteration, record) VALUES (?1, ?2, ?3)",
                           "CommitIteration: insert iteration"));
    for (const IterationCommit& commit : commits) {
      stmt.BindText(1, job_id);
      stmt.BindInt64(2, commit.iteration);
      stmt.BindText(3, commit.record);
      ERPO_RETURN_IF_ERROR(stmt.Run());
      stmt.Reset();
    }
  }
  for (auto it = commits.rbegin(); it != commits.rend(); ++it) {  // the newest snapshot only
    if (!it->snapshot.has_value()) continue;
    ERPO_RETURN_IF_ERROR(WriteSnapshot(db_, job_id, it->iteration, *it->snapshot, "CommitIteration: write snapshot"));
    break;
  }
  {
    ERPO_ASSIGN_OR_RETURN(
        Statement stmt, Statement::Prepare(db_,
                                           "UPDATE jobs SET iterations = ?2, updated_unix_ms = ?3 "
                                           "WHERE job_id = ?1",
                                           "CommitIteration: update job"));
    stmt.BindText(1, job_id);
    stmt.BindInt64(2, last + 1);
    stmt.BindInt64(3, now);
    ERPO_RETURN_IF_ERROR(stmt.Run());
  }
  return txn.Commit("CommitIteration: commit");
}

absl::Status JobStore::SaveSnapshot(absl::string_view job_id, int64_t iterations,
                                    absl::string_view snapshot) {
  base::MutexLock lock(mu_);
  Transaction txn(db_);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/true, "SaveSnapshot: begin"));
  ERPO_ASSIGN_OR_RETURN(const int64_t committed, CommittedIterations(db_, job_id, "SaveSnapshot: read job"));
  if (committed != iterations) {
    return absl::FailedPreconditionError(absl::StrCat("SaveSnapshot: job '", job_id, "' has ", committed,
                                                      " iterations committed; the snapshot is of ", iterations));
  }
  if (iterations > 0) {  // the row names the last iteration it includes
    ERPO_RETURN_IF_ERROR(WriteSnapshot(db_, job_id, iterations - 1, snapshot, "SaveSnapshot: write snapshot"));
  }
  return txn.Commit("SaveSnapshot: commit");
}

absl::Status JobStore::SetSummary(absl::string_view job_id, absl::string_view summary) {
  base::MutexLock lock(mu_);
  ERPO_ASSIGN_OR_RETURN(
      Statement stmt,
      Statement::Prepare(db_, "UPDATE jobs SET summary = ?2 WHERE job_id = ?1", "SetSummary"));
  stmt.BindText(1, job_id);
  stmt.BindText(2, summary);
  ERPO_RETURN_IF_ERROR(stmt.Run());
  if (sqlite3_changes(db_) == 0) return NotFound(job_id);
  return absl::OkStatus();
}

absl::StatusOr<StoredJob> JobStore::GetJob(absl::string_view job_id, bool with_spec) {
  base::MutexLock lock(mu_);
  ERPO_ASSIGN_OR_RETURN(
      Statement stmt,
      Statement::Prepare(db_, absl::StrCat("SELECT ", JobColumns(with_spec), kLastIterationJoin,
                                           " WHERE j.job_id = ?1"),
                         "GetJob"));
  stmt.BindText(1, job_id);
  ERPO_ASSIGN_OR_RETURN(const bool found, stmt.Step());
  if (!found) return NotFound(job_id);
  return ReadJob(stmt);
}

absl::StatusOr<std::vector<StoredJob>> JobStore::ListJobs(bool with_specs, const std::optional<ListAfter>& after,
                                                          int64_t limit) {
  base::MutexLock lock(mu_);
  ERPO_ASSIGN_OR_RETURN(
      Statement stmt,
      Statement::Prepare(db_, absl::StrCat("SELECT ", JobColumns(with_specs), kLastIterationJoin,
                                           " WHERE ?1 = 0 OR (j.created_unix_ms, j.job_id) > (?2, ?3)",
                                           " ORDER BY j.created_unix_ms, j.job_id LIMIT ?4"),
                         "ListJobs"));
  stmt.BindInt64(1, after.has_value() ? 1 : 0);
  stmt.BindInt64(2, after.has_value() ? after->created_unix_ms : 0);
  const absl::string_view after_id = after.has_value() ? absl::string_view(after->job_id) : absl::string_view();
  stmt.BindText(3, after_id);  // bound without a copy: a view of the caller's string
  stmt.BindInt64(4, limit > 0 ? limit : -1);  // SQLite: a negative LIMIT is none
  std::vector<StoredJob> jobs;
  while (true) {
    ERPO_ASSIGN_OR_RETURN(const bool row, stmt.Step());
    if (!row) break;
    ERPO_ASSIGN_OR_RETURN(StoredJob job, ReadJob(stmt));
    jobs.push_back(std::move(job));
  }
  return jobs;
}

absl::StatusOr<std::vector<StoredIteration>> JobStore::ListIterations(absl::string_view job_id,
                                                                      int64_t from_iteration) {
  if (from_iteration < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("ListIterations: from_iteration must be >= 0, got ", from_iteration));
  }
  base::MutexLock lock(mu_);
  // One read transaction, so the existence check and the rows see the same database.
  Transaction txn(db_);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/false, "ListIterations: begin"));
  ERPO_ASSIGN_OR_RETURN(const bool exists, JobExists(db_, job_id, "ListIterations: read job"));
  if (!exists) return NotFound(job_id);
  ERPO_ASSIGN_OR_RETURN(
      Statement stmt, Statement::Prepare(db_,
                                         "SELECT iteration, record FROM iterations "
                                         "WHERE job_id = ?1 AND iteration >= ?2 ORDER BY iteration",
                                         "ListIterations"));
  stmt.BindText(1, job_id);
  stmt.BindInt64(2, from_iteration);
  std::vector<StoredIteration> iterations;
  while (true) {
    ERPO_ASSIGN_OR_RETURN(const bool row, stmt.Step());
    if (!row) break;
    iterations.push_back(StoredIteration{stmt.ColumnInt64(0), stmt.ColumnText(1)});
  }
  return iterations;  // the read transaction ends (rolls back) with `txn`
}

absl::StatusOr<std::optional<std::string>> JobStore::LatestSnapshot(absl::string_view job_id) {
  base::MutexLock lock(mu_);
  // The LEFT JOIN tells an unknown job (no row) from a job without a snapshot (NULL data).
  int64_t rowid = 0;
  {
    ERPO_ASSIGN_OR_RETURN(Statement stmt,
                          Statement::Prepare(db_,
                                             "SELECT s.rowid FROM jobs AS j LEFT JOIN snapshots AS s "
                                             "ON s.job_id = j.job_id WHERE j.job_id = ?1",
                                             "LatestSnapshot"));
    stmt.BindText(1, job_id);
    ERPO_ASSIGN_OR_RETURN(const bool found, stmt.Step());
    if (!found) return NotFound(job_id);
    if (stmt.ColumnIsNull(0)) return std::optional<std::string>();
    rowid = stmt.ColumnInt64(0);
  }
  // Read straight into the string: a selected blob is first copied whole into SQLite's buffer.
  sqlite3_blob* blob = nullptr;
  int rc = sqlite3_blob_open(db_, "main", "snapshots", "data", rowid, /*flags=*/0, &blob);
  if (rc != SQLITE_OK) {
    sqlite3_blob_close(blob);
    return SqliteError(db_, rc, "LatestSnapshot: open");
  }
  std::string data(static_cast<size_t>(sqlite3_blob_bytes(blob)), '\0');
  if (!data.empty()) rc = sqlite3_blob_read(blob, data.data(), static_cast<int>(data.size()), 0);
  const int closed = sqlite3_blob_close(blob);
  if (rc == SQLITE_OK) rc = closed;
  if (rc != SQLITE_OK) return SqliteError(db_, rc, "LatestSnapshot: read");
  return std::optional<std::string>(std::move(data));
}

absl::Status JobStore::AppendUpload(absl::string_view digest, int64_t total_bytes, int64_t offset,
                                    absl::string_view data) {
  base::MutexLock lock(mu_);
  Transaction txn(db_);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/true, "AppendUpload: begin"));
  ERPO_ASSIGN_OR_RETURN(Statement read, Statement::Prepare(db_, "SELECT total_bytes, received_bytes, complete "
                                                                "FROM uploads WHERE digest = ?1",
                                                           "AppendUpload: read"));
  read.BindText(1, digest);
  ERPO_ASSIGN_OR_RETURN(const bool found, read.Step());
  int64_t received = 0;
  if (found) {
    if (read.ColumnInt64(0) != total_bytes) {
      return absl::InvalidArgumentError(absl::StrCat("upload ", digest, " has total_bytes ", read.ColumnInt64(0),
                                                     "; this piece says ", total_bytes));
    }
    if (read.ColumnInt64(2) != 0) return absl::AlreadyExistsError(absl::StrCat("upload ", digest, " is complete"));
    received = read.ColumnInt64(1);
  }
  if (offset != received) {
    return absl::FailedPreconditionError(absl::StrCat("upload ", digest, " has ", received,
                                                      " bytes; a piece must start there, not at ", offset));
  }
  if (static_cast<int64_t>(data.size()) > total_bytes - received) {
    return absl::InvalidArgumentError(absl::StrCat("upload ", digest, ": the piece ends past total_bytes ", total_bytes));
  }
  if (!found) {
    ERPO_ASSIGN_OR_RETURN(Statement create,
                          Statement::Prepare(db_, "INSERT INTO uploads VALUES (?1, ?2, 0, 0, 0, 0, ?3)",
                                             "AppendUpload: create"));
    create.BindText(1, digest);
    create.BindInt64(2, total_bytes);
    create.BindInt64(3, now_unix_ms_());
    ERPO_RETURN_IF_ERROR(create.Run());
  }
  if (!data.empty()) {
    ERPO_ASSIGN_OR_RETURN(Statement piece, Statement::Prepare(db_, "INSERT INTO upload_pieces VALUES (?1, ?2, ?3)",
                                                              "AppendUpload: write piece"));
    piece.BindText(1, digest);
    piece.BindInt64(2, offset);
    piece.BindBlob(3, data);
    ERPO_RETURN_IF_ERROR(piece.Run());
  }
  ERPO_ASSIGN_OR_RETURN(Statement grow,
                        Statement::Prepare(db_, "UPDATE uploads SET received_bytes = ?2 WHERE digest = ?1",
                                           "AppendUpload: count"));
  grow.BindText(1, digest);
  grow.BindInt64(2, received + static_cast<int64_t>(data.size()));
  ERPO_RETURN_IF_ERROR(grow.Run());
  return txn.Commit("AppendUpload: commit");
}

absl::Status JobStore::CompleteUpload(absl::string_view digest, int64_t states, int64_t actions) {
  base::MutexLock lock(mu_);
  ERPO_ASSIGN_OR_RETURN(Statement stmt,
                        Statement::Prepare(db_, "UPDATE uploads SET complete = 1, states = ?2, actions = ?3 "
                                                "WHERE digest = ?1 AND received_bytes = total_bytes",
                                           "CompleteUpload"));
  stmt.BindText(1, digest);
  stmt.BindInt64(2, states);
  stmt.BindInt64(3, actions);
  ERPO_RETURN_IF_ERROR(stmt.Run());
  if (sqlite3_changes(db_) == 0) {
    return absl::FailedPreconditionError(absl::StrCat("upload ", digest, " is unknown or not fully received"));
  }
  return absl::OkStatus();
}

absl::Status JobStore::DeleteUpload(absl::string_view digest) {
  base::MutexLock lock(mu_);
  Transaction txn(db_);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/true, "DeleteUpload: begin"));
  for (const char* sql : {"DELETE FROM upload_pieces WHERE digest = ?1", "DELETE FROM uploads WHERE digest = ?1"}) {
    ERPO_ASSIGN_OR_RETURN(Statement stmt, Statement::Prepare(db_, sql, "DeleteUpload"));
    stmt.BindText(1, digest);
    ERPO_RETURN_IF_ERROR(stmt.Run());
  }
  return txn.Commit("DeleteUpload: commit");
}

absl::StatusOr<StoredUpload> JobStore::GetUpload(absl::string_view digest) {
  base::MutexLock lock(mu_);
  ERPO_ASSIGN_OR_RETURN(Statement stmt,
                        Statement::Prepare(db_, "SELECT total_bytes, received_bytes, complete, states, actions "
                                                "FROM uploads WHERE digest = ?1",
                                           "GetUpload"));
  stmt.BindText(1, digest);
  ERPO_ASSIGN_OR_RETURN(const bool found, stmt.Step());
  if (!found) return absl::NotFoundError(absl::StrCat("no upload ", digest));
  return StoredUpload{std::string(digest), stmt.ColumnInt64(0), stmt.ColumnInt64(1), stmt.ColumnInt64(2) != 0,
                      stmt.ColumnInt64(3), stmt.ColumnInt64(4)};
}

absl::StatusOr<std::string> JobStore::ReadUpload(absl::string_view digest) {
  base::MutexLock lock(mu_);
  Transaction txn(db_);
  ERPO_RETURN_IF_ERROR(txn.Begin(/*write=*/false, "ReadUpload: begin"));
  ERPO_ASSIGN_OR_RETURN(Statement stmt,
                        Statement::Prepare(db_, "SELECT offset, data FROM upload_pieces WHERE digest = ?1 "
                                                "ORDER BY offset",
                                           "ReadUpload"));
  stmt.BindText(1, digest);
  std::string bytes;
  while (true) {
    ERPO_ASSIGN_OR_RETURN(const bool row, stmt.Step());
    if (!row) break;
    if (stmt.ColumnInt64(0) != static_cast<int64_t>(bytes.size())) {
      return absl::DataLossError(absl::StrCat("upload ", digest, " has a gap at byte ", bytes.size()));
    }
    bytes += stmt.ColumnBlob(1);
  }
  return bytes;
}

absl::StatusOr<int64_t> JobStore::UploadedBytes() {
  base::MutexLock lock(mu_);
  ERPO_ASSIGN_OR_RETURN(Statement stmt,
                        Statement::Prepare(db_, "SELECT COALESCE(SUM(total_bytes), 0) FROM uploads", "UploadedBytes"));
  ERPO_ASSIGN_OR_RETURN(const bool row, stmt.Step());
  return row ? stmt.ColumnInt64(0) : 0;
}

absl::StatusOr<BackupSummary> BackupStateDatabase(const std::string& state_dir, const std::string& to_file) {
  const std::string from_path = state_dir + "/erpo.db";
  std::error_code ec;
  if (!std::filesystem::is_regular_file(from_path, ec)) {
    return absl::NotFoundError(absl::StrCat("no state database at ", from_path));
  }
  if (std::filesystem::exists(to_file, ec)) {
    return absl::AlreadyExistsError(absl::StrCat(to_file, " exists; a backup is written to a new file"));
  }
  const std::string partial = to_file + ".partial";
  std::filesystem::remove(partial, ec);
  sqlite3* from = nullptr;
  sqlite3* to = nullptr;
  // Both connections are closed on every path; the partial file is removed on failure.
  absl::Status status = [&]() -> absl::Status {
    int rc = sqlite3_open_v2(from_path.c_str(), &from, SQLITE_OPEN_READWRITE, nullptr);  // it only reads
    if (rc != SQLITE_OK) return SqliteError(from, rc, "Backup: open the state database");
    sqlite3_busy_timeout(from, 30'000);  // the running coordinator may hold the write lock
    rc = sqlite3_open_v2(partial.c_str(), &to, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
    if (rc != SQLITE_OK) return SqliteError(to, rc, "Backup: create the backup file");
    sqlite3_backup* backup = sqlite3_backup_init(to, "main", from, "main");
    if (backup == nullptr) return SqliteError(to, sqlite3_errcode(to), "Backup: start");
    // One step copies every page under one read transaction: a single consistent instant.
    rc = sqlite3_backup_step(backup, -1);
    const int finished = sqlite3_backup_finish(backup);
    if (rc != SQLITE_DONE) return SqliteError(to, rc, "Backup: copy");
    if (finished != SQLITE_OK) return SqliteError(to, finished, "Backup: finish");
    ERPO_ASSIGN_OR_RETURN(Statement check, Statement::Prepare(to, "PRAGMA integrity_check", "Backup: check"));
    ERPO_ASSIGN_OR_RETURN(const bool row, check.Step());
    if (!row || check.ColumnText(0) != "ok") {
      return absl::DataLossError(absl::StrCat("Backup: the copy fails PRAGMA integrity_check: ",
                                              row ? check.ColumnText(0) : "no answer"));
    }
    return absl::OkStatus();
  }();
  BackupSummary summary;
  if (status.ok()) {
    for (const auto& [sql, out] : {std::pair{"SELECT COUNT(*) FROM jobs", &summary.jobs},
                                   std::pair{"SELECT COUNT(*) FROM iterations", &summary.iterations}}) {
      absl::StatusOr<Statement> count = Statement::Prepare(to, sql, "Backup: count");
      if (!count.ok()) {
        status = count.status();
        break;
      }
      absl::StatusOr<bool> row = count->Step();
      if (!row.ok()) {
        status = row.status();
        break;
      }
      *out = count->ColumnInt64(0);
    }
  }
  sqlite3_close(from);  // null is a no-op
  sqlite3_close(to);
  if (status.ok()) {
    std::filesystem::rename(partial, to_file, ec);
    if (ec) status = absl::InternalError(absl::StrCat("Backup: rename ", partial, " to ", to_file, ": ", ec.message()));
  }
  if (!status.ok()) {
    std::filesystem::remove(partial, ec);
    return status;
  }
  summary.bytes = static_cast<int64_t>(std::filesystem::file_size(to_file, ec));
  return summary;
}

}  // namespace erpo::server
