# Unit tests of the ERPO algorithm (erpo::core): one file per unit of core/, plus the paper's
# theorem as a property test and convergence on catalogue levels. Jobs sample through
# rollout::LocalBatchSource, the in-process BatchSource.
add_executable(core_tests
  adaptation_job_test.cc
  erpo_convergence_test.cc
  erpo_params_test.cc
  job_setup_test.cc
  model_fitness_test.cc
  policy_evaluator_test.cc
  replicator_test.cc
  replicator_theorem_test.cc
  table_copy_test.cc)
target_link_libraries(core_tests PRIVATE erpo::core erpo::rollout erpo::envs absl::strings absl::str_format
                      GTest::gtest_main GTest::gmock)
gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 60)
