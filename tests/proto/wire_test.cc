#include "proto/wire.h"

#include <cstdint>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"
#include "tests/rollout/test_mdps.h"

namespace erpo::wire {
namespace {

using rollout::testing_mdps::ExpectSameEpisodes;

rollout::EpisodeBatch TwoEpisodes(int32_t largest_state, int32_t largest_action, uint16_t largest_id) {
  rollout::EpisodeBatch batch;
  batch.first_episode = 40;
  batch.states = {0, largest_state, 7};
  batch.actions = {largest_action, 0, 1};
  batch.reward_ids = {largest_id, 0, 1};
  batch.episode_offsets = {0, 2, 3};
  batch.returns = {-3.5, 1e5};
  return batch;
}

TEST(EpisodeBatchWireTest, StepsTravelAtTheNarrowestWidthThatHoldsThemAndComeBackUnchanged) {
  struct Case {
    int32_t state;
    int32_t action;
    uint16_t id;
    uint32_t state_width, action_width, id_width;
  };
  for (const Case& c : {Case{255, 3, 1, 1, 1, 1}, Case{256, 255, 255, 2, 1, 1},
                        Case{65535, 256, 256, 2, 2, 2}, Case{65536, 6, 65535, 4, 1, 2},
                        Case{999999, 70000, 2, 4, 4, 1}}) {
    const rollout::EpisodeBatch batch = TwoEpisodes(c.state, c.action, c.id);
    v1::EpisodeBatch proto;
    ToProto(batch, &proto);
    EXPECT_EQ(proto.state_width(), c.state_width) << "largest state " << c.state;
    EXPECT_EQ(proto.action_width(), c.action_width) << "largest action " << c.action;
    EXPECT_EQ(proto.reward_id_width(), c.id_width) << "largest id " << c.id;
    EXPECT_EQ(proto.states().size(), 3 * c.state_width);
    // Through bytes, as the stream carries it.
    v1::EpisodeBatch parsed;
    ASSERT_TRUE(parsed.ParseFromString(proto.SerializeAsString()));
    ExpectSameEpisodes(*FromProto(parsed), batch);
  }
}

TEST(EpisodeBatchWireTest, ANegativeStateTakesFourBytesAndComesBackAsItself) {
  // Workers never send one; the coordinator's range check must still see it as negative.
  const rollout::EpisodeBatch batch = TwoEpisodes(-1, 2, 0);
  v1::EpisodeBatch proto;
  ToProto(batch, &proto);
  EXPECT_EQ(proto.state_width(), 4u);
  EXPECT_EQ(FromProto(proto)->states, batch.states);
}

// Regression: a payload that is not a whole number of values (3 bytes at width 2) was cut to
// its whole values and accepted; now it, and any width but 1, 2 or 4, is refused naming the
// field.
TEST(EpisodeBatchWireTest, BadWidthsAndRaggedPayloadsAreRefusedNamingTheField) {
  v1::EpisodeBatch proto;
  ToProto(TwoEpisodes(5, 1, 0), &proto);
  for (const uint32_t width : {0u, 3u, 8u}) {
    v1::EpisodeBatch bad = proto;
    bad.set_action_width(width);
    auto decoded = FromProto(bad);
    ASSERT_FALSE(decoded.ok()) << "width " << width;
    EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(decoded.status().message(), ::testing::HasSubstr("episodes.actions"));
  }
  v1::EpisodeBatch ragged = proto;
  ragged.set_state_width(2);  // 3 bytes of 2-byte states
  auto decoded = FromProto(ragged);
  ASSERT_FALSE(decoded.ok());
  EXPECT_THAT(decoded.status().message(), ::testing::HasSubstr("3 bytes is not a whole number of 2-byte values"));
  v1::EpisodeBatch wide_ids = proto;
  wide_ids.set_reward_id_width(4);
  wide_ids.set_reward_ids(std::string("\xff\xff\xff\x7f", 4));  // beyond uint16: clamped
  EXPECT_THAT(FromProto(wide_ids)->reward_ids, ::testing::ElementsAre(0xFFFF));
}

TEST(EpisodeBatchWireTest, AnEmptyBatchRoundTrips) {
  rollout::EpisodeBatch empty;
  empty.first_episode = 3;
  v1::EpisodeBatch proto;
  ToProto(empty, &proto);
  ExpectSameEpisodes(*FromProto(proto), empty);
}


rollout::BatchStatistics SomeStatistics(int32_t largest_key, int32_t largest_count, double big_sum) {
  rollout::BatchStatistics stats;
  auto stat = [](int32_t key, int32_t count, double sum) {
    rollout::VisitStat v{key, count, {}};
    v.sum.Add(sum);
    return v;
  };
  stats.pairs = {stat(0, 1, -2.5), stat(3, largest_count, big_sum), stat(largest_key, 2, 0.0)};
  stats.states = {stat(1, 3, 1e-9), stat(largest_key / 4, 1, -big_sum)};
  stats.episodes = 3;
  stats.steps = 17;
  stats.return_sum.Add(-7.25);
  stats.min_value = -3;
  stats.max_value = 4.5;
  return stats;
}

// The model mode's transition counts and every batch's squared-return sum travel exactly;
// transition arrays of unequal length are refused.
TEST(StatisticsWireTest, TransitionCountsAndSquaredReturnsComeBackExactly) {
  rollout::BatchStatistics stats = SomeStatistics(40, 3, 2.0);
  stats.return_square_sum.Add(0.125);
  stats.transitions = {{0, 4, 0, false, 3}, {0, 5, 2, true, 1}, {39, 7, 65535, false, int64_t{1} << 40}};
  v1::BatchStatistics proto;
  ToProto(stats, &proto);
  v1::BatchStatistics parsed;
  ASSERT_TRUE(parsed.ParseFromString(proto.SerializeAsString()));
  auto back = FromProto(parsed);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, stats);
  parsed.mutable_transitions()->mutable_counts()->RemoveLast();
  EXPECT_EQ(FromProto(parsed).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(StatisticsWireTest, KeysAndCountsTravelAtTheNarrowestWidthAndSumsComeBackExactly) {
  struct Case {
    int32_t key, count;
    uint32_t key_width, count_width;
  };
  for (const Case& c : {Case{255, 4, 1, 1}, Case{40000, 2000, 2, 2}, Case{4000000, 70000, 4, 4}}) {
    const rollout::BatchStatistics stats = SomeStatistics(c.key, c.count, 12345.678);
    v1::BatchStatistics proto;
    ToProto(stats, &proto);
    EXPECT_EQ(proto.pairs().key_width(), c.key_width) << "largest key " << c.key;
    EXPECT_EQ(proto.pairs().count_width(), c.count_width) << "largest count " << c.count;
    EXPECT_EQ(proto.pairs().sum_low().size(), 3 * 8u);
    EXPECT_TRUE(proto.pairs().sum_high().empty()) << "every sum fits in 64 bits";
    v1::BatchStatistics parsed;
    ASSERT_TRUE(parsed.ParseFromString(proto.SerializeAsString()));
    EXPECT_EQ(*FromProto(parsed), stats);
  }
}

TEST(StatisticsWireTest, SumsBeyondSixtyFourBitsCarryTheirHighHalves) {
  // 5e9 * 2^32 needs more than 64 bits, -3e9 * 2^32 more than 63: a list with such a sum sends
  // every high half; one whose sums all fit sends none.
  rollout::BatchStatistics stats = SomeStatistics(99, 5, 1e9);
  for (int i = 0; i < 4; ++i) stats.pairs[1].sum.Add(1e9);
  for (int i = 0; i < 2; ++i) stats.states[1].sum.Add(-1e9);
  ASSERT_EQ(stats.pairs[1].sum.high(), 1);
  ASSERT_EQ(stats.states[1].sum.high(), -1);
  ASSERT_GE(static_cast<int64_t>(stats.states[1].sum.low()), 0);
  v1::BatchStatistics proto;
  ToProto(stats, &proto);
  EXPECT_EQ(proto.pairs().sum_high().size(), 3 * 8u);
  EXPECT_EQ(proto.states().sum_high().size(), 2 * 8u);
  EXPECT_EQ(*FromProto(proto), stats);
  stats.pairs[1].sum = rollout::FixedSum();
  stats.pairs[1].sum.Add(-1e9);  // negative, but within 64 bits
  ToProto(stats, &proto);
  EXPECT_TRUE(proto.pairs().sum_high().empty());
  EXPECT_EQ(*FromProto(proto), stats);
}

TEST(StatisticsWireTest, RaggedArraysAndBadWidthsAreRefused) {
  v1::BatchStatistics proto;
  ToProto(SomeStatistics(255, 4, 1.0), &proto);
  v1::BatchStatistics bad = proto;
  bad.mutable_pairs()->mutable_sum_low()->resize(2 * 8 + 3);  // three keys, 19 bytes of sums
  EXPECT_THAT(FromProto(bad).status().message(), ::testing::HasSubstr("statistics.pairs"));
  bad = proto;
  bad.mutable_states()->set_key_width(3);  // no such width
  EXPECT_EQ(FromProto(bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad = proto;
  bad.mutable_pairs()->mutable_keys()->push_back('\0');  // four keys, three counts
  EXPECT_FALSE(FromProto(bad).ok());
  bad = proto;
  bad.mutable_pairs()->set_key_width(2);  // 3 bytes of 2-byte keys
  EXPECT_THAT(FromProto(bad).status().message(), ::testing::HasSubstr("not a whole number of 2-byte values"));
}

}  // namespace
}  // namespace erpo::wire
