include(GoogleTest)
# The benchmarks keep the build's flags; the tests below are built at -O1 with line tables only.
# Their own code is thin (the loops they drive live in the libraries, built at -O3), and at -O3
# with full debug information their compilation was about half the build: 38 s for one file
# against 18 s, on the CI's two cores.
add_subdirectory(benchmarks)
add_compile_options($<$<CONFIG:RelWithDebInfo>:-O1> $<$<CONFIG:RelWithDebInfo>:-g1>)
add_subdirectory(base)
add_subdirectory(envs)
add_subdirectory(rollout)
add_subdirectory(core)
add_subdirectory(experiments)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(worker)
add_subdirectory(client)
add_subdirectory(integration)
add_subdirectory(deploy)
add_subdirectory(python)
add_subdirectory(soak)
add_subdirectory(fuzz)
add_subdirectory(netns)
add_subdirectory(dashboard)

# The lock discipline under clang's thread-safety analysis: GCC ignores ABSL_GUARDED_BY and the
# other annotations (base/mutex.h), so this is what checks them, on this build's own flags.
add_test(NAME ThreadSafety.clang COMMAND ${PROJECT_SOURCE_DIR}/tests/thread_safety ${CMAKE_BINARY_DIR})
set_tests_properties(ThreadSafety.clang PROPERTIES TIMEOUT 300 LABELS lint)
