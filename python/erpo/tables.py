"""Tabular MDPs in memory (`TabularEnv`) and their two file forms, .npz and Gymnasium-P JSON.

The forms as this package writes them (docs/ENVIRONMENTS.md has the full specification):

.npz (np.savez or np.savez_compressed), S states, A actions, N outcomes:
    offsets      int64 [S*A + 1]  pair p = s*A + a has outcomes [offsets[p], offsets[p+1]);
                                  offsets[0] = 0, increasing (every pair has an outcome), last = N
    next_state   int64 [N]        in [0, S)
    probability  float64 [N]      each pair's sum to 1 within PROBABILITY_TOLERANCE
    reward       float64 [N]
    terminal     bool [N]         the episode ends after this outcome
    start        float64 [S]      start distribution
    max_steps    int64, 0-d or [1]
    reward_per_step  float64 [N], optional: taken as the t-th step of an episode (t = 1 first),
                                  an outcome earns reward + reward_per_step * t
    state_names, action_names     optional numpy unicode arrays of length S and A

Gymnasium-P JSON:
    {"P": {"0": {"0": [[p, s_next, r, done], ...], ...}, ...}, "isd": [...], "max_steps": N}
    with string keys (what json.dump writes for Gymnasium's int keys) or P as a list of lists;
    an outcome may carry a fifth element, its reward_per_step; optional "state_names" and
    "action_names".

Reading takes what the coordinator reads, so a file that passes here is not refused there for
its form: integers also as int32, uint8 or bool, reals also as float32 or any of those,
terminal (and JSON's done) also as 0/1 integers, and "isd" also spelt "initial_state_distrib".
"""

import hashlib
import io
import json
import numbers
import os
import zipfile
from collections.abc import Mapping, Sequence
from typing import Any, Optional

import numpy as np

# How far each pair's probabilities (and the start distribution) may sum from 1; the
# coordinator checks uploads with the same tolerance.
PROBABILITY_TOLERANCE = 1e-9

# A zip member's date; any fixed value makes to_npz_bytes() repeatable (numpy's savez stamps
# the current time), and 1980-01-01 is the earliest a zip can hold.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)

_REQUIRED_NPZ = ("offsets", "next_state", "probability", "reward", "terminal", "start", "max_steps")
_OPTIONAL_NPZ = ("reward_per_step", "state_names", "action_names")
_NPZ_INTEGERS = ("<i8", "<i4", "|u1", "|b1")
_NPZ_REALS = ("<f8", "<f4") + _NPZ_INTEGERS
_NPZ_DTYPES = {"offsets": _NPZ_INTEGERS, "next_state": _NPZ_INTEGERS, "terminal": _NPZ_INTEGERS,
               "max_steps": _NPZ_INTEGERS, "probability": _NPZ_REALS, "reward": _NPZ_REALS, "start": _NPZ_REALS,
               "reward_per_step": _NPZ_REALS}
_NPZ_MAX_NAME_CHARS = 4096
_JSON_KEYS = ("P", "isd", "initial_state_distrib", "max_steps", "state_names", "action_names")


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _vector(field: str, value: Any) -> np.ndarray:
    array = np.asarray(value)
    if array.ndim != 1:
        raise ValueError(f"{field} must be one-dimensional; got shape {array.shape}")
    return array


def _integers(field: str, value: Any) -> np.ndarray:
    array = _vector(field, value)
    if array.size and array.dtype.kind not in "iu":
        raise ValueError(f"{field} must hold integers; got dtype {array.dtype}")
    if array.dtype.kind == "u" and array.size and array.max() > np.iinfo(np.int64).max:
        raise ValueError(f"{field}[{_first(array > np.iinfo(np.int64).max)}] does not fit in int64")
    return array.astype(np.int64)


def _reals(field: str, value: Any) -> np.ndarray:
    array = _vector(field, value)
    if array.size and array.dtype.kind not in "iuf":
        raise ValueError(f"{field} must hold real numbers; got dtype {array.dtype}")
    array = array.astype(np.float64)
    if not np.isfinite(array).all():
        index = _first(~np.isfinite(array))
        raise ValueError(f"{field}[{index}] = {array[index]} is not finite")
    return array


def _booleans(field: str, value: Any) -> np.ndarray:
    array = _vector(field, value)
    if array.size and array.dtype.kind not in "biu":
        raise ValueError(f"{field} must hold booleans (or 0/1 integers); got dtype {array.dtype}")
    if array.dtype.kind in "iu" and ((array != 0) & (array != 1)).any():
        index = _first((array != 0) & (array != 1))
        raise ValueError(f"{field}[{index}] = {array[index]}; it must be 0 or 1 (or a boolean)")
    return array.astype(bool)


def _names(field: str, value: Any, length: int, counted: str) -> Optional[tuple]:
    if value is None:
        return None
    if isinstance(value, np.ndarray) and value.ndim != 1:
        raise ValueError(f"{field} must be one-dimensional; got shape {value.shape}")
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"{field} must be a list of strings; got {type(value).__name__}")
    names = tuple(value.tolist() if isinstance(value, np.ndarray) else value)
    for index, name in enumerate(names):
        if not isinstance(name, str):
            raise ValueError(f"{field}[{index}] must be a string; got {name!r}")
    if len(names) != length:
        raise ValueError(f"{field} has {len(names)} names; the table has {length} {counted}")
    return names


def _positive_integer(field: str, value: Any) -> int:
    if isinstance(value, np.ndarray) and value.shape in ((), (1,)):
        value = value.reshape(())[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{field} must be a positive integer; got {value!r}")
    return int(value)


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


class TabularEnv:
    """A tabular MDP in the CSR form of the .npz file (module docstring), validated.

    Every array is copied and read-only, so a table's bytes, and with them its upload digest,
    cannot change after it is built. Errors are ValueErrors naming the field and the index.
    """

    def __init__(self, offsets, next_state, probability, reward, terminal, start, max_steps,
                 reward_per_step=None, state_names=None, action_names=None):
        start = _reals("start", start)
        if start.size == 0:
            raise ValueError("start must have one entry per state; it is empty")
        num_states = start.size
        offsets = _integers("offsets", offsets)
        pairs = offsets.size - 1
        if pairs < num_states or pairs % num_states:
            raise ValueError(f"offsets has {offsets.size} entries; it needs S*A + 1 for S = {num_states} "
                             f"states (len(start)) and A >= 1 actions")
        num_actions = pairs // num_states
        if offsets[0] != 0:
            raise ValueError(f"offsets[0] must be 0; got {offsets[0]}")
        empty = np.diff(offsets) <= 0
        if empty.any():
            p = _first(empty)
            raise ValueError(f"pair {p} (state {p // num_actions}, action {p % num_actions}) has no outcome: "
                             f"offsets[{p}] = {offsets[p]}, offsets[{p + 1}] = {offsets[p + 1]}; "
                             f"offsets must increase")
        next_state = _integers("next_state", next_state)
        num_outcomes = next_state.size
        if offsets[-1] != num_outcomes:
            raise ValueError(f"offsets[-1] = {offsets[-1]} must be the number of outcomes, "
                             f"len(next_state) = {num_outcomes}")
        probability = _reals("probability", probability)
        reward = _reals("reward", reward)
        terminal = _booleans("terminal", terminal)
        if reward_per_step is not None:
            reward_per_step = _reals("reward_per_step", reward_per_step)
        for field, array in (("probability", probability), ("reward", reward), ("terminal", terminal),
                             ("reward_per_step", reward_per_step)):
            if array is not None and array.size != num_outcomes:
                raise ValueError(f"{field} has {array.size} entries; next_state has {num_outcomes}")
        out_of_range = (next_state < 0) | (next_state >= num_states)
        if out_of_range.any():
            i = _first(out_of_range)
            raise ValueError(f"next_state[{i}] = {next_state[i]} is out of range [0, {num_states})")
        not_probability = (probability < 0) | (probability > 1)
        if not_probability.any():
            i = _first(not_probability)
            raise ValueError(f"probability[{i}] = {probability[i]} is not in [0, 1]")
        sums = np.add.reduceat(probability, offsets[:-1])
        off = np.abs(sums - 1) > PROBABILITY_TOLERANCE
        if off.any():
            p = _first(off)
            raise ValueError(f"the probabilities of pair {p} (state {p // num_actions}, action {p % num_actions}; "
                             f"outcomes [{offsets[p]}, {offsets[p + 1]})) sum to {sums[p]!r}, not 1 "
                             f"(tolerance {PROBABILITY_TOLERANCE})")
        if (start < 0).any():
            i = _first(start < 0)
            raise ValueError(f"start[{i}] = {start[i]} is negative")
        if abs(start.sum() - 1) > PROBABILITY_TOLERANCE:
            raise ValueError(f"start sums to {start.sum()!r}, not 1 (tolerance {PROBABILITY_TOLERANCE})")

        self.offsets = _frozen(offsets)
        self.next_state = _frozen(next_state)
        self.probability = _frozen(probability)
        self.reward = _frozen(reward)
        self.terminal = _frozen(terminal)
        self.start = _frozen(start)
        self.max_steps = _positive_integer("max_steps", max_steps)
        self.reward_per_step = None if reward_per_step is None else _frozen(reward_per_step)
        self.state_names = _names("state_names", state_names, num_states, "states")
        self.action_names = _names("action_names", action_names, num_actions, "actions")

    @property
    def num_states(self) -> int:
        return self.start.size

    @property
    def num_actions(self) -> int:
        return (self.offsets.size - 1) // self.start.size

    @property
    def num_outcomes(self) -> int:
        return self.next_state.size

    # --- Gymnasium -----------------------------------------------------------------------

    @classmethod
    def from_p(cls, P, isd, max_steps, state_names=None, action_names=None) -> "TabularEnv":
        """From a Gymnasium toy-text `P`: P[s][a] = [(p, s_next, r, done), ...] (a fifth element,
        when present, is the outcome's reward_per_step). P and each P[s] are dicts keyed
        0..n-1 (ints, or the strings json.dump makes of them) or lists. `isd` is the start
        distribution (`start` in errors). States keep their ids: policy row s is Gymnasium's
        observation s."""
        states = _indexed(P, "P")
        if not states:
            raise ValueError("P has no states")
        num_actions = None
        offsets = [0]
        next_state, probability, reward, terminal, per_step = [], [], [], [], []
        with_per_step = False
        for s, actions in enumerate(states):
            actions = _indexed(actions, f"P[{s}]")
            if num_actions is None:
                num_actions = len(actions)
                if not num_actions:
                    raise ValueError("P[0] has no actions")
            elif len(actions) != num_actions:
                raise ValueError(f"P[{s}] has {len(actions)} actions; P[0] has {num_actions}")
            for a, outcomes in enumerate(actions):
                if isinstance(outcomes, (str, bytes)) or not isinstance(outcomes, Sequence):
                    raise ValueError(f"P[{s}][{a}] must be a list of outcomes; got {outcomes!r}")
                if not outcomes:
                    raise ValueError(f"P[{s}][{a}] has no outcome")
                for k, outcome in enumerate(outcomes):
                    p, s_next, r, done, rps = _outcome(outcome, f"P[{s}][{a}][{k}]")
                    probability.append(p)
                    next_state.append(s_next)
                    reward.append(r)
                    terminal.append(done)
                    per_step.append(rps if rps is not None else 0.0)
                    with_per_step |= rps is not None
                offsets.append(len(next_state))
        return cls(offsets, np.array(next_state, dtype=np.int64), np.array(probability, dtype=np.float64),
                   np.array(reward, dtype=np.float64), np.array(terminal, dtype=bool), isd, max_steps,
                   reward_per_step=np.array(per_step, dtype=np.float64) if with_per_step else None,
                   state_names=state_names, action_names=action_names)

    def to_p(self) -> dict:
        """Gymnasium's form: {s: {a: [(p, s_next, r, done), ...]}} with int keys (a fifth
        element, reward_per_step, when the table has them)."""
        next_state, probability = self.next_state.tolist(), self.probability.tolist()
        reward, terminal = self.reward.tolist(), self.terminal.tolist()
        per_step = None if self.reward_per_step is None else self.reward_per_step.tolist()
        offsets = self.offsets.tolist()
        P = {}
        for s in range(self.num_states):
            P[s] = {}
            for a in range(self.num_actions):
                p = s * self.num_actions + a
                P[s][a] = [(probability[i], next_state[i], reward[i], terminal[i])
                           + (() if per_step is None else (per_step[i],))
                           for i in range(offsets[p], offsets[p + 1])]
        return P

    # --- .npz ----------------------------------------------------------------------------

    def to_npz_bytes(self, compress: bool = False) -> bytes:
        """The .npz file's bytes: the same table gives the same bytes (and upload digest).
        Built member by member rather than with np.savez, whose zip entries carry the time."""
        # Members in the order of the coordinator's own writer (envs/table_environment.cc).
        arrays = [("offsets", self.offsets), ("next_state", self.next_state), ("probability", self.probability),
                  ("reward", self.reward)]
        if self.reward_per_step is not None:
            arrays.append(("reward_per_step", self.reward_per_step))
        arrays += [("terminal", self.terminal), ("start", self.start),
                   ("max_steps", np.array(self.max_steps, dtype=np.int64))]
        if self.state_names is not None:
            arrays.append(("state_names", np.array(self.state_names, dtype=np.str_)))
        if self.action_names is not None:
            arrays.append(("action_names", np.array(self.action_names, dtype=np.str_)))
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w") as archive:
            for name, array in arrays:
                member = io.BytesIO()
                np.lib.format.write_array(member, array, allow_pickle=False)
                info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
                info.create_system = 3  # Unix, whatever the platform: the bytes must not depend on it
                info.external_attr = 0o644 << 16  # zipfile would write 0o600 for 0
                archive.writestr(info, member.getvalue())
        return buffer.getvalue()

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> "TabularEnv":
        """Reads the .npz form, in any of the dtypes the coordinator reads (module docstring)."""
        try:
            archive = np.load(io.BytesIO(data), allow_pickle=False)
        except (ValueError, OSError, zipfile.BadZipFile) as error:
            raise ValueError(f"not an .npz file: {error}") from error
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ValueError("not an .npz file: it holds a single array (np.save); use np.savez")
        with archive:
            names = set(archive.files)
            missing = [name for name in _REQUIRED_NPZ if name not in names]
            if missing:
                raise ValueError(f".npz lacks the arrays {', '.join(missing)}; it has {', '.join(sorted(names))}")
            unknown = sorted(names - set(_REQUIRED_NPZ) - set(_OPTIONAL_NPZ))
            if unknown:
                raise ValueError(f".npz has unknown arrays {', '.join(unknown)}; "
                                 f"allowed: {', '.join(_REQUIRED_NPZ + _OPTIONAL_NPZ)}")
            arrays = {}
            for name in sorted(names):
                array = archive[name]
                allowed = _NPZ_DTYPES.get(name)
                if allowed is None:
                    if not (array.dtype.kind == "U" and array.dtype.str[0] == "<"
                            and 1 <= array.dtype.itemsize // 4 <= _NPZ_MAX_NAME_CHARS):
                        raise ValueError(f".npz array {name} must be a unicode array ('<U1' to "
                                         f"'<U{_NPZ_MAX_NAME_CHARS}'); got {array.dtype.str}")
                elif array.dtype.str not in allowed:
                    raise ValueError(f".npz array {name} must have dtype {allowed[0]} (or {', '.join(allowed[1:])}); "
                                     f"got {array.dtype.str}")
                elif array.dtype.kind == "b" and name != "terminal":
                    array = array.astype(np.int64)  # a bool array where numbers go counts as 0/1
                arrays[name] = array
        if arrays["max_steps"].shape not in ((), (1,)):
            raise ValueError(f".npz array max_steps must be 0-d or of shape [1]; got {arrays['max_steps'].shape}")
        return cls(**arrays)

    def save_npz(self, path, compress: bool = False) -> None:
        with open(path, "wb") as f:
            f.write(self.to_npz_bytes(compress=compress))

    # --- Gymnasium-P JSON ----------------------------------------------------------------

    def to_gym_json(self) -> str:
        """The Gymnasium-P JSON text, string keys as json.dump writes them; deterministic."""
        P = {str(s): {str(a): [list(outcome) for outcome in outcomes] for a, outcomes in actions.items()}
             for s, actions in self.to_p().items()}
        document = {"P": P, "isd": self.start.tolist(), "max_steps": self.max_steps}
        if self.state_names is not None:
            document["state_names"] = list(self.state_names)
        if self.action_names is not None:
            document["action_names"] = list(self.action_names)
        return json.dumps(document, allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_gym_json(cls, text) -> "TabularEnv":
        try:
            document = json.loads(text)
        except ValueError as error:
            raise ValueError(f"not JSON: {error}") from error
        if not isinstance(document, dict):
            raise ValueError("Gymnasium-P JSON must be an object with P, isd and max_steps")
        unknown = sorted(set(document) - set(_JSON_KEYS))
        if unknown:
            raise ValueError(f"unknown keys {', '.join(unknown)}; allowed: {', '.join(_JSON_KEYS)}")
        isd_key = "isd" if "isd" in document else "initial_state_distrib"
        missing = [key for key in ("P", isd_key, "max_steps") if key not in document]
        if missing:
            raise ValueError(f"Gymnasium-P JSON lacks {', '.join(missing)}")
        isd = document[isd_key]
        if not isinstance(isd, list) or not all(isinstance(x, (int, float)) for x in isd):
            raise ValueError(f"{isd_key} must be a list of numbers")
        return cls.from_p(document["P"], np.array(isd, dtype=np.float64), document["max_steps"],
                          state_names=document.get("state_names"), action_names=document.get("action_names"))

    def save_json(self, path) -> None:
        with open(path, "w", encoding="utf-8") as f:
            f.write(self.to_gym_json())

    # --- either file ---------------------------------------------------------------------

    @classmethod
    def load(cls, path) -> "TabularEnv":
        """Reads an .npz or Gymnasium-P .json file, chosen by its extension."""
        kind = table_file_kind(path)
        if kind is None:
            raise ValueError(f"'{path}': a table file ends in .npz or .json")
        with open(path, "rb") as f:
            data = f.read()
        try:
            return cls.from_npz_bytes(data) if kind == "npz" else cls.from_gym_json(data)
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from error

    def digest(self) -> str:
        """The upload digest of to_npz_bytes(): "sha256:" and 64 hex digits."""
        return "sha256:" + hashlib.sha256(self.to_npz_bytes()).hexdigest()

    def __eq__(self, other) -> bool:
        if not isinstance(other, TabularEnv):
            return NotImplemented
        return (self.max_steps == other.max_steps and self.state_names == other.state_names
                and self.action_names == other.action_names
                and (self.reward_per_step is None) == (other.reward_per_step is None)
                and all(np.array_equal(getattr(self, name), getattr(other, name))
                        for name in ("offsets", "next_state", "probability", "reward", "terminal", "start",
                                     "reward_per_step")))

    def __repr__(self) -> str:
        return (f"TabularEnv(states={self.num_states}, actions={self.num_actions}, "
                f"outcomes={self.num_outcomes}, max_steps={self.max_steps})")


def table_file_kind(path) -> Optional[str]:
    """"npz" or "json" for a table file's name, else None."""
    extension = os.path.splitext(os.fspath(path))[1].lower()
    return {".npz": "npz", ".json": "json"}.get(extension)


def _indexed(container, where: str) -> list:
    """P or P[s] as a list: a list as is, a dict keyed exactly 0..n-1 (ints or digit strings)."""
    if isinstance(container, Mapping):
        by_index = {}
        for key in container:
            index = key if isinstance(key, numbers.Integral) and not isinstance(key, bool) else None
            if isinstance(key, str) and key.isdigit() and str(int(key)) == key:
                index = int(key)
            if index is None:
                raise ValueError(f"{where} has key {key!r}; keys are 0, 1, ... (ints or their strings)")
            if index in by_index:
                raise ValueError(f"{where} has key {index} twice")
            by_index[int(index)] = container[key]
        missing = [i for i in range(len(by_index)) if i not in by_index]
        if missing:
            raise ValueError(f"{where} has {len(by_index)} keys but not {missing[0]}; keys must be 0..{len(by_index) - 1}")
        return [by_index[i] for i in range(len(by_index))]
    if isinstance(container, (str, bytes)) or not isinstance(container, Sequence):
        raise ValueError(f"{where} must be a dict or a list; got {type(container).__name__}")
    return list(container)


def _real(value) -> bool:
    return isinstance(value, (numbers.Real, np.bool_))  # a boolean counts as 0/1, as in the coordinator


def _outcome(outcome, where: str):
    if (isinstance(outcome, (str, bytes)) or not isinstance(outcome, Sequence)
            or len(outcome) not in (4, 5)):
        raise ValueError(f"{where} must be (probability, next_state, reward, done[, reward_per_step]); "
                         f"got {outcome!r}")
    p, s_next, r, done = outcome[:4]
    rps = outcome[4] if len(outcome) == 5 else None
    if not _real(p):
        raise ValueError(f"{where}: the probability must be a number; got {p!r}")
    if not isinstance(s_next, numbers.Integral) or isinstance(s_next, (bool, np.bool_)):
        raise ValueError(f"{where}: the next state must be an integer; got {s_next!r}")
    if not _real(r):
        raise ValueError(f"{where}: the reward must be a number; got {r!r}")
    if not (isinstance(done, (bool, np.bool_)) or (isinstance(done, numbers.Integral) and done in (0, 1))):
        raise ValueError(f"{where}: done must be true/false (or 0/1); got {done!r}")
    if rps is not None and not _real(rps):
        raise ValueError(f"{where}: reward_per_step must be a number; got {rps!r}")
    return float(p), int(s_next), float(r), bool(done), None if rps is None else float(rps)


def from_gymnasium(env, max_steps: Optional[int] = None) -> TabularEnv:
    """A TabularEnv from a Gymnasium toy-text environment (FrozenLake, CliffWalking, Taxi, ...),
    duck-typed: `env.unwrapped.P`, `env.unwrapped.initial_state_distrib` (or `isd`), and the
    step cap from `max_steps` or else `env.spec.max_episode_steps`. Gymnasium is not imported.
    Policy rows are then Gymnasium's observation ids."""
    unwrapped = getattr(env, "unwrapped", env)
    P = getattr(unwrapped, "P", None)
    if P is None:
        raise ValueError("the environment has no P (env.unwrapped.P): it is not a tabular toy-text env")
    isd = getattr(unwrapped, "initial_state_distrib", None)
    if isd is None:
        isd = getattr(unwrapped, "isd", None)
    if isd is None:
        raise ValueError("the environment has neither initial_state_distrib nor isd")
    if max_steps is None:
        max_steps = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    if max_steps is None:
        raise ValueError("give max_steps: the environment's spec has no max_episode_steps")
    return TabularEnv.from_p(P, isd, max_steps)


def to_gymnasium_policy(policy, greedy: bool = False) -> np.ndarray:
    """A job's policy for a Gymnasium environment. Row s is state s in the table's own order,
    which for a Gymnasium toy-text environment (and a table from from_gymnasium or from_p of
    its P) is its observation id, so `policy[obs]` is the action distribution to sample from.
    Returns the float64 [states, actions] array as is, or with greedy=True the greedy action of
    each state (int64 [states]; the lowest action id on ties, as the coordinator's greedy)."""
    array = np.asarray(policy, dtype=np.float64)
    if array.ndim != 2 or 0 in array.shape:
        raise ValueError(f"a policy is a [states, actions] array; got shape {array.shape}")
    return np.argmax(array, axis=1).astype(np.int64) if greedy else array
