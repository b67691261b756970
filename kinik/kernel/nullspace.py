"""The null-space phase of a converged start: a secondary objective decreased without leaving the task.

With the task F (solved: |F| < tol), J = dF/dq, and the posture objective
phi(q) = 1/2 |G|^2, G_k = p_k (q_k - q_ref,k) over the plain-coordinate joints (p: the preference), each
step is the second level of a lexicographic least squares (kinik.tasks.refine is the same, in numpy):

    dq1 = -J^+ F                              the task's own correction (minimum norm)
    Z   = an orthonormal basis of null(J)     (J's SVD)
    y   = argmin |G + P (dq1 + Z y)|^2 + NULL_DAMPING |y|^2
    dq  = dq1 + Z y

then brought back onto the task by Gauss-Newton steps on F alone (dq = -J^+ F, at most NULL_CORRECTIONS),
from a step no longer than MAX_STEP rad, with halvings until the task is within tol again and phi has decreased (a joint on a limit
that dq pushes outward is held: its column of J and its p_k dropped). It stops when a step gains less
than NULL_REL phi, none is accepted, or after NULL_ITER steps; every iterate it keeps solves the task.
"""

from __future__ import annotations

import numpy as np

from .jit import kernel_jit
from .kinematics import integrate, project, pushed_out
from .linalg import cholesky, cholesky_solve, lstsq, svd_full_v
from .records import copy, copy_matrix, fill
from .rules import GN_RCOND, MAX_STEP, NULL_CORRECTIONS, NULL_DAMPING, NULL_HALVINGS, NULL_ITER, NULL_REL
from .steps import evaluate, half_sq

__all__ = ["objective", "refine"]


@kernel_jit(nogil=True, error_model="numpy")
def objective(arm, ws, q):
    """phi(q) = 1/2 sum_k (p_k (q_k - q_ref,k))^2 over the plain-coordinate joints (rad^2, m^2)."""
    s = 0.0
    for t in range(arm.vq.size):
        i, j = arm.vq[t], arm.vv[t]
        g = ws.task.preference[j] * (q[i] - ws.task.reference[i])
        s += g * g
    return 0.5 * s


@kernel_jit(nogil=True, error_model="numpy")
def _direction(arm, ws, held, dq):
    """dq = dq1 + Z y of the module's docstring at ws.q (ws.r, ws.J), the joints in `held` kept still."""
    n_res, nv = ws.J.shape
    J = ws.J.copy()
    p = np.empty(nv)
    for j in range(nv):
        p[j] = 0.0 if held[j] else ws.task.preference[j]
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
    b = np.zeros(nv)  # b = G + P dq1 (the objective's residual after the task's correction)
    q = ws.q
    for t in range(arm.vq.size):
        i, j = arm.vq[t], arm.vv[t]
        b[j] = p[j] * (q[i] - ws.task.reference[i] + dq[j])
    M = np.zeros((n_free, n_free))  # Z^T P^2 Z + damping I
    rhs = np.zeros(n_free)  # -Z^T P b
    for a in range(n_free):
        for j in range(nv):
            rhs[a] -= V[j, rank + a] * p[j] * b[j]
        for c in range(a, n_free):
            m = 0.0
            for j in range(nv):
                m += V[j, rank + a] * p[j] * p[j] * V[j, rank + c]
            M[a, c] = m
            M[c, a] = m
        M[a, a] += NULL_DAMPING
    L = np.empty((n_free, n_free))
    if not cholesky(M, L):
        return
    y = np.empty(n_free)
    cholesky_solve(L, rhs, y)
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
def refine(arm, options, ws):
    """The null-space phase from the converged ws.q (see the module's docstring): ws.q, ws.T, ws.r, ws.J
    end at the last accepted iterate. Returns (phi at the start, phi at the end)."""
    q, q_new, dq, held = ws.q, ws.q_new, ws.dq, ws.active
    tol2 = options.tol * options.tol
    evaluate(arm, options, ws, q, ws.T, ws.r, ws.J)
    phi = objective(arm, ws, q)
    phi0 = phi
    for _ in range(NULL_ITER):
        fill(held, False)
        _direction(arm, ws, held, dq)
        if pushed_out(arm, q, dq, held):  # (joints on a limit the step pushes outward: held, solved again)
            _direction(arm, ws, held, dq)
        big = 1e-300
        for j in range(dq.size):
            big = max(big, abs(dq[j]))
        alpha, accepted, phi_new = min(1.0, MAX_STEP / big), False, phi  # (no longer than MAX_STEP rad)
        for _ in range(NULL_HALVINGS):
            for j in range(dq.size):
                ws.scratch[j] = alpha * dq[j]
            integrate(arm, q, ws.scratch, q_new)
            project(arm, q_new)
            if _corrected(arm, options, ws, q_new, tol2):
                phi_new = objective(arm, ws, q_new)
                if phi_new < phi:
                    accepted = True
                    break
            alpha *= 0.5
        if not accepted:
            break
        copy(q_new, q)
        copy_matrix(ws.T_new, ws.T)
        copy(ws.r_new, ws.r)
        copy_matrix(ws.J_new, ws.J)
        gain = phi - phi_new
        phi = phi_new
        if gain <= NULL_REL * phi:
            break
    return phi0, phi
