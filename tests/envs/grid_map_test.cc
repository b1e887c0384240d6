#include "envs/grid_map.h"

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "envs/environment.h"
#include "envs/random.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::envs {
namespace {

using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

MapRules FrozenLakeRules() { return MapRulesFor(Family::kFrozenLake); }

std::string ErrorOf(absl::string_view text, const MapRules& rules) {
  auto map = ParseGridMap(text, rules);
  EXPECT_FALSE(map.ok()) << "parsed:\n" << text;
  return map.ok() ? std::string() : std::string(map.status().message());
}

// Gymnasium's 8x8 map, as ENVIRONMENTS.md gives it.
constexpr char kGymnasium8x8[] =
    "SFFFFFFF\nFFFFFFFF\nFFFHFFFF\nFFFFFHFF\nFFFHFFFF\nFHHFFFHF\nFHFFHFHF\nFFFHFFFG\n";

TEST(GridMapTest, ParsesGymnasiumsEightByEight) {
  auto map = ParseGridMap(kGymnasium8x8, FrozenLakeRules());
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->width, 8);
  EXPECT_EQ(map->height, 8);
  EXPECT_THAT(map->starts, ElementsAre(0));
  // Holes by row: 0, 0, 1, 1, 1, 3, 3, 1 = 10.
  EXPECT_EQ(map->CountCells(Cell::kHole), 10);
  EXPECT_EQ(map->CountCells(Cell::kGoal), 1);
  EXPECT_EQ(map->at(7, 7), Cell::kGoal);
  EXPECT_EQ(map->at(3, 2), Cell::kHole);   // row 2 "FFFHFFFF"
  EXPECT_EQ(map->at(1, 5), Cell::kHole);   // row 5 "FHHFFFHF"
  EXPECT_EQ(map->at(2, 5), Cell::kHole);
  EXPECT_EQ(map->at(6, 6), Cell::kHole);   // row 6 "FHFFHFHF"
  EXPECT_EQ(map->at(0, 0), Cell::kFloor);  // the start is floor
  EXPECT_EQ(map->index(3, 2), 19);
}

TEST(GridMapTest, ParsesTheGridDialect) {
  auto map = ParseGridMap("#####\n#>LG#\n#...#\n#####\n", MapRulesFor(Family::kMinigrid));
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->width, 5);
  EXPECT_EQ(map->height, 4);
  EXPECT_THAT(map->starts, ElementsAre(6));
  EXPECT_EQ(map->start_direction, 0);
  EXPECT_EQ(map->at(0, 0), Cell::kWall);
  EXPECT_EQ(map->at(2, 1), Cell::kHole);
  EXPECT_EQ(map->at(3, 1), Cell::kGoal);
  EXPECT_EQ(map->CountCells(Cell::kWall), 14);

  auto cliff = ParseGridMap("....\nSCCG\n", MapRulesFor(Family::kCliffWalking));
  ASSERT_TRUE(cliff.ok()) << cliff.status();
  EXPECT_EQ(cliff->CountCells(Cell::kCliff), 2);
  EXPECT_THAT(cliff->starts, ElementsAre(4));
}

TEST(GridMapTest, IgnoresBlankLinesTrailingSpaceAndCarriageReturns) {
  auto map = ParseGridMap("\n\nSF  \r\nFG\t\r\n\n\n", FrozenLakeRules());
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->width, 2);
  EXPECT_EQ(map->height, 2);
  EXPECT_EQ(map->at(1, 1), Cell::kGoal);
}

TEST(GridMapTest, UnknownLetterNamesLineColumnAndLetter) {
  const std::string error = ErrorOf("SFF\nFXF\nFFG\n", FrozenLakeRules());
  EXPECT_THAT(error, AllOf(HasSubstr("line 2, column 2"), HasSubstr("'X'"),
                           HasSubstr("S start, F frozen, H hole, G goal")));
}

TEST(GridMapTest, LineNumbersAreOffsetIntoTheFile) {
  MapRules rules = FrozenLakeRules();
  rules.first_line = 10;
  // Row 2 of the map is line 11; two blank lines before the map push it to line 13.
  EXPECT_THAT(ErrorOf("SFF\nFXF\nFFG\n", rules), HasSubstr("line 11, column 2"));
  EXPECT_THAT(ErrorOf("\n\nSFF\nFFX\nFFG\n", rules), HasSubstr("line 13, column 3"));
}

TEST(GridMapTest, UnprintableBytesAreNamedInHex) {
  EXPECT_THAT(ErrorOf(std::string("SF\x01G\n"), FrozenLakeRules()),
              AllOf(HasSubstr("line 1, column 3"), HasSubstr("byte 0x01")));
  EXPECT_THAT(ErrorOf(std::string("S G\n"), FrozenLakeRules()), HasSubstr("byte 0x20"));
}

TEST(GridMapTest, FamilyRulesRefuseForeignLetters) {
  // Lava is not CliffWalking's; 'S' is not a Minigrid agent; '>' is not a CliffWalking start;
  // FrozenLake letters are not the grid dialect's.
  EXPECT_THAT(ErrorOf("S.L.G\n", MapRulesFor(Family::kCliffWalking)),
              AllOf(HasSubstr("line 1, column 3"), HasSubstr("'L'")));
  EXPECT_THAT(ErrorOf("#####\n#S.G#\n#####\n", MapRulesFor(Family::kMinigrid)),
              AllOf(HasSubstr("line 2, column 2"), HasSubstr("'S'")));
  EXPECT_THAT(ErrorOf(">..G\n", MapRulesFor(Family::kCliffWalking)), HasSubstr("'>'"));
  EXPECT_THAT(ErrorOf("SFFG\n", MapRulesFor(Family::kGridWorld)),
              AllOf(HasSubstr("line 1, column 2"), HasSubstr("'F'")));
  EXPECT_THAT(ErrorOf("S..G\n", FrozenLakeRules()), HasSubstr("'.'"));
}

TEST(GridMapTest, RaggedRows) {
  EXPECT_THAT(ErrorOf("SFF\nFF\nFFG\n", FrozenLakeRules()),
              AllOf(HasSubstr("line 2"), HasSubstr("ragged")));
  EXPECT_THAT(ErrorOf("SFF\nFFF\nFFFG\n", FrozenLakeRules()),
              AllOf(HasSubstr("line 3"), HasSubstr("ragged")));
  // A blank line inside the map is a row of width 0.
  EXPECT_THAT(ErrorOf("SFF\n\nFFG\n", FrozenLakeRules()),
              AllOf(HasSubstr("line 2"), HasSubstr("ragged")));
}

TEST(GridMapTest, NoStartOrNoGoal) {
  EXPECT_THAT(ErrorOf("FFF\nFFG\n", FrozenLakeRules()), HasSubstr("no start"));
  EXPECT_THAT(ErrorOf("SFF\nFFF\n", FrozenLakeRules()), HasSubstr("no goal"));
  EXPECT_THAT(ErrorOf("#####\n#..G#\n#####\n", MapRulesFor(Family::kMinigrid)),
              AllOf(HasSubstr("no start"), HasSubstr("'>'")));
}

TEST(GridMapTest, TooManyStarts) {
  // CliffWalking has one start (its cliff sends the agent back there); FrozenLake may have many.
  EXPECT_THAT(ErrorOf("S.S\n..G\n", MapRulesFor(Family::kCliffWalking)),
              AllOf(HasSubstr("line 1, column 3"), HasSubstr("too many start")));
  EXPECT_TRUE(ParseGridMap("SFS\nFFG\n", FrozenLakeRules()).ok());
  EXPECT_THAT(ErrorOf("#####\n#>.G#\n#.<.#\n#####\n", MapRulesFor(Family::kMinigrid)),
              AllOf(HasSubstr("line 3, column 3"), HasSubstr("too many start")));
  MapRules rules = MapRulesFor(Family::kGridWorld);
  rules.max_starts = 2;
  EXPECT_TRUE(ParseGridMap("S.S\n..G\n", rules).ok());
  EXPECT_THAT(ErrorOf("S.S\nS.G\n", rules), HasSubstr("line 2, column 1"));
}

TEST(GridMapTest, GoalUnreachable) {
  // S at (0,0): its neighbours (1,0) F and (0,1) H; (1,0)'s are (2,0) H and (1,1) H.
  EXPECT_THAT(ErrorOf("SFH\nHHF\nFFG\n", FrozenLakeRules()),
              AllOf(HasSubstr("line 1, column 1"), HasSubstr("goal unreachable")));
  // Walls in the grid dialect; the start on line 2, column 4.
  EXPECT_THAT(ErrorOf("G#...\n##.S.\n", MapRulesFor(Family::kGridWorld)),
              AllOf(HasSubstr("line 2, column 4"), HasSubstr("unreachable")));
  // Diagonal contact does not count.
  EXPECT_THAT(ErrorOf("S#\n#G\n", MapRulesFor(Family::kGridWorld)), HasSubstr("unreachable"));
}

TEST(GridMapTest, OverTheSizeLimit) {
  MapRules rules = FrozenLakeRules();
  rules.max_side = 4;
  EXPECT_TRUE(ParseGridMap("SFFF\nFFFG\n", rules).ok());
  EXPECT_THAT(ErrorOf("SFFFF\nFFFFG\n", rules),
              AllOf(HasSubstr("line 1, column 1"), HasSubstr("5 wide"), HasSubstr("limit")));
  EXPECT_THAT(ErrorOf("SF\nFF\nFF\nFF\nFG\n", rules), HasSubstr("5 high"));
  rules.max_side = 100;
  rules.max_cells = 8;
  EXPECT_THAT(ErrorOf("SFF\nFFF\nFFG\n", rules), HasSubstr("limit"));
  // The default limit: 2048 a side.
  const std::string wide = absl::StrCat("S", std::string(2048, 'F'), "G\n");
  EXPECT_THAT(ErrorOf(wide, FrozenLakeRules()), HasSubstr("2050 wide"));
}

TEST(GridMapTest, EmptyMap) {
  EXPECT_THAT(ErrorOf("", FrozenLakeRules()), HasSubstr("empty"));
  EXPECT_THAT(ErrorOf("\n \n\t\r\n", FrozenLakeRules()), HasSubstr("empty"));
  EXPECT_THAT(ErrorOf("\n", MapRulesFor(Family::kMinigrid)), HasSubstr("minigrid map is empty"));
}

TEST(GridMapTest, CellsReachingGoal) {
  // 0 S  1 .  2 #
  // 3 L  4 .  5 G
  // 6 .  7 #  8 .
  auto map = ParseGridMap("S.#\nL.G\n.#.\n", MapRulesFor(Family::kGridWorld));
  ASSERT_TRUE(map.ok()) << map.status();
  // Reaching: the goal, 4 (next to it), 1 and 0 through 4, 8 (below the goal).
  // Not: walls 2 and 7, lava 3, and 6 (only neighbours are lava and a wall).
  EXPECT_THAT(CellsReachingGoal(*map),
              ElementsAre(true, true, false, false, true, true, false, false, true));
}

TEST(GridMapTest, PrintParseRoundTripFrozenLake) {
  const MapRules rules = FrozenLakeRules();
  auto map = ParseGridMap(kGymnasium8x8, rules);
  ASSERT_TRUE(map.ok()) << map.status();
  const std::string printed = PrintGridMap(*map, rules);
  EXPECT_EQ(printed, kGymnasium8x8);
  auto again = ParseGridMap(printed, rules);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(*again, *map);
}

TEST(GridMapTest, PrintParseRoundTripGrids) {
  struct Case {
    Family family;
    const char* text;
  };
  const Case cases[] = {
      {Family::kCliffWalking, "......\n..CC..\nSCCCCG\n"},
      {Family::kMinigrid, "#####\n#>LG#\n#...#\n#####\n"},
      {Family::kMinigrid, "#####\n#.LG#\n#v..#\n#####\n"},
      {Family::kMinigrid, "#####\n#.LG#\n#..<#\n#####\n"},
      {Family::kMinigrid, "#####\n#.LG#\n#^..#\n#####\n"},
      {Family::kGridWorld, "S..#G\n.L.#.\nS....\n..S.G\n"},
  };
  for (const Case& c : cases) {
    const MapRules rules = MapRulesFor(c.family);
    auto map = ParseGridMap(c.text, rules);
    ASSERT_TRUE(map.ok()) << c.text << map.status();
    const std::string printed = PrintGridMap(*map, rules);
    EXPECT_EQ(printed, c.text);
    auto again = ParseGridMap(printed, rules);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(*again, *map) << c.text;
  }
}

TEST(GridMapTest, EqualityComparesEveryField) {
  const MapRules rules = MapRulesFor(Family::kMinigrid);
  auto east = ParseGridMap("#####\n#>LG#\n#...#\n#####\n", rules);
  auto south = ParseGridMap("#####\n#vLG#\n#...#\n#####\n", rules);
  auto moved = ParseGridMap("#####\n#.LG#\n#>..#\n#####\n", rules);
  ASSERT_TRUE(east.ok() && south.ok() && moved.ok());
  EXPECT_NE(*east, *south);
  EXPECT_NE(*east, *moved);
}

// Junk must give an error or a valid map, never a crash; and any map that parses must print
// and parse back to itself. Inputs: random bytes, and valid maps with random edits (the edits
// reach the deeper checks that pure noise does not).
TEST(GridMapTest, JunkNeverCrashes) {
  struct Seed {
    Family family;
    std::string text;
    const char* letters;  // the dialect's own letters, for edits that keep maps valid
  };
  const std::vector<Seed> seeds = {
      {Family::kFrozenLake, kGymnasium8x8, "FFFFHHSG"},
      {Family::kMinigrid, "#####\n#>LG#\n#...#\n#####\n", "....##L>vG"},
      {Family::kCliffWalking, "......\n..CC..\nSCCCCG\n", "....CCSG"},
      {Family::kGridWorld, "S..#G\n.L.#.\nS....\n", "....#LSG"},
  };
  const std::string alphabet = "SFHG.#LC<>^v \t\r\n\n\nX\x7f\x80\xff";
  CounterRng rng(StreamKey(20240601, 1));
  int parsed = 0;
  for (int i = 0; i < 600; ++i) {
    const Seed& seed = seeds[i % seeds.size()];
    MapRules rules = MapRulesFor(seed.family);
    rules.max_starts = seed.family == Family::kGridWorld ? 10 : 1;
    std::string text;
    if (i % 3 == 0) {  // pure noise
      const int length = static_cast<int>(rng.NextBelow(80));
      for (int k = 0; k < length; ++k) {
        text.push_back(rng.NextBelow(2) == 0
                           ? static_cast<char>(rng.NextBelow(256))
                           : alphabet[rng.NextBelow(alphabet.size())]);
      }
    } else {  // a valid map with 1 to 4 edits
      text = seed.text;
      const int edits = 1 + static_cast<int>(rng.NextBelow(3));
      for (int e = 0; e < edits && !text.empty(); ++e) {
        const size_t at = rng.NextBelow(text.size());
        const absl::string_view pool = rng.NextBelow(4) != 0 ? absl::string_view(seed.letters)
                                                             : absl::string_view(alphabet);
        const char c = pool[rng.NextBelow(pool.size())];
        switch (rng.NextBelow(3)) {
          case 0: text[at] = c; break;
          case 1: text.insert(text.begin() + static_cast<std::ptrdiff_t>(at), c); break;
          default: text.erase(at, 1); break;
        }
      }
    }
    auto map = ParseGridMap(text, rules);
    if (!map.ok()) {
      EXPECT_FALSE(map.status().message().empty());
      continue;
    }
    ++parsed;
    EXPECT_EQ(static_cast<int>(map->cells.size()), map->width * map->height);
    EXPECT_FALSE(map->starts.empty());
    EXPECT_GE(map->CountCells(Cell::kGoal), 1);
    auto again = ParseGridMap(PrintGridMap(*map, rules), rules);
    ASSERT_TRUE(again.ok()) << again.status() << "\nfrom:\n" << text;
    EXPECT_EQ(*again, *map);
  }
  // The edits must leave some maps valid, or the round-trip half of this test tests nothing.
  EXPECT_GT(parsed, 20);
}

}  // namespace
}  // namespace erpo::envs
