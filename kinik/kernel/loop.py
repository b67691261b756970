"""The compiled IK loop: one loop for every method, each method a step rule (kernel.steps).

It computes what kinik.solvers computes on the Pinocchio path (the readable reference, tested iterate by
iterate against this):

    run_start    one start: iterate the step rule until |F| < tol (and the planes' violation < min(tol,
                 CTOL)), the rule stops, the start stalls (`rules.start_rules`: patience, abandonment) or
                 max_iter; a failed unconstrained start returns its best iterate
    run_starts   starts until one converges or the restarts are spent (kernel.starts: q0 or the seed
                 table's candidates, then random configurations), the best kept in an Out record, so that
                 a caller may call again for more starts (timeouts; Ctrl-C between calls)
    solve        run_starts in the caller's workspace where it fits the call (else one of its own), once the
                 target and q0 are checked
kernel.entries holds what Python calls. The step rule is chosen by options.method (and planes) at run time
(steps.step), so the loop, every rule with it, compiles once: numba compiles a function once per argument
types, and rules handed in as functions would compile the loop once per rule.

Nothing here has a clock: the caller bounds the time by calling again for more starts.
"""

from __future__ import annotations

import math


from .jit import kernel_jit
from .kinematics import on_a_limit
from .records import copy, copy_matrix, fill, laid_out, workspace
from .rules import (BAD_Q0, CHECK, CONVERGED, CTOL, GO_ON, HAVE_LAM, INFO, KKT_POINT, LAYOUT, MAX_ITER, MU, NO_PROGRESS,
                    RHO, ROSE, VIOL_BEST, VIOL_IT, start_rules)
from .se3 import log6_act_inv
from .starts import start_q, valid_start
from .steps import evaluate, evaluate_value, half_sq, step, violation
from .kkt import VIOLATION
from .cover import bounds
from .targets import rigid_transform

__all__ = ["run_start", "run_starts", "solve", "result_of", "final_errors"]

_CONVERGED, _F, _ITERATIONS, _MESSAGE, _STARTS, _TOTAL = (INFO[k] for k in ("converged", "f", "iterations",
                                                                            "message", "starts", "total"))
_VIOLATION, _POSITION, _ORIENTATION, _ERROR, _PATH, _PATIENCE = (
    INFO[k] for k in ("violation", "position_error", "orientation_error", "error", "path_length", "patience"))


@kernel_jit(nogil=True, error_model="numpy", inline="always")  # (into run_starts, its one caller)
def run_start(arm, options, ws, patience, rel, abandon):
    """One start from ws.q_start with the method's step rule (steps.step). Leaves ws.q (the converged or, unconstrained,
    the best iterate), ws.lam and, recorded, ws.path / ws.errors; ws.stats holds the start's fields at
    rules.INFO's indices (converged, f, iterations, message, violation, errors, path length, patience)."""
    tol, max_iter, planes, record = options.tol, options.max_iter, ws.planes, options.record
    # (the fields the loop touches, read once: a record's field read at every turn counts a reference)
    q, q_new, q_best, T, T_new, r, r_new, J, J_new = ws.q, ws.q_new, ws.q_best, ws.T, ws.T_new, ws.r, ws.r_new, ws.J, \
        ws.J_new
    path, errors, kkt, carry = ws.path, ws.errors, ws.kkt, ws.carry
    ctol = min(tol, CTOL)
    copy(ws.q_start, q)
    fill(ws.lam, 0.0)
    fill(kkt, 0.0)
    carry[MU], carry[RHO], carry[VIOL_BEST], carry[VIOL_IT], carry[HAVE_LAM] = 1.0, 0.0, math.inf, 0, 0
    evaluate(arm, options, ws, q, T, r, J)
    f = half_sq(r)
    copy(q, q_best)
    best_seen = f  # the best iterate's f (returned when the start fails)
    at_bound = on_a_limit(arm, q)
    n_path = 0
    if record:
        copy(q, path[0])
        errors[0] = math.sqrt(2.0 * f)
        n_path = 1
    increases, best_f, best_it = 0, f, 0  # the progress watch
    message, converged, iterations, viol = MAX_ITER, False, max_iter, 0.0
    done = False
    for it in range(1, max_iter + 1):
        viol = violation(planes, T)
        if 2.0 * f < tol * tol and viol < ctol:
            message, converged, iterations, done = CONVERGED, True, it - 1, True
            break
        code, f_new, at_bound_new = step(arm, options, ws, f, at_bound, it)
        if code != GO_ON:  # the rule stops the start; the iterate is unchanged
            message, converged, iterations, done = code, code == KKT_POINT, it - 1, True
            viol = kkt[VIOLATION]
            break
        copy(q_new, q)  # the next iterate
        copy_matrix(T_new, T)
        copy(r_new, r)
        copy_matrix(J_new, J)
        rose = f_new > f
        f, at_bound = f_new, at_bound_new
        if record:
            copy(q, path[n_path])
            errors[n_path] = math.sqrt(2.0 * f)
            n_path += 1
        if f < best_seen:
            copy(q, q_best)
            best_seen = f
        if rose:
            increases += 1
            if abandon > 0 and increases >= abandon:
                message, iterations, done = ROSE, it, True
                break
        if f < best_f * (1 - rel):
            best_f, best_it = f, it
        elif it - best_it >= patience:
            message, iterations, done = NO_PROGRESS, it, True
            break
    if not done:  # max_iter
        viol = violation(planes, T)
        converged = math.sqrt(2.0 * f) < tol and viol < ctol
        message = CONVERGED if converged else MAX_ITER
    if not converged and planes.shape[0] == 0 and best_seen < f:  # a failed start returns its best iterate
        copy(q_best, q)
        f = best_seen
        evaluate_value(arm, options, ws, q, T, r)  # (its pose, for the errors below)
    st = ws.stats
    st[_CONVERGED], st[_F], st[_ITERATIONS], st[_MESSAGE] = 1.0 if converged else 0.0, f, iterations, message
    st[_VIOLATION], st[_PATH], st[_PATIENCE], st[_ERROR] = viol, n_path, patience, math.sqrt(2.0 * f)
    final_errors(options, ws)


@kernel_jit(nogil=True, error_model="numpy")
def final_errors(options, ws):
    """The start's position error |p - p*| (m) and, for a pose target, orientation error |log3(R*^T R)|
    (rad; else 0), at its returned q (ws.T)."""
    T, target = ws.T, ws.target
    d = 0.0
    for a in range(3):
        d += (T[a, 3] - target[a, 3]) ** 2
    ws.stats[_POSITION] = math.sqrt(d)
    ws.stats[_ORIENTATION] = 0.0
    if options.pose_target:
        tw = ws.twist
        log6_act_inv(target, T, tw)
        ws.stats[_ORIENTATION] = math.sqrt(tw[3] ** 2 + tw[4] ** 2 + tw[5] ** 2)


@kernel_jit(nogil=True, error_model="numpy", inline="always")  # (into kernel.entries.solve, its one caller)
def solve(arm, table, problem, options, out, ws):
    """Starts options.first_start ... options.last_start - 1 of the solve (run_starts), in the workspace ws
    (records.workspace: the caller's where it fits the call, else one of the call's own), once the target and
    q0 are checked. Returns result_of's tuple: run_starts' status, or -code: a
    refused target (kernel.targets.rigid_transform's codes) or q0 (BAD_Q0), or either laid out otherwise
    (LAYOUT: the usual call hands on the caller's arrays as they are, read only)."""
    if not (laid_out(problem.target) and laid_out(problem.q0)):
        return _refused(LAYOUT)
    ws = workspace(ws, arm, table, problem, options, out)
    code = rigid_transform(problem.target, ws.target)  # (its rotation made exactly orthonormal)
    if code != 0:
        return _refused(code)
    if not options.seeded and not valid_start(arm, problem.q0):
        return _refused(BAD_Q0)
    return run_starts(arm, table, problem, options, out, ws)


@kernel_jit(nogil=True, error_model="numpy")
def run_starts(arm, table, problem, options, out, ws):
    """Starts options.first_start ... options.last_start - 1 with the method's step rule, until one converges
    or the restarts are spent; the best start so far is kept in `out` (q, lam, info at rules.INFO's indices,
    path, errors). ws: the workspace (records.work) with the checked target in ws.target; a caller running
    many solves of one target (the branch search) reuses it, every field a start reads being written first.
    Returns result_of's tuple: the status (1 over, 0 starts remain, CHECK: a start converged and the sphere
    covers (problem.clear) cannot tell it clear of every pair by problem.margin: out.bound holds each pair's
    bound, the caller checks exactly and calls again for the next starts if it is not), then the info."""
    info, m = out.info, ws.c.size
    if options.first_start == 0:
        fill(info, 0.0)
    for s in range(options.first_start, options.last_start):
        patient = start_q(arm, table, problem, options, ws, s)
        patience, rel, abandon = start_rules(options.method, m > 0, s + 1 <= options.restarts and not patient)
        run_start(arm, options, ws, patience, rel, abandon)
        st = ws.stats
        info[_STARTS] = s + 1
        info[_TOTAL] += st[_ITERATIONS]
        better = s == 0
        if not better:  # success first, then the smaller violation, then the smaller f
            if (st[_CONVERGED] > 0.5) != (info[_CONVERGED] > 0.5):
                better = st[_CONVERGED] > 0.5
            elif st[_VIOLATION] != info[_VIOLATION]:
                better = st[_VIOLATION] < info[_VIOLATION]
            else:
                better = st[_F] < info[_F]
        if better:
            copy(ws.q, out.q)
            copy(ws.lam, out.lam)
            for k in range(info.size):
                if k != _STARTS and k != _TOTAL:
                    info[k] = st[k]
            n = int(st[_PATH])
            if options.record:
                copy_matrix(ws.path[:n], out.path[:n])
                copy(ws.errors[:n], out.errors[:n])
        if st[_CONVERGED] > 0.5 and problem.clear.pairs.shape[0] > 0:  # (it is in out: a convergence is better)
            if bounds(arm, ws.q, problem.clear, problem.margin, ws.poses, ws.centres, out.bound) > 0:
                return result_of(CHECK, info)  # some pair may be closer than the margin: the exact check decides
        if info[_CONVERGED] > 0.5 or s + 1 > options.restarts:
            return result_of(1, info)
    return result_of(0, info)


@kernel_jit(nogil=True, inline="always")
def result_of(status, info):
    """(status, converged, iterations, total, message, starts, violation, position_error, orientation_error,
    error, path_length, patience): rules.RESULT, ints as ints (one boxed tuple: no array for Python to read;
    the objective's values stay in out.info, read by Python only where there is one)."""
    return (status, info[_CONVERGED] > 0.5, int(info[_ITERATIONS]), int(info[_TOTAL]), int(info[_MESSAGE]),
            int(info[_STARTS]), info[_VIOLATION], info[_POSITION], info[_ORIENTATION], info[_ERROR],
            int(info[_PATH]), int(info[_PATIENCE]))


@kernel_jit(nogil=True, inline="always")
def _refused(code):
    return (-code, False, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0)
