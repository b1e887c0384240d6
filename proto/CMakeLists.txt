# proto: the wire protocol (package erpo.v1), compiled into one generated library.
set(proto_files ${CMAKE_CURRENT_SOURCE_DIR}/erpo/v1/environment.proto)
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
