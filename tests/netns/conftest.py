"""A multi-host erpo cluster on one machine for the tests in this folder: deploy/netns makes
network namespaces joined by veth pairs on a bridge (hosts coord, w1, w2, w3, client), and the
fixtures start this build's coordinator in `coord`, workers in `w1`-`w3` and the CLI in
`client` (netns_cluster.py), so every RPC is real TCP between hosts whose links can be cut.

Each run has a test bed of its own, prefix erpot<pid>, so runs at once never meet. Where
network namespaces cannot be made (not root, no `ip`, `ip netns add` refused) the whole run
exits 77, which ctest reads as skipped.
"""

import os
import re
import signal
import subprocess

import pytest

from netns_cluster import NETNS, Cluster, NetnsBed


def _interrupted(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def pytest_sessionstart(session):
    # SIGTERM (a runner stopping the test) as Ctrl-C: pytest then still runs the finalisers
    # that stop the processes and remove the test bed.
    signal.signal(signal.SIGTERM, _interrupted)
    checked = subprocess.run([NETNS, "check"], capture_output=True, text=True)
    if checked.returncode == 77:
        pytest.exit(f"netns tests skipped: {checked.stderr.strip()}", returncode=77)
    if checked.returncode != 0:
        pytest.exit(f"deploy/netns check failed: {checked.stderr.strip()}", returncode=1)
    _remove_orphaned_test_beds()


def _remove_orphaned_test_beds():
    """Test beds of runs that were killed (a ctest timeout) before their finaliser ran."""
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    for pid in {int(m) for m in re.findall(r"^erpot(\d+)-", listed, re.M)}:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            subprocess.run([NETNS, "--prefix", f"erpot{pid}", "down"], check=False)


@pytest.fixture(scope="session")
def testbed():
    bed = NetnsBed(f"erpot{os.getpid()}")
    try:
        bed.netns("up")
        yield bed
    finally:
        subprocess.run([NETNS, "--prefix", bed.prefix, "down"], check=False)
        left = bed.namespaces()
        assert not left, f"deploy/netns down left namespaces behind: {left}"


@pytest.fixture
def cluster(testbed, tmp_path):
    c = Cluster(testbed, tmp_path)
    try:
        yield c
    finally:
        c.stop()
