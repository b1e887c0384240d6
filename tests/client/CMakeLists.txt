# Tests of the erpo CLI's commands, run in-process through erpo::client.
add_executable(client_tests compare_command_test.cc dashboard_test.cc envs_command_test.cc render_command_test.cc)
target_link_libraries(client_tests PRIVATE erpo::client erpo::dashboard nlohmann_json::nlohmann_json
                      GTest::gtest_main GTest::gmock)
gtest_discover_tests(client_tests DISCOVERY_TIMEOUT 60)

# erpo maps links the envs library only (client/CMakeLists.txt), so its tests build on their own.
add_executable(client_maps_tests maps_command_test.cc)
target_link_libraries(client_maps_tests PRIVATE erpo::client_maps erpo::envs GTest::gtest_main
                      GTest::gmock)
gtest_discover_tests(client_maps_tests DISCOVERY_TIMEOUT 60)

# erpo dashboard's HTTP API against a real coordinator and worker on loopback (the integration
# tests' cluster harness), with cpp-httplib's client.
add_executable(dashboard_server_tests dashboard_server_test.cc)
target_link_libraries(dashboard_server_tests PRIVATE erpo::dashboard erpo_integration_cluster PkgConfig::HTTPLIB
                      nlohmann_json::nlohmann_json GTest::gtest_main GTest::gmock)
gtest_discover_tests(dashboard_server_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS integration)
