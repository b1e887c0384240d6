#include "server/job_codec.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::server {
namespace {

// Regression (found by tests/fuzz job_spec): a stored job request with a field of the wrong
// type ("preset": 5) made DecodeJobRequest throw json's type_error, which terminated the
// coordinator in JobManager::Open instead of failing that one job.
TEST(JobRequestCodingTest, StoredRequestWithAFieldOfTheWrongTypeIsDataLoss) {
  const char* const texts[] = {
      R"({"env": {"catalogue_name": "frozenlake/level1"}, "preset": 5})",
      R"({"env": 5})",
      R"({"env": {"catalogue_name": "x"}, "base_policy": {"states": "two"}})",
      R"({"env": {"catalogue_name": "x"}, "params": {"alpha": 1.5}})",
      R"({"env": {"catalogue_name": "x"}, "seed": "one"})",
  };
  for (const char* text : texts) {
    auto request = DecodeJobRequest(text);
    EXPECT_EQ(request.status().code(), absl::StatusCode::kDataLoss) << text;
  }
}

TEST(JobRequestCodingTest, RequestRoundTripsExactly) {
  JobRequest request;
  request.env.catalogue_name = "taxi/level2";
  request.base_env = core::EnvironmentSource{"", "family: frozenlake\nmap:\nSF\nFG\n"};
  request.base_policy = envs::PolicyTable::Uniform(4, 4);
  request.preset = "paper";
  request.params = {{"alpha", "1.5"}, {"batch_size", "60"}};
  request.seed = 12345678901234567ull;
  request.evaluate = true;
  request.eval_every = 25;
  auto decoded = DecodeJobRequest(EncodeJobRequest(request));
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->env.catalogue_name, "taxi/level2");
  ASSERT_TRUE(decoded->base_env.has_value());
  EXPECT_EQ(decoded->base_env->spec_text, request.base_env->spec_text);
  ASSERT_TRUE(decoded->base_policy.has_value());
  EXPECT_EQ(decoded->base_policy->data(), request.base_policy->data());
  EXPECT_EQ(decoded->preset, "paper");
  EXPECT_EQ(decoded->params, request.params);
  EXPECT_EQ(decoded->seed, request.seed);
  EXPECT_TRUE(decoded->evaluate);
  EXPECT_EQ(decoded->eval_every, 25);
}

// Specs stored before eval_every was on the wire decode as auto.
TEST(JobRequestCodingTest, AStoredSpecWithoutEvalEveryIsAuto) {
  auto decoded = DecodeJobRequest(R"({"env": {"catalogue_name": "taxi/level2"}, "evaluate": true})");
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->eval_every, 0);
}

}  // namespace
}  // namespace erpo::server
