# Unit tests of the rollout engine (erpo::rollout): one executable, one file per unit of rollout/.
add_executable(rollout_tests batch_test.cc parallel_sampler_test.cc rollout_engine_test.cc)
target_link_libraries(rollout_tests PRIVATE erpo::rollout erpo::envs GTest::gtest_main GTest::gmock)
gtest_discover_tests(rollout_tests DISCOVERY_TIMEOUT 60)
