"""The run layer shared by ``granmix reproduce``, ``granmix sweep`` and the explorer.

A :class:`Task` (a point: mixture and heating; a :class:`RunSize`; a seed from
:func:`task_seed`) is run by :func:`run_task` into one record schema
(:data:`RECORD_FIELDS`); :func:`run_tasks` reads the records a :class:`Store`
already holds and runs the others on an executor (:class:`LocalExecutor`:
this process or local processes; :class:`DaskExecutor`: a Dask cluster),
storing each as it finishes.  See docs/architecture.md.
"""

from granmix.runs._executors import (DaskExecutor, LocalExecutor, check_executor_options,
                                     default_workers, make_executor)
from granmix.runs._runner import key_name, run_tasks
from granmix.runs._store import Store
from granmix.runs._task import (DEFAULT_ENGINE, RECORD_FIELDS, RunSize, Task, engine_fingerprint,
                               no_steady_state_record, record_check, record_from_result,
                               resolve_engine, run_task, task_key, task_seed)

__all__ = ["Task", "RunSize", "task_seed", "task_key", "engine_fingerprint", "run_task",
           "record_from_result", "no_steady_state_record", "record_check", "RECORD_FIELDS",
           "DEFAULT_ENGINE", "resolve_engine", "Store", "run_tasks", "key_name",
           "LocalExecutor", "DaskExecutor", "make_executor", "check_executor_options",
           "default_workers"]
