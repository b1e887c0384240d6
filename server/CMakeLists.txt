# server: the coordinator. Parameter text (parsing, range errors) shared by ERPO's and the
# baselines' parameters.
add_library(erpo_param_text param_text.cc)
target_link_libraries(erpo_param_text PUBLIC erpo::envs absl::status absl::strings absl::str_format)

# erpo::erpo is the ERPO algorithm (parameters, replicator update, the per-job iteration loop);
# no gRPC, no protobuf.
add_library(erpo_erpo erpo_params.cc replicator.cc adaptation_job.cc job_setup.cc)
add_library(erpo::erpo ALIAS erpo_erpo)
target_link_libraries(erpo_erpo PUBLIC erpo_param_text erpo::envs absl::status absl::statusor absl::strings
                      absl::str_format absl::span)

# Baseline learners and planners `erpo compare` measures ERPO against, stepping the same
# environments (server/baselines/vector_env.h). No gRPC, no protobuf.
add_library(erpo_baselines
  baselines/a2c.cc
  baselines/actor_critic.cc
  baselines/dqn.cc
  baselines/planners.cc
  baselines/ppo.cc
  baselines/table_optimizers.cc
  baselines/vector_env.cc)
add_library(erpo::baselines ALIAS erpo_baselines)
target_link_libraries(erpo_baselines PUBLIC erpo_param_text erpo::envs absl::status absl::statusor absl::strings)

# The coordinator's durable job store (DESIGN.md "Contracts: Durability"): jobs, per-iteration
# records and policy snapshots in SQLite. No gRPC, no protobuf.
add_library(erpo_store job_store.cc)
add_library(erpo::store ALIAS erpo_store)
target_link_libraries(erpo_store PUBLIC erpo::envs absl::status absl::statusor absl::strings
                      absl::synchronization absl::core_headers
                      PRIVATE SQLite::SQLite3 absl::time)

# The coordinator's domain core: jobs, their threads, the lease scheduler. No gRPC.
add_library(erpo_jobs job_manager.cc)
add_library(erpo::jobs ALIAS erpo_jobs)
target_link_libraries(erpo_jobs PUBLIC erpo::erpo erpo::store erpo::rollout absl::synchronization
                      absl::time PRIVATE nlohmann_json::nlohmann_json)

# The RPC layer and the coordinator executable.
add_library(erpo_coordinator_rpc rpc/auth.cc rpc/coordinator_service.cc)
target_link_libraries(erpo_coordinator_rpc PUBLIC erpo::jobs erpo::wire gRPC::grpc++ spdlog::spdlog)
add_executable(erpo-coordinator coordinator_main.cc)
target_link_libraries(erpo-coordinator PRIVATE erpo_coordinator_rpc gRPC::grpc++_reflection)
