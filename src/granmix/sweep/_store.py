"""The store of a sweep: the run layer's :class:`~granmix.runs.Store`, one record per grid point.

For ``--out results.nc`` the store is the folder ``results.nc.points/``::

    spec.json                       the spec (canonical JSON), its hash and the layout
    theory-<hash>.npz               the theory over the whole grid (one chunk)
    theory-<hash>-<start>-<stop>.npz  or, for a grid streamed in chunks, the theory of
                                    the points start..stop-1 (granmix.sweep._stream)
    dsmc-<hash>-<index>.json        one finished DSMC point each (its task key inside)
    events.log                      one line per run started and per point stored
    lock                            held (flock) while a sweep writes here

Every file is written atomically, so a crash or ``kill -9`` leaves each point
either stored completely or not at all; a new run computes only the points
without a sound record of the same task (see :mod:`granmix.runs._store`).  Only
the process that runs the sweep writes here (workers return their results to it).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from granmix.errors import StoreError
from granmix.runs import Store

__all__ = ["PointStore", "StoreError", "store_path"]


def store_path(out) -> Path:
    """The store folder of the output file ``out``."""
    out = Path(out)
    return out.with_name(out.name + ".points")


class PointStore(Store):
    """Finished points of one spec, kept next to the output file."""

    def __init__(self, root, spec_hash: str):
        super().__init__(root, spec_hash)
        self._pattern = re.compile(rf"^dsmc-{re.escape(spec_hash)}-(\d+)\.json$")

    @classmethod
    def open(cls, out, spec, *, force: bool = False) -> PointStore:
        """Open (or create) the store of ``out`` for ``spec`` and lock it (see
        :meth:`granmix.runs.Store.open`)."""
        out = Path(out)
        foreign = _output_hash(out) if out.exists() else None
        return super().open(store_path(out), spec.hash,
                            {"spec": spec.data, "source": spec.source},
                            force=force, foreign=foreign, what="out")

    # -------------------------------------------------------------- theory
    @property
    def theory_name(self) -> str:
        return f"theory-{self.hash}"

    def has_theory(self, check=None) -> bool:
        return self.load_theory(check) is not None

    def save_theory(self, arrays: dict):
        self.save_arrays(self.theory_name, arrays)
        self.log(f"theory {self.run_id}")

    def load_theory(self, check=None) -> dict | None:
        return self.load_arrays(self.theory_name, check)

    # ---------------------------------------------------------------- DSMC
    def point_name(self, index: int) -> str:
        return f"dsmc-{self.hash}-{int(index):08d}"

    def done(self) -> set[int]:
        """Flat indices of the stored DSMC points (sound or not)."""
        out = set()
        for name in os.listdir(self.root):
            m = self._pattern.match(name)
            if m:
                out.add(int(m.group(1)))
        return out

    def save_point(self, task, record: dict) -> dict:
        """Store the record of ``task`` (its label: the flat index) atomically, log it."""
        entry = self.put(self.point_name(task.label), task, record, index=int(task.label),
                         run=self.run_id)
        self.log(f"stored {int(task.label)} {self.run_id}")
        return entry

    def load_point(self, index: int, task=None, check=None) -> dict | None:
        """The stored entry of point ``index`` (of ``task`` where given: None if it is the
        record of another task), or None (with a RecordWarning if it fails its checks)."""
        from granmix._records import read_record

        def full_check(entry):
            if int(entry["index"]) != int(index):
                raise ValueError(f"the record is of point {entry['index']}")
            return check is None or check(entry)
        if task is not None:
            return self.get(self.point_name(index), task, full_check)
        return read_record(self.path(self.point_name(index)), full_check)


def is_sweep_output(out: Path) -> bool:
    """An ``overwrite`` test (:func:`granmix._atomic.check_writable`): the existing
    ``out`` is empty or a netCDF file of a granmix sweep (it has a spec hash)."""
    try:
        if Path(out).stat().st_size == 0:
            return True
    except OSError:
        return False
    return _output_hash(Path(out)) != "unknown"


def is_sweep_table(path: Path) -> bool:
    """An ``overwrite`` test for a sweep's CSV table: empty, or its header (the
    ``index`` column, the axes, then result columns ending in ``_success``)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            first = fh.readline(1 << 16)
    except OSError:
        return False
    return first.strip() == "" or (first.startswith("index,") and "_success" in first)


def _output_hash(out: Path) -> str | None:
    try:
        import h5netcdf

        with h5netcdf.File(out, "r") as fh:
            value = fh.attrs.get("spec_hash")
    except Exception:  # not ours, unreadable: treat as foreign
        return "unknown"
    if isinstance(value, bytes):
        value = value.decode()
    # a netCDF without granmix's spec hash is not ours either
    return "unknown" if value is None else str(value)
