# Unit tests of the envs library: one executable, one file per unit of envs/, and the
# reference sampler (reference_sampler.h): the plain episode sampler the oracle is checked against.
add_executable(envs_tests
  catalogue_test.cc
  environment_spec_test.cc
  environment_test.cc
  grid_map_test.cc
  gridworld_generator_test.cc
  oracle_test.cc
  policy_table_test.cc
  random_maps_test.cc
  random_test.cc
  reference_sampler.cc
  reference_sampler_test.cc
  shift_metrics_test.cc
  table_environment_test.cc
  tabular_mdp_test.cc
  taxi_map_test.cc)
target_link_libraries(envs_tests PRIVATE erpo::envs GTest::gtest_main GTest::gmock)
target_compile_definitions(envs_tests PRIVATE ERPO_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/testdata")
gtest_discover_tests(envs_tests DISCOVERY_TIMEOUT 60)
