# Benchmarks: built with everything else but not registered with ctest; run them by hand, e.g.
#   build/tests/benchmarks/oracle_benchmark --benchmark_repetitions=5 \
#       --benchmark_report_aggregates_only=true
add_executable(oracle_benchmark oracle_benchmark.cc)
target_link_libraries(oracle_benchmark PRIVATE erpo::envs benchmark::benchmark
                      benchmark::benchmark_main)
add_executable(rollout_benchmark rollout_benchmark.cc)
target_link_libraries(rollout_benchmark PRIVATE erpo::rollout erpo::erpo absl::strings
                      benchmark::benchmark)
