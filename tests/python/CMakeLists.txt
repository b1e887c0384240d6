# The Python client's tests (pytest) against a real local cluster: the conftest starts this
# build's erpo-coordinator and two erpo-workers ($ERPO_BUILD_DIR). A Python without grpcio or
# numpy skips the test (exit 77) with the reason.
# Debian's python3-grpcio and friends live in /usr/bin/python3's dist-packages, so that
# interpreter comes first (a pyenv or venv python3 earlier on PATH would lack them).
find_program(ERPO_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(ERPO_PYTHON3 python3 DOC "Python 3 with python3-grpcio, python3-protobuf, python3-numpy, python3-pytest")
if(NOT ERPO_PYTHON3)
  message(WARNING "python3 not found: python_client_test is not registered")
  return()
endif()

add_test(NAME python_client_test
         COMMAND ${ERPO_PYTHON3} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(python_client_test PROPERTIES
  ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python:${PROJECT_SOURCE_DIR}/python;ERPO_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
  SKIP_RETURN_CODE 77
  LABELS integration
  TIMEOUT 300)
