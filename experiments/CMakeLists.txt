# experiments: what `erpo compare` and experiments/results measure ERPO against: the baseline
# learners and planners (stepping the same environments, baselines/vector_env.h), domain
# randomisation, and the comparison runner. Depends on nothing of the service.
add_library(erpo_experiments
  baselines/a2c.cc
  baselines/actor_critic.cc
  baselines/dqn.cc
  baselines/planners.cc
  baselines/ppo.cc
  baselines/table_optimizers.cc
  baselines/vector_env.cc
  comparison.cc
  domain_randomisation.cc)
add_library(erpo::experiments ALIAS erpo_experiments)
target_link_libraries(erpo_experiments PUBLIC erpo::core erpo::rollout erpo::envs absl::status absl::statusor
                      absl::strings absl::str_format nlohmann_json::nlohmann_json)
