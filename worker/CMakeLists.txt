# worker: erpo-worker, the RPC layer over the rollout engine (rollout/).

# The worker's per-job tables (environments, compiled MDPs, policy versions) under an LRU byte
# budget. No gRPC, no protobuf.
add_library(erpo_job_table_cache job_table_cache.cc)
add_library(erpo::job_table_cache ALIAS erpo_job_table_cache)
target_link_libraries(erpo_job_table_cache PUBLIC erpo::rollout erpo::envs absl::status absl::span
                      PRIVATE absl::strings)

# The worker's Prometheus metrics (docs/METRICS.md). No gRPC, no HTTP server (the endpoint is
# erpo::metrics_endpoint, linked by erpo-worker alone).
add_library(erpo_worker_metrics worker_metrics.cc)
add_library(erpo::worker_metrics ALIAS erpo_worker_metrics)
target_include_directories(erpo_worker_metrics PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(erpo_worker_metrics PUBLIC prometheus-cpp::core absl::time)

# The stream to the coordinator (WorkerStream) and the reconnecting client, and erpo-worker.
add_library(erpo_worker_rpc worker_client.cc worker_stream.cc)
add_library(erpo::worker_rpc ALIAS erpo_worker_rpc)
target_link_libraries(erpo_worker_rpc PUBLIC erpo::job_table_cache erpo::worker_metrics erpo::rollout erpo::wire erpo::channel
                      gRPC::grpc++ spdlog::spdlog absl::time)
add_executable(erpo-worker worker_main.cc)
target_link_libraries(erpo-worker PRIVATE erpo::worker_rpc erpo::base erpo::log_format erpo::metrics_endpoint)
