#ifndef ERPO_TESTS_FUZZ_FUZZ_CHECK_H_
#define ERPO_TESTS_FUZZ_FUZZ_CHECK_H_

#include <cstdio>
#include <cstdlib>

// A property of the code under test that an input broke: report it and abort, so libFuzzer
// (and the replay test) record the input as a crash. Not for inputs the code rightly rejects:
// those are errors the targets expect and ignore.
#define ERPO_FUZZ_CHECK(condition, what)                                                       \
  do {                                                                                         \
    if (!(condition)) {                                                                        \
      std::fprintf(stderr, "%s:%d: fuzz property failed: %s (%s)\n", __FILE__, __LINE__, what, \
                   #condition);                                                                \
      std::abort();                                                                            \
    }                                                                                          \
  } while (false)

#endif  // ERPO_TESTS_FUZZ_FUZZ_CHECK_H_
