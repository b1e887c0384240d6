"""The client's side of UploadEnvironment / GetUpload and of submit's environment references,
against an in-process fake coordinator that records what it is sent (the real one's checks are
in test_client.py)."""

import hashlib
from concurrent import futures

import grpc
import numpy as np
import pytest

import erpo
from erpo.v1 import environment_pb2, jobs_pb2, jobs_pb2_grpc

MiB = 1 << 20


class FakeCoordinator(jobs_pb2_grpc.ErpoServiceServicer):
    def __init__(self):
        self.stored = {}    # digest -> bytes, complete and checked
        self.partial = {}   # digest -> bytes received so far
        self.partial_total = 0  # the total_bytes of those partial uploads
        self.chunks = []    # (digest, total_bytes, offset, len(data)) of every chunk
        self.specs = []     # every submitted JobSpec

    def GetUpload(self, request, context):
        if request.digest in self.stored:
            size = len(self.stored[request.digest])
            return jobs_pb2.GetUploadResponse(digest=request.digest, total_bytes=size, received_bytes=size,
                                              complete=True)
        if request.digest in self.partial:
            return jobs_pb2.GetUploadResponse(digest=request.digest, total_bytes=self.partial_total,
                                              received_bytes=len(self.partial[request.digest]))
        context.abort(grpc.StatusCode.NOT_FOUND, f"no upload {request.digest}")

    def UploadEnvironment(self, request_iterator, context):
        digest, data = None, b""
        for chunk in request_iterator:
            self.chunks.append((chunk.digest, chunk.total_bytes, chunk.offset, len(chunk.data)))
            if digest is None:
                digest = chunk.digest
                data = self.partial.get(digest, b"")[:chunk.offset]
            if chunk.offset != len(data) or chunk.digest != digest:
                context.abort(grpc.StatusCode.INVALID_ARGUMENT, "chunk out of place")
            data += chunk.data
        if "sha256:" + hashlib.sha256(data).hexdigest() != digest:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "digest mismatch")
        self.stored[digest] = data
        return jobs_pb2.UploadEnvironmentResponse(digest=digest, bytes=len(data))

    def SubmitJob(self, request, context):
        self.specs.append(request.spec)
        return jobs_pb2.SubmitJobResponse(job_id="job-00000000000000%02d" % len(self.specs))

    def ListEnvironments(self, request, context):
        return jobs_pb2.ListEnvironmentsResponse(environments=[environment_pb2.EnvironmentSummary(name="grid/level1")])


@pytest.fixture
def fake():
    coordinator = FakeCoordinator()
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    jobs_pb2_grpc.add_ErpoServiceServicer_to_server(coordinator, server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    with erpo.Client(f"127.0.0.1:{port}") as client:
        yield coordinator, client
    server.stop(None)


def big_table() -> erpo.TabularEnv:
    """About 2.7 MB of .npz: three chunks. Every pair a deterministic step to the next state."""
    states, actions = 20000, 4
    pairs = states * actions
    next_state = (np.arange(pairs) // actions + 1) % states
    return erpo.TabularEnv(np.arange(pairs + 1), next_state, np.ones(pairs), np.zeros(pairs), np.zeros(pairs, bool),
                           np.eye(1, states)[0], 100)


def test_upload_sends_chunks_of_at_most_a_mebibyte_with_digest_size_and_offset(fake):
    coordinator, client = fake
    table = big_table()
    data = table.to_npz_bytes()
    assert client.upload(table) == table.digest()
    assert coordinator.stored[table.digest()] == data
    assert [c[2] for c in coordinator.chunks] == list(range(0, len(data), MiB))
    assert all(c[:2] == (table.digest(), len(data)) and 0 < c[3] <= MiB for c in coordinator.chunks)


def test_upload_resumes_where_the_coordinator_stopped(fake):
    coordinator, client = fake
    table = big_table()
    data = table.to_npz_bytes()
    coordinator.partial[table.digest()] = data[:MiB + 12345]
    coordinator.partial_total = len(data)
    client.upload(table)
    assert coordinator.chunks[0][2] == MiB + 12345
    assert coordinator.stored[table.digest()] == data


def test_a_stored_table_is_not_sent_again(fake, tmp_path):
    coordinator, client = fake
    table = big_table()
    client.upload(table)
    sent = len(coordinator.chunks)
    table.save_npz(tmp_path / "t.npz")  # the same bytes from a file
    assert client.upload(tmp_path / "t.npz") == table.digest()
    assert len(coordinator.chunks) == sent


def test_submit_resolves_each_kind_of_environment(fake, tmp_path, monkeypatch):
    coordinator, client = fake
    table = erpo.TabularEnv([0, 1], [0], [1.0], [1.0], [True], [1.0], 5)
    table.save_json(tmp_path / "t.json")
    (tmp_path / "level.env").write_text("family: frozenlake\nmap:\nSG\n")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "grid").mkdir()
    (tmp_path / "grid/level1").write_text("a file named like a level")
    cases = [("grid/level1", "catalogue_name", "grid/level1"),   # a level wins over a file, as in the CLI
             ("nosuch/level", "catalogue_name", "nosuch/level"),  # neither: the coordinator's to refuse
             ("level.env", "spec_text", "family: frozenlake\nmap:\nSG\n"),
             (tmp_path / "level.env", "spec_text", "family: frozenlake\nmap:\nSG\n"),
             (table, "upload_digest", table.digest()),
             ("t.json", "upload_digest", "sha256:" + hashlib.sha256((tmp_path / "t.json").read_bytes()).hexdigest())]
    for env, kind, value in cases:
        client.submit(env=env, base=table, params={"max_iterations": 20, "alpha": 2.5}, seed=7)
        spec = coordinator.specs[-1]
        assert spec.env.WhichOneof("source") == kind and getattr(spec.env, kind) == value, env
        assert spec.base_env.upload_digest == table.digest()
        assert dict(spec.params) == {"max_iterations": "20", "alpha": "2.5"} and spec.seed == 7
        assert spec.preset == "default" and spec.evaluate
    client.submit(env="grid/level1", base_policy=[[0.5, 0.5]], evaluate=False)
    spec = coordinator.specs[-1]
    assert (spec.base_policy.states, spec.base_policy.actions, list(spec.base_policy.probabilities)) == (1, 2, [0.5, 0.5])
    assert not spec.evaluate
    with pytest.raises(ValueError, match="no file"):
        client.submit(env=tmp_path / "missing.env", base=table)
