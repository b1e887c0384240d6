#include "server/policy_sync.h"

#include <cstdint>
#include <memory>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::server {
namespace {

using ::testing::ElementsAre;
using ::testing::ElementsAreArray;

// A 3-state, 2-action policy whose rows differ by `shift`.
envs::PolicyTable Policy(double shift) {
  envs::PolicyTable p = envs::PolicyTable::Uniform(3, 2);
  for (int s = 0; s < 3; ++s) {
    const double a = 0.1 * (s + 1) + shift;
    p.row(s)[0] = a;
    p.row(s)[1] = 1.0 - a;
  }
  return p;
}

// The job's delta of `rows` of `pi_new` to `version`.
std::shared_ptr<const PolicyRowsUpdate> Delta(const envs::PolicyTable& pi_new, int64_t version,
                                              const std::vector<int32_t>& rows) {
  return std::make_shared<const PolicyRowsUpdate>(DeltaRows(pi_new, version, rows));
}

TEST(PolicySyncTest, AWorkerGetsPiOldOnceAndPiNewInFullFirst) {
  PolicySync sync;
  const envs::PolicyTable pi_old = Policy(0.0);
  const envs::PolicyTable pi_new = Policy(0.05);
  const auto first = sync.UpdatesFor(1, "a", pi_old, pi_new, 0, nullptr, true);
  ASSERT_EQ(first.size(), 2u);
  EXPECT_TRUE(first[0]->old_policy);
  EXPECT_THAT(first[0]->rows, ElementsAre(0, 1, 2));
  EXPECT_THAT(first[0]->probabilities, ElementsAreArray(pi_old.data()));
  EXPECT_FALSE(first[1]->old_policy);
  EXPECT_EQ(first[1]->version, 0);
  EXPECT_EQ(first[1]->from_version, -1);
  EXPECT_THAT(first[1]->probabilities, ElementsAreArray(pi_new.data()));
  EXPECT_TRUE(sync.UpdatesFor(1, "a", pi_old, pi_new, 0, nullptr, true).empty()) << "already sent";
  EXPECT_EQ(sync.UpdatesFor(2, "a", pi_old, pi_new, 0, nullptr, true).size(), 2u) << "another worker";
  EXPECT_EQ(sync.UpdatesFor(1, "b", pi_old, pi_new, 0, nullptr, true).size(), 2u) << "another job";
}

TEST(PolicySyncTest, TheNextVersionIsADeltaOfTheChangedRowsInStateOrder) {
  PolicySync sync;
  const envs::PolicyTable pi_old = Policy(0.0);
  sync.UpdatesFor(1, "a", pi_old, Policy(0.05), 0, nullptr, true);
  envs::PolicyTable next = Policy(0.05);
  next.row(2)[0] = 0.9;
  next.row(2)[1] = 0.1;
  next.row(0)[0] = 0.2;
  next.row(0)[1] = 0.8;
  const std::vector<int32_t> changed = {2, 0};
  const auto delta = sync.UpdatesFor(1, "a", pi_old, next, 1, Delta(next, 1, changed), false);
  ASSERT_EQ(delta.size(), 1u);
  EXPECT_EQ(delta[0]->version, 1);
  EXPECT_EQ(delta[0]->from_version, 0);
  EXPECT_THAT(delta[0]->rows, ElementsAre(0, 2));
  EXPECT_THAT(delta[0]->probabilities, ElementsAre(0.2, 0.8, 0.9, 0.1));
}

TEST(PolicySyncTest, WorkersShareTheJobsDelta) {
  PolicySync sync;
  const envs::PolicyTable pi_old = Policy(0.0);
  for (uint64_t w : {1u, 2u}) sync.UpdatesFor(w, "a", pi_old, Policy(0.05), 0, nullptr, true);
  const std::vector<int32_t> changed = {2, 1};
  const auto built = Delta(Policy(0.1), 1, changed);
  EXPECT_THAT(built->rows, ElementsAre(1, 2)) << "in state order";
  const auto one = sync.UpdatesFor(1, "a", pi_old, Policy(0.1), 1, built, false);
  const auto two = sync.UpdatesFor(2, "a", pi_old, Policy(0.1), 1, built, false);
  ASSERT_EQ(one.size(), 1u);
  ASSERT_EQ(two.size(), 1u);
  EXPECT_EQ(one[0], built) << "the same rows, not a copy";
  EXPECT_EQ(two[0], built);
}

TEST(PolicySyncTest, ADeltaOfAnotherVersionIsNotSent) {
  PolicySync sync;
  const envs::PolicyTable pi_old = Policy(0.0);
  sync.UpdatesFor(1, "a", pi_old, Policy(0.05), 0, nullptr, true);
  const auto sent = sync.UpdatesFor(1, "a", pi_old, Policy(0.1), 1, Delta(Policy(0.1), 7, {1}), false);
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_EQ(sent[0]->from_version, -1) << "pi_new whole";
  EXPECT_EQ(sent[0]->version, 1);
}

TEST(PolicySyncTest, AWorkerThatSkippedAVersionOrAnUpdateOfEveryRowGetsFullRows) {
  PolicySync sync;
  const envs::PolicyTable pi_old = Policy(0.0);
  sync.UpdatesFor(1, "a", pi_old, Policy(0.05), 0, nullptr, true);
  const std::vector<int32_t> changed = {1};
  const auto skipped = sync.UpdatesFor(1, "a", pi_old, Policy(0.1), 2, Delta(Policy(0.1), 2, changed), false);
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_EQ(skipped[0]->from_version, -1);
  EXPECT_EQ(skipped[0]->rows.size(), 3u);
  const auto all = sync.UpdatesFor(1, "a", pi_old, Policy(0.15), 3, Delta(Policy(0.15), 3, changed), true);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0]->from_version, -1);
}

TEST(PolicySyncTest, ForgottenWorkersAndJobsAreSentEverythingAgain) {
  PolicySync sync;
  const envs::PolicyTable pi_old = Policy(0.0);
  const envs::PolicyTable pi_new = Policy(0.05);
  for (uint64_t w : {1u, 2u}) {
    for (const char* job : {"a", "b"}) sync.UpdatesFor(w, job, pi_old, pi_new, 0, nullptr, true);
  }
  sync.Forget(1, "a");
  EXPECT_EQ(sync.UpdatesFor(1, "a", pi_old, pi_new, 0, nullptr, true).size(), 2u);
  EXPECT_TRUE(sync.UpdatesFor(1, "b", pi_old, pi_new, 0, nullptr, true).empty());
  sync.ForgetJob("b");
  EXPECT_EQ(sync.UpdatesFor(2, "b", pi_old, pi_new, 0, nullptr, true).size(), 2u);
  sync.ForgetWorker(2);
  EXPECT_EQ(sync.UpdatesFor(2, "a", pi_old, pi_new, 0, nullptr, true).size(), 2u);
}

}  // namespace
}  // namespace erpo::server
