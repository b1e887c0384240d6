#include "envs/random_maps.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_split.h"
#include "envs/environment.h"
#include "envs/environment_spec.h"
#include "envs/grid_map.h"
#include "envs/gridworld_generator.h"
#include "envs/oracle.h"
#include "envs/random.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::envs {
namespace {

using ::testing::HasSubstr;
using testing_helpers::BuildFromText;

std::string Map(int size, double p, uint64_t seed) {
  auto map = GenerateFrozenLakeMap(size, p, seed);
  EXPECT_TRUE(map.ok()) << map.status();
  return map.ok() ? *map : std::string();
}

std::vector<std::string> Rows(const std::string& map_text) {
  return absl::StrSplit(map_text, '\n', absl::SkipEmpty());
}

// The test's own path check, written apart from the library's: can the bottom-right cell be
// reached from the top-left through cells that are not blocked, by orthogonal moves?
bool HasPath(const std::vector<std::string>& rows, const std::string& blocked) {
  const int h = static_cast<int>(rows.size());
  const int w = static_cast<int>(rows[0].size());
  std::vector<std::vector<bool>> seen(h, std::vector<bool>(w, false));
  std::vector<std::pair<int, int>> stack = {{0, 0}};
  seen[0][0] = true;
  while (!stack.empty()) {
    auto [x, y] = stack.back();
    stack.pop_back();
    if (rows[y][x] == 'G') return true;
    constexpr std::array<std::pair<int, int>, 4> kMoves = {{{1, 0}, {-1, 0}, {0, 1}, {0, -1}}};
    for (const auto& [dx, dy] : kMoves) {
      const int nx = x + dx;
      const int ny = y + dy;
      if (nx < 0 || ny < 0 || nx >= w || ny >= h || seen[ny][nx]) continue;
      if (blocked.find(rows[ny][nx]) != std::string::npos) continue;
      seen[ny][nx] = true;
      stack.push_back({nx, ny});
    }
  }
  return false;
}

Environment Build(const EnvironmentSpec& spec) {
  auto env = BuildEnvironment(spec);
  EXPECT_TRUE(env.ok()) << env.status();
  return env.ok() ? *std::move(env) : Environment{};
}

// Formats the spec, parses the text back and builds it: what a file round trip gives.
Environment BuildThroughText(const EnvironmentSpec& spec) {
  auto env = BuildFromText(FormatEnvironmentSpec(spec));
  EXPECT_TRUE(env.ok()) << env.status() << "\n" << FormatEnvironmentSpec(spec);
  return env.ok() ? *std::move(env) : Environment{};
}

ShiftedSpec Shift(const EnvironmentSpec& base, int k, uint64_t seed) {
  ShiftOptions options;
  options.new_obstacles = k;
  options.seed = seed;
  options.base_name = "held-out/base.env";
  auto shifted = MakeShiftedSpec(base, options);
  EXPECT_TRUE(shifted.ok()) << shifted.status();
  return shifted.ok() ? *std::move(shifted) : ShiftedSpec{};
}

EnvironmentSpec SpecFromText(const std::string& text) {
  auto spec = ParseEnvironmentSpec(text);
  EXPECT_TRUE(spec.ok()) << spec.status();
  return spec.ok() ? *std::move(spec) : EnvironmentSpec{};
}

// The cells some episode of `actions` can stand on within the step cap, by breadth-first search
// over the support of the transitions: the test's own version of "visits > 0".
std::vector<bool> CellsThePolicyCanReach(const TabularMdp& mdp, const std::vector<int>& actions) {
  std::vector<int> depth(mdp.num_states(), -1);
  std::vector<int> frontier;
  for (const int s : mdp.start_states()) {
    depth[s] = 0;
    frontier.push_back(s);
  }
  for (size_t i = 0; i < frontier.size(); ++i) {
    const int s = frontier[i];
    if (!mdp.is_live(s) || depth[s] + 1 >= mdp.max_steps()) continue;
    for (const Outcome& o : mdp.outcomes(s, actions[s])) {
      if (o.probability > 0 && !o.terminal && depth[o.next_state] < 0) {
        depth[o.next_state] = depth[s] + 1;
        frontier.push_back(o.next_state);
      }
    }
  }
  std::vector<bool> reached(mdp.num_states());
  for (int s = 0; s < mdp.num_states(); ++s) reached[s] = depth[s] >= 0 && mdp.is_live(s);
  return reached;
}

TEST(RandomMapsTest, FrozenLakeMapIsDeterministicForASeed) {
  for (const int size : {2, 4, 8, 16, 64}) {
    for (const uint64_t seed : {0u, 1u, 12345u}) {
      EXPECT_EQ(Map(size, 0.8, seed), Map(size, 0.8, seed)) << size << " " << seed;
    }
  }
  // Pinned: these seeds give these maps on every machine and every build (a change here
  // changes every held-out map anyone has generated).
  EXPECT_EQ(Map(8, 0.8, 1),
            "SFFFHFFF\nFFFFFFFF\nFFFFHFFF\nHFFFHFFF\nFFFFFFFH\nFFFFFFFF\nFFFHFFFF\nFFFFFFFG\n");
  EXPECT_EQ(Map(8, 0.8, 2),
            "SFFHHFHF\nFFFFFHFF\nFFHHFFFF\nFFHHFFFF\nFFHFFFFF\nFFHHFFFF\nHFFHFFFF\nFHFHFFHG\n");
}

TEST(RandomMapsTest, DifferentSeedsGiveDifferentMaps) {
  std::set<std::string> maps;
  for (uint64_t seed = 1; seed <= 50; ++seed) maps.insert(Map(8, 0.8, seed));
  EXPECT_EQ(maps.size(), 50u);
}

TEST(RandomMapsTest, EveryMapHasAPathFromStartToGoal) {
  int maps = 0;
  for (const int size : {2, 3, 4, 8, 16, 32}) {
    for (const double p : {0.6, 0.7, 0.8, 0.95}) {
      for (uint64_t seed = 0; seed < 40; ++seed) {
        const std::vector<std::string> rows = Rows(Map(size, p, seed));
        ASSERT_EQ(static_cast<int>(rows.size()), size);
        for (int y = 0; y < size; ++y) {
          ASSERT_EQ(static_cast<int>(rows[y].size()), size);
          for (int x = 0; x < size; ++x) {
            if (x == 0 && y == 0) {
              EXPECT_EQ(rows[y][x], 'S');
            } else if (x == size - 1 && y == size - 1) {
              EXPECT_EQ(rows[y][x], 'G');
            } else {
              EXPECT_TRUE(rows[y][x] == 'F' || rows[y][x] == 'H') << rows[y][x];
            }
          }
        }
        EXPECT_TRUE(HasPath(rows, "H")) << size << " " << p << " " << seed;
        ++maps;
      }
    }
  }
  EXPECT_EQ(maps, 6 * 4 * 40);
}

TEST(RandomMapsTest, FrozenFractionIsNearTheProbability) {
  // Over the cells other than S and G of 4000 16 x 16 maps (sampling error about 0.0004).
  // Redrawing boards without a path keeps frozen-rich ones, so the fraction sits a little
  // above p: measured +0.0014 at p = 0.8, -0.0001 at 0.9, +0.0075 at 0.7. A tolerance of 0.005
  // passes a correct generator at 0.8 and 0.9 and fails one whose p is off by 0.01 or more.
  auto fraction = [](double p) {
    int64_t frozen = 0;
    int64_t cells = 0;
    for (uint64_t seed = 0; seed < 4000; ++seed) {
      const std::string map = Map(16, p, seed);
      frozen += std::count(map.begin(), map.end(), 'F');
      cells += 16 * 16 - 2;
    }
    return static_cast<double>(frozen) / static_cast<double>(cells);
  };
  EXPECT_NEAR(fraction(0.8), 0.8, 0.005);
  EXPECT_NEAR(fraction(0.9), 0.9, 0.005);
  // Where many boards are redrawn the excess shows, and only ever upwards.
  const double at_07 = fraction(0.7);
  EXPECT_GT(at_07, 0.7);
  EXPECT_LT(at_07, 0.7 + 0.015);
}

TEST(RandomMapsTest, ProbabilityOneFreezesEverything) {
  EXPECT_EQ(Map(3, 1.0, 9), "SFF\nFFF\nFFG\n");
}

TEST(RandomMapsTest, BadArgumentsAreInvalidArgument) {
  for (const int size : {-1, 0, 1, 257, 100000}) {
    const auto map = GenerateFrozenLakeMap(size, 0.8, 1);
    EXPECT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument) << size;
    EXPECT_THAT(map.status().message(), HasSubstr("[2, 256]"));
    RandomGridWorldOptions grid;
    grid.size = size;
    EXPECT_EQ(RandomGridWorldSpec(grid).status().code(), absl::StatusCode::kInvalidArgument);
  }
  for (const double p : {0.0, -0.5, 1.0000001, 2.0, std::numeric_limits<double>::quiet_NaN(),
                         std::numeric_limits<double>::infinity()}) {
    const auto map = GenerateFrozenLakeMap(8, p, 1);
    EXPECT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument) << p;
    EXPECT_THAT(map.status().message(), HasSubstr("(0, 1]"));
  }
  RandomGridWorldOptions dense;
  dense.obstacle_density = 0.95;
  EXPECT_EQ(RandomGridWorldSpec(dense).status().code(), absl::StatusCode::kInvalidArgument);
  RandomGridWorldOptions no_goal;
  no_goal.num_goals = 0;
  EXPECT_EQ(RandomGridWorldSpec(no_goal).status().code(), absl::StatusCode::kInvalidArgument);
  RandomGridWorldOptions crowded;
  crowded.size = 4;
  crowded.num_starts = 100;
  EXPECT_EQ(RandomGridWorldSpec(crowded).status().code(), absl::StatusCode::kInvalidArgument);

  const EnvironmentSpec lake = *RandomFrozenLakeSpec({});
  ShiftOptions options;
  options.base_name = "base.env";
  options.new_obstacles = 0;
  EXPECT_EQ(MakeShiftedSpec(lake, options).status().code(), absl::StatusCode::kInvalidArgument);
  options.new_obstacles = 1;
  for (const char* name : {"", "a#b", "two\nlines"}) {
    options.base_name = name;
    EXPECT_EQ(MakeShiftedSpec(lake, options).status().code(), absl::StatusCode::kInvalidArgument)
        << name;
  }
  options.base_name = "base.env";
  const EnvironmentSpec cliff = SpecFromText("family: cliffwalking\nmap:\n...\nSCG\n");
  const auto wrong_family = MakeShiftedSpec(cliff, options);
  EXPECT_EQ(wrong_family.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(wrong_family.status().message(), HasSubstr("cliffwalking"));
}

TEST(RandomMapsTest, HopelessProbabilityGivesUpWithResourceExhausted) {
  // At 0.1 a 64 x 64 board is never crossable; the generator stops at its draw budget.
  const auto map = GenerateFrozenLakeMap(64, 0.1, 1);
  EXPECT_EQ(map.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(map.status().message(), HasSubstr("raise the probability"));
}

TEST(RandomMapsTest, FrozenLakeSpecRoundTripsThroughItsText) {
  RandomFrozenLakeOptions options;
  options.size = 8;
  options.seed = 5;
  auto spec = RandomFrozenLakeSpec(options);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->map_text, Map(8, kGymnasiumFrozenProbability, 5));
  const Environment direct = Build(*spec);
  const Environment parsed = BuildThroughText(*spec);
  EXPECT_EQ(parsed.MapText(), direct.MapText());
  EXPECT_EQ(parsed.spec.slippery, std::optional<bool>(true));
  EXPECT_EQ(parsed.spec.max_steps, direct.spec.max_steps);
  EXPECT_EQ(parsed.spec.description, spec->description);
  EXPECT_EQ(parsed.mdp.num_states(), 64);
  EXPECT_NEAR(SolveOptimal(parsed.mdp)->optimal_return, SolveOptimal(direct.mdp)->optimal_return,
              1e-9);
}

TEST(RandomMapsTest, GridWorldSpecIsDeterministicAndRoundTrips) {
  for (const int size : {8, 16, 32}) {
    RandomGridWorldOptions options;
    options.size = size;
    options.seed = 3;
    auto spec = RandomGridWorldSpec(options);
    ASSERT_TRUE(spec.ok()) << spec.status();
    EXPECT_EQ(spec->map_text, RandomGridWorldSpec(options)->map_text);
    EXPECT_FALSE(spec->generator.has_value()) << "a held-out map is written out as a map";
    const Environment env = BuildThroughText(*spec);
    const GridMap& map = std::get<GridMap>(env.layout);
    EXPECT_EQ(map.width, size);
    EXPECT_EQ(map.height, size);
    EXPECT_EQ(map.starts.size(), 4u);
    EXPECT_EQ(map.CountCells(Cell::kGoal), 1);
    EXPECT_EQ(env.MapText(), Build(*spec).MapText());
    // Generated by GenerateGridWorld: the same cells as the generator's base map.
    GridWorldGenerator g;
    g.width = g.height = size;
    g.obstacle_density = 0.1;
    g.shift_density = 0.0;
    g.num_starts = 4;
    g.num_goals = 1;
    g.seed = 3;
    g.shifted = false;
    EnvironmentSpec generated;
    generated.family = Family::kGridWorld;
    generated.generator = g;
    EXPECT_EQ(env.MapText(), Build(generated).MapText());
  }
  RandomGridWorldOptions a;
  RandomGridWorldOptions b;
  b.seed = a.seed + 1;
  EXPECT_NE(RandomGridWorldSpec(a)->map_text, RandomGridWorldSpec(b)->map_text);
}

TEST(RandomMapsTest, EverySeedGivesAGridWorld) {
  // Some generator draws fail (at 8 x 8, seed 2 walls its goal in); those are redrawn.
  GridWorldGenerator first_draw;
  first_draw.width = first_draw.height = 8;
  first_draw.shift_density = 0.0;
  first_draw.num_starts = 4;
  first_draw.num_goals = 1;
  first_draw.seed = 2;
  first_draw.shifted = false;
  EXPECT_FALSE(GenerateGridWorld(first_draw).ok());
  for (const int size : {8, 16}) {
    for (uint64_t seed = 1; seed <= 100; ++seed) {
      RandomGridWorldOptions options;
      options.size = size;
      options.seed = seed;
      auto spec = RandomGridWorldSpec(options);
      ASSERT_TRUE(spec.ok()) << size << " " << seed << ": " << spec.status();
      const Environment env = BuildThroughText(*spec);
      EXPECT_EQ(std::get<GridMap>(env.layout).starts.size(), 4u);
    }
  }
}

TEST(RandomMapsTest, ExpectedVisitsOfADeterministicWalkAreOneAlongThePath) {
  // Not slippery: the optimum goes S, down, down, right, right (Down is the lower action id
  // on the tie at S and at (0, 1)).
  const auto env = BuildFromText("family: frozenlake\nslippery: false\nmap:\nSFF\nFFF\nFFG\n");
  ASSERT_TRUE(env.ok()) << env.status();
  auto optimum = SolveOptimal(env->mdp);
  ASSERT_TRUE(optimum.ok());
  auto visits = ExpectedVisits(env->mdp, optimum->greedy_actions);
  ASSERT_TRUE(visits.ok()) << visits.status();
  EXPECT_THAT(*visits, ::testing::ElementsAre(1, 0, 0, 1, 0, 0, 1, 1, 0));

  EXPECT_EQ(ExpectedVisits(env->mdp, {0, 1}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ExpectedVisits(env->mdp, std::vector<int>(9, 4)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(RandomMapsTest, ExpectedVisitsMatchSampledEpisodes) {
  // Monte Carlo with the test's own episode loop on a slippery 4 x 4 lake.
  const auto env = BuildFromText("family: frozenlake\nmap:\nSFFF\nFHFH\nFFFH\nHFFG\n");
  ASSERT_TRUE(env.ok()) << env.status();
  const TabularMdp& mdp = env->mdp;
  const std::vector<int> actions = SolveOptimal(mdp)->greedy_actions;
  auto visits = ExpectedVisits(mdp, actions);
  ASSERT_TRUE(visits.ok());
  constexpr int kEpisodes = 20000;
  std::vector<double> counted(mdp.num_states(), 0.0);
  CounterRng rng(StreamKey(99));
  for (int e = 0; e < kEpisodes; ++e) {
    int s = mdp.start_states()[0];
    for (int t = 0; t < mdp.max_steps(); ++t) {
      counted[s] += 1.0;
      const double u = rng.NextDouble();
      double cumulative = 0.0;
      Outcome chosen{};
      for (const Outcome& o : mdp.outcomes(s, actions[s])) {
        chosen = o;
        cumulative += o.probability;
        if (u < cumulative) break;
      }
      if (chosen.terminal) break;
      s = chosen.next_state;
    }
  }
  double total = 0.0;
  for (int s = 0; s < mdp.num_states(); ++s) {
    const double sampled = counted[s] / kEpisodes;
    // Visit counts here are up to ~30 with a spread of the same order: 5 standard errors.
    EXPECT_NEAR((*visits)[s], sampled, 0.05 * std::max(1.0, (*visits)[s])) << "state " << s;
    total += (*visits)[s];
  }
  EXPECT_LE(total, mdp.max_steps());
}

TEST(RandomMapsTest, ShiftAddsExactlyKHolesOnCellsTheBaseOptimumVisits) {
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    RandomFrozenLakeOptions options;
    options.size = 8;
    options.seed = seed;
    const EnvironmentSpec base = *RandomFrozenLakeSpec(options);
    const Environment base_env = Build(base);
    for (const int k : {1, 3, 5}) {
      const ShiftedSpec shifted = Shift(base, k, seed);
      EXPECT_EQ(shifted.spec.base, "held-out/base.env");
      EXPECT_EQ(shifted.new_obstacle_cells.size(), static_cast<size_t>(k));
      const Environment env = BuildThroughText(shifted.spec);  // parses: the goal is reachable
      const std::vector<std::string> before = Rows(base_env.MapText());
      const std::vector<std::string> after = Rows(env.MapText());
      ASSERT_EQ(after.size(), before.size());
      EXPECT_TRUE(HasPath(after, "H"));
      EXPECT_EQ(env.spec.slippery, base_env.spec.slippery);
      EXPECT_EQ(env.spec.max_steps, base_env.spec.max_steps);

      const std::vector<int> greedy = SolveOptimal(base_env.mdp)->greedy_actions;
      const std::vector<bool> visited = CellsThePolicyCanReach(base_env.mdp, greedy);
      std::set<int> new_holes;
      for (int y = 0; y < 8; ++y) {
        for (int x = 0; x < 8; ++x) {
          if (before[y][x] == after[y][x]) continue;
          EXPECT_EQ(before[y][x], 'F') << "only frozen cells change (never S, G or a hole)";
          EXPECT_EQ(after[y][x], 'H');
          EXPECT_TRUE(visited[y * 8 + x]) << "seed " << seed << " cell " << x << "," << y;
          new_holes.insert(y * 8 + x);
        }
      }
      EXPECT_EQ(new_holes.size(), static_cast<size_t>(k)) << "seed " << seed;
      EXPECT_EQ(new_holes, std::set<int>(shifted.new_obstacle_cells.begin(),
                                         shifted.new_obstacle_cells.end()));
      EXPECT_EQ(FormatEnvironmentSpec(Shift(base, k, seed).spec),
                FormatEnvironmentSpec(shifted.spec))
          << "deterministic";
    }
  }
}

TEST(RandomMapsTest, ShiftTakesTheMostVisitedCellsThatKeepTheGoalReachable) {
  // Any visited cell the shift left alone either would cut the goal off in the final map
  // (it was skipped) or is visited no more than every cell the shift took.
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    RandomFrozenLakeOptions options;
    options.size = 8;
    options.seed = seed;
    const EnvironmentSpec base = *RandomFrozenLakeSpec(options);
    const ShiftedSpec shifted = Shift(base, 4, seed);
    const std::vector<double>& visits = shifted.base_visits;
    double least_taken = std::numeric_limits<double>::infinity();
    for (const int cell : shifted.new_obstacle_cells)
      least_taken = std::min(least_taken, visits[cell]);
    EXPECT_GT(least_taken, 0.0);
    std::vector<std::string> after = Rows(Build(shifted.spec).MapText());
    for (int cell = 0; cell < 64; ++cell) {
      char& c = after[cell / 8][cell % 8];
      if (c != 'F' || visits[cell] <= 0.0) continue;
      c = 'H';
      if (HasPath(after, "H")) {
        EXPECT_LE(visits[cell], least_taken + 1e-9) << "seed " << seed << " cell " << cell;
      }
      c = 'F';
    }
  }
}

TEST(RandomMapsTest, ShiftSkipsACellThatWouldCutTheGoalOff) {
  // The goal's only open neighbour (2, 2) is on the optimum's path (S, down, down, right,
  // right, down) but walling it would cut the goal off; the other three path cells are taken.
  const EnvironmentSpec base =
      SpecFromText("family: frozenlake\nslippery: false\nmap:\nSFF\nFHF\nFFF\nHHG\n");
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const ShiftedSpec shifted = Shift(base, 3, seed);
    EXPECT_EQ(std::set<int>(shifted.new_obstacle_cells.begin(), shifted.new_obstacle_cells.end()),
              (std::set<int>{3, 6, 7}));
    EXPECT_EQ(Build(shifted.spec).MapText(), "SFF\nHHF\nHHF\nHHG\n");
  }
  ShiftOptions options;
  options.new_obstacles = 4;
  options.base_name = "base.env";
  const auto too_many = MakeShiftedSpec(base, options);
  EXPECT_EQ(too_many.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(too_many.status().message(), HasSubstr("only 3 of 4 new holes fit"));
  EXPECT_THAT(too_many.status().message(), HasSubstr("1 of them would cut"));
}

TEST(RandomMapsTest, SeedBreaksTiesBetweenEquallyVisitedCells) {
  // Every cell of the deterministic path is visited once: which one is taken is the seed's.
  const EnvironmentSpec base =
      SpecFromText("family: frozenlake\nslippery: false\nmap:\nSFF\nFFF\nFFG\n");
  std::set<int> chosen;
  for (uint64_t seed = 1; seed <= 30; ++seed) {
    const ShiftedSpec shifted = Shift(base, 1, seed);
    ASSERT_EQ(shifted.new_obstacle_cells.size(), 1u);
    EXPECT_EQ(shifted.new_obstacle_cells, Shift(base, 1, seed).new_obstacle_cells);
    chosen.insert(shifted.new_obstacle_cells[0]);
  }
  EXPECT_EQ(chosen, (std::set<int>{3, 6, 7}));
}

TEST(RandomMapsTest, GridWorldShiftAddsWallsAndKeepsEveryStartConnected) {
  for (const int size : {8, 16}) {
    for (uint64_t seed = 1; seed <= 4; ++seed) {
      RandomGridWorldOptions options;
      options.size = size;
      options.seed = seed;
      const EnvironmentSpec base = *RandomGridWorldSpec(options);
      const Environment base_env = Build(base);
      const int k = size / 2;
      const ShiftedSpec shifted = Shift(base, k, seed);
      const Environment env = BuildThroughText(shifted.spec);
      const GridMap& before = std::get<GridMap>(base_env.layout);
      const GridMap& after = std::get<GridMap>(env.layout);
      EXPECT_EQ(after.starts, before.starts);
      EXPECT_EQ(after.CountCells(Cell::kWall), before.CountCells(Cell::kWall) + k);
      const std::vector<bool> visited =
          CellsThePolicyCanReach(base_env.mdp, SolveOptimal(base_env.mdp)->greedy_actions);
      for (int cell = 0; cell < size * size; ++cell) {
        if (before.cells[cell] == after.cells[cell]) continue;
        EXPECT_EQ(before.cells[cell], Cell::kFloor);
        EXPECT_EQ(after.cells[cell], Cell::kWall);
        EXPECT_TRUE(visited[cell]);
      }
      const std::vector<bool> reaches = CellsReachingGoal(after);
      for (const int start : after.starts) EXPECT_TRUE(reaches[start]);
      // The shift hurts the base optimum (it was walked into walls where it went).
      const double on_base = SolveOptimal(base_env.mdp)->optimal_return;
      const double on_shifted = *ExpectedReturn(env.mdp, shifted.base_optimum.greedy_actions);
      EXPECT_LT(on_shifted, on_base) << size << " " << seed;
    }
  }
}

TEST(RandomMapsTest, ShiftOfAGeneratedGridWorldWritesItsMap) {
  const EnvironmentSpec base = SpecFromText(
      "family: gridworld\nwidth: 12\nheight: 12\nobstacle_density: 0.1\nshift_density: 0.2\n"
      "starts: 3\ngoals: 1\nseed: 4\nvariant: base\n");
  const ShiftedSpec shifted = Shift(base, 2, 4);
  EXPECT_FALSE(shifted.spec.generator.has_value());
  const Environment env = BuildThroughText(shifted.spec);
  EXPECT_EQ(std::get<GridMap>(env.layout).CountCells(Cell::kWall),
            std::get<GridMap>(Build(base).layout).CountCells(Cell::kWall) + 2);
}

}  // namespace
}  // namespace erpo::envs
