#include <string>
#include <vector>

#include "base/npy.h"
#include "base/zip_archive.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "zlib.h"

namespace erpo::base {
namespace {

using ::testing::HasSubstr;

TEST(NpyTest, EveryTypeRoundTrips) {
  const NpyArray arrays[] = {
      NpyOfDoubles({1.5, -2.25, 1e300}, {3}),
      NpyOfFloats({0.5f, 0.25f, 1, 2, 3, 4}, {2, 3}),
      NpyOfInts({7, -9, int64_t{1} << 40}, {3}),
      NpyOfBools({1, 0, 1}, {3}),
      NpyOfInts({42}, {}),
      NpyOfStrings({"left", "süd", ""}),
  };
  for (const NpyArray& a : arrays) {
    SCOPED_TRACE(NpyDescr(a));
    const std::string bytes = FormatNpy(a);
    EXPECT_EQ((10 + bytes.find('\n') - 9) % 64, 0u) << "the header is padded to 64 bytes";
    auto read = ParseNpy(bytes);
    ASSERT_TRUE(read.ok()) << read.status();
    EXPECT_EQ(read->type, a.type);
    EXPECT_EQ(read->shape, a.shape);
    EXPECT_EQ(read->data, a.data);
  }
  auto strings = NpyToStrings(*ParseNpy(FormatNpy(NpyOfStrings({"left", "süd", ""}))));
  ASSERT_TRUE(strings.ok());
  EXPECT_EQ(*strings, (std::vector<std::string>{"left", "süd", ""}));
  EXPECT_EQ(*NpyToInts(*ParseNpy(FormatNpy(NpyOfBools({1, 0}, {2})))), (std::vector<int64_t>{1, 0}));
  EXPECT_FALSE(NpyToInts(NpyOfDoubles({1.0}, {1})).ok());
  EXPECT_FALSE(NpyToDoubles(NpyOfStrings({"x"})).ok());
}

TEST(NpyTest, RefusesWhatItCannotRead) {
  std::string big_endian = FormatNpy(NpyOfDoubles({1.0}, {1}));
  big_endian.replace(big_endian.find("<f8"), 3, ">f8");
  std::string fortran = FormatNpy(NpyOfDoubles({1.0}, {1}));
  fortran.replace(fortran.find("False"), 5, "True ");
  std::string object = FormatNpy(NpyOfDoubles({1.0}, {1}));
  object.replace(object.find("<f8"), 3, "|O8");
  const std::pair<std::string, const char*> cases[] = {
      {"PK\x03\x04 not npy", "no .npy magic"},
      {big_endian, "big-endian"},
      {fortran, "Fortran order"},
      {object, "dtype '|O8'"},
      {FormatNpy(NpyOfDoubles({1.0, 2.0}, {2})).substr(0, 130), "the data has"},
  };
  for (const auto& [bytes, says] : cases) {
    auto read = ParseNpy(bytes);
    ASSERT_FALSE(read.ok()) << says;
    EXPECT_THAT(read.status().message(), HasSubstr(says));
  }
}

std::string RawDeflate(const std::string& data) {
  z_stream s{};
  EXPECT_EQ(deflateInit2(&s, 6, Z_DEFLATED, -MAX_WBITS, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&s, static_cast<uLong>(data.size())), '\0');
  s.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  s.avail_in = static_cast<uInt>(data.size());
  s.next_out = reinterpret_cast<Bytef*>(out.data());
  s.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&s, Z_FINISH), Z_STREAM_END);
  out.resize(s.total_out);
  deflateEnd(&s);
  return out;
}

TEST(ZipArchiveTest, WrittenArchivesReadBackAndTheSameMembersGiveTheSameBytes) {
  const std::vector<ZipMember> members = {{"a.npy", std::string(1000, 'x')}, {"b.npy", "hello"}, {"empty", ""}};
  const std::string bytes = WriteZipArchive(members);
  EXPECT_TRUE(LooksLikeZip(bytes));
  EXPECT_EQ(bytes, WriteZipArchive(members));
  auto read = ReadZipArchive(bytes, 1 << 20);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), 3u);
  for (size_t i = 0; i < members.size(); ++i) {
    EXPECT_EQ((*read)[i].name, members[i].name);
    EXPECT_EQ((*read)[i].data, members[i].data);
  }
  auto small = ReadZipArchive(bytes, 100);
  ASSERT_FALSE(small.ok());
  EXPECT_THAT(small.status().message(), HasSubstr("over the limit of 100"));
}

// A deflated member (what np.savez_compressed writes): the stored archive with the member's data
// swapped for its raw deflate stream and the method and sizes patched.
TEST(ZipArchiveTest, ReadsDeflatedMembersAndChecksTheirCrc) {
  const std::string data(5000, 'y');
  const std::string packed = RawDeflate(data);
  std::string bytes = WriteZipArchive({{"m", data}});
  // Local header: method at 8, compressed size at 18; data at 30 + name length (1).
  bytes.replace(31, data.size(), packed);
  auto put16 = [&](size_t at, uint16_t v) { bytes[at] = static_cast<char>(v & 0xFF), bytes[at + 1] = static_cast<char>(v >> 8); };
  auto put32 = [&](size_t at, uint32_t v) {
    for (int b = 0; b < 4; ++b) bytes[at + b] = static_cast<char>((v >> (8 * b)) & 0xFF);
  };
  put16(8, 8);
  put32(18, static_cast<uint32_t>(packed.size()));
  const size_t directory = 31 + packed.size();
  put16(directory + 10, 8);
  put32(directory + 20, static_cast<uint32_t>(packed.size()));
  put32(bytes.size() - 22 + 16, static_cast<uint32_t>(directory));  // directory offset
  auto read = ReadZipArchive(bytes, 1 << 20);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ((*read)[0].data, data);

  std::string corrupt = WriteZipArchive({{"m", data}});
  corrupt[40] ^= 1;
  auto bad = ReadZipArchive(corrupt, 1 << 20);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr("CRC-32"));
  EXPECT_FALSE(ReadZipArchive("PK\x03\x04 and nothing else", 1 << 20).ok());
}

}  // namespace
}  // namespace erpo::base
