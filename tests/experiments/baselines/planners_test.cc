#include "experiments/baselines/planners.h"

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "envs/environment.h"
#include "envs/oracle.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::baselines {
namespace {

using envs::Environment;
using envs::testing_helpers::BuildFromText;
using envs::testing_helpers::CatalogueEnvironment;

Environment Build(const std::string& text) {
  auto env = BuildFromText(text);
  EXPECT_TRUE(env.ok()) << env.status();
  return env.ok() ? *std::move(env) : Environment{};
}

// Length of the shortest plan from `state`, or -1 when there is none.
int PlanLength(const Environment& env, Planner planner, int state) {
  auto plan = PlanFrom(env, planner, state);
  EXPECT_TRUE(plan.ok()) << plan.status();
  if (!plan.ok() || !plan->found) return -1;
  return static_cast<int>(plan->actions.size());
}

int StartState(const Environment& env) { return env.mdp.start_states().front(); }

// Hand-made maps with hand-counted shortest plan lengths from the start.
constexpr char kOpenGrid[] =  // 4 right, 2 down
    "family: gridworld\nmap:\n"
    "S....\n"
    ".....\n"
    "....G\n";
constexpr char kWallDetour[] =  // to the gap at (2, 3): 2 + 3, then to G: 2 + 1
    "family: gridworld\nmap:\n"
    "S.#..\n"
    "..#..\n"
    "..#.G\n"
    ".....\n";
constexpr char kHoleSnake[] =  // right 3, down 2, left 3, down 2, right 3
    "family: frozenlake\nmap:\n"
    "SFFF\n"
    "HHHF\n"
    "FFFF\n"
    "FHHH\n"
    "FFFG\n";
constexpr char kCliff[] =  // up, right 11, down
    "family: cliffwalking\nmap:\n"
    "............\n"
    "............\n"
    "............\n"
    "SCCCCCCCCCCG\n";
constexpr char kMinigridEast[] =  // forward, forward, turn right, forward
    "family: minigrid\nmap:\n"
    "#####\n"
    "#>..#\n"
    "#..G#\n"
    "#####\n";
constexpr char kMinigridWest[] =  // turn left, forward, turn left, forward, forward
    "family: minigrid\nmap:\n"
    "#####\n"
    "#<..#\n"
    "#..G#\n"
    "#####\n";
constexpr char
    kLavaDetour[] =  // Minigrid DistShift1: right, 2 forward, left, 6 forward, left, 2 forward
    "family: minigrid\nmap:\n"
    "#########\n"
    "#>.LLL.G#\n"
    "#..LLL..#\n"
    "#.......#\n"
    "#.......#\n"
    "#.......#\n"
    "#########\n";

struct HandCase {
  const char* name;
  const char* text;
  int length;
};
const HandCase kHandCases[] = {
    {"open grid", kOpenGrid, 6},         {"wall detour", kWallDetour, 8},
    {"hole snake", kHoleSnake, 13},      {"cliff", kCliff, 13},
    {"minigrid east", kMinigridEast, 4}, {"minigrid west", kMinigridWest, 5},
    {"lava detour", kLavaDetour, 13},
};

TEST(AStarTest, FindsHandCountedShortestPaths) {
  for (const HandCase& c : kHandCases) {
    SCOPED_TRACE(c.name);
    const Environment env = Build(c.text);
    EXPECT_EQ(PlanLength(env, Planner::kAStar, StartState(env)), c.length);
    auto policy = PlanPolicy(env, Planner::kAStar);
    ASSERT_TRUE(policy.ok()) << policy.status();
    EXPECT_EQ(policy->start_plan_length, c.length);
  }
}

TEST(AStarTest, PlanIsAValidPathToTheGoal) {
  // Replays the plan in the (deterministic) MDP: every step is non-terminal but the last,
  // which reaches a goal with the goal reward.
  const Environment env = Build(kWallDetour);
  auto plan = PlanFrom(env, Planner::kAStar, StartState(env));
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_TRUE(plan->found);
  int state = StartState(env);
  for (size_t i = 0; i < plan->actions.size(); ++i) {
    const auto outcomes = env.mdp.outcomes(state, plan->actions[i]);
    ASSERT_EQ(outcomes.size(), 1u);
    EXPECT_NE(outcomes[0].next_state, state) << "step " << i << " is a no-op";
    EXPECT_EQ(outcomes[0].terminal, i + 1 == plan->actions.size());
    state = outcomes[0].next_state;
  }
  const auto& map = std::get<envs::GridMap>(env.layout);
  EXPECT_EQ(map.cells[state], envs::Cell::kGoal);
}

TEST(AStarTest, MinigridTurnsAreCounted) {
  // Same cells, same Manhattan distance (3); facing away costs the turns.
  const Environment east = Build(kMinigridEast);
  const Environment west = Build(kMinigridWest);
  auto plan = PlanFrom(east, Planner::kAStar, StartState(east));
  ASSERT_TRUE(plan.ok()) << plan.status();
  using namespace envs::minigrid_action;
  EXPECT_EQ(plan->actions, (std::vector<int>{kForward, kForward, kTurnRight, kForward}));
  EXPECT_EQ(PlanLength(west, Planner::kAStar, StartState(west)), 5);
  // From (1, 1) facing north: turn right, then as facing east.
  EXPECT_EQ(PlanLength(east, Planner::kAStar, envs::MinigridState(1, 1, 3, 5)), 5);
}

TEST(AStarTest, TaxiPlanOnGymnasiumMap) {
  const Environment env =
      Build(absl::StrCat("family: taxi\nmap:\n", envs::testing_helpers::kGymnasiumTaxiMap));
  // Taxi at Y (4, 0) with the passenger there, destination B (4, 3): pick up (1); the walls
  // east of (4, 0) and (3, 0) force north to row 2 (2), east to column 3 (3), south (2);
  // drop off (1): 9.
  EXPECT_EQ(PlanLength(env, Planner::kAStar, envs::TaxiState(4, 0, 2, 3)), 9);
  // Taxi at R (0, 0), passenger at G (0, 4), destination R: the walls at (0,1)|(0,2) and
  // (1,1)|(1,2) force the way through row 2 (8 moves each way), pick up, drop off: 18.
  EXPECT_EQ(PlanLength(env, Planner::kAStar, envs::TaxiState(0, 0, 1, 0)), 18);
  // Passenger already aboard at (2, 2), destination G (0, 4): 2 north + 2 east, drop off.
  EXPECT_EQ(PlanLength(env, Planner::kAStar, envs::TaxiState(2, 2, 4, 1)), 5);
  auto plan = PlanFrom(env, Planner::kAStar, envs::TaxiState(4, 0, 2, 3));
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_FALSE(plan->actions.empty());
  EXPECT_EQ(plan->actions.front(), envs::taxi_action::kPickup);
  EXPECT_EQ(plan->actions.back(), envs::taxi_action::kDropoff);
}

TEST(IdaStarTest, SameLengthsAsAStarFromEveryState) {
  std::vector<std::string> texts;
  for (const HandCase& c : kHandCases) texts.emplace_back(c.text);
  texts.push_back(absl::StrCat("family: taxi\nmap:\n", envs::testing_helpers::kGymnasiumTaxiMap));
  for (const std::string& text : texts) {
    SCOPED_TRACE(text);
    const Environment env = Build(text);
    for (int s = 0; s < env.mdp.num_states(); ++s) {
      if (!env.mdp.is_live(s)) continue;
      ASSERT_EQ(PlanLength(env, Planner::kIdaStar, s), PlanLength(env, Planner::kAStar, s))
          << "state " << s;
    }
  }
}

TEST(IdaStarTest, ExpandsNoFewerNodesThanAStar) {
  for (const char* text : {kWallDetour, kHoleSnake, kCliff, kLavaDetour}) {
    SCOPED_TRACE(text);
    const Environment env = Build(text);
    auto a_star = PlanPolicy(env, Planner::kAStar);
    auto ida_star = PlanPolicy(env, Planner::kIdaStar);
    ASSERT_TRUE(a_star.ok()) << a_star.status();
    ASSERT_TRUE(ida_star.ok()) << ida_star.status();
    EXPECT_EQ(a_star->actions.size(), ida_star->actions.size());
    EXPECT_LE(a_star->nodes_expanded, ida_star->nodes_expanded);
    auto one_a = PlanFrom(env, Planner::kAStar, StartState(env));
    auto one_ida = PlanFrom(env, Planner::kIdaStar, StartState(env));
    ASSERT_TRUE(one_a.ok() && one_ida.ok());
    EXPECT_LE(one_a->nodes_expanded, one_ida->nodes_expanded);
    EXPECT_GT(one_a->nodes_expanded, 0);
  }
}

TEST(IdaStarTest, NodeBudgetGivesResourceExhausted) {
  const Environment env = Build(kHoleSnake);
  PlanOptions options;
  options.max_nodes_per_search = 10;  // the snake needs 13 expansions on its path alone
  auto ida = PlanPolicy(env, Planner::kIdaStar, options);
  EXPECT_EQ(ida.status().code(), absl::StatusCode::kResourceExhausted) << ida.status();
  auto a_star = PlanPolicy(env, Planner::kAStar, options);  // A* has no budget
  EXPECT_TRUE(a_star.ok()) << a_star.status();
  options.max_nodes_per_search = 1'000'000;
  EXPECT_TRUE(PlanPolicy(env, Planner::kIdaStar, options).ok());
}

TEST(PlanPolicyTest, NoPlanLeavesStartPlanLengthUnset) {
  // The map parser refuses unreachable goals, so the wall goes into the layout afterwards:
  // the planner searches the layout, and the start is now cut off.
  Environment env = Build("family: gridworld\nmap:\nS.G\n");
  std::get<envs::GridMap>(env.layout).cells[1] = envs::Cell::kWall;
  for (Planner planner : {Planner::kAStar, Planner::kIdaStar}) {
    auto result = PlanPolicy(env, planner);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_FALSE(result->start_plan_length.has_value());
    EXPECT_EQ(result->actions[0], 0);
    EXPECT_GE(result->unplannable_states, 1);
  }
  // A floor pocket walled off from the goal has no plan either.
  const Environment pocket = Build(
      "family: gridworld\nmap:\n"
      "S..#.\n"
      "...#.\n"
      "..G##\n");
  EXPECT_EQ(PlanLength(pocket, Planner::kAStar, 4), -1);
  EXPECT_EQ(PlanLength(pocket, Planner::kIdaStar, 4), -1);
}

TEST(PlanPolicyTest, DeterministicMapPolicyTakesTheShortestPath) {
  for (const char* text : {kOpenGrid, kWallDetour}) {
    SCOPED_TRACE(text);
    const Environment env = Build(text);
    const int length = PlanLength(env, Planner::kAStar, StartState(env));
    for (Planner planner : {Planner::kAStar, Planner::kIdaStar}) {
      auto result = PlanPolicy(env, planner);
      ASSERT_TRUE(result.ok()) << result.status();
      auto expected = envs::ExpectedReturn(env.mdp, result->actions);
      ASSERT_TRUE(expected.ok()) << expected.status();
      // GridWorld's paper reward: cap - t at the goal, 0 a step.
      EXPECT_DOUBLE_EQ(*expected, env.mdp.max_steps() - length);
      auto steps = ExpectedEpisodeLength(env.mdp, result->actions);
      ASSERT_TRUE(steps.ok()) << steps.status();
      EXPECT_DOUBLE_EQ(*steps, length);
      EXPECT_EQ(result->searches, length);  // one search per state on the path
    }
  }
}

TEST(PlanPolicyTest, MatchesTheOptimumOnDeterministicCatalogueLevels) {
  // Deterministic unit-cost levels: the shortest plan is the optimal policy.
  for (const char* name :
       {"cliffwalking/level3", "distshift/level2", "wallslava/level3", "taxi/level2"}) {
    SCOPED_TRACE(name);
    const Environment* env = CatalogueEnvironment(name);
    ASSERT_NE(env, nullptr);
    auto optimum = envs::SolveOptimal(env->mdp);
    ASSERT_TRUE(optimum.ok()) << optimum.status();
    auto result = PlanPolicy(*env, Planner::kAStar);
    ASSERT_TRUE(result.ok()) << result.status();
    auto expected = envs::ExpectedReturn(env->mdp, result->actions);
    ASSERT_TRUE(expected.ok()) << expected.status();
    EXPECT_NEAR(*expected, optimum->optimal_return, 1e-9);
  }
}

TEST(PlanPolicyTest, ReplansInEveryStateTheSlipReaches) {
  // On the slippery lake the agent leaves the plan; every state it can reach under the policy
  // must carry the first action of a plan from that state.
  const Environment* lake = CatalogueEnvironment("frozenlake/level1");
  ASSERT_NE(lake, nullptr);
  const Environment& env = *lake;
  auto result = PlanPolicy(env, Planner::kAStar);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_TRUE(result->start_plan_length.has_value());
  std::vector<bool> reached(env.mdp.num_states(), false);
  std::vector<int> frontier(env.mdp.start_states().begin(), env.mdp.start_states().end());
  for (int s : frontier) reached[s] = true;
  int count = 0;
  while (!frontier.empty()) {
    const int s = frontier.back();
    frontier.pop_back();
    ++count;
    auto plan = PlanFrom(env, Planner::kAStar, s);
    ASSERT_TRUE(plan.ok() && plan->found) << "state " << s;
    EXPECT_EQ(result->actions[s], plan->actions.front()) << "state " << s;
    for (const envs::Outcome& o : env.mdp.outcomes(s, result->actions[s])) {
      if (o.terminal || reached[o.next_state]) continue;
      reached[o.next_state] = true;
      frontier.push_back(o.next_state);
    }
  }
  EXPECT_EQ(result->searches, count);
  EXPECT_GT(count, *result->start_plan_length);  // the slip reaches states off the plan
}

TEST(PlanPolicyTest, ExpectedEpisodeLengthCountsStepsUntilTheEnd) {
  // 0 -> 1 -> 2 (terminal) with action 0; action 1 stays; cap 5.
  envs::MdpBuilder b(3, 2, 5);
  b.AddOutcome(0, 0, 1.0, 1, {0, 0}, false);
  b.AddOutcome(0, 1, 1.0, 0, {0, 0}, false);
  b.AddOutcome(1, 0, 0.5, 2, {1, 0}, true);
  b.AddOutcome(1, 0, 0.5, 1, {0, 0}, false);
  b.AddOutcome(1, 1, 1.0, 1, {0, 0}, false);
  b.AddDeadState(2);
  b.AddStart(0, 1.0);
  auto mdp = std::move(b).Build();
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  // Step 1 to state 1, then each step ends with probability 1/2, up to step 5:
  // 1 + (1 + 1/2 + 1/4 + 1/8) = 2.875.
  auto forward = ExpectedEpisodeLength(*mdp, {0, 0, 0});
  ASSERT_TRUE(forward.ok()) << forward.status();
  EXPECT_DOUBLE_EQ(*forward, 2.875);
  auto stay = ExpectedEpisodeLength(*mdp, {1, 1, 0});
  ASSERT_TRUE(stay.ok());
  EXPECT_DOUBLE_EQ(*stay, 5.0);
  EXPECT_EQ(ExpectedEpisodeLength(*mdp, {0, 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ExpectedEpisodeLength(*mdp, {0, 2, 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace erpo::baselines
