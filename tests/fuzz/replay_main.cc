// A main() for the fuzz targets without libFuzzer, so the normal (GCC) build can run them as a
// plain test: every file of the seed corpora, then pseudo-random mutations of them.
//
//   <target>_replay [--mutations N] [--seed S] PATH...   (PATH: a file or a directory)
//
// The mutations are libFuzzer's simplest (bit flips, byte edits, inserts, erases, chunk
// copies, splices, interesting integers), driven by a fixed seed so a failure reproduces. It
// finds far less than a coverage-guided run (tests/fuzz/run); it keeps the targets building
// and the corpora passing in every tests/run. Exit 0 when every input ran; a broken property
// aborts, as under libFuzzer. With ERPO_FUZZ_REPLAY_LAST=FILE set, each input is written to
// FILE before it runs, so the one that aborted can be replayed (also by a libFuzzer build).

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

// Larger inputs are cut to this, as libFuzzer's default -max_len does for mutations.
constexpr size_t kMaxLength = 4096;

std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void Run(const std::string& input) {
  if (const char* last = std::getenv("ERPO_FUZZ_REPLAY_LAST")) {
    std::ofstream(last, std::ios::binary | std::ios::trunc) << input;
  }
  LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(input.data()), input.size());
}

void Mutate(std::string& s, const std::vector<std::string>& corpus, std::mt19937_64& rng) {
  auto below = [&](size_t n) { return static_cast<size_t>(rng() % std::max<size_t>(n, 1)); };
  static constexpr int64_t kInteresting[] = {0,
                                             1,
                                             -1,
                                             2,
                                             255,
                                             256,
                                             65535,
                                             2147483647,
                                             -2147483648LL,
                                             int64_t{1} << 32,
                                             9223372036854775807LL};
  switch (rng() % 8) {
    case 0:  // flip a bit
      if (!s.empty()) s[below(s.size())] ^= static_cast<char>(1 << (rng() % 8));
      break;
    case 1:  // set a byte
      if (!s.empty()) s[below(s.size())] = static_cast<char>(rng());
      break;
    case 2:  // insert a byte
      s.insert(s.begin() + static_cast<std::ptrdiff_t>(below(s.size() + 1)),
               static_cast<char>(rng()));
      break;
    case 3:  // erase a range
      if (!s.empty()) {
        const size_t at = below(s.size());
        s.erase(at, 1 + below(std::min<size_t>(16, s.size() - at)));
      }
      break;
    case 4:  // copy a chunk elsewhere
      if (!s.empty()) {
        const size_t from = below(s.size());
        const std::string chunk = s.substr(from, 1 + below(std::min<size_t>(32, s.size() - from)));
        s.insert(below(s.size() + 1), chunk);
      }
      break;
    case 5: {  // splice with another input
      const std::string& other = corpus[below(corpus.size())];
      s = s.substr(0, below(s.size() + 1)) + other.substr(below(other.size() + 1));
      break;
    }
    case 6: {  // overwrite with an interesting integer, as bytes
      const int64_t v = kInteresting[below(std::size(kInteresting))];
      const size_t width = size_t{1} << (rng() % 4);
      if (s.size() >= width) {
        const size_t at = below(s.size() - width + 1);
        for (size_t b = 0; b < width; ++b) s[at + b] = static_cast<char>((v >> (8 * b)) & 0xFF);
      }
      break;
    }
    default: {  // write an interesting integer as text (maps and specs are text)
      const std::string text = std::to_string(kInteresting[below(std::size(kInteresting))]);
      s.insert(below(s.size() + 1), text);
      break;
    }
  }
  if (s.size() > kMaxLength) s.resize(kMaxLength);
}

}  // namespace

int main(int argc, char** argv) {
  long long mutations = 2000;
  unsigned long long seed = 1;
  std::vector<std::string> corpus;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--mutations" && i + 1 < argc) {
      mutations = std::atoll(argv[++i]);
    } else if (arg == "--seed" && i + 1 < argc) {
      seed = std::strtoull(argv[++i], nullptr, 10);
    } else if (std::filesystem::is_directory(arg)) {
      std::vector<std::filesystem::path> files;
      for (const auto& entry : std::filesystem::recursive_directory_iterator(arg)) {
        if (entry.is_regular_file()) files.push_back(entry.path());
      }
      std::sort(files.begin(), files.end());  // a fixed order, so a seed reproduces
      for (const auto& f : files) corpus.push_back(ReadFile(f));
    } else if (std::filesystem::is_regular_file(arg)) {
      corpus.push_back(ReadFile(arg));
    } else {
      std::fprintf(stderr, "%s: no such file or directory: %s\n", argv[0], arg.c_str());
      return 2;
    }
  }
  if (corpus.empty()) {
    std::fprintf(stderr, "usage: %s [--mutations N] [--seed S] PATH...\n", argv[0]);
    return 2;
  }
  for (const std::string& input : corpus) Run(input);
  std::mt19937_64 rng(seed);
  for (long long m = 0; m < mutations; ++m) {
    std::string input = corpus[rng() % corpus.size()];
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) Mutate(input, corpus, rng);
    Run(input);
  }
  std::printf("%zu corpus inputs and %lld mutations ran\n", corpus.size(), mutations);
  return 0;
}
