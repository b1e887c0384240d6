"""erpo.Client against a real local cluster (conftest.py): submit, watch, wait, policies bit
for bit the CLI's, errors with the coordinator's codes and messages, uploads, security."""

import json
import shutil
import subprocess
from pathlib import Path

import grpc
import numpy as np
import pytest

import erpo

REPO = Path(__file__).resolve().parents[2]

SHORT = {"max_iterations": "20"}  # a catalogue job of some 0.1 s


@pytest.fixture(scope="module")
def finished(client):
    """A cliffwalking/level1 job, watched to its end: (job, its events, its final status)."""
    job = client.submit(env="cliffwalking/level1", base="cliffwalking/base", params=SHORT)
    events = list(job.watch(progress=False))
    return job, events, job.wait()


def test_environments_lists_the_catalogue(client):
    by_name = {e.name: e for e in client.environments()}
    level = by_name["cliffwalking/level1"]
    assert (level.family, level.base, level.states, level.actions) == ("cliffwalking", "cliffwalking/base", 48, 4)
    assert by_name["cliffwalking/base"].base is None


def test_submit_watch_wait(finished):
    job, events, final = finished
    assert job.id.startswith("job-")
    assert [e.iteration for e in events] == list(range(20))
    assert final.state == erpo.JobState.DONE == "done" and final.ended
    assert (final.iterations, final.max_iterations, final.message) == (20, 20, "max_iterations")
    assert final.last == events[-1] and final.last.result == "final"
    assert final.params["max_iterations"] == "20" and final.env == "cliffwalking/level1"
    assert events[-1].total_env_steps == final.total_env_steps
    assert 0 < final.optimality <= 1
    assert job.status() == final


def test_watch_from_an_iteration_replays_the_rest(finished):
    job, events, _ = finished
    assert list(job.watch(from_iteration=15, progress=False)) == events[15:]


def test_jobs_lists_the_job(client, finished):
    assert finished[0].id in [j.job_id for j in client.jobs()]


@pytest.mark.parametrize("which", ["train", "new", "greedy"])
def test_policy_is_the_clis_bit_for_bit(cluster, finished, tmp_path, which):
    job = finished[0]
    policy = job.policy(which)
    assert policy.dtype == np.float64 and policy.shape == (48, 4)
    np.testing.assert_allclose(policy.sum(axis=1), 1, atol=1e-6)

    def cli_policy(fmt: str) -> str:
        out = tmp_path / f"pi.{fmt}"
        subprocess.run([cluster.cli, "--coordinator", cluster.address, "policy", "get", job.id, "--which", which,
                        "--format", fmt, "--out", out], check=True, capture_output=True)
        return out

    # Both files carry the doubles themselves (docs/CLI.md).
    from_json = np.array(json.loads(cli_policy("json").read_text())["probabilities"], dtype=np.float64)
    assert np.array_equal(policy.view(np.uint64), from_json.view(np.uint64))
    from_npy = np.load(cli_policy("npy"))
    assert from_npy.dtype == np.float64
    assert np.array_equal(policy.view(np.uint64), from_npy.view(np.uint64))
    if which == "greedy":
        assert set(np.unique(policy)) == {0.0, 1.0}
        np.testing.assert_array_equal(erpo.to_gymnasium_policy(policy, greedy=True), policy.argmax(axis=1))


def test_spec_file_gives_the_levels_policy(client, finished, tmp_path):
    spec = tmp_path / "level1.env"
    shutil.copy(REPO / "envs/catalogue/cliffwalking/level1.env", spec)
    for env in (str(spec), spec):  # a path as str or pathlib.Path
        job = client.submit(env=env, base="cliffwalking/base", params=SHORT)
        final = job.wait(timeout=30)
        assert (final.state, final.env) == ("done", "spec")
        # The same level by name or by text: the same policy (a job is a function of its spec).
        assert np.array_equal(job.policy(), finished[0].policy())


def test_base_policy_table(client):
    job = client.submit(env="cliffwalking/level1", base_policy=np.full((48, 4), 0.25), params=SHORT)
    assert job.wait(timeout=30).state == "done"
    with pytest.raises(erpo.ErpoError) as wrong_shape:
        client.submit(env="cliffwalking/level1", base_policy=np.full((3, 4), 0.25))
    assert wrong_shape.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "[3, 4]" in wrong_shape.value.message and "[48, 4]" in wrong_shape.value.message


def test_bad_parameter_is_invalid_argument_with_the_coordinators_message(client):
    with pytest.raises(erpo.ErpoError) as error:
        client.submit(env="cliffwalking/level1", base="cliffwalking/base", params={"batch_size": "-3"})
    assert error.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert error.value.message.startswith("batch_size = -3 is out of range")
    assert str(error.value) == "INVALID_ARGUMENT: " + error.value.message


def test_unknown_level_is_refused_by_the_coordinator(client):
    with pytest.raises(erpo.ErpoError) as error:
        client.submit(env="nosuch/level", base="cliffwalking/base")
    assert error.value.code == grpc.StatusCode.INVALID_ARGUMENT and "nosuch/level" in error.value.message


def test_unknown_job_is_not_found(client):
    job = client.job("job-0000000000000000")
    for call in (job.status, job.policy, job.wait, job.cancel):
        with pytest.raises(erpo.ErpoError) as error:
            call()
        assert error.value.code == grpc.StatusCode.NOT_FOUND and "job-0000000000000000" in error.value.message


def test_wait_timeout_then_cancel(client):
    job = client.submit(env="frozenlake/level3", base="frozenlake/base", params={"max_iterations": "100000"})
    with pytest.raises(TimeoutError, match=job.id):
        job.wait(timeout=0.2)
    job.cancel()
    final = job.wait(timeout=30)
    assert final.state == erpo.JobState.CANCELLED and final.ended


def test_eval_every_chooses_the_exactly_evaluated_iterations(client):
    job = client.submit(env="cliffwalking/level1", base="cliffwalking/base", params={"max_iterations": "25"},
                        eval_every=8)
    events = list(job.watch(progress=False))
    # Evaluated on a thread of its own: an event carries the newest evaluation done, one of the
    # chosen iterations (some may be skipped while the evaluator lags); the last is waited for.
    evaluated = {e.evaluated_iteration for e in events if e.train_optimality is not None}
    assert evaluated <= {0, 8, 16, 24} and 24 in evaluated
    assert all(e.evaluated_iteration <= e.iteration for e in events if e.evaluated_iteration is not None)
    assert job.wait().state == erpo.JobState.DONE


def test_local_argument_errors(client):
    with pytest.raises(ValueError, match="exactly one of base"):
        client.submit(env="cliffwalking/level1")
    with pytest.raises(ValueError, match=r"base_policy must be a \[states, actions\] array"):
        client.submit(env="cliffwalking/level1", base_policy=np.ones(4))
    with pytest.raises(ValueError, match=r"eval_every must be 0 \(auto\) or an iteration count"):
        client.submit(env="cliffwalking/level1", base="cliffwalking/base", eval_every=-1)
    with pytest.raises(ValueError, match="which must be train, new or greedy"):
        client.job("job-0000000000000000").policy("best")


def corridor_p(length: int, reversed_moves: bool) -> dict:
    """A Gymnasium-style P: a corridor of `length` cells, actions 0 left and 1 right (swapped
    when `reversed_moves`), a slip of 0.1 to stay put, the last cell a terminal goal worth 1."""
    goal = length - 1
    P = {}
    for s in range(length):
        if s == goal:
            P[s] = {a: [(1.0, s, 0.0, True)] for a in (0, 1)}
            continue
        P[s] = {}
        for a in (0, 1):
            step = (1 if a == 1 else -1) * (-1 if reversed_moves else 1)
            target = min(max(s + step, 0), goal)
            P[s][a] = [(0.9, target, 1.0 if target == goal else 0.0, target == goal), (0.1, s, 0.0, False)]
    return P


def test_tabular_env_upload_and_submit(client, tmp_path):
    isd = [1.0] + [0.0] * 5
    base = erpo.TabularEnv.from_p(corridor_p(6, False), isd, 30)
    shifted = erpo.TabularEnv.from_p(corridor_p(6, True), isd, 30, action_names=["left", "right"])
    try:
        digest = client.upload(shifted)
    except erpo.ErpoError as error:
        if error.code == grpc.StatusCode.UNIMPLEMENTED:
            pytest.skip("the coordinator has no UploadEnvironment yet (UNIMPLEMENTED)")
        raise
    assert digest == shifted.digest()
    assert client.upload(shifted) == digest  # stored: not sent again
    job = client.submit(env=shifted, base=base, params=SHORT)
    final = job.wait(timeout=30)
    assert final.state == "done" and final.env == digest, final.message
    policy = job.policy()
    assert policy.shape == (6, 2)
    np.testing.assert_allclose(policy.sum(axis=1), 1, atol=1e-6)
    # The same table from its files: the .npz file is the same bytes, so the same upload.
    shifted.save_npz(tmp_path / "shifted.npz")
    shifted.save_json(tmp_path / "shifted.json")
    assert client.upload(tmp_path / "shifted.npz") == digest
    by_json = client.submit(env=str(tmp_path / "shifted.json"), base=base, params=SHORT)
    assert by_json.wait(timeout=30).state == "done"
    assert np.array_equal(by_json.policy(), policy)


def test_watch_goes_on_after_a_coordinator_restart(tmp_path, launcher, caplog):
    coordinator, address = launcher.coordinator(tmp_path)
    launcher.worker(address, tmp_path, "slow", "--slow", "20")  # iterations of 20 ms or more
    with erpo.Client(address) as c:
        job = c.submit(env="cliffwalking/level1", base="cliffwalking/base", params={"max_iterations": "40"})
        seen = []
        for event in job.watch(progress=False, reconnect=30):
            seen.append(event.iteration)
            if len(seen) == 3:  # a crash: the restarted coordinator resumes the job from its store
                launcher.kill(coordinator)
                coordinator, _ = launcher.coordinator(tmp_path, listen=address)
        assert seen == list(range(40))
        assert job.wait().state == "done"
    assert any("lost the coordinator" in record.getMessage() for record in caplog.records)


def test_address_from_erpo_coordinator(cluster, monkeypatch):
    monkeypatch.setenv("ERPO_COORDINATOR", cluster.address)
    with erpo.Client() as c:
        assert c.address == cluster.address
        c.jobs()
    monkeypatch.delenv("ERPO_COORDINATOR")
    assert erpo.Client().address == erpo.DEFAULT_ADDRESS == "127.0.0.1:7431"


def test_unreachable_coordinator_is_unavailable():
    with erpo.Client("127.0.0.1:1", timeout=2) as c, pytest.raises(erpo.ErpoError) as error:
        c.jobs()
    assert error.value.code == grpc.StatusCode.UNAVAILABLE and "cannot reach the coordinator at 127.0.0.1:1" in str(error.value)


def test_bearer_tokens(tmp_path, launcher):
    (tmp_path / "client.token").write_text("client-secret\n")
    (tmp_path / "worker.token").write_text("worker-secret\n")
    (tmp_path / "wrong.token").write_text("nobody\n")
    _, address = launcher.coordinator(tmp_path, "--client-token-file", str(tmp_path / "client.token"),
                                      "--worker-token-file", str(tmp_path / "worker.token"))
    for token_file, code in (("", grpc.StatusCode.UNAUTHENTICATED), ("wrong.token", grpc.StatusCode.UNAUTHENTICATED),
                             ("worker.token", grpc.StatusCode.PERMISSION_DENIED)):
        with erpo.Client(address, token_file=token_file and str(tmp_path / token_file)) as c:
            with pytest.raises(erpo.ErpoError) as error:
                c.jobs()
            assert error.value.code == code, token_file
    with erpo.Client(address, token_file=str(tmp_path / "client.token")) as c:
        assert c.jobs() == []
    with pytest.raises(ValueError, match="cannot read the token file"):
        erpo.Client(address, token_file=str(tmp_path / "missing.token"))


def openssl(*args: str) -> None:
    subprocess.run(["openssl", *args], check=True, capture_output=True)


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")
def test_mutual_tls_with_a_server_name_override(tmp_path, launcher):
    """The coordinator's certificate names erpo.test, not 127.0.0.1: server_name says so."""
    def path(name):
        return str(tmp_path / name)

    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", path("ca.key"), "-out", path("ca.pem"),
            "-days", "1", "-subj", "/CN=erpo test CA")
    for name, extension in (("server", "subjectAltName=DNS:erpo.test"), ("client", "extendedKeyUsage=clientAuth")):
        openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", path(f"{name}.key"), "-out", path(f"{name}.csr"),
                "-subj", f"/CN={name}")
        (tmp_path / f"{name}.ext").write_text(extension + "\n")
        openssl("x509", "-req", "-in", path(f"{name}.csr"), "-CA", path("ca.pem"), "-CAkey", path("ca.key"),
                "-CAcreateserial", "-out", path(f"{name}.pem"), "-days", "1", "-extfile", path(f"{name}.ext"))
    _, address = launcher.coordinator(tmp_path, "--tls-cert", path("server.pem"), "--tls-key", path("server.key"),
                                      "--tls-client-ca", path("ca.pem"))
    certificate = dict(tls_ca=path("ca.pem"), tls_cert=path("client.pem"), tls_key=path("client.key"))
    with erpo.Client(address, server_name="erpo.test", **certificate) as c:
        assert c.jobs() == []
    with erpo.Client(address, timeout=2, **certificate) as c, pytest.raises(erpo.ErpoError) as wrong_name:
        c.jobs()  # the certificate does not name 127.0.0.1
    assert wrong_name.value.code == grpc.StatusCode.UNAVAILABLE
    with pytest.raises(ValueError, match="needs the CA"):
        erpo.Client(address, tls_cert=path("client.pem"), tls_key=path("client.key"))
