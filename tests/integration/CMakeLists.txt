# Integration tests: a real erpo-coordinator, erpo-worker processes and the erpo CLI on
# loopback (ephemeral ports, temporary state directories), driven through the generated gRPC
# stubs. The binaries' paths are compiled in; add_dependencies builds them first.
add_executable(integration_tests
  cluster.cc
  bad_input_test.cc
  determinism_test.cc
  failure_test.cc
  policy_test.cc
  security_test.cc)
target_link_libraries(integration_tests PRIVATE erpo::proto erpo::client gRPC::grpc++ nlohmann_json::nlohmann_json
                      absl::status absl::statusor absl::strings absl::time GTest::gtest_main)
target_include_directories(integration_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(integration_tests PRIVATE
  ERPO_COORDINATOR_BINARY="$<TARGET_FILE:erpo-coordinator>"
  ERPO_WORKER_BINARY="$<TARGET_FILE:erpo-worker>"
  ERPO_CLI_BINARY="$<TARGET_FILE:erpo>")
add_dependencies(integration_tests erpo-coordinator erpo-worker erpo)
# Each test starts its own cluster; the slowest takes tens of seconds on two cores.
gtest_discover_tests(integration_tests DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 120 LABELS integration)
