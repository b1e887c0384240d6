# worker: the rollout engine (no gRPC, no protobuf) and, with the service, erpo-worker.
add_library(erpo_rollout rollout_engine.cc parallel_sampler.cc)
add_library(erpo::rollout ALIAS erpo_rollout)
target_link_libraries(erpo_rollout PUBLIC erpo::envs absl::status absl::statusor absl::span
                      absl::synchronization Threads::Threads)

# erpo-worker: the RPC layer over the rollout engine.
add_library(erpo_worker_rpc worker_client.cc)
target_link_libraries(erpo_worker_rpc PUBLIC erpo::rollout erpo::wire erpo::channel gRPC::grpc++ spdlog::spdlog
                      absl::time)
add_executable(erpo-worker worker_main.cc)
target_link_libraries(erpo-worker PRIVATE erpo_worker_rpc)
