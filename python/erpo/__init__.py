"""erpo: the Python client of the erpo coordinator (docs/PYTHON.md).

    import erpo
    client = erpo.Client("127.0.0.1:7431")
    job = client.submit(env="frozenlake/level1", base="frozenlake/base")
    job.wait()
    pi = job.policy()          # float64 [states, actions]
"""

import pkgutil

# The generated erpo.v1 stubs live in the build tree (<build>/python/erpo/v1/), not here:
# joining every erpo/ directory on sys.path to this package lets `erpo.v1` come from there.
__path__ = pkgutil.extend_path(__path__, __name__)

from erpo.client import DEFAULT_ADDRESS, Client, Job  # noqa: E402
from erpo.errors import ErpoError  # noqa: E402
from erpo.records import EnvironmentSummary, IterationEvent, JobState, JobStatus, ShiftDistance  # noqa: E402
from erpo.tables import PROBABILITY_TOLERANCE, TabularEnv, from_gymnasium, to_gymnasium_policy  # noqa: E402

__all__ = ["Client", "Job", "ErpoError", "TabularEnv", "from_gymnasium", "to_gymnasium_policy", "JobState",
           "JobStatus", "IterationEvent", "EnvironmentSummary", "ShiftDistance", "PROBABILITY_TOLERANCE",
           "DEFAULT_ADDRESS"]
