#include "envs/catalogue.h"

#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_replace.h"
#include "envs/environment.h"
#include "envs/oracle.h"
#include "envs/shift_metrics.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::envs {
namespace {

using ::testing::HasSubstr;
using testing_helpers::CatalogueEnvironment;

// envs/catalogue/INDEX, in display order.
const std::vector<std::string>& IndexNames() {
  static const auto* names = new std::vector<std::string>{
      "frozenlake/base",        "frozenlake/level1",   "frozenlake/level2",
      "frozenlake/level3",      "cliffwalking/base",   "cliffwalking/level1",
      "cliffwalking/level2",    "cliffwalking/level3", "taxi/base",
      "taxi/level1",            "taxi/level2",         "taxi/level3",
      "distshift/base",         "distshift/level1",    "distshift/level2",
      "distshift/level3",       "wallslava/base",      "wallslava/level1",
      "wallslava/level2",       "wallslava/level3",    "gridworld/100x100-base",
      "gridworld/100x100",      "gridworld/1000x1000-base", "gridworld/1000x1000",
  };
  return *names;
}

// The five families with a base and levels 1-3.
const char* const kLevelFamilies[] = {"frozenlake", "cliffwalking", "taxi", "distshift",
                                      "wallslava"};

TEST(CatalogueTest, ListsTheIndexInOrder) {
  std::vector<std::string> names;
  for (const CatalogueEntry& entry : BuiltinCatalogue()) names.push_back(entry.name);
  EXPECT_EQ(names, IndexNames());
}

TEST(CatalogueTest, EveryEntryBuilds) {
  for (const std::string& name : IndexNames()) {
    auto entry = FindCatalogueEntry(name);
    ASSERT_TRUE(entry.ok()) << entry.status();
    EXPECT_EQ((*entry)->name, name);
    EXPECT_FALSE((*entry)->spec.description.empty()) << name;
    auto env = BuildEnvironment((*entry)->spec);
    ASSERT_TRUE(env.ok()) << name << ": " << env.status();
    EXPECT_GT(env->mdp.num_live_states(), 0) << name;
  }
}

TEST(CatalogueTest, EveryLevelsBaseIsAnEarlierBaseOfTheSameFamilyAndShape) {
  std::map<std::string, size_t> position;
  for (size_t i = 0; i < IndexNames().size(); ++i) position[IndexNames()[i]] = i;
  int levels = 0;
  for (const CatalogueEntry& entry : BuiltinCatalogue()) {
    if (entry.spec.base.empty()) continue;
    ++levels;
    SCOPED_TRACE(entry.name);
    auto base = FindCatalogueEntry(entry.spec.base);
    ASSERT_TRUE(base.ok()) << base.status();
    EXPECT_TRUE((*base)->spec.base.empty()) << "a base has no base of its own";
    EXPECT_EQ((*base)->spec.family, entry.spec.family);
    EXPECT_LT(position.at(entry.spec.base), position.at(entry.name));
    if (entry.name.find("1000x1000") != std::string::npos) continue;  // built elsewhere
    const Environment* level_env = CatalogueEnvironment(entry.name);
    const Environment* base_env = CatalogueEnvironment(entry.spec.base);
    ASSERT_TRUE(level_env != nullptr && base_env != nullptr);
    EXPECT_EQ(level_env->mdp.num_states(), base_env->mdp.num_states());
    EXPECT_EQ(level_env->mdp.num_actions(), base_env->mdp.num_actions());
    EXPECT_EQ(level_env->mdp.max_steps(), base_env->mdp.max_steps());
  }
  EXPECT_EQ(levels, 5 * 3 + 2);
}

TEST(CatalogueTest, UnknownNameListsTheNames) {
  auto entry = FindCatalogueEntry("frozenlake/level9");
  ASSERT_FALSE(entry.ok());
  EXPECT_EQ(entry.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(entry.status().message(),
              ::testing::AllOf(HasSubstr("'frozenlake/level9'"), HasSubstr("frozenlake/level3"),
                               HasSubstr("gridworld/1000x1000")));
}

TEST(CatalogueTest, ShiftGrowsFromLevelOneToThree) {
  for (const std::string family : kLevelFamilies) {
    SCOPED_TRACE(family);
    const Environment* base = CatalogueEnvironment(family + "/base");
    ASSERT_NE(base, nullptr);
    std::vector<double> tv;
    for (const char* level : {"/level1", "/level2", "/level3"}) {
      const Environment* env = CatalogueEnvironment(family + level);
      ASSERT_NE(env, nullptr);
      auto shift = MeasureShift(base->mdp, env->mdp);
      ASSERT_TRUE(shift.ok()) << shift.status();
      tv.push_back(shift->mean_tv);
      EXPECT_GT(shift->pairs_changed, 0);
    }
    EXPECT_GT(tv[0], 0.0);
    EXPECT_LT(tv[0], tv[1]);
    EXPECT_LT(tv[1], tv[2]);
    EXPECT_GT(tv[2], tv[0]);  // the brief's headline: level 3 is shifted more than level 1
  }
}

// ---------------------------------------------------------------------------------------------
// What ENVIRONMENTS.md asks of each family's levels, checked on the maps themselves.

const GridMap& GridOf(const std::string& name) {
  const Environment* env = CatalogueEnvironment(name);
  static const GridMap kEmpty;
  if (env == nullptr || !std::holds_alternative<GridMap>(env->layout)) {
    ADD_FAILURE() << name << " has no grid map";
    return kEmpty;
  }
  return std::get<GridMap>(env->layout);
}

// Cells of `kind` in `level` include those of `base`; returns the level's count.
int ExpectCellsGrowFrom(const GridMap& base, const GridMap& level, Cell kind) {
  EXPECT_EQ(base.width, level.width);
  EXPECT_EQ(base.height, level.height);
  for (size_t i = 0; i < base.cells.size() && i < level.cells.size(); ++i) {
    if (base.cells[i] == kind) {
      EXPECT_EQ(level.cells[i], kind) << "cell " << i;
    }
  }
  return level.CountCells(kind);
}

TEST(CatalogueDesignTest, FrozenLakeLevelsAddHoles) {
  const GridMap& base = GridOf("frozenlake/base");
  EXPECT_GE(base.width, 8);
  EXPECT_GE(base.height, 8);
  int previous = base.CountCells(Cell::kHole);
  EXPECT_GT(previous, 0);
  for (const char* level : {"frozenlake/level1", "frozenlake/level2", "frozenlake/level3"}) {
    const int holes = ExpectCellsGrowFrom(base, GridOf(level), Cell::kHole);
    EXPECT_GT(holes, previous) << level;
    previous = holes;
  }
}

TEST(CatalogueDesignTest, CliffWalkingLevelsGrowTheCliff) {
  const GridMap& base = GridOf("cliffwalking/base");
  // Gymnasium's: 12 x 4, the bottom row between start and goal.
  EXPECT_EQ(base.width, 12);
  EXPECT_EQ(base.height, 4);
  EXPECT_EQ(base.CountCells(Cell::kCliff), 10);
  for (int x = 1; x <= 10; ++x) EXPECT_EQ(base.at(x, 3), Cell::kCliff);
  int previous = 10;
  for (const char* level : {"cliffwalking/level1", "cliffwalking/level2", "cliffwalking/level3"}) {
    const int cliff = ExpectCellsGrowFrom(base, GridOf(level), Cell::kCliff);
    EXPECT_GT(cliff, previous) << level;
    previous = cliff;
  }
}

TEST(CatalogueDesignTest, TaxiLevelsAddDividers) {
  const Environment* base = CatalogueEnvironment("taxi/base");
  ASSERT_NE(base, nullptr);
  const TaxiMap& base_map = std::get<TaxiMap>(base->layout);
  EXPECT_EQ(base_map, GymnasiumTaxiMap());  // no dividers beyond Gymnasium's walls
  int previous = base_map.CountDividers();
  for (const char* level : {"taxi/level1", "taxi/level2", "taxi/level3"}) {
    const Environment* env = CatalogueEnvironment(level);
    ASSERT_NE(env, nullptr);
    const TaxiMap& map = std::get<TaxiMap>(env->layout);
    EXPECT_EQ(map.depots, base_map.depots) << level;
    for (size_t i = 0; i < base_map.wall_east.size(); ++i) {
      if (base_map.wall_east[i]) {
        EXPECT_TRUE(map.wall_east[i]) << level << " cell " << i;
      }
    }
    EXPECT_GT(map.CountDividers(), previous) << level;
    previous = map.CountDividers();
  }
}

TEST(CatalogueDesignTest, DistShiftLevelsGrowTheLava) {
  // DistShift1: 9 x 7, lava at x = 3, 4, 5 in rows y = 1 and 2, goal (7,1), agent (1,1) east.
  const GridMap& base = GridOf("distshift/base");
  EXPECT_EQ(base.width, 9);
  EXPECT_EQ(base.height, 7);
  EXPECT_EQ(base.CountCells(Cell::kHole), 6);
  for (const int y : {1, 2}) {
    for (const int x : {3, 4, 5}) EXPECT_EQ(base.at(x, y), Cell::kHole);
  }
  EXPECT_EQ(base.at(7, 1), Cell::kGoal);
  EXPECT_EQ(base.starts, std::vector<int>{base.index(1, 1)});
  EXPECT_EQ(base.start_direction, 0);
  int previous = 6;
  for (const char* level : {"distshift/level1", "distshift/level2", "distshift/level3"}) {
    const int lava = ExpectCellsGrowFrom(base, GridOf(level), Cell::kHole);
    EXPECT_GT(lava, previous) << level;
    previous = lava;
  }
}

TEST(CatalogueDesignTest, WallsAndLavaLevels) {
  // Base: Minigrid Empty-8x8, border walls only (4 * 8 - 4 = 28), no lava.
  const GridMap& base = GridOf("wallslava/base");
  EXPECT_EQ(base.CountCells(Cell::kWall), 28);
  EXPECT_EQ(base.CountCells(Cell::kHole), 0);
  EXPECT_EQ(base.at(6, 6), Cell::kGoal);
  const GridMap& lava = GridOf("wallslava/level1");
  const GridMap& walls = GridOf("wallslava/level2");
  const GridMap& both = GridOf("wallslava/level3");
  EXPECT_EQ(lava.CountCells(Cell::kWall), 28);
  EXPECT_GT(lava.CountCells(Cell::kHole), 0);
  EXPECT_GT(walls.CountCells(Cell::kWall), 28);
  EXPECT_EQ(walls.CountCells(Cell::kHole), 0);
  EXPECT_GT(both.CountCells(Cell::kWall), 28);
  EXPECT_GT(both.CountCells(Cell::kHole), 0);
}

// ---------------------------------------------------------------------------------------------
// Every level the oracle can solve: the base's greedy optimum is near-optimal on its own map
// and measurably worse (below 99% of the optimum) on the level.

std::vector<std::string> SolvableLevels() {
  std::vector<std::string> names;
  for (const CatalogueEntry& entry : BuiltinCatalogue()) {
    if (!entry.spec.base.empty() && entry.name.find("1000x1000") == std::string::npos) {
      names.push_back(entry.name);
    }
  }
  return names;
}

class CatalogueLevelTest : public ::testing::TestWithParam<std::string> {};

TEST_P(CatalogueLevelTest, BaseOptimumIsNoLongerOptimal) {
  const Environment* level = CatalogueEnvironment(GetParam());
  ASSERT_NE(level, nullptr);
  const Environment* base = CatalogueEnvironment(level->spec.base);
  ASSERT_NE(base, nullptr);
  auto base_solution = SolveOptimal(base->mdp);
  auto level_solution = SolveOptimal(level->mdp);
  ASSERT_TRUE(base_solution.ok()) << base_solution.status();
  ASSERT_TRUE(level_solution.ok()) << level_solution.status();
  ASSERT_GT(base_solution->optimal_return, 0.0);
  ASSERT_GT(level_solution->optimal_return, 0.0);  // the goal is still reachable

  auto on_base = ExpectedReturn(base->mdp, base_solution->greedy_actions);
  ASSERT_TRUE(on_base.ok()) << on_base.status();
  EXPECT_GE(Optimality(*on_base, base_solution->optimal_return), 0.99);

  auto on_level = ExpectedReturn(level->mdp, base_solution->greedy_actions);
  ASSERT_TRUE(on_level.ok()) << on_level.status();
  EXPECT_LT(Optimality(*on_level, level_solution->optimal_return), 0.99)
      << "base policy earns " << *on_level << " of " << level_solution->optimal_return;
  // The level's own greedy policy does better than the base's.
  auto own = ExpectedReturn(level->mdp, level_solution->greedy_actions);
  ASSERT_TRUE(own.ok()) << own.status();
  EXPECT_GT(*own, *on_level);
}

std::string TestName(const ::testing::TestParamInfo<std::string>& param) {
  return absl::StrReplaceAll(param.param, {{"/", "_"}, {"-", "_"}});
}

INSTANTIATE_TEST_SUITE_P(Catalogue, CatalogueLevelTest, ::testing::ValuesIn(SolvableLevels()),
                         TestName);

// ---------------------------------------------------------------------------------------------
// SummarizeLevels: what `erpo envs` prints.

TEST(SummarizeLevelsTest, MatchesTheOracleAndTheShiftMetric) {
  std::vector<CatalogueEntry> entries;
  for (const char* name : {"frozenlake/base", "frozenlake/level2"}) {
    auto entry = FindCatalogueEntry(name);
    ASSERT_TRUE(entry.ok()) << entry.status();
    entries.push_back(**entry);
  }
  auto summaries = SummarizeLevels(entries);
  ASSERT_TRUE(summaries.ok()) << summaries.status();
  ASSERT_EQ(summaries->size(), 2u);
  const LevelSummary& base = (*summaries)[0];
  const LevelSummary& level = (*summaries)[1];

  const Environment* base_env = CatalogueEnvironment("frozenlake/base");
  const Environment* level_env = CatalogueEnvironment("frozenlake/level2");
  ASSERT_TRUE(base_env != nullptr && level_env != nullptr);
  auto base_solution = SolveOptimal(base_env->mdp);
  auto level_solution = SolveOptimal(level_env->mdp);
  auto shift = MeasureShift(base_env->mdp, level_env->mdp);
  auto base_policy = ExpectedReturn(level_env->mdp, base_solution->greedy_actions);
  ASSERT_TRUE(base_solution.ok() && level_solution.ok() && shift.ok() && base_policy.ok());

  EXPECT_EQ(base.name, "frozenlake/base");
  EXPECT_EQ(base.family, "frozenlake");
  EXPECT_TRUE(base.base.empty());
  EXPECT_FALSE(base.shift.has_value());
  EXPECT_EQ(base.states, 64);
  EXPECT_EQ(base.actions, 4);
  EXPECT_EQ(base.max_steps, 500);
  EXPECT_EQ(base.optimal_return, base_solution->optimal_return);
  EXPECT_TRUE(base.oracle_note.empty());

  EXPECT_EQ(level.base, "frozenlake/base");
  ASSERT_TRUE(level.shift.has_value());
  EXPECT_EQ(level.shift->mean_tv, shift->mean_tv);
  EXPECT_EQ(level.shift->max_tv, shift->max_tv);
  EXPECT_EQ(level.optimal_return, level_solution->optimal_return);
  EXPECT_EQ(level.base_policy_return, *base_policy);
}

TEST(SummarizeLevelsTest, NotesWhyTheOracleWasSkipped) {
  auto entry = FindCatalogueEntry("taxi/level1");
  ASSERT_TRUE(entry.ok());
  OracleOptions options;
  options.max_work = 1000;
  // The level's base is not among the entries: no shift, and no oracle under this limit.
  auto summaries = SummarizeLevels({**entry}, options);
  ASSERT_TRUE(summaries.ok()) << summaries.status();
  ASSERT_EQ(summaries->size(), 1u);
  const LevelSummary& s = (*summaries)[0];
  EXPECT_FALSE(s.shift.has_value());
  EXPECT_FALSE(s.optimal_return.has_value());
  EXPECT_FALSE(s.base_policy_return.has_value());
  EXPECT_THAT(s.oracle_note, HasSubstr("exact oracle skipped"));
  EXPECT_EQ(s.states, 500);
}

TEST(SummarizeLevelsTest, ReportsEntriesThatDoNotBuild) {
  CatalogueEntry broken{"mine", {}};
  broken.spec.family = Family::kFrozenLake;
  broken.spec.map_text = "SFX\nFFG\n";
  auto summaries = SummarizeLevels({broken});
  ASSERT_FALSE(summaries.ok());
  EXPECT_THAT(summaries.status().message(),
              ::testing::AllOf(HasSubstr("mine: "), HasSubstr("line 1, column 3")));
}

}  // namespace
}  // namespace erpo::envs
