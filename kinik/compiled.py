"""The compiled path's Python side: a robot's chain as the kernel's records, and the calls into it.

    arm = kernel_arm(robot, frame_id)    # a KernelArm, built once per robot and frame (or why not: a str)
    q, result, lam, path, errors, timed_out = arm.solve(...)

`KernelArm` holds the `kinik.kernel.records` of one robot's chain to one frame (checked against Pinocchio
when built) and its seed table's (packed on first use), and calls the kernel's solve entry
(kernel.entries.solve), in slices of starts between which Python sees Ctrl-C and the clock.

Numba compiles each entry on its first use and keeps it in its disk cache: `compile_kernels` compiles them
all ahead (`kinik compile`), and a line on stderr says when one is about to compile.

The solve entry's first compile on a machine is long (bench/results/compile_cold.md), so `kinik.solve`
(backend "auto") does not wait for it: `KernelArm.ready` loads the entry from numba's cache, or compiles
it, in a thread of its own, and until that is done a solve runs on the Pinocchio path (the same algorithm
and starts; its result says backend "pinocchio"). A solve that asks for the kernel (backend "compiled")
waits for it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
import warnings

import numpy as np

from numba import typeof, types
from numba.core import event

from .errors import InvalidInputError, KernelError
from .kernel import records
from .kernel.batch import check_poses
from .kernel.entries import ENTRIES, refine_answer, search_branches, solve as solve_entry, solve_rows
from .kernel.chain import build_chain
from .kernel.handoff import BATON
from .kernel.jit import call_or_recompile, direct_call
from .kernel.targets import rigid_transform
from .kernel.rules import (BAD_Q0, CHECK, CLEAR_REL, GOAL_CLEARANCE, GOAL_OBJECTIVE, INFO, LAYOUT, LM, N_INFO, NULL_REL,
                           NULL_REL_COMPARE, POSE, RESULT, start_rules)
from .kernel.samples import frame_samples
from .kernel.steps import constrained_step, gn_step, lm_step, newton_step, nr_step
from .kernel.turns import nearest_gap
from .loading import load
from .kernel.cover import bounds as collision_bounds
from .scene import Scene, Sphere
from .checks import transform_error

__all__ = ["KernelArm", "kernel_arm", "kernel_arm_for", "compile_kernels", "wait_for_kernel", "SLICE_ITERATIONS",
           "DEFAULT_KERNEL_KEY"]

#: how many scene plans (a scene's Clear and a margin, seeded or not) a KernelArm keeps
PLANS_KEPT = 8
#: how many workspaces of calls other than the usual call's shapes a KernelArm keeps in each thread
WORKSPACES_KEPT = 8
#: at most this many iterations (restarts x max_iter) in one compiled call: Python checks for Ctrl-C and
#: the clock between calls
SLICE_ITERATIONS = 200_000
_PATH_INDEX = RESULT.index("path_length")
_STARTS_INDEX = RESULT.index("starts")
_CONVERGED_INDEX, _STARTS, _TOTAL = INFO["converged"], INFO["starts"], INFO["total"]
_OBJECTIVE_START, _OBJECTIVE_END = INFO["objective_start"], INFO["objective_end"]
_new = tuple.__new__
_NO_PLANES = np.zeros((0, 4))


class KernelArm:
    """A robot's chain to one frame as the kernel's records (see kinik.kernel.records)."""

    def __init__(self, robot, frame_id: int):
        start = time.perf_counter()
        self.robot = robot
        self.frame_id = frame_id
        self.chain = build_chain(robot.model, frame_id)  # raises KernelError (unsupported, or a failed check)
        self.arm = self.chain.arm()
        self.nq, self.nv = robot.nq, robot.nv
        self._no_table = records.no_table(self.nq)
        self._table = None  # (the seed table's record: packed on first use)
        self._no_q0 = np.zeros(self.nq)  # the q0 of a seeded solve (read only when not seeded)
        self._no_lam = np.zeros(0)  # (never written: zero entries)
        self._no_path = np.zeros((0, self.nq))
        self._no_clear = records.no_clear()
        self._no_task = records.no_task()
        # (what a usual solve writes besides q, nothing: its info is the kernel's own; never written)
        self._no_extra = records.Extra(self._no_lam, self._no_lam, self._no_path, self._no_lam, self._no_lam)
        self._calls: dict = {}  # entry -> its direct call (found on first use, under the robot's lock)
        #: the usual call's kernel call and records, once they exist in this process (see `_ready_direct`):
        #: (call, plan, extra) for a solve from q0, and (call, plan, q0, extra) for a seeded one, each plan
        #: a records.Plan of the arm, its table (none, or the seed table's) and nothing else (no planes, no
        #: scene, the plain task) (kinik.solvers.solve, and KernelArm.solve without those)
        self.direct_q0: tuple | None = None
        self.direct_seeded: tuple | None = None
        #: this thread's workspaces of the usual call (`workspace`)
        self.workspaces = _Workspaces()
        self._plans: dict = {}  # (seeded, a scene's Clear, margin) -> its Plan (see `_scene_plan`)
        self._plans_lock = threading.Lock()
        #: the last collision-free solve's (scene, self_collision, margin, clear, checked): what its next
        #: call with the same scene object finds without the lookups (kinik.solvers._clear_checked). One
        #: entry, replaced whole: a pure function of its key, each part built once under its own lock.
        self.last_clear = None
        #: how long building this took (s): a solve that took at least as long to find it built it (setup)
        self.build_time = time.perf_counter() - start

    def ready(self) -> bool:
        """Whether the solve entry is compiled (or loaded from numba's cache) in this process. The first
        call starts making it ready in the background (`_warm_up`); it returns once the entry is ready or,
        when it must compile, once the compile has begun (False: solve on the Pinocchio path meanwhile)."""
        return solve_entry in self._calls or _warm_up.ready(self)

    def table(self) -> records.Table:
        """The seed table's record (the table is built on first use, or read from disk)."""
        if self._table is None:
            self._table = self.robot.cached(("kernel seed table", self.frame_id), self._pack_table)
            self._ready_direct()
        return self._table

    def _ready_direct(self) -> None:
        """`direct_q0` once the solve entry's direct call is found, `direct_seeded` once the seed table's record
        is packed too: each made once, under the plans' lock, of parts never written."""
        call = self._calls.get(solve_entry)
        if call is None:
            return
        with self._plans_lock:
            if self.direct_q0 is None:
                self.direct_q0 = (call, records.plan(self.arm, self._no_table), self._no_extra)
            if self._table is not None and self.direct_seeded is None:
                self.direct_seeded = (call, records.plan(self.arm, self._table), self._no_q0, self._no_extra)

    def _pack_table(self) -> records.Table:
        q, order, X, centres, bounds = self.robot.seed_table(self.frame_id).arrays()
        # the samples' rows as columns, block by block: the centres' (16 x clusters), then each cluster's
        blocks = [centres] + [X[a:b] for a, b in bounds.tolist()]
        return records.table(q, order, bounds, np.concatenate([b.T.ravel() for b in blocks]))

    def workspace(self, seeded: bool) -> records.Work:
        """This thread's workspace for the usual call's shapes, seeded or from q0, made on its first use in the
        thread: the solve entry reuses it wherever it fits a call (kernel.records.workspace), the usual call's
        and any other of the same shapes; a thread's calls never overlap, and another thread has its own."""
        ws = self.workspaces.seeded if seeded else self.workspaces.q0
        if ws is None:
            problem, opts, out = self._example(seeded)
            ws = records.new_work(self.arm, self.table() if seeded else self._no_table, problem, opts, out)
            setattr(self.workspaces, "seeded" if seeded else "q0", ws)
        return ws

    def workspace_for(self, seeded: bool, problem: records.Problem, opts: records.Options,
                      out: records.Out) -> records.Work:
        """This thread's workspace for a call of these records' shapes: the usual call's (`workspace`), or one made
        for them and kept for the thread's next calls of the same kind (its last WORKSPACES_KEPT kinds: a scene's
        solves, say). The entry checks that it fits (kernel.records.workspace), so a key that misleads costs a
        workspace made for the call, never a wrong answer."""
        if (problem.planes.shape[0] == 0 and problem.clear is self._no_clear and not opts.record
                and opts.residual == POSE):
            return self.workspace(seeded)
        key = _work_key(seeded, opts.residual, problem.planes.shape[0], opts.max_iter if opts.record else -1,
                        problem.clear)
        return self._kept(key, lambda: (problem, opts, out))

    def _kept(self, key: tuple, example) -> records.Work:
        """This thread's workspace of kind `key` (workspace_for's), made for the records example() gives where it
        has none."""
        kept = self.workspaces.kept
        if kept is None:
            kept = self.workspaces.kept = {}
        ws = kept.get(key)
        if ws is None:
            ws = records.new_work(self.arm, self._table if key[0] else self._no_table, *example())
            if len(kept) >= WORKSPACES_KEPT:
                kept.pop(next(iter(kept)))  # (the oldest: dicts keep their order)
            kept[key] = ws
        return ws

    def first_start(self, target: np.ndarray, q0: np.ndarray | None, opts: records.Options,
                    clear: tuple | None) -> tuple:
        """A bounded or collision-free solve's first start in one kernel call, as `solve`'s first call runs it
        (opts: the usual call's for the first start alone, pose and LM, no planes, no task; clear: None, or as
        `solve` takes it), the plan and the thread's workspace found without building the solve's records.
        Returns (q, result, resume): result, rules.RESULT's tuple, with status 1 where that start ends the solve
        (converged and, with a scene, clear of every pair by the margin, which the covers or coal say; or the
        last start) or 0 where it failed, starts to come: resume is then the (q, info) `solve` goes on from.
        Else (None, None, None): no kernel or seed table ready yet, a refused input, or a start converged in
        collision (`solve` then runs from the first start: it says why, or steers or rejects that start)."""
        seeded = q0 is None
        direct = self.direct_seeded if seeded else self.direct_q0
        if direct is None:
            return None, None, None
        q, info, start = np.empty(self.nq), np.zeros(N_INFO), self._no_q0 if seeded else q0
        if clear is None:
            plan, ws, extra, collides = direct[1], self.workspace(seeded), _new(records.Extra, (
                self._no_lam, info, self._no_path, self._no_lam, self._no_lam)), None
        else:
            record, margin, collides, _, pairs = clear
            plan = self._scene_plan(seeded, record, margin)
            out = _new(records.Out, (q, self._no_lam, info, self._no_path, self._no_lam, np.empty(pairs)))
            problem = (target, _NO_PLANES, start, record, margin, self._no_task)
            ws = self._kept(_work_key(seeded, POSE, 0, -1, record), lambda: (_new(records.Problem, problem), opts, out))
            extra = _new(records.Extra, out[1:])
        result = direct[0](BATON, plan, target, start, opts, q, extra, ws)
        if result[0] == CHECK:  # a converged start the covers cannot clear: coal decides
            if collides(q, extra.bound):
                return None, None, None  # (in collision)
            result = (1,) + result[1:]
        if result[0] < 0:
            return None, None, None  # (refused)
        return q, result, ((q, info) if result[0] == 0 else None)

    def call(self, entry):
        """`entry` (a kernel entry) as a direct call for the records' types (see `direct_call`)."""
        found = self._calls.get(entry)
        if found is None:
            found = self._calls[entry] = self.robot.cached(("direct call", self.frame_id, entry.__name__),
                                                           self._find_call, entry)
            if entry is solve_entry:
                self._ready_direct()
        return found

    def _find_call(self, entry):
        example = (self.arm, self.table(), *self._example(seeded=True))
        if entry is solve_entry:
            example = (BATON, *records.entry_arguments(*example))
        elif entry is refine_answer:  # (no baton; the gain it stops at, the goal)
            example = (*example, NULL_REL, GOAL_OBJECTIVE)
        return direct_call(entry, example)

    def _example(self, seeded: bool):
        problem = records.problem(np.eye(4), np.zeros((0, 4)), self._no_q0)
        opts = records.options(POSE, LM, seeded, True, 1e-6, 1, 0, 0, False)  # (the usual call's shapes)
        return problem, opts, records.out(self.nq, 0, 0)

    def solve(self, target: np.ndarray, pose_target: bool, residual: int, method: int, planes: np.ndarray,
              q0: np.ndarray | None, tol: float, max_iter: int, restarts: int, seed: int, record: bool,
              timeout: float | None, clear=None, task: tuple | None = None, resume: tuple | None = None) -> tuple:
        """Starts until one converges, restarts are spent or the timeout (s, checked between starts) passes.

        target: 4x4 float64 (a position target: the identity rotation, pose_target False), checked by the
        kernel (a refused one raises InvalidInputError); q0: None (seeded) or float64 of size nq, checked
        (finite, unit (cos, sin) pairs: else InvalidInputError) and projected into the limits; planes:
        (m, 4); residual, method: kernel codes. Every array must be a writable C-contiguous float64 numpy
        array (kinik.solvers.solve makes them so): the kernel is called without numba's type checks.
        clear: None, or (a records.Clear, margin (m), collides(q, bound) -> bool, in_collision(q) -> bool, its
        number of pairs): a converged start the sphere covers cannot tell clear by the margin is checked by
        `collides` (coal, on the pairs whose bound is under the margin); one in collision, the start from q0
        or the last, is steered out of it within the task (`_steered`: the null-space phase on the
        clearance, kernel.clearance), and one still in collision is a failed start: the next starts are
        tried. in_collision (coal, every pair) checks an answer the null-space phase moved: one in
        collision goes back to the task's first answer.
        Returns (q, result, multipliers, path, errors, timed_out, setup, in_collision): result is
        rules.RESULT's tuple, setup the seconds spent compiling the kernel or building the seed table (0.0
        after a first solve), in_collision whether the q returned is a converged start found in collision.
        task: None, or a kinik.tasks.TaskSpec (its record, the kernel's Task): with an objective, the answer's
        null-space phase follows (kernel.entries.refine_answer, compiled on first use); result then ends
        with the objective's values (rules.INFO's objective_start, objective_end). With task.answers > 1,
        the starts go on past a convergence until that many have converged (each refined to
        NULL_REL_COMPARE) or the restarts are spent, and the answer whose objective ends lowest is refined on
        (to NULL_REL) and returned; a start from q0 (the posture's) is then never abandoned early.
        resume: None, or (q, info) of a first start `first_start` ran (failed, not in collision): the solve goes on
        from the second start, as its next call would (no task, no record)."""
        seeded = q0 is None
        m = planes.shape[0]
        call = self._calls.get(solve_entry)
        setup = 0.0
        if call is None or (seeded and self._table is None):  # a first solve: compile, build the seed table
            t = time.perf_counter()
            call = self.call(solve_entry)
            if seeded:
                self.table()
            setup = time.perf_counter() - t
        table = self._table if seeded else self._no_table
        if clear is None:
            clear_record, margin, collides, bound = self._no_clear, 0.0, None, self._no_lam
        else:
            clear_record, margin, collides, _, pairs = clear
            bound = np.empty(pairs)  # (the count from Python: a record's field read from Python is a compiled call)
        if m == 0 and task is None:  # (the plan made once: the arm, its table and the scene's Clear, if any)
            plan = (self.direct_seeded[1] if seeded else self.direct_q0[1]) if clear is None else \
                self._scene_plan(seeded, clear_record, margin)
        else:
            plan = records.plan(self.arm, table, planes, clear_record, margin, None if task is None else task.record)
        # (the records made with tuple.__new__: what the namedtuples' own constructors do, at less cost)
        problem = _new(records.Problem, (target, planes, self._no_q0 if seeded else q0, clear_record, margin,
                                         self._no_task if task is None else task.record))
        if record:
            rows = max_iter + 1
            out = _new(records.Out, (np.empty(self.nq), np.zeros(m), np.zeros(N_INFO), np.zeros((rows, self.nq)),
                                     np.zeros(rows), bound))
        else:
            out = _new(records.Out, (np.empty(self.nq), np.zeros(m) if m else self._no_lam, np.zeros(N_INFO),
                                     self._no_path, self._no_lam, bound))
        extra = _new(records.Extra, out[1:])  # (out's arrays: the entry writes them)
        per_call = restarts + 1 if timeout is None else 1  # (with a timeout: the clock between starts)
        if per_call * max_iter > SLICE_ITERATIONS:
            per_call = max(1, SLICE_ITERATIONS // max(max_iter, 1))
        if task is not None and task.has_objective and refine_answer not in self._calls:
            t = time.perf_counter()  # (its first use compiles it, or loads it: setup)
            self.call(refine_answer)
            setup += time.perf_counter() - t
        deadline = None if timeout is None else time.perf_counter() + timeout  # (after the setup)
        answers = 1 if task is None or not task.has_objective else task.answers
        # (the posture's start, compared with others: never abandoned early, so run alone, as a last start is)
        alone = answers > 1 and not seeded
        first, timed_out, rejected, found, refined = 0, False, None, None, 0
        if resume is not None:  # (the first start's answer and counts: the next starts compete with it)
            out.q[:], out.info[:] = resume
            first = 1
        while True:  # (one call for a usual solve; Ctrl-C and the clock are seen between calls)
            lone = alone and first == 0
            last = 1 if lone else min(first + per_call, restarts + 1)
            opts = _new(records.Options, (residual, method, seeded, pose_target, tol, max_iter, 0 if lone else restarts,
                                          seed, record, first, last))
            result = call(BATON, plan, target, problem.q0, opts, out.q, extra,
                          self.workspace_for(seeded, problem, opts, out))
            if result[0] == CHECK:  # a converged start the covers cannot clear: the exact check decides
                if not collides(out.q, bound):
                    result = (1,) + result[1:]
                else:  # in collision: steered out of it within the task (q0's start, a last start), or failed
                    steered, steer_setup = None, 0.0
                    if (not seeded and result[_STARTS_INDEX] == 1) or result[_STARTS_INDEX] > restarts:
                        steered, steer_setup = self._steered(table, problem, opts, out, bound, collides)
                    setup += steer_setup
                    if steered is not None:
                        result = steered
                    else:
                        rejected = out.q.copy()  # (a failed start: the next ones compete with its f)
                        out.info[_CONVERGED_INDEX] = 0.0
                        result = (0,) + result[1:]
                        last = result[_STARTS_INDEX]
                        if last > restarts:
                            break
            if result[0] < 0:
                break
            if answers > 1 and result[0] == 1 and result[1]:  # an answer to refine and compare with the others
                result = self._refine(table, problem, opts, out, True, clear, result, NULL_REL_COMPARE)
                refined += 1
                if found is None or out.info[_OBJECTIVE_END] < found[0]:
                    found = (out.info[_OBJECTIVE_END], out.q.copy(), out.info.copy(), result)
                last = result[_STARTS_INDEX]
                if refined == answers or last > restarts:
                    break
                out.info[_CONVERGED_INDEX] = 0.0  # (the next starts run on, to the next convergence)
            elif result[0] != 0 and not (lone and restarts > 0):
                break
            first = last
            if deadline is not None and time.perf_counter() > deadline:
                timed_out = True
                break
        if result[0] < 0:
            if result[0] == -LAYOUT:  # (solve hands this method C-contiguous copies: a caller that did not)
                raise KernelError("KernelArm.solve takes C-contiguous float64 arrays aligned on 8 bytes (the "
                                  "kernel reads them as they are); pass np.ascontiguousarray(x, dtype=float)")
            if result[0] == -BAD_Q0:
                self.robot.check_q(q0, "q0")  # (raises, saying what is wrong)
                raise InvalidInputError(f"q0 = {q0.tolist()} has a NaN or inf entry, or a continuous joint's "
                                        "(cos, sin) pair off the unit circle; give finite numbers, and build q0 "
                                        "with robot.q_from_angles(angles) where the robot has continuous joints")
            raise transform_error(-result[0], target, "target")
        if found is not None:  # the refined answer whose objective ended lowest, with every start's counts
            _, q_found, info, result = found
            starts, total = out.info[_STARTS], out.info[_TOTAL]
            out.q[:], out.info[:] = q_found, info
            out.info[_STARTS], out.info[_TOTAL] = starts, total
            result = result[:3] + (int(total),) + result[4:5] + (int(starts),) + result[6:]
            start = out.info[_OBJECTIVE_START]  # (its value where the task was solved)
            result = self._refine(table, problem, opts, out, True, clear, result)  # (refined on, to NULL_REL)
            out.info[_OBJECTIVE_START] = start
        in_collision = rejected is not None and np.array_equal(out.q, rejected)
        if task is not None:
            if task.has_objective and found is None:
                result = self._refine(table, problem, opts, out, result[1] and not in_collision, clear, result)
            result = result + (out.info[_OBJECTIVE_START], out.info[_OBJECTIVE_END])
        if in_collision:  # (the best start, converged, is in collision: no start was clear)
            result = result[:1] + (False,) + result[2:]
        if not record:
            return out.q, result, out.lam, self._no_path, self._no_lam, timed_out, setup, in_collision
        n = result[_PATH_INDEX]
        return out.q, result, out.lam, out.path[:n].copy(), out.errors[:n].copy(), timed_out, setup, in_collision

    def _scene_plan(self, seeded: bool, clear: records.Clear, margin: float) -> records.Plan:
        """The Plan of a solve clear of `clear` by `margin` (no planes, the plain task), made once (it costs a
        compiled call, microseconds) and kept for the last PLANS_KEPT such pairs (the Clear itself the key:
        a record made once per scene and chain, kinik.collision.CollisionModel.kernel_clear)."""
        key = (seeded, clear, margin)
        found = self._plans.get(key)
        if found is None:
            with self._plans_lock:
                found = self._plans.get(key)
                if found is None:
                    found = records.plan(self.arm, self._table if seeded else self._no_table, None, clear, margin)
                    if len(self._plans) >= PLANS_KEPT:
                        self._plans.pop(next(iter(self._plans)))  # (the oldest: dicts keep their order)
                    self._plans[key] = found
        return found

    def needs_setup(self, seeded: bool) -> bool:
        """Whether a solve here would first compile (or load) the solve entry, or build the seed table (seeded):
        setup a solve counts apart from its time."""
        return solve_entry not in self._calls or (seeded and self._table is None)

    def _steered(self, table, problem, opts, out, bound, collides) -> tuple:
        """(result, setup): the converged start in out, found in collision, steered out of it in the task's null
        space (kernel.entries.refine_answer with GOAL_CLEARANCE, compiled or loaded on first use: setup, s);
        result its rules.RESULT tuple (status 1) where the covers or coal then find it clear, out holding it,
        else None, out holding the start as it was. Not with planes (their steps are not the task's)."""
        if problem.planes.shape[0]:
            return None, 0.0
        call, setup = self._calls.get(refine_answer), 0.0
        if call is None:
            t = time.perf_counter()
            call = self.call(refine_answer)
            setup = time.perf_counter() - t
        q, info = out.q.copy(), out.info.copy()
        steered = call(self.arm, table, problem, opts, out, CLEAR_REL, GOAL_CLEARANCE)
        if steered[1] and (steered[0] == 0 or not collides(out.q, bound)):  # (status: the pairs left unclear)
            return (1,) + steered[1:], setup
        out.q[:], out.info[:] = q, info
        return None, setup

    def _refine(self, table, problem, opts, out, converged: bool, clear, result, rel: float = NULL_REL) -> tuple:
        """The null-space phase of the answer in out (kernel.entries.refine_answer, to a gain of rel), result's
        fields updated; a refined answer that `clear` finds in collision goes back to the answer it began at."""
        call = self._calls.get(refine_answer) or self.call(refine_answer)
        out.info[_CONVERGED_INDEX] = 1.0 if converged else 0.0  # (an answer in collision is a failure here)
        before = (out.q.copy(), out.info.copy()) if clear is not None and converged else None
        refined = call(self.arm, table, problem, opts, out, rel, GOAL_OBJECTIVE)
        if before is not None and clear[3](out.q):  # (moved into collision: back to the answer it began at)
            start = out.info[_OBJECTIVE_START]
            out.q[:], out.info[:] = before
            out.info[_OBJECTIVE_START] = out.info[_OBJECTIVE_END] = start
            return result
        return result[:1] + refined[1:] if converged else result

    def _single_start(self, target: np.ndarray, tol: float, max_iter: int) -> tuple:
        """(q0, problem, options, out): the records of single LM starts (no restart) of max_iter iterations on
        the pose `target`, each start from q0 (written before it)."""
        q0 = np.zeros(self.nq)
        problem = _new(records.Problem, (np.ascontiguousarray(target, np.float64), _NO_PLANES, q0, self._no_clear, 0.0,
                                         self._no_task))
        opts = _new(records.Options, (1, 0, False, True, tol, max_iter, 0, 0, False, 0, 1))
        out = _new(records.Out, (np.empty(self.nq), self._no_lam, np.zeros(N_INFO), self._no_path, self._no_lam,
                                 self._no_lam))
        return q0, problem, opts, out

    def single_starts(self, target: np.ndarray, tol: float, max_iter: int):
        """start -> one LM run on the pose `target` (4x4 float64, a rigid transform: checked by the caller) from
        `start` (nq float64 within the limits), its converged q (a new array) or None: the kernel's solve entry
        called once per start with records made here once (a branch search's many single starts)."""
        call = self.call(solve_entry)
        q0, problem, opts, out = self._single_start(target, tol, max_iter)
        arguments = (BATON, *records.entry_arguments(self.arm, self._no_table, problem, opts, out))

        def run(start: np.ndarray) -> np.ndarray | None:
            q0[:] = start
            result = call(*arguments)
            return out.q.copy() if result[1] else None  # (result[1]: converged)
        return run

    def branch_search(self, target: np.ndarray, tol: float, max_iter: int, search):
        """search -> one call of the kernel's branch search (kernel.entries.search_branches) on the pose `target`
        (4x4 float64, checked by the caller) with single LM starts of max_iter iterations, the search's state
        in the records.Search `search` (made by the caller; another with the same types may follow); returns
        its SEARCH_ status. The entry is loaded (or compiled) here, before the caller starts its clock."""
        _, problem, opts, out = self._single_start(target, tol, max_iter)
        table = self.table()
        call = self._calls.get(search_branches)
        if call is None:  # (found once, under the robot's lock, as `call` finds the others)
            call = self._calls[search_branches] = self.robot.cached(
                ("direct call", self.frame_id, search_branches.__name__), direct_call, search_branches,
                (self.arm, table, problem, opts, search, out))

        def run(search) -> int:
            return call(self.arm, table, problem, opts, search, out)
        return run

    def samples(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, log manipulability) of the configurations Q (n x nq): see kernel.samples.frame_samples."""
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        H, log_m = np.empty((len(Q), 16)), np.empty(len(Q))
        call_or_recompile(frame_samples, self.arm, Q, H, log_m)
        return H, log_m


def _work_key(seeded: bool, residual: int, planes: int, recorded: int, clear: records.Clear) -> tuple:
    """The kind of a call's workspace (KernelArm._kept): seeded, its residual, its number of planes, the rows of its
    recorded path (-1: none) and its Clear (by identity: made once per scene and chain)."""
    return seeded, residual, planes, recorded, id(clear)


class _Workspaces(threading.local):
    """A KernelArm's workspaces (records.Work) in each thread: seeded and from q0, None until made
    (KernelArm.workspace). Dropped with their thread."""

    seeded = q0 = None
    kept = None  # (calls of other shapes: KernelArm.workspace_for's {key: workspace})


class _WarmUp:
    """The solve entry made ready once per process, in a background thread (see the module's docstring).

    The small compiled helpers a solve on the Pinocchio path needs (the target check, the start rules, the
    seed-table sampler) and the arm's seed table are made ready first, in the caller's thread: numba compiles
    one function at a time, and they would otherwise wait for the kernel's whole compile."""

    def __init__(self):
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self.done = threading.Event()  # the entry is ready, or failed (error)
        self.compiling = threading.Event()  # numba found no cache for it: it compiles (set by _CompileNotice)
        self.error: BaseException | None = None

    def ready(self, arm: "KernelArm") -> bool:
        if self.done.is_set():
            return True  # (a failed warm-up too: the caller's own call then raises its error)
        with self._lock:
            if self._thread is None:
                call_or_recompile(rigid_transform, np.eye(4), np.empty((4, 4)))
                call_or_recompile(start_rules, 0, False, False)
                arm.samples(np.zeros((1, arm.nq)))
                arm.table()  # (the seed table: built, or read from disk, before the compile competes for the GIL)
                self._thread = threading.Thread(target=self._run, args=(arm,), name=_WARM_UP_THREAD, daemon=True)
                self._thread.start()
        while not (self.done.is_set() or self.compiling.is_set()):
            self.done.wait(0.01)  # (a load from the cache is quick: wait for it; a compile is not)
        return self.done.is_set()

    def _run(self, arm: "KernelArm"):
        try:  # (the records made here too: their makers, the workspace's among them, may compile)
            example = (np.zeros(8, dtype=np.int64),
                       *records.entry_arguments(arm.arm, records.no_table(arm.nq),
                                                records.problem(np.eye(4), np.zeros((0, 4)), np.zeros(arm.nq)),
                                                records.options(POSE, LM, False, True, 1e-6, 1, 0, 0, False, 0, 0),
                                                records.out(arm.nq, 0, 0)))
            call_or_recompile(solve_entry, *example)  # (no start runs: first_start = last_start = 0)
        except BaseException as err:  # (kept; the caller's own call into the entry then compiles it, or raises)
            self.error = err
        finally:
            self.done.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for a started warm-up to end (True), or the timeout (s) to pass (False)."""
        return self._thread is None or self.done.wait(timeout)


_WARM_UP_THREAD = "kinik-warm-up"
_warm_up = _WarmUp()


def wait_for_kernel(timeout: float | None = None) -> bool:
    """Wait until the solve entry that `kinik.solve` started loading or compiling in the background is ready
    (True), or the timeout passes (s; False). Returns True at once when nothing was started."""
    return _warm_up.wait(timeout)


def info_result(info: np.ndarray) -> tuple:
    """rules.RESULT's tuple (status 1) of a start's info (rules.INFO's entries): what a solve entry returns for it
    (kernel.loop.result_of)."""
    values = info.tolist()
    return (1, *(kind(values[i]) for i, kind in _RESULT_FIELDS))


#: the entries of rules.RESULT that are counts (ints; the others are floats, but `converged`)
_COUNTS = frozenset(("iterations", "total", "message", "starts", "path_length", "patience"))
#: (index in rules.INFO, the Python type) of each of rules.RESULT's fields after the status
_RESULT_FIELDS = tuple((INFO[k], (lambda x: x > 0.5) if k == "converged" else int if k in _COUNTS else float)
                       for k in RESULT[1:])


def kernel_arm(robot, frame_id: int) -> "KernelArm | str":
    """The robot's KernelArm for this frame, built once; or, where the kernel cannot take the model or
    its check against Pinocchio fails, the reason (a warning says it once: solves run on Pinocchio)."""
    return robot.cached(("kernel", frame_id), _build_kernel_arm, robot, frame_id)


#: kernel_arm_for's key in a robot's cache (Robot.cached) for a frame given by name or None
_KERNEL_FOR = "kernel for"
#: the key of the end effector's KernelArm, kernel_arm_for(robot, None)
DEFAULT_KERNEL_KEY = (_KERNEL_FOR, None)


def kernel_arm_for(robot, frame) -> "KernelArm | str":
    """kernel_arm(robot, robot.frame_id(frame)) for `frame` as a caller gives it (a name, an index, or None:
    the end effector); a name or None is found by one lookup once it has been met."""
    if frame is None or type(frame) is str:  # (names only: True == 1 as a key, but True is not a frame)
        return robot.cached((_KERNEL_FOR, frame), _kernel_arm_for, robot, frame)
    return _kernel_arm_for(robot, frame)


def _kernel_arm_for(robot, frame) -> "KernelArm | str":
    return kernel_arm(robot, robot.frame_id(frame))


def _build_kernel_arm(robot, frame_id: int) -> "KernelArm | str":
    try:
        return KernelArm(robot, frame_id)
    except KernelError as err:
        warnings.warn(f"kinik: robot {robot.name!r} solves on the Pinocchio path: {err}", RuntimeWarning, stacklevel=4)
        return str(err)


# ----------------------------------------------------------------------------- compiling
#: what each entry is, for the line that says it compiles
_WHAT = {**ENTRIES, frame_samples: "the seed-table sampler", check_poses: "the batch target check",
         nearest_gap: "the branch search's distance",
         collision_bounds: "the collision bounds", rigid_transform: "the target check",
         start_rules: "the start rules"}
#: the kernels `kinik compile` makes ready that the compile notice does not announce (small ones, quick to
#: compile: a line for each would bury the ones that take long)
_UNANNOUNCED = (rigid_transform, start_rules)
#: what the compile notice says of how long each takes (bench/results/compile_cold.md; the rest: a few seconds)
_HOW_LONG = {ENTRIES[solve_entry]: "about a minute", ENTRIES[solve_rows]: "about ten seconds",
             ENTRIES[refine_answer]: "about twenty seconds", ENTRIES[search_branches]: "about ten seconds"}
_announced: set = set()
_announce_lock = threading.Lock()


class _CompileNotice(event.Listener):
    """Says once on stderr, when a kernel entry is about to be compiled (numba found no cache for it)."""

    def on_start(self, ev):
        dispatcher = ev.data.get("dispatcher")
        background = threading.current_thread().name == _WARM_UP_THREAD
        if background:  # (whatever the warm-up compiles, the entry or a record's maker: solves do not wait)
            _warm_up.compiling.set()
        what = _WHAT.get(dispatcher)
        if what is None or dispatcher in _UNANNOUNCED:
            return
        background = background and dispatcher is solve_entry
        with _announce_lock:
            if what in _announced:
                return
            _announced.add(what)
        meanwhile = "; solves run on the Pinocchio path meanwhile" if background else ""
        print(f"kinik: compiling {what} (once per machine and kinik version, {_HOW_LONG.get(what, 'a few seconds')}"
              f"{meanwhile}; `kinik compile` does it ahead)", file=sys.stderr, flush=True)

    def on_end(self, ev):
        pass


event.register("numba:compile", _CompileNotice())


def compile_kernels(robot=None, report=None, *, parallel: bool = True) -> dict[str, float]:
    """Compile (or load from numba's disk cache) every kernel entry: the solve (every method, with or
    without planes), the null-space phase, the batch, the branch search, the seed-table sampler, the target
    check, the branch search's distance and the collision bounds, on `robot` (default: the papers' Kinova j2n6s300; every
    robot shares the same compiled code). Returns {what: seconds}; report(what, seconds) is called after
    each (e.g. print). parallel: on a machine of several cores, a second process (`_Helper`) takes part of
    the work, and numba's disk cache joins the two (numba compiles one function at a time in a process):
    the step rule of planes (the KKT step), which the solve entry then loads rather than compiles,
    the kernels that call no solve entry, and the branch search once the solve entry is cached."""
    robot = load("kinova_j2n6s300") if robot is None else robot
    arm = kernel_arm(robot, robot.frame_id())
    if isinstance(arm, str):
        raise KernelError(f"the kernel cannot take robot {robot.name!r}: {arm}")
    times: dict[str, float] = {}

    def timed(what, fn):
        t = time.perf_counter()
        fn()
        times[what] = time.perf_counter() - t
        if report is not None:
            report(what, times[what])

    helper = None
    if parallel and (os.cpu_count() or 1) > 1 and not _compiled_once:  # (once done, numba's disk cache has them)
        helper = _Helper.start(times, report)
    timed(_WHAT[frame_samples], lambda: arm.samples(np.zeros((1, arm.nq))))  # (the seed table's, built below)
    timed(_WHAT[rigid_transform], lambda: call_or_recompile(rigid_transform, np.eye(4), np.empty((4, 4))))
    timed(_WHAT[start_rules], lambda: call_or_recompile(start_rules, 0, False, False))  # (the Pinocchio path's)
    if helper is not None:  # (the other step rules meanwhile, then the solve entry once the helper's are cached)
        timed(_HERE_RULES, lambda: _compile_step_rules(arm, (lm_step, gn_step, nr_step, newton_step)))
        _compile_small(arm, timed)  # (while the helper's step rule, the longer, still compiles)
        helper.wait_for(_HELPER_RULES)
    timed(_WHAT[solve_entry], lambda: arm.call(solve_entry))
    if helper is not None:
        helper.send("search")  # (the solve entry is in numba's cache: the helper's branch search loads it)
    _compile_batch(arm, timed)  # (after the solve entry, which it calls: here, compiled once)
    done = helper.finish() if helper is not None else set()
    if _WHAT[search_branches] not in done:
        _compile_search(arm, timed)
    if helper is None:
        _compile_small(arm, timed)
    if _WHAT[refine_answer] not in done:  # (loaded where compiled)
        timed(_WHAT[refine_answer], lambda: arm.call(refine_answer))
    _compiled_once.append(True)
    return times


#: whether compile_kernels has run in this process: a later call loads what the second process compiled
_compiled_once: list = []

#: the step rules each process of compile_kernels compiles before the solve entry (which then loads them)
_HERE_RULES = "the step rules of LM, Gauss-Newton, Newton and Newton-Raphson"
_HELPER_RULES = "the step rule of planes"


def _step_types(arm: KernelArm) -> tuple:
    """The argument types the solve entry's loop hands its step rules (kernel.steps: arm, options, the
    workspace, f, at_bound, it), from the records the entry is called with (the workspace: records.work's;
    an empty seed table has the table's type, and nothing waits for the seed table to be built)."""
    problem, opts, out = arm._example(seeded=True)
    ws = records.work(arm.arm, records.no_table(arm.nq), problem, opts, out)
    return typeof(arm.arm), typeof(opts), typeof(ws), types.float64, types.boolean, types.int64


def _compile_step_rules(arm: KernelArm, rules: tuple) -> None:
    """Each step rule compiled (or loaded) for the types the solve entry calls it with (`_step_types`)."""
    signature = _step_types(arm)
    for rule in rules:
        rule.compile(signature)


class _Helper:
    """The second process of compile_kernels: it prints each thing it compiled as a JSON line
    {"what": ..., "seconds": ...} and compiles the branch search when told the solve entry is cached."""

    def __init__(self, process, times: dict, report):
        self.process, self.times, self.report, self.done = process, times, report, set()

    @classmethod
    def start(cls, times: dict, report) -> "_Helper | None":
        try:
            process = subprocess.Popen([sys.executable, "-c", "from kinik.compiled import _helper_main; _helper_main()"],
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        except OSError:
            return None
        return cls(process, times, report)

    def _read(self) -> str | None:
        """The next thing the helper compiled (recorded and reported), or None once it has ended."""
        line = self.process.stdout.readline()
        if not line:
            return None
        try:
            item = json.loads(line)
        except ValueError:
            return ""  # (a stray line: not ours)
        what, seconds = item["what"], float(item["seconds"])
        self.times[what] = seconds
        self.done.add(what)
        if self.report is not None:
            self.report(what, seconds)
        return what

    def wait_for(self, what: str) -> None:
        """Until the helper has compiled `what` (or ended: whatever it left is compiled here)."""
        while what not in self.done:
            if self._read() is None:
                return

    def send(self, word: str) -> None:
        try:
            self.process.stdin.write(word + "\n")
            self.process.stdin.flush()
        except OSError:
            pass  # (it ended: finish() tells what it compiled)

    def finish(self) -> set:
        """What the helper compiled, once it has ended."""
        try:
            self.process.stdin.close()
        except OSError:
            pass
        while self._read() is not None:
            pass
        self.process.wait()
        return self.done


def _helper_main() -> None:
    """compile_kernels' second process (see _Helper): the step rule of planes first (the solve entry, whose
    other parts the first process compiles meanwhile, then loads it from numba's cache), the null-space
    phase (it calls no solve entry), then, when told so on stdin, the branch search."""
    robot = load("kinova_j2n6s300")
    arm = kernel_arm(robot, robot.frame_id())

    def timed(what, fn):
        t = time.perf_counter()
        fn()
        print(json.dumps({"what": what, "seconds": time.perf_counter() - t}), flush=True)

    timed(_HELPER_RULES, lambda: _compile_step_rules(arm, (constrained_step,)))
    timed(_WHAT[refine_answer], lambda: arm.call(refine_answer))
    if sys.stdin.readline().strip() == "search":
        _compile_search(arm, timed)


def _compile_batch(arm: KernelArm, timed) -> None:
    """The batch entry, on one row (its records' types)."""
    from .kernel.batch import Rows, Solved

    rows = Rows(np.eye(4)[None].copy(), np.zeros((0, 3)), np.zeros((0, arm.nq)), np.zeros(1, np.int64), 0,
                np.zeros(1, np.bool_), records.no_task())
    solved = Solved(np.zeros((1, arm.nq)), np.zeros((1, N_INFO)))
    opts = records.options(POSE, LM, True, True, 1e-6, 1, 0, 0, False)
    timed(_WHAT[solve_rows], lambda: solve_rows(arm.arm, arm.table(), rows, opts, solved))


def _compile_search(arm: KernelArm, timed) -> None:
    """The branch search's entry, on a search that stops at once (no start: its records' types)."""
    clusters = arm.table().bounds.shape[0]
    search = records.search(np.zeros(arm.nq), np.zeros(0, np.int64), np.zeros(arm.nq), np.zeros(arm.nq),
                            np.zeros(arm.nv, np.bool_), 1e-3, 1, 1, clusters, 0)
    timed(_WHAT[search_branches], lambda: arm.branch_search(np.eye(4), 1e-6, 1, search)(search))


def _compile_small(arm: KernelArm, timed) -> None:
    """The small kernels that call no solve entry: the batch target check, the branch search's distance and
    the collision bounds (of the arm's robot, if it has collision geometry)."""
    timed(_WHAT[check_poses], lambda: check_poses(np.eye(4)[None], np.empty((1, 4, 4))))
    robot = arm.robot
    if robot.collision_model is not None and robot.collision_model.ngeoms:
        far = Scene([Sphere(0.01, (10.0, 0.0, 0.0))])  # (any scene: one compiled function serves them all)
        timed(_WHAT[collision_bounds], lambda: robot.in_collision(robot.neutral(), far))
    timed(_WHAT[nearest_gap], lambda: nearest_gap(np.zeros(arm.nv), np.zeros((1, arm.nv)), 1,
                                                  np.zeros(arm.nv, dtype=np.bool_)))
