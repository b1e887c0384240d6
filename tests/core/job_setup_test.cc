#include "core/job_setup.h"

#include <string>
#include <utility>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::core {
namespace {

using ::testing::HasSubstr;

// A CliffWalking spec with the given fall penalty and step cap.
std::string CliffSpec(const std::string& penalty, const std::string& max_steps) {
  return "family: cliffwalking\ncliff_penalty: " + penalty + "\nmax_steps: " + max_steps +
         "\nmap:\n............\n............\n............\nSCCCCCCCCCCG\n";
}

absl::StatusOr<AdaptationSetup> PrepareOn(const std::string& spec) {
  AdaptationRequest request;
  request.env_name = "spec";
  auto env = BuildEnvironmentFrom({"", spec});
  if (!env.ok()) return env.status();
  request.env = *env;
  request.base_name = "cliffwalking/base";
  request.base_env = *BuildEnvironmentFrom({"cliffwalking/base", ""});
  return PrepareAdaptation(std::move(request));
}

// Regression: returns beyond FixedSum's range (|x| < 2^30) gave a wrong mean return in process
// and a job the coordinator re-offered forever (every result rejected). Such an environment is
// refused before anything runs, naming the bound.
TEST(JobSetupTest, ReturnsBeyondTheExactSumsRangeAreRefused) {
  auto refused = PrepareOn(CliffSpec("-1000000", "100000"));
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("2^30"));
  EXPECT_THAT(refused.status().message(), HasSubstr("max_steps 100000"));
  // Just inside the range: -1000 x 1000 steps.
  auto accepted = PrepareOn(CliffSpec("-1000", "1000"));
  EXPECT_TRUE(accepted.ok()) << accepted.status();
}

TEST(JobSetupTest, BaseOfAnotherSizeIsRefusedNamingBothSizes) {
  AdaptationRequest request;
  request.env_name = "frozenlake/level1";
  request.env = *BuildEnvironmentFrom({"frozenlake/level1", ""});
  request.base_name = "taxi/base";
  request.base_env = *BuildEnvironmentFrom({"taxi/base", ""});
  auto refused = PrepareAdaptation(std::move(request));
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("500 states x 6 actions"));
}

}  // namespace
}  // namespace erpo::core
