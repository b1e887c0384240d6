"""A real local cluster for the Python client's tests: this build's erpo-coordinator on an
ephemeral loopback port with a temporary state directory, and two erpo-workers.

Binaries come from $ERPO_BUILD_DIR (default <repo>/build): server/erpo-coordinator,
worker/erpo-worker, client/erpo. The erpo package and its generated stubs must be importable
(tests/python/CMakeLists.txt sets PYTHONPATH; docs/PYTHON.md).
"""

import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest


def pytest_sessionstart(session):
    try:
        import grpc  # noqa: F401
        import numpy  # noqa: F401
    except ImportError as missing:
        # ctest reads 77 as "skipped" (tests/python/CMakeLists.txt: SKIP_RETURN_CODE).
        pytest.exit(f"python_client_test skipped: {missing} (Debian: apt-get install python3-grpcio "
                    f"python3-protobuf python3-numpy)", returncode=77)


# The tests say where the coordinator is and how to reach it; the caller's settings must not leak in.
for variable in ("ERPO_COORDINATOR", "ERPO_TOKEN_FILE", "ERPO_TLS_CA", "ERPO_TLS_CERT", "ERPO_TLS_KEY"):
    os.environ.pop(variable, None)

REPO = Path(__file__).resolve().parents[2]
BUILD_DIR = Path(os.environ.get("ERPO_BUILD_DIR") or REPO / "build")
LISTENING = "erpo-coordinator listening on "


def binary(relative: str) -> Path:
    path = BUILD_DIR / relative
    if not os.access(path, os.X_OK):
        pytest.fail(f"{path} is missing: build erpo first, or set ERPO_BUILD_DIR")
    return path


@dataclass
class Cluster:
    address: str
    cli: Path
    directory: Path


class Launcher:
    """Starts this build's coordinators and workers, and stops what is left of them at the end,
    the latest first (workers drain while their coordinator is up)."""

    def __init__(self):
        self.processes = []

    def coordinator(self, directory: Path, *flags: str, listen: str = "127.0.0.1:0"):
        """A coordinator on `directory`, and its address from its first line of stdout."""
        directory.mkdir(parents=True, exist_ok=True)
        out = directory / "coordinator.out"
        with open(out, "wb") as stdout, open(directory / "coordinator.log", "ab") as stderr:
            process = self._start([binary("server/erpo-coordinator"), "--listen", listen,
                                   "--state-dir", directory / "state", *flags], stdout, stderr)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and process.poll() is None:
            for line in out.read_text(errors="replace").splitlines():
                if line.startswith(LISTENING):
                    return process, line[len(LISTENING):].strip()
            time.sleep(0.02)
        self.stop([process])
        pytest.fail("the coordinator did not start:\n" + (directory / "coordinator.log").read_text(errors="replace"))

    def worker(self, address: str, directory: Path, name: str, *flags: str):
        with open(directory / f"{name}.log", "ab") as log:
            return self._start([binary("worker/erpo-worker"), "--coordinator", address, "--threads", "1",
                                "--name", name, *flags], subprocess.DEVNULL, log)

    def _start(self, argv, stdout, stderr) -> subprocess.Popen:
        process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr)
        self.processes.append(process)
        return process

    def kill(self, process: subprocess.Popen) -> None:
        """SIGKILL, as a crash: nothing is drained or flushed."""
        process.kill()
        process.wait()
        self.processes.remove(process)

    def stop(self, processes=None) -> None:
        """SIGTERM (a worker drains, a coordinator keeps its jobs for its next start), then
        SIGKILL whatever is still there after 5 s."""
        processes = list(reversed(self.processes)) if processes is None else processes
        for process in processes:
            if process.poll() is None:
                process.terminate()
        for process in processes:
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
            self.processes.remove(process)


def wait_until_up(address: str) -> None:
    import erpo  # here, not at the top: without grpc, pytest_sessionstart skips the run first

    with erpo.Client(address) as client:
        deadline = time.monotonic() + 10
        while True:
            try:
                client.jobs()
                return
            except erpo.ErpoError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)


@pytest.fixture(scope="session")
def cluster(tmp_path_factory):
    directory = tmp_path_factory.mktemp("cluster")
    processes = Launcher()
    try:
        _, address = processes.coordinator(directory)
        for i in (1, 2):
            processes.worker(address, directory, f"pytest-{i}")
        wait_until_up(address)
        yield Cluster(address, binary("client/erpo"), directory)
    finally:
        processes.stop()


@pytest.fixture
def launcher():
    """Processes of a test's own (a coordinator with security flags, one to restart)."""
    processes = Launcher()
    yield processes
    processes.stop()


@pytest.fixture(scope="session")
def client(cluster):
    import erpo

    with erpo.Client(cluster.address) as c:
        yield c
