# Integration tests: a real erpo-coordinator, erpo-worker processes and the erpo CLI on
# loopback (ephemeral ports, temporary state directories), driven through the generated gRPC
# stubs. The binaries' paths are compiled in; add_dependencies builds them first.
# The harness is a library of its own so the soak tool (tests/soak/) drives the same processes.
add_library(erpo_integration_cluster STATIC cluster.cc)
target_link_libraries(erpo_integration_cluster PUBLIC erpo::proto erpo::client gRPC::grpc++ GTest::gtest
                      absl::status absl::statusor absl::strings absl::time)
target_include_directories(erpo_integration_cluster PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(erpo_integration_cluster PUBLIC
  ERPO_COORDINATOR_BINARY="$<TARGET_FILE:erpo-coordinator>"
  ERPO_WORKER_BINARY="$<TARGET_FILE:erpo-worker>"
  ERPO_CLI_BINARY="$<TARGET_FILE:erpo>")
add_dependencies(erpo_integration_cluster erpo-coordinator erpo-worker erpo)

add_executable(integration_tests
  bad_input_test.cc
  determinism_test.cc
  endpoint_limits_test.cc
  failure_test.cc
  metrics_test.cc
  policy_test.cc
  random_kill_test.cc
  security_test.cc
  submit_test.cc
  upload_test.cc)
# metrics_test.cc reads Prometheus' HTTP API and the processes' /metrics with libcurl.
target_link_libraries(integration_tests PRIVATE erpo_integration_cluster nlohmann_json::nlohmann_json
                      CURL::libcurl GTest::gtest_main)
# Each test starts its own cluster; the slowest takes tens of seconds on two cores.
gtest_discover_tests(integration_tests DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 120 LABELS integration)
