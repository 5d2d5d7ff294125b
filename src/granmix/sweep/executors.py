"""Where DSMC points run: local processes or an existing Dask cluster.

Both executors take the same module-level function and the same task dicts
and yield ``(task, result)`` pairs as points finish, in whatever order; the
sweep runner stores each one at once.  A point's result depends only on its
task (mixture, heating, run size and seed), so the executor never changes
the numbers.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator

__all__ = ["LocalExecutor", "DaskExecutor", "make_executor", "default_workers"]


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _ignore_interrupt():
    """Worker processes leave Ctrl-C to the parent, which stops them."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalExecutor:
    """Local processes (``spawn``), or this process when ``workers == 1``."""

    def __init__(self, workers: int | None = None):
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1:
            from granmix.mixture import ParameterError

            raise ParameterError(f"workers: must be >= 1, got {self.workers}")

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

        Client = distributed_module().Client
        try:
            if scheduler_file is not None:
                client = Client(scheduler_file=str(scheduler_file), timeout=timeout)
            else:
                client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            what = "scheduler-file" if scheduler_file is not None else "scheduler"
            target = scheduler_file if scheduler_file is not None else scheduler
            raise ParameterError(f"{what}: cannot reach the Dask scheduler at {target}: {exc}") \
                from None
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
