include(GoogleTest)
add_subdirectory(envs)
add_subdirectory(client)
add_subdirectory(benchmarks)
