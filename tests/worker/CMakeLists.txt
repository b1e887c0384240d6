# Unit tests of the rollout engine (erpo::rollout): one executable, one file per unit of worker/.
add_executable(worker_tests parallel_sampler_test.cc rollout_engine_test.cc)
target_link_libraries(worker_tests PRIVATE erpo::rollout erpo::envs GTest::gtest_main GTest::gmock)
gtest_discover_tests(worker_tests DISCOVERY_TIMEOUT 60)
