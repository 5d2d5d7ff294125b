"""Run a sweep: the theory in vectorised calls, DSMC points as tasks of the run layer.

:func:`run_sweep` is what ``granmix sweep`` calls.  Each DSMC grid point becomes a
:class:`~granmix.runs.Task` (its point a :class:`~granmix.sweep._grid.GridPoint`,
its seed :func:`~granmix.runs.task_seed` of the point and the spec's root seed)
given to :func:`~granmix.runs.run_tasks`, which runs it with
:func:`~granmix.runs.run_task` in this process, in local worker processes or on
Dask workers, and stores each record at once.  The DSMC engine is named by a
``"module:function"`` string (:data:`DEFAULT_ENGINE`, ``granmix.dsmc:simulate``);
any function with the signature of :func:`granmix.dsmc.simulate` whose result has
the fields of ``DSMCResult`` can stand in for it (the hook the tests use).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from granmix.runs import (DEFAULT_ENGINE, Task, check_executor_options, make_executor,
                          record_check, run_task, run_tasks)
from granmix.sweep import _grid as grid_module
from granmix.sweep._grid import Grid, check_grid_memory, theory_shape_check
from granmix.sweep._spec import SweepSpec, load_spec
from granmix.sweep._store import PointStore, is_sweep_output, is_sweep_table, store_path

__all__ = ["run_sweep", "evaluate_point", "dsmc_tasks", "DEFAULT_ENGINE", "point_check",
           "theory_check"]

#: the task function of a sweep's DSMC points (the run layer's)
evaluate_point = run_task


def point_check(n: int):
    """The shape a stored DSMC point of ``n`` species must have."""
    return record_check(n)


def theory_check(spec):
    """The shapes the stored theory of ``spec`` must have."""
    return theory_shape_check(spec.shape, spec.n_species)


def dsmc_tasks(spec: SweepSpec, indices, grid: Grid | None = None):
    """The task of each flat index (drawn lazily): the point, the run size and its seed."""
    grid = grid or Grid(spec)
    size = spec.dsmc.size
    for i in indices:
        yield Task.seeded(grid.dsmc_point(int(i)), size, spec.dsmc.seed, label=int(i))


def _room(spec, chunk, out, csv_path, root) -> dict:
    """What a sweep writes, for :func:`granmix._atomic.check_free_space`: the netCDF
    file, the CSV table and the theory chunks not yet in the store folder ``root``."""
    from granmix.sweep._stream import disk_needs

    needs = disk_needs(spec, chunk, root)
    room = {out: (out.name, needs["netcdf"])}
    if csv_path is not None:
        room[csv_path] = (csv_path.name, needs["csv"])
    room[Path(root) / "theory"] = ("the theory chunks of the store", needs["store"])
    return room


def run_sweep(spec, out, *, workers: int | None = None, scheduler: str | None = None,
              scheduler_file: str | None = None, client=None, connect_timeout: float = 30.0,
              force: bool = False,
              progress: bool = False, csv=None, engine: str = DEFAULT_ENGINE,
              log=None, _chunk: int | None = None):
    """Run (or resume) the sweep ``spec`` and write its results to ``out``.

    Parameters
    ----------
    spec : :class:`SweepSpec` or the path of a spec file.
    out : the netCDF file to write; finished points are kept in
        ``<out>.points/`` (see :mod:`granmix.sweep._store`).
    workers : local processes for DSMC (default: every core this process may use).
        They are started with ``spawn``: a script that calls this must put its work
        under ``if __name__ == "__main__":``.
    scheduler, scheduler_file, client : run DSMC on an existing Dask cluster
        instead (address ``tcp://HOST:PORT``, a scheduler file, or a Client).
    connect_timeout : seconds to wait for the scheduler.
    force : discard the results of a different spec in ``out`` instead of refusing, and
        replace an ``out`` (or ``csv``) that is not a granmix sweep's file (refused, as
        OutputError, before anything is made).
    progress : show a progress bar on stderr.
    csv : also write a flat table to this path (True: ``out`` with suffix .csv).
    engine : the DSMC function, ``"module:function"``.
    log : callable taking one line of text for status messages (default: none).
    _chunk : grid points per chunk (default :data:`granmix.sweep._grid.CHUNK`); a grid of
        more points is streamed (:mod:`granmix.sweep._stream`).  For tests.

    Returns
    -------
    xarray.Dataset, as written to ``out``: in memory, or for a streamed grid opened
    lazily from ``out`` (:func:`open_results` with ``load=False``; close it when done).
    """
    from granmix.sweep._assemble import assemble, open_results, write_csv, write_netcdf
    from granmix.sweep._stream import write_streamed

    from granmix.errors import ParameterError

    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    if log is not None and not callable(log):
        raise ParameterError("log", f"give a function of one line of text, got "
                                    f"{type(log).__name__}")
    say = log or (lambda line: None)
    check_executor_options(scheduler, scheduler_file, client)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ParameterError("workers", f"must be an integer >= 1, got {workers!r}")
    if not (isinstance(connect_timeout, (int, float)) and not isinstance(connect_timeout, bool)
            and 0 < connect_timeout < float("inf")):
        raise ParameterError("connect_timeout", f"must be a number of seconds > 0, got "
                                                f"{connect_timeout!r}")
    if not (isinstance(engine, str) and ":" in engine) and not callable(engine):
        raise ParameterError("engine", f"give 'module:function' or a function, got "
                                       f"{engine!r}")
    if not isinstance(out, (str, os.PathLike)):
        raise ParameterError("out", f"give the path of the netCDF file, got "
                                    f"{type(out).__name__}")
    out = Path(out)
    chunk = grid_module.CHUNK if _chunk is None else int(_chunk)
    if chunk < 1:
        raise ValueError(f"_chunk must be >= 1, got {chunk}")
    streamed = spec.n_points > chunk
    check_grid_memory(spec, chunk)
    grid = Grid(spec)
    if csv is not None and not isinstance(csv, (bool, str, os.PathLike)):
        raise ParameterError("csv", f"give True, False or the path of the CSV table, got "
                                    f"{type(csv).__name__}")
    csv_path = None if not csv else (out.with_suffix(".csv") if csv is True else Path(csv))
    from granmix._atomic import (check_free_space, check_writable, remove_stale_temps,
                                 resolve_target)

    # the files the two paths name (symlinks followed; a name no file can have, such
    # as one with a NUL byte, refused here)
    out_target = resolve_target(out, "out")[0]
    if csv_path is not None and resolve_target(csv_path, "csv")[0] == out_target:
        raise ParameterError("csv", f"the CSV table would be written over the netCDF file "
                                    f"{out}; give --out a .nc name")

    # read back (resume, ownership); a file that is no sweep's output is refused
    # here, before its store folder is made, unless force
    check_writable(out, param="out", regular=True, overwrite=is_sweep_output, force=force)
    if csv_path is not None:
        check_writable(csv_path, param="csv", overwrite=is_sweep_table, force=force)
    if not spec.validated:
        # output the disk cannot hold is refused before every point is built, which
        # for a huge grid takes hours (and again below, with the store open)
        check_free_space(_room(spec, chunk, out, csv_path, store_path(out)), param="out")
        grid.validate()
    theory_ok = theory_check(spec)
    point_ok = point_check(spec.n_species)
    with PointStore.open(out, spec, force=force) as store:
        # temporary files of a run killed while writing (this run holds the store's lock)
        for path in (out, csv_path):
            if path is not None:
                remove_stale_temps(path)
        check_free_space(_room(spec, chunk, out, csv_path, store.root), param="out")
        if spec.theory and not streamed:
            if store.has_theory(theory_ok):
                say(f"theory: {spec.n_points} points already stored")
            else:
                start = time.perf_counter()
                store.save_theory(grid.theory())
                say(f"theory: {spec.n_points} points solved in {time.perf_counter() - start:.2f} s")
        wanted = grid.dsmc_indices()
        points = {}
        if len(wanted):
            # DSMC does not depend on the theory's closure: one run per physical point
            physical = grid.physical_indices(wanted)
            unique = sorted(set(int(i) for i in physical))
            entries, missing = {}, []
            for task in dsmc_tasks(spec, unique, grid):
                entry = store.load_point(task.label, task, point_ok)
                if entry is None:
                    missing.append(task)
                else:
                    entries[task.label] = entry
            say(f"DSMC: {len(unique)} points, {len(unique) - len(missing)} already stored, "
                f"{len(missing)} to run")
            if store.stale:
                say(f"DSMC: {store.stale} stored points of another DSMC engine, granmix "
                    "version or seed are run again")
            if missing:
                executor = make_executor(workers=workers, scheduler=scheduler,
                                         scheduler_file=scheduler_file, client=client,
                                         timeout=connect_timeout)
                _run_dsmc(store, missing, len(unique), executor, progress, engine, say,
                          entries)
            points = {int(i): entries[int(p)] for i, p in zip(wanted, physical)}
        if streamed:
            write_streamed(spec, grid, store, points, out, csv_path, chunk=chunk, say=say,
                           progress=progress)
            return open_results(out, load=False)
        ds = assemble(spec, store.load_theory(theory_ok) if spec.theory else None, points)
        write_netcdf(ds, out, force=True)  # its owner was checked at the start
        if csv_path is not None:
            write_csv(ds, csv_path, force=True)
    return ds


def _run_dsmc(store, missing, total, executor, progress, engine, say, entries):
    from tqdm.auto import tqdm

    say(f"DSMC on {executor.describe(len(missing))}")
    bar = tqdm(total=total, initial=total - len(missing), unit="point", desc="DSMC points",
               file=sys.stderr, disable=not progress, dynamic_ncols=True, smoothing=0.1)
    left = [len(missing)]

    def stored(task, entry, cached):
        entries[task.label] = entry
        left[0] -= 1
        bar.set_postfix(left=left[0], refresh=False)
        bar.update(1)

    try:
        bar.set_postfix(left=left[0])
        run_tasks(missing, store, executor, args=(engine,), fresh=True, on_result=stored,
                  put=store.save_point)
    finally:
        bar.close()
