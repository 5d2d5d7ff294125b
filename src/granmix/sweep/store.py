"""The per-point store of a sweep: one small file per finished point.

For ``--out results.nc`` the store is the folder ``results.nc.points/``::

    spec.json                       the spec (canonical JSON) and its hash
    theory-<hash>.npz               the theory over the whole grid
    dsmc-<hash>-<index>.json        one finished DSMC point each
    events.log                      one line per run started and per point stored
    lock                            held (flock) while a sweep writes here

Every file is written atomically (temporary file, fsync, rename), so a crash
or ``kill -9`` leaves each point either stored completely or not at all; a
new run computes only the points without a sound file.  Every point and the
theory carry a checksum (:mod:`granmix.records`): a truncated, corrupt,
edited or wrong-shape file is never used; it is reported
(:class:`~granmix.errors.RecordWarning`) and computed again.  Only the
process that runs the sweep writes here (workers return their results to it).
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import uuid
from pathlib import Path

from granmix.atomic import atomic_write_text
from granmix.errors import StoreError
from granmix.records import read_arrays, read_record, write_arrays, write_record

__all__ = ["PointStore", "StoreError", "store_path"]

def store_path(out) -> Path:
    """The store folder of the output file ``out``."""
    out = Path(out)
    return out.with_name(out.name + ".points")

class PointStore:
    """Finished points of one spec, kept next to the output file."""

    def __init__(self, root: Path, spec_hash: str):
        self.root = Path(root)
        self.hash = spec_hash
        self.run_id = uuid.uuid4().hex[:12]
        self._lock = None
        self._pattern = re.compile(rf"^dsmc-{re.escape(spec_hash)}-(\d+)\.json$")

    # ------------------------------------------------------------- opening
    @classmethod
    def open(cls, out, spec, *, force: bool = False) -> PointStore:
        """Open (or create) the store of ``out`` for ``spec`` and lock it.

        Refuses (:class:`StoreError`) when the store or the output file holds
        another spec, unless ``force``: then the old points are deleted.
        """
        out = Path(out)
        root = store_path(out)
        store = cls(root, spec.hash)
        root.mkdir(parents=True, exist_ok=True)
        store._acquire()
        try:
            store.remove_partial_writes()
            old = store.stored_hash()
            if old is None and out.exists():
                old = _output_hash(out)
            if old is not None and old != spec.hash:
                if not force:
                    raise StoreError(
                        f"out: {out} holds the results of a different spec (hash {old}, this "
                        f"spec {spec.hash}); use --force to discard them and start afresh, or "
                        f"choose another --out")
                store.clear()
            elif force:
                store.clear()
            atomic_write_text(root / "spec.json", json.dumps(
                {"hash": spec.hash, "spec": spec.data, "source": spec.source}, indent=1,
                sort_keys=True, default=str))
            store.log(f"run {store.run_id} pid {os.getpid()}")
        except BaseException:
            store.close()
            raise
        return store

    def _acquire(self):
        fh = open(self.root / "lock", "a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise StoreError(f"out: another granmix sweep is writing to {self.root}; wait for it "
                             f"to finish") from None
        self._lock = fh

    def close(self):
        if self._lock is not None:
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def stored_hash(self) -> str | None:
        try:
            return json.loads((self.root / "spec.json").read_text())["hash"]
        except (OSError, ValueError, KeyError):
            return None

    def remove_partial_writes(self):
        """Delete temporary files left by a run killed while writing (we hold the lock)."""
        for path in self.root.iterdir():
            if path.name.startswith(".") and path.name.endswith(".tmp"):
                path.unlink()

    def clear(self):
        """Delete every point and theory file (of any spec) and the log."""
        for path in self.root.iterdir():
            if (path.name.startswith(("dsmc-", "theory-", ".dsmc-", ".theory-"))
                    or path.name in ("spec.json", "events.log")):
                path.unlink()

    def log(self, line: str):
        """Append one line to events.log (O_APPEND: whole lines, never interleaved)."""
        fd = os.open(self.root / "events.log", os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, (line + "\n").encode())
        finally:
            os.close(fd)

    def events(self) -> list[str]:
        try:
            return (self.root / "events.log").read_text().splitlines()
        except FileNotFoundError:
            return []

    # -------------------------------------------------------------- theory
    @property
    def theory_file(self) -> Path:
        return self.root / f"theory-{self.hash}.npz"

    def has_theory(self, check=None) -> bool:
        """Whether a sound theory file is stored (a corrupt one warns and counts as none)."""
        return self.load_theory(check) is not None

    def save_theory(self, arrays: dict):
        write_arrays(self.theory_file, arrays)
        self.log(f"theory {self.run_id}")

    def load_theory(self, check=None) -> dict | None:
        """The stored theory arrays, or None (none stored, or it fails its checks)."""
        return read_arrays(self.theory_file, check)

    # ---------------------------------------------------------------- DSMC
    def point_file(self, index: int) -> Path:
        return self.root / f"dsmc-{self.hash}-{int(index):08d}.json"

    def done(self) -> set[int]:
        """Flat indices of the stored DSMC points."""
        out = set()
        for name in os.listdir(self.root):
            m = self._pattern.match(name)
            if m:
                out.add(int(m.group(1)))
        return out

    def save_point(self, index: int, record: dict):
        """Store one finished point atomically, then log it."""
        record = dict(record, index=int(index), run=self.run_id)
        write_record(self.point_file(index), record)
        self.log(f"stored {int(index)} {self.run_id}")

    def load_point(self, index: int, check=None) -> dict | None:
        """The stored point, or None (with a RecordWarning if its file fails its checks)."""
        def full_check(record):
            if int(record["index"]) != int(index):
                raise ValueError(f"the record is of point {record['index']}")
            return check is None or check(record)
        return read_record(self.point_file(index), full_check)

    def load_points(self, check=None) -> dict[int, dict]:
        """Every sound stored point (the others warn and are left out, to be run again)."""
        out = {}
        for i in sorted(self.done()):
            record = self.load_point(i, check)
            if record is not None:
                out[i] = record
        return out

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
