"""The netns tests' helpers (conftest.py has the fixtures): NetnsBed drives deploy/netns for one
prefix; Cluster starts this build's coordinator in host `coord`, workers in `w1`-`w3` and CLI
calls in `client`, reads the processes' /metrics inside their hosts and stops everything at the
end; Job is one job spec as `erpo submit` and `erpo run` both take it.

Binaries: $ERPO_COORDINATOR_BIN, $ERPO_WORKER_BIN, $ERPO_CLI_BIN (tests/netns/CMakeLists.txt
passes this build's), else $ERPO_BUILD_DIR (default <repo>/build)/{server,worker,client}/....
"""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NETNS = REPO / "deploy" / "netns"
BUILD_DIR = Path(os.environ.get("ERPO_BUILD_DIR") or REPO / "build")
LISTENING = "erpo-coordinator listening on "
COORDINATOR_PORT = 7431
COORDINATOR_METRICS = 9431  # in the coordinator's namespace: a fixed port never clashes
WORKER_METRICS = 9432

# The tests say where the coordinator is; the caller's settings must not leak in.
for variable in ("ERPO_COORDINATOR", "ERPO_TOKEN_FILE", "ERPO_TLS_CA", "ERPO_TLS_CERT", "ERPO_TLS_KEY"):
    os.environ.pop(variable, None)


def binary(variable: str, relative: str) -> Path:
    path = Path(os.environ.get(variable) or BUILD_DIR / relative)
    if not os.access(path, os.X_OK):
        pytest.fail(f"{path} is missing: build erpo first, or set {variable} / ERPO_BUILD_DIR")
    return path


def _die_with_the_test():
    """Children get SIGKILL if pytest itself dies (it survives exec, through ip netns exec)."""
    import ctypes

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def wait_for(condition, timeout: float, what, interval: float = 0.05):
    """Polls `condition` until it returns something true, which is returned; fails naming
    `what` (a string, or a function giving one) after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what() if callable(what) else what}")
        time.sleep(interval)


class NetnsBed:
    """deploy/netns for one prefix."""

    def __init__(self, prefix: str):
        self.prefix = prefix

    def netns(self, *args: str, **kwargs) -> subprocess.CompletedProcess:
        return subprocess.run([NETNS, "--prefix", self.prefix, *args], check=True, capture_output=True,
                              text=True, **kwargs)

    def address(self, host: str) -> str:
        return self.netns("addr", host).stdout.strip()

    def argv(self, host: str, *command) -> list:
        """`command` in `host`: deploy/netns exec execs `ip netns exec`, which execs `command`,
        so a Popen of this has the command's own pid (signals reach it directly)."""
        return [str(NETNS), "--prefix", self.prefix, "exec", host, *map(str, command)]

    def run(self, host: str, *command, timeout: float = 60, check: bool = False) -> subprocess.CompletedProcess:
        return subprocess.run(self.argv(host, *command), capture_output=True, text=True, timeout=timeout,
                              check=check, stdin=subprocess.DEVNULL)

    def cut(self, host: str) -> None:
        self.netns("cut", host)

    def restore(self, host: str) -> None:
        self.netns("restore", host)

    def namespaces(self) -> list:
        listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        return [line.split()[0] for line in listed.splitlines() if line.startswith(self.prefix + "-")]


def parse_metrics(text: str) -> dict:
    """Prometheus text: {'name' or 'name{labels}': value}."""
    values = {}
    for line in text.splitlines():
        if line and not line.startswith("#"):
            name, _, value = line.rpartition(" ")
            values[name] = float(value)
    return values


# Fetched with /usr/bin/python3 inside the host's namespace (pytest lives in the root one).
_FETCH = "import sys, urllib.request; sys.stdout.write(urllib.request.urlopen(sys.argv[1], timeout=5).read().decode())"


class Cluster:
    """This test's coordinator, workers and CLI calls on the test bed. Everything it starts is
    stopped at the end of the test, every link restored first."""

    def __init__(self, bed: NetnsBed, directory: Path):
        self.bed = bed
        self.directory = directory
        self.coordinator_address = f"{bed.address('coord')}:{COORDINATOR_PORT}"
        self.processes = []
        self.coordinator = None
        self.workers = {}
        self.cli_binary = binary("ERPO_CLI_BIN", "client/erpo")

    def _start(self, host: str, argv, log: Path, stdout=None) -> subprocess.Popen:
        with open(log, "ab") as err:
            process = subprocess.Popen(self.bed.argv(host, *argv), stdin=subprocess.DEVNULL,
                                       stdout=stdout or err, stderr=err, preexec_fn=_die_with_the_test)
        self.processes.append(process)
        return process

    def start_coordinator(self, *flags: str) -> subprocess.Popen:
        """In `coord`, on a fixed address (a restart keeps it), leasing every iteration."""
        out = self.directory / "coordinator.out"
        out.write_text("")
        with open(out, "wb") as stdout:
            process = self._start("coord", [binary("ERPO_COORDINATOR_BIN", "server/erpo-coordinator"),
                                            "--listen", self.coordinator_address,
                                            "--state-dir", self.directory / "state",
                                            "--local-sampling-steps", "0",
                                            "--metrics-listen", f"0.0.0.0:{COORDINATOR_METRICS}", *flags],
                                  self.directory / "coordinator.log", stdout)
        wait_for(lambda: LISTENING in out.read_text() or process.poll() is not None, 20, "the coordinator to listen")
        if process.poll() is not None:
            pytest.fail("the coordinator did not start:\n" + (self.directory / "coordinator.log").read_text())
        self.coordinator = process
        return process

    def start_worker(self, host: str, *flags: str) -> subprocess.Popen:
        process = self._start(host, [binary("ERPO_WORKER_BIN", "worker/erpo-worker"),
                                     "--coordinator", self.coordinator_address, "--threads", "1",
                                     "--name", host, "--metrics-listen", f"127.0.0.1:{WORKER_METRICS}",
                                     *flags], self.directory / f"{host}.log")
        self.workers[host] = process
        return process

    def start_workers(self, *flags: str) -> None:
        for host in ("w1", "w2", "w3"):
            self.start_worker(host, *flags)
        self.wait_for_metric("erpo_workers_connected", lambda v: v == 3, 20)

    def kill(self, process: subprocess.Popen, sig=signal.SIGKILL) -> None:
        process.send_signal(sig)
        process.wait(timeout=20)
        self.processes.remove(process)

    # --- the client, in the `client` host
    def cli_argv(self, *args) -> list:
        return self.bed.argv("client", self.cli_binary, "--coordinator", self.coordinator_address, *args)

    def cli(self, *args, timeout: float = 60) -> subprocess.CompletedProcess:
        done = subprocess.run(self.cli_argv(*args), capture_output=True, text=True, timeout=timeout,
                              stdin=subprocess.DEVNULL)
        if done.returncode != 0:
            pytest.fail(f"erpo {' '.join(map(str, args))}: exit {done.returncode}\n{done.stdout}\n{done.stderr}")
        return done

    def start_cli(self, name: str, *args) -> subprocess.Popen:
        """A long-running CLI call (erpo watch): stdout to NAME.out, stderr to NAME.err."""
        with open(self.directory / f"{name}.out", "wb") as out:
            return self._start("client", [self.cli_binary, "--coordinator", self.coordinator_address, *args],
                               self.directory / f"{name}.err", out)

    def submit(self, job: "Job") -> str:
        out = self.cli("submit", *job.flags(), "--output", "json").stdout
        return json.loads(out.strip().splitlines()[-1])["job_id"]

    def status(self, job_id: str) -> dict:
        return json.loads(self.cli("status", job_id, "--output", "json").stdout)

    def wait_for_iterations(self, job_id: str, iterations: int, timeout: float) -> dict:
        return wait_for(lambda: (s := self.status(job_id))["iteration"] >= iterations and s, timeout,
                        f"job {job_id} to commit {iterations} iterations")

    def wait_until_ended(self, job_id: str, timeout: float) -> dict:
        return wait_for(lambda: (s := self.status(job_id))["state"] in ("done", "failed", "cancelled") and s,
                        timeout, f"job {job_id} to end", interval=0.1)

    def records(self, job_id: str) -> list:
        """Every committed iteration's record, replayed by a new `erpo watch` (JSON lines)."""
        lines = self.cli("watch", job_id, "--output", "json", "--reconnect", "0").stdout.splitlines()
        return [json.loads(line) for line in lines]

    def policy(self, job_id: str, path: Path) -> bytes:
        self.cli("policy", "get", job_id, "--format", "npy", "-o", path)
        return path.read_bytes()

    # --- metrics, read inside the process's own host (works while its link is cut)
    def metrics(self, host: str = "coord") -> dict:
        port = COORDINATOR_METRICS if host == "coord" else WORKER_METRICS
        fetched = self.bed.run(host, "/usr/bin/python3", "-c", _FETCH, f"http://127.0.0.1:{port}/metrics", timeout=20)
        if fetched.returncode != 0:
            pytest.fail(f"metrics of {host}: {fetched.stderr}")
        return parse_metrics(fetched.stdout)

    def wait_for_metric(self, name: str, good, timeout: float, host: str = "coord") -> float:
        value = None

        def check():
            nonlocal value
            value = self.metrics(host).get(name, 0.0)
            return good(value)

        wait_for(check, timeout, lambda: f"{name} on {host} (last {value})", interval=0.1)
        return value

    def stop(self) -> None:
        for host in ("coord", "w1", "w2", "w3", "client"):
            subprocess.run([NETNS, "--prefix", self.bed.prefix, "restore", host], check=False)
        for process in self.processes:  # SIGCONT first: a stopped process would keep a SIGTERM pending
            if process.poll() is None:
                process.send_signal(signal.SIGCONT)
                process.terminate()  # workers drain, the coordinator keeps its jobs
        for process in self.processes:
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self.processes.clear()


class Job:
    """One job spec, as `erpo submit` and `erpo run` both take it."""

    def __init__(self, env: str, base: str, seed: int, **params):
        self.env, self.base, self.seed, self.params = env, base, seed, params

    def flags(self) -> list:
        sets = [f for k, v in self.params.items() for f in ("--set", f"{k}={v}")]
        return ["--env", self.env, "--base", self.base, "--seed", str(self.seed), *sets]

    def start_run(self, cluster: "Cluster") -> None:
        """`erpo run` of the same spec in this (root) namespace, offline, in the background
        while the cluster works (stopped with the cluster's processes): its policy goes to
        run.npy in the cluster's directory."""
        directory = cluster.directory
        self.policy_file = directory / "run.npy"
        self._run_out = directory / "run.out"
        with open(self._run_out, "wb") as out, open(directory / "run.err", "wb") as err:
            self._run = subprocess.Popen([binary("ERPO_CLI_BIN", "client/erpo"), "run", *self.flags(),
                                          "--policy-out", self.policy_file, "--output", "json"],
                                         stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                                         preexec_fn=_die_with_the_test)
        cluster.processes.append(self._run)

    def run_summary(self) -> dict:
        """Waits for `erpo run` and returns its summary line."""
        assert self._run.wait(timeout=120) == 0, (self._run_out.parent / "run.err").read_text()
        return json.loads(self._run_out.read_text().splitlines()[-1])
