// A table-environment copy of a catalogue level (what `erpo envs --export` writes) adapts to the
// same policy bit for bit as the level itself, in both fitness modes, with the same episodes
// (the same env steps and batch returns every iteration).
#include "core/adaptation_job.h"
#include "envs/table_environment.h"
#include "gtest/gtest.h"
#include "tests/core/job_helpers.h"

namespace erpo::core {
namespace {

using testing_jobs::BitIdentical;
using testing_jobs::CatalogueMdp;
using testing_jobs::OptimalPolicyOf;
using testing_jobs::RunJob;

std::shared_ptr<const envs::TabularMdp> TableCopy(const envs::TabularMdp& mdp, bool json) {
  const envs::TableEnvironment table = envs::TableOf(mdp);
  auto read = envs::ReadTable(json ? envs::WriteTableGymJson(table) : envs::WriteTableNpz(table));
  EXPECT_TRUE(read.ok()) << read.status();
  auto copy = envs::CompileTable(*read);
  EXPECT_TRUE(copy.ok()) << copy.status();
  return std::make_shared<const envs::TabularMdp>(*std::move(copy));
}

TEST(TableCopyTest, AdaptsToTheSamePolicyAsTheCatalogueLevel) {
  auto level = CatalogueMdp("frozenlake/level3");
  auto base = CatalogueMdp("frozenlake/base");
  ASSERT_NE(level, nullptr);
  const envs::PolicyTable pi_old = OptimalPolicyOf("frozenlake/base");
  for (const char* preset : {"default-stochastic", "mc-stochastic"}) {
    for (const bool json : {false, true}) {
      SCOPED_TRACE(std::string(preset) + (json ? " json" : " npz"));
      auto params = ErpoPreset(preset);
      ASSERT_TRUE(params.ok());
      auto copy = TableCopy(*level, json);
      auto base_copy = TableCopy(*base, json);
      const auto original = RunJob(level, pi_old, *params, 2, 12, std::nullopt, nullptr, base);
      const auto copied = RunJob(copy, pi_old, *params, 2, 12, std::nullopt, nullptr, base_copy);
      ASSERT_EQ(original.records.size(), copied.records.size());
      for (size_t i = 0; i < original.records.size(); ++i) {
        EXPECT_EQ(original.records[i].env_steps, copied.records[i].env_steps) << i;
        EXPECT_EQ(original.records[i].mean_return, copied.records[i].mean_return) << i;
      }
      EXPECT_TRUE(BitIdentical(original.pi_train, copied.pi_train));
      EXPECT_TRUE(BitIdentical(original.pi_new, copied.pi_new));
    }
  }
}

}  // namespace
}  // namespace erpo::core
