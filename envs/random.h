#ifndef ERPO_ENVS_RANDOM_H_
#define ERPO_ENVS_RANDOM_H_

#include <cstdint>

namespace erpo::envs {

__extension__ using Uint128 = unsigned __int128;  // GCC/Clang builtin; __extension__ for -Wpedantic

// SplitMix64's finaliser: a bijective 64-bit mix with good avalanche. Used to derive stream keys.
constexpr uint64_t Mix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// Key of the stream for a tuple of integers, e.g. (job seed, iteration, episode). Distinct tuples
// give unrelated keys; the same tuple gives the same key on every machine.
constexpr uint64_t StreamKey(uint64_t a, uint64_t b = 0, uint64_t c = 0) {
  return Mix64(Mix64(Mix64(a) ^ b) ^ c);
}

// A counter-based random stream: draw n is Mix64(key + n * golden), so any draw of any stream is
// computable without the ones before it, and results never depend on the standard library's
// distributions (which differ between implementations). Thread-compatible; cheap to copy.
class CounterRng {
 public:
  explicit constexpr CounterRng(uint64_t key, uint64_t counter = 0) : key_(key), counter_(counter) {}

  constexpr uint64_t NextU64() { return Mix64(key_ + (counter_++) * 0x9E3779B97F4A7C15ULL); }

  // Uniform in [0, 1) with 53 random bits.
  constexpr double NextDouble() {
    return static_cast<double>(NextU64() >> 11) * 0x1.0p-53;
  }

  // Uniform integer in [0, n) for n > 0 (Lemire's multiply-shift; the bias is below 2^-32 for
  // the n used here, and the result is identical everywhere).
  constexpr uint64_t NextBelow(uint64_t n) {
    return static_cast<uint64_t>((static_cast<Uint128>(NextU64()) * n) >> 64);
  }

  constexpr uint64_t counter() const { return counter_; }

 private:
  uint64_t key_;
  uint64_t counter_;
};

}  // namespace erpo::envs

#endif  // ERPO_ENVS_RANDOM_H_
