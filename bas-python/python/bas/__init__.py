"""Binary Action Search from Python: decide with the runtime's own code, check and train
from numpy arrays, pandas DataFrames, CSV files or Minari datasets, export blobs and C
headers.

    import bas
    problem = bas.Problem.load("swing-up.toml")
    report = bas.check(problem, data)          # coverage, as bas-trainer check --json
    policy = bas.train(problem, data)          # a bas.Policy
    action = policy.decide(obs)                # bas-runtime's Controller, bit for bit
    policy.save("pendulum.bas")

Every error is a `bas.BasError` (`SpecError`, `DataError`, `BlobError`, `DecideError`)
carrying the Rust error's one line. No state is global: each `Policy` owns its blob and
its controller.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple, Union

import numpy as np

from . import _bas
from ._bas import BasError, BlobError, DataError, DecideError, SpecError

__all__ = [
    "BasError",
    "BlobError",
    "DataError",
    "DecideError",
    "Policy",
    "Problem",
    "SpecError",
    "check",
    "read",
    "train",
]

PathLike = Union[str, "os.PathLike[str]"]


def _write_atomic(path: PathLike, data: bytes) -> None:
    """Writes `data` to `path` through a temporary file in the same folder, so that a
    failure leaves neither a partial file nor the temporary one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


class Problem:
    """A problem spec (the TOML that `bas-trainer train --spec` reads): state and action
    variables with their bounds, the architecture, the learner and the controller."""

    def __init__(self, native: "_bas._Problem"):
        self._native = native

    @classmethod
    def from_toml(cls, text: str, file: str = "<string>") -> "Problem":
        """Reads a spec from TOML text; `file` names it in errors. Raises `SpecError`."""
        return cls(_bas._Problem.from_toml(text, file))

    @classmethod
    def load(cls, path: PathLike) -> "Problem":
        """Reads a spec file. Raises `SpecError` (or `OSError` if it cannot be read)."""
        return cls.from_toml(Path(path).read_text(encoding="utf-8"), str(path))

    def to_toml(self) -> str:
        """The spec as TOML; `Problem.from_toml` reads it back equal."""
        return self._native.to_toml()

    @property
    def name(self) -> str:
        """The problem's name (the blob's domain)."""
        return self._native.name

    @property
    def state_names(self) -> List[str]:
        """State variable names, in the policy's order."""
        return self._native.state_names

    @property
    def action_names(self) -> List[str]:
        """Action variable names, in the policy's order."""
        return self._native.action_names

    @property
    def states(self) -> List[Dict[str, Any]]:
        """Each state variable: name, unit (or None) and bounds [lo, hi]."""
        return [{"name": n, "unit": u, "bounds": list(b)} for n, u, b in self._native.states()]

    @property
    def actions(self) -> List[Dict[str, Any]]:
        """Each action variable: name, unit (or None), range [lo, hi] and bits."""
        return [
            {"name": n, "unit": u, "range": list(r), "bits": bits}
            for n, u, r, bits in self._native.actions()
        ]

    def action_set(self) -> Tuple[str, List[List[float]]]:
        """What random data should be drawn from, as the trainer draws it: ("grid", the
        values of each variable) or ("listed", the action vectors)."""
        return self._native.action_set()

    def columns(self) -> List[str]:
        """The columns of a transitions table for this problem, in Gymnasium's order."""
        s, a = self.state_names, self.action_names
        return (["episode", *s, *a, "reward"] + [f"next_{n}" for n in s]
                + ["terminated", "truncated"])

    def __repr__(self) -> str:
        return (f"Problem({self.name!r}, states={self.state_names}, "
                f"actions={self.action_names})")


class Policy:
    """A policy blob and bas-runtime's `Controller` over it.

    Every decision is the runtime's own (the code a microcontroller runs), bit for bit.
    A batch is decided row by row with this one controller, in order, as firmware calls
    it each period (only the AAM controller keeps state between calls; `reset` forgets
    it)."""

    def __init__(self, native: "_bas._Policy", problem: Optional[Problem] = None):
        self._native = native
        #: The spec the policy was trained from (names, units, bounds), if known.
        self.problem = problem
        #: What `bas.train` reported (iterations, samples, warnings), if it made this policy.
        self.report: Optional[Dict[str, Any]] = None

    @classmethod
    def from_bytes(cls, blob: bytes, problem: Optional[Problem] = None) -> "Policy":
        """Checks `blob` (sizes, CRC) as the firmware does. Raises `BlobError`.
        `problem`, if given, supplies names, units and bounds for `info` and `c_header`."""
        return cls(_bas._Policy.from_bytes(bytes(blob)), problem)

    @classmethod
    def load(cls, path: PathLike, problem: Optional[Problem] = None) -> "Policy":
        """Reads and checks a blob file. Raises `BlobError` (or `OSError`)."""
        return cls(_bas._Policy.from_bytes(Path(path).read_bytes(), str(path)), problem)

    @property
    def state_dim(self) -> int:
        """State variables the policy reads."""
        return self._native.state_dim

    @property
    def action_dim(self) -> int:
        """Action variables the policy writes."""
        return self._native.action_dim

    def _states(self, obs: Any) -> np.ndarray:
        x = np.asarray(obs)
        if x.dtype.kind not in "fiub":
            raise DecideError(f"states of dtype {x.dtype}: expected float32 or float64")
        # float64 -> float32 rounds to nearest, as the firmware's `as f32` does.
        x = np.ascontiguousarray(x, dtype=np.float32)
        if x.ndim not in (1, 2) or x.shape[-1] != self.state_dim:
            raise DecideError(
                f"states of shape {x.shape}: expected ({self.state_dim},) for one state or "
                f"(N, {self.state_dim}) for a batch")
        return x

    def decide(self, obs: Any, budget_cycles: Optional[int] = None) -> Any:
        """The action for one state (shape (state_dim,)) or each state of a batch (shape
        (N, state_dim)), float32 or float64: float32 actions of shape (action_dim,) or
        (N, action_dim).

        With `budget_cycles` (modelled Cortex-M4F cycles per decision), returns
        `(actions, bits, truncated)`: the bits resolved and whether the budget cut the
        decision short (uint8 and bool, a scalar per state). Raises `DecideError` for a
        state of the wrong length or with NaN or an infinity."""
        x = self._states(obs)
        if x.ndim == 1:
            action, bits, truncated = self._native.decide_one(x, budget_cycles)
            return action if budget_cycles is None else (action, bits, truncated)
        actions, bits, truncated = self._native.decide_batch(x, budget_cycles)
        return actions if budget_cycles is None else (actions, bits, truncated)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> Tuple[np.ndarray, None]:
        """Stable-Baselines3's `predict`: `(actions, None)`, so that
        `stable_baselines3.common.evaluation.evaluate_policy` runs this policy unchanged.
        A policy is deterministic and keeps no recurrent state; an `episode_start` that is
        set resets the controller (AAM's between-call state)."""
        if episode_start is not None and np.any(episode_start):
            self.reset()
        return self.decide(observation), None

    def reset(self) -> None:
        """Forgets between-call state (AAM's step and direction), as at an episode's start."""
        self._native.reset()

    def to_bytes(self) -> bytes:
        """The blob, as a microcontroller loads it."""
        return self._native.to_bytes()

    def save(self, path: PathLike) -> None:
        """Writes the blob to `path` (whole or not at all)."""
        _write_atomic(path, self.to_bytes())

    def c_header(self, name: str = "policy", source: str = "from Python") -> str:
        """The blob as a C header (`bas-trainer export --c`'s), symbols prefixed `name`."""
        native_problem = self.problem._native if self.problem is not None else None
        return self._native.c_header(name, source, native_problem)

    @property
    def info(self) -> Dict[str, Any]:
        """Dimensions, names, units, bounds, blob bytes and modelled cycles per query and
        per full decision; `inspect` holds `bas-trainer inspect --json`'s view."""
        info = json.loads(self._native.info_json())
        if self.problem is not None:
            info["states"] = self.problem.states
            info["actions"] = self.problem.actions
        else:
            info["states"] = [{"name": f"s{i}", "unit": None, "bounds": None}
                              for i in range(self.state_dim)]
            info["actions"] = [
                {"name": f"a{i}", "unit": None, "range": [a["lo"], a["hi"]], "bits": a["bits"]}
                for i, a in enumerate(info["inspect"]["actions"])]
        return info

    def __repr__(self) -> str:
        i = json.loads(self._native.info_json())
        return (f"Policy({i['domain']!r}, controller={i['controller']}, "
                f"{i['state_dim']} states, {i['action_dim']} actions, {i['blob_bytes']} bytes)")


# -------------------------------------------------------------------------------- data

_ARRAY_KEYS = {
    "observations": "observations",
    "actions": "actions",
    "rewards": "rewards",
    "next_observations": "next_observations",
    "terminated": "terminated",
    "terminations": "terminated",
    "truncated": "truncated",
    "truncations": "truncated",
    "episode_ids": "episode_ids",
}


def _columns_of_arrays(problem: Problem, data: Mapping[str, Any], source: str):
    """Gymnasium-style arrays -> the problem's named columns."""
    unknown = [k for k in data if k not in _ARRAY_KEYS]
    if unknown:
        raise DataError(f"{source}: unknown key '{unknown[0]}' (expected "
                        f"{', '.join(sorted(set(_ARRAY_KEYS)))})")
    arrays = {_ARRAY_KEYS[k]: v for k, v in data.items()}
    for k in ("observations", "actions", "rewards", "next_observations"):
        if k not in arrays:
            raise DataError(f"{source}: no '{k}' array")
    s, a = problem.state_names, problem.action_names

    def matrix(key: str, names: List[str]) -> np.ndarray:
        x = np.asarray(arrays[key], dtype=np.float64)
        if x.ndim == 1 and len(names) == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != len(names):
            raise DataError(f"{source}: {key} has shape {x.shape}, but the spec has "
                            f"{len(names)} ({', '.join(names)}): expected (N, {len(names)})")
        return x

    obs, act = matrix("observations", s), matrix("actions", a)
    nxt = matrix("next_observations", s)
    n = obs.shape[0]

    def vector(key: str, default: Optional[np.ndarray] = None) -> np.ndarray:
        if key not in arrays:
            if default is None:
                raise DataError(f"{source}: no '{key}' array")
            return default
        x = np.asarray(arrays[key], dtype=np.float64)
        if x.shape != (n,):
            raise DataError(f"{source}: {key} has shape {x.shape}, expected ({n},)")
        return x

    rewards = vector("rewards")
    terminated = vector("terminated", np.zeros(n))
    truncated = vector("truncated", np.zeros(n))
    # Without ids, an episode ends at each terminated or truncated row.
    ends = (terminated != 0) | (truncated != 0)
    default_ids = np.concatenate([[0], np.cumsum(ends[:-1])]).astype(np.float64) if n else np.zeros(0)
    episodes = vector("episode_ids", default_ids)
    for key, x in (("next_observations", nxt), ("actions", act)):
        if x.shape[0] != n:
            raise DataError(f"{source}: {key} has {x.shape[0]} rows, observations {n}")
    names = problem.columns()
    cols = ([episodes] + [obs[:, i] for i in range(len(s))] + [act[:, j] for j in range(len(a))]
            + [rewards] + [nxt[:, i] for i in range(len(s))] + [terminated, truncated])
    return names, cols


def _columns_of_table(items, source: str):
    names, cols = [], []
    for name, values in items:
        try:
            x = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError):
            raise DataError(f"{source}: column '{name}' is not numeric") from None
        if x.ndim != 1:
            raise DataError(f"{source}: column '{name}' has shape {x.shape}, expected one value per row")
        names.append(str(name))
        cols.append(x)
    return names, cols


def _minari_columns(problem: Problem, dataset: Any):
    """A Minari dataset's episodes as Gymnasium-style arrays (s from observations[:-1],
    s' from observations[1:])."""
    parts: Dict[str, List[np.ndarray]] = {k: [] for k in (
        "observations", "actions", "rewards", "next_observations", "terminated", "truncated",
        "episode_ids")}
    for ep in dataset.iterate_episodes():
        o = np.asarray(ep.observations, dtype=np.float64)
        if o.ndim == 1:
            o = o[:, None]
        t = len(ep.rewards)
        parts["observations"].append(o[:-1])
        parts["next_observations"].append(o[1:])
        parts["actions"].append(np.asarray(ep.actions, dtype=np.float64).reshape(t, -1))
        parts["rewards"].append(np.asarray(ep.rewards, dtype=np.float64))
        parts["terminated"].append(np.asarray(ep.terminations, dtype=np.float64))
        parts["truncated"].append(np.asarray(ep.truncations, dtype=np.float64))
        parts["episode_ids"].append(np.full(t, float(ep.id)))
    if not parts["rewards"]:
        raise DataError("Minari dataset: no episodes")
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    return _columns_of_arrays(problem, arrays, "Minari dataset")


def read(problem: Problem, data: Any) -> "_bas._Logged":
    """Reads `data` against `problem`, with the checks and messages of the CSV reader:

    - a CSV path (str or os.PathLike);
    - a dict of Gymnasium-style arrays: observations (N, states), actions (N, actions),
      rewards, next_observations, terminated, truncated (or Minari's terminations,
      truncations), episode_ids (optional: episodes then end at each terminated or
      truncated row);
    - a dict of columns named as the CSV's (episode, the spec's names, reward, next_*,
      terminated, truncated), or a pandas DataFrame of them;
    - a Minari dataset (anything with `iterate_episodes()`).

    A table's rows are reported as the CSV lines they would be (row 0 is line 2).
    Raises `DataError`."""
    native = problem._native
    if isinstance(data, (str, os.PathLike)):
        return _bas._Logged.from_csv(native, Path(data).read_bytes(), str(data))
    if hasattr(data, "iterate_episodes"):
        names, cols = _minari_columns(problem, data)
        source = "Minari dataset"
    elif hasattr(data, "columns") and hasattr(data, "items") and hasattr(data, "to_numpy"):
        source = "DataFrame"
        names, cols = _columns_of_table(data.items(), source)
    elif isinstance(data, Mapping):
        if "observations" in data:
            source = "arrays"
            names, cols = _columns_of_arrays(problem, data, source)
        else:
            source = "columns"
            names, cols = _columns_of_table(data.items(), source)
    else:
        raise DataError(f"data of type {type(data).__name__}: expected a CSV path, a dict of "
                        "arrays, a pandas DataFrame or a Minari dataset")
    return _bas._Logged.from_columns(native, names, cols, source)


def check(problem: Problem, data: Any) -> Dict[str, Any]:
    """The coverage report of `data` against `problem`, as `bas-trainer check --json`
    prints it: {"coverage": {rows, episodes, terminated, truncated, states, actions,
    grid_visited}, "ignored_columns": [...], "warnings": [...]}. Raises `DataError`."""
    return json.loads(read(problem, data).coverage_json(problem._native))


def _progress_callback(progress: Any) -> Optional[Callable[[int, int], None]]:
    if progress is None:
        return None
    if hasattr(progress, "update") and hasattr(progress, "n"):
        bar = progress  # a tqdm bar (or anything shaped as one)

        def call(done: int, total: int) -> None:
            if bar.total != total:
                bar.reset(total=total)
            bar.update(done - bar.n)

        return call
    if callable(progress):
        return progress
    raise TypeError("progress: expected a callable (done, total) or a tqdm bar")


def train(
    problem: Problem,
    data: Any,
    progress: Any = None,
    seed: int = 0,
    mirror: bool = False,
) -> Policy:
    """Trains `problem`'s policy on `data` (any form `bas.read` takes), as `bas-trainer
    train --spec --samples` does with the same seed: the same data give the same blob,
    byte for byte.

    `progress` is a callable `(done, total)` or a tqdm bar, called from the trainer as
    learning advances. `mirror` also learns from each transition's mirror image (-s, -a,
    r, -s'), for a plant symmetric under negating state and action (you vouch for it).
    Raises `SpecError`, `DataError` or `BasError`; the report is on `policy.report`."""
    logged = read(problem, data)
    blob, report = _bas.train(problem._native, logged, seed, mirror, _progress_callback(progress))
    policy = Policy.from_bytes(blob, problem)
    policy.report = json.loads(report)
    return policy
