"""Studies: many independent solves, cross-checks, PI batches and learning runs on dask.distributed.

- :func:`sweep` (:mod:`solvers.study.run`): run tasks on a LocalCluster or a given cluster,
  results in input order, streamed into a resumable Parquet store.
- :mod:`solvers.study.tasks`: the task kinds and their content hash.
- :mod:`solvers.study.store`: the Parquet store (:func:`read_table`) and JSON summary.
- :mod:`solvers.study.spec`: TOML spec files (a loop or a random family, a grid).
- the command ``pictl sweep SPEC.toml --out DIR`` lives in :mod:`solvers.app.sweep_command`.

dask, distributed and pyarrow are imported only when a sweep runs or a store is opened.
"""

from solvers.study.run import SweepResults, SweepStats, sweep
from solvers.study.tasks import (
    CrossCheckTask,
    FunctionTask,
    PIBatch,
    PITask,
    SimulateTask,
    SolveTask,
    Task,
    TaskFailure,
    task_hash,
)

__all__ = [
    "sweep",
    "SweepResults",
    "SweepStats",
    "Task",
    "SolveTask",
    "CrossCheckTask",
    "PITask",
    "PIBatch",
    "SimulateTask",
    "FunctionTask",
    "TaskFailure",
    "task_hash",
]
