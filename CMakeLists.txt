cmake_minimum_required(VERSION 3.25)
project(erpo VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

# Warnings on and clean in our own code; third-party headers come in as SYSTEM through their
# imported targets, so their warnings stay out of ours.
add_compile_options(-Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast
                    -Wcast-align -Woverloaded-virtual -Wconversion -Wno-sign-conversion
                    -Werror=return-type)
# Determinism: a job's result must not depend on whether the compiler fused a multiply-add.
add_compile_options(-ffp-contract=off)
# RelWithDebInfo defaults to -O2; the rollout and oracle loops profit from -O3.
string(REPLACE "-O2" "-O3" CMAKE_CXX_FLAGS_RELWITHDEBINFO "${CMAKE_CXX_FLAGS_RELWITHDEBINFO}")

find_package(Threads REQUIRED)
find_package(absl REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(nlohmann_json REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC REQUIRED)
find_package(spdlog REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(OpenSSL REQUIRED)
# Prometheus metrics (--metrics-listen): prometheus-cpp's core registry and its pull exposer.
find_package(prometheus-cpp CONFIG REQUIRED)
# libcurl: the HTTP client of the metrics tests (a dependency of prometheus-cpp-dev as well).
find_package(CURL REQUIRED)

enable_testing()

# Components, in dependency order (docs/SERVICE.md "Components"): each folder is a library with
# an erpo:: alias and a mirror under tests/.
add_subdirectory(base)         # project-wide pieces: status macros, flags, batch memory
add_subdirectory(envs)         # environments, MDP tables, the exact oracle
add_subdirectory(rollout)      # the rollout engine, shards, first-visit statistics
add_subdirectory(core)         # ERPO: parameters, replicator, the per-job loop, job setup
add_subdirectory(experiments)  # baselines and the comparison (erpo compare)
add_subdirectory(proto)        # the wire protocol and its conversions
add_subdirectory(server)       # erpo-coordinator
add_subdirectory(worker)       # erpo-worker
add_subdirectory(client)       # erpo
add_subdirectory(python)       # the Python client's generated gRPC stubs (erpo_python)
option(ERPO_BUILD_TESTS "Build the tests and benchmarks" ON)
if(ERPO_BUILD_TESTS)
  add_subdirectory(tests)
endif()
