"""What the coordinator answers, as plain dataclasses (the wire messages of jobs.proto and
environment.proto, with unset optional fields as None)."""

import enum
from dataclasses import dataclass
from typing import Dict, Optional


class JobState(str, enum.Enum):
    """A job's state; compares equal to its name as the CLI prints it ("done", ...)."""
    UNKNOWN = "unknown"
    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def ended(self) -> bool:
        return self in (JobState.DONE, JobState.FAILED, JobState.CANCELLED)

    def __str__(self) -> str:
        return self.value


# JobState enum values of jobs.proto, in order (JOB_STATE_UNSPECIFIED = 0, QUEUED = 1, ...).
_STATES_BY_NUMBER = [JobState.UNKNOWN, JobState.QUEUED, JobState.RUNNING, JobState.DONE, JobState.FAILED,
                     JobState.CANCELLED]


def _optional(message, field: str) -> Optional[float]:
    return getattr(message, field) if message.HasField(field) else None


@dataclass(frozen=True)
class IterationEvent:
    """One committed iteration (jobs.proto IterationEvent). `result`, `warning` and
    `nothing_learnt` are set on the last iteration of a finished job only. The exact figures
    (`train_return`, `train_optimality`, `greedy_optimality`) are of pi_train after iteration
    `evaluated_iteration`'s update, which on large maps is an earlier iteration (the
    coordinator evaluates on a thread of its own); None when the event carries no evaluation.
    `mean_return_ci95` is half the 95% confidence interval of `mean_return`."""
    iteration: int
    w: float
    mean_return: float
    episodes: int
    env_steps: int
    total_env_steps: int
    states_updated: int
    train_return: Optional[float]
    train_optimality: Optional[float]
    greedy_optimality: Optional[float]
    evaluated_iteration: Optional[int]
    mean_return_ci95: float
    wall_seconds: float
    result: Optional[str]
    warning: Optional[str]
    nothing_learnt: bool

    @classmethod
    def from_proto(cls, e) -> "IterationEvent":
        return cls(iteration=e.iteration, w=e.w, mean_return=e.mean_return, episodes=e.episodes,
                   env_steps=e.env_steps, total_env_steps=e.total_env_steps, states_updated=e.states_updated,
                   train_return=_optional(e, "train_return"), train_optimality=_optional(e, "train_optimality"),
                   greedy_optimality=_optional(e, "greedy_optimality"),
                   evaluated_iteration=_optional(e, "evaluated_iteration"), mean_return_ci95=e.mean_return_ci95,
                   wall_seconds=e.wall_seconds,
                   result=e.result or None, warning=e.warning or None, nothing_learnt=e.nothing_learnt)


def _environment_name(ref) -> str:
    source = ref.WhichOneof("source")
    if source == "catalogue_name":
        return ref.catalogue_name
    if source == "upload_digest":
        return ref.upload_digest
    # A spec text the coordinator left out of a Job (over 64 KiB, or any in a listing) leaves
    # the reference empty.
    return "spec"


@dataclass(frozen=True)
class JobStatus:
    """A job as GetJob, ListJobs, CancelJob and the end of WatchJob report it (jobs.proto Job).
    `env` is the catalogue name, the upload digest, or "spec" for a spec text; `params` the
    resolved parameters; `last` the last committed iteration (None before the first)."""
    job_id: str
    env: str
    state: JobState
    message: str
    iterations: int
    total_env_steps: int
    optimal_return: Optional[float]
    last: Optional[IterationEvent]
    max_iterations: int
    params: Dict[str, str]
    created_unix_ms: int
    updated_unix_ms: int

    @property
    def ended(self) -> bool:
        return self.state.ended

    @property
    def optimality(self) -> Optional[float]:
        return self.last.train_optimality if self.last else None

    @classmethod
    def from_proto(cls, job) -> "JobStatus":
        number = job.state if 0 <= job.state < len(_STATES_BY_NUMBER) else 0
        # "key=value" separated by spaces; values hold no spaces (numbers and names).
        params = dict(item.split("=", 1) for item in job.params.split() if "=" in item)
        return cls(job_id=job.job_id, env=_environment_name(job.spec.env), state=_STATES_BY_NUMBER[number],
                   message=job.message, iterations=job.iterations, total_env_steps=job.total_env_steps,
                   optimal_return=_optional(job, "optimal_return"),
                   last=IterationEvent.from_proto(job.last) if job.HasField("last") else None,
                   max_iterations=job.max_iterations, params=params, created_unix_ms=job.created_unix_ms,
                   updated_unix_ms=job.updated_unix_ms)


@dataclass(frozen=True)
class ShiftDistance:
    """Total variation between a level's dynamics and its base's (environment.proto)."""
    mean_tv: float
    max_tv: float
    pairs_compared: int
    pairs_changed: int


@dataclass(frozen=True)
class EnvironmentSummary:
    """One catalogue level, as `erpo envs` shows it (environment.proto EnvironmentSummary).
    `base` is None and `shift` None for base maps."""
    name: str
    family: str
    description: str
    base: Optional[str]
    states: int
    actions: int
    max_steps: int
    shift: Optional[ShiftDistance]
    optimal_return: Optional[float]
    base_policy_return: Optional[float]
    oracle_note: str

    @classmethod
    def from_proto(cls, e) -> "EnvironmentSummary":
        shift = None
        if e.HasField("shift"):
            shift = ShiftDistance(e.shift.mean_tv, e.shift.max_tv, e.shift.pairs_compared, e.shift.pairs_changed)
        return cls(name=e.name, family=e.family, description=e.description, base=e.base or None, states=e.states,
                   actions=e.actions, max_steps=e.max_steps, shift=shift,
                   optimal_return=_optional(e, "optimal_return"),
                   base_policy_return=_optional(e, "base_policy_return"), oracle_note=e.oracle_note)
