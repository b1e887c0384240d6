# Unit tests of the ERPO algorithm (erpo::erpo): one executable, one file per unit of server/,
# plus the paper's theorem as a property test and convergence on catalogue levels.
# erpo::client provides LocalBatchSource, the in-process BatchSource on the rollout engine.
# job_store_test.cc also opens erpo.db with SQLite directly, to inspect and tamper with it.
add_executable(server_tests
  adaptation_job_test.cc
  erpo_convergence_test.cc
  erpo_params_test.cc
  job_manager_test.cc
  job_store_test.cc
  replicator_test.cc
  replicator_theorem_test.cc)
target_link_libraries(server_tests PRIVATE erpo::erpo erpo::jobs erpo::store erpo::client erpo::rollout erpo::envs
                      SQLite::SQLite3 absl::strings absl::str_format GTest::gtest_main GTest::gmock)
gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 60)
