# worker: erpo-worker, the RPC layer over the rollout engine (rollout/).
add_library(erpo_worker_rpc worker_client.cc)
target_link_libraries(erpo_worker_rpc PUBLIC erpo::rollout erpo::wire erpo::channel gRPC::grpc++ spdlog::spdlog
                      absl::time)
add_executable(erpo-worker worker_main.cc)
target_link_libraries(erpo-worker PRIVATE erpo_worker_rpc erpo::base)
