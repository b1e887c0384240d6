# Unit tests of the worker's domain library (erpo::job_table_cache), no gRPC.
add_executable(worker_tests job_table_cache_test.cc)
target_link_libraries(worker_tests PRIVATE erpo::job_table_cache erpo::rollout erpo::envs absl::strings
                      GTest::gtest_main)
gtest_discover_tests(worker_tests DISCOVERY_TIMEOUT 60)
