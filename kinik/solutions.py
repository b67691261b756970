"""Every solution branch of an arm for one pose: `kinik.solve_all`.

    sols = kinik.solve_all(robot, T)           # Solutions: sols.q (k x nq), len(sols), sols[i] an IKResult
    sols = kinik.solve_all(robot, T, q0=q_now) # each branch as the copy nearest q_now, nearest first

Found numerically, so on any arm kinik solves (`kinik.branches.search`): single starts from the seed
table's clusters, from each branch's half-turn and sign reflections, then random configurations, until
`patience` starts in a row find nothing new, the timeout passes or `max_solutions` are found. A
configuration shifted by whole turns is the same branch, returned once, as the copy nearest `q0` (or,
without one, the middle of the limits) within the limits; `turns=True` lists every shifted copy.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np
import pinocchio as pin

from .branches import PATIENCE, compiled_search, kernel_single_start, search, turned_joints
from .kernel.rules import LIMIT_SLACK, TURN as _TURN
from .checks import count, positive_real, refuse_bool
from .errors import InvalidInputError, known_options
from .residuals import target_matrix
from .robot import Robot
from .batch import batch_q0, batch_targets
from .compiled import info_result
from .solvers import IKResult, kernel_result, single_by_solve, solve
from .tasks import refuse_task_target

__all__ = ["solve_all", "solve_all_many", "Solutions"]



@dataclass(repr=False)
class Solutions:
    """What `solve_all` returns: the distinct branches found, an array-like of configurations.

    Attributes:
        q: (k, nq) one configuration per branch (within the limits; nearest `q0` first when given).
        errors: (k,) each one's residual norm |F(q)| (m and rad).
        results: the `IKResult` of each (its q is the copy in `q`; its iterations those of the single start
            that found it, its time 0.0 where the search ran in the kernel: the search's is `time`).
        starts: the single starts tried; time: the search's wall time (s).
    """

    q: np.ndarray
    errors: np.ndarray
    results: list = field(default_factory=list)
    starts: int = 0
    time: float = 0.0

    def __len__(self) -> int:
        return len(self.q)

    def __getitem__(self, i: int) -> IKResult:
        return self.results[i]

    def __iter__(self) -> Iterator[IKResult]:
        return iter(self.results)

    def __repr__(self) -> str:
        return f"Solutions({len(self)} branch{'es' if len(self) != 1 else ''}, {self.starts} starts, {self.time * 1e3:.3g} ms)"


@known_options("kinik.solve_all option")
def solve_all(
    robot: Robot,
    target: pin.SE3 | np.ndarray,
    q0: Sequence[float] | np.ndarray | None = None,
    *,
    max_solutions: int | None = None,
    timeout: float | None = 0.02,
    tol: float = 1e-6,
    separation: float = 1e-3,
    turns: bool = False,
    patience: int = PATIENCE,
    frame: str | int | None = None,
    rng: int | np.random.Generator | None = None,
) -> Solutions:
    """Every distinct branch within the limits that reaches `target` (a pose: a pinocchio.SE3 or a 4x4 array).

    Args:
        q0: the current configuration: each branch is returned as its copy nearest q0, nearest first.
        max_solutions: stop once this many are found (None: no bound).
        timeout: the search's bound (s); None: none (the search then ends by `patience` or `max_solutions`).
        tol: each answer's residual norm below this (as `kinik.solve`'s).
        separation: answers closer than this (rad or m, the largest joint difference, revolute joints modulo
            a whole turn) are one branch.
        turns: also list every copy of each branch shifted by whole turns within the limits.
        patience: stop after this many single starts in a row find nothing new.
        frame, rng: as for `kinik.solve` (rng: the random starts).
    """
    start_time = time.perf_counter()
    if not isinstance(robot, Robot):
        raise InvalidInputError(f"robot must be a kinik.Robot (kinik.load(...)), got {type(robot).__name__}")
    refuse_task_target(target, "solve_all")
    kind, T = target_matrix(target)
    if kind != "pose":
        raise InvalidInputError("solve_all needs a pose (a 4x4 array or a pinocchio.SE3): a position alone leaves "
                                "a continuum of configurations, not a finite set of branches; use kinik.solve")
    if q0 is not None:
        reference = _finite(robot, robot.check_q(q0, "q0"))
    else:  # (the middle of the limits, found once per robot; a copy: the search's record takes it writable)
        reference = robot.cached(("middle of the limits",), _middle, robot).copy()
    timeout = math.inf if timeout is None else positive_real(timeout, "timeout", "in seconds, e.g. timeout=0.02, or None")
    separation = positive_real(separation, "separation", "rad or m, e.g. separation=1e-3")
    patience = count(patience, "patience", 1)
    if max_solutions is not None:
        max_solutions = count(max_solutions, "max_solutions", 1)
    refuse_bool(tol, "tol", "a positive number")
    if not isinstance(turns, (bool, np.bool_)):
        raise InvalidInputError(f"turns must be True or False, got {turns!r}")
    turn = turned_joints(robot)
    robot.seed_table(frame)  # (built or read once per robot: before the clock, as solve's timeout does)
    searched = compiled_search(robot, T, tol, reference, timeout=timeout, separation=separation, patience=patience,
                               max_solutions=max_solutions, frame=frame, rng=rng)
    found = []
    if searched is not None:  # (each branch's result: the kernel's, of the start that found it)
        branches, starts, infos = searched
        empty, no_path = _EMPTY, np.zeros((0, robot.nq))  # (read-only empties: what a solve without them returns)
        no_path.flags.writeable = False
        for q, info in zip(branches, infos):
            found.append(kernel_result(q, info_result(info), empty, no_path, empty, False, time.perf_counter(), 0.0,
                                       "levenberg-marquardt", "pose"))
    else:
        single = kernel_single_start(robot, T, tol, frame) or single_by_solve(robot, T, tol, frame)
        branches, starts = search(robot, T, single, reference, timeout=timeout, separation=separation,
                                  patience=patience, max_solutions=max_solutions, frame=frame, rng=rng)
        for q in branches:
            res = solve(robot, T, q, restarts=0, tol=tol, frame=frame)  # (its result)
            if res.success:  # (a copy shifted by whole turns reaches the same pose: always, but check)
                res.q = q
                found.append(res)

    if q0 is not None:  # nearest the current configuration first
        found.sort(key=lambda r: float(np.abs(pin.difference(robot.model, reference, r.q)).max()))
    results = [c for r in found for c in (_copies(robot, r, turn) if turns else [r])]
    q = np.array([r.q for r in results]).reshape(-1, robot.nq)
    return Solutions(q=q, errors=np.array([r.error for r in results]), results=results, starts=starts,
                     time=time.perf_counter() - start_time)


_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False


def _finite(robot: Robot, q: np.ndarray) -> np.ndarray:
    """q with the neutral configuration's entries where q's are not finite (a joint without limits)."""
    return np.where(np.isfinite(q), q, robot.neutral())


def _middle(robot: Robot) -> np.ndarray:
    """The middle of the limits, as `_finite` makes it (read-only)."""
    middle = _finite(robot, 0.5 * (robot.lower + robot.upper))
    middle.flags.writeable = False
    return middle


def solve_all_many(robot: Robot, targets, q0: Sequence[float] | np.ndarray | None = None, *,
                   workers: int | None = None, **options) -> list[Solutions]:
    """`solve_all` for each pose of `targets` ((N, 4, 4) or a sequence of pinocchio.SE3), on `workers` threads
    (default: every core); q0 None, one configuration for all, or one per target (N, nq); the other options
    as for solve_all. Each pose's answer is solve_all's for it, whatever the threads."""
    if not isinstance(robot, Robot):
        raise InvalidInputError(f"robot must be a kinik.Robot (kinik.load(...)), got {type(robot).__name__}")
    pose_target, poses, _ = batch_targets(targets)
    if not pose_target:
        raise InvalidInputError("solve_all_many needs poses ((N, 4, 4) or pinocchio.SE3): a position alone leaves a "
                                "continuum of configurations, not branches")
    starts = batch_q0(robot, q0, len(poses))
    workers = (os.cpu_count() or 1) if workers is None else count(workers, "workers", 1)

    def one(i: int) -> Solutions:
        start = None if starts is None else starts[i if len(starts) > 1 else 0]
        return solve_all(robot, poses[i], q0=start, **options)

    if len(poses) == 0:
        return []
    first = one(0)  # (here: the options checked, the seed table and the kernel made, before threads share them)
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="kinik-branches") as pool:
        return [first, *pool.map(one, range(1, len(poses)))]


def _copies(robot: Robot, res: IKResult, turn: np.ndarray) -> list[IKResult]:
    """res and every copy of it shifted by whole turns within the limits (res first)."""
    options = []
    for _, iq in turn:
        a, lo, hi = res.q[iq], robot.lower[iq], robot.upper[iq]
        span = hi - lo if np.isfinite(hi - lo) else 0.0
        ks = range(-int(span // _TURN) - 1, int(span // _TURN) + 2)
        options.append([k for k in ks if lo - LIMIT_SLACK <= a + k * _TURN <= hi + LIMIT_SLACK])
    out = []
    for ks in itertools.product(*options):
        q = res.q.copy()
        for (_, iq), k in zip(turn, ks):
            q[iq] = min(max(q[iq] + k * _TURN, robot.lower[iq]), robot.upper[iq])
        if any(ks):
            copy = IKResult(**{f: getattr(res, f) for f in res.__dataclass_fields__})
            copy.q = q
            out.append(copy)
    return [res] + out
