# rollout: the rollout engine (counter-based seeded episodes, whole or as first-visit
# statistics), the parallel sampler and CutShards (part of the determinism contract), and the
# in-process BatchSource. Used by erpo-worker, erpo run/compare and the coordinator. No gRPC.
add_library(erpo_rollout batch.cc rollout_engine.cc parallel_sampler.cc local_batch_source.cc)
add_library(erpo::rollout ALIAS erpo_rollout)
target_link_libraries(erpo_rollout PUBLIC erpo::envs erpo::base absl::status absl::statusor absl::span
                      absl::synchronization Threads::Threads)
