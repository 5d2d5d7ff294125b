"""Where tasks run: this process, local processes, or an existing Dask cluster.

Every executor takes a module-level function and an iterable of tasks and
yields ``(task, result)`` pairs as tasks finish, in whatever order; the
runner (:func:`granmix.runs.run_tasks`) stores each one at once.  Tasks are
drawn from the iterable as the executor needs them (at most a few per worker
in flight), so a stream of 10^8 tasks runs in bounded memory.  A task's
result depends only on the task (mixture, heating, run size and seed), so the
executor never changes the numbers.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
from collections.abc import Callable, Iterable, Iterator

__all__ = ["LocalExecutor", "DaskExecutor", "make_executor", "default_workers"]

#: tasks submitted ahead per worker (the rest wait in the caller's iterable)
IN_FLIGHT = 4


def default_workers() -> int:
    """The cores this process may use."""
    from granmix._procs import available_cores

    return available_cores()


def _start_worker(initializer=None, *initargs):
    """Worker processes leave Ctrl-C to the parent, which stops them, and exit when the
    parent dies; then ``initializer(*initargs)`` where given."""
    from granmix._procs import worker_initializer

    worker_initializer()
    if initializer is not None:
        initializer(*initargs)


class LocalExecutor:
    """Local processes (``spawn``), or this process when ``workers == 1``.

    ``cap``: more workers than cores are capped, with a warning (right for tasks whose
    results do not depend on the pool's size; a DSMC run's replicas pass False).
    ``initializer(*initargs)`` runs first in every worker process.
    """

    def __init__(self, workers: int | None = None, *, cap: bool = True, initializer=None,
                 initargs: tuple = ()):
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1:
            from granmix.errors import ParameterError

            raise ParameterError(f"workers: must be >= 1, got {self.workers}")
        from granmix._procs import checked_workers

        if cap:
            self.workers = checked_workers(self.workers)
        self._initargs = (initializer, *initargs)

    def describe(self, n_tasks: int | None = None) -> str:
        used = self.workers if n_tasks is None else max(1, min(self.workers, n_tasks))
        if used == 1:
            return "this process"
        return f"{used} local processes"

    def run(self, fn: Callable, tasks: Iterable, *args, poll: Callable | None = None,
            in_process: bool = True) -> Iterator[tuple]:
        """``(task, fn(task, *args))`` as tasks finish.  ``poll()`` is called about every
        0.2 s while the workers compute; ``in_process=False`` uses a process even for a
        single task."""
        tasks = iter(tasks)
        first = list(itertools.islice(tasks, 2))
        if not first:
            return
        if in_process and (self.workers == 1 or len(first) == 1):
            for task in itertools.chain(first, tasks):
                yield task, fn(task, *args)
            return
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        from granmix.errors import WorkerError

        pool = ProcessPoolExecutor(max_workers=self.workers,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_start_worker, initargs=self._initargs)
        tasks = itertools.chain(first, tasks)
        futures = {}
        clean = False
        try:
            for task in itertools.islice(tasks, IN_FLIGHT * self.workers):
                futures[pool.submit(fn, task, *args)] = task
            while futures:
                finished, _ = wait(futures, timeout=None if poll is None else 0.2,
                                   return_when=FIRST_COMPLETED)
                if poll is not None:
                    poll()
                for fut in finished:
                    task = futures.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        raise WorkerError() from None
                    yield task, result
                for task in itertools.islice(tasks, len(finished)):
                    futures[pool.submit(fn, task, *args)] = task
            clean = True
        finally:
            if clean:
                pool.shutdown(wait=True)
            else:
                # interrupted or failed: drop queued points and stop the running ones
                procs = list(getattr(pool, "_processes", {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for proc in procs:
                    if proc.is_alive():
                        proc.terminate()
                for proc in procs:
                    proc.join(timeout=5)

    def close(self):
        pass


class DaskExecutor:
    """An existing Dask distributed cluster, reached through a ``Client``."""

    def __init__(self, client, owns: bool = False):
        self.client = client
        self.owns = owns

    @classmethod
    def connect(cls, scheduler: str | None = None, scheduler_file: str | None = None,
                timeout: float = 30.0) -> DaskExecutor:
        from granmix.errors import ParameterError

        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise ParameterError("connect-timeout", f"must be a number of seconds > 0, got "
                                                    f"{timeout!r}")
        what = "scheduler-file" if scheduler_file is not None else "scheduler"
        target = scheduler_file if scheduler_file is not None else scheduler
        Client = distributed_module().Client
        if scheduler_file is not None:
            # read the file here: Client(scheduler_file=...) waits for a missing file
            # forever and fails on a bad one with an assertion
            scheduler = _scheduler_address(scheduler_file)
        try:
            client = Client(scheduler, timeout=timeout)
        except Exception as exc:  # noqa: BLE001 - any failure to connect: one line
            raise ParameterError(what, f"cannot reach the Dask scheduler at {target} within "
                                       f"{timeout:g} s ({type(exc).__name__}: {exc})") from None
        return cls(client, owns=True)

    def describe(self, n_tasks: int | None = None) -> str:
        try:
            n = len(self.client.scheduler_info()["workers"])
        except Exception:  # pragma: no cover - informational only
            n = "?"
        return f"Dask cluster {self.client.scheduler.address} ({n} workers)"

    def run(self, fn: Callable, tasks: Iterable, *args, poll=None,
            in_process: bool = True) -> Iterator[tuple]:
        as_completed = distributed_module().as_completed
        tasks = iter(tasks)
        first = list(itertools.islice(tasks, 1))
        if not first:
            return
        self.check_versions()
        window = IN_FLIGHT * max(1, self._n_workers())
        live = {}  # future key -> (future, task)
        count = itertools.count()

        def submit(batch):
            futures = []
            for task in batch:
                fut = self.client.submit(fn, task, *args, pure=False,
                                         key=f"granmix-task-{getattr(task, 'key', '')}-"
                                             f"{next(count)}")
                live[fut.key] = (fut, task)
                futures.append(fut)
            return futures

        pending = as_completed(submit(itertools.chain(first, itertools.islice(tasks, window - 1))),
                               with_results=True)
        done = False
        try:
            for fut, result in pending:
                yield live.pop(fut.key)[1], result
                for new in submit(itertools.islice(tasks, 1)):
                    pending.add(new)
            done = True
        finally:
            if not done:
                self.client.cancel([fut for fut, _ in live.values()])

    def _n_workers(self) -> int:
        try:
            return len(self.client.scheduler_info()["workers"])
        except Exception:  # noqa: BLE001 - a guess is enough for the window
            return 1

    def check_versions(self):
        """Refuse workers that run another granmix version (the numbers could differ)."""
        from granmix import __version__
        from granmix.errors import ParameterError

        versions = self.client.run(_granmix_version)
        other = {addr: v for addr, v in versions.items() if v != __version__}
        if other:
            addr, version = next(iter(other.items()))
            raise ParameterError(f"scheduler: {len(other)} worker(s) run granmix {version} "
                                 f"(e.g. {addr}), this is granmix {__version__}; install the "
                                 f"same version on the cluster")

    def close(self):
        if self.owns:
            self.client.close()


def _scheduler_address(path) -> str:
    """The address in a Dask scheduler file; ParameterError if it is missing or malformed."""
    import json

    from granmix.errors import ParameterError

    try:
        with open(path, encoding="utf-8") as fh:
            data = json.loads(fh.read())
    except FileNotFoundError:
        raise ParameterError("scheduler-file", f"{path} does not exist (start the scheduler "
                                               "with --scheduler-file first)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ParameterError("scheduler-file", f"{path} is not a Dask scheduler file "
                                               f"(JSON with an address): {exc}") from None
    address = data.get("address") if isinstance(data, dict) else None
    if not isinstance(address, str) or "://" not in address:
        raise ParameterError("scheduler-file", f"{path} has no scheduler address "
                                               "(expected JSON with \"address\": \"tcp://...\")")
    return address
def distributed_module():
    """The ``distributed`` package, imported on first use; one clear line where the
    optional Dask support (``pip install 'granmix[dask]'``) is not installed."""
    try:
        import distributed
    except ImportError:
        from granmix.errors import ParameterError

        raise ParameterError("scheduler: Dask cluster support is not installed; "
                             "pip install 'granmix[dask]'") from None
    return distributed


def _granmix_version():
    from granmix import __version__

    return __version__


def check_executor_options(scheduler=None, scheduler_file=None, client=None) -> None:
    """The cluster options' types, and at most one of them (ParameterError naming it):
    checked before a run starts, also where it turns out to need no cluster."""
    import os

    from granmix.errors import ParameterError, _short

    if scheduler is not None and not isinstance(scheduler, str):
        raise ParameterError("scheduler", f"give an address tcp://HOST:PORT, got "
                                          f"{_short(scheduler)}")
    if scheduler_file is not None and not isinstance(scheduler_file, (str, os.PathLike)):
        raise ParameterError("scheduler-file", f"give the path of a Dask scheduler file, got "
                                               f"{_short(scheduler_file)}")
    if client is not None and not callable(getattr(client, "submit", None)):
        raise ParameterError("client", f"give a dask.distributed Client, got "
                                       f"{type(client).__name__}")
    given = [name for name, value in (("scheduler", scheduler),
                                      ("scheduler-file", scheduler_file),
                                      ("client", client)) if value is not None]
    if len(given) > 1:
        raise ParameterError(given[0], f"give one of scheduler, scheduler-file and client, "
                                       f"not {' and '.join(given)}")


def make_executor(workers: int | None = None, scheduler: str | None = None,
                  scheduler_file: str | None = None, client=None, timeout: float = 30.0):
    """The executor asked for: a given Client, a scheduler address or file, or local."""
    check_executor_options(scheduler, scheduler_file, client)
    if client is not None:
        return DaskExecutor(client, owns=False)
    if scheduler is not None or scheduler_file is not None:
        return DaskExecutor.connect(scheduler, scheduler_file, timeout=timeout)
    return LocalExecutor(workers)
