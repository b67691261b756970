"""The null-space phase of a converged start: a secondary objective decreased without leaving the task.

With the task F (solved: |F| < tol), J = dF/dq, and the objective phi(q) = 1/2 |G(q)|^2 of a secondary
residual G, whose rows are the task record's (kernel.records.Task; kinik.tasks.refine is the same, in numpy):

    posture      G_k = p_k (q_k - q_ref,k) over the plain-coordinate joints (p: the preference)   dG = diag(p)
    orientation  G = w log3(R_o^T R(q)) (the frame's rotation against a preferred one)          dG = w Jlog3 J_local,w
    manipulability  G = c / m(q), m = sqrt(det(J J^T)) (J^T J for nv < 6; J the frame's 6 x nv)  dG = -G dlog m
                 with d log m / dq_k = tr((J J^T)^-1 J H_k^T), H_k = dJ/dq_k (the kinematic Hessian)
    clearance    G_i = reach - d_i over the sphere pairs inside reach (kernel.clearance: refine's goal
                 GOAL_CLEARANCE, a start found in collision steered out of it)           dG = -grad d_i

each step is the second level of a lexicographic least squares, with G2 = dG/dq:

    dq1 = -J^+ F                              the task's own correction (minimum norm)
    Z   = an orthonormal basis of null(J)     (J's SVD)
    y   = argmin |G + G2 (dq1 + Z y)|^2, the minimum-norm one (G2 Z may have fewer rows than Z columns)
    dq  = dq1 + Z y

then brought back onto the task by Gauss-Newton steps on F alone (dq = -J^+ F, at most NULL_CORRECTIONS),
from a step no longer than MAX_STEP rad, with halvings until the task is within tol again and phi has
decreased (a joint on a limit that dq pushes outward is held: its columns of J and G2 dropped). It stops
when a step gains less than rel phi (rules.NULL_REL, or NULL_REL_COMPARE for the answers a solve compares),
phi is 0, none is accepted, or after NULL_ITER steps; every iterate it keeps solves the task.
"""

from __future__ import annotations

import numpy as np

from .jit import kernel_jit
from .kinematics import forward, hessian, integrate, jacobian, project, pushed_out
from .linalg import cholesky, cholesky_solve, lstsq, svd_full_v
from .records import copy, copy_matrix, fill
from .clearance import fill_rows, place_and_measure
from .rules import CLEAR_HALVINGS, CLEAR_ITER, GN_RCOND, GOAL_CLEARANCE, MAX_STEP, NULL_CORRECTIONS, NULL_HALVINGS, NULL_ITER
from .se3 import log6_act_inv, pose_residual
from .steps import evaluate, half_sq

__all__ = ["has_objective", "objective", "refine"]


@kernel_jit(nogil=True, inline="always")
def has_objective(task):
    """Whether the task has a secondary objective (a posture, a preferred orientation, the manipulability)."""
    return task.reference.size > 0 or task.orientation.shape[0] > 0 or task.manipulability > 0.0


@kernel_jit(nogil=True, error_model="numpy")
def _manipulability(arm, ws, q, gradient):
    """m = sqrt(det(J J^T)) of the frame's Jacobian (LOCAL_WORLD_ALIGNED; J^T J for nv < 6) at q and, where
    `gradient` has nv entries, d log m / dq into it; 0 (and a zero gradient) at a singular configuration."""
    nv = arm.nv
    T = np.empty((4, 4))
    forward(arm, q, ws.cs, ws.zo, T)
    J = np.empty((6, nv))
    jacobian(arm, T, ws.zo, False, J)
    wide = nv >= 6  # (the Gram matrix of the smaller side)
    n = 6 if wide else nv
    A, L = np.zeros((n, n)), np.empty((n, n))
    for a in range(n):
        for b in range(n):
            s = 0.0
            for i in range(nv if wide else 6):
                s += J[a, i] * J[b, i] if wide else J[i, a] * J[i, b]
            A[a, b] = s
    for k in range(gradient.size):
        gradient[k] = 0.0
    if not cholesky(A, L):
        return 0.0
    m = 1.0
    for a in range(n):
        m *= L[a, a]  # sqrt(det A) = prod L_aa
    if gradient.size == 0:
        return m
    H = np.empty((6, nv, nv))
    hessian(arm, T, J, bool(False), H)
    X = np.empty((n, nv if wide else 6))  # A^-1 J (wide) or A^-1 J^T
    col, out = np.empty(n), np.empty(n)
    for c in range(X.shape[1]):
        for a in range(n):
            col[a] = J[a, c] if wide else J[c, a]
        cholesky_solve(L, col, out)
        for a in range(n):
            X[a, c] = out[a]
    for k in range(nv):  # tr(A^-1 J H_k^T) = sum_ij (A^-1 J)_ij H_k,ij (wide); sum (A^-1 J^T)_ji H_k,ij
        s = 0.0
        for i in range(6):
            for j in range(nv):
                s += (X[i, j] if wide else X[j, i]) * H[i, j, k]
        gradient[k] = s
    return m


@kernel_jit(nogil=True, error_model="numpy")
def objective(arm, ws, q, T, goal):
    """phi = 1/2 |G|^2 at q, whose frame pose is T (rad^2, m^2; see the module's docstring): the task's
    objective, or with goal GOAL_CLEARANCE the clearance's (kernel.clearance)."""
    if goal == GOAL_CLEARANCE:
        return place_and_measure(arm, ws, q)[0]
    task = ws.task
    s = 0.0
    if task.reference.size > 0:
        for t in range(arm.vq.size):
            i, j = arm.vq[t], arm.vv[t]
            g = task.preference[j] * (q[i] - task.reference[i])
            s += g * g
    if task.orientation.shape[0] > 0:
        tw = np.empty(6)
        log6_act_inv(task.orientation, T, tw)  # (its angular part: log3(R_o^T R))
        w = task.orientation_weight
        s += w * w * (tw[3] * tw[3] + tw[4] * tw[4] + tw[5] * tw[5])
    if task.manipulability > 0.0:
        m = _manipulability(arm, ws, q, np.empty(0))
        g = task.manipulability / m if m > 0.0 else np.inf
        s += g * g
    return 0.5 * s


@kernel_jit(nogil=True, error_model="numpy")
def _secondary(arm, ws, held, G, G2, goal):
    """G and G2 = dG/dq at ws.q (pose ws.T, after its evaluate: ws.zo), the held joints' columns zero; with
    goal GOAL_CLEARANCE the clearance's rows at the q last placed (_direction places ws.q)."""
    if goal == GOAL_CLEARANCE:
        fill_rows(arm, ws, ws.zo, held, G, G2)
        return
    task, nv = ws.task, arm.nv
    fill(G, 0.0)
    for i in range(G2.shape[0]):
        for j in range(nv):
            G2[i, j] = 0.0
    if task.reference.size > 0:  # rows 0 .. nv-1: the posture
        q = ws.q
        for t in range(arm.vq.size):
            i, j = arm.vq[t], arm.vv[t]
            p = 0.0 if held[j] else task.preference[j]
            G[j] = p * (q[i] - task.reference[i])
            G2[j, j] = p
    o = nv if task.reference.size > 0 else 0
    if task.orientation.shape[0] > 0:  # 3 rows: the orientation (the pose residual's angular rows)
        J_local = np.empty((6, nv))
        jacobian(arm, ws.T, ws.zo, True, J_local)
        r6, J6 = np.empty(6), np.empty((6, nv))
        pose_residual(ws.T, task.orientation, J_local, bool(True), r6, J6)
        w = task.orientation_weight
        for a in range(3):
            G[o + a] = w * r6[3 + a]
            for j in range(nv):
                G2[o + a, j] = 0.0 if held[j] else w * J6[3 + a, j]
        o += 3
    if task.manipulability > 0.0:  # 1 row: c / m, its gradient -(c / m) d log m
        grad = np.empty(nv)
        m = _manipulability(arm, ws, ws.q, grad)
        if m > 0.0:
            G[o] = task.manipulability / m
            for j in range(nv):
                G2[o, j] = 0.0 if held[j] else -G[o] * grad[j]


@kernel_jit(nogil=True, error_model="numpy")
def _direction(arm, ws, held, dq, goal):
    """dq = dq1 + Z y of the module's docstring at ws.q (ws.r, ws.J), the joints in `held` kept still."""
    n_res, nv = ws.J.shape
    task = ws.task
    if goal == GOAL_CLEARANCE:  # (a row per sphere pair under reach at ws.q)
        n2 = place_and_measure(arm, ws, ws.q)[1]
    else:
        n2 = ((nv if task.reference.size > 0 else 0) + (3 if task.orientation.shape[0] > 0 else 0)
              + (1 if task.manipulability > 0.0 else 0))
    G, G2 = np.empty(n2), np.empty((n2, nv))
    _secondary(arm, ws, held, G, G2, goal)
    J = ws.J.copy()
    for j in range(nv):
        if held[j]:
            for i in range(n_res):
                J[i, j] = 0.0
    k = min(n_res, nv)
    U, s, V = np.empty((n_res, k)), np.empty(k), np.empty((nv, nv))
    svd_full_v(J, U, s, V)
    rank = 0
    for i in range(k):
        if s[i] > GN_RCOND * s[0]:
            rank += 1
    fill(dq, 0.0)
    for i in range(rank):  # dq1 = -V_r S_r^-1 U_r^T F
        c = 0.0
        for a in range(n_res):
            c += U[a, i] * ws.r[a]
        c /= s[i]
        for j in range(nv):
            dq[j] -= V[j, i] * c
    n_free = nv - rank
    if n_free == 0:
        return
    b = -G  # -(G + G2 dq1): the objective's residual after the task's correction, negated
    B = np.zeros((n2, n_free))  # G2 Z
    for i in range(n2):
        for j in range(nv):
            b[i] -= G2[i, j] * dq[j]
            for a in range(n_free):
                B[i, a] += G2[i, j] * V[j, rank + a]
    y = np.empty(n_free)
    lstsq(B, b, GN_RCOND, y)  # y = (G2 Z)^+ b
    for j in range(nv):
        if not held[j]:
            for a in range(n_free):
                dq[j] += V[j, rank + a] * y[a]


@kernel_jit(nogil=True, error_model="numpy")
def _corrected(arm, options, ws, x, tol2):
    """Gauss-Newton steps on the task alone from x (x <- clip(integrate(x, -J^+ F))), at most NULL_CORRECTIONS,
    until |F| < tol; whether it got there (ws.T_new, ws.r_new, ws.J_new then hold x's)."""
    for _ in range(NULL_CORRECTIONS):
        evaluate(arm, options, ws, x, ws.T_new, ws.r_new, ws.J_new)
        if 2.0 * half_sq(ws.r_new) < tol2:
            return True
        lstsq(ws.J_new, ws.r_new, GN_RCOND, ws.scratch)
        for j in range(ws.scratch.size):
            ws.scratch[j] = -ws.scratch[j]
        integrate(arm, x, ws.scratch, x)
        project(arm, x)
    evaluate(arm, options, ws, x, ws.T_new, ws.r_new, ws.J_new)
    return 2.0 * half_sq(ws.r_new) < tol2


@kernel_jit(nogil=True, error_model="numpy")
def refine(arm, options, ws, rel, goal):
    """The null-space phase from the converged ws.q (see the module's docstring), until a step gains less
    than rel phi or phi is 0: ws.q, ws.T, ws.r, ws.J end at the last accepted iterate. goal: GOAL_OBJECTIVE
    (the task's objective) or GOAL_CLEARANCE (kernel.clearance: at most CLEAR_ITER steps and CLEAR_HALVINGS
    halvings, and no step once no sphere pair is under the margin). Returns (phi at the start, phi at the end)."""
    q, q_new, dq, held = ws.q, ws.q_new, ws.dq, ws.active
    tol2 = options.tol * options.tol
    evaluate(arm, options, ws, q, ws.T, ws.r, ws.J)
    phi = objective(arm, ws, q, ws.T, goal)
    phi0 = phi
    for _ in range(NULL_ITER if goal != GOAL_CLEARANCE else CLEAR_ITER):
        fill(held, False)
        _direction(arm, ws, held, dq, goal)
        if pushed_out(arm, q, dq, held):  # (joints on a limit the step pushes outward: held, solved again)
            _direction(arm, ws, held, dq, goal)
        big = 1e-300
        for j in range(dq.size):
            big = max(big, abs(dq[j]))
        alpha, accepted, phi_new = min(1.0, MAX_STEP / big), False, phi  # (no longer than MAX_STEP rad)
        for _ in range(NULL_HALVINGS if goal != GOAL_CLEARANCE else CLEAR_HALVINGS):
            for j in range(dq.size):
                ws.scratch[j] = alpha * dq[j]
            integrate(arm, q, ws.scratch, q_new)
            project(arm, q_new)
            if _corrected(arm, options, ws, q_new, tol2):
                phi_new = objective(arm, ws, q_new, ws.T_new, goal)
                if phi_new < phi:
                    accepted = True
                    break
            alpha *= 0.5
        if not accepted:
            break
        copy(q_new, q)
        copy_matrix(ws.T_new, ws.T)
        copy(ws.r_new, ws.r)
        copy_matrix(ws.J_new, ws.J)  # (ws.zo is q's: its FK was _corrected's last)
        gain = phi - phi_new
        phi = phi_new
        if gain <= rel * phi or phi == 0.0:
            break
        if goal == GOAL_CLEARANCE and place_and_measure(arm, ws, q)[2] >= ws.margin:
            break  # (the covers show every pair clear by the margin: enough)
    return phi0, phi
