"""DSMC checks of the page's current point: background jobs, cached on disk.

A job is a task of the run layer (:class:`granmix.runs.Task`), run by
:func:`granmix.figures._points.run_point` (:func:`granmix.runs.run_task`, as the
reproduction runs its points) in a separate process, so that the server stays
responsive and a cancel stops it at once.  Its record is stored exactly as the
reproduction stores its points (a :class:`granmix.runs.Store` named by the task
key), under the same cache folder: the same point with the same settings and
seed is read back instead of run again.  Every page (a random id the page makes) may run one job at a
time; one job runs on the server at a time, the others wait; sizes beyond
the server's limits are refused.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import secrets
import threading
import time
from dataclasses import dataclass

import numpy as np

from granmix.explore._state import FieldError, Point, parse_integer, parse_number
from granmix.figures._points import run_point
from granmix.runs import RunSize, Store, Task, key_name, record_check
from granmix.runs._task import complete_record
from granmix.heating import dsmc_heatings
from granmix.theory import steady_state

__all__ = ["ExploreCase", "Jobs", "Limits", "dsmc_request"]


@dataclass(frozen=True)
class Limits:
    """Sizes a server accepts: particles per run, particles x collisions per particle, and
    species of a curve."""

    max_particles: int = 200_000
    max_collisions: float = 1e8  # total collisions of a run (particles x collisions per particle)
    min_particles: int = 100
    #: species of a curve: 200 equal ones took 40 s on 2 busy cores, 50 under 2 s
    max_species: int = 50


@dataclass(frozen=True)
class ExploreCase:
    """A DSMC point of the page (any mixture and heating), as the point cache keys it."""

    mixture_: object
    heating_: object

    def mixture(self):
        return self.mixture_

    def heating_object(self):
        return self.heating_

    def as_dict(self) -> dict:
        heating = {"name": self.heating_.name, **dataclasses.asdict(self.heating_)}
        return {"explore": {"mixture": self.mixture_.to_dict(), "heating": heating}}


def dsmc_request(point: Point, query, limits: Limits):
    """(case, settings, seed) of a DSMC check, from the page's ``particles``,
    ``collisions`` and ``seed``; :class:`FieldError` where DSMC cannot run it."""
    mix, heating = point.mixture, point.heating
    if mix.dim < 2:
        raise FieldError("dsmc", "dsmc: DSMC needs dim >= 2")
    if not heating.dsmc:
        raise FieldError("heating", f"heating: DSMC supports {', '.join(dsmc_heatings())}, "
                         f"not {heating.name}")
    particles = parse_integer("particles", str(query.get("particles", "20000")).strip())
    collisions = parse_number("collisions", str(query.get("collisions", "50")).strip())
    seed = parse_integer("seed", str(query.get("seed", "1")).strip())
    if not limits.min_particles <= particles <= limits.max_particles:
        raise FieldError("particles", f"particles: between {limits.min_particles} and "
                         f"{limits.max_particles} on this server, got {particles}")
    if not collisions > 0:
        raise FieldError("collisions", f"collisions: must be > 0, got {collisions:g}")
    if particles * collisions > limits.max_collisions:
        raise FieldError("collisions", f"collisions: particles x collisions per particle is at "
                         f"most {limits.max_collisions:.3g} on this server, got "
                         f"{particles * collisions:.3g}")
    if seed < 0:
        raise FieldError("seed", f"seed: must be >= 0, got {seed}")
    return ExploreCase(mix, heating), RunSize(particles=particles, collisions=collisions), \
        seed


def _worker(case, settings, seed, conn):
    """Child process: run the point, sending ("progress", f), then ("done", record) or ("error", msg)."""
    def progress(fraction):
        conn.send(("progress", float(fraction)))
    try:
        conn.send(("done", run_point(case, settings, seed, progress=progress)))
    except Exception as exc:  # noqa: BLE001 - reported to the page as a message
        conn.send(("error", str(exc) or type(exc).__name__))
    finally:
        conn.close()


class Job:
    """One DSMC check: its state ("queued", "running", "done", "failed", "cancelled")."""

    def __init__(self, page, case, settings, seed, key, theory):
        self.id = secrets.token_hex(8)
        self.page = page
        self.case, self.settings, self.seed, self.key = case, settings, seed, key
        self.theory = theory
        self.state = "queued"
        self.progress = 0.0
        self.message = ""
        self.record = None
        self.cached = False
        self.cancel_requested = threading.Event()
        self.started = time.monotonic()

    @property
    def active(self) -> bool:
        return self.state in ("queued", "running")

    def to_dict(self) -> dict:
        out = {"id": self.id, "state": self.state, "progress": self.progress,
               "message": self.message, "particles": self.settings.particles,
               "collisions": self.settings.collisions, "seed": self.seed,
               "theory": self.theory, "cached": self.cached}
        if self.record is not None:
            gamma = float(self.record["temperature_ratio"])
            err = float(self.record["temperature_ratio_err"])
            z = (gamma - self.theory) / err if err > 0 and np.isfinite(self.theory) \
                else float("nan")
            out.update(temperature_ratio=gamma, temperature_ratio_err=err, z=z,
                       temperatures=self.record.get("temperatures"),
                       wall_seconds=self.record.get("wall_seconds"))
        return out


class Jobs:
    """The server's DSMC jobs: one per page at a time, one running at a time."""

    #: finished jobs kept for their pages to read (the oldest are forgotten)
    KEEP = 200

    def __init__(self, cache_dir=None, limits: Limits = Limits()):
        self.cache = Store(cache_dir)
        self.limits = limits
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        self._run_lock = threading.Lock()
        self._ctx = mp.get_context("spawn")

    def start(self, page: str, point: Point, query) -> Job:
        """Start a check of ``point``; FieldError("dsmc") if this page has one running."""
        if not page:
            raise FieldError("dsmc", "dsmc: the request names no page")
        case, settings, seed = dsmc_request(point, query, self.limits)
        theory = steady_state(point.mixture, point.heating, **point.solver_options)
        value = float(theory.temperature_ratio) if theory.success else float("nan")
        task = Task(case, settings, seed)
        key = task.key
        with self._lock:
            if any(j.page == page and j.active for j in self._jobs.values()):
                raise FieldError("dsmc", "dsmc: this page already runs a DSMC check; "
                                 "cancel it or wait for it")
            job = Job(page, case, settings, seed, key, value)
            self._jobs[job.id] = job
            finished = [j for j in self._jobs.values() if not j.active]
            for old in finished[:max(0, len(finished) - self.KEEP)]:  # oldest first
                del self._jobs[old.id]
        entry = self.cache.get(key_name(task), task, record_check())
        if entry is not None:
            job.record, job.cached, job.progress, job.state = entry["result"], True, 1.0, "done"
            job.message = "read from the cache"
            return job
        threading.Thread(target=self._run, args=(job,), daemon=True).start()
        return job

    def get(self, job_id: str) -> Job | None:
        with self._lock:
            return self._jobs.get(job_id)

    def cancel(self, job_id: str) -> Job | None:
        job = self.get(job_id)
        if job is not None and job.active:
            job.cancel_requested.set()
            if job.state == "queued":  # its thread has not started a process: done at once
                job.state, job.message = "cancelled", "cancelled before it started"
        return job

    def _run(self, job: Job):
        with self._run_lock:  # one DSMC process on the server at a time
            if job.cancel_requested.is_set():
                job.state, job.message = "cancelled", "cancelled before it started"
                return
            job.state = "running"
            receive, send = self._ctx.Pipe(duplex=False)
            proc = self._ctx.Process(target=_worker,
                                     args=(job.case, job.settings, job.seed, send), daemon=True)
            proc.start()
            send.close()  # the child's end: EOF here once the child has gone
            try:
                self._follow(job, proc, receive)
            except Exception as exc:  # noqa: BLE001 - never leave a job "running"
                job.state, job.message = "failed", str(exc) or type(exc).__name__
            finally:
                if proc.is_alive():
                    proc.terminate()
                proc.join()
                receive.close()

    def _follow(self, job: Job, proc, conn):
        while True:
            if job.cancel_requested.is_set():
                job.state, job.message = "cancelled", "cancelled"
                return
            if not conn.poll(0.1):
                continue
            try:
                kind, value = conn.recv()
            except (EOFError, OSError):
                proc.join(timeout=5)
                job.state = "failed"
                job.message = f"the DSMC process ended (exit code {proc.exitcode})"
                return
            if kind == "progress":
                job.progress = value
            elif kind == "error":
                job.state, job.message = "failed", value
                return
            else:
                task = Task(job.case, job.settings, job.seed, key=job.key)
                record = complete_record(value, task)
                self.cache.put(key_name(task), task, record)
                job.record, job.progress, job.state = record, 1.0, "done"
                job.message = f"{job.settings.particles} particles, " \
                              f"{job.settings.collisions:g} collisions per particle"
                return
