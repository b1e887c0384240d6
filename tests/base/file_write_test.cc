#include "base/file_write.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "gtest/gtest.h"

namespace erpo::base {
namespace {

std::string Fresh(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/file_write_test_" + name + "_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

std::string Read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

int Entries(const std::string& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir)) ++n;
  return n;
}

TEST(FileWriterTest, PiecesAppearAsOneFileOnlyOnCommit) {
  const std::string dir = Fresh("commit");
  const std::string path = dir + "/out.bin";
  std::ofstream(path) << "old";
  auto writer = FileWriter::Open(path);
  ASSERT_TRUE(writer.ok()) << writer.status();
  ASSERT_TRUE((*writer)->Append(std::string("ab\0c", 4)).ok());
  ASSERT_TRUE((*writer)->Append("").ok());
  ASSERT_TRUE((*writer)->Append("de").ok());
  EXPECT_EQ(Read(path), "old");  // not yet replaced
  ASSERT_TRUE((*writer)->Commit().ok());
  EXPECT_EQ(Read(path), std::string("ab\0cde", 6));
  EXPECT_EQ(Entries(dir), 1);  // no temporary left
  EXPECT_EQ((*writer)->Append("x").code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*writer)->Commit().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(FileWriterTest, AWriterDroppedUncommittedLeavesThePathAsItWas) {
  const std::string dir = Fresh("drop");
  const std::string path = dir + "/out.bin";
  std::ofstream(path) << "old";
  {
    auto writer = FileWriter::Open(path);
    ASSERT_TRUE(writer.ok()) << writer.status();
    ASSERT_TRUE((*writer)->Append("half").ok());
    EXPECT_EQ(Entries(dir), 2);  // the file and its temporary
  }
  EXPECT_EQ(Read(path), "old");
  EXPECT_EQ(Entries(dir), 1);
  {
    auto writer = FileWriter::Open(dir + "/new.bin");
    ASSERT_TRUE(writer.ok());
  }
  EXPECT_FALSE(std::filesystem::exists(dir + "/new.bin"));
}

TEST(FileWriterTest, AnUnwritableDirectoryIsAClearError) {
  const auto writer = FileWriter::Open("/nonexistent-dir-for-erpo/out.bin");
  ASSERT_FALSE(writer.ok());
  EXPECT_EQ(writer.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(writer.status().message().find("cannot write /nonexistent-dir-for-erpo/out.bin"), std::string::npos)
      << writer.status();
}

}  // namespace
}  // namespace erpo::base
