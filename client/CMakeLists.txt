# client: the erpo CLI. Its commands live in erpo::client so tests can drive them in-process.
add_library(erpo_client command_line.cc compare_command.cc comparison.cc environment_loader.cc envs_command.cc local_batch_source.cc
            policy_files.cc render_command.cc run_command.cc service_commands.cc)
add_library(erpo::client ALIAS erpo_client)
target_link_libraries(erpo_client PUBLIC erpo::envs erpo::erpo erpo::baselines erpo::rollout absl::status absl::statusor absl::strings
                      absl::str_format nlohmann_json::nlohmann_json erpo::wire erpo::channel gRPC::grpc++)

add_executable(erpo main.cc)
target_link_libraries(erpo PRIVATE erpo::client)
