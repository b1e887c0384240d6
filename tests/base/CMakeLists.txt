# Unit tests of erpo::base.
add_executable(base_tests command_line_test.cc npy_zip_test.cc)
target_link_libraries(base_tests PRIVATE erpo::base ZLIB::ZLIB GTest::gtest_main GTest::gmock)
gtest_discover_tests(base_tests DISCOVERY_TIMEOUT 60)
