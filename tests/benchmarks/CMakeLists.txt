# Benchmarks: built with everything else; their long runs are by hand, e.g.
#   build/tests/benchmarks/oracle_benchmark --benchmark_repetitions=5 \
#       --benchmark_report_aggregates_only=true
add_executable(oracle_benchmark oracle_benchmark.cc)
target_link_libraries(oracle_benchmark PRIVATE erpo::envs benchmark::benchmark
                      benchmark::benchmark_main)
add_executable(rollout_benchmark rollout_benchmark.cc)
target_link_libraries(rollout_benchmark PRIVATE erpo::rollout erpo::core absl::strings
                      benchmark::benchmark)

# Short forms for tests/run: each benchmark once at a tiny minimum time, so a benchmark that
# breaks (or errors) fails CI; the figures themselves come from the long runs above.
add_test(NAME BenchmarkSmoke.oracle COMMAND oracle_benchmark --benchmark_min_time=0.01)
add_test(NAME BenchmarkSmoke.rollout COMMAND rollout_benchmark --benchmark_min_time=0.01)
add_test(NAME BenchmarkSmoke.service COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/service_benchmark --quick)
add_test(NAME BenchmarkSmoke.fresh_cluster COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fresh_cluster_iterations 1 400 200 3)
add_test(NAME BenchmarkSmoke.cost_growth COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/cost_growth.py --quick
         --build ${CMAKE_BINARY_DIR})
set_tests_properties(BenchmarkSmoke.cost_growth PROPERTIES TIMEOUT 120 LABELS benchmark)
set_tests_properties(BenchmarkSmoke.service BenchmarkSmoke.fresh_cluster PROPERTIES
                     ENVIRONMENT "ERPO_BUILD_DIR=${CMAKE_BINARY_DIR}" TIMEOUT 300 LABELS benchmark)
set_tests_properties(BenchmarkSmoke.oracle BenchmarkSmoke.rollout PROPERTIES TIMEOUT 120 LABELS benchmark)
