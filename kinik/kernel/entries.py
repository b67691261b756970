"""The entries Python calls: `solve` (one target), `solve_rows` (the rows of a batch's chunk), `refine_answer`
(the null-space phase of an answer, compiled apart: only a solve with an objective needs it) and
`search_branches` (kinik.branches' search, start after start through `loop.run_starts`).

`solve` and `solve_rows` run `loop.solve`, whose step rule options.method chooses at run time (`steps.step`), so the kernel
compiles once, with every method in it, on its first use (kinik.compiled says so on stderr). `solve`
releases the GIL for its solve and hands it to the next thread without a sleep (kernel.handoff);
`solve_rows` calls `solve` for each row, with a baton of its own (its thread stays in the kernel between
rows: nothing to hand over), so that the two entries share all their compiled code.

Determinism: row i's random restarts draw from the stream `starts.row_seed(seed, first_index + i)`, so a
row's answer is a function of (robot, target, q0, options, seed, its index in the batch) alone, whatever
the chunking, the thread or the process that solves it.
"""

from __future__ import annotations

import numpy as np

import math

from . import loop
from .handoff import SPIN, enter, leave
from .jit import kernel_jit
from .kinematics import forward
from .nullspace import objective, refine
from .records import Extra, Options, Out, Problem, copy, copy_matrix, empty_clear, new_plan, work
from .cover import bounds
from .rules import (BUDGET, FOUND, GOAL_CLEARANCE, HEAD, INFO, MISSES, N_INFO, NEXT_CLUSTER, NEXT_RANDOM, POSITION,
                    SEARCH_DONE, SEARCH_FULL, SEARCH_GO_ON, SEARCH_NEED_RANDOMS, TAIL, TRIED)
from .starts import _ranked, _scores, best_column, query, row_seed
from .turns import nearest_copy, nearest_gap, reflections
from .steps import half_sq
from .targets import rigid_transform

__all__ = ["solve", "solve_rows", "refine_answer", "search_branches", "ENTRIES"]

_CONVERGED, _F, _ERROR, _POSITION, _ORIENTATION, _OBJECTIVE_START, _OBJECTIVE_END = (
    INFO[k] for k in ("converged", "f", "error", "position_error", "orientation_error", "objective_start",
                      "objective_end"))


@kernel_jit(nogil=True, error_model="numpy")
def solve(baton, plan, target, q0, options, q, extra, ws):
    """`loop.solve` between the baton's enter and leave (kernel.handoff), on plan's arm and table and the problem
    (target, plan.planes, q0, plan.clear, plan.margin, plan.task), its answer written to q and extra
    (records.Extra; an empty extra.info: one of the call's own), in the workspace ws where it fits the call
    (records.workspace). The usual call hands on a plan and an extra made once, its thread's workspace, and
    its target, q0 and q: few objects for numba to unbox, and so few for the caches to lose between calls."""
    enter(baton)
    info = extra.info if extra.info.size > 0 else np.zeros(N_INFO)
    problem = Problem(target, plan.planes, q0, plan.clear, plan.margin, plan.task)
    out = Out(q, extra.lam, info, extra.path, extra.errors, extra.bound)
    result = loop.solve(plan.arm, plan.table, problem, options, out, ws)
    leave(baton, SPIN)
    return result


@kernel_jit(nogil=True, error_model="numpy")
def solve_rows(arm, table, batch, options, solved):
    """Starts options.first_start ... last_start - 1 of each row in batch.rows (kernel.batch.Rows), into
    solved (kernel.batch.Solved); batch.done[r]: row r's solve is over."""
    nq = solved.q.shape[1]
    target = np.eye(4)
    q0 = np.zeros(nq)
    no_planes = np.zeros((0, 4))
    no_lam, no_path, no_errors = np.zeros(0), np.zeros((0, nq)), np.zeros(0)
    plan = new_plan(arm, table, no_planes, empty_clear(), 0.0, batch.task)  # (a batch's rows are checked for
    own_baton = np.zeros(8, dtype=np.int64)                                 # collisions by Python, after)
    o = options
    ws = work(arm, table, Problem(target, no_planes, q0, plan.clear, 0.0, batch.task), o,
              Out(q0, no_lam, no_errors, no_path, no_errors, no_errors))  # (the rows' one workspace)
    for k in range(batch.rows.size):
        r = batch.rows[k]
        if o.pose_target:
            copy_matrix(batch.poses[r], target)
        else:
            for a in range(3):
                target[a, 3] = batch.points[r, a]  # (the rotation block stays the identity)
        if batch.q0s.shape[0] == 1:
            copy(batch.q0s[0], q0)
        elif batch.q0s.shape[0] > 1:
            copy(batch.q0s[r], q0)
        row = Options(o.residual, o.method, o.seeded, o.pose_target, o.tol, o.max_iter, o.restarts,
                      row_seed(o.seed, batch.first_index + r), False, o.first_start, o.last_start)
        extra = Extra(no_lam, solved.info[r], no_path, no_errors, no_errors)
        status = solve(own_baton, plan, target, q0, row, solved.q[r], extra, ws)[0]
        batch.done[r] = status > 0  # (the targets are checked: 0 or 1)


@kernel_jit(nogil=True, error_model="numpy")
def refine_answer(arm, table, problem, options, out, rel, goal):
    """The null-space phase (kernel.nullspace.refine, to a gain of rel) of the answer `solve` left in out: a
    converged out.q refined within the task's tol, its errors in out.info; a failed one's objective value alone.
    goal GOAL_OBJECTIVE: the task's objective, its values to out.info (objective_start, objective_end);
    GOAL_CLEARANCE: the clearance (kernel.clearance) of a converged out.q, then the covers' bounds at the q
    it ends at in out.bound (kernel.cover.bounds), the status how many are under problem.margin. Returns
    loop.result_of's tuple."""
    ws = work(arm, table, problem, options, out)
    rigid_transform(problem.target, ws.target)  # (the target as `solve` took it)
    copy(out.q, ws.q)
    info = out.info
    if info[_CONVERGED] > 0.5:
        phi0, phi = refine(arm, options, ws, rel, goal)
        copy(ws.q, out.q)
        info[_F] = half_sq(ws.r)
        info[_ERROR] = math.sqrt(2.0 * info[_F])
        loop.final_errors(options, ws)
        info[_POSITION], info[_ORIENTATION] = ws.stats[_POSITION], ws.stats[_ORIENTATION]
    else:
        forward(arm, ws.q, ws.cs, ws.zo, ws.T)
        phi0 = phi = objective(arm, ws, ws.q, ws.T, goal)
    if goal == GOAL_CLEARANCE:
        return loop.result_of(bounds(arm, out.q, problem.clear, problem.margin, ws.poses, ws.centres, out.bound), info)
    info[_OBJECTIVE_START], info[_OBJECTIVE_END] = phi0, phi
    return loop.result_of(1, info)


@kernel_jit(nogil=True, error_model="numpy")
def search_branches(arm, table, problem, options, search, out):
    """kinik.branches.search's loop for a pose (problem.target): single starts (options: one start from
    problem.q0, which each start overwrites) from the queue of reflections first, then the seed table's
    clusters best first (their best samples), then search.randoms, until search.patience starts in a row find
    nothing new (SEARCH_DONE) or search.found is full (SEARCH_FULL); at most state[BUDGET] starts a call. A converged q farther than
    search.separation from every branch found (angles modulo a turn: nearest_gap) is a new branch: its copy
    nearest search.reference goes to search.found (the start's info to search.info), its reflections to the queue. Returns a SEARCH_ status."""
    st = search.state
    ws = work(arm, table, problem, options, out)  # (one workspace for the call's starts: loop.run_starts)
    rigid_transform(problem.target, ws.target)  # (checked by the caller: made exactly orthonormal, as `solve` does)
    clusters = search.scores.size
    block = np.empty(table.largest, dtype=np.float32)  # (a cluster's samples' scores)
    if st[NEXT_CLUSTER] == 0 and st[TRIED] == 0 and clusters > 0:  # (the clusters' scores, once a search)
        query(options.residual, problem.target, search.query)
        first = clusters - clusters
        _scores(table.columns, first, clusters, search.query, search.scores, options.residual == POSITION)
    tried = 0
    while st[MISSES] < search.patience and st[FOUND] < search.found.shape[0]:
        if tried >= st[BUDGET]:
            return SEARCH_GO_ON
        if st[HEAD] < st[TAIL]:
            copy(search.queue[st[HEAD]], problem.q0)
            st[HEAD] += 1
        elif st[NEXT_CLUSTER] < clusters:
            c = _ranked(search.scores, search.ranks, search.taken, st[NEXT_CLUSTER])
            a, b = table.bounds[c, 0], table.bounds[c, 1]
            row = a + best_column(table.columns, clusters + a, clusters + b, search.query, options.residual == POSITION,
                                  block)
            copy(table.q[table.order[row]], problem.q0)
            st[NEXT_CLUSTER] += 1
        elif st[NEXT_RANDOM] < search.randoms.shape[0]:
            copy(search.randoms[st[NEXT_RANDOM]], problem.q0)
            st[NEXT_RANDOM] += 1
        else:
            return SEARCH_NEED_RANDOMS
        tried += 1
        st[TRIED] += 1
        if not loop.run_starts(arm, table, problem, options, out, ws)[1]:
            st[MISSES] += 1
            continue
        k = st[FOUND]
        if k > 0 and nearest_gap(out.q, search.found, k, search.wrapped) <= search.separation:
            st[MISSES] += 1
            continue
        nearest_copy(out.q, search.reference, search.turn, search.lower, search.upper, search.found[k])
        copy(out.info, search.info[k])
        st[FOUND] = k + 1
        st[MISSES] = 0
        st[TAIL] = reflections(search.found[k], search.turn, search.lower, search.upper, search.queue, st[TAIL])
    return SEARCH_DONE if st[MISSES] >= search.patience else SEARCH_FULL


#: every entry, with what it is (kinik.compiled's compile notice and `kinik compile`)
ENTRIES = {solve: "the IK kernel", solve_rows: "the batch IK kernel", refine_answer: "the null-space phase",
           search_branches: "the branch search"}
