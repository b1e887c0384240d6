#include "base/log_format.h"

#include <chrono>
#include <string>

#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "spdlog/details/log_msg.h"

namespace erpo::base {
namespace {

nlohmann::json Format(const std::string& logger, spdlog::level::level_enum level, const std::string& text,
                      std::chrono::system_clock::time_point time = std::chrono::system_clock::now()) {
  spdlog::details::log_msg msg(time, spdlog::source_loc{}, logger, level, text);
  spdlog::memory_buf_t out;
  JsonLogFormatter().format(msg, out);
  const std::string line(out.data(), out.size());
  EXPECT_EQ(line.back(), '\n');
  EXPECT_EQ(line.find('\n'), line.size() - 1) << "one object, one line: " << line;
  return nlohmann::json::parse(line);
}

TEST(LogFormatTest, JsonLineHasTimeLevelComponentJobAndMessage) {
  // 2026-12-18T11:02:03.456Z
  const auto time = std::chrono::system_clock::time_point(std::chrono::milliseconds(1797591723456));
  const nlohmann::json line =
      Format("coordinator", spdlog::level::warn, "worker w#1: result of job-0123456789abcdef rejected", time);
  EXPECT_EQ(line["time"], "2026-12-18T11:02:03.456Z");
  EXPECT_EQ(line["level"], "warning");
  EXPECT_EQ(line["component"], "coordinator");
  EXPECT_EQ(line["job"], "job-0123456789abcdef");
  EXPECT_EQ(line["message"], "worker w#1: result of job-0123456789abcdef rejected");
  EXPECT_EQ(line.size(), 5u);
}

TEST(LogFormatTest, NoJobFieldWithoutAWholeJobId) {
  for (const std::string text : {"connected to 127.0.0.1:7431", "job-0123 is short", "job-0123456789abcdef0 is long",
                                 "job-0123456789ABCDEF is upper case"}) {
    const nlohmann::json line = Format("worker", spdlog::level::info, text);
    EXPECT_FALSE(line.contains("job")) << text;
    EXPECT_EQ(line["message"], text);
  }
  EXPECT_EQ(Format("worker", spdlog::level::info, "job-x then job-00000000000000ff.")["job"], "job-00000000000000ff");
}

TEST(LogFormatTest, QuotesNewlinesAndControlCharactersAreEscaped) {
  const std::string text = "spec \"a\\b\"\nline two\ttab \x01 end \xc3\xa9";
  EXPECT_EQ(Format("worker", spdlog::level::err, text)["message"], text);
}

TEST(LogFormatTest, ParseNamesBothFormats) {
  EXPECT_EQ(*ParseLogFormat("text"), LogFormat::kText);
  EXPECT_EQ(*ParseLogFormat("json"), LogFormat::kJson);
  const auto bad = ParseLogFormat("yaml");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message(), "--log-format must be text or json; got 'yaml'");
}

}  // namespace
}  // namespace erpo::base
