# server: the coordinator. Domain libraries without gRPC (the store, the job manager), then the
# RPC layer and erpo-coordinator.

# The coordinator's durable job store (docs/SERVICE.md "Durability"): jobs, per-iteration
# records and policy snapshots in SQLite. No gRPC, no protobuf.
add_library(erpo_store job_store.cc)
add_library(erpo::store ALIAS erpo_store)
target_link_libraries(erpo_store PUBLIC erpo::envs absl::status absl::statusor absl::strings absl::function_ref
                      absl::synchronization absl::core_headers
                      PRIVATE SQLite::SQLite3 absl::time)

# The coordinator's Prometheus metrics (docs/METRICS.md): prometheus-cpp's registry and its
# families, which the job manager and the RPC layer update. No gRPC, no HTTP server (the
# endpoint is erpo::metrics_endpoint, linked by erpo-coordinator alone).
add_library(erpo_coordinator_metrics metrics.cc)
add_library(erpo::coordinator_metrics ALIAS erpo_coordinator_metrics)
target_link_libraries(erpo_coordinator_metrics PUBLIC erpo::base erpo::store prometheus-cpp::core absl::strings
                      absl::time)

# The coordinator's domain core: jobs (job_manager), their threads (job_runner), the lease
# scheduler, what each worker was sent of the policies (policy_sync), the checks of what
# workers send (batch_check), the store's records (job_codec). No gRPC.
add_library(erpo_jobs batch_check.cc job_codec.cc job_manager.cc job_runner.cc lease_scheduler.cc policy_sync.cc
            table_uploads.cc)
add_library(erpo::jobs ALIAS erpo_jobs)
target_link_libraries(erpo_jobs PUBLIC erpo::core erpo::store erpo::coordinator_metrics erpo::rollout absl::synchronization
                      absl::time PRIVATE nlohmann_json::nlohmann_json)

# The RPC layer and the coordinator executable.
add_library(erpo_coordinator_rpc rpc/auth.cc rpc/conversions.cc rpc/coordinator_service.cc
            rpc/coordinator_worker_stream.cc rpc/stream_limits.cc)
add_library(erpo::coordinator_rpc ALIAS erpo_coordinator_rpc)
target_link_libraries(erpo_coordinator_rpc PUBLIC erpo::jobs erpo::wire gRPC::grpc++ spdlog::spdlog)
add_executable(erpo-coordinator coordinator_main.cc)
target_link_libraries(erpo-coordinator PRIVATE erpo::coordinator_rpc erpo::channel erpo::base erpo::log_format erpo::metrics_endpoint
                      gRPC::grpc++_reflection)
