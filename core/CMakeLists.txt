# core: the ERPO algorithm (parameters and presets, parameter text, the replicator update, the
# per-job iteration loop over a BatchSource) and job setup (PrepareAdaptation, BaseOptimum).
# No gRPC, no protobuf.
add_library(erpo_core param_text.cc erpo_params.cc replicator.cc model_fitness.cc adaptation_job.cc policy_evaluator.cc job_setup.cc)
add_library(erpo::core ALIAS erpo_core)
target_link_libraries(erpo_core PUBLIC erpo::rollout erpo::envs erpo::base absl::status absl::statusor
                      absl::strings absl::str_format absl::span)
# Eigen: the model fitness mode's sparse transition matrix and policy evaluation.
target_link_libraries(erpo_core PRIVATE Eigen3::Eigen)
