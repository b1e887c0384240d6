#ifndef ERPO_ENVS_BATCH_MEMORY_H_
#define ERPO_ENVS_BATCH_MEMORY_H_

#include <cstdlib>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace erpo::envs {

// Called first thing in main by every erpo process. Batches of episodes and statistics are
// allocated and freed every iteration, several MB each. glibc serves blocks above its mmap
// threshold with fresh mappings and returns heap tops above its trim threshold, so every
// iteration faulted its batches' pages in again: page faults and copies into fresh pages were
// a fifth of an in-process whole-episode run (docs/BENCHMARKS.md). Fixed thresholds keep
// freed blocks for the next iteration. MALLOC_MMAP_THRESHOLD_ and MALLOC_TRIM_THRESHOLD_ in
// the environment override them.
inline void KeepBatchMemoryForReuse() {
#if defined(__GLIBC__)
  if (std::getenv("MALLOC_MMAP_THRESHOLD_") == nullptr) mallopt(M_MMAP_THRESHOLD, 32 << 20);
  if (std::getenv("MALLOC_TRIM_THRESHOLD_") == nullptr) mallopt(M_TRIM_THRESHOLD, 256 << 20);
#endif
}

}  // namespace erpo::envs

#endif  // ERPO_ENVS_BATCH_MEMORY_H_
