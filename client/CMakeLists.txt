# client: the erpo CLI. Its commands live in libraries so tests can drive them in-process.
# The service commands (submit, status, list, watch, cancel, policy get) link only the wire
# code, the channel and the policy files; the offline commands (envs, run, compare, render)
# link the core, rollout and experiments libraries; `maps` links the envs library only.
# Nothing here links server/.
add_library(erpo_client_service service_commands.cc policy_files.cc)
add_library(erpo::client_service ALIAS erpo_client_service)
target_link_libraries(erpo_client_service PUBLIC erpo::wire erpo::channel erpo::envs erpo::base gRPC::grpc++
                      absl::status absl::statusor absl::strings absl::str_format
                      nlohmann_json::nlohmann_json)

add_library(erpo_client compare_command.cc envs_command.cc render_command.cc render_map.cc
            render_svg.cc render_text.cc run_command.cc)
add_library(erpo::client ALIAS erpo_client)
target_link_libraries(erpo_client PUBLIC erpo::client_service erpo::core erpo::rollout erpo::experiments
                      erpo::envs erpo::base absl::status absl::statusor absl::strings absl::str_format
                      nlohmann_json::nlohmann_json)

# erpo maps needs only the environments, so it builds and is tested without the learners.
add_library(erpo_client_maps maps_command.cc)
add_library(erpo::client_maps ALIAS erpo_client_maps)
target_link_libraries(erpo_client_maps PUBLIC erpo::envs erpo::base absl::status absl::statusor
                      absl::strings absl::str_format)

add_executable(erpo main.cc)
target_link_libraries(erpo PRIVATE erpo::client erpo::client_maps)
