#include "experiments/domain_randomisation.h"

#include <string>

#include "envs/catalogue.h"
#include "envs/environment.h"
#include "gtest/gtest.h"

namespace erpo::experiments {
namespace {

envs::Environment Catalogue(const std::string& name) {
  auto entry = envs::FindCatalogueEntry(name);
  EXPECT_TRUE(entry.ok()) << entry.status();
  auto env = envs::BuildEnvironment((*entry)->spec);
  EXPECT_TRUE(env.ok()) << env.status();
  return *std::move(env);
}

// How many (state, action) pairs of `a` and `b` have different outcomes.
int DifferingPairs(const envs::TabularMdp& a, const envs::TabularMdp& b) {
  int differing = 0;
  for (int s = 0; s < a.num_states(); ++s) {
    for (int act = 0; act < a.num_actions(); ++act) {
      const auto x = a.outcomes(s, act);
      const auto y = b.outcomes(s, act);
      bool same = x.size() == y.size();
      for (size_t i = 0; same && i < x.size(); ++i) {
        same = x[i].next_state == y[i].next_state && x[i].terminal == y[i].terminal &&
               x[i].probability == y[i].probability;
      }
      differing += same ? 0 : 1;
    }
  }
  return differing;
}

TEST(DomainRandomisationTest, VariantsKeepTheShapeAndDiffer) {
  for (const char* name :
       {"frozenlake/base", "cliffwalking/base", "taxi/base", "distshift/base", "wallslava/base"}) {
    SCOPED_TRACE(name);
    const envs::Environment base = Catalogue(name);
    auto variants = RandomisedVariants(base, {.density = 0.1, .variants = 8, .seed = 3});
    ASSERT_TRUE(variants.ok()) << variants.status();
    ASSERT_EQ(variants->size(), 8u);
    int changed = 0;
    for (const auto& v : *variants) {
      EXPECT_EQ(v->num_states(), base.mdp.num_states());
      EXPECT_EQ(v->num_actions(), base.mdp.num_actions());
      EXPECT_EQ(v->max_steps(), base.mdp.max_steps());
      changed += DifferingPairs(*v, base.mdp) > 0 ? 1 : 0;
    }
    EXPECT_GE(changed, 6);  // at density 0.1 nearly every draw adds some obstacle
    EXPECT_GT(DifferingPairs(*(*variants)[0], *(*variants)[1]), 0);
  }
}

TEST(DomainRandomisationTest, ZeroDensityGivesTheBase) {
  const envs::Environment base = Catalogue("frozenlake/base");
  auto variants = RandomisedVariants(base, {.density = 0.0, .variants = 2, .seed = 1});
  ASSERT_TRUE(variants.ok()) << variants.status();
  EXPECT_EQ(DifferingPairs(*(*variants)[0], base.mdp), 0);
}

TEST(DomainRandomisationTest, IsDeterministicInTheSeed) {
  const envs::Environment base = Catalogue("distshift/base");
  auto a = RandomisedVariants(base, {.density = 0.15, .variants = 3, .seed = 9});
  auto b = RandomisedVariants(base, {.density = 0.15, .variants = 3, .seed = 9});
  auto c = RandomisedVariants(base, {.density = 0.15, .variants = 3, .seed = 10});
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  for (int i = 0; i < 3; ++i) EXPECT_EQ(DifferingPairs(*(*a)[i], *(*b)[i]), 0);
  EXPECT_GT(DifferingPairs(*(*a)[0], *(*c)[0]), 0);
}

TEST(DomainRandomisationTest, DensityRaisesTheObstacleCount) {
  const envs::Environment base = Catalogue("frozenlake/base");
  auto sparse = RandomisedVariants(base, {.density = 0.02, .variants = 16, .seed = 5});
  auto dense = RandomisedVariants(base, {.density = 0.2, .variants = 16, .seed = 5});
  ASSERT_TRUE(sparse.ok() && dense.ok());
  int sparse_dead = 0, dense_dead = 0;
  for (int i = 0; i < 16; ++i) {
    for (int s = 0; s < base.mdp.num_states(); ++s) {
      sparse_dead += (*sparse)[i]->is_live(s) ? 0 : 1;
      dense_dead += (*dense)[i]->is_live(s) ? 0 : 1;
    }
  }
  EXPECT_GT(dense_dead, sparse_dead + 16);
}

TEST(DomainRandomisationTest, RefusesBadOptions) {
  const envs::Environment base = Catalogue("frozenlake/base");
  auto bad = RandomisedVariants(base, {.density = 0.9});
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("dr_density"), absl::string_view::npos);
  EXPECT_FALSE(RandomisedVariants(base, {.variants = 0}).ok());
}

}  // namespace
}  // namespace erpo::experiments
