"""The generated erpo.v1 modules, with a clear error when they are not on the path.

They are never checked in: the build (python/CMakeLists.txt, target erpo_python) writes them
to <build>/python/erpo/v1/, which erpo/__init__.py joins to this package (docs/PYTHON.md).
"""

try:
    from erpo.v1 import environment_pb2, jobs_pb2, jobs_pb2_grpc
except ImportError as error:
    raise ImportError(
        f"erpo's generated gRPC stubs (erpo/v1/*_pb2.py) cannot be imported ({error}): build the "
        "erpo_python target and put <build>/python before the source python/ on PYTHONPATH "
        "(docs/PYTHON.md)") from error

__all__ = ["environment_pb2", "jobs_pb2", "jobs_pb2_grpc"]
