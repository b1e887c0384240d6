# worker: the rollout engine (no gRPC, no protobuf) and, with the service, erpo-worker.
add_library(erpo_rollout rollout_engine.cc parallel_sampler.cc)
add_library(erpo::rollout ALIAS erpo_rollout)
target_link_libraries(erpo_rollout PUBLIC erpo::envs absl::status absl::statusor absl::span
                      absl::synchronization Threads::Threads)
