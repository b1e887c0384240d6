#ifndef ERPO_BASE_CPU_TIME_H_
#define ERPO_BASE_CPU_TIME_H_

#include <cstdint>

namespace erpo::base {

// The CPU time the calling thread has used so far, in nanoseconds (CLOCK_THREAD_CPUTIME_ID):
// what a piece of work cost whatever else shares the cores.
int64_t ThreadCpuNanos();

}  // namespace erpo::base

#endif  // ERPO_BASE_CPU_TIME_H_
