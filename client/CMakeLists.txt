# client: the erpo CLI. Its commands live in libraries so tests can drive them in-process.
# The service commands (submit, status, list, watch, cancel, policy get) link only the wire
# code, the channel and the policy files; the offline commands (envs, run, compare, render)
# link the core, rollout and experiments libraries; `maps` links the envs library only.
# Nothing here links server/.
add_library(erpo_client_service service_commands.cc job_labels.cc policy_files.cc)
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


# erpo dashboard (client/dashboard/): a web page over the same client API, served with
# cpp-httplib (Debian's libcpp-httplib-dev, a compiled library: its pkg-config flags carry the
# defines its ABI was built with). The page's files are compiled in, so the binary needs no
# files at run time and nothing is fetched from elsewhere.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
file(GLOB dashboard_asset_files CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/assets
     ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/assets/*)
list(SORT dashboard_asset_files)
set(dashboard_asset_paths "")
foreach(f IN LISTS dashboard_asset_files)
  list(APPEND dashboard_asset_paths ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/assets/${f})
endforeach()
set(dashboard_assets_cc ${CMAKE_CURRENT_BINARY_DIR}/dashboard_assets.cc)
add_custom_command(
  OUTPUT ${dashboard_assets_cc}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${dashboard_assets_cc} -DBASE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/dashboard/assets
          "-DFILES=${dashboard_asset_files}" -DNAMESPACE=erpo::client::dashboard::internal -DTABLE=kAssets -DCOUNT=kNumAssets
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${dashboard_asset_paths} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the dashboard's page"
  VERBATIM)

add_library(erpo_dashboard
  dashboard/api_json.cc dashboard/assets.cc dashboard/coordinator_client.cc dashboard/dashboard_command.cc
  dashboard/dashboard_server.cc dashboard/event_streams.cc dashboard/job_board.cc dashboard/job_follower.cc dashboard/job_map.cc
  dashboard/request_guard.cc dashboard/sse.cc dashboard/submission.cc ${dashboard_assets_cc})
add_library(erpo::dashboard ALIAS erpo_dashboard)
target_link_libraries(erpo_dashboard PUBLIC erpo::client erpo::client_service erpo::wire erpo::channel erpo::envs
                      erpo::base gRPC::grpc++ absl::status absl::statusor absl::strings absl::str_format absl::time
                      nlohmann_json::nlohmann_json
                      PRIVATE PkgConfig::HTTPLIB)

add_executable(erpo main.cc)
target_link_libraries(erpo PRIVATE erpo::client erpo::client_maps erpo::dashboard)
