#include "envs/policy_table.h"

#include <cmath>
#include <limits>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::envs {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

TEST(PolicyTableTest, UniformRowsAreDistributions) {
  const PolicyTable policy = PolicyTable::Uniform(3, 4);
  EXPECT_EQ(policy.num_states(), 3);
  EXPECT_EQ(policy.num_actions(), 4);
  EXPECT_EQ(policy.data().size(), 12u);
  EXPECT_THAT(policy.row(2), ElementsAre(0.25, 0.25, 0.25, 0.25));
  EXPECT_TRUE(policy.Validate(3, 4).ok());
}

TEST(PolicyTableTest, DeterministicPutsAllMassOnTheAction) {
  const PolicyTable policy = PolicyTable::Deterministic(3, std::vector<int>{2, 0});
  EXPECT_EQ(policy.num_states(), 2);
  EXPECT_THAT(policy.row(0), ElementsAre(0.0, 0.0, 1.0));
  EXPECT_THAT(policy.row(1), ElementsAre(1.0, 0.0, 0.0));
  EXPECT_THAT(policy.GreedyActions(), ElementsAre(2, 0));
}

TEST(PolicyTableTest, RowMajorAccess) {
  PolicyTable policy(2, 3);
  policy(1, 2) = 0.5;
  EXPECT_EQ(policy.data()[1 * 3 + 2], 0.5);
  policy.row(0)[1] = 0.25;
  EXPECT_EQ(policy(0, 1), 0.25);
}

TEST(PolicyTableTest, GreedyTakesTheLowestActionOnTies) {
  PolicyTable policy(2, 3);
  policy(0, 0) = 0.2;
  policy(0, 1) = 0.4;
  policy(0, 2) = 0.4;  // tie between 1 and 2: 1
  policy(1, 2) = 1.0;
  EXPECT_THAT(policy.GreedyActions(), ElementsAre(1, 2));
  EXPECT_THAT(PolicyTable::Uniform(1, 5).GreedyActions(), ElementsAre(0));
}

TEST(PolicyTableTest, ValidateNamesWhatIsWrong) {
  EXPECT_THAT(PolicyTable::Uniform(3, 4).Validate(3, 5).message(), HasSubstr("shape [3, 4]"));
  EXPECT_THAT(PolicyTable::Uniform(3, 4).Validate(2, 4).message(), HasSubstr("[2, 4]"));

  PolicyTable negative = PolicyTable::Uniform(2, 2);
  negative(1, 0) = -0.5;
  negative(1, 1) = 1.5;
  EXPECT_THAT(negative.Validate(2, 2).message(), HasSubstr("state 1 action 0"));

  PolicyTable nan = PolicyTable::Uniform(2, 2);
  nan(0, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(nan.Validate(2, 2).message(), HasSubstr("state 0 action 1"));

  PolicyTable short_row = PolicyTable::Uniform(2, 2);
  short_row(1, 1) = 0.4;
  EXPECT_THAT(short_row.Validate(2, 2).message(), HasSubstr("state 1 sums to 0.9"));

  // Within the tolerance: fine.
  PolicyTable close = PolicyTable::Uniform(1, 2);
  close(0, 0) += 1e-8;
  EXPECT_TRUE(close.Validate(1, 2).ok());
  EXPECT_FALSE(close.Validate(1, 2, 1e-10).ok());
}

}  // namespace
}  // namespace erpo::envs
