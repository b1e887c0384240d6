#include "proto/wire.h"

#include <cstdint>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/envs/test_helpers.h"

namespace erpo::wire {
namespace {

using envs::testing_helpers::ExpectSameEpisodes;

envs::EpisodeBatch TwoEpisodes(int32_t largest_state, int32_t largest_action, uint16_t largest_id) {
  envs::EpisodeBatch batch;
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
    const envs::EpisodeBatch batch = TwoEpisodes(c.state, c.action, c.id);
    v1::EpisodeBatch proto;
    ToProto(batch, &proto);
    EXPECT_EQ(proto.state_width(), c.state_width) << "largest state " << c.state;
    EXPECT_EQ(proto.action_width(), c.action_width) << "largest action " << c.action;
    EXPECT_EQ(proto.reward_id_width(), c.id_width) << "largest id " << c.id;
    EXPECT_EQ(proto.states().size(), 3 * c.state_width);
    // Through bytes, as the stream carries it.
    v1::EpisodeBatch parsed;
    ASSERT_TRUE(parsed.ParseFromString(proto.SerializeAsString()));
    ExpectSameEpisodes(FromProto(parsed), batch);
  }
}

TEST(EpisodeBatchWireTest, ANegativeStateTakesFourBytesAndComesBackAsItself) {
  // Workers never send one; the coordinator's range check must still see it as negative.
  const envs::EpisodeBatch batch = TwoEpisodes(-1, 2, 0);
  v1::EpisodeBatch proto;
  ToProto(batch, &proto);
  EXPECT_EQ(proto.state_width(), 4u);
  EXPECT_EQ(FromProto(proto).states, batch.states);
}

TEST(EpisodeBatchWireTest, BadWidthsAndRaggedPayloadsGiveArraysThatDoNotMatchTheSteps) {
  v1::EpisodeBatch proto;
  ToProto(TwoEpisodes(5, 1, 0), &proto);
  for (const uint32_t width : {0u, 3u, 8u}) {
    v1::EpisodeBatch bad = proto;
    bad.set_action_width(width);
    EXPECT_TRUE(FromProto(bad).actions.empty()) << "width " << width;
  }
  v1::EpisodeBatch ragged = proto;
  ragged.set_state_width(2);  // 3 bytes of 2-byte states: one whole value
  EXPECT_EQ(FromProto(ragged).states.size(), 1u);
  v1::EpisodeBatch wide_ids = proto;
  wide_ids.set_reward_id_width(4);
  wide_ids.set_reward_ids(std::string("\xff\xff\xff\x7f", 4));  // beyond uint16: clamped
  EXPECT_THAT(FromProto(wide_ids).reward_ids, ::testing::ElementsAre(0xFFFF));
}

TEST(EpisodeBatchWireTest, AnEmptyBatchRoundTrips) {
  envs::EpisodeBatch empty;
  empty.first_episode = 3;
  v1::EpisodeBatch proto;
  ToProto(empty, &proto);
  ExpectSameEpisodes(FromProto(proto), empty);
}

}  // namespace
}  // namespace erpo::wire
