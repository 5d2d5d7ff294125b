"""A DSMC task, its seed and key, and the one record a finished task gives.

A :class:`Task` is one DSMC run: a *point* (anything with ``mixture()``,
``heating_object()`` and ``as_dict()``: a figure's :class:`~granmix.figures._model.Case`,
a sweep's :class:`~granmix.sweep._grid.GridPoint`, a point of the explorer), a
:class:`RunSize` and a seed.  Its seed comes from :func:`task_seed` (SHA-256 of
the point and a base seed), its key from :func:`task_key` (SHA-256 of the point,
the run size, the seed, the granmix version and the DSMC engine's source
fingerprint): the key names the task's stored record, so a changed engine or
version never reuses a record of the old one.

:func:`run_task` runs a task and returns its record (:data:`RECORD_FIELDS`):
plain JSON data, the same for the reproduction, sweeps and the explorer.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from granmix import __version__

__all__ = ["RunSize", "Task", "task_seed", "task_key", "engine_fingerprint", "run_task",
           "record_from_result", "no_steady_state_record", "record_check", "RECORD_FIELDS",
           "DEFAULT_ENGINE", "resolve_engine", "upgrade_record"]

#: the DSMC engine of :func:`run_task`
DEFAULT_ENGINE = "granmix.dsmc:simulate"


@dataclass(frozen=True)
class RunSize:
    """How long a DSMC task runs (see :func:`granmix.dsmc.simulate`)."""

    particles: int
    collisions: float
    burn_in: float | None = None

    def as_dict(self) -> dict:
        return asdict(self)


#: the spelling of 0.1 for the quantities renamed since (labels.VOCABULARY): seeds and
#: keys hash a point in it, so that a point keeps its seed and its stored record
_SEED_SPELLING = {"diameter_ratio": "size_ratio", "number_density_ratio": "density_ratio",
                  "number_density": "density"}


def _stable(value):
    """``value`` with its dict keys in the spelling of :data:`_SEED_SPELLING`."""
    if isinstance(value, dict):
        return {_SEED_SPELLING.get(k, k): _stable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_stable(v) for v in value]
    return value


def task_seed(point: dict, base_seed: int) -> int:
    """The seed of a task: SHA-256 of the point's description and ``base_seed``, 31 bits.

    The same point with the same base seed has the same seed wherever it is run
    (a figure, a sweep, the explorer); another point or base seed another seed.
    """
    text = json.dumps({"case": _stable(point), "seed": int(base_seed)}, sort_keys=True)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little") & 0x7FFFFFFF


@functools.lru_cache(maxsize=1)
def engine_fingerprint() -> str:
    """SHA-256 of the DSMC engine's source files (empty if the engine is not there).

    Part of every task key, so that a changed engine at the same granmix version
    (a development tree) does not reuse records the old engine computed.
    """
    folder = Path(__file__).resolve().parent.parent / "dsmc"
    digest = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest() if folder.is_dir() else ""


def task_key(point: dict, size: RunSize, seed: int, version: str = __version__,
             engine: str | None = None) -> str:
    """The key of a task's record: SHA-256 of the point, the run size, the seed, the
    granmix version and the engine's source fingerprint."""
    text = json.dumps({"case": _stable(point), "settings": size.as_dict(), "seed": int(seed),
                       "granmix": version,
                       "engine": engine_fingerprint() if engine is None else engine},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Task:
    """One DSMC run: a point, its run size and its seed (``label``: the caller's name
    for it, e.g. a sweep's flat index; it changes no number)."""

    point: object
    size: RunSize
    seed: int
    label: object = None
    key: str = field(default="", compare=False)

    def __post_init__(self):
        if not self.key:
            object.__setattr__(self, "key", task_key(self.point.as_dict(), self.size,
                                                     self.seed))

    @classmethod
    def seeded(cls, point, size: RunSize, base_seed: int, label=None) -> Task:
        """The task of ``point`` with its seed from ``base_seed`` (:func:`task_seed`)."""
        return cls(point, size, task_seed(point.as_dict(), base_seed), label)

    def entry(self, record: dict) -> dict:
        """What the store keeps for this task: its key, description and record."""
        return {"key": self.key, "granmix": __version__, "case": self.point.as_dict(),
                "settings": self.size.as_dict(), "seed": int(self.seed), "result": record}


def resolve_engine(engine):
    """The function named ``"module:function"`` (a callable is returned as it is)."""
    if callable(engine):
        return engine
    module, _, attr = str(engine).partition(":")
    return getattr(importlib.import_module(module), attr)


#: fields of a task's record: name -> kind ("float", "int", "species", "pairs", ...)
RECORD_FIELDS = {
    "temperature_ratio": "float", "temperature_ratio_err": "float",
    "temperatures": "species", "temperatures_err": "species",
    "a2": "species", "a2_err": "species",
    "collisions_total": "int", "collision_counts": "pairs",
    "collisions_per_particle": "float",
    "wall_seconds": "float", "engine_wall_seconds": "float", "collisions_per_second": "float",
    "particles": "int", "collisions": "float", "seed": "int",
    "success": "bool", "message": "str",
}
#: what a field is where a record lacks it (records of granmix 0.1.x, test engines)
_MISSING = {"success": True, "message": "", "a2_err": None, "temperatures_err": None,
            "collisions_per_particle": float("nan"), "engine_wall_seconds": None}
#: record fields of granmix 0.1 -> their names now (labels.VOCABULARY)
_RENAMED_FIELDS = {"collisions_by_pair": "collision_counts",
                   "collisions_per_particle_measured": "collisions_per_particle"}


def upgrade_record(record: dict) -> dict:
    """A stored record of granmix 0.1 in today's field names (``collisions`` there was the
    total, ``collisions_per_particle`` the run length asked); others unchanged."""
    if "collisions_by_pair" not in record:
        return record
    out = {k: v for k, v in record.items()
           if k not in _RENAMED_FIELDS and k not in ("collisions", "collisions_per_particle")}
    for old, new in _RENAMED_FIELDS.items():
        if old in record:
            out[new] = record[old]
    if "collisions" in record:
        out["collisions_total"] = record["collisions"]
    if "collisions_per_particle" in record:
        out["collisions"] = record["collisions_per_particle"]
    return out


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def record_from_result(res, task: Task, wall: float) -> dict:
    """The record of a finished task from its ``DSMCResult``."""
    run = getattr(res, "run", res)  # an engine's result: grouped (DSMCResult) or flat
    pairs = np.asarray(run.collision_counts, dtype=float)  # (N, N): i-j at [i,j] and [j,i]
    return {
        "temperature_ratio": float(res.temperature_ratio),
        "temperature_ratio_err": float(res.temperature_ratio_err),
        "temperatures": _plain(res.temperatures),
        "temperatures_err": _plain(res.temperatures_err),
        "a2": _plain(res.a2),
        "a2_err": _plain(getattr(res, "a2_err", None)),
        "collisions_total": int(round((pairs.sum() + np.trace(pairs)) / 2)),
        "collision_counts": _plain(pairs),
        "collisions_per_particle": float(getattr(run, "collisions_per_particle",
                                                 float("nan"))),
        "wall_seconds": float(wall),
        "engine_wall_seconds": float(run.wall_seconds),
        "collisions_per_second": float(run.collisions_per_second),
        "success": bool(getattr(res, "success", True)),
        "message": str(getattr(res, "message", "")),
        **_size_fields(task),
    }


def _size_fields(task: Task) -> dict:
    return {"particles": int(task.size.particles),
            "collisions": task.size.collisions, "seed": int(task.seed),
            "key": task.key}


def no_steady_state_record(n: int, task: Task, message: str) -> dict:
    """The record of a task DSMC does not run because it has no steady state."""
    nan = float("nan")
    return {"temperature_ratio": nan, "temperature_ratio_err": nan,
            "temperatures": [nan] * n, "temperatures_err": [nan] * n, "a2": [nan] * n,
            "a2_err": [nan] * n, "collisions_total": 0,
            "collision_counts": [[0.0] * n for _ in range(n)],
            "collisions_per_particle": nan, "wall_seconds": 0.0,
            "engine_wall_seconds": 0.0, "collisions_per_second": 0.0, "success": False,
            "message": message, **_size_fields(task)}


def complete_record(record: dict, task: Task) -> dict:
    """``record`` (of any engine) as plain data, with the task's run size, seed and key."""
    return {**_plain(record), **_size_fields(task)}


def run_task(task: Task, engine=DEFAULT_ENGINE, progress=False) -> dict:
    """Run one task with the DSMC ``engine`` (``"module:function"`` or a function with the
    signature of :func:`granmix.dsmc.simulate`) and return its record.

    A point without a steady state gives a record with ``success=False`` and NaN values.
    ``progress`` is passed to the engine.
    """
    from granmix.errors import NoSteadyStateError, ParameterError

    if not isinstance(task, Task):
        raise ParameterError("task", f"give a granmix.runs.Task, got {type(task).__name__}")
    simulate = resolve_engine(engine)
    mixture = task.point.mixture()
    kwargs = dict(particles=task.size.particles, collisions=task.size.collisions,
                  burn_in=task.size.burn_in, seed=task.seed, workers=1, progress=progress)
    start = time.perf_counter()
    try:
        res = simulate(mixture, task.point.heating_object(), **kwargs)
    except NoSteadyStateError as exc:
        return no_steady_state_record(mixture.n_species, task, str(exc))
    return record_from_result(res, task, time.perf_counter() - start)


def record_check(n: int | None = None):
    """The shape a stored entry (:meth:`Task.entry`) must have: its result's values of
    the kinds of :data:`RECORD_FIELDS`, per-species lists of ``n`` values where given."""
    def check(entry):
        res = entry["result"]
        int(entry["seed"])
        for name in ("temperature_ratio", "temperature_ratio_err"):
            float(res[name])
        if n is None:
            return isinstance(res, dict)
        for name, kind in RECORD_FIELDS.items():
            value = res.get(name, _MISSING.get(name))
            if value is None and name in _MISSING:
                continue
            if kind == "species" and len(value) != n:
                raise ValueError(f"{name} has {len(value)} values for {n} species")
            if kind == "pairs" and np.asarray(value).shape != (n, n):
                raise ValueError(f"{name} has shape {np.asarray(value).shape}, expected "
                                 f"({n}, {n})")
            if kind in ("float", "int"):
                float(value)
        return True
    return check
