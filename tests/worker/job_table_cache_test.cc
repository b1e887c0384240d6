#include "worker/job_table_cache.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/policy_table.h"
#include "gtest/gtest.h"
#include "rollout/rollout_engine.h"

namespace erpo::worker {
namespace {

constexpr char kLevel[] = "frozenlake/base";  // 64 states x 4 actions: small, quick to build

struct BuiltJob {
  std::shared_ptr<const envs::Environment> env;
  std::shared_ptr<const rollout::CompiledMdp> compiled;
};

BuiltJob Build() {
  auto entry = envs::FindCatalogueEntry(kLevel);
  EXPECT_TRUE(entry.ok()) << entry.status();
  auto env = envs::BuildEnvironment((*entry)->spec);
  EXPECT_TRUE(env.ok()) << env.status();
  BuiltJob job;
  job.env = std::make_shared<const envs::Environment>(*std::move(env));
  auto compiled =
      rollout::CompiledMdp::Create(std::shared_ptr<const envs::TabularMdp>(job.env, &job.env->mdp));
  EXPECT_TRUE(compiled.ok()) << compiled.status();
  job.compiled = *std::move(compiled);
  return job;
}

// A policy whose every row differs: row s is proportional to (s + 1, 1, 2, ..., A - 1) + shift.
envs::PolicyTable Policy(int states, int actions, double shift) {
  envs::PolicyTable table(states, actions);
  for (int s = 0; s < states; ++s) {
    for (int a = 0; a < actions; ++a)
      table(s, a) = (a == 0 ? s + 1.0 : static_cast<double>(a)) + shift;
  }
  return table;
}

std::vector<double> Values(const rollout::PolicyCdf& cdf) {
  std::vector<double> out;
  for (int s = 0; s < cdf.num_states(); ++s)
    out.insert(out.end(), cdf.row(s), cdf.row(s) + cdf.num_actions());
  return out;
}

// What the coordinator would send for `rows` of `table` (every state, for a full table):
// chunks of at most `per_chunk` rows, the last one marked (one empty chunk when `rows` is
// empty). The chunks point into this object's own arrays.
struct SentRows {
  SentRows(const envs::PolicyTable& table, bool old_policy, int64_t version, int64_t from_version,
           std::vector<int32_t> rows, size_t per_chunk)
      : states(std::move(rows)) {
    for (const int32_t s : states)
      probabilities.insert(probabilities.end(), table.row(s).begin(), table.row(s).end());
    const size_t actions = static_cast<size_t>(table.num_actions());
    size_t begin = 0;
    do {
      const size_t end = std::min(states.size(), begin + per_chunk);
      chunks.push_back(PolicyRowsChunk{
          .old_policy = old_policy,
          .version = version,
          .from_version = from_version,
          .num_states = table.num_states(),
          .num_actions = table.num_actions(),
          .rows = absl::MakeConstSpan(states).subspan(begin, end - begin),
          .probabilities =
              absl::MakeConstSpan(probabilities).subspan(begin * actions, (end - begin) * actions),
          .last = end == states.size(),
      });
      begin = end;
    } while (begin < states.size());
  }
  SentRows(const SentRows&) = delete;
  SentRows& operator=(const SentRows&) = delete;

  std::vector<int32_t> states;
  std::vector<double> probabilities;
  std::vector<PolicyRowsChunk> chunks;
};

std::vector<int32_t> AllStates(int states) {
  std::vector<int32_t> all(static_cast<size_t>(states));
  for (int s = 0; s < states; ++s) all[static_cast<size_t>(s)] = s;
  return all;
}

class JobTableCacheTest : public ::testing::Test {
 protected:
  // Sends `table` whole, in chunks of 5 rows.
  void SendFull(JobTableCache& cache, const std::string& job, const envs::PolicyTable& table,
                bool old_policy, int64_t version) {
    const SentRows sent(table, old_policy, version, -1, AllStates(table.num_states()), 5);
    for (const PolicyRowsChunk& chunk : sent.chunks) {
      ASSERT_TRUE(cache.ApplyPolicyRows(job, chunk).ok());
    }
  }
  void SendDelta(JobTableCache& cache, const std::string& job, const envs::PolicyTable& table,
                 int64_t version, int64_t from_version, const std::vector<int32_t>& states) {
    const SentRows sent(table, false, version, from_version, states, 1);
    for (const PolicyRowsChunk& chunk : sent.chunks) {
      ASSERT_TRUE(cache.ApplyPolicyRows(job, chunk).ok());
    }
  }
  // A job with its environment, pi_old and pi_new version 1, marked used.
  void AddJob(JobTableCache& cache, const std::string& job) {
    EXPECT_FALSE(cache.MarkUsed(job));
    cache.SetEnvironment(job, built_.env, built_.compiled);
    SendFull(cache, job, Policy(states_, actions_, 0.0), true, 0);
    SendFull(cache, job, Policy(states_, actions_, 1.0), false, 1);
  }
  // What TableBytes counts for a job with an environment and `tables` policy tables.
  int64_t JobBytes(int64_t tables) const {
    return static_cast<int64_t>(built_.env->mdp.TableBytes() + built_.compiled->TableBytes()) +
           int64_t{states_} * actions_ * 8 * tables;
  }

  const BuiltJob built_ = Build();
  const int states_ = built_.env->mdp.num_states();
  const int actions_ = built_.env->mdp.num_actions();
};

TEST_F(JobTableCacheTest, UnknownJobIsNotHeld) {
  JobTableCache cache;
  EXPECT_FALSE(cache.Contains("a"));
  EXPECT_FALSE(cache.Find("a", 0).has_value());
}

TEST_F(JobTableCacheTest, MarkUsedAsksForTheEnvironmentUntilItIsSet) {
  JobTableCache cache;
  EXPECT_FALSE(cache.MarkUsed("a"));
  EXPECT_TRUE(cache.Contains("a"));
  cache.SetEnvironment("a", nullptr, nullptr);  // it did not build: asked for again
  EXPECT_FALSE(cache.MarkUsed("a"));
  cache.SetEnvironment("a", built_.env, built_.compiled);
  EXPECT_TRUE(cache.MarkUsed("a"));
  auto tables = cache.Find("a", 1);
  ASSERT_TRUE(tables.has_value());
  EXPECT_EQ(tables->compiled, built_.compiled);
  EXPECT_EQ(tables->old_policy, nullptr);
  EXPECT_EQ(tables->new_policy, nullptr);
}

TEST_F(JobTableCacheTest, FullTableInSeveralChunksBecomesTheVersionAtLast) {
  JobTableCache cache;
  const envs::PolicyTable old_table = Policy(states_, actions_, 0.0);
  const envs::PolicyTable new_table = Policy(states_, actions_, 0.5);
  const SentRows sent(new_table, false, 4, -1, AllStates(states_),
                      static_cast<size_t>(states_ / 3 + 1));
  ASSERT_EQ(sent.chunks.size(), 3u);
  for (const PolicyRowsChunk& chunk : sent.chunks) {
    EXPECT_FALSE(cache.Contains("a") && cache.Find("a", 4)->new_policy != nullptr)
        << "complete before last";
    ASSERT_TRUE(cache.ApplyPolicyRows("a", chunk).ok());
  }
  SendFull(cache, "a", old_table, true, 0);

  auto tables = cache.Find("a", 4);
  ASSERT_TRUE(tables.has_value());
  ASSERT_NE(tables->new_policy, nullptr);
  ASSERT_NE(tables->old_policy, nullptr);
  // Bit for bit what the coordinator's whole table compiles to.
  EXPECT_EQ(Values(*tables->new_policy), Values(rollout::PolicyCdf(new_table)));
  EXPECT_EQ(Values(*tables->old_policy), Values(rollout::PolicyCdf(old_table)));
  EXPECT_EQ(cache.Find("a", 3)->new_policy, nullptr);
}

TEST_F(JobTableCacheTest, DeltaChangesItsRowsOfACopyOfItsBase) {
  JobTableCache cache;
  const envs::PolicyTable v1 = Policy(states_, actions_, 0.0);
  SendFull(cache, "a", v1, false, 1);
  const std::shared_ptr<const rollout::PolicyCdf> base = cache.Find("a", 1)->new_policy;
  const std::vector<double> base_values = Values(*base);

  envs::PolicyTable v2 = v1;
  for (int a = 0; a < actions_; ++a) {
    v2(3, a) = 1.0 + a;
    v2(7, a) = 4.0 - a;
  }
  SendDelta(cache, "a", v2, 2, 1, {3, 7});  // two chunks of one row

  auto tables = cache.Find("a", 2);
  ASSERT_NE(tables->new_policy, nullptr);
  EXPECT_EQ(Values(*tables->new_policy), Values(rollout::PolicyCdf(v2)));
  EXPECT_EQ(Values(*base), base_values) << "a published version changed";
  EXPECT_EQ(cache.Find("a", 1)->new_policy, base);
}

TEST_F(JobTableCacheTest, EmptyDeltaCompletesACopyOfItsBase) {
  JobTableCache cache;
  const envs::PolicyTable v1 = Policy(states_, actions_, 0.0);
  SendFull(cache, "a", v1, false, 1);
  SendDelta(cache, "a", v1, 2, 1, {});
  auto tables = cache.Find("a", 2);
  ASSERT_NE(tables->new_policy, nullptr);
  EXPECT_EQ(Values(*tables->new_policy), Values(rollout::PolicyCdf(v1)));
}

// Regression: changes to a version the worker had forgotten were kept as the new version,
// and once pi_old came back a lease sampled a policy that was not that version.
TEST_F(JobTableCacheTest, DeltaWithoutItsBaseCompletesNothing) {
  JobTableCache cache;
  const envs::PolicyTable table = Policy(states_, actions_, 0.0);
  SendFull(cache, "a", table, true, 0);
  SendDelta(cache, "a", table, 3, 2, {0, 1});
  EXPECT_EQ(cache.Find("a", 3)->new_policy, nullptr);

  // Nor does it leave a copy of that version it already held.
  SendFull(cache, "a", table, false, 3);
  ASSERT_NE(cache.Find("a", 3)->new_policy, nullptr);
  SendDelta(cache, "a", table, 3, 2, {0});
  EXPECT_EQ(cache.Find("a", 3)->new_policy, nullptr);

  // The whole table the coordinator resends then completes it.
  SendFull(cache, "a", table, false, 3);
  EXPECT_NE(cache.Find("a", 3)->new_policy, nullptr);
}

// Versions a lease holds are kept, the newest versions_kept of them.
TEST_F(JobTableCacheTest, KeepsTheNewestVersionsLeasesHold) {
  JobTableCache::Options options;
  options.versions_kept = 3;
  JobTableCache cache(options);
  const envs::PolicyTable table = Policy(states_, actions_, 0.0);
  SendFull(cache, "a", table, true, 0);
  SendFull(cache, "a", table, false, 1);
  std::vector<LeaseTables> leases;
  for (int64_t v = 2; v <= 4; ++v) {
    leases.push_back(*cache.Find("a", v - 1));
    SendDelta(cache, "a", table, v, v - 1, {0});
  }
  EXPECT_EQ(cache.Find("a", 1)->new_policy, nullptr);
  for (int64_t v = 2; v <= 4; ++v) EXPECT_NE(cache.Find("a", v)->new_policy, nullptr) << v;
  EXPECT_NE(cache.Find("a", 4)->old_policy, nullptr) << "pi_old is not one of the versions";
}

// A delta no lease's version is written into its base's own table: no copy, and the base
// version is gone. One a lease holds is copied, and the held table never changes.
TEST_F(JobTableCacheTest, ADeltaGoesIntoItsBasesTableWhenNoLeaseHoldsIt) {
  JobTableCache cache;
  envs::PolicyTable table = Policy(states_, actions_, 0.0);
  SendFull(cache, "a", table, false, 1);
  const rollout::PolicyCdf* first = cache.Find("a", 1)->new_policy.get();
  for (int a = 0; a < actions_; ++a) table(5, a) = 1.0 + a;
  SendDelta(cache, "a", table, 2, 1, {5});
  EXPECT_EQ(cache.Find("a", 2)->new_policy.get(), first) << "written in place";
  EXPECT_EQ(cache.Find("a", 1)->new_policy, nullptr);
  EXPECT_EQ(Values(*cache.Find("a", 2)->new_policy), Values(rollout::PolicyCdf(table)));

  const LeaseTables held = *cache.Find("a", 2);
  const std::vector<double> held_values = Values(*held.new_policy);
  for (int a = 0; a < actions_; ++a) table(9, a) = 4.0 - a;
  SendDelta(cache, "a", table, 3, 2, {9});
  EXPECT_NE(cache.Find("a", 3)->new_policy, held.new_policy);
  EXPECT_EQ(Values(*cache.Find("a", 3)->new_policy), Values(rollout::PolicyCdf(table)));
  EXPECT_EQ(Values(*held.new_policy), held_values) << "a table a lease holds changed";
  EXPECT_EQ(cache.Find("a", 2)->new_policy, held.new_policy);
}

TEST_F(JobTableCacheTest, ChunkWithAnotherActionCountIsRejectedUnwritten) {
  JobTableCache cache;
  const envs::PolicyTable table = Policy(states_, actions_, 0.0);
  const SentRows sent(table, false, 1, -1, AllStates(states_), 8);
  ASSERT_GE(sent.chunks.size(), 2u);
  ASSERT_TRUE(cache.ApplyPolicyRows("a", sent.chunks[0]).ok());
  const SentRows wide(Policy(states_, actions_ + 1, 5.0), false, 1, -1, AllStates(states_), 8);
  const PolicyRowsChunk& wrong = wide.chunks[0];  // rows 0-7 again, not the last
  const absl::Status status = cache.ApplyPolicyRows("a", wrong);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find("actions"), std::string::npos) << status;
  EXPECT_EQ(cache.Find("a", 1)->new_policy, nullptr) << "still waiting for its last chunk";
  for (size_t i = 1; i < sent.chunks.size(); ++i)
    ASSERT_TRUE(cache.ApplyPolicyRows("a", sent.chunks[i]).ok());
  EXPECT_EQ(Values(*cache.Find("a", 1)->new_policy), Values(rollout::PolicyCdf(table)));
}

TEST_F(JobTableCacheTest, ChunkWithTooFewProbabilitiesIsRejectedUnwritten) {
  JobTableCache cache;
  const envs::PolicyTable table = Policy(states_, actions_, 0.0);
  const SentRows sent(table, false, 1, -1, AllStates(states_), static_cast<size_t>(states_));
  ASSERT_EQ(sent.chunks.size(), 1u);
  PolicyRowsChunk short_chunk = sent.chunks[0];
  short_chunk.probabilities.remove_suffix(1);
  const absl::Status status = cache.ApplyPolicyRows("a", short_chunk);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find("probabilities"), std::string::npos) << status;
  // It was the last chunk: the version completes all the same, with no row written (the
  // coordinator never sends such a chunk).
  EXPECT_EQ(Values(*cache.Find("a", 1)->new_policy),
            std::vector<double>(static_cast<size_t>(states_ * actions_)));
}

TEST_F(JobTableCacheTest, StateIdsOutOfRangeAreRejectedAndTheOthersWritten) {
  JobTableCache cache;
  const envs::PolicyTable table = Policy(states_, actions_, 0.0);
  SendFull(cache, "a", table, false, 1);
  envs::PolicyTable changed = table;
  for (int a = 0; a < actions_; ++a) changed(2, a) = 1.0 + a;
  std::vector<int32_t> rows = {2, states_, -1};
  std::vector<double> probabilities;
  for (const int32_t s : rows) {
    const int source = s >= 0 && s < states_ ? s : 0;
    probabilities.insert(probabilities.end(), changed.row(source).begin(),
                         changed.row(source).end());
  }
  const PolicyRowsChunk chunk{.old_policy = false,
                              .version = 2,
                              .from_version = 1,
                              .num_states = states_,
                              .num_actions = actions_,
                              .rows = rows,
                              .probabilities = probabilities,
                              .last = true};
  const absl::Status status = cache.ApplyPolicyRows("a", chunk);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find(absl::StrCat("2 state ids outside [0, ", states_, ")")),
            std::string::npos)
      << status;
  EXPECT_EQ(Values(*cache.Find("a", 2)->new_policy), Values(rollout::PolicyCdf(changed)));
}

TEST_F(JobTableCacheTest, EvictsTheLeastRecentlyUsedJobOverTheJobCount) {
  JobTableCache::Options options;
  options.max_jobs = 2;
  JobTableCache cache(options);
  AddJob(cache, "a");
  AddJob(cache, "b");
  cache.EvictLeastRecentlyUsed("b");
  EXPECT_TRUE(cache.Contains("a"));
  EXPECT_TRUE(cache.Contains("b"));

  EXPECT_TRUE(cache.MarkUsed("a"));  // now b is the least recently used
  AddJob(cache, "c");
  cache.EvictLeastRecentlyUsed("c");
  EXPECT_TRUE(cache.Contains("a"));
  EXPECT_FALSE(cache.Contains("b"));
  EXPECT_TRUE(cache.Contains("c"));
}

TEST_F(JobTableCacheTest, EvictsTheLeastRecentlyUsedJobsOverTheByteBudget) {
  JobTableCache::Options options;
  options.max_table_bytes = 3 * JobBytes(2);  // three jobs with pi_old and one pi_new
  JobTableCache cache(options);
  AddJob(cache, "a");
  AddJob(cache, "b");
  AddJob(cache, "c");
  cache.EvictLeastRecentlyUsed("c");
  EXPECT_TRUE(cache.Contains("a") && cache.Contains("b") && cache.Contains("c"))
      << "at the budget, not over";

  // A second pi_new version of c, while a lease holds the first, takes it a table over: a, the
  // least recently used, goes.
  const LeaseTables lease = *cache.Find("c", 1);
  SendDelta(cache, "c", Policy(states_, actions_, 1.0), 2, 1, {0});
  cache.EvictLeastRecentlyUsed("c");
  EXPECT_FALSE(cache.Contains("a"));
  EXPECT_TRUE(cache.Contains("b"));
  EXPECT_TRUE(cache.Contains("c"));

  // A fourth job takes them over again: b, now the least recently used, goes.
  AddJob(cache, "d");
  cache.EvictLeastRecentlyUsed("d");
  EXPECT_FALSE(cache.Contains("b"));
  EXPECT_TRUE(cache.Contains("c"));
  EXPECT_TRUE(cache.Contains("d"));
}

TEST_F(JobTableCacheTest, AVersionStillArrivingCountsInTheBudget) {
  JobTableCache::Options options;
  options.max_table_bytes = 2 * JobBytes(2);
  JobTableCache cache(options);
  AddJob(cache, "a");
  AddJob(cache, "b");
  cache.EvictLeastRecentlyUsed("b");
  EXPECT_TRUE(cache.Contains("a"));

  const SentRows sent(Policy(states_, actions_, 2.0), false, 2, -1, AllStates(states_), 8);
  ASSERT_FALSE(sent.chunks[0].last);
  ASSERT_TRUE(cache.ApplyPolicyRows("b", sent.chunks[0]).ok());
  EXPECT_TRUE(cache.MarkUsed("b"));
  cache.EvictLeastRecentlyUsed("b");
  EXPECT_FALSE(cache.Contains("a"));
  EXPECT_TRUE(cache.Contains("b"));
}

TEST_F(JobTableCacheTest, NeverEvictsTheJobItKeepsEvenAloneOverTheBudget) {
  JobTableCache::Options options;
  options.max_table_bytes = 1;
  JobTableCache cache(options);
  AddJob(cache, "a");
  cache.EvictLeastRecentlyUsed("a");
  EXPECT_TRUE(cache.Contains("a"));
  AddJob(cache, "b");
  cache.EvictLeastRecentlyUsed("b");
  EXPECT_FALSE(cache.Contains("a"));
  EXPECT_TRUE(cache.Contains("b"));
}

TEST_F(JobTableCacheTest, NeverEvictsTheJobItKeepsEvenWhenLeastRecentlyUsed) {
  JobTableCache::Options options;
  options.max_jobs = 1;
  JobTableCache cache(options);
  AddJob(cache, "a");
  AddJob(cache, "b");
  cache.EvictLeastRecentlyUsed("a");
  EXPECT_TRUE(cache.Contains("a"));
}

TEST_F(JobTableCacheTest, JobKnownOnlyFromPolicyRowsIsTheFirstToGo) {
  JobTableCache::Options options;
  options.max_jobs = 2;
  JobTableCache cache(options);
  AddJob(cache, "a");
  SendFull(cache, "z", Policy(states_, actions_, 0.0), true, 0);  // policy rows do not mark it used
  AddJob(cache, "b");
  cache.EvictLeastRecentlyUsed("b");
  EXPECT_TRUE(cache.Contains("a"));
  EXPECT_FALSE(cache.Contains("z"));
  EXPECT_TRUE(cache.Contains("b"));
}

TEST_F(JobTableCacheTest, TablesALeaseHoldsOutliveTheEvictionOfItsJob) {
  JobTableCache::Options options;
  options.max_jobs = 1;
  JobTableCache cache(options);
  AddJob(cache, "a");
  const std::optional<LeaseTables> in_flight = cache.Find("a", 1);
  ASSERT_TRUE(in_flight.has_value());
  const std::vector<double> values = Values(*in_flight->new_policy);

  AddJob(cache, "b");
  cache.EvictLeastRecentlyUsed("b");
  ASSERT_FALSE(cache.Contains("a"));
  EXPECT_FALSE(cache.Find("a", 1).has_value());
  EXPECT_EQ(in_flight->compiled->mdp().num_states(), states_);
  EXPECT_EQ(Values(*in_flight->new_policy), values);
  EXPECT_EQ(Values(*in_flight->old_policy),
            Values(rollout::PolicyCdf(Policy(states_, actions_, 0.0))));
}

}  // namespace
}  // namespace erpo::worker
