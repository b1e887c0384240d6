include(GoogleTest)
add_subdirectory(base)
add_subdirectory(envs)
add_subdirectory(rollout)
add_subdirectory(core)
add_subdirectory(experiments)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(worker)
add_subdirectory(client)
add_subdirectory(benchmarks)
add_subdirectory(integration)
add_subdirectory(soak)
add_subdirectory(fuzz)

# The lock discipline under clang's thread-safety analysis: GCC ignores ABSL_GUARDED_BY and the
# other annotations (base/mutex.h), so this is what checks them, on this build's own flags.
add_test(NAME ThreadSafety.clang COMMAND ${PROJECT_SOURCE_DIR}/tests/thread_safety ${CMAKE_BINARY_DIR})
set_tests_properties(ThreadSafety.clang PROPERTIES TIMEOUT 300 LABELS lint)
