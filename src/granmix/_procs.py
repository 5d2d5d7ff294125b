"""Worker processes that never outlive their parent, and how many of them to start.

Every process granmix starts (DSMC replicas, the points of a sweep or a
reproduction) calls :func:`exit_with_parent` first: a daemon thread checks
every ``interval`` seconds that the process that started it is still its
parent, and ends the worker at once (``os._exit``) when the parent is gone,
for example after ``kill -9`` of the parent.  Finished results are already
stored by the parent; a worker's unfinished point is simply run again by the
next run.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
import warnings

from granmix.errors import ParameterError, _short

__all__ = ["exit_with_parent", "worker_initializer", "available_cores", "checked_workers",
           "available_memory", "check_fits", "format_bytes", "Terminated",
           "interrupt_on_signals"]

#: exit status of a worker whose parent died
ORPHAN_EXIT = 75


def exit_with_parent(interval: float = 0.5) -> None:
    """End this process when its parent dies (a daemon thread polls the parent's pid).

    The parent is the process that started this one (``multiprocessing``'s
    record of it where there is one), so that a parent killed while this
    worker was still starting is noticed too.
    """
    import multiprocessing

    starter = multiprocessing.parent_process()
    parent = starter.pid if starter is not None and starter.pid else os.getppid()
    if os.getppid() != parent:
        os._exit(ORPHAN_EXIT)

    def watch():
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(ORPHAN_EXIT)

    threading.Thread(target=watch, name="granmix-exit-with-parent", daemon=True).start()


def worker_initializer() -> None:
    """Initializer of granmix's process pools: leave Ctrl-C to the parent (which stops the
    workers) and exit when the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    exit_with_parent()


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that it unwinds as after Ctrl-C (locks
    released, temporary files removed, the last checkpoint kept)."""


#: code a signal handler must not raise in: numba's Python callbacks from compiled code
#: (its constants are unpickled through one), which would turn the interrupt into a chain
#: of SystemErrors, that ``except Exception`` handlers catch as if a point had failed
_NO_RAISE_IN = (f"{os.sep}numba{os.sep}",)

#: seconds after which a signal that arrived in such a callback is delivered again
REDELIVER_SECONDS = 0.02


def _interrupt(signum, frame):
    if frame is not None and any(part in frame.f_code.co_filename for part in _NO_RAISE_IN):
        timer = threading.Timer(REDELIVER_SECONDS, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
        return
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def interrupt_on_signals() -> None:
    """SIGTERM raises :class:`Terminated` and SIGINT :class:`KeyboardInterrupt` where the
    main thread is, as the command line wants them, except inside numba's callbacks
    into Python: there the signal is delivered again ``REDELIVER_SECONDS`` later, once
    the compiled code has returned (a raise there is a SystemError traceback)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)
        signal.signal(signal.SIGINT, _interrupt)


def available_cores() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def checked_workers(workers: int, what: str = "processes") -> int:
    """``workers`` capped at the available cores, with a warning when capped.

    For pools whose results do not depend on their size (sweep and reproduction
    points): more processes than cores only cost memory.
    """
    cores = available_cores()
    if workers > cores:
        warnings.warn(f"workers: {_short(workers)} {what} requested, {cores} cores available; "
                      f"using {cores}", RuntimeWarning, stacklevel=2)
        return cores
    return workers


def available_memory() -> int | None:
    """Bytes of memory available to a new computation (MemAvailable of /proc/meminfo, or
    the GRANMIX_MEMORY_LIMIT environment variable in bytes where set and not empty,
    ``inf`` for no limit); None if unknown.  A limit that is no number of bytes is a
    ParameterError naming the variable, never ignored."""
    limit = os.environ.get("GRANMIX_MEMORY_LIMIT", "").strip()
    if limit:
        try:
            value = float(limit)
        except ValueError:
            value = math.nan
        if math.isinf(value) and value > 0:
            return None
        if not value >= 0:
            raise ParameterError("GRANMIX_MEMORY_LIMIT",
                                 f"must be a number of bytes >= 0 (inf: no limit), got "
                                 f"{_short(limit)}")
        return int(value)
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def format_bytes(nbytes: float) -> str:
    """``nbytes`` in KiB, MiB, GiB, TiB or PiB (three digits)."""
    for unit, scale in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes / 1024:.3g} KiB"


def check_fits(need: float, param: str, what: str) -> None:
    """Refuse (:class:`~granmix.errors.ParameterError` naming ``param``) a computation that
    needs ``need`` bytes where :func:`available_memory` is smaller: before allocating."""
    from granmix.errors import ParameterError

    limit = available_memory()
    if limit is not None and not need <= limit:
        raise ParameterError(param, f"{what} need about {format_bytes(need)} of memory, more "
                                    f"than the {format_bytes(limit)} available (MemAvailable, "
                                    "or GRANMIX_MEMORY_LIMIT)")
