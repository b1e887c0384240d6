#!/usr/bin/env python3
"""How erpo's costs grow with the map: generated GridWorlds of about 10^2 to 10^7 states, each
adapted by a default job in process (`erpo run --threads 2`) and through a local cluster (one
coordinator, two one-thread workers: the same two cores), docs/BENCHMARKS.md "Cost growth".

  tests/benchmarks/cost_growth.py [--build DIR] [--sides 10,32,100,316,1000] [--iterations N]
                                  [--repeats R] [--quick] [--crossover]

For each size: setup (process start to the first iteration, in process; submit to the first
iteration, through the service), seconds per iteration and per million env steps (the
iterations' own wall time), how many iterations the coordinator sampled itself (its cost
model) and the service's time with every iteration leased (--local-sampling-steps 0), the
share of the in-process wall time the exact evaluation adds (the same run with --no-eval beside
it) and its own CPU time against that wall time (erpo run's evaluation_cpu_seconds), the peak memory (VmHWM) of each process, and the time `erpo policy get` takes. Medians of --repeats runs. Prints a Markdown table; --quick (two small
sizes, few iterations) is the short form tests/run runs.
"""
import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import urllib.request
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def spec_text(side: int, variant: str) -> str:
    """A random GridWorld spec as the catalogue's gridworld/1000x1000 (10% walls, 20% more after
    the shift), with starts and goals scaled down on small maps and the step cap held at 16000
    on the largest."""
    cells = side * side
    return "\n".join([
        "family: gridworld",
        f"description: {side}x{side} cost-growth map",
        f"width: {side}", f"height: {side}",
        "obstacle_density: 0.1", "shift_density: 0.2",
        f"starts: {max(1, min(200, cells // 50))}", f"goals: {max(1, min(10, cells // 1000))}",
        "seed: 2024", f"variant: {variant}",
        # The generated cap (20 x the side) times the goal reward (the cap) must stay within the
        # exact return sums' 2^30: on 3162 x 3162 it would be 4e9.
        *(["max_steps: 16000"] if side > 2000 else []), ""])


def peak_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def timed_with_peak(argv):
    """Runs argv, sampling its VmHWM until it exits: (wall, peak MB, stdout, stderr, code)."""
    start = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    peak = 0.0
    out_chunks, err_chunks = [], []

    def reader(stream, sink):
        sink.append(stream.read())
    # VmHWM only grows, so the last reading before the exit is the peak.
    threads = [threading.Thread(target=reader, args=(proc.stdout, out_chunks)),
               threading.Thread(target=reader, args=(proc.stderr, err_chunks))]
    for t in threads:
        t.start()
    while proc.poll() is None:
        value = peak_mb(proc.pid)
        if value == value:
            peak = max(peak, value)
        time.sleep(0.02)
    for t in threads:
        t.join()
    return time.monotonic() - start, peak, "".join(out_chunks), "".join(err_chunks), proc.returncode


def last_json(out: str, kind=None):
    found = None
    for line in out.splitlines():
        line = line.strip()
        if not line.startswith("{"):
            continue
        j = json.loads(line)
        if kind is None or j.get("type") == kind:
            found = j
    return found


class Cluster:
    def __init__(self, build: str, scratch: str, flags=(), workers=2):
        self.state = tempfile.mkdtemp(prefix="state", dir=scratch)
        self.coordinator = subprocess.Popen(
            [f"{build}/server/erpo-coordinator", "--listen", "127.0.0.1:0", "--state-dir", self.state, *flags],
            stdout=subprocess.PIPE, stderr=open(f"{self.state}/coordinator.log", "w"), text=True)
        self.address = re.search(r"listening on (\S+)", self.coordinator.stdout.readline()).group(1)
        self.workers = [subprocess.Popen([f"{build}/worker/erpo-worker", "--coordinator", self.address,
                                          "--threads", "1"], stderr=open(f"{self.state}/worker{i}.log", "w"))
                        for i in range(workers)]
        time.sleep(0.3)

    def metric(self, name):
        """A counter from the coordinator's --metrics-listen endpoint."""
        log = open(f"{self.state}/coordinator.log").read()
        url = re.search(r"metrics at (http://\S+/metrics)", log).group(1)
        text = urllib.request.urlopen(url, timeout=10).read().decode()
        return float(re.search(rf"^{name} (\S+)$", text, re.M).group(1))

    def peaks(self):
        return peak_mb(self.coordinator.pid), max(peak_mb(w.pid) for w in self.workers)

    def stop(self):
        for p in [*self.workers, self.coordinator]:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in [*self.workers, self.coordinator]:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def level_files(scratch, side):
    if side in (100, 1000):
        env, base = f"gridworld/{side}x{side}", f"gridworld/{side}x{side}-base"
    else:
        env, base = f"{scratch}/grid{side}.env", f"{scratch}/grid{side}-base.env"
        with open(env, "w") as f:
            f.write(spec_text(side, "shifted"))
        with open(base, "w") as f:
            f.write(spec_text(side, "base"))
    return env, base


def crossover(build, scratch, side, iterations):
    """Seconds per iteration through the service with every iteration leased to two workers
    (--local-sampling-steps 0) and with every iteration sampled by the coordinator (10^9, and no
    worker connected, so its cost model does not lease), and the steps an iteration takes: what
    LeasingCostsLess is fitted to."""
    env, base = level_files(scratch, side)
    row = {"side": side}
    for label, steps in (("leased", "0"), ("here", "1000000000")):
        cluster = Cluster(build, scratch, ("--local-sampling-steps", steps, "--metrics-listen", "127.0.0.1:0"),
                          workers=2 if label == "leased" else 0)
        try:
            proc = subprocess.run([f"{build}/client/erpo", "--coordinator", cluster.address, "submit", "--env", env,
                                   "--base", base, "--set", f"max_iterations={iterations}", "--no-eval", "--wait",
                                   "--output", "json"], capture_output=True, text=True)
            done = last_json(proc.stdout)
            row[label] = done["wall_seconds"] / done["iteration"]
            row["steps"] = done["env_steps"] / done["iteration"]
            # The comparison means nothing unless each run sampled where it was meant to.
            here = cluster.metric("erpo_iterations_sampled_here_total")
            if here != (done["iteration"] if label == "here" else 0):
                raise SystemExit(f"{side}x{side}: {here:.0f} of {done['iteration']} iterations sampled by the "
                                 f"coordinator with --local-sampling-steps {steps}")
        finally:
            cluster.stop()
    return row


def measure(build, scratch, side, iterations):
    erpo = f"{build}/client/erpo"
    env, base = level_files(scratch, side)
    job = ["--env", env, "--base", base, "--set", f"max_iterations={iterations}"]
    row = {"side": side}

    wall, peak, out, err, code = timed_with_peak([erpo, "run", *job, "--threads", "2", "--output", "json"])
    summary = last_json(out, "summary")
    if summary is None or code not in (0, 5):
        raise SystemExit(f"erpo run on {side}x{side} failed ({code}): {err.strip()[-500:]}")
    row["states"] = side * side
    row["iterations"] = summary["iterations"]
    row["steps"] = summary["env_steps"]
    row["run_setup"] = wall - summary["wall_seconds"]
    row["run_iter"] = summary["wall_seconds"] / summary["iterations"]
    row["run_per_m"] = summary["wall_seconds"] / summary["env_steps"] * 1e6
    row["run_peak"] = peak
    _, _, out, _, code = timed_with_peak([erpo, "run", *job, "--threads", "2", "--output", "json", "--no-eval"])
    plain = last_json(out, "summary")
    row["eval_share"] = max(0.0, 1.0 - plain["wall_seconds"] / summary["wall_seconds"])
    # The evaluations' own CPU time against the run's wall time: what they could add at most,
    # measured in one run rather than as the difference of two.
    row["eval_cpu"] = summary["evaluation_cpu_seconds"] / summary["wall_seconds"]

    cluster = Cluster(build, scratch, ("--metrics-listen", "127.0.0.1:0"))
    try:
        start = time.monotonic()
        proc = subprocess.run([erpo, "--coordinator", cluster.address, "submit", *job, "--wait", "--output", "json"],
                              capture_output=True, text=True)
        total = time.monotonic() - start
        done = last_json(proc.stdout)
        if done is None or proc.returncode not in (0, 5) or done.get("iteration") != row["iterations"]:
            raise SystemExit(f"erpo submit on {side}x{side} failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
        row["svc_setup"] = total - done["wall_seconds"]
        row["svc_iter"] = done["wall_seconds"] / done["iteration"]
        row["svc_per_m"] = done["wall_seconds"] / done["env_steps"] * 1e6
        start = time.monotonic()
        got = subprocess.run([erpo, "--coordinator", cluster.address, "policy", "get", done["job_id"],
                              "-o", f"{scratch}/policy.npy"], capture_output=True, text=True)
        row["fetch"] = time.monotonic() - start
        if got.returncode != 0:
            raise SystemExit(f"erpo policy get failed: {got.stderr.strip()}")
        row["coord_peak"], row["worker_peak"] = cluster.peaks()
        row["here"] = f"{cluster.metric('erpo_iterations_sampled_here_total'):.0f}"
    finally:
        cluster.stop()
    # The same job with every iteration leased (--local-sampling-steps 0): what distributing
    # the policy to the workers costs, wherever the cost model samples the default run.
    cluster = Cluster(build, scratch, ("--local-sampling-steps", "0"))
    try:
        proc = subprocess.run([erpo, "--coordinator", cluster.address, "submit", *job, "--wait", "--output", "json"],
                              capture_output=True, text=True)
        done = last_json(proc.stdout)
        if done is None or proc.returncode not in (0, 5) or done.get("iteration") != row["iterations"]:
            raise SystemExit(f"leased erpo submit on {side}x{side} failed ({proc.returncode}): "
                             f"{proc.stderr.strip()[-500:]}")
        row["leased_iter"] = done["wall_seconds"] / done["iteration"]
    finally:
        cluster.stop()
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=os.environ.get("ERPO_BUILD_DIR", f"{ROOT}/build"))
    parser.add_argument("--sides", default="10,32,100,316,1000")
    parser.add_argument("--iterations", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="sides 10 and 32, 20 iterations, one run")
    parser.add_argument("--crossover", action="store_true",
                        help="instead: the service's s / iteration leasing every iteration against sampling them all "
                             "in the coordinator")
    args = parser.parse_args()
    if args.crossover:
        print("| states | env steps / iteration | s / iteration, leased | s / iteration, coordinator | coordinator / leased |")
        print("|---|---|---|---|---|")
        with tempfile.TemporaryDirectory() as scratch:
            for side in [int(s) for s in args.sides.split(",")]:
                runs = [crossover(args.build, scratch, side, args.iterations) for _ in range(args.repeats)]
                leased = statistics.median(r["leased"] for r in runs)
                here = statistics.median(r["here"] for r in runs)
                ratio = statistics.median(r["here"] / r["leased"] for r in runs)
                print(f"| {side * side:.0e} | {runs[0]['steps']:.0f} | {leased:.2e} | {here:.2e} | {ratio:.2f} |")
        return
    if args.quick:
        args.sides, args.iterations, args.repeats = "10,32", 20, 1
    sides = [int(s) for s in args.sides.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for side in sides:
            runs = [measure(args.build, scratch, side, args.iterations) for _ in range(args.repeats)]
            row = {k: (statistics.median(r[k] for r in runs) if isinstance(runs[0][k], float) else runs[0][k])
                   for k in runs[0]}
            row["ratio"] = statistics.median(r["svc_iter"] / r["run_iter"] for r in runs)
            row["leased_ratio"] = statistics.median(r["leased_iter"] / r["run_iter"] for r in runs)
            rows.append(row)
            print(f"cost_growth: {side}x{side} done", file=sys.stderr)
    print("| states | iterations | env steps | setup, run / service (s) | s / iteration, run / service | "
          "service / run | sampled by the coordinator | all leased / run | s / 10^6 steps, run / service | "
          "evaluation adds (run) | evaluation CPU / wall (run) | peak MB: run / coordinator / worker | "
          "policy get (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['states']:.0e} | {r['iterations']} | {r['steps']} | {r['run_setup']:.2f} / {r['svc_setup']:.2f} | "
              f"{r['run_iter']:.2e} / {r['svc_iter']:.2e} | {r['ratio']:.2f} | {r['here']} | {r['leased_ratio']:.2f} | "
              f"{r['run_per_m']:.3f} / {r['svc_per_m']:.3f} | {100 * r['eval_share']:.0f}% | "
              f"{100 * r['eval_cpu']:.1f}% | "
              f"{r['run_peak']:.0f} / {r['coord_peak']:.0f} / {r['worker_peak']:.0f} | {r['fetch']:.2f} |")


if __name__ == "__main__":
    main()
