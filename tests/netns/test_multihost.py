"""erpo across hosts (deploy/netns; conftest.py, netns_cluster.py): the coordinator in host `coord`, workers in
`w1`-`w3`, the CLI in `client`, real TCP over a bridge. DESIGN.md's contracts under real
network faults: a job's policy is `erpo run`'s bit for bit whatever the links do, nothing
committed is lost, and no process needs a restart.

Jobs are small FrozenLake ones leased to the workers (--local-sampling-steps 0, five shards an
iteration); where a fault must land mid-job the workers hold each result 5 ms (--slow 5), so
a job's length is set by its iterations rather than by how busy the machine is.
"""

import json
import re
import signal
import time

from netns_cluster import Job, wait_for

FROZENLAKE = dict(env="frozenlake/level3", base="frozenlake/base")
SHARDS = dict(shard_size=10, patience=10000)  # 5 shards of the default batch of 50; all iterations run
LEASE_TIMEOUT = 2.0  # seconds, for the partition tests


def iteration_lines(path) -> list:
    """The iteration records `erpo watch --output json` printed to `path` so far (whole lines)."""
    lines = path.read_text().splitlines(keepends=True)
    return [json.loads(line) for line in lines if line.endswith("\n") and '"type":"iteration"' in line]


def assert_complete(records: list, iterations: int, what: str) -> None:
    numbers = [r["iteration"] for r in records if r.get("type") == "iteration"]
    assert numbers == list(range(iterations)), f"{what}: iterations not 0..{iterations - 1} once each, in order"


def assert_still_there(before: list, final: list, what: str) -> None:
    """Every record seen before a fault is in the final replay, unchanged."""
    by_iteration = {r["iteration"]: r for r in final if r.get("type") == "iteration"}
    changed = [r["iteration"] for r in before if by_iteration.get(r["iteration"]) != r]
    assert not changed, f"records committed before {what} changed or lost: iterations {changed[:10]}"


def counter(cluster, name: str, host: str = "coord") -> float:
    return cluster.metrics(host).get(name, 0.0)


STALE = 'erpo_results_total{outcome="stale"}'


def offered_twice(cluster) -> float:
    """Shards offered to a second worker: re-offered after a lease ended without a result, or
    copied while their lease still ran (a straggler)."""
    m = cluster.metrics()
    return m.get("erpo_leases_reoffered_total", 0.0) + m.get("erpo_leases_duplicated_total", 0.0)


def test_job_across_hosts_is_bit_identical_to_erpo_run(cluster, tmp_path):
    job = Job(**FROZENLAKE, seed=5, max_iterations=300, **SHARDS)
    job.start_run(cluster)
    cluster.start_coordinator()
    cluster.start_workers()
    job_id = cluster.submit(job)
    final = cluster.wait_until_ended(job_id, 90)
    assert final["state"] == "done", final
    summary = job.run_summary()
    assert (final["iteration"], final["env_steps"]) == (summary["iterations"], summary["env_steps"])
    assert cluster.policy(job_id, tmp_path / "service.npy") == job.policy_file.read_bytes()

    # The sampling crossed the hosts: every worker served leases, the coordinator sampled
    # nothing itself, and its open connections come from the worker and client hosts.
    for host in ("w1", "w2", "w3"):
        assert counter(cluster, "erpo_worker_shards_served_total", host) > 0, host
    assert counter(cluster, "erpo_iterations_sampled_here_total") == 0
    sockets = cluster.bed.run("coord", "ss", "-Htn", "state", "established", "sport", "=", ":7431", check=True).stdout
    peers = set(re.findall(r"(\d+\.\d+\.\d+\.\d+)\]?:\d+$", sockets, re.M))  # the peer column (IPv4-mapped)
    assert {cluster.bed.address(h) for h in ("w1", "w2", "w3")} <= peers, sockets


def test_partitions_lose_nothing_and_need_no_restart(cluster, tmp_path):
    """A worker's link cut for longer than the lease deadline, then the coordinator's own."""
    iterations = 400
    job = Job(**FROZENLAKE, seed=7, max_iterations=iterations, **SHARDS)
    job.start_run(cluster)
    cluster.start_coordinator("--lease-timeout", str(LEASE_TIMEOUT))
    cluster.start_workers("--slow", "5")
    servers = [cluster.coordinator, *cluster.workers.values()]
    job_id = cluster.submit(job)
    watch = cluster.start_cli("watch", "watch", job_id, "--output", "json")
    watched = tmp_path / "watch.out"
    cluster.wait_for_iterations(job_id, 40, 30)

    # 1. w1 unreachable: its shards go to the other two, as second copies of stragglers (once
    # an iteration is half done) or re-offered at the lease deadline; the two carry the job.
    offered_again = offered_twice(cluster)
    stale = counter(cluster, STALE)
    at_cut = cluster.status(job_id)["iteration"]
    before_worker_cut = iteration_lines(watched)
    cluster.bed.cut("w1")
    cut_at = time.monotonic()
    wait_for(lambda: offered_twice(cluster) > offered_again, LEASE_TIMEOUT + 8, "w1's shards to be offered again")
    print(f"\nw1 cut: its shards offered to others {time.monotonic() - cut_at:.1f} s after the cut")
    # Held past the deadline; then the job must have moved on without w1.
    time.sleep(max(0.0, cut_at + LEASE_TIMEOUT + 1.5 - time.monotonic()))
    during = cluster.status(job_id)
    assert during["state"] == "running", "the job ended before the coordinator's cut: raise its iterations"
    assert during["iteration"] > at_cut, "the job stood still while only w1 was cut"
    served = counter(cluster, "erpo_worker_shards_served_total", "w1")
    cluster.bed.restore("w1")
    restored_at = time.monotonic()
    # w1's late results come in and are dropped as stale (their leases expired: nothing is
    # counted twice); it is heard from again and takes leases again.
    cluster.wait_for_metric(STALE, lambda v: v > stale, 20)
    cluster.wait_for_metric("erpo_worker_shards_served_total", lambda v: v > served, 20, host="w1")
    print(f"w1 restored: serving leases again {time.monotonic() - restored_at:.1f} s later; "
          f"iterations {at_cut} at the cut, {during['iteration']} {LEASE_TIMEOUT + 1.5:.1f} s into it")

    # 2. The coordinator unreachable from every host: no iteration can finish, every lease
    # expires; once the link is back the same connections (or new ones) carry on.
    before_coordinator_cut = iteration_lines(watched)
    reoffered = counter(cluster, "erpo_leases_reoffered_total")
    stale = counter(cluster, STALE)
    served = {h: counter(cluster, "erpo_worker_shards_served_total", h) for h in ("w1", "w2", "w3")}
    assert cluster.status(job_id)["state"] == "running", "the job ended before the coordinator's cut"
    cluster.bed.cut("coord")
    cut_at = time.monotonic()
    time.sleep(1.0)  # what was on the wire when the link went is gone or in
    stalled = counter(cluster, "erpo_iterations_total")
    cluster.wait_for_metric("erpo_leases_reoffered_total", lambda v: v > reoffered, LEASE_TIMEOUT + 8)
    print(f"coordinator cut: leases re-offered {time.monotonic() - cut_at:.1f} s after the cut")
    time.sleep(max(0.0, cut_at + LEASE_TIMEOUT + 1.5 - time.monotonic()))
    assert counter(cluster, "erpo_iterations_total") == stalled, "iterations committed with the coordinator cut off"
    cluster.bed.restore("coord")
    restored_at = time.monotonic()
    cluster.wait_for_metric("erpo_iterations_total", lambda v: v > stalled, 20)
    print(f"coordinator restored: the next iteration committed {time.monotonic() - restored_at:.1f} s later")
    cluster.wait_for_metric(STALE, lambda v: v > stale, 20)  # the results of the expired leases

    final = cluster.wait_until_ended(job_id, 90)
    assert final["state"] == "done" and final["iteration"] == iterations, final
    m = cluster.metrics()
    print("counters: leases re-offered {:.0f}, duplicated {:.0f}; results stale {:.0f}".format(
        m["erpo_leases_reoffered_total"], m["erpo_leases_duplicated_total"], m[STALE]))
    assert watch.wait(timeout=30) == 0, (tmp_path / "watch.err").read_text()
    followed = [json.loads(line) for line in watched.read_text().splitlines()]
    assert_complete(followed, iterations, "erpo watch across both cuts")
    assert followed[-1]["state"] == "done"
    records = cluster.records(job_id)
    assert_complete(records, iterations, "the committed records")
    assert_still_there(before_worker_cut, records, "w1's cut")
    assert_still_there(before_coordinator_cut, records, "the coordinator's cut")
    job.run_summary()
    assert cluster.policy(job_id, tmp_path / "service.npy") == job.policy_file.read_bytes()
    for host, count in served.items():
        assert counter(cluster, "erpo_worker_shards_served_total", host) > count, f"{host} served nothing after the cut"
    # No restart: the coordinator and the three workers are the processes started at first.
    assert [p.poll() for p in servers] == [None] * 4, "a process exited"


def test_half_open_worker_is_found_by_keepalive(cluster, tmp_path):
    """w1 frozen (SIGSTOP) behind a cut link: no FIN, no RST, not even a TCP acknowledgement,
    and its leases' deadline 120 s away. Only the coordinator's gRPC keepalive (a ping every
    10 s, 10 s for the answer: 10 to 20 s) can find it; then its leases go to the others."""
    job = Job(**FROZENLAKE, seed=9, max_iterations=150, **SHARDS)
    job.start_run(cluster)
    cluster.start_coordinator("--lease-timeout", "120")
    cluster.start_workers("--slow", "5")
    w1 = cluster.workers["w1"]
    job_id = cluster.submit(job)
    cluster.wait_for_iterations(job_id, 20, 30)
    w1.send_signal(signal.SIGSTOP)
    cluster.bed.cut("w1")
    frozen_at = time.monotonic()

    cluster.wait_for_metric("erpo_workers_connected", lambda v: v == 2, 30)
    detected = time.monotonic() - frozen_at
    print(f"half-open w1 dropped by the coordinator {detected:.1f} s after the freeze")
    assert detected <= 25, f"w1 dropped after {detected:.1f} s: keepalive promises about 20 s"
    final = cluster.wait_until_ended(job_id, max(1.0, frozen_at + 45 - time.monotonic()))
    finished = time.monotonic() - frozen_at
    print(f"job done {finished:.1f} s after the freeze; leases re-offered "
          f"{counter(cluster, 'erpo_leases_reoffered_total'):.0f}, duplicated "
          f"{counter(cluster, 'erpo_leases_duplicated_total'):.0f}")
    assert final["state"] == "done", final
    assert finished <= 45
    job.run_summary()
    assert cluster.policy(job_id, tmp_path / "service.npy") == job.policy_file.read_bytes()

    # Thawed and back on the network, w1 finds its connection dead, reconnects by itself and
    # takes leases again: same process.
    w1.send_signal(signal.SIGCONT)
    cluster.bed.restore("w1")
    cluster.wait_for_metric("erpo_workers_connected", lambda v: v == 3, 30)
    served = counter(cluster, "erpo_worker_shards_served_total", "w1")
    second = cluster.submit(Job(**FROZENLAKE, seed=10, max_iterations=40, **SHARDS))
    assert cluster.wait_until_ended(second, 60)["state"] == "done"
    assert counter(cluster, "erpo_worker_shards_served_total", "w1") > served, "w1 took no lease after it came back"
    assert w1.poll() is None


def test_watch_follows_the_job_across_a_coordinator_restart(cluster, tmp_path):
    """The coordinator SIGKILLed mid-job and started again on its state directory and address:
    `erpo watch` in another host reconnects and goes on; the workers reconnect by themselves."""
    iterations = 200
    job = Job(**FROZENLAKE, seed=11, max_iterations=iterations, **SHARDS)
    job.start_run(cluster)
    coordinator = cluster.start_coordinator("--lease-timeout", str(LEASE_TIMEOUT))
    cluster.start_workers("--slow", "5")
    workers = list(cluster.workers.values())
    job_id = cluster.submit(job)
    watch = cluster.start_cli("watch", "watch", job_id, "--output", "json")
    watched, notices = tmp_path / "watch.out", tmp_path / "watch.err"
    cluster.wait_for_iterations(job_id, 40, 30)

    cluster.kill(coordinator)
    wait_for(lambda: "lost the coordinator" in notices.read_text(), 20, "erpo watch to notice")
    before_kill = iteration_lines(watched)
    assert before_kill, "erpo watch printed nothing before the kill"
    restarted_at = time.monotonic()
    cluster.start_coordinator("--lease-timeout", str(LEASE_TIMEOUT))
    cluster.wait_for_metric("erpo_workers_connected", lambda v: v == 3, 30)
    print(f"\nrestart: the three workers back {time.monotonic() - restarted_at:.1f} s after the new start")

    assert watch.wait(timeout=90) == 0, notices.read_text()
    followed = [json.loads(line) for line in watched.read_text().splitlines()]
    assert_complete(followed, iterations, "erpo watch across the restart")
    assert followed[-1]["state"] == "done"
    assert "reconnected" in notices.read_text(), notices.read_text()
    records = cluster.records(job_id)
    assert_complete(records, iterations, "the committed records")
    assert_still_there(before_kill, records, "the kill")
    job.run_summary()
    assert cluster.policy(job_id, tmp_path / "service.npy") == job.policy_file.read_bytes()
    assert all(w.poll() is None for w in workers), "a worker exited across the restart"
