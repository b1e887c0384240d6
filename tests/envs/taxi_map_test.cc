#include "envs/taxi_map.h"

#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "envs/random.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::envs {
namespace {

using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr const char* kGymnasium = testing_helpers::kGymnasiumTaxiMap;

// Gymnasium's map with two horizontal dividers: under (1,2) and under (3,1).
constexpr char kWithDividers[] =
    "+---------+\n"
    "|R: | : :G|\n"
    "| : | : : |\n"
    "+ + +-+ + +\n"
    "| : : : : |\n"
    "| | : | : |\n"
    "+ +-+ + + +\n"
    "|Y| : |B: |\n"
    "+---------+\n";

std::string ErrorOf(absl::string_view text, int first_line = 1, int max_side = 32) {
  auto map = ParseTaxiMap(text, first_line, max_side);
  EXPECT_FALSE(map.ok()) << "parsed:\n" << text;
  return map.ok() ? std::string() : std::string(map.status().message());
}

TEST(TaxiMapTest, GymnasiumMap) {
  const TaxiMap map = GymnasiumTaxiMap();
  EXPECT_EQ(map.rows, 5);
  EXPECT_EQ(map.cols, 5);
  // R (0,0), G (0,4), Y (4,0), B (4,3) as cell indices r * 5 + c.
  EXPECT_THAT(map.depots, ElementsAre(0, 4, 20, 23));
  // East walls after (0,1), (1,1), (3,0), (3,2), (4,0), (4,2): indices 1, 6, 15, 17, 20, 22.
  std::vector<uint8_t> east(25, 0);
  for (const int i : {1, 6, 15, 17, 20, 22}) east[i] = 1;
  EXPECT_EQ(map.wall_east, east);
  EXPECT_EQ(map.wall_south, std::vector<uint8_t>(25, 0));
  EXPECT_EQ(map.CountDividers(), 6);
  auto parsed = ParseTaxiMap(kGymnasium);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(*parsed, map);
}

TEST(TaxiMapTest, HorizontalDividers) {
  auto map = ParseTaxiMap(kWithDividers);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->rows, 5);
  std::vector<uint8_t> south(25, 0);
  south[1 * 5 + 2] = 1;  // '-' at column 5 of the line under row 1: cell (1,2)
  south[3 * 5 + 1] = 1;  // '-' at column 3 of the line under row 3: cell (3,1)
  EXPECT_EQ(map->wall_south, south);
  EXPECT_EQ(map->CountDividers(), 8);
  EXPECT_EQ(map->wall_east, GymnasiumTaxiMap().wall_east);
}

TEST(TaxiMapTest, PrintParseRoundTrip) {
  EXPECT_EQ(PrintTaxiMap(GymnasiumTaxiMap()), kGymnasium);
  for (const char* text : {kGymnasium, kWithDividers}) {
    auto map = ParseTaxiMap(text);
    ASSERT_TRUE(map.ok()) << map.status();
    const std::string printed = PrintTaxiMap(*map);
    EXPECT_EQ(printed, text);
    auto again = ParseTaxiMap(printed);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(*again, *map);
  }
}

TEST(TaxiMapTest, OtherSizesAndPlacements) {
  // 3 x 2 with depots anywhere.
  auto map = ParseTaxiMap("+---+\n|G:R|\n|B: |\n|Y: |\n+---+\n");
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->rows, 3);
  EXPECT_EQ(map->cols, 2);
  EXPECT_THAT(map->depots, ElementsAre(1, 0, 4, 2));
  auto again = ParseTaxiMap(PrintTaxiMap(*map));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(*again, *map);
}

TEST(TaxiMapTest, UnknownLetterNamesLineAndColumn) {
  // Row 2 of cells is line 3; 'X' in its first cell at column 2.
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n|X: | : : |\n| : : : : |\n| | : | : |\n"
                      "|Y| : |B: |\n+---------+\n"),
              AllOf(HasSubstr("line 3, column 2"), HasSubstr("'X'")));
  // A bad side character between cells; first_line shifts the line.
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n| : | ; : |\n| : : : : |\n| | : | : |\n"
                      "|Y| : |B: |\n+---------+\n",
                      20),
              AllOf(HasSubstr("line 22, column 7"), HasSubstr("';'")));
  // A bad character in a divider line.
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n+ + +=+ + +\n| : : : : |\n| | : | : |\n"
                      "|Y| : |B: |\n+---------+\n"),
              AllOf(HasSubstr("line 3, column 6"), HasSubstr("'='")));
}

TEST(TaxiMapTest, RaggedRows) {
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n| : | : :|\n| : : : : |\n| | : | : |\n"
                      "|Y| : |B: |\n+---------+\n"),
              AllOf(HasSubstr("line 3"), HasSubstr("ragged")));
}

TEST(TaxiMapTest, DepotsMissingOrRepeated) {
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : : |\n| : | : : |\n| : : : : |\n| | : | : |\n"
                      "|Y| : |B: |\n+---------+\n"),
              AllOf(HasSubstr("no depot G"), HasSubstr("R, G, Y and B")));
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n| : | : : |\n| : :R: : |\n| | : | : |\n"
                      "|Y| : |B: |\n+---------+\n"),
              AllOf(HasSubstr("line 4, column 6"), HasSubstr("depot R appears twice")));
}

TEST(TaxiMapTest, DepotUnreachable) {
  // Dividers box in B = (4,3): walls west of it (Gymnasium's), east of it added, and above it.
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n| : | : : |\n| : : : : |\n| | : | : |\n"
                      "+ + + +-+ +\n|Y| : |B| |\n+---------+\n"),
              AllOf(HasSubstr("line 7, column 8"), HasSubstr("depot B cannot be reached")));
}

TEST(TaxiMapTest, SizeLimit) {
  EXPECT_THAT(ErrorOf(kGymnasium, 1, 4), AllOf(HasSubstr("5 wide and 5 high"), HasSubstr("limit")));
  EXPECT_TRUE(ParseTaxiMap(kGymnasium, 1, 5).ok());
}

TEST(TaxiMapTest, StructureErrors) {
  EXPECT_THAT(ErrorOf(""), HasSubstr("border line"));
  EXPECT_THAT(ErrorOf("+---------+\n+---------+\n"), HasSubstr("border line"));
  // Even-width border.
  EXPECT_THAT(ErrorOf("+--------+\n|R: | : G|\n+--------+\n"), HasSubstr("line 1, column 1"));
  // A divider right before the bottom border, and two dividers in a row.
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n|Y| : |B: |\n+-+ + + + +\n+---------+\n"),
              HasSubstr("divider line cannot come right before the bottom border"));
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n+ + + + + +\n+ + + + + +\n|Y| : |B: |\n"
                      "+---------+\n"),
              HasSubstr("line 4, column 1"));
  // Bottom border missing its '+'.
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n|Y| : |B: |\n----------+\n"),
              HasSubstr("line 4"));
  // A row not closed by '|'.
  EXPECT_THAT(ErrorOf("+---------+\n|R: | : :G|\n|Y| : |B: :\n+---------+\n"),
              AllOf(HasSubstr("line 3, column 11"), HasSubstr("must end with '|'")));
}

// Junk and edited maps: an error or a valid map, never a crash; valid maps round-trip.
TEST(TaxiMapTest, JunkNeverCrashes) {
  const std::string alphabet = "+-|: RGYBX\n\n\t\r\x01\xff";
  constexpr char kValid[] = "  :::|||-";
  CounterRng rng(StreamKey(20240601, 2));
  int parsed = 0;
  for (int i = 0; i < 600; ++i) {
    std::string text;
    if (i % 3 == 0) {
      const int length = static_cast<int>(rng.NextBelow(120));
      for (int k = 0; k < length; ++k) text.push_back(alphabet[rng.NextBelow(alphabet.size())]);
    } else {
      text = i % 2 == 0 ? kGymnasium : kWithDividers;
      const int edits = 1 + static_cast<int>(rng.NextBelow(3));
      for (int e = 0; e < edits && !text.empty(); ++e) {
        const size_t at = rng.NextBelow(text.size());
        // Mostly the map's own characters, which keep more edited maps valid.
        const absl::string_view pool = rng.NextBelow(4) != 0 ? absl::string_view(kValid)
                                                             : absl::string_view(alphabet);
        const char c = pool[rng.NextBelow(pool.size())];
        switch (rng.NextBelow(3)) {
          case 0: text[at] = c; break;
          case 1: text.insert(text.begin() + static_cast<std::ptrdiff_t>(at), c); break;
          default: text.erase(at, 1); break;
        }
      }
    }
    auto map = ParseTaxiMap(text);
    if (!map.ok()) {
      EXPECT_FALSE(map.status().message().empty());
      continue;
    }
    ++parsed;
    EXPECT_EQ(map->wall_east.size(), static_cast<size_t>(map->rows * map->cols));
    auto again = ParseTaxiMap(PrintTaxiMap(*map));
    ASSERT_TRUE(again.ok()) << again.status() << "\nfrom:\n" << text;
    EXPECT_EQ(*again, *map);
  }
  // Edits must leave some maps valid, or the round-trip half of this test tests nothing.
  EXPECT_GT(parsed, 10);
}

}  // namespace
}  // namespace erpo::envs
