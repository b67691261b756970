"""The step rules of the compiled loop: one per method, and one for constrained solves (KKT).

With F = F(q) the residual, J = dF/dq, f = |F|^2 / 2 and g = J^T F (kinik.solvers has the same table):

    lm_step          dq = -(J^T J + lambda I)^-1 g, lambda = LM_W |F|^2 + LM_MIN   full step
    gn_step          dq = -J^+ F (minimum norm, rcond GN_RCOND)                   Armijo backtracking on f
    newton_step      dq = -(J^T J + S)^-1 g, S = sum F_i d2F_i (made PD)          Armijo backtracking on f
    nr_step          dq = -J^+ F                                                   full step
    constrained_step the KKT step of any method (kernel.kkt), backtracking on the l1 merit f + mu |c|_1

Every trial is q <- clip(integrate(q, alpha dq), lower, upper); a joint on a limit that dq pushes
outward is frozen (its dq_j = 0) and the direction solved again. A step rule reads the current iterate
(ws.q, ws.r, ws.J, f) and leaves the next one in ws.q_new, ws.T_new, ws.r_new, ws.J_new; it returns
(code, f_new, on a limit): code GO_ON, or why the start stops (the iterate is then unchanged).
"""

from __future__ import annotations

import numpy as np
from .jit import kernel_jit

from .kinematics import forward, hessian, integrate, jacobian, project, pushed_out
from .kkt import VIOLATION, FAR, kkt_correction, kkt_step, kkt_stop, multiplier_estimate
from .records import copy, fill
from .linalg import cholesky, cholesky_solve, lstsq, make_positive_definite
from .residual import local_axes, matrix_second_order, position_second_order, pull_back, residual, shape, value
from .rules import (ARMIJO_C, FLAT_G2, GN_RCOND, GO_ON, GN, LM, LM_MIN, LM_W, LOCAL_MIN, LS_FAILED, MAX_HALVINGS,
                    MAX_STEP, MU_MARGIN, MU_MIN, NEWTON, NOT_FINITE, POSE, POSITION, RHO_DOWN, RHO_MAX, RHO_MIN,
                    RHO_UP, STALL, STALLED_C, UNSHAPED, VIOL_PROGRESS)
from .rules import HAVE_LAM, MU, RHO, VIOL_BEST, VIOL_IT
from .se3 import act_inv, pose_second_order

__all__ = ["evaluate", "evaluate_value", "half_sq", "violation", "step", "lm_step", "gn_step", "newton_step", "nr_step",
           "constrained_step",
           "MU", "RHO", "VIOL_BEST", "VIOL_IT", "HAVE_LAM"]


# ----------------------------------------------------------------------------- evaluation
@kernel_jit(nogil=True, error_model="numpy")
def evaluate(arm, options, ws, q, T, r, J):
    """T = the frame's pose at q, r = F(q) and J = dF/dq (exact, but for plain LM: J_local)."""
    forward(arm, q, ws.cs, ws.zo, T)
    residual_jacobian(arm, options, ws, T, r, J)


@kernel_jit(nogil=True, error_model="numpy")
def evaluate_value(arm, options, ws, q, T, r):
    """T = the frame's pose at q and r = F(q) alone (a line search's trial)."""
    forward(arm, q, ws.cs, ws.zo, T)
    value(options.residual, T, ws.target, r)
    task = ws.task
    if task.axes != UNSHAPED:
        shape(options.residual, task.axes, ws.target, task.weights, task.tolerance, r, ws.J, bool(False))


@kernel_jit(nogil=True, error_model="numpy")
def residual_jacobian(arm, options, ws, T, r, J):
    """r = F and J = dF/dq at the q of the last `forward` (T, ws.zo)."""
    jacobian(arm, T, ws.zo, local_axes(options.residual), ws.Jf)
    # plain LM steps with J_lm (pose: J_local, no Jlog6); a weighted error keeps Jlog6, whose free components
    # stay large at the answer (J_local is Jlog6's O(|F|) approximation only where all of F is small)
    task = ws.task
    exact = options.method != LM or ws.c.size > 0 or task.axes != UNSHAPED
    residual(options.residual, T, ws.target, ws.Jf, exact, r, J)
    if task.axes != UNSHAPED:  # (the weighted, tolerated residual: kernel.residual.shape)
        shape(options.residual, task.axes, ws.target, task.weights, task.tolerance, r, J, bool(True))


@kernel_jit(nogil=True)
def half_sq(r):
    """f = |r|^2 / 2."""
    s = 0.0
    for x in r:
        s += x * x
    return 0.5 * s


@kernel_jit(nogil=True)
def _plane(planes, i, T):
    """c_i = n_i . p - o_i: plane i's constraint at the pose T (m)."""
    return planes[i, 0] * T[0, 3] + planes[i, 1] * T[1, 3] + planes[i, 2] * T[2, 3] - planes[i, 3]


@kernel_jit(nogil=True)
def violation(planes, T):
    """max_i |c_i| over the planes (rows n_x n_y n_z o; 0 without): the constraints' violation (m)."""
    v = 0.0
    for i in range(planes.shape[0]):
        v = max(v, abs(_plane(planes, i, T)))
    return v


@kernel_jit(nogil=True)
def _l1_violation(planes, T):
    """|c|_1 over the planes (m)."""
    s = 0.0
    for i in range(planes.shape[0]):
        s += abs(_plane(planes, i, T))
    return s


@kernel_jit(nogil=True, error_model="numpy")
def _trial(arm, q, dq, alpha, out, scratch):
    """out = clip(integrate(q, alpha dq), lower, upper); whether some joint ended on a limit."""
    for k in range(dq.size):
        scratch[k] = alpha * dq[k]
    integrate(arm, q, scratch, out)
    return project(arm, out)


# ----------------------------------------------------------------------------- directions
@kernel_jit(nogil=True, error_model="numpy")
def _normal_equations(J, r, M, g):
    """M = J^T J, g = J^T F; returns |g|^2."""
    n_res, nv = J.shape
    gg = 0.0
    for a in range(nv):
        s = 0.0
        for i in range(n_res):
            s += J[i, a] * r[i]
        g[a] = s
        gg += s * s
        for b in range(a, nv):
            s = 0.0
            for i in range(n_res):
                s += J[i, a] * J[i, b]
            M[a, b] = s
            M[b, a] = s
    return gg


@kernel_jit(nogil=True, error_model="numpy")
def _cholesky_step(M, g, frozen, L, dq):
    """dq = -M~^-1 g by Cholesky, M~ = M with the frozen joints' rows and columns those of I (their dq is 0).
    A Cholesky that fails gives NaN (the trial is then not finite)."""
    nv = g.size
    Mw = M
    if frozen.any():
        Mw = M.copy()
        for j in range(nv):
            if frozen[j]:
                for i in range(nv):
                    Mw[i, j] = 0.0
                    Mw[j, i] = 0.0
                Mw[j, j] = 1.0
    if not cholesky(Mw, L):
        fill(dq, np.nan)
        return
    for i in range(nv):
        dq[i] = 0.0 if frozen[i] else g[i]
    cholesky_solve(L, dq, dq)
    for i in range(nv):
        dq[i] = -dq[i]


@kernel_jit(nogil=True, error_model="numpy")
def _newton_direction(M, g, frozen, L, dq):
    """dq = -M~^-1 g with M~ = M (frozen rows and columns those of I) made positive definite (a modified
    Newton: linalg.make_positive_definite)."""
    nv = g.size
    Mw = M.copy()
    for j in range(nv):
        if frozen[j]:
            for i in range(nv):
                Mw[i, j] = 0.0
                Mw[j, i] = 0.0
            Mw[j, j] = 1.0
    Mp = np.empty((nv, nv))
    make_positive_definite(Mw, Mp)
    _cholesky_step(Mp, g, frozen, L, dq)


@kernel_jit(nogil=True, error_model="numpy")
def _least_squares_step(J, r, frozen, rcond, dq):
    """dq = -J~^+ F, J~ = J with the frozen joints' columns zero (rcond < 0: numpy's default)."""
    Jw = J
    if frozen.any():
        Jw = J.copy()
        for j in range(J.shape[1]):
            if frozen[j]:
                for i in range(J.shape[0]):
                    Jw[i, j] = 0.0
    lstsq(Jw, r, rcond, dq)
    for i in range(dq.size):
        dq[i] = -dq[i]


@kernel_jit(nogil=True, error_model="numpy")
def _lm_direction(arm, ws, f):
    """dq = -(J^T J + lambda I)^-1 g with the joints in ws.active frozen."""
    lam = LM_W * (2.0 * f) + LM_MIN  # lambda = 0.01 |F|^2 + 1e-9
    M = ws.M  # (a field read once, not at every turn of the loop: each read counts a reference)
    for a in range(arm.nv):
        M[a, a] += lam
    _cholesky_step(ws.M, ws.g, ws.active, ws.L, ws.dq)


@kernel_jit(nogil=True, error_model="numpy")
def _freeze_and_retry(arm, ws, at_bound):
    """Whether the step just solved pushes joints on a limit outward: they are then marked in ws.active
    (to be frozen, the step solved again)."""
    return at_bound and pushed_out(arm, ws.q, ws.dq, ws.active)


@kernel_jit(nogil=True, error_model="numpy")
def _second_order(arm, options, ws, S):
    """S = sum_i F_i d2F_i/dq2 at the current iterate (ws.q, ws.r): its FK again, then kinematic Hessians.
    A weighted residual's S is the plain residual's terms weighed by residual.pull_back of F_w."""
    nv = arm.nv
    F = ws.r
    task = ws.task
    if task.axes != UNSHAPED:
        F = np.empty(ws.r.size)
        pull_back(options.residual, task.axes, ws.target, task.weights, ws.r, F)
    forward(arm, ws.q, ws.cs, ws.zo, ws.T)
    J_lwa = np.empty((6, nv))
    jacobian(arm, ws.T, ws.zo, False, J_lwa)
    H = np.empty((6, nv, nv))
    res = options.residual
    if res == POSE:
        J_local = np.empty((6, nv))
        jacobian(arm, ws.T, ws.zo, True, J_local)
        hessian(arm, ws.T, J_lwa, bool(True), H)
        M = np.empty((4, 4))
        act_inv(ws.target, ws.T, M)
        pose_second_order(M, F, J_local, H, S)
    else:
        hessian(arm, ws.T, J_lwa, bool(False), H)
        if res == POSITION:
            position_second_order(F, H, S)
        else:
            matrix_second_order(F, ws.T, J_lwa, H, S)


# ----------------------------------------------------------------------------- globalisation
@kernel_jit(nogil=True, error_model="numpy")
def _full_step(arm, options, ws, f):
    """The trial q + dq, taken whatever f does; NOT_FINITE when F there is not (a singular step)."""
    nb = _trial(arm, ws.q, ws.dq, 1.0, ws.q_new, ws.scratch)
    evaluate(arm, options, ws, ws.q_new, ws.T_new, ws.r_new, ws.J_new)
    f_new = half_sq(ws.r_new)
    if not f_new < np.inf:
        return NOT_FINITE, f, False
    return GO_ON, f_new, nb


@kernel_jit(nogil=True, error_model="numpy")
def _armijo(arm, options, ws, f):
    """Backtracking from alpha = min(1, MAX_STEP / |dq|_inf), halving until f(q + alpha dq) <= f + ARMIJO_C
    alpha g.dq (at most MAX_HALVINGS); LS_FAILED when none is accepted."""
    gdq = 0.0
    big = 1e-300
    g, dq = ws.g, ws.dq
    for a in range(arm.nv):
        gdq += g[a] * dq[a]
        big = max(big, abs(dq[a]))
    alpha = min(1.0, MAX_STEP / big)
    for _ in range(MAX_HALVINGS):
        nb = _trial(arm, ws.q, ws.dq, alpha, ws.q_new, ws.scratch)
        evaluate_value(arm, options, ws, ws.q_new, ws.T_new, ws.r_new)
        f_new = half_sq(ws.r_new)
        if f_new <= f + ARMIJO_C * alpha * min(gdq, 0.0):
            residual_jacobian(arm, options, ws, ws.T_new, ws.r_new, ws.J_new)  # (its FK was the last one)
            return GO_ON, f_new, nb
        alpha *= 0.5
    return LS_FAILED, f, False


# ----------------------------------------------------------------------------- the step rules
@kernel_jit(nogil=True, error_model="numpy", inline="always")  # (into loop.run_start, its one caller)
def step(arm, options, ws, f, at_bound, it):
    """The solve's step rule: constrained_step where there are planes, else options.method's.

    (A branch on a code, not a rule handed in as a function: one loop compiles once, with every rule.)"""
    if ws.c.size > 0:
        return constrained_step(arm, options, ws, f, at_bound, it)
    method = options.method
    if method == LM:
        return lm_step(arm, options, ws, f, at_bound, it)
    if method == GN:
        return gn_step(arm, options, ws, f, at_bound, it)
    if method == NEWTON:
        return newton_step(arm, options, ws, f, at_bound, it)
    return nr_step(arm, options, ws, f, at_bound, it)


@kernel_jit(nogil=True, error_model="numpy")
def lm_step(arm, options, ws, f, at_bound, it):
    """Levenberg-Marquardt: the damped normal equations' step, taken in full."""
    fill(ws.active, False)
    gg = _normal_equations(ws.J, ws.r, ws.M, ws.g)
    _lm_direction(arm, ws, f)
    if _freeze_and_retry(arm, ws, at_bound):
        _cholesky_step(ws.M, ws.g, ws.active, ws.L, ws.dq)  # (M holds lambda already)
    if gg < FLAT_G2:
        return LOCAL_MIN, f, at_bound
    return _full_step(arm, options, ws, f)


@kernel_jit(nogil=True, error_model="numpy")
def nr_step(arm, options, ws, f, at_bound, it):
    """Newton-Raphson (the first paper): the pseudo-inverse's step, taken in full."""
    fill(ws.active, False)
    gg = _normal_equations(ws.J, ws.r, ws.M, ws.g)
    _least_squares_step(ws.J, ws.r, ws.active, -1.0, ws.dq)  # (rcond: numpy's default)
    if _freeze_and_retry(arm, ws, at_bound):
        _least_squares_step(ws.J, ws.r, ws.active, -1.0, ws.dq)
    if gg < FLAT_G2:
        return LOCAL_MIN, f, at_bound
    return _full_step(arm, options, ws, f)


@kernel_jit(nogil=True, error_model="numpy")
def gn_step(arm, options, ws, f, at_bound, it):
    """Gauss-Newton: the pseudo-inverse's step, with Armijo backtracking."""
    fill(ws.active, False)
    gg = _normal_equations(ws.J, ws.r, ws.M, ws.g)
    _least_squares_step(ws.J, ws.r, ws.active, GN_RCOND, ws.dq)
    if _freeze_and_retry(arm, ws, at_bound):
        _least_squares_step(ws.J, ws.r, ws.active, GN_RCOND, ws.dq)
    if gg < FLAT_G2:
        return LOCAL_MIN, f, at_bound
    return _armijo(arm, options, ws, f)


@kernel_jit(nogil=True, error_model="numpy")
def newton_step(arm, options, ws, f, at_bound, it):
    """Exact Newton: J^T J + S made positive definite, with Armijo backtracking."""
    fill(ws.active, False)
    gg = _normal_equations(ws.J, ws.r, ws.M, ws.g)
    _second_order(arm, options, ws, ws.S)
    M, S = ws.M, ws.S
    for a in range(arm.nv):
        for b in range(arm.nv):
            M[a, b] += S[a, b]
    _newton_direction(ws.M, ws.g, ws.active, ws.L, ws.dq)
    if _freeze_and_retry(arm, ws, at_bound):
        _newton_direction(ws.M, ws.g, ws.active, ws.L, ws.dq)
    if gg < FLAT_G2:
        return LOCAL_MIN, f, at_bound
    return _armijo(arm, options, ws, f)


@kernel_jit(nogil=True, error_model="numpy")
def _constraints(ws, J_lwa, T):
    """ws.c = n . p - o per plane, ws.A = n^T J_lin (world axes)."""
    planes = ws.planes
    for i in range(planes.shape[0]):
        ws.c[i] = _plane(planes, i, T)
        for k in range(J_lwa.shape[1]):
            ws.A[i, k] = planes[i, 0] * J_lwa[0, k] + planes[i, 1] * J_lwa[1, k] + planes[i, 2] * J_lwa[2, k]


@kernel_jit(nogil=True, error_model="numpy")
def constrained_step(arm, options, ws, f, at_bound, it):
    """Any method with planes: the KKT step (kernel.kkt), backtracking on the l1 merit phi = f + mu |c|_1 with
    a second-order correction; lambda_{k+1} = lambda_k + alpha (lambda~ - lambda_k) (the paper's step 2.4)."""
    method, nv, m, carry = options.method, arm.nv, ws.c.size, ws.carry
    _normal_equations(ws.J, ws.r, ws.M, ws.g)  # M = J^T J (LM's damping is kkt_step's)
    forward(arm, ws.q, ws.cs, ws.zo, ws.T)
    J_lwa = np.empty((6, nv))
    jacobian(arm, ws.T, ws.zo, False, J_lwa)
    _constraints(ws, J_lwa, ws.T)
    if carry[HAVE_LAM] == 0.0:  # lambda_0 (the paper's step 1): the least-squares multipliers (before
        multiplier_estimate(ws.A, ws.g, ws.lam)  # Newton's Lagrangian Hessian, which weighs by them)
        carry[HAVE_LAM] = 1.0
    if method == NEWTON:
        _second_order(arm, options, ws, ws.S)
        H = np.empty((6, nv, nv))
        hessian(arm, ws.T, J_lwa, bool(False), H)  # (world axes: the planes' normals are)
        for a in range(nv):
            for b in range(nv):  # + S + sum_i lam_i sym(n_i . d2p/dq2): the Lagrangian's Hessian
                h = 0.0
                for i in range(m):
                    for x in range(3):
                        h += ws.lam[i] * ws.planes[i, x] * 0.5 * (H[x, a, b] + H[x, b, a])
                ws.M[a, b] += ws.S[a, b] + h
    fill(ws.active, False)
    kkt_step(arm, ws, method, carry[RHO])
    stop = kkt_stop(ws.kkt, options.tol)
    if ws.kkt[VIOLATION] < carry[VIOL_BEST] * (1 - VIOL_PROGRESS) or ws.kkt[FAR] < 0.5:
        carry[VIOL_BEST], carry[VIOL_IT] = min(carry[VIOL_BEST], ws.kkt[VIOLATION]), it
    elif stop < 0 and it - carry[VIOL_IT] >= STALL:
        stop = STALLED_C
    if stop >= 0:
        copy(ws.lam_new, ws.lam)
        return stop, f, at_bound
    lam_max = 0.0
    for i in range(m):
        lam_max = max(lam_max, abs(ws.lam_new[i]))
    carry[MU] = max(carry[MU], MU_MARGIN * lam_max + MU_MIN)
    mu = carry[MU]

    c1, lin, gdq, big = 0.0, 0.0, 0.0, 1e-300
    for a in range(nv):
        gdq += ws.g[a] * ws.dq[a]
        big = max(big, abs(ws.dq[a]))
    for i in range(m):
        c1 += abs(ws.c[i])
        ci = ws.c[i]
        for a in range(nv):
            ci += ws.A[i, a] * ws.dq[a]
        lin += abs(ci)
    phi0 = f + mu * c1
    slope = min(gdq + mu * (lin - c1), 0.0)
    slack = 1e-14 * max(1.0, phi0)
    alpha = min(1.0, MAX_STEP / big)
    first = True
    for _ in range(MAX_HALVINGS):
        nb = _trial(arm, ws.q, ws.dq, alpha, ws.q_new, ws.scratch)
        evaluate_value(arm, options, ws, ws.q_new, ws.T_new, ws.r_new)
        f_new = half_sq(ws.r_new)
        if f_new + mu * _l1_violation(ws.planes, ws.T_new) <= phi0 + ARMIJO_C * alpha * slope + slack:
            break
        if first and alpha == 1.0:  # the second-order correction of the full step: soc = -A^+ c(q + dq)
            for i in range(m):
                ws.c_new[i] = _plane(ws.planes, i, ws.T_new)
            kkt_correction(ws.corr, ws.c_new, ws.soc)
            nb_soc = _trial(arm, ws.q_new, ws.soc, 1.0, ws.q_soc, ws.scratch)
            evaluate_value(arm, options, ws, ws.q_soc, ws.T_new, ws.r_new)
            f_soc = half_sq(ws.r_new)
            if f_soc + mu * _l1_violation(ws.planes, ws.T_new) <= phi0 + ARMIJO_C * slope + slack:
                copy(ws.q_soc, ws.q_new)
                nb, f_new = nb_soc, f_soc
                break
        first = False
        alpha *= 0.5
    else:
        return LS_FAILED, f, at_bound
    residual_jacobian(arm, options, ws, ws.T_new, ws.r_new, ws.J_new)  # (its FK was the last one)
    for i in range(m):
        ws.lam[i] += alpha * (ws.lam_new[i] - ws.lam[i])
    carry[RHO] = carry[RHO] * RHO_DOWN if first else min(max(RHO_UP * carry[RHO], RHO_MIN), RHO_MAX)
    return GO_ON, f_new, nb


