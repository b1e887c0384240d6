# Unit tests of the coordinator's domain libraries (erpo::jobs, erpo::store), no gRPC.
# job_store_test.cc also opens erpo.db with SQLite directly, to inspect and tamper with it.
# metrics_test.cc: the coordinator's metrics (erpo::coordinator_metrics), read back with
# erpo::metrics_endpoint's SampleValue.
add_executable(server_tests batch_check_test.cc job_codec_test.cc job_manager_test.cc job_store_test.cc lease_scheduler_test.cc
               metrics_test.cc policy_sync_test.cc)
target_link_libraries(server_tests PRIVATE erpo::jobs erpo::store erpo::coordinator_metrics erpo::metrics_endpoint
                      erpo::core erpo::rollout erpo::envs
                      SQLite::SQLite3 absl::strings absl::str_format GTest::gtest_main GTest::gmock)
gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 60)
