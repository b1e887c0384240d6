# envs: environments, compiled MDP tables, map text, shift metrics and the exact oracle.
# Abseil, Eigen and nlohmann-json (table files) only: no gRPC, no protobuf, no logging.

file(GLOB_RECURSE catalogue_files CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/catalogue
     ${CMAKE_CURRENT_SOURCE_DIR}/catalogue/*)
list(SORT catalogue_files)
set(catalogue_paths "")
foreach(f IN LISTS catalogue_files)
  list(APPEND catalogue_paths ${CMAKE_CURRENT_SOURCE_DIR}/catalogue/${f})
endforeach()
set(catalogue_cc ${CMAKE_CURRENT_BINARY_DIR}/catalogue_data.cc)
add_custom_command(
  OUTPUT ${catalogue_cc}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${catalogue_cc} -DBASE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/catalogue
          "-DFILES=${catalogue_files}" -DNAMESPACE=erpo::envs::internal -DTABLE=kCatalogueFiles -DCOUNT=kNumCatalogueFiles
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${catalogue_paths} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the environment catalogue"
  VERBATIM)

add_library(erpo_envs
  catalogue.cc
  environment.cc
  environment_loader.cc
  environment_spec.cc
  grid_map.cc
  gridworld_generator.cc
  oracle.cc
  policy_table.cc
  random_maps.cc
  shift_metrics.cc
  table_environment.cc
  tabular_mdp.cc
  taxi_map.cc
  ${catalogue_cc})
add_library(erpo::envs ALIAS erpo_envs)
target_include_directories(erpo_envs PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(erpo_envs PUBLIC erpo::base
  absl::status absl::statusor absl::strings absl::str_format absl::span absl::flat_hash_map
  PRIVATE nlohmann_json::nlohmann_json)
