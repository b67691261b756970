"""Every solution branch of an arm for one pose: `kinik.solve_all`.

    sols = kinik.solve_all(robot, T)           # Solutions: sols.q (k x nq), len(sols), sols[i] an IKResult
    sols = kinik.solve_all(robot, T, q0=q_now) # each branch as the copy nearest q_now, nearest first

Found numerically, so on any arm kinik solves: single starts from the seed table's clusters (best
first: they lie in different regions of the workspace and of joint space), and from each branch found
with one joint turned by half a turn (the elbow, shoulder and wrist flips of the usual arms are such
reflections), then random configurations, until `patience` starts in a row find nothing new, the
timeout passes or `max_solutions` are found. Two answers are one branch when they are within
`separation` of each other with every revolute joint's angle taken modulo a whole turn: a configuration
shifted by whole turns is the same branch, returned once, as the copy nearest `q0` (or, without one, the
middle of the limits) within the limits; `turns=True` lists every shifted copy within the limits.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np
import pinocchio as pin

from .checks import count, positive_real, refuse_bool
from .errors import InvalidInputError
from .residuals import target_matrix
from .robot import Robot, as_rng
from .compiled import KernelArm, kernel_arm_for
from .kernel.rules import RESIDUAL_CODES
from .solvers import IKResult, solve

__all__ = ["solve_all", "Solutions", "PATIENCE", "MAX_ITER"]

#: single starts in a row that find no new branch before the search stops
PATIENCE = 48

#: iterations per single start: from a start in a branch's basin LM takes a few; one that needs more is
#: cut short (another start is cheaper than a slow one)
MAX_ITER = 25

_TURN = 2 * math.pi


@dataclass(repr=False)
class Solutions:
    """What `solve_all` returns: the distinct branches found, an array-like of configurations.

    Attributes:
        q: (k, nq) one configuration per branch (within the limits; nearest `q0` first when given).
        errors: (k,) each one's residual norm |F(q)| (m and rad).
        results: the `IKResult` of each (its q is the copy in `q`).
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


def solve_all(
    robot: Robot,
    target,
    *,
    q0: Sequence[float] | np.ndarray | None = None,
    max_solutions: int | None = None,
    timeout: float = 0.02,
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
        timeout: the search's bound (s).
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
    kind, T = target_matrix(target)
    if kind != "pose":
        raise InvalidInputError("solve_all needs a pose (a 4x4 array or a pinocchio.SE3): a position alone leaves "
                                "a continuum of configurations, not a finite set of branches; use kinik.solve")
    goal = pin.SE3(T)
    reference = robot.check_q(q0, "q0") if q0 is not None else 0.5 * (robot.lower + robot.upper)
    reference = np.where(np.isfinite(reference), reference, robot.neutral())
    timeout = positive_real(timeout, "timeout", "in seconds, e.g. timeout=0.02")
    separation = positive_real(separation, "separation", "rad or m, e.g. separation=1e-3")
    patience = count(patience, "patience", 1)
    if max_solutions is not None:
        max_solutions = count(max_solutions, "max_solutions", 1)
    refuse_bool(tol, "tol", "a positive number")
    if not isinstance(turns, (bool, np.bool_)):
        raise InvalidInputError(f"turns must be True or False, got {turns!r}")
    turn = _turned_joints(robot)
    robot.seed_table(frame)  # (built or read once per robot: before the clock, as solve's timeout does)
    single = _single_start(robot, T, tol, frame)
    deadline = time.perf_counter() + timeout

    found: list[IKResult] = []
    found_q = np.empty((8, robot.nq))
    queue: list[np.ndarray] = []  # reflections of the branches found: tried before the other starts
    others = _starts(robot, goal, frame, as_rng(rng))
    starts, misses = 0, 0
    while misses < patience and time.perf_counter() < deadline and (max_solutions is None or len(found) < max_solutions):
        start = queue.pop(0) if queue else next(others)
        starts += 1
        q = single(start)
        if q is None:
            misses += 1
            continue
        if found and _branch_distance(robot, q, found_q[:len(found)], turn).min() <= separation:
            misses += 1  # (a branch found already: the distance is modulo whole turns, no copy needed)
            continue
        q = _nearest_copy(robot, q, reference, turn)
        res = solve(robot, T, q, restarts=0, tol=tol, frame=frame)  # (its result)
        if not res.success:  # (a copy shifted by whole turns reaches the same pose: never, but say so)
            misses += 1
            continue
        res.q = q
        found.append(res)
        if len(found) > len(found_q):  # (the branches' q, grown by doubling)
            found_q = np.vstack([found_q, np.empty_like(found_q)]) if len(found_q) else np.empty((8, robot.nq))
        found_q[len(found) - 1] = q
        misses = 0
        queue.extend(_reflections(robot, q, turn))

    if q0 is not None:  # nearest the current configuration first
        found.sort(key=lambda r: float(np.abs(pin.difference(robot.model, reference, r.q)).max()))
    results = [c for r in found for c in (_copies(robot, r, turn) if turns else [r])]
    q = np.array([r.q for r in results]).reshape(-1, robot.nq)
    return Solutions(q=q, errors=np.array([r.error for r in results]), results=results, starts=starts,
                     time=time.perf_counter() - start_time)


def _single_start(robot: Robot, T: np.ndarray, tol: float, frame):
    """start -> the converged q of one run from it (None if it fails): on the compiled kernel where it runs
    (without the argument checks `solve` makes at each call: the search checked them once), else `solve`."""
    compiled = kernel_arm_for(robot, frame)
    if type(compiled) is not KernelArm or not compiled.ready():
        def by_solve(start):
            res = solve(robot, T, start, restarts=0, tol=tol, frame=frame, max_iter=MAX_ITER)
            return res.q if res.success else None
        return by_solve
    target, residual, no_planes = np.ascontiguousarray(T, dtype=np.float64), RESIDUAL_CODES["pose"], np.zeros((0, 4))

    def by_kernel(start):
        q, result = compiled.solve(target, True, residual, 0, no_planes, np.ascontiguousarray(start, np.float64),
                                   tol, MAX_ITER, 0, 0, False, None)[:2]
        return q.copy() if result[1] else None  # (result[1]: converged)
    return by_kernel


def _turned_joints(robot: Robot) -> np.ndarray:
    """(v index, q index) of the revolute joints (one angle in q): the ones whose angle counts modulo a turn."""
    rows = [(j.idx_v, j.idx_q) for j in robot.model.joints[1:]
            if j.nq == 1 and j.nv == 1 and j.shortname().startswith(("JointModelR", "JointModelRevolute"))]
    return np.array(rows, dtype=int).reshape(-1, 2)


def _starts(robot: Robot, goal, frame, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """The seed table's clusters, best first, then random configurations within the limits, endlessly."""
    table = robot.seed_table(frame)
    yield from table.candidates(goal, table.n_clusters)
    while True:
        yield robot.random_configuration(rng)


def _reflections(robot: Robot, q: np.ndarray, turn: np.ndarray) -> list[np.ndarray]:
    """q with one revolute joint turned by half a turn, or its angle negated (kept within the limits):
    starts near the other branches (a shoulder or wrist flip turns a joint by pi, an elbow flip negates one)."""
    out = []
    for _, iq in turn:
        for angle in (q[iq] + math.pi, q[iq] - math.pi, -q[iq]):
            if robot.lower[iq] <= angle <= robot.upper[iq] and abs(angle - q[iq]) > 1e-6:
                r = q.copy()
                r[iq] = angle
                out.append(r)
                if angle != -q[iq]:
                    break
    return out


def _nearest_copy(robot: Robot, q: np.ndarray, reference: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """q with each revolute angle shifted by whole turns to the copy nearest the reference, within the limits."""
    q = q.copy()
    iq = turn[:, 1]
    if iq.size == 0:
        return q
    k = np.round((reference[iq] - q[iq]) / _TURN)
    shifts = np.stack([k, k - 1, k + 1, np.zeros_like(k)])  # (4, n): the whole turns to try
    angles = q[iq] + shifts * _TURN
    lo, hi = robot.lower[iq], robot.upper[iq]
    inside = (angles >= lo - 1e-12) & (angles <= hi + 1e-12)
    gap = np.where(inside, np.abs(angles - reference[iq]), np.inf)
    best = gap.argmin(axis=0)
    chosen = angles[best, np.arange(iq.size)]
    q[iq] = np.where(np.isfinite(gap.min(axis=0)), np.clip(chosen, lo, hi), q[iq])  # (none inside: as it was)
    return q


def _branch_distance(robot: Robot, a: np.ndarray, found: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """The largest joint difference (rad or m) of q `a` from each row of `found`, revolute angles modulo a
    whole turn."""
    if len(found) == 0:
        return np.zeros(0)
    if robot.nq == robot.nv:  # (q is its own tangent: the difference is b - a)
        d = found - a
    else:
        d = np.array([pin.difference(robot.model, a, b) for b in found])
    iv = turn[:, 0]
    d[:, iv] = (d[:, iv] + math.pi) % _TURN - math.pi
    return np.abs(d).max(axis=1) if d.shape[1] else np.zeros(len(found))


def _copies(robot: Robot, res: IKResult, turn: np.ndarray) -> list[IKResult]:
    """res and every copy of it shifted by whole turns within the limits (res first)."""
    options = []
    for _, iq in turn:
        a, lo, hi = res.q[iq], robot.lower[iq], robot.upper[iq]
        span = hi - lo if np.isfinite(hi - lo) else 0.0
        ks = range(-int(span // _TURN) - 1, int(span // _TURN) + 2)
        options.append([k for k in ks if lo - 1e-12 <= a + k * _TURN <= hi + 1e-12])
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
