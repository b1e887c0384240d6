# Unit tests of erpo::base.
add_executable(base_tests command_line_test.cc file_write_test.cc npy_zip_test.cc)
target_link_libraries(base_tests PRIVATE erpo::base ZLIB::ZLIB GTest::gtest_main GTest::gmock)
gtest_discover_tests(base_tests DISCOVERY_TIMEOUT 60)
add_executable(log_format_tests log_format_test.cc)
target_link_libraries(log_format_tests PRIVATE erpo::log_format nlohmann_json::nlohmann_json GTest::gtest_main)
gtest_discover_tests(log_format_tests DISCOVERY_TIMEOUT 60)
# The --metrics-listen endpoint, over real HTTP (libcurl).
add_executable(metrics_endpoint_tests metrics_endpoint_test.cc)
target_link_libraries(metrics_endpoint_tests PRIVATE erpo::metrics_endpoint prometheus-cpp::core CURL::libcurl absl::time
                      GTest::gtest_main)
gtest_discover_tests(metrics_endpoint_tests DISCOVERY_TIMEOUT 60)
