# python/: the erpo Python client (pure Python, source tree) and its gRPC stubs, generated
# here into the build tree: <build>/python/erpo/v1/*_pb2.py and *_pb2_grpc.py. The package's
# __init__.py joins every erpo/ directory on sys.path, so
#   PYTHONPATH=<build>/python:<source>/python
# imports erpo with its stubs (docs/PYTHON.md). The stubs are never checked in.
find_program(ERPO_GRPC_PYTHON_PLUGIN grpc_python_plugin
             DOC "gRPC's protoc plugin for Python (Debian: protobuf-compiler-grpc)")
if(NOT ERPO_GRPC_PYTHON_PLUGIN)
  message(WARNING "grpc_python_plugin not found (Debian: protobuf-compiler-grpc): the Python stubs are not built")
  return()
endif()

set(proto_dir ${PROJECT_SOURCE_DIR}/proto)
set(python_protos)
set(python_stubs)
foreach(name environment jobs worker)
  list(APPEND python_protos ${proto_dir}/erpo/v1/${name}.proto)
  list(APPEND python_stubs ${CMAKE_CURRENT_BINARY_DIR}/erpo/v1/${name}_pb2.py
                           ${CMAKE_CURRENT_BINARY_DIR}/erpo/v1/${name}_pb2_grpc.py)
endforeach()

add_custom_command(
  OUTPUT ${python_stubs}
  COMMAND protobuf::protoc --python_out=${CMAKE_CURRENT_BINARY_DIR} --grpc_python_out=${CMAKE_CURRENT_BINARY_DIR}
          --plugin=protoc-gen-grpc_python=${ERPO_GRPC_PYTHON_PLUGIN} -I ${proto_dir} ${python_protos}
  DEPENDS ${python_protos}
  COMMENT "Generating the erpo.v1 Python stubs"
  VERBATIM)
add_custom_target(erpo_python ALL DEPENDS ${python_stubs})
