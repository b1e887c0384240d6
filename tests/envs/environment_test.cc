#include "envs/environment.h"

#include <set>
#include <string>
#include <variant>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::envs {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::SizeIs;
using ::testing::UnorderedElementsAre;
using testing_helpers::BuildFromText;
using testing_helpers::IsOutcome;
using testing_helpers::kGymnasiumTaxiMap;
using testing_helpers::OutcomesOf;

// The reward of the single outcome of (state, action) at step t.
double OnlyReward(const TabularMdp& mdp, int state, int action, int t) {
  const auto outcomes = mdp.outcomes(state, action);
  EXPECT_EQ(outcomes.size(), 1u) << "state " << state << " action " << action;
  return outcomes.empty() ? 0.0 : mdp.Reward(outcomes[0], t);
}

// The outcome of (state, action) going to `next`, or a failure.
Outcome OutcomeTo(const TabularMdp& mdp, int state, int action, int next) {
  for (const Outcome& o : mdp.outcomes(state, action)) {
    if (o.next_state == next) return o;
  }
  ADD_FAILURE() << "state " << state << " action " << action << " never reaches " << next;
  return Outcome{};
}

// ---------------------------------------------------------------------------------------------
// FrozenLake. Gymnasium's 4x4 map; state = row * 4 + col:
//    0 S  1 F  2 F  3 F
//    4 F  5 H  6 F  7 H
//    8 F  9 F 10 F 11 H
//   12 H 13 F 14 F 15 G
constexpr char kFrozenLake4x4[] =
    "family: frozenlake\n"
    "map:\n"
    "SFFF\n"
    "FHFH\n"
    "FFFH\n"
    "HFFG\n";

namespace fl = frozen_lake_action;

class FrozenLakeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto env = BuildFromText(kFrozenLake4x4);
    ASSERT_TRUE(env.ok()) << env.status();
    env_ = *std::move(env);
  }
  const TabularMdp& mdp() const { return env_.mdp; }
  Environment env_;
};

TEST_F(FrozenLakeTest, ShapeCapAndStart) {
  EXPECT_EQ(mdp().num_states(), 16);
  EXPECT_EQ(mdp().num_actions(), 4);
  EXPECT_EQ(mdp().max_steps(), 500);  // the paper's cap
  EXPECT_EQ(env_.spec.max_steps, 500);
  EXPECT_THAT(mdp().start_states(), ElementsAre(0));
  EXPECT_THAT(mdp().start_probabilities(), ElementsAre(1.0));
}

TEST_F(FrozenLakeTest, SlipperyCornerMergesOffGridMoves) {
  // State 0, Left: slips Up (off grid: stay), Left (off grid: stay), Down (to 4), 1/3 each.
  EXPECT_THAT(OutcomesOf(mdp(), 0, fl::kLeft),
              UnorderedElementsAre(IsOutcome(0, 2.0 / 3.0, false), IsOutcome(4, 1.0 / 3.0, false)));
  // State 0, Down: Left (stay), Down (4), Right (1).
  EXPECT_THAT(OutcomesOf(mdp(), 0, fl::kDown),
              UnorderedElementsAre(IsOutcome(0, 1.0 / 3.0, false), IsOutcome(4, 1.0 / 3.0, false),
                                   IsOutcome(1, 1.0 / 3.0, false)));
  // State 0, Up: Right (1), Up (stay), Left (stay).
  EXPECT_THAT(OutcomesOf(mdp(), 0, fl::kUp),
              UnorderedElementsAre(IsOutcome(1, 1.0 / 3.0, false), IsOutcome(0, 2.0 / 3.0, false)));
  // Plain moves cost nothing.
  for (const Outcome& o : mdp().outcomes(0, fl::kDown)) EXPECT_EQ(mdp().Reward(o, 3), 0.0);
}

TEST_F(FrozenLakeTest, SlippingIntoAHoleEndsTheEpisodeWithoutReward) {
  // State 1, Down: Left (0), Down (5 = hole, terminal), Right (2).
  EXPECT_THAT(OutcomesOf(mdp(), 1, fl::kDown),
              UnorderedElementsAre(IsOutcome(0, 1.0 / 3.0, false), IsOutcome(5, 1.0 / 3.0, true),
                                   IsOutcome(2, 1.0 / 3.0, false)));
  EXPECT_EQ(mdp().Reward(OutcomeTo(mdp(), 1, fl::kDown, 5), 2), 0.0);
}

TEST_F(FrozenLakeTest, GoalRewardIs500MinusT) {
  // State 14, Right: Down (off grid: stay 14), Right (15 = goal), Up (10).
  EXPECT_THAT(OutcomesOf(mdp(), 14, fl::kRight),
              UnorderedElementsAre(IsOutcome(14, 1.0 / 3.0, false),
                                   IsOutcome(15, 1.0 / 3.0, true),
                                   IsOutcome(10, 1.0 / 3.0, false)));
  const Outcome goal = OutcomeTo(mdp(), 14, fl::kRight, 15);
  EXPECT_EQ(mdp().reward_terms()[goal.reward_id], (RewardTerm{500.0, -1.0}));
  EXPECT_EQ(mdp().Reward(goal, 1), 499.0);   // t counts the step that reaches the goal
  EXPECT_EQ(mdp().Reward(goal, 6), 494.0);
  EXPECT_EQ(mdp().Reward(goal, 500), 0.0);
}

TEST_F(FrozenLakeTest, HolesAndGoalAreDeadStates) {
  const std::set<int> dead = {5, 7, 11, 12, 15};
  for (int s = 0; s < 16; ++s) {
    EXPECT_EQ(mdp().is_live(s), dead.count(s) == 0) << "state " << s;
  }
  EXPECT_EQ(mdp().num_live_states(), 11);
  for (const int s : dead) {
    for (int a = 0; a < 4; ++a) {
      EXPECT_THAT(OutcomesOf(mdp(), s, a), ElementsAre(IsOutcome(s, 1.0, true)));
    }
  }
}

TEST_F(FrozenLakeTest, EveryRowIsADistribution) {
  for (int s = 0; s < 16; ++s) {
    for (int a = 0; a < 4; ++a) {
      double sum = 0.0;
      for (const Outcome& o : mdp().outcomes(s, a)) sum += o.probability;
      EXPECT_NEAR(sum, 1.0, 1e-12);
    }
  }
}

TEST(FrozenLakeOptionsTest, SuccessRateSplitsTheRestBetweenThePerpendiculars) {
  auto env = BuildFromText(absl::StrCat("success_rate: 0.8\n", kFrozenLake4x4));
  ASSERT_TRUE(env.ok()) << env.status();
  // State 9, Right: Right (10) with 0.8; Down (13) and Up (5 = hole) with (1 - 0.8) / 2 each.
  EXPECT_THAT(OutcomesOf(env->mdp, 9, fl::kRight),
              UnorderedElementsAre(IsOutcome(10, 0.8, false), IsOutcome(13, 0.1, false),
                                   IsOutcome(5, 0.1, true)));
  // State 0, Left: Left and Up both stay (0.8 + 0.1), Down to 4 (0.1).
  EXPECT_THAT(OutcomesOf(env->mdp, 0, fl::kLeft),
              UnorderedElementsAre(IsOutcome(0, 0.9, false), IsOutcome(4, 0.1, false)));
}

TEST(FrozenLakeOptionsTest, NonSlipperyIsDeterministic) {
  auto env = BuildFromText(absl::StrCat("slippery: false\n", kFrozenLake4x4));
  ASSERT_TRUE(env.ok()) << env.status();
  const TabularMdp& mdp = env->mdp;
  EXPECT_EQ(mdp.max_branching(), 1);
  EXPECT_THAT(OutcomesOf(mdp, 9, fl::kRight), ElementsAre(IsOutcome(10, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 9, fl::kUp), ElementsAre(IsOutcome(5, 1.0, true)));
  EXPECT_THAT(OutcomesOf(mdp, 9, fl::kDown), ElementsAre(IsOutcome(13, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 9, fl::kLeft), ElementsAre(IsOutcome(8, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 0, fl::kLeft), ElementsAre(IsOutcome(0, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 0, fl::kUp), ElementsAre(IsOutcome(0, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 3, fl::kRight), ElementsAre(IsOutcome(3, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 14, fl::kRight), ElementsAre(IsOutcome(15, 1.0, true)));
}

TEST(FrozenLakeOptionsTest, GymnasiumRewardsAndCaps) {
  auto small = BuildFromText(absl::StrCat("reward: gymnasium\n", kFrozenLake4x4));
  ASSERT_TRUE(small.ok()) << small.status();
  EXPECT_EQ(small->mdp.max_steps(), 100);  // FrozenLake-v1's TimeLimit for 4x4
  const Outcome goal = OutcomeTo(small->mdp, 14, fl::kRight, 15);
  EXPECT_EQ(small->mdp.Reward(goal, 1), 1.0);
  EXPECT_EQ(small->mdp.Reward(goal, 57), 1.0);
  EXPECT_EQ(small->mdp.Reward(OutcomeTo(small->mdp, 14, fl::kRight, 10), 3), 0.0);

  // Gymnasium's 8x8 map (ENVIRONMENTS.md): gym.make("FrozenLake-v1", desc=rows), how a custom
  // map is run, caps at 100 at any size; FrozenLake8x8-v1's 200 is asked for with max_steps.
  constexpr char k8x8[] = "SFFFFFFF\nFFFFFFFF\nFFFHFFFF\nFFFFFHFF\nFFFHFFFF\nFHHFFFHF\nFHFFHFHF\nFFFHFFFG\n";
  auto large = BuildFromText(absl::StrCat("family: frozenlake\nreward: gymnasium\nmap:\n", k8x8));
  ASSERT_TRUE(large.ok()) << large.status();
  EXPECT_EQ(large->mdp.max_steps(), 100);
  auto registered = BuildFromText(absl::StrCat("family: frozenlake\nreward: gymnasium\nmax_steps: 200\nmap:\n", k8x8));
  ASSERT_TRUE(registered.ok()) << registered.status();
  EXPECT_EQ(registered->mdp.max_steps(), 200);
  EXPECT_EQ(large->mdp.num_states(), 64);
  // State 62 (row 7, col 6), Right: Down stays, Right reaches the goal 63, Up goes to 54.
  EXPECT_EQ(large->mdp.Reward(OutcomeTo(large->mdp, 62, fl::kRight, 63), 10), 1.0);
  EXPECT_TRUE(OutcomeTo(large->mdp, 62, fl::kRight, 63).terminal);
}

TEST(FrozenLakeOptionsTest, MaxStepsOverridesTheCap) {
  auto env = BuildFromText(absl::StrCat("max_steps: 42\n", kFrozenLake4x4));
  ASSERT_TRUE(env.ok()) << env.status();
  EXPECT_EQ(env->mdp.max_steps(), 42);
}

// ---------------------------------------------------------------------------------------------
// CliffWalking: Gymnasium's 4x12 map; state = row * 12 + col. Start 36 (bottom left), goal 47
// (bottom right), cliff 37..46.
constexpr char kCliffMap[] =
    "map:\n"
    "............\n"
    "............\n"
    "............\n"
    "SCCCCCCCCCCG\n";

namespace cw = cliff_walking_action;

absl::StatusOr<Environment> BuildCliff(absl::string_view options) {
  return BuildFromText(absl::StrCat("family: cliffwalking\n", options, kCliffMap));
}

TEST(CliffWalkingTest, ShapeCapStartAndDeadCells) {
  auto env = BuildCliff("");
  ASSERT_TRUE(env.ok()) << env.status();
  const TabularMdp& mdp = env->mdp;
  EXPECT_EQ(mdp.num_states(), 48);
  EXPECT_EQ(mdp.num_actions(), 4);
  EXPECT_EQ(mdp.max_steps(), 2000);
  EXPECT_THAT(mdp.start_states(), ElementsAre(36));
  for (int s = 37; s <= 47; ++s) EXPECT_FALSE(mdp.is_live(s)) << s;
  EXPECT_EQ(mdp.num_live_states(), 37);
}

TEST(CliffWalkingTest, MovesAndEdges) {
  auto env = BuildCliff("");
  ASSERT_TRUE(env.ok()) << env.status();
  const TabularMdp& mdp = env->mdp;
  EXPECT_THAT(OutcomesOf(mdp, 24, cw::kUp), ElementsAre(IsOutcome(12, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 24, cw::kRight), ElementsAre(IsOutcome(25, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 24, cw::kDown), ElementsAre(IsOutcome(36, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 25, cw::kLeft), ElementsAre(IsOutcome(24, 1.0, false)));
  // Edges clamp: the agent stays.
  EXPECT_THAT(OutcomesOf(mdp, 0, cw::kUp), ElementsAre(IsOutcome(0, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 0, cw::kLeft), ElementsAre(IsOutcome(0, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 11, cw::kRight), ElementsAre(IsOutcome(11, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 36, cw::kDown), ElementsAre(IsOutcome(36, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 36, cw::kLeft), ElementsAre(IsOutcome(36, 1.0, false)));
  EXPECT_EQ(OnlyReward(mdp, 24, cw::kUp, 1), -1.0);
  EXPECT_EQ(OnlyReward(mdp, 0, cw::kUp, 1999), -1.0);
}

TEST(CliffWalkingTest, CliffSendsBackToStartWithoutEndingTheEpisode) {
  auto env = BuildCliff("");
  ASSERT_TRUE(env.ok()) << env.status();
  const TabularMdp& mdp = env->mdp;
  // From 25 (above cliff cell 37) Down, and from the start Right: both back to 36.
  EXPECT_THAT(OutcomesOf(mdp, 25, cw::kDown), ElementsAre(IsOutcome(36, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 36, cw::kRight), ElementsAre(IsOutcome(36, 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, 34, cw::kDown), ElementsAre(IsOutcome(36, 1.0, false)));
  // The paper's default: the cliff costs just the step.
  EXPECT_EQ(OnlyReward(mdp, 25, cw::kDown, 5), -1.0);
}

TEST(CliffWalkingTest, GoalEndsTheEpisode) {
  auto paper = BuildCliff("");
  ASSERT_TRUE(paper.ok()) << paper.status();
  EXPECT_THAT(OutcomesOf(paper->mdp, 35, cw::kDown), ElementsAre(IsOutcome(47, 1.0, true)));
  EXPECT_EQ(OnlyReward(paper->mdp, 35, cw::kDown, 13), 500.0);
  EXPECT_EQ(OnlyReward(paper->mdp, 35, cw::kDown, 1000), 500.0);

  auto gym = BuildCliff("reward: gymnasium\n");
  ASSERT_TRUE(gym.ok()) << gym.status();
  EXPECT_THAT(OutcomesOf(gym->mdp, 35, cw::kDown), ElementsAre(IsOutcome(47, 1.0, true)));
  EXPECT_EQ(OnlyReward(gym->mdp, 35, cw::kDown, 13), -1.0);
}

TEST(CliffWalkingTest, GymnasiumAndCustomCliffPenalty) {
  auto gym = BuildCliff("reward: gymnasium\n");
  ASSERT_TRUE(gym.ok()) << gym.status();
  EXPECT_THAT(OutcomesOf(gym->mdp, 25, cw::kDown), ElementsAre(IsOutcome(36, 1.0, false)));
  EXPECT_EQ(OnlyReward(gym->mdp, 25, cw::kDown, 1), -100.0);
  EXPECT_EQ(OnlyReward(gym->mdp, 24, cw::kUp, 1), -1.0);

  auto custom = BuildCliff("cliff_penalty: -50\n");
  ASSERT_TRUE(custom.ok()) << custom.status();
  EXPECT_EQ(OnlyReward(custom->mdp, 25, cw::kDown, 1), -50.0);
  EXPECT_EQ(OnlyReward(custom->mdp, 35, cw::kDown, 1), 500.0);  // goal still the paper's
}

TEST(CliffWalkingTest, SlipperyOption) {
  auto env = BuildCliff("slippery: true\n");
  ASSERT_TRUE(env.ok()) << env.status();
  // 24 (row 2, col 0), Right: Up (12), Right (25), Down (36), 1/3 each.
  EXPECT_THAT(OutcomesOf(env->mdp, 24, cw::kRight),
              UnorderedElementsAre(IsOutcome(12, 1.0 / 3.0, false),
                                   IsOutcome(25, 1.0 / 3.0, false),
                                   IsOutcome(36, 1.0 / 3.0, false)));
  // 26, Down: Right (27), Down (38 = cliff: back to 36), Left (25).
  EXPECT_THAT(OutcomesOf(env->mdp, 26, cw::kDown),
              UnorderedElementsAre(IsOutcome(27, 1.0 / 3.0, false),
                                   IsOutcome(36, 1.0 / 3.0, false),
                                   IsOutcome(25, 1.0 / 3.0, false)));
}

// ---------------------------------------------------------------------------------------------
// Taxi.
namespace tx = taxi_action;
constexpr int kR = 0, kG = 1, kY = 2, kB = 3, kInTaxi = 4;

const std::string kGymnasiumTaxi = absl::StrCat("family: taxi\nmap:\n", kGymnasiumTaxiMap);

class TaxiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto env = BuildFromText(kGymnasiumTaxi);
    ASSERT_TRUE(env.ok()) << env.status();
    env_ = *std::move(env);
  }
  const TabularMdp& mdp() const { return env_.mdp; }
  Environment env_;
};

TEST(TaxiStateTest, EncodingIsGymnasiums) {
  // ((row * 5 + col) * 5 + passenger) * 4 + destination.
  EXPECT_EQ(TaxiState(0, 0, 0, 0), 0);
  EXPECT_EQ(TaxiState(0, 0, 0, 1), 1);
  EXPECT_EQ(TaxiState(0, 0, 1, 0), 4);
  EXPECT_EQ(TaxiState(0, 1, 0, 0), 20);
  EXPECT_EQ(TaxiState(1, 0, 0, 0), 100);
  EXPECT_EQ(TaxiState(4, 4, 4, 3), 499);
  EXPECT_EQ(TaxiState(3, 1, 2, 0), 328);  // Gymnasium's docs example: (3, 1, 2, 0) -> 328
}

TEST_F(TaxiTest, ShapeCapAndDeadStates) {
  EXPECT_EQ(mdp().num_states(), 500);
  EXPECT_EQ(mdp().num_actions(), 6);
  EXPECT_EQ(mdp().max_steps(), 2000);
  // Passenger at its destination: reached only as the episode ends. 25 cells x 4 = 100 dead.
  EXPECT_EQ(mdp().num_live_states(), 400);
  EXPECT_FALSE(mdp().is_live(TaxiState(2, 2, kG, kG)));
  EXPECT_TRUE(mdp().is_live(TaxiState(2, 2, kInTaxi, kG)));
}

TEST_F(TaxiTest, StartIsUniformOverTheThreeHundredWaitingStates) {
  std::set<int> expected;
  for (int r = 0; r < 5; ++r) {
    for (int c = 0; c < 5; ++c) {
      for (int p = 0; p < 4; ++p) {
        for (int d = 0; d < 4; ++d) {
          if (p != d) expected.insert(TaxiState(r, c, p, d));
        }
      }
    }
  }
  ASSERT_EQ(expected.size(), 300u);
  const std::set<int> starts(mdp().start_states().begin(), mdp().start_states().end());
  EXPECT_EQ(starts, expected);
  EXPECT_EQ(mdp().start_states().size(), 300u);
  for (const double p : mdp().start_probabilities()) EXPECT_NEAR(p, 1.0 / 300.0, 1e-15);
}

TEST_F(TaxiTest, MovesStepAndCostOne) {
  const int p = kY, d = kB;  // passenger waiting, irrelevant to moves
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(2, 2, p, d), tx::kSouth),
              ElementsAre(IsOutcome(TaxiState(3, 2, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(2, 2, p, d), tx::kNorth),
              ElementsAre(IsOutcome(TaxiState(1, 2, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(2, 2, p, d), tx::kEast),
              ElementsAre(IsOutcome(TaxiState(2, 3, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(2, 2, p, d), tx::kWest),
              ElementsAre(IsOutcome(TaxiState(2, 1, p, d), 1.0, false)));
  EXPECT_EQ(OnlyReward(mdp(), TaxiState(2, 2, p, d), tx::kSouth, 1), -1.0);
  // The grid's edges leave the taxi where it is.
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(4, 2, p, d), tx::kSouth),
              ElementsAre(IsOutcome(TaxiState(4, 2, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(0, 2, p, d), tx::kNorth),
              ElementsAre(IsOutcome(TaxiState(0, 2, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(1, 4, p, d), tx::kEast),
              ElementsAre(IsOutcome(TaxiState(1, 4, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(1, 0, p, d), tx::kWest),
              ElementsAre(IsOutcome(TaxiState(1, 0, p, d), 1.0, false)));
}

TEST_F(TaxiTest, GymnasiumWallsBlockEastAndWest) {
  // ENVIRONMENTS.md: walls between (0,1)|(0,2), (1,1)|(1,2), (3,0)|(3,1), (3,2)|(3,3),
  // (4,0)|(4,1), (4,2)|(4,3).
  const int walls[][2] = {{0, 1}, {1, 1}, {3, 0}, {3, 2}, {4, 0}, {4, 2}};
  const int p = kR, d = kG;
  for (const auto& w : walls) {
    const int row = w[0], west_col = w[1];
    const int west = TaxiState(row, west_col, p, d);
    const int east = TaxiState(row, west_col + 1, p, d);
    EXPECT_THAT(OutcomesOf(mdp(), west, tx::kEast), ElementsAre(IsOutcome(west, 1.0, false)))
        << "row " << row << " col " << west_col;
    EXPECT_THAT(OutcomesOf(mdp(), east, tx::kWest), ElementsAre(IsOutcome(east, 1.0, false)))
        << "row " << row << " col " << west_col + 1;
    EXPECT_EQ(OnlyReward(mdp(), west, tx::kEast, 1), -1.0);
  }
  // Where there is no wall the move happens: (0,0) -> (0,1), (2,1) -> (2,2), (3,1) -> (3,2).
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(0, 0, p, d), tx::kEast),
              ElementsAre(IsOutcome(TaxiState(0, 1, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(2, 1, p, d), tx::kEast),
              ElementsAre(IsOutcome(TaxiState(2, 2, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(3, 2, p, d), tx::kWest),
              ElementsAre(IsOutcome(TaxiState(3, 1, p, d), 1.0, false)));
  // Gymnasium's walls are vertical only: north/south never blocked inside the grid.
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(3, 0, p, d), tx::kSouth),
              ElementsAre(IsOutcome(TaxiState(4, 0, p, d), 1.0, false)));
}

TEST_F(TaxiTest, PickupAtThePassengersDepot) {
  // Taxi at R = (0,0), passenger waiting at R, going to B: into the taxi, -1.
  const int s = TaxiState(0, 0, kR, kB);
  EXPECT_THAT(OutcomesOf(mdp(), s, tx::kPickup),
              ElementsAre(IsOutcome(TaxiState(0, 0, kInTaxi, kB), 1.0, false)));
  EXPECT_EQ(OnlyReward(mdp(), s, tx::kPickup, 1), -1.0);
  // Passenger at B = (4,3), going to G.
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(4, 3, kB, kG), tx::kPickup),
              ElementsAre(IsOutcome(TaxiState(4, 3, kInTaxi, kG), 1.0, false)));
}

TEST_F(TaxiTest, IllegalPickupCostsTenAndChangesNothing) {
  // Not at the passenger's depot (passenger at R, taxi at (0,1); taxi at G with passenger at R).
  for (const int s : {TaxiState(0, 1, kR, kB), TaxiState(0, 4, kR, kB),
                      TaxiState(2, 2, kInTaxi, kB)}) {  // already aboard
    EXPECT_THAT(OutcomesOf(mdp(), s, tx::kPickup), ElementsAre(IsOutcome(s, 1.0, false))) << s;
    EXPECT_EQ(OnlyReward(mdp(), s, tx::kPickup, 1), -10.0);
  }
}

TEST_F(TaxiTest, CorrectDropoffEndsTheEpisode) {
  // Passenger aboard, taxi at the destination B = (4,3).
  const int s = TaxiState(4, 3, kInTaxi, kB);
  EXPECT_THAT(OutcomesOf(mdp(), s, tx::kDropoff),
              ElementsAre(IsOutcome(TaxiState(4, 3, kB, kB), 1.0, true)));
  EXPECT_EQ(OnlyReward(mdp(), s, tx::kDropoff, 1), 2500.0);
  EXPECT_EQ(OnlyReward(mdp(), s, tx::kDropoff, 1999), 2500.0);

  auto gym = BuildFromText(absl::StrCat("reward: gymnasium\n", kGymnasiumTaxi));
  ASSERT_TRUE(gym.ok()) << gym.status();
  EXPECT_EQ(gym->mdp.max_steps(), 200);  // Taxi-v3's TimeLimit
  EXPECT_EQ(OnlyReward(gym->mdp, s, tx::kDropoff, 1), 20.0);
  EXPECT_EQ(OnlyReward(gym->mdp, TaxiState(0, 1, kR, kB), tx::kPickup, 1), -10.0);
}

TEST_F(TaxiTest, DropoffAtAnotherDepotLeavesThePassengerThere) {
  // Aboard, going to B, taxi at G = (0,4): the passenger now waits at G; -1, not terminal.
  const int s = TaxiState(0, 4, kInTaxi, kB);
  EXPECT_THAT(OutcomesOf(mdp(), s, tx::kDropoff),
              ElementsAre(IsOutcome(TaxiState(0, 4, kG, kB), 1.0, false)));
  EXPECT_EQ(OnlyReward(mdp(), s, tx::kDropoff, 1), -1.0);
  // At Y = (4,0), going to R.
  EXPECT_THAT(OutcomesOf(mdp(), TaxiState(4, 0, kInTaxi, kR), tx::kDropoff),
              ElementsAre(IsOutcome(TaxiState(4, 0, kY, kR), 1.0, false)));
}

TEST_F(TaxiTest, IllegalDropoffCostsTenAndChangesNothing) {
  // Aboard but not at a depot; or at a depot with the passenger not aboard.
  for (const int s : {TaxiState(2, 2, kInTaxi, kB), TaxiState(0, 0, kR, kG),
                      TaxiState(4, 3, kY, kB)}) {
    EXPECT_THAT(OutcomesOf(mdp(), s, tx::kDropoff), ElementsAre(IsOutcome(s, 1.0, false))) << s;
    EXPECT_EQ(OnlyReward(mdp(), s, tx::kDropoff, 1), -10.0);
  }
}

TEST(TaxiDividerTest, HorizontalDividersBlockNorthAndSouth) {
  // A divider line under row 1: '-' at column 5 walls (1,2) off from (2,2).
  auto env = BuildFromText(
      "family: taxi\n"
      "map:\n"
      "+---------+\n"
      "|R: | : :G|\n"
      "| : | : : |\n"
      "+ + +-+ + +\n"
      "| : : : : |\n"
      "| | : | : |\n"
      "|Y| : |B: |\n"
      "+---------+\n");
  ASSERT_TRUE(env.ok()) << env.status();
  const TabularMdp& mdp = env->mdp;
  const int p = kR, d = kB;
  EXPECT_THAT(OutcomesOf(mdp, TaxiState(1, 2, p, d), tx::kSouth),
              ElementsAre(IsOutcome(TaxiState(1, 2, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, TaxiState(2, 2, p, d), tx::kNorth),
              ElementsAre(IsOutcome(TaxiState(2, 2, p, d), 1.0, false)));
  EXPECT_EQ(OnlyReward(mdp, TaxiState(1, 2, p, d), tx::kSouth, 1), -1.0);
  // Next to the divider the way is open.
  EXPECT_THAT(OutcomesOf(mdp, TaxiState(1, 1, p, d), tx::kSouth),
              ElementsAre(IsOutcome(TaxiState(2, 1, p, d), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp, TaxiState(2, 3, p, d), tx::kNorth),
              ElementsAre(IsOutcome(TaxiState(1, 3, p, d), 1.0, false)));
  // East-west moves across that row boundary are unaffected.
  EXPECT_THAT(OutcomesOf(mdp, TaxiState(1, 2, p, d), tx::kEast),
              ElementsAre(IsOutcome(TaxiState(1, 3, p, d), 1.0, false)));
}

// ---------------------------------------------------------------------------------------------
// Minigrid. A 5 x 4 grid; state = (y * 5 + x) * 4 + dir:
//   #####    y = 0
//   #>LG#    y = 1: agent (1,1) facing east, lava (2,1), goal (3,1)
//   #...#    y = 2
//   #####    y = 3
constexpr char kMinigrid[] =
    "family: minigrid\n"
    "map:\n"
    "#####\n"
    "#>LG#\n"
    "#...#\n"
    "#####\n";

namespace mg = minigrid_action;
constexpr int kEast = 0, kSouth = 1, kWest = 2, kNorth = 3;
constexpr int S(int x, int y, int dir) { return MinigridState(x, y, dir, 5); }

class MinigridTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto env = BuildFromText(kMinigrid);
    ASSERT_TRUE(env.ok()) << env.status();
    env_ = *std::move(env);
  }
  const TabularMdp& mdp() const { return env_.mdp; }
  Environment env_;
};

TEST(MinigridStateTest, Encoding) {
  EXPECT_EQ(MinigridState(0, 0, 0, 5), 0);
  EXPECT_EQ(MinigridState(0, 0, 3, 5), 3);
  EXPECT_EQ(MinigridState(1, 0, 0, 5), 4);
  EXPECT_EQ(MinigridState(1, 1, 0, 5), 24);  // (1 * 5 + 1) * 4
  EXPECT_EQ(MinigridState(2, 3, 1, 9), 117);  // (3 * 9 + 2) * 4 + 1
}

TEST_F(MinigridTest, ShapeCapAndStart) {
  EXPECT_EQ(mdp().num_states(), 5 * 4 * 4);
  EXPECT_EQ(mdp().num_actions(), 3);
  EXPECT_EQ(mdp().max_steps(), 2000);
  EXPECT_THAT(mdp().start_states(), ElementsAre(S(1, 1, kEast)));
  EXPECT_THAT(mdp().start_probabilities(), ElementsAre(1.0));
  // Live: the four floor cells (1,1), (1,2), (2,2), (3,2) in each direction.
  EXPECT_EQ(mdp().num_live_states(), 16);
  EXPECT_FALSE(mdp().is_live(S(0, 0, kEast)));
  EXPECT_FALSE(mdp().is_live(S(2, 1, kEast)));  // lava
  EXPECT_FALSE(mdp().is_live(S(3, 1, kNorth)));  // goal
}

TEST_F(MinigridTest, TurnsChangeOnlyTheDirection) {
  for (int dir = 0; dir < 4; ++dir) {
    EXPECT_THAT(OutcomesOf(mdp(), S(1, 2, dir), mg::kTurnLeft),
                ElementsAre(IsOutcome(S(1, 2, (dir + 3) % 4), 1.0, false)));
    EXPECT_THAT(OutcomesOf(mdp(), S(1, 2, dir), mg::kTurnRight),
                ElementsAre(IsOutcome(S(1, 2, (dir + 1) % 4), 1.0, false)));
    EXPECT_EQ(OnlyReward(mdp(), S(1, 2, dir), mg::kTurnLeft, 1), 0.0);
  }
  // Explicitly: east turning left faces north; north turning right faces east.
  EXPECT_THAT(OutcomesOf(mdp(), S(1, 1, kEast), mg::kTurnLeft),
              ElementsAre(IsOutcome(S(1, 1, kNorth), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), S(1, 1, kNorth), mg::kTurnRight),
              ElementsAre(IsOutcome(S(1, 1, kEast), 1.0, false)));
}

TEST_F(MinigridTest, ForwardMovesOrIsBlockedByWalls) {
  EXPECT_THAT(OutcomesOf(mdp(), S(1, 1, kSouth), mg::kForward),
              ElementsAre(IsOutcome(S(1, 2, kSouth), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), S(1, 2, kEast), mg::kForward),
              ElementsAre(IsOutcome(S(2, 2, kEast), 1.0, false)));
  EXPECT_EQ(OnlyReward(mdp(), S(1, 2, kEast), mg::kForward, 1), 0.0);
  // Into walls: no move.
  EXPECT_THAT(OutcomesOf(mdp(), S(1, 1, kNorth), mg::kForward),
              ElementsAre(IsOutcome(S(1, 1, kNorth), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), S(1, 1, kWest), mg::kForward),
              ElementsAre(IsOutcome(S(1, 1, kWest), 1.0, false)));
  EXPECT_THAT(OutcomesOf(mdp(), S(3, 2, kSouth), mg::kForward),
              ElementsAre(IsOutcome(S(3, 2, kSouth), 1.0, false)));
}

TEST_F(MinigridTest, LavaEndsTheEpisodeWithoutReward) {
  const auto outcomes = OutcomesOf(mdp(), S(1, 1, kEast), mg::kForward);
  ASSERT_THAT(outcomes, SizeIs(1));
  EXPECT_TRUE(outcomes[0].terminal);
  EXPECT_EQ(mdp().Reward(outcomes[0], 1), 0.0);
  // From below, (2,2) facing north: also lava.
  const auto below = OutcomesOf(mdp(), S(2, 2, kNorth), mg::kForward);
  ASSERT_THAT(below, SizeIs(1));
  EXPECT_TRUE(below[0].terminal);
  EXPECT_EQ(mdp().Reward(below[0], 10), 0.0);
}

TEST_F(MinigridTest, GoalRewardIs2000MinusT) {
  // (3,2) facing north steps onto the goal (3,1).
  const auto outcomes = OutcomesOf(mdp(), S(3, 2, kNorth), mg::kForward);
  ASSERT_THAT(outcomes, SizeIs(1));
  EXPECT_TRUE(outcomes[0].terminal);
  EXPECT_EQ(mdp().Reward(outcomes[0], 1), 1999.0);
  EXPECT_EQ(mdp().Reward(outcomes[0], 5), 1995.0);
}

TEST(MinigridOptionsTest, GymnasiumRewardIsOneMinusNineTenthsOfTheTimeUsed) {
  auto env = BuildFromText(absl::StrCat("reward: gymnasium\n", kMinigrid));
  ASSERT_TRUE(env.ok()) << env.status();
  // Minigrid's max_steps = 4 * width * height = 4 * 5 * 4 = 80.
  EXPECT_EQ(env->mdp.max_steps(), 80);
  const auto outcomes = OutcomesOf(env->mdp, S(3, 2, kNorth), mg::kForward);
  ASSERT_THAT(outcomes, SizeIs(1));
  EXPECT_NEAR(env->mdp.Reward(outcomes[0], 8), 1.0 - 0.9 * 8.0 / 80.0, 1e-12);  // 0.91
  EXPECT_NEAR(env->mdp.Reward(outcomes[0], 80), 0.1, 1e-12);
  EXPECT_EQ(OnlyReward(env->mdp, S(1, 1, kEast), mg::kForward, 3), 0.0);  // lava still 0
}

TEST(MinigridOptionsTest, StartDirectionFromTheAgentLetter) {
  // The same grid with the agent facing each way; (1,1) in a 5-wide grid is cell 6.
  const char letters[] = {'>', 'v', '<', '^'};
  for (int dir = 0; dir < 4; ++dir) {
    auto env = BuildFromText(absl::StrCat("family: minigrid\nmap:\n#####\n#", std::string(1, letters[dir]),
                                          "LG#\n#...#\n#####\n"));
    ASSERT_TRUE(env.ok()) << env.status();
    EXPECT_THAT(env->mdp.start_states(), ElementsAre(S(1, 1, dir))) << letters[dir];
  }
}

TEST(MinigridOptionsTest, DistShiftStartsAtOneOneFacingEast) {
  const Environment* env = testing_helpers::CatalogueEnvironment("distshift/base");
  ASSERT_NE(env, nullptr);
  // 9 wide x 7 high: (1 * 9 + 1) * 4 + 0 = 40; the goal at (7,1) is dead.
  EXPECT_EQ(env->mdp.num_states(), 9 * 7 * 4);
  EXPECT_THAT(env->mdp.start_states(), ElementsAre(40));
  EXPECT_FALSE(env->mdp.is_live(MinigridState(7, 1, 0, 9)));
  EXPECT_FALSE(env->mdp.is_live(MinigridState(3, 1, 0, 9)));  // lava
  EXPECT_TRUE(env->mdp.is_live(MinigridState(2, 1, 0, 9)));
}

// ---------------------------------------------------------------------------------------------
// GridWorld from a map: several starts (uniform), walls block, 'L' ends the episode.
TEST(GridWorldMapTest, WallsBlockAndStartsAreUniform) {
  // 4 x 3; state = y * 4 + x.
  //   S.#G     0 1 2 3
  //   ..#.     4 5 6 7
  //   S...     8 9 10 11
  auto env = BuildFromText("family: gridworld\nmap:\nS.#G\n..#.\nS...\n");
  ASSERT_TRUE(env.ok()) << env.status();
  const TabularMdp& mdp = env->mdp;
  EXPECT_EQ(mdp.num_states(), 12);
  EXPECT_EQ(mdp.max_steps(), 20 * 4);  // 20 a side of the larger dimension
  EXPECT_THAT(mdp.start_states(), ElementsAre(0, 8));
  EXPECT_THAT(mdp.start_probabilities(), ElementsAre(0.5, 0.5));
  // GridWorld uses FrozenLake's action ids: 0 Left, 1 Down, 2 Right, 3 Up.
  EXPECT_THAT(OutcomesOf(mdp, 1, fl::kRight), ElementsAre(IsOutcome(1, 1.0, false)));  // wall
  EXPECT_THAT(OutcomesOf(mdp, 7, fl::kUp), ElementsAre(IsOutcome(3, 1.0, true)));
  EXPECT_EQ(OnlyReward(mdp, 7, fl::kUp, 7), 80.0 - 7.0);  // cap - t
  EXPECT_FALSE(mdp.is_live(2));
}

// ---------------------------------------------------------------------------------------------
// Errors from BuildEnvironment point into the spec's file.
TEST(BuildEnvironmentErrorTest, MapErrorsCarryTheLineInTheFile) {
  // Lines: 1 family, 2 comment, 3 description, 4 map:, 5 SFF, 6 FXF, 7 FFG.
  auto env = BuildFromText(
      "family: frozenlake\n# a comment\ndescription: x\nmap:\nSFF\nFXF\nFFG\n");
  ASSERT_FALSE(env.ok());
  EXPECT_THAT(env.status().message(), HasSubstr("line 6, column 2"));
  EXPECT_THAT(env.status().message(), HasSubstr("'X'"));
}

TEST(BuildEnvironmentErrorTest, GridAndTaxiErrorsCarryTheLineInTheFile) {
  // Minigrid: 'S' is not an agent letter; line 1 family, 2 map:, 3..5 rows; 'S' on line 4.
  auto grid = BuildFromText("family: minigrid\nmap:\n#####\n#S.G#\n#####\n");
  ASSERT_FALSE(grid.ok());
  EXPECT_THAT(grid.status().message(), HasSubstr("line 4, column 2"));
  EXPECT_THAT(grid.status().message(), HasSubstr("'S'"));

  // Taxi: lines 1 family, 2 blank, 3 map:, 4 border, 5 first row; an 'X' cell in the second
  // row of cells, file line 6, column 2.
  auto taxi = BuildFromText(
      "family: taxi\n\nmap:\n+---------+\n|R: | : :G|\n|X: | : : |\n| : : : : |\n| | : | : |\n"
      "|Y| : |B: |\n+---------+\n");
  ASSERT_FALSE(taxi.ok());
  EXPECT_THAT(taxi.status().message(), HasSubstr("line 6, column 2"));
  EXPECT_THAT(taxi.status().message(), HasSubstr("'X'"));
}

TEST(BuildEnvironmentErrorTest, CliffWalkingRefusesLavaAndUnreachableGoals) {
  auto lava = BuildFromText("family: cliffwalking\nmap:\nS.L.G\n");
  ASSERT_FALSE(lava.ok());
  EXPECT_THAT(lava.status().message(), HasSubstr("line 3, column 3"));
  // The cliff blocks the only way: unreachable goal, reported at the start.
  auto blocked = BuildFromText("family: cliffwalking\nmap:\nSCG\n");
  ASSERT_FALSE(blocked.ok());
  EXPECT_THAT(blocked.status().message(), HasSubstr("line 3, column 1"));
  EXPECT_THAT(blocked.status().message(), HasSubstr("unreachable"));
}

TEST(EnvironmentTest, MapTextIsTheLayoutInTheFamilysDialect) {
  auto fl_env = BuildFromText(kFrozenLake4x4);
  ASSERT_TRUE(fl_env.ok());
  EXPECT_EQ(fl_env->MapText(), "SFFF\nFHFH\nFFFH\nHFFG\n");
  auto mg_env = BuildFromText(kMinigrid);
  ASSERT_TRUE(mg_env.ok());
  EXPECT_EQ(mg_env->MapText(), "#####\n#>LG#\n#...#\n#####\n");
  auto taxi = BuildFromText(kGymnasiumTaxi);
  ASSERT_TRUE(taxi.ok());
  EXPECT_TRUE(std::holds_alternative<TaxiMap>(taxi->layout));
  EXPECT_EQ(taxi->MapText(), kGymnasiumTaxiMap);
}

TEST(EnvironmentTest, MapRulesPerFamily) {
  EXPECT_EQ(MapRulesFor(Family::kFrozenLake).dialect, MapDialect::kFrozenLake);
  EXPECT_TRUE(MapRulesFor(Family::kCliffWalking).allow_cliffs);
  EXPECT_FALSE(MapRulesFor(Family::kCliffWalking).allow_holes);
  EXPECT_TRUE(MapRulesFor(Family::kMinigrid).directional_start);
  EXPECT_GT(MapRulesFor(Family::kGridWorld).max_starts, 1);
  EXPECT_GT(MapRulesFor(Family::kFrozenLake).max_starts, 1);  // Gymnasium: uniform among 'S'
  EXPECT_EQ(MapRulesFor(Family::kCliffWalking).max_starts, 1);
}

// Gymnasium starts a FrozenLake episode uniformly among its 'S' cells.
TEST(FrozenLakeOptionsTest, SeveralStartCellsStartUniformly) {
  auto env = BuildFromText("family: frozenlake\nmap:\nSFS\nFHF\nSFG\n");
  ASSERT_TRUE(env.ok()) << env.status();
  EXPECT_THAT(std::vector<int32_t>(env->mdp.start_states().begin(), env->mdp.start_states().end()),
              ::testing::ElementsAre(0, 2, 6));
  for (const double p : env->mdp.start_probabilities()) EXPECT_DOUBLE_EQ(p, 1.0 / 3.0);
  auto cliff = BuildFromText("family: cliffwalking\nmap:\nS.S\n..G\n");
  EXPECT_FALSE(cliff.ok());  // CliffWalking's cliff sends the agent back to its one start
}

}  // namespace
}  // namespace erpo::envs

