#include "envs/table_environment.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "envs/catalogue.h"
#include "envs/environment.h"
#include "envs/environment_loader.h"
#include "envs/oracle.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace erpo::envs {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

std::string TestData(const std::string& name) { return std::string(ERPO_TEST_DATA_DIR) + "/" + name; }

// The hand-solved MDP of testdata/three_state.{npz,json} (written by numpy's savez_compressed
// and json.dump): from state 0, action 0 walks to state 1 (reward 0) and action 1 ends with 2;
// in state 1, action 0 ends with 5 or 0 (half each) and action 1 stays for a reward of 1;
// state 2 is dead. With 3 steps: V1(1) = max(2.5, 1) = 2.5, V1(0) = 2; V2(1) = max(2.5,
// 1 + 2.5) = 3.5, V2(0) = max(2.5, 2) = 2.5; V3(0) = max(0 + 3.5, 2) = 3.5: go, stay, go.
TableEnvironment ThreeStates() {
  TableEnvironment t;
  t.num_states = 3;
  t.num_actions = 2;
  t.max_steps = 3;
  t.offsets = {0, 1, 2, 4, 5, 6, 7};
  t.next_state = {1, 2, 2, 2, 1, 2, 2};
  t.probability = {1, 1, 0.5, 0.5, 1, 1, 1};
  t.reward = {0, 2, 5, 0, 1, 0, 0};
  t.terminal = {0, 1, 1, 1, 0, 1, 1};
  t.start = {1, 0, 0};
  return t;
}

TEST(TableEnvironmentTest, HandSolvedThreeStateOptimum) {
  auto mdp = CompileTable(ThreeStates());
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  EXPECT_FALSE(mdp->is_live(2));
  EXPECT_TRUE(mdp->is_live(0));
  auto solution = SolveOptimal(*mdp);
  ASSERT_TRUE(solution.ok()) << solution.status();
  EXPECT_DOUBLE_EQ(solution->optimal_return, 3.5);
  EXPECT_EQ(solution->greedy_actions[0], 0);
}

TEST(TableEnvironmentTest, ReadsWhatNumpyAndJsonDumpWrite) {
  for (const char* file : {"three_state.npz", "three_state.json"}) {
    SCOPED_TRACE(file);
    auto table = ReadTable(ReadFile(TestData(file)));
    ASSERT_TRUE(table.ok()) << table.status();
    EXPECT_EQ(table->num_states, 3);
    EXPECT_EQ(table->num_actions, 2);
    EXPECT_EQ(table->max_steps, 3);
    EXPECT_EQ(table->offsets, ThreeStates().offsets);
    EXPECT_EQ(table->next_state, ThreeStates().next_state);
    EXPECT_EQ(table->reward, ThreeStates().reward);
    auto mdp = CompileTable(*table);
    ASSERT_TRUE(mdp.ok()) << mdp.status();
    EXPECT_DOUBLE_EQ(SolveOptimal(*mdp)->optimal_return, 3.5);
  }
  auto npz = ReadTable(ReadFile(TestData("three_state.npz")));
  ASSERT_TRUE(npz.ok());
  EXPECT_EQ(npz->state_names, (std::vector<std::string>{"entrance", "corridor", "exit"}));
  EXPECT_EQ(npz->action_names, (std::vector<std::string>{"go", "stay"}));
}

TEST(TableEnvironmentTest, LoaderTellsTheFormsApartByContent) {
  for (const char* file : {"three_state.npz", "three_state.json"}) {
    auto env = LoadEnvironment(TestData(file));
    ASSERT_TRUE(env.ok()) << env.status();
    EXPECT_EQ((*env)->spec.family, Family::kTable);
    EXPECT_FALSE((*env)->HasMap());
    EXPECT_EQ((*env)->spec.max_steps, 3);
  }
}

void ExpectSameMdp(const TabularMdp& a, const TabularMdp& b) {
  ASSERT_EQ(a.num_states(), b.num_states());
  ASSERT_EQ(a.num_actions(), b.num_actions());
  EXPECT_EQ(a.max_steps(), b.max_steps());
  EXPECT_EQ(a.deterministic(), b.deterministic());
  EXPECT_EQ(a.certain(), b.certain());
  ASSERT_EQ(a.transitions().size(), b.transitions().size());
  for (size_t i = 0; i < a.transitions().size(); ++i) {
    const Transition& x = a.transitions()[i];
    const Transition& y = b.transitions()[i];
    ASSERT_TRUE(x.next_state == y.next_state && x.terminal == y.terminal &&
                a.reward_terms()[x.reward_id] == b.reward_terms()[y.reward_id])
        << "outcome " << i;
  }
  ASSERT_EQ(a.probabilities().size(), b.probabilities().size());
  for (size_t i = 0; i < a.probabilities().size(); ++i) {
    ASSERT_EQ(a.probabilities()[i], b.probabilities()[i]) << "probability " << i;  // bit for bit
  }
  for (int p = 0; p <= a.num_pairs() && !a.deterministic(); ++p) {
    ASSERT_EQ(a.outcome_begin(std::min(p, a.num_pairs() - 1)), b.outcome_begin(std::min(p, b.num_pairs() - 1)));
  }
  EXPECT_THAT(std::vector<int32_t>(a.start_states().begin(), a.start_states().end()),
              ::testing::ElementsAreArray(b.start_states()));
  EXPECT_THAT(std::vector<double>(a.start_probabilities().begin(), a.start_probabilities().end()),
              ::testing::ElementsAreArray(b.start_probabilities()));
  for (int s = 0; s < a.num_states(); ++s) ASSERT_EQ(a.is_live(s), b.is_live(s)) << "state " << s;
}

// A catalogue level exported as either form compiles back to the same MDP, and the oracle gives
// the same optimum bit for bit (step-dependent rewards, dead states and merged outcomes kept).
TEST(TableEnvironmentTest, CatalogueLevelsRoundTripThroughBothForms) {
  for (const char* level : {"frozenlake/level3", "cliffwalking/level1", "taxi/level1", "distshift/level2"}) {
    SCOPED_TRACE(level);
    auto env = LoadEnvironment(level);
    ASSERT_TRUE(env.ok()) << env.status();
    const TableEnvironment table = TableOf((*env)->mdp);
    for (const std::string& bytes : {WriteTableNpz(table), WriteTableGymJson(table)}) {
      auto read = ReadTable(bytes);
      ASSERT_TRUE(read.ok()) << read.status();
      auto mdp = CompileTable(*read);
      ASSERT_TRUE(mdp.ok()) << mdp.status();
      ExpectSameMdp((*env)->mdp, *mdp);
      EXPECT_EQ(SolveOptimal(*mdp)->optimal_return, SolveOptimal((*env)->mdp)->optimal_return);
    }
  }
}

TEST(TableEnvironmentTest, NpzWriterIsDeterministicAndKeepsNames) {
  TableEnvironment t = ThreeStates();
  t.state_names = {"entrée", "couloir", "sortie"};
  t.action_names = {"go", "stay"};
  t.reward_per_step = {0, 0, -0.5, 0, 0, 0, 0};
  const std::string bytes = WriteTableNpz(t);
  EXPECT_EQ(bytes, WriteTableNpz(t));
  auto read = ReadTableNpz(bytes);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->state_names, t.state_names);
  EXPECT_EQ(read->reward_per_step, t.reward_per_step);
  auto json = ReadTableGymJson(WriteTableGymJson(t));
  ASSERT_TRUE(json.ok()) << json.status();
  EXPECT_EQ(json->reward_per_step, t.reward_per_step);
  EXPECT_EQ(json->action_names, t.action_names);
}

// Every validation error names the field and index and says what is allowed.
TEST(TableEnvironmentTest, ValidationErrorsNameTheFieldAndIndex) {
  struct Case {
    const char* what;
    void (*edit)(TableEnvironment&);
    std::vector<std::string> says;
  };
  const Case cases[] = {
      {"sum", [](TableEnvironment& t) { t.probability[2] = 0.4; },
       {"state 1 action 0", "sum to 0.9", "within 1e-09"}},
      {"negative", [](TableEnvironment& t) { t.probability[3] = -0.5; }, {"probability[3]", "not negative"}},
      {"nan", [](TableEnvironment& t) { t.probability[0] = std::nan(""); }, {"probability[0]", "nan"}},
      {"next state", [](TableEnvironment& t) { t.next_state[4] = 7; }, {"next_state[4]", "is 7", "0 to 2"}},
      {"reward", [](TableEnvironment& t) { t.reward[1] = std::numeric_limits<double>::infinity(); },
       {"reward[1]", "finite"}},
      {"empty start", [](TableEnvironment& t) { t.start = {0, 0, 0}; }, {"start is all zeros"}},
      {"start sum", [](TableEnvironment& t) { t.start = {0.5, 0.2, 0}; }, {"start sums to 0.7"}},
      {"start on dead", [](TableEnvironment& t) { t.start = {0.5, 0, 0.5}; }, {"start[2]", "no episode can start"}},
      {"no outcome", [](TableEnvironment& t) { t.offsets = {0, 1, 1, 4, 5, 6, 7}; t.probability[1] = 1;
                                                 t.probability = {1, 0.5, 0.5, 1, 1, 1, 1}; },
       {"state 0 action 1", "has no outcome"}},
      {"decreasing", [](TableEnvironment& t) { t.offsets = {0, 2, 1, 4, 5, 6, 7}; }, {"offsets[2] = 1", "below"}},
      {"shapes", [](TableEnvironment& t) { t.reward.pop_back(); }, {"reward has 6 entries", "next_state 7"}},
      {"offsets length", [](TableEnvironment& t) { t.offsets.pop_back(); }, {"offsets has 6 entries", "S * A + 1 = 7"}},
      {"last offset", [](TableEnvironment& t) { t.offsets.back() = 6; }, {"offsets[6]", "it must be 7"}},
      {"states limit", [](TableEnvironment& t) { t.num_states = kMaxTableStates + 1; }, {"states", "16777216"}},
      {"actions limit", [](TableEnvironment& t) { t.num_actions = 5000; }, {"5000 actions", "1 to 1024"}},
      {"max_steps", [](TableEnvironment& t) { t.max_steps = 0; }, {"max_steps is 0", "1 to 1000000"}},
      {"names", [](TableEnvironment& t) { t.state_names = {"a"}; }, {"state_names has 1 names for 3 states"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    TableEnvironment t = ThreeStates();
    c.edit(t);
    auto mdp = CompileTable(t);
    ASSERT_FALSE(mdp.ok());
    EXPECT_EQ(mdp.status().code(), absl::StatusCode::kInvalidArgument);
    for (const std::string& s : c.says) EXPECT_THAT(mdp.status().message(), HasSubstr(s));
  }
}

TEST(TableEnvironmentTest, ZeroProbabilityOutcomesAreDropped) {
  TableEnvironment t = ThreeStates();
  t.offsets = {0, 2, 3, 5, 6, 7, 8};
  t.next_state.insert(t.next_state.begin() + 1, 0);
  t.probability.insert(t.probability.begin() + 1, 0.0);
  t.reward.insert(t.reward.begin() + 1, 100.0);
  t.terminal.insert(t.terminal.begin() + 1, 0);
  auto mdp = CompileTable(t);
  ASSERT_TRUE(mdp.ok()) << mdp.status();
  EXPECT_DOUBLE_EQ(SolveOptimal(*mdp)->optimal_return, 3.5);
  EXPECT_EQ(mdp->outcomes(0, 0).size(), 1u);
}

TEST(TableEnvironmentTest, JsonErrorsNameTheField) {
  const std::pair<const char*, const char*> cases[] = {
      {R"({"P": {"0": {"0": [[1.0, 0, 0.0, true]]}}, "max_steps": 3})", "\"isd\" is missing"},
      {R"({"P": {"0": {"0": [[1.0, 0, 0.0, true]]}}, "isd": [1]})", "\"max_steps\" is missing"},
      {R"({"isd": [1], "max_steps": 3})", "\"P\" is missing"},
      {R"({"P": {"0": {"0": [[1.0, 0, 0.0]]}}, "isd": [1], "max_steps": 3})", "\"P\"[0][0][0] must be [probability"},
      {R"({"P": {"0": {"0": [[1.0, 1, 0.0, true]]}, "1": {}}, "isd": [1, 0], "max_steps": 3})",
       "\"P\"[1] has 0 actions"},
      {R"({"P": {"0": {"0": [[1.0, 0, 0.0, true]]}, "2": {}}, "isd": [1], "max_steps": 3})", "key \"2\""},
      {R"({"P": {"0": {"0": [[1.0, 0, 0.0, true]]}}, "isd": [1], "max_steps": 3, "gamma": 1})",
       "unknown field \"gamma\""},
      {R"({"P": {"0": {"0": [[1.0, 0, 0.0, "yes"]]}}, "isd": [1], "max_steps": 3})", "done must be true/false"},
      {"{\"P\": ", "not valid JSON"},
  };
  for (const auto& [text, says] : cases) {
    SCOPED_TRACE(text);
    auto table = ReadTableGymJson(text);
    ASSERT_FALSE(table.ok());
    EXPECT_THAT(table.status().message(), HasSubstr(says));
  }
}

TEST(TableEnvironmentTest, NpzErrorsNameTheArray) {
  const std::string good = WriteTableNpz(ThreeStates());
  ASSERT_TRUE(ReadTableNpz(good).ok());
  // A missing array, a misspelt one: rebuild the archive without / with a renamed member.
  TableEnvironment t = ThreeStates();
  t.reward_per_step = {0, 0, 0, 0, 0, 0, 0};
  std::string renamed = WriteTableNpz(t);
  const std::string from = "reward_per_step.npy";
  const std::string to = "reward_per_stpp.npy";
  for (size_t at = renamed.find(from); at != std::string::npos; at = renamed.find(from, at + 1)) {
    renamed.replace(at, from.size(), to);
  }
  auto misspelt = ReadTableNpz(renamed);
  ASSERT_FALSE(misspelt.ok());
  EXPECT_THAT(misspelt.status().message(), HasSubstr("unknown array 'reward_per_stpp'"));

  std::string corrupt = good;
  corrupt[good.find("PK\x03\x04", 4) - 1] ^= 0x55;  // the first member's last data byte
  auto crc = ReadTableNpz(corrupt);
  ASSERT_FALSE(crc.ok());
  EXPECT_THAT(crc.status().message(), HasSubstr("CRC-32"));

  auto truncated = ReadTableNpz(good.substr(0, good.size() / 2));
  ASSERT_FALSE(truncated.ok());
}

TEST(TableEnvironmentTest, SpecTextCannotClaimTheTableFamily) {
  auto spec = ParseEnvironmentSpec("family: table\nmap:\nSFG\n");
  ASSERT_FALSE(spec.ok());
  EXPECT_THAT(spec.status().message(), HasSubstr("table files"));
}

TEST(TableEnvironmentTest, BinaryFileErrorQuotesNoBytes) {
  const std::string path = ::testing::TempDir() + "/binary.env";
  {
    std::ofstream out(path, std::ios::binary);
    out << std::string("\x93NUMPY\x01\x00\x76\x00{'descr': '<f4'\x00\x00\x01\x02", 30);
  }
  auto entry = LoadEnvironmentEntry(path);
  ASSERT_FALSE(entry.ok());
  EXPECT_THAT(entry.status().message(), HasSubstr("binary file"));
  EXPECT_THAT(entry.status().message(), HasSubstr(".npz"));
  EXPECT_THAT(entry.status().message(), Not(HasSubstr("NUMPY")));
  EXPECT_THAT(entry.status().message(), Not(HasSubstr("descr")));
}

}  // namespace
}  // namespace erpo::envs
