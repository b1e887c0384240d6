"""Client and Job: the client API of the coordinator (jobs.proto ErpoService) for Python.

Reaching the coordinator works as for the erpo CLI (proto/channel.cc, client/main.cc): the
address, token file and TLS files default to $ERPO_COORDINATOR (else 127.0.0.1:7431),
$ERPO_TOKEN_FILE, $ERPO_TLS_CA, $ERPO_TLS_CERT and $ERPO_TLS_KEY; the token is the file's first
line, sent as "authorization: Bearer <token>" with every call.
"""

import hashlib
import io
import logging
import os
import sys
import time
from typing import Iterator, List, Mapping, Optional

import grpc
import numpy as np

from erpo._stubs import jobs_pb2, jobs_pb2_grpc
from erpo.errors import ErpoError
from erpo.records import EnvironmentSummary, IterationEvent, JobStatus
from erpo.tables import TabularEnv, table_file_kind

DEFAULT_ADDRESS = "127.0.0.1:7431"
# UploadEnvironment takes chunks of at most 1 MiB (jobs.proto).
UPLOAD_CHUNK_BYTES = 1 << 20
# The coordinator's request limit; a large policy or job list needs more than gRPC's 4 MiB.
_MESSAGE_LIMIT_BYTES = 64 << 20
# As `erpo list`: a coordinator's whole history may not fit one answer.
_LIST_PAGE_SIZE = 1000
_POLICY_WHICH = {"train": jobs_pb2.POLICY_WHICH_TRAIN, "new": jobs_pb2.POLICY_WHICH_NEW,
                 "greedy": jobs_pb2.POLICY_WHICH_GREEDY}
_ASCII_WHITESPACE = b" \t\n\v\f\r"

_log = logging.getLogger("erpo")


def _read_file(path: str, what: str) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as error:
        raise ValueError(f"cannot read the {what} file '{path}': {error.strerror}") from error


def _setting(value: Optional[str], variable: str) -> str:
    """An explicit argument wins (an empty string means none), else the environment variable."""
    return os.environ.get(variable, "") if value is None else value


class Client:
    """A connection to an erpo coordinator.

    address: HOST:PORT; default $ERPO_COORDINATOR, else 127.0.0.1:7431.
    token_file: bearer token (first line of the file); default $ERPO_TOKEN_FILE.
    tls_ca: PEM of the CA that signed the coordinator's certificate, for TLS; default
        $ERPO_TLS_CA; none: plaintext. tls_cert, tls_key: a client certificate for mutual TLS
        (default $ERPO_TLS_CERT, $ERPO_TLS_KEY).
    server_name: the name to check the coordinator's certificate against when it differs
        from the address's host (a Python-only option: the CLI has none).
    timeout: seconds each quick call (status, list, cancel, GetUpload) may take;
        submit_timeout the same for SubmitJob (the CLI's 10 and 60 s). Watches, policy
        downloads and uploads have no deadline.
    """

    def __init__(self, address: Optional[str] = None, token_file: Optional[str] = None,
                 tls_ca: Optional[str] = None, tls_cert: Optional[str] = None, tls_key: Optional[str] = None,
                 server_name: Optional[str] = None, timeout: float = 10.0, submit_timeout: float = 60.0):
        self.address = address or os.environ.get("ERPO_COORDINATOR") or DEFAULT_ADDRESS
        self.timeout = timeout
        self.submit_timeout = submit_timeout
        token_file = _setting(token_file, "ERPO_TOKEN_FILE")
        tls_ca, tls_cert, tls_key = (_setting(tls_ca, "ERPO_TLS_CA"), _setting(tls_cert, "ERPO_TLS_CERT"),
                                     _setting(tls_key, "ERPO_TLS_KEY"))
        self._metadata = None
        if token_file:
            token = _read_file(token_file, "token").split(b"\n", 1)[0].strip(_ASCII_WHITESPACE)
            if not token:
                raise ValueError(f"token file '{token_file}' is empty")
            self._metadata = (("authorization", "Bearer " + token.decode("ascii", errors="replace")),)
        options = [("grpc.max_receive_message_length", _MESSAGE_LIMIT_BYTES),
                   ("grpc.max_send_message_length", _MESSAGE_LIMIT_BYTES),
                   # gRPC's reconnect backoff grows to 120 s by default: a watch would wait that
                   # long for a restarted coordinator.
                   ("grpc.max_reconnect_backoff_ms", 2000)]
        if bool(tls_cert) != bool(tls_key):
            raise ValueError("a TLS client certificate needs both tls_cert and tls_key")
        if tls_ca:
            credentials = grpc.ssl_channel_credentials(
                root_certificates=_read_file(tls_ca, "TLS CA"),
                private_key=_read_file(tls_key, "TLS key") if tls_key else None,
                certificate_chain=_read_file(tls_cert, "TLS certificate") if tls_cert else None)
            if server_name:
                options.append(("grpc.ssl_target_name_override", server_name))
            self._channel = grpc.secure_channel(self.address, credentials, options)
        else:
            if tls_cert:
                raise ValueError("a TLS client certificate needs the CA (tls_ca) as well")
            if server_name:
                raise ValueError("server_name is the TLS server name: it needs tls_ca")
            self._channel = grpc.insecure_channel(self.address, options)
        self._stub = jobs_pb2_grpc.ErpoServiceStub(self._channel)
        self._catalogue = None  # names, fetched when a string could be a file or a level

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"erpo.Client({self.address!r})"

    # --- calls ---------------------------------------------------------------------------

    def _call(self, method: str, request, timeout: Optional[float]):
        try:
            return getattr(self._stub, method)(request, timeout=timeout, metadata=self._metadata)
        except grpc.RpcError as error:
            raise ErpoError.from_rpc(error, self.address) from None

    def _stream(self, method: str, request, timeout: Optional[float] = None):
        """The messages of a server stream; the call is cancelled if the caller stops early."""
        responses = getattr(self._stub, method)(request, timeout=timeout, metadata=self._metadata)
        try:
            yield from responses
        except grpc.RpcError as error:
            raise ErpoError.from_rpc(error, self.address) from None
        finally:
            responses.cancel()

    def environments(self) -> List[EnvironmentSummary]:
        """The coordinator's catalogue (ListEnvironments)."""
        answer = self._call("ListEnvironments", jobs_pb2.ListEnvironmentsRequest(), self.timeout)
        return [EnvironmentSummary.from_proto(e) for e in answer.environments]

    def jobs(self) -> List[JobStatus]:
        """Every job the coordinator knows, oldest first (ListJobs, page by page)."""
        jobs, token = [], ""
        while True:
            request = jobs_pb2.ListJobsRequest(page_size=_LIST_PAGE_SIZE, page_token=token)
            answer = self._call("ListJobs", request, self.timeout)
            jobs.extend(JobStatus.from_proto(j) for j in answer.jobs)
            token = answer.next_page_token
            if not token:
                return jobs

    def job(self, job_id: str) -> "Job":
        """A handle on an existing job (nothing is asked until it is used)."""
        return Job(self, job_id)

    def submit(self, env, base=None, base_policy=None, preset: str = "default",
               params: Optional[Mapping[str, object]] = None, seed: int = 0, evaluate: bool = True,
               eval_every: int = 0, request_id: str = "") -> "Job":
        """Submits an adaptation job (SubmitJob) and returns it.

        env, base: a catalogue name; a spec file (.env text, sent as its text); a table file
            (.npz or Gymnasium-P .json, uploaded); or a TabularEnv (uploaded). A string that is
            a catalogue name is one even if a file of that name exists, as in the CLI; one that
            is neither a level nor a file is sent as a name, for the coordinator to refuse.
        base_policy: pi_old as a [states, actions] array instead of a base environment.
        preset, params (key -> value, as `--set`), seed (0: the preset's) and evaluate (exact
            evaluation of every iteration) as in `erpo submit`.
        eval_every: which iterations evaluate exactly: 0 (auto) within a budget of 10% of the
            sampling, N every N-th; the first and the last always (`erpo submit --eval-every`).
        request_id: optional name of the submission (1-128 of A-Za-z0-9._:-); submitting again
            with it returns the same job, so a retry after a timeout is safe.
        """
        if (base is None) == (base_policy is None):
            raise ValueError("give exactly one of base (an environment) and base_policy (a [states, actions] array)")
        if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 1 << 64:
            raise ValueError(f"seed must be an integer in [0, 2^64); got {seed!r}")
        if not isinstance(eval_every, int) or isinstance(eval_every, bool) or not 0 <= eval_every <= 10**9:
            raise ValueError(f"eval_every must be 0 (auto) or an iteration count in [1, 1e9]; got {eval_every!r}")
        spec = jobs_pb2.JobSpec(preset=preset, seed=seed, evaluate=evaluate, eval_every=eval_every)
        self._environment_ref(env, "env", spec.env)
        if base is not None:
            self._environment_ref(base, "base", spec.base_env)
        else:
            spec.base_policy.CopyFrom(_policy_table(base_policy))
        for key, value in (params or {}).items():
            if not isinstance(key, str) or isinstance(value, bool) or not isinstance(value, (str, int, float)):
                raise ValueError(f"params maps names to strings or numbers; got {key!r}: {value!r}")
            spec.params[key] = str(value)
        answer = self._call("SubmitJob", jobs_pb2.SubmitJobRequest(spec=spec, request_id=request_id),
                            self.submit_timeout)
        return Job(self, answer.job_id)

    def _environment_ref(self, value, field: str, ref) -> None:
        if isinstance(value, TabularEnv):
            ref.upload_digest = self.upload(value)
        elif isinstance(value, os.PathLike):
            path = os.fspath(value)
            if not os.path.isfile(path):
                raise ValueError(f"{field}: no file '{path}'")
            self._file_ref(path, field, ref)
        elif isinstance(value, str):
            if os.path.isfile(value) and value not in self._catalogue_names():
                self._file_ref(value, field, ref)
            else:
                ref.catalogue_name = value
        else:
            raise TypeError(f"{field} must be a catalogue name, a file path or a TabularEnv; "
                            f"got {type(value).__name__}")

    def _file_ref(self, path: str, field: str, ref) -> None:
        if table_file_kind(path):
            ref.upload_digest = self.upload(path)
            return
        try:
            ref.spec_text = _read_file(path, f"{field} spec").decode("utf-8")
        except UnicodeDecodeError as error:
            raise ValueError(f"{field}: '{path}' is not a UTF-8 spec file: {error}") from error

    def _catalogue_names(self) -> frozenset:
        if self._catalogue is None:
            self._catalogue = frozenset(e.name for e in self.environments())
        return self._catalogue

    # --- uploads -------------------------------------------------------------------------

    def upload(self, table) -> str:
        """Stores a table environment on the coordinator and returns its digest
        ("sha256:<hex>"), usable wherever an environment goes. `table` is a TabularEnv or an
        .npz / .json file (checked here first, the file's own bytes sent). A table already
        stored is not sent again; one cut short is resumed where the coordinator stopped."""
        if isinstance(table, TabularEnv):
            data = table.to_npz_bytes()

            def open_source():
                return io.BytesIO(data)
        else:
            path = os.fspath(table)
            TabularEnv.load(path)  # clear errors here rather than after the whole upload

            def open_source():
                return open(path, "rb")
        with open_source() as source:
            hasher, total = hashlib.sha256(), 0
            for block in iter(lambda: source.read(UPLOAD_CHUNK_BYTES), b""):
                hasher.update(block)
                total += len(block)
        digest = "sha256:" + hasher.hexdigest()
        offset = self._upload_offset(digest, total)
        if offset is None:
            return digest
        with open_source() as source:
            source.seek(offset)
            answer = self._call("UploadEnvironment", _upload_chunks(source, digest, total, offset), None)
        return answer.digest or digest

    def _upload_offset(self, digest: str, total: int) -> Optional[int]:
        """Where to start sending: None when the coordinator has the file already."""
        try:
            answer = self._call("GetUpload", jobs_pb2.GetUploadRequest(digest=digest), self.timeout)
        except ErpoError as error:
            if error.code == grpc.StatusCode.NOT_FOUND:
                return 0
            raise
        if answer.complete:
            return None
        if answer.total_bytes == total and 0 <= answer.received_bytes <= total:
            return answer.received_bytes
        return 0


def _upload_chunks(source, digest: str, total: int, offset: int) -> Iterator:
    # At least one chunk, so an upload whose bytes are all in still reaches the coordinator.
    while True:
        data = source.read(UPLOAD_CHUNK_BYTES)
        yield jobs_pb2.UploadEnvironmentChunk(digest=digest, total_bytes=total, offset=offset, data=data)
        offset += len(data)
        if not data or offset >= total:
            return


def _policy_table(policy):
    array = np.asarray(policy, dtype=np.float64)
    if array.ndim != 2 or 0 in array.shape:
        raise ValueError(f"base_policy must be a [states, actions] array; got shape {array.shape}")
    if not np.isfinite(array).all():
        s, a = np.argwhere(~np.isfinite(array))[0]
        raise ValueError(f"base_policy[{s}, {a}] = {array[s, a]} is not finite")
    table = jobs_pb2.PolicyTable(states=array.shape[0], actions=array.shape[1])
    table.probabilities.extend(array.ravel().tolist())
    return table


class Job:
    """One job on the coordinator: its progress, final state and policies."""

    def __init__(self, client: Client, job_id: str):
        self._client = client
        self.id = job_id
        self._final: Optional[JobStatus] = None  # an ended job's status does not change

    def __repr__(self) -> str:
        return f"erpo.Job({self.id!r})"

    def status(self) -> JobStatus:
        """The job now (GetJob); NOT_FOUND for an unknown id."""
        return JobStatus.from_proto(self._client._call("GetJob", jobs_pb2.GetJobRequest(job_id=self.id),
                                                       self._client.timeout))

    def cancel(self) -> JobStatus:
        """Cancels the job; its committed iterations and policy stay available."""
        answer = self._client._call("CancelJob", jobs_pb2.CancelJobRequest(job_id=self.id), self._client.timeout)
        return JobStatus.from_proto(answer.job)

    def watch(self, from_iteration: int = 0, progress: Optional[bool] = None,
              reconnect: float = 60.0) -> Iterator[IterationEvent]:
        """The job's iterations from `from_iteration` on, each as it is committed, until the
        job ends (then wait() returns its final status at once).

        progress: a tqdm bar on stderr (total: max_iterations) when true, or when None and
            stderr is a terminal; none if tqdm is not installed.
        reconnect: seconds to keep trying when a coordinator it reached goes away (a
            restart), going on after the last iteration seen, as `erpo watch --reconnect`.
        """
        if not isinstance(from_iteration, int) or from_iteration < 0:
            raise ValueError(f"from_iteration must be an integer >= 0; got {from_iteration!r}")
        status = self.status()
        bar = _progress_bar(progress, status.max_iterations, from_iteration, self.id)
        try:
            for event in self._follow(from_iteration, reconnect, None):
                if bar is not None:
                    bar.update(event.iteration + 1 - bar.n)
                    if event.train_optimality is not None:
                        bar.set_postfix(optimality=f"{event.train_optimality:.4f}", refresh=False)
                yield event
        finally:
            if bar is not None:
                bar.close()

    def wait(self, timeout: Optional[float] = None, reconnect: float = 60.0) -> JobStatus:
        """Blocks until the job is done, failed or cancelled and returns its final status;
        TimeoutError after `timeout` seconds (None: no limit)."""
        if self._final is None:
            status = self.status()
            if status.ended:
                self._final = status
            else:
                for _ in self._follow(status.iterations, reconnect, timeout):
                    pass
        return self._final or self.status()

    def _follow(self, from_iteration: int, reconnect: float, timeout: Optional[float]) -> Iterator[IterationEvent]:
        """WatchJob's iteration events; records the final status. The caller has reached the
        coordinator (status()), so UNAVAILABLE means it went away: try again for `reconnect`
        seconds from the next iteration, as the CLI does."""
        client = self._client
        deadline = None if timeout is None else time.monotonic() + timeout
        next_iteration = from_iteration
        give_up = None  # set while the coordinator is away
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            request = jobs_pb2.WatchJobRequest(job_id=self.id, from_iteration=next_iteration)
            events = client._stream("WatchJob", request, remaining)
            try:
                for event in events:
                    if give_up is not None:
                        _log.warning("reconnected to the coordinator at %s", client.address)
                        give_up = None
                    if event.HasField("job"):
                        self._final = JobStatus.from_proto(event.job)
                        continue
                    next_iteration = event.iteration.iteration + 1
                    yield IterationEvent.from_proto(event.iteration)
                return
            except ErpoError as error:
                if error.code == grpc.StatusCode.DEADLINE_EXCEEDED and deadline is not None:
                    raise TimeoutError(f"job {self.id} has not ended after {timeout} s") from None
                if error.code != grpc.StatusCode.UNAVAILABLE or reconnect <= 0:
                    raise
                if give_up is None:
                    give_up = time.monotonic() + reconnect
                    _log.warning("lost the coordinator at %s (%s); trying again for %g s", client.address,
                                 error.message, reconnect)
                if time.monotonic() >= give_up:
                    raise
                time.sleep(0.5)
            finally:
                events.close()

    def policy(self, which: str = "train") -> np.ndarray:
        """The policy of the last committed iteration as float64 [states, actions] (GetPolicy):
        "train" (pi_train, the job's output), "new" (pi_new) or "greedy" (one-hot greedy of
        pi_train). Rows are states in the environment's order (docs/ENVIRONMENTS.md)."""
        if which not in _POLICY_WHICH:
            raise ValueError(f"which must be train, new or greedy; got {which!r}")
        request = jobs_pb2.GetPolicyRequest(job_id=self.id, which=_POLICY_WHICH[which])
        table, next_row = None, 0
        for chunk in self._client._stream("GetPolicy", request):
            if table is None:
                if chunk.states < 1 or chunk.actions < 1:
                    raise _malformed(f"a table of {chunk.states} x {chunk.actions}")
                table = np.empty((chunk.states, chunk.actions), dtype=np.float64)
            if (chunk.states, chunk.actions) != table.shape or chunk.first_row != next_row or chunk.rows < 1 \
                    or next_row + chunk.rows > table.shape[0] or len(chunk.probabilities) != chunk.rows * table.shape[1]:
                raise _malformed(f"chunk of rows [{chunk.first_row}, {chunk.first_row + chunk.rows}) after row {next_row}")
            table[next_row:next_row + chunk.rows] = np.asarray(chunk.probabilities, dtype=np.float64).reshape(
                chunk.rows, table.shape[1])
            next_row += chunk.rows
        if table is None or next_row != table.shape[0]:
            raise _malformed("the stream ended before the last row")
        return table


def _malformed(what: str) -> ErpoError:
    return ErpoError(grpc.StatusCode.INTERNAL, f"the coordinator sent a malformed policy stream: {what}")


def _progress_bar(progress: Optional[bool], total: int, initial: int, job_id: str):
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total or None, initial=initial, desc=job_id, unit="it", file=sys.stderr, dynamic_ncols=True)
