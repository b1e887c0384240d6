# proto: the wire protocol (package erpo.v1), compiled into one generated library.
set(proto_files ${CMAKE_CURRENT_SOURCE_DIR}/erpo/v1/environment.proto
                ${CMAKE_CURRENT_SOURCE_DIR}/erpo/v1/jobs.proto
                ${CMAKE_CURRENT_SOURCE_DIR}/erpo/v1/worker.proto)
add_library(erpo_proto ${proto_files})
add_library(erpo::proto ALIAS erpo_proto)
target_link_libraries(erpo_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(erpo_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
# Generated code is not ours to keep warning-clean.
target_compile_options(erpo_proto PRIVATE -w)
protobuf_generate(TARGET erpo_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET erpo_proto LANGUAGE grpc GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})

# Domain <-> wire conversions, shared by the coordinator, the worker and the CLI.
add_library(erpo_wire wire.cc)
add_library(erpo::wire ALIAS erpo_wire)
target_link_libraries(erpo_wire PUBLIC erpo::proto erpo::rollout erpo::envs erpo::base absl::statusor absl::strings)
target_include_directories(erpo_wire PUBLIC ${PROJECT_SOURCE_DIR})

# How clients and workers reach a coordinator (TLS, bearer tokens).
add_library(erpo_channel channel.cc)
add_library(erpo::channel ALIAS erpo_channel)
target_link_libraries(erpo_channel PUBLIC gRPC::grpc++ absl::statusor absl::strings)
target_include_directories(erpo_channel PUBLIC ${PROJECT_SOURCE_DIR})
