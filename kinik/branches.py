"""The branch search under `kinik.solve_all` and `kinik.solve(..., prefer="nearest")`.

    qs, starts = search(robot, T, single, reference, timeout=0.02, separation=1e-3, patience=48)
    qs, starts = compiled_search(robot, T, tol, reference, timeout=0.02, ...)   # the same, in the kernel

Single starts from the seed table's clusters (best first: they lie in different regions of the workspace
and of joint space), and from each branch found with one joint turned by half a turn (the elbow, shoulder
and wrist flips of the usual arms are such reflections), then random configurations, until `patience`
starts in a row find nothing new, the timeout passes or `max_solutions` are found. Two answers are one
branch when they are within `separation` of each other with every revolute joint's angle taken modulo a
whole turn: a configuration shifted by whole turns is the same branch, kept once, as the copy nearest the
reference within the limits.

`compiled_search` runs this loop in the kernel (kernel.entries.search_branches, where the robot's q is its
own tangent): the same starts in the same order and the same rules, so the same branches (tested); `search`
is the readable reference, and runs where the kernel does not.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Iterator

import numpy as np
import pinocchio as pin

from .robot import Robot, as_rng
from .compiled import KernelArm, kernel_arm_for
from .kernel import records
from .kernel.jit import direct_call
from .kernel.rules import (BUDGET, FOUND, LIMIT_SLACK, NEXT_RANDOM, REFLECTION_MIN, SEARCH_FULL, SEARCH_GO_ON,
                           SEARCH_NEED_RANDOMS, TRIED, TURN as _TURN)
from .kernel.turns import nearest_gap

__all__ = ["search", "compiled_search", "kernel_single_start", "turned_joints", "branch_distance", "PATIENCE", "MAX_ITER"]

#: single starts in a row that find no new branch before the search stops
PATIENCE = 48

#: iterations per single start: from a start in a branch's basin LM takes a few; one that needs more is
#: cut short (another start is cheaper than a slow one)
MAX_ITER = 25




def search(robot: Robot, T: np.ndarray, single: Callable[[np.ndarray], np.ndarray | None], reference: np.ndarray, *,
           timeout: float, separation: float, patience: int, max_solutions: int | None = None, frame=None,
           rng=None) -> tuple[list[np.ndarray], int]:
    """(each branch's q, its copy nearest `reference`; the single starts tried): `single(start)` is one run's
    converged q from a start (None if it fails); the arguments are checked by the caller."""
    turn = turned_joints(robot)
    goal = pin.SE3(T)
    if robot.nq == robot.nv:  # (q is its own tangent: the compiled distance)
        wrapped = np.zeros(robot.nv, dtype=np.bool_)
        wrapped[turn[:, 0]] = True

        compiled_gap = direct_call(nearest_gap, (np.zeros(robot.nv), np.zeros((1, robot.nv)), 1, wrapped))

        def gap(q, rows, k):  # (q: the kernel's answer, rows: found_q, both float64 C arrays: as the example)
            return compiled_gap(q, rows, k, wrapped)
    else:
        def gap(q, rows, k):
            return float(branch_distance(robot, q, rows[:k], turn).min())
    deadline = time.perf_counter() + timeout
    found: list[np.ndarray] = []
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
        if found and gap(q, found_q, len(found)) <= separation:
            misses += 1  # (a branch found already: the distance is modulo whole turns, no copy needed)
            continue
        q = nearest_copy(robot, q, reference, turn)
        found.append(q)
        if len(found) > len(found_q):  # (the branches' q, grown by doubling)
            found_q = np.vstack([found_q, np.empty_like(found_q)])
        found_q[len(found) - 1] = q
        misses = 0
        queue.extend(_reflections(robot, q, turn))
    return found, starts


#: how many starts the compiled search takes in its first call and at most in a later one (the clock is read
#: between calls: near the timeout, fewer), and how many random starts it is given at a time once the seed
#: table's clusters are spent
FIRST_SLICE, SEARCH_SLICE, RANDOM_ROWS = 4, 64, 32


def compiled_search(robot: Robot, T: np.ndarray, tol: float, reference: np.ndarray, *, timeout: float,
                    separation: float, patience: int, max_solutions: int | None = None, frame=None,
                    rng=None) -> tuple[list[np.ndarray], int, np.ndarray] | None:
    """`search` in the kernel (kernel.entries.search_branches: the same starts in the same order, the same
    rules), with each branch's info (rules.INFO: the start that found it); None where it does not run (no
    kernel, or continuous joints: q is not its own tangent)."""
    compiled = kernel_arm_for(robot, frame)
    if type(compiled) is not KernelArm or not compiled.ready() or robot.nq != robot.nv:
        return None
    turn = turned_joints(robot)
    wrapped = np.zeros(robot.nv, dtype=np.bool_)
    wrapped[turn[:, 0]] = True
    search = records.search(reference, turn[:, 1], robot.lower, robot.upper, wrapped, separation, patience,
                            16 if max_solutions is None else max_solutions, robot.seed_table(frame).n_clusters,
                            FIRST_SLICE)
    # (rng None: seed 0's Generator, made when the clusters are spent, which most searches never are)
    state, random = search.state, None if rng is None else as_rng(rng)
    run = compiled.branch_search(T, tol, MAX_ITER, search)  # (the entry loaded: not on the clock)
    began = time.perf_counter()
    deadline = began + timeout
    while True:
        now = time.perf_counter()
        if state[TRIED]:  # (the starts left to the clock, at the pace so far: the timeout overshot by a start at most)
            state[BUDGET] = max(1, int(min(SEARCH_SLICE, (deadline - now) * state[TRIED] / (now - began))))
        status = run(search)
        if status == SEARCH_NEED_RANDOMS:  # (the clusters spent: random configurations, drawn as `search` draws them)
            random = as_rng(None) if random is None else random
            search = search._replace(randoms=np.array([robot.random_configuration(random) for _ in range(RANDOM_ROWS)]))
            state[NEXT_RANDOM] = 0  # (the new rows from the first)
            continue
        if status == SEARCH_FULL and max_solutions is None:  # (room for twice as many branches and reflections)
            search = search._replace(found=np.vstack([search.found, np.zeros_like(search.found)]),
                                     info=np.vstack([search.info, np.zeros_like(search.info)]),
                                     queue=np.vstack([search.queue, np.zeros_like(search.queue)]))
        elif status != SEARCH_GO_ON:
            break
        if time.perf_counter() >= deadline:
            break
    n = int(state[FOUND])
    return [search.found[i].copy() for i in range(n)], int(state[TRIED]), search.info[:n].copy()


def kernel_single_start(robot: Robot, T: np.ndarray, tol: float, frame):
    """start -> the converged q of one kernel run from it (None if it fails), without the argument checks
    `kinik.solve` makes at each call (the search checked them once); None where the kernel does not run."""
    compiled = kernel_arm_for(robot, frame)
    if type(compiled) is not KernelArm or not compiled.ready():
        return None
    return compiled.single_starts(T, tol, MAX_ITER)


def turned_joints(robot: Robot) -> np.ndarray:
    """(v index, q index) of the revolute joints (one angle in q): the ones whose angle counts modulo a turn
    (read only: found once per robot)."""
    return robot.cached(("turned joints",), _turned_joints, robot)


def _turned_joints(robot: Robot) -> np.ndarray:
    rows = [(j.idx_v, j.idx_q) for j in robot.model.joints[1:]
            if j.nq == 1 and j.nv == 1 and j.shortname().startswith(("JointModelR", "JointModelRevolute"))]
    turn = np.array(rows, dtype=int).reshape(-1, 2)
    turn.flags.writeable = False
    return turn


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
    values, lower, upper = q.tolist(), robot.lower.tolist(), robot.upper.tolist()  # (floats: cheap to compare)
    for iq in turn[:, 1].tolist():
        a = values[iq]
        for angle in (a + math.pi, a - math.pi, -a):
            if lower[iq] <= angle <= upper[iq] and abs(angle - a) > REFLECTION_MIN:
                r = q.copy()
                r[iq] = angle
                out.append(r)
                if angle != -a:
                    break
    return out


def nearest_copy(robot: Robot, q: np.ndarray, reference: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """q with each revolute angle shifted by whole turns to the copy nearest the reference, within the limits
    (of the shifts k, k - 1, k + 1 and 0 turns, k = round((reference - q) / 2 pi), the first nearest; none
    within the limits: the angle as it was)."""
    values, refs, lower, upper = q.tolist(), reference.tolist(), robot.lower.tolist(), robot.upper.tolist()
    for iq in turn[:, 1].tolist():
        a, ref, lo, hi = values[iq], refs[iq], lower[iq], upper[iq]
        k = round((ref - a) / _TURN)
        best, gap = a, math.inf
        for shift in (k, k - 1, k + 1, 0):
            angle = a + shift * _TURN
            if lo - LIMIT_SLACK <= angle <= hi + LIMIT_SLACK and abs(angle - ref) < gap:
                best, gap = angle, abs(angle - ref)
        if gap < math.inf:
            values[iq] = min(max(best, lo), hi)
    return np.array(values)


def branch_distance(robot: Robot, a: np.ndarray, found: np.ndarray, turn: np.ndarray) -> np.ndarray:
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
