"""Where DSMC points run: local processes or an existing Dask cluster.

Both executors take the same module-level function and the same task dicts
and yield ``(task, result)`` pairs as points finish, in whatever order; the
sweep runner stores each one at once.  A point's result depends only on its
task (mixture, heating, run size and seed), so the executor never changes
the numbers.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable, Iterable, Iterator

__all__ = ["LocalExecutor", "DaskExecutor", "make_executor", "default_workers"]


def default_workers() -> int:
    """The cores this process may use."""
    from granmix.procs import available_cores

    return available_cores()


def _ignore_interrupt():
    """Worker processes leave Ctrl-C to the parent, which stops them, and exit when the
    parent dies."""
    from granmix.procs import worker_initializer

    worker_initializer()


class LocalExecutor:
    """Local processes (``spawn``), or this process when ``workers == 1``."""

    def __init__(self, workers: int | None = None):
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1:
            from granmix.mixture import ParameterError

            raise ParameterError(f"workers: must be >= 1, got {self.workers}")
        from granmix.procs import checked_workers

        self.workers = checked_workers(self.workers)

    def describe(self, n_tasks: int | None = None) -> str:
        used = self.workers if n_tasks is None else max(1, min(self.workers, n_tasks))
        if used == 1:
            return "this process"
        return f"{used} local processes"

    def run(self, fn: Callable, tasks: list, *args) -> Iterator[tuple]:
        tasks = list(tasks)
        if not tasks:
            return
        if self.workers == 1 or len(tasks) == 1:
            for task in tasks:
                yield task, fn(task, *args)
            return
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(tasks)),
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_ignore_interrupt)
        futures = {}
        clean = False
        try:
            futures = {pool.submit(fn, task, *args): task for task in tasks}
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    yield futures[fut], fut.result()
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
        from granmix.mixture import ParameterError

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

    def run(self, fn: Callable, tasks: Iterable, *args) -> Iterator[tuple]:
        as_completed = distributed_module().as_completed
        tasks = list(tasks)
        if not tasks:
            return
        self.check_versions()
        futures = [self.client.submit(fn, task, *args, pure=False,
                                      key=f"granmix-sweep-{task.get('key', i)}")
                   for i, task in enumerate(tasks)]
        by_key = {fut.key: task for fut, task in zip(futures, tasks)}
        done = False
        try:
            for fut, result in as_completed(futures, with_results=True):
                yield by_key[fut.key], result
            done = True
        finally:
            if not done:
                self.client.cancel(futures)

    def check_versions(self):
        """Refuse workers that run another granmix version (the numbers could differ)."""
        from granmix import __version__
        from granmix.mixture import ParameterError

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

    from granmix.mixture import ParameterError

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
        from granmix.mixture import ParameterError

        raise ParameterError("scheduler: Dask cluster support is not installed; "
                             "pip install 'granmix[dask]'") from None
    return distributed


def _granmix_version():
    from granmix import __version__

    return __version__


def make_executor(workers: int | None = None, scheduler: str | None = None,
                  scheduler_file: str | None = None, client=None, timeout: float = 30.0):
    """The executor asked for: a given Client, a scheduler address or file, or local."""
    if client is not None:
        return DaskExecutor(client, owns=False)
    if scheduler is not None or scheduler_file is not None:
        return DaskExecutor.connect(scheduler, scheduler_file, timeout=timeout)
    return LocalExecutor(workers)
