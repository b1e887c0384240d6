# Unit tests of the wire conversions (erpo::wire).
add_executable(wire_tests wire_test.cc)
target_link_libraries(wire_tests PRIVATE erpo::wire erpo::envs GTest::gtest_main GTest::gmock)
gtest_discover_tests(wire_tests DISCOVERY_TIMEOUT 60)
