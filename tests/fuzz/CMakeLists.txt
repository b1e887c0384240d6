# Fuzz targets (docs/RELIABILITY.md "Fuzzing"): one LLVMFuzzerTestOneInput per input parser.
#   Normal build (GCC): each target links replay_main.cc and runs as a plain test over its seed
#   corpus and a few thousand pseudo-random mutations of it.
#   -DERPO_FUZZ=ON (clang, what tests/fuzz/run configures): each links libFuzzer instead; the
#   run script compiles everything with -fsanitize=fuzzer-no-link,address,undefined.
option(ERPO_FUZZ "Build the fuzz targets with libFuzzer (needs clang)" OFF)

# Text-format seeds (*.txtpb) of the protobuf targets, encoded to binary in the build tree.
function(erpo_encode_seeds target proto message out_var)
  file(GLOB texts CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target}/*.txtpb)
  set(outputs "")
  foreach(text IN LISTS texts)
    get_filename_component(stem ${text} NAME_WE)
    set(out ${CMAKE_CURRENT_BINARY_DIR}/seeds/${target}/${stem}.bin)
    add_custom_command(
      OUTPUT ${out}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/seeds/${target}
      COMMAND ${CMAKE_COMMAND} -DPROTOC=$<TARGET_FILE:protobuf::protoc>
              -DPROTO_DIR=${PROJECT_SOURCE_DIR}/proto -DPROTO=${proto} -DMESSAGE=${message}
              -DINPUT=${text} -DOUTPUT=${out} -P ${CMAKE_CURRENT_SOURCE_DIR}/encode_seed.cmake
      DEPENDS ${text} ${PROJECT_SOURCE_DIR}/proto/${proto} ${CMAKE_CURRENT_SOURCE_DIR}/encode_seed.cmake
      VERBATIM)
    list(APPEND outputs ${out})
  endforeach()
  add_custom_target(${target}_seeds DEPENDS ${outputs})
  set(${out_var} ${target}_seeds PARENT_SCOPE)
endfunction()

erpo_encode_seeds(job_spec erpo/v1/jobs.proto erpo.v1.SubmitJobRequest job_spec_seeds)
erpo_encode_seeds(worker_message erpo/v1/worker.proto erpo.v1.WorkerMessage worker_message_seeds)

set(corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
set(seeds ${CMAKE_CURRENT_BINARY_DIR}/seeds)
# target: libraries; seed directories (the run script passes the same ones).
set(map_libs erpo::envs)
set(map_dirs ${corpus}/map ${PROJECT_SOURCE_DIR}/envs/catalogue)
set(job_spec_libs erpo::coordinator_rpc erpo::jobs erpo::wire erpo::envs)
set(job_spec_dirs ${corpus}/job_spec ${seeds}/job_spec)
set(worker_message_libs erpo::jobs erpo::wire erpo::envs)
set(worker_message_dirs ${corpus}/worker_message ${seeds}/worker_message)
# The policy file parsers alone, not erpo::client: the rest of the client does not compile
# with clang (absl::StrFormat with a runtime format in envs_command.cc), and the fuzz tree
# would otherwise build every baseline for one parser.
set(policy_file_sources ${PROJECT_SOURCE_DIR}/client/policy_files.cc)
set(policy_file_libs erpo::envs absl::strings absl::str_format nlohmann_json::nlohmann_json)
set(policy_file_dirs ${corpus}/policy_file)
set(table_libs erpo::envs)
set(table_dirs ${corpus}/table)

# Mutations per target in tests/run: under a second each (most mutants fail to parse early).
set(replay_mutations 50000)

foreach(target map job_spec worker_message policy_file table)
  if(ERPO_FUZZ)
    set(exe ${target}_fuzzer)
    add_executable(${exe} ${target}_fuzzer.cc ${${target}_sources})
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
  else()
    set(exe ${target}_replay)
    add_executable(${exe} ${target}_fuzzer.cc replay_main.cc ${${target}_sources})
    add_test(NAME FuzzReplay.${target}
             COMMAND ${exe} --mutations ${replay_mutations} ${${target}_dirs})
  endif()
  target_link_libraries(${exe} PRIVATE ${${target}_libs})
  if(TARGET ${target}_seeds)
    add_dependencies(${exe} ${target}_seeds)
  endif()
endforeach()
