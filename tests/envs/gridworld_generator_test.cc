#include "envs/gridworld_generator.h"

#include <algorithm>
#include <set>

#include "envs/catalogue.h"
#include "envs/environment.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::envs {
namespace {

using ::testing::HasSubstr;

GridWorldGenerator Params(uint64_t seed, bool shifted) {
  GridWorldGenerator g;
  g.width = 100;
  g.height = 100;
  g.obstacle_density = 0.1;
  g.shift_density = 0.2;
  g.num_starts = 20;
  g.num_goals = 3;
  g.seed = seed;
  g.shifted = shifted;
  return g;
}

GridMap Generate(const GridWorldGenerator& params) {
  auto map = GenerateGridWorld(params);
  EXPECT_TRUE(map.ok()) << map.status();
  return map.ok() ? *std::move(map) : GridMap{};
}

TEST(GridWorldGeneratorTest, SameParametersGiveTheSameMap) {
  for (const bool shifted : {false, true}) {
    EXPECT_EQ(Generate(Params(7, shifted)), Generate(Params(7, shifted)));
  }
}

TEST(GridWorldGeneratorTest, DifferentSeedsGiveDifferentMaps) {
  const GridMap a = Generate(Params(7, false));
  const GridMap b = Generate(Params(8, false));
  EXPECT_NE(a.cells, b.cells);
  EXPECT_NE(a.starts, b.starts);
  EXPECT_NE(Generate(Params(7, true)).cells, Generate(Params(8, true)).cells);
}

TEST(GridWorldGeneratorTest, BaseDoesNotDependOnShiftDensity) {
  GridWorldGenerator low = Params(11, false);
  GridWorldGenerator high = low;
  low.shift_density = 0.05;
  high.shift_density = 0.6;
  // The starts are chosen to survive the shift, so only the cells are shift-independent.
  EXPECT_EQ(Generate(low).cells, Generate(high).cells);
  // The shifted maps do differ, and the denser shift walls off more.
  low.shifted = high.shifted = true;
  const GridMap low_map = Generate(low);
  const GridMap high_map = Generate(high);
  EXPECT_LT(low_map.CountCells(Cell::kWall), high_map.CountCells(Cell::kWall));
}

TEST(GridWorldGeneratorTest, ShiftOnlyAddsWallsOnBaseFloor) {
  const GridMap base = Generate(Params(5, false));
  const GridMap shifted = Generate(Params(5, true));
  ASSERT_EQ(base.cells.size(), shifted.cells.size());
  int added = 0;
  for (size_t i = 0; i < base.cells.size(); ++i) {
    if (base.cells[i] == Cell::kWall) {
      EXPECT_EQ(shifted.cells[i], Cell::kWall) << i;
    }
    if (base.cells[i] == Cell::kGoal) {
      EXPECT_EQ(shifted.cells[i], Cell::kGoal) << i;
    }
    if (shifted.cells[i] == Cell::kFloor) {
      EXPECT_EQ(base.cells[i], Cell::kFloor) << i;
    }
    if (base.cells[i] != shifted.cells[i]) {
      EXPECT_EQ(base.cells[i], Cell::kFloor);
      EXPECT_EQ(shifted.cells[i], Cell::kWall);
      ++added;
    }
  }
  EXPECT_GT(added, 0);
  // Both variants use the same start cells.
  EXPECT_EQ(base.starts, shifted.starts);
}

TEST(GridWorldGeneratorTest, StartsAndGoalsAsAskedAndStartsReachAGoalAfterTheShift) {
  for (const uint64_t seed : {1, 2, 3}) {
    GridWorldGenerator params = Params(seed, true);
    params.num_starts = 37;
    params.num_goals = 5;
    const GridMap shifted = Generate(params);
    params.shifted = false;
    const GridMap base = Generate(params);
    EXPECT_EQ(shifted.CountCells(Cell::kGoal), 5);
    EXPECT_EQ(base.CountCells(Cell::kGoal), 5);
    ASSERT_EQ(shifted.starts.size(), 37u);
    EXPECT_TRUE(std::is_sorted(shifted.starts.begin(), shifted.starts.end()));
    EXPECT_EQ(std::set<int>(shifted.starts.begin(), shifted.starts.end()).size(), 37u);
    const std::vector<bool> reaches_shifted = CellsReachingGoal(shifted);
    const std::vector<bool> reaches_base = CellsReachingGoal(base);
    for (const int s : shifted.starts) {
      EXPECT_EQ(shifted.cells[s], Cell::kFloor);
      EXPECT_TRUE(reaches_shifted[s]) << "start " << s;
      EXPECT_TRUE(reaches_base[s]) << "start " << s;
    }
  }
}

TEST(GridWorldGeneratorTest, DensitiesAreRoughlyAsAsked) {
  const GridMap base = Generate(Params(2024, false));
  const GridMap shifted = Generate(Params(2024, true));
  // Base walls ~ Binomial(10000, 0.1): mean 1000, sd 30; allow 5 sd.
  const int base_walls = base.CountCells(Cell::kWall);
  EXPECT_NEAR(base_walls, 1000, 150);
  // The shift walls each free non-goal cell with probability 0.2: ~Binomial(~9000, 0.2),
  // sd ~38 cells, i.e. about 0.004 of the fraction; allow 5 sd.
  const int free_non_goal = base.CountCells(Cell::kFloor);
  const int added = shifted.CountCells(Cell::kWall) - base_walls;
  EXPECT_NEAR(static_cast<double>(added) / free_non_goal, 0.2, 0.021);
}

TEST(GridWorldGeneratorTest, ExtremeDensities) {
  GridWorldGenerator params = Params(3, true);
  params.width = 10;
  params.height = 10;
  params.obstacle_density = 0.0;
  params.shift_density = 0.0;
  params.num_starts = 97;  // every free cell but the goals
  const GridMap map = Generate(params);
  EXPECT_EQ(map.CountCells(Cell::kWall), 0);
  EXPECT_EQ(map.starts.size(), 97u);
}

TEST(GridWorldGeneratorTest, FailsWhenThereIsNoRoom) {
  GridWorldGenerator params = Params(1, true);
  params.width = 4;
  params.height = 4;
  params.obstacle_density = 0.0;
  params.num_goals = 9;  // more than half of 16 free cells
  auto goals = GenerateGridWorld(params);
  ASSERT_FALSE(goals.ok());
  EXPECT_THAT(goals.status().message(), HasSubstr("goals must be at most half"));

  params.num_goals = 2;
  params.shift_density = 0.0;
  params.num_starts = 15;  // 14 free cells after the goals
  auto starts = GenerateGridWorld(params);
  ASSERT_FALSE(starts.ok());
  EXPECT_THAT(starts.status().message(), HasSubstr("15 starts were asked for"));

  params.width = 1;
  EXPECT_FALSE(GenerateGridWorld(params).ok());
}

TEST(GridWorldGeneratorTest, CatalogueGridWorldIsTheGeneratorsMap) {
  auto entry = FindCatalogueEntry("gridworld/100x100");
  ASSERT_TRUE(entry.ok()) << entry.status();
  ASSERT_TRUE((*entry)->spec.generator.has_value());
  auto env = BuildEnvironment((*entry)->spec);
  ASSERT_TRUE(env.ok()) << env.status();
  EXPECT_EQ(std::get<GridMap>(env->layout), Generate(*(*entry)->spec.generator));
  // The paper's world: 100 x 100, 20 starts, several goals.
  EXPECT_EQ(env->mdp.num_states(), 10000);
  EXPECT_EQ(env->mdp.start_states().size(), 20u);
  EXPECT_EQ(env->mdp.max_steps(), 2000);
}

}  // namespace
}  // namespace erpo::envs
