# Unit tests of the worker's domain libraries (erpo::job_table_cache, erpo::worker_metrics), no gRPC.
add_executable(worker_tests job_table_cache_test.cc worker_metrics_test.cc)
target_link_libraries(worker_tests PRIVATE erpo::job_table_cache erpo::worker_metrics erpo::metrics_endpoint
                      erpo::rollout erpo::envs absl::strings
                      GTest::gtest_main)
gtest_discover_tests(worker_tests DISCOVERY_TIMEOUT 60)
