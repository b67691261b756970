"""Workers that die, for tests/test_batch_executors.py (module level: a worker process imports them by name).

`poison` is a ProcessPoolExecutor initializer: in the worker it starts, kinik.batch.solve_chunk_remote (what
solve_many submits; the worker finds it by name when it unpickles a task) is wrapped so that the process
ends at once, os._exit, when it is given the chunk that starts at row `first_index`.
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path


def poison(first_index: int, once_marker: str | None = None) -> None:
    """Die on the chunk starting at `first_index`; with `once_marker`, only if that file does not exist yet
    (the dying worker makes it: the next worker to get the chunk solves it)."""
    import kinik.batch

    real = kinik.batch.solve_chunk_remote

    def dying(robot, spec, poses, points, q0s, first, *rest):
        if first == first_index and (once_marker is None or not os.path.exists(once_marker)):
            if once_marker is not None:
                Path(once_marker).touch()
            os._exit(3)
        return real(robot, spec, poses, points, q0s, first, *rest)

    kinik.batch.solve_chunk_remote = dying


def fail_to_start() -> None:
    """An initializer that fails: the pool is broken before it runs anything (BrokenThreadPool)."""
    raise RuntimeError("this worker cannot start")


class KilledWorker(Exception):
    """Named as Dask's distributed.scheduler.KilledWorker: the task's worker died (the executor lives on)."""


class LosesOneChunk(ThreadPoolExecutor):
    """Threads that lose the chunk starting at `first_index` once, as a Dask cluster whose worker was killed:
    that future fails with KilledWorker, and the executor still takes work."""

    def __init__(self, first_index: int, max_workers: int = 2):
        super().__init__(max_workers)
        self.first_index, self.lost = first_index, 0

    def submit(self, fn, /, *args, **kwargs):
        if args[5] == self.first_index and not self.lost:  # (solve_chunk_remote's first_index)
            self.lost += 1
            future = Future()
            future.set_exception(KilledWorker(f"the worker running rows {self.first_index}- died"))
            return future
        return super().submit(fn, *args, **kwargs)
