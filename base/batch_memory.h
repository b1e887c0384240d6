#ifndef ERPO_BASE_BATCH_MEMORY_H_
#define ERPO_BASE_BATCH_MEMORY_H_

#include <algorithm>
#include <cstddef>
#include <cstdlib>
#include <vector>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace erpo::base {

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

// For the long-lived service processes (coordinator, worker), once their flags are read: one
// malloc arena, and its first `bytes` faulted in at start and kept. A page fault costs about
// 13 us on the development VM (docs/BENCHMARKS.md), and a job's first iteration faulted some
// 9 MB in the coordinator and 5 MB in each worker (policy tables, messages, sampling tables)
// that an in-process run faults before its clock starts. ERPO_WARM_HEAP_MB overrides the size
// (0: none, at most 1024), MALLOC_ARENA_MAX the arena count. Returns the bytes faulted in.
inline size_t WarmHeapForService(size_t bytes = size_t{32} << 20) {
#if defined(__GLIBC__)
  if (std::getenv("MALLOC_ARENA_MAX") == nullptr) mallopt(M_ARENA_MAX, 1);
  if (const char* mb = std::getenv("ERPO_WARM_HEAP_MB")) {
    bytes = std::min<unsigned long long>(std::strtoull(mb, nullptr, 10), 1024) << 20;  // at most 1 GiB
  }
  // In blocks below the mmap threshold, so they come from the heap top and go back to it.
  constexpr size_t kBlock = size_t{4} << 20;
  std::vector<void*> blocks;
  blocks.reserve(bytes / kBlock + 1);  // below the blocks: freed, they all join the heap top
  for (size_t done = 0; done < bytes; done += kBlock) {
    auto* block = static_cast<volatile char*>(std::malloc(kBlock));
    if (block == nullptr) break;
    for (size_t i = 0; i < kBlock; i += 4096) block[i] = 0;
    blocks.push_back(const_cast<char*>(block));
  }
  for (void* block : blocks) std::free(block);
  return blocks.size() * kBlock;
#else
  return 0;
#endif
}

}  // namespace erpo::base

#endif  // ERPO_BASE_BATCH_MEMORY_H_
