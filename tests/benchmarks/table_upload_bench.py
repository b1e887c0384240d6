#!/usr/bin/env python3
"""Upload speed and submit-to-first-iteration of a 10^6-state table environment through a local
cluster (one coordinator, two workers, on this machine), three runs on fresh state directories.

  PYTHONPATH=build/python:python python3 tests/benchmarks/table_upload_bench.py [BUILD_DIR]

The table is gridworld/1000x1000 exported with `erpo envs --export npz` (172 MB); pi_old is the
uniform policy as a 32 MB array. docs/BENCHMARKS.md has the figures.
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

import erpo

BUILD = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.environ.get("ERPO_BUILD_DIR", "build"))


def run_once(k: int, table: str, policy: np.ndarray, scratch: str) -> None:
    state = tempfile.mkdtemp(prefix="state", dir=scratch)
    coordinator = subprocess.Popen(
        [f"{BUILD}/server/erpo-coordinator", "--listen", "127.0.0.1:0", "--state-dir", state],
        stdout=subprocess.PIPE, stderr=open(f"{state}/coordinator.log", "w"), text=True)
    address = re.search(r"listening on (\S+)", coordinator.stdout.readline()).group(1)
    workers = [subprocess.Popen([f"{BUILD}/worker/erpo-worker", "--coordinator", address, "--threads", "1"],
                                stderr=open(f"{state}/worker{i}.log", "w")) for i in range(2)]
    try:
        client = erpo.Client(address)
        size = os.path.getsize(table)
        t0 = time.monotonic()
        client.upload(table)
        t1 = time.monotonic()
        job = client.submit(env=table, base_policy=policy, params={"max_iterations": "2"}, evaluate=False)
        t2 = time.monotonic()
        next(iter(job.watch(progress=False)))
        t3 = time.monotonic()
        print(f"run {k}: {size / 1e6:.0f} MB uploaded in {t1 - t0:.2f} s ({size / 1e6 / (t1 - t0):.0f} MB/s); "
              f"submit (upload found stored) {t2 - t1:.2f} s; submit to first iteration {t3 - t1:.2f} s",
              flush=True)
        job.wait()
    finally:
        for w in workers:
            w.terminate()
        coordinator.terminate()
        coordinator.wait(60)
        for w in workers:
            w.wait(60)


def main() -> None:
    scratch = tempfile.mkdtemp(prefix="erpo-upload-bench")
    try:
        table = f"{scratch}/gridworld-1000x1000.npz"
        subprocess.run([f"{BUILD}/client/erpo", "envs", "--show", "gridworld/1000x1000", "--export", "npz",
                        "--out", table], check=True)
        states = 1_000_000
        policy = np.full((states, 4), 0.25)
        for k in range(3):
            run_once(k, table, policy, scratch)
    finally:
        shutil.rmtree(scratch)


if __name__ == "__main__":
    main()
