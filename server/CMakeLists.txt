# server: the coordinator. erpo::erpo is the ERPO algorithm (parameters, replicator update, the
# per-job iteration loop); no gRPC, no protobuf.
add_library(erpo_erpo erpo_params.cc replicator.cc adaptation_job.cc)
add_library(erpo::erpo ALIAS erpo_erpo)
target_link_libraries(erpo_erpo PUBLIC erpo::envs absl::status absl::statusor absl::strings
                      absl::str_format absl::span)

# Baseline learners the results compare ERPO with, stepping the same environments.
add_library(erpo_baselines baselines/q_learning.cc)
add_library(erpo::baselines ALIAS erpo_baselines)
target_link_libraries(erpo_baselines PUBLIC erpo::envs absl::status absl::statusor absl::strings)
