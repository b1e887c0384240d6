#include "server/lease_scheduler.h"

#include <optional>
#include <set>
#include <string>
#include <vector>

#include "gtest/gtest.h"

namespace erpo::server {
namespace {

using Outcome = LeaseScheduler::Outcome;

constexpr absl::Duration kTimeout = absl::Seconds(60);

// Shards of `count` episodes each, `n` of them.
std::vector<rollout::Shard> Shards(int n, int64_t count = 10) {
  std::vector<rollout::Shard> shards;
  for (int i = 0; i < n; ++i) shards.push_back({i * count, count});
  return shards;
}

// A scheduler, a fake clock that only moves when a test moves it, and helpers on both.
class LeaseSchedulerTest : public ::testing::Test {
 protected:
  LeaseScheduler scheduler_{kTimeout};
  absl::Time now_ = absl::FromUnixSeconds(1'000'000);

  std::optional<LeaseScheduler::Lease> Take(uint64_t worker) { return scheduler_.Take(worker, now_); }
  Outcome Accept(const LeaseScheduler::Lease& lease) {
    return scheduler_.Complete(lease.worker, lease.id, lease.iteration, /*fits=*/true, now_);
  }
  // Takes every lease the worker can take now.
  std::vector<LeaseScheduler::Lease> TakeAll(uint64_t worker) {
    std::vector<LeaseScheduler::Lease> leases;
    while (auto lease = Take(worker)) leases.push_back(*lease);
    return leases;
  }
};

TEST_F(LeaseSchedulerTest, ShardsAreLeasedInOrderRoundRobinAcrossJobs) {
  scheduler_.AddWorker(1, 4);
  scheduler_.AddJob("a");
  scheduler_.AddJob("b");
  scheduler_.BeginIteration("a", 0, Shards(2));
  scheduler_.BeginIteration("b", 0, Shards(2));
  std::vector<std::string> jobs;
  std::vector<int> shards;
  for (auto& lease : TakeAll(1)) {
    jobs.push_back(lease.job_id);
    shards.push_back(lease.shard);
  }
  EXPECT_EQ(jobs, (std::vector<std::string>{"a", "b", "a", "b"}));
  EXPECT_EQ(shards, (std::vector<int>{0, 0, 1, 1}));
}

TEST_F(LeaseSchedulerTest, AWorkerHoldsAtMostFourLeasesASlot) {
  scheduler_.AddWorker(1, 2);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(20));
  EXPECT_EQ(TakeAll(1).size(), 8u);
  EXPECT_EQ(scheduler_.outstanding_leases(), 8u);
}

TEST_F(LeaseSchedulerTest, ShardsSpreadOverFreeSlotsBeforeAnyWorkerQueuesAhead) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddWorker(2, 2);
  scheduler_.AddWorker(3, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(10));
  const uint64_t before = scheduler_.work_generation();
  EXPECT_EQ(TakeAll(1).size(), 1u) << "workers 2 and 3 have free slots";
  EXPECT_EQ(TakeAll(2).size(), 2u) << "worker 3 has a free slot";
  EXPECT_EQ(scheduler_.work_generation(), before);
  ASSERT_TRUE(Take(3).has_value());
  EXPECT_NE(scheduler_.work_generation(), before) << "the last free slot taken wakes the others";
  // Once every slot holds a lease, each queues ahead, up to four a slot.
  EXPECT_EQ(TakeAll(3).size(), 3u);
  EXPECT_EQ(TakeAll(1).size(), 3u);
  EXPECT_FALSE(Take(2).has_value()) << "all ten shards are leased";
}

TEST_F(LeaseSchedulerTest, ASilentOrBackingOffWorkersFreeSlotDoesNotHoldOthersBack) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddWorker(2, 1);
  scheduler_.AddWorker(3, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(1));
  scheduler_.Fail(2, Take(2)->id, now_);  // worker 2 backs off from job a
  const auto lease = *Take(3);
  scheduler_.Expire(lease.deadline);  // worker 3 is silent now
  scheduler_.BeginIteration("a", 1, Shards(4));
  EXPECT_EQ(TakeAll(1).size(), 4u) << "only worker 1 can take job a's shards";
}

TEST_F(LeaseSchedulerTest, AnAcceptedResultEndsTheShardAndTheOtherCopyIsStale) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddWorker(2, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(2));
  const auto slow = *Take(1);  // shard 0, held
  const auto fast = *Take(2);  // shard 1
  now_ += absl::Milliseconds(10);
  EXPECT_EQ(Accept(fast), Outcome::kAccepted);
  // Nothing pending, the iteration half done, shard 0 held far longer than the mean (10 ms):
  // the idle worker takes a copy of it.
  now_ += absl::Milliseconds(100);
  const auto copy = Take(2);
  ASSERT_TRUE(copy.has_value());
  EXPECT_EQ(copy->shard, slow.shard);
  EXPECT_EQ(scheduler_.counters().leases_duplicated, 1);
  EXPECT_EQ(Accept(*copy), Outcome::kAccepted);  // the first result wins
  EXPECT_EQ(Accept(slow), Outcome::kStale);
  EXPECT_EQ(scheduler_.outstanding_leases(), 0u);
}

TEST_F(LeaseSchedulerTest, NoCopyBeforeTheIterationIsHalfDoneOrThePatienceIsOver) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddWorker(2, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(3));
  Take(1);
  const auto second = *Take(2);
  const auto third = *Take(2);
  now_ += absl::Milliseconds(20);
  EXPECT_EQ(Accept(second), Outcome::kAccepted);
  EXPECT_FALSE(Take(2).has_value()) << "worker 2 is not idle";
  EXPECT_EQ(Accept(third), Outcome::kAccepted);
  // Two of three done in 20 ms each: patience is max(50 ms, 3 x 20 ms) from shard 0's offer.
  now_ += absl::Milliseconds(30);  // 50 ms since the offer
  EXPECT_FALSE(Take(2).has_value());
  now_ += absl::Milliseconds(15);  // 65 ms
  EXPECT_TRUE(Take(2).has_value());
  EXPECT_FALSE(Take(1).has_value()) << "a worker does not copy a shard it holds";
}

TEST_F(LeaseSchedulerTest, AnExpiredLeaseIsOfferedAgainAndItsWorkerIsSilentUntilHeard) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddWorker(2, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(1));
  const auto held = *Take(1);
  now_ += kTimeout - absl::Milliseconds(1);
  scheduler_.Expire(now_);
  EXPECT_FALSE(Take(2).has_value()) << "not expired yet";
  now_ += absl::Milliseconds(1);
  scheduler_.Expire(now_);
  EXPECT_EQ(scheduler_.counters().leases_reoffered, 1);
  EXPECT_EQ(scheduler_.outstanding_leases(), 0u);
  EXPECT_EQ(Accept(held), Outcome::kStale) << "the late result of an expired lease";
  // The frozen worker gets nothing, not even its own shard back, until it speaks.
  EXPECT_FALSE(Take(1).has_value());
  scheduler_.Heard(1);
  const auto again = Take(1);
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(again->shard, held.shard);
}

TEST_F(LeaseSchedulerTest, ARejectedResultPutsTheShardBackAtTheFront) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(3));
  const auto first = *Take(1);
  EXPECT_EQ(scheduler_.Complete(1, first.id, first.iteration, /*fits=*/false, now_), Outcome::kRejected);
  EXPECT_EQ(Take(1)->shard, first.shard);
}

// Regression: a result for another policy version than its lease's (one above it) ended the
// lease without offering the shard again, and the job stalled for good.
TEST_F(LeaseSchedulerTest, AResultForAnotherPolicyVersionIsStaleAndTheShardOfferedAgain) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddWorker(2, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 3, Shards(1));
  const auto lease = *Take(1);
  EXPECT_EQ(scheduler_.Complete(1, lease.id, lease.iteration + 1, /*fits=*/true, now_), Outcome::kStale);
  scheduler_.RemoveWorker(1);
  const auto again = Take(2);
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(again->shard, lease.shard);
  EXPECT_EQ(Accept(*again), Outcome::kAccepted);
}

TEST_F(LeaseSchedulerTest, AFailedLeaseBacksTheWorkerOffDoublingUntilAResultIsAccepted) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(2));
  absl::Duration expected = absl::Milliseconds(10);
  for (int failure = 0; failure < 4; ++failure) {
    const auto lease = Take(1);
    ASSERT_TRUE(lease.has_value()) << "failure " << failure;
    ASSERT_EQ(scheduler_.Fail(1, lease->id, now_), std::optional<std::string>("a"));
    now_ += expected - absl::Milliseconds(1);
    EXPECT_FALSE(Take(1).has_value()) << "backing off after failure " << failure;
    now_ += absl::Milliseconds(1);
    expected *= 2;
  }
  const auto lease = *Take(1);
  EXPECT_EQ(Accept(lease), Outcome::kAccepted);
  const auto next = *Take(1);  // the back-off is over: the next failure waits 10 ms again
  ASSERT_TRUE(scheduler_.Fail(1, next.id, now_).has_value());
  now_ += absl::Milliseconds(10);
  EXPECT_TRUE(Take(1).has_value());
  EXPECT_FALSE(scheduler_.Fail(1, 12345, now_).has_value()) << "no such lease";
}

// A straggler's copy that fails after its iteration is over ends quietly: no back-off (and the
// manager resends nothing), and its slot is free.
TEST_F(LeaseSchedulerTest, AStaleLeaseThatFailsEndsWithoutBackOff) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(2));
  const auto first = *Take(1);
  const auto second = *Take(1);
  ASSERT_EQ(Accept(first), Outcome::kAccepted);
  scheduler_.EndIteration("a");
  scheduler_.BeginIteration("a", 1, Shards(1));
  EXPECT_EQ(scheduler_.Fail(1, second.id, now_), std::nullopt);
  EXPECT_EQ(scheduler_.outstanding_leases(), 0u);
  EXPECT_TRUE(Take(1).has_value()) << "not backing off";
}

TEST_F(LeaseSchedulerTest, AnotherWorkerTakesAFailedShardAtOnce) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddWorker(2, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(1));
  const auto lease = *Take(1);
  scheduler_.Fail(1, lease.id, now_);
  EXPECT_FALSE(Take(1).has_value());
  EXPECT_EQ(Take(2)->shard, lease.shard);
}

TEST_F(LeaseSchedulerTest, ARemovedWorkersLeasesAreOfferedAgain) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(3));
  const std::vector<LeaseScheduler::Lease> held = TakeAll(1);
  ASSERT_EQ(held.size(), 3u);
  scheduler_.AddWorker(2, 1);
  scheduler_.RemoveWorker(1);
  EXPECT_EQ(scheduler_.counters().leases_reoffered, 3);
  std::set<int> shards;
  for (const auto& lease : TakeAll(2)) shards.insert(lease.shard);
  EXPECT_EQ(shards, (std::set<int>{0, 1, 2}));
  EXPECT_EQ(Accept(held[0]), Outcome::kStale) << "a removed worker's result";
}

TEST_F(LeaseSchedulerTest, ARemovedJobsLeasesEndAndFreeTheirWorkersSlots) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddJob("a");
  scheduler_.AddJob("b");
  scheduler_.BeginIteration("a", 0, Shards(4));
  const std::vector<LeaseScheduler::Lease> held = TakeAll(1);
  ASSERT_EQ(held.size(), 4u);
  scheduler_.RemoveJob("a");
  EXPECT_EQ(scheduler_.outstanding_leases(), 0u);
  EXPECT_EQ(Accept(held[0]), Outcome::kStale);
  scheduler_.BeginIteration("b", 0, Shards(4));
  EXPECT_EQ(TakeAll(1).size(), 4u) << "the slots of job a's leases are free again";
}

TEST_F(LeaseSchedulerTest, AnIterationOverMakesItsLeasesStaleWithoutOfferingThemAgain) {
  scheduler_.AddWorker(1, 1);
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(2));
  const auto lease = *Take(1);
  scheduler_.EndIteration("a");
  EXPECT_EQ(scheduler_.Current(1, lease.id), nullptr);
  EXPECT_EQ(Accept(lease), Outcome::kStale);
  EXPECT_EQ(scheduler_.counters().leases_reoffered, 0);
  EXPECT_FALSE(Take(1).has_value());
  // The next iteration's shards, and a lease of the old one coming back late, do not mix.
  scheduler_.BeginIteration("a", 1, Shards(1));
  const auto next = *Take(1);
  EXPECT_EQ(next.iteration, 1);
  EXPECT_NE(scheduler_.Current(1, next.id), nullptr);
  EXPECT_EQ(scheduler_.Current(2, next.id), nullptr) << "not worker 2's lease";
}

TEST_F(LeaseSchedulerTest, TheWorkGenerationMovesWhenWorkMayHaveAppeared) {
  uint64_t seen = scheduler_.work_generation();
  auto moved = [&] {
    const bool changed = scheduler_.work_generation() != seen;
    seen = scheduler_.work_generation();
    return changed;
  };
  scheduler_.AddWorker(1, 1);
  EXPECT_TRUE(moved());
  scheduler_.AddJob("a");
  scheduler_.BeginIteration("a", 0, Shards(2));
  EXPECT_TRUE(moved());
  const auto lease = *Take(1);
  EXPECT_FALSE(moved()) << "taking a lease adds no work";
  scheduler_.Heard(1);
  EXPECT_FALSE(moved()) << "a worker that was not silent";
  EXPECT_EQ(scheduler_.Complete(1, lease.id, lease.iteration, false, now_), Outcome::kRejected);
  EXPECT_TRUE(moved()) << "its shard is pending again";
}

// Where an iteration is sampled: here when small, or when its changed rows would cost the
// workers more to receive than they save; leased when large, the more readily the more slots.
TEST(LeasingCostsLessTest, SmallIterationsAndLargeDeltasStayLargeIterationsGoToManyWorkers) {
  EXPECT_FALSE(LeasingCostsLess(1'000'000, 10, 4, /*workers=*/0, /*slots=*/0, /*here_threads=*/1)) << "no worker";
  EXPECT_FALSE(LeasingCostsLess(20, 20, 4, 2, 2, 1)) << "a 10x10 map's iteration";
  EXPECT_FALSE(LeasingCostsLess(45'000, 10'000, 4, 2, 2, 1)) << "a 316x316 map's, two workers";
  EXPECT_TRUE(LeasingCostsLess(675'000, 67'000, 4, 2, 2, 1)) << "a 1000x1000 map's, two workers";
  EXPECT_TRUE(LeasingCostsLess(675'000, 67'000, 4, 8, 32, 1)) << "and eight workers of four slots";
  EXPECT_FALSE(LeasingCostsLess(675'000, 1'000'000, 4, 2, 2, 1)) << "every row changed";
  // More slots make leasing cheaper; more threads here, sampling here.
  EXPECT_FALSE(LeasingCostsLess(100'000, 1'000, 4, 1, 1, 1));
  EXPECT_TRUE(LeasingCostsLess(100'000, 1'000, 4, 1, 4, 1));
  EXPECT_FALSE(LeasingCostsLess(675'000, 67'000, 4, 2, 2, /*here_threads=*/2))
      << "a 1000x1000 map's, two one-slot workers against two cores here";
  EXPECT_TRUE(LeasingCostsLess(675'000, 67'000, 4, 8, 32, 2)) << "against eight workers of four slots";
  EXPECT_EQ(LeasingCostsLess(100'000, 1'000, 4, 1, 4, 0), LeasingCostsLess(100'000, 1'000, 4, 1, 4, 1))
      << "no thread counts as one";
}

}  // namespace
}  // namespace erpo::server
