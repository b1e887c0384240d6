# Unit tests of the baseline learners and planners (erpo::experiments), one file per unit.
add_executable(baselines_tests
  a2c_test.cc
  actor_critic_test.cc
  dqn_test.cc
  planners_test.cc
  ppo_test.cc
  table_optimizers_test.cc
  vector_env_test.cc)
target_link_libraries(baselines_tests PRIVATE erpo::experiments erpo::envs absl::strings absl::str_format
                      GTest::gtest_main GTest::gmock)
gtest_discover_tests(baselines_tests DISCOVERY_TIMEOUT 60)
