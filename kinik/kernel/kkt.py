"""The constrained step of kinik.solvers in numba: the KKT system by the null-space method.

    kkt_step(arm, ws, method, rho)        # reads ws.M, g, c, A, q, active; writes ws.dq, lam_new, kkt, corr
    kkt_correction(ws.corr, c_new, out)   # solvers' step.correction(c_new)
    kkt_stop(ws.kkt, tol)                 # solvers' _kkt_stop

are kinik.solvers._kkt_step (with kinik.solvers._KKT's scalars in ws.kkt at the indices below),
its correction and its termination test; `multiplier_estimate` is kinik.solvers._multiplier_estimate. For

    min f  s.t.  c(q) = 0,   L = f + lambda^T c,   A = dc/dq,

one step solves [[M, A^T], [A, 0]] [dq; lambda] = [-g; -c] over the joints free to move: one
SVD A_f = U S V^T, rank r, Y = V[:, :r], Z = V[:, r:]; the normal step dn = -Y S_r^-1 U_r^T c;
the tangential step dt = Z y, (Z^T M Z + (delta + rho max eig) I) y = -Z^T (g + M dn); then
lambda = -U_r S_r^-1 Y^T (g + M dq). See solvers._kkt_step for the why of each safeguard.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel_jit
from .linalg import lstsq, psd_solve, svd_full_v
from .rules import (CONTRADICTORY, CTOL, KKT_CAP, KKT_INCONSISTENT_REL, KKT_POINT, KKT_RANK_REL, KKT_REG,
                    KKT_STATIONARY_REL, LM, LM_MIN, LM_W, MAX_STEP, MULTIPLIER_RCOND, NEWTON, OUT_OF_REACH, PAPER_EPS)

__all__ = [
    "kkt_step", "kkt_correction", "kkt_stop", "multiplier_estimate",
    "GRAD_L", "DECREASE", "VIOLATION", "GRADIENT_C", "INCONSISTENT", "FAR", "RANK", "INFO_SIZE",
]

#: indices in out_info: kinik.solvers._KKT's fields
GRAD_L = 0  # |g + A^T lambda|_inf over the free joints
DECREASE = 1  # |g.dq| + sum |lambda_i c_i| (the paper's step 2.3)
VIOLATION = 2  # max |c_i|
GRADIENT_C = 3  # |A_f^T c|
INCONSISTENT = 4  # 1.0: A loses rank and c is not in its range (contradictory constraints)
FAR = 5  # 1.0: the normal step was over MAX_STEP and was shortened
RANK = 6  # rank of A over the free joints
INFO_SIZE = 7


@kernel_jit(nogil=True, error_model="numpy")
def multiplier_estimate(A, g, out) -> None:
    """out = argmin_lambda |g + A^T lambda| = -(A^T)^+ g (rcond MULTIPLIER_RCOND), A m x nv, out m:
    kinik.solvers._multiplier_estimate."""
    m, nv = A.shape
    At = np.empty((nv, m))
    for i in range(m):
        for j in range(nv):
            At[j, i] = A[i, j]
    lstsq(At, g, MULTIPLIER_RCOND, out)
    for i in range(m):
        out[i] = -out[i]


@kernel_jit(nogil=True, error_model="numpy")
def kkt_correction(corr, c_new, out) -> None:
    """out = corr c_new: the second-order correction -A_f^+ c_new (nv) of the last kkt_step
    (corr = its out_corr, nv x m)."""
    nv, m = corr.shape
    for i in range(nv):
        t = 0.0
        for j in range(m):
            t += corr[i, j] * c_new[j]
        out[i] = t


@kernel_jit(nogil=True, error_model="numpy")
def _norm(x) -> float:
    t = 0.0
    for i in range(x.size):
        t += x[i] * x[i]
    return math.sqrt(t)


@kernel_jit(nogil=True, error_model="numpy")
def kkt_step(arm, ws, method, rho) -> None:
    """One KKT step at ws.q: kinik.solvers._kkt_step.

    In: ws.M (nv x nv: J^T J, or for "newton" the Lagrangian's Hessian; unchanged), ws.g = J^T F (nv),
    ws.c (m), ws.A = dc/dq (m x nv), ws.q (nq) within the arm's limits (arm.vq, arm.vv: the q and v indices
    of the plain-coordinate joints), method (a kernel.rules code), ws.active (nv, bool: joints held fixed;
    unchanged), rho >= 0 (the adaptive regularisation).
    Out: ws.dq (nv, zero on held joints), ws.lam_new (m, the new multipliers lambda~), ws.kkt (INFO_SIZE:
    the _KKT scalars at GRAD_L ... RANK; booleans as 0.0 / 1.0), ws.corr (nv x m): -A_f^+ embedded in nv
    rows (zero rows on held joints), so that solvers' step.correction(c_new) = ws.corr c_new.
    """
    M, g, c, A, q, lower, upper = ws.M, ws.g, ws.c, ws.A, ws.q, arm.lower, arm.upper
    qi, vi, frozen_mask, out_dq, out_lam, out_info, out_corr = arm.vq, arm.vv, ws.active, ws.dq, ws.lam_new, ws.kkt, ws.corr
    nv = g.size
    m = c.size
    # the KKT error at q with the least-squares multipliers, err = |g + A^T lambda_0| + |c|: it sizes
    # the regularisation
    lam0 = np.empty(m)
    multiplier_estimate(A, g, lam0)
    e2 = 0.0
    for j in range(nv):
        t = g[j]
        for i in range(m):
            t += A[i, j] * lam0[i]
        e2 += t * t
    err = math.sqrt(e2) + _norm(c)
    Mw = M.copy()
    if method == LM:  # M = J^T J + lambda I, lambda = LM_W err + LM_MIN (not from |F|^2)
        for i in range(nv):
            Mw[i, i] += LM_W * err + LM_MIN
        delta = 0.0
    else:  # + delta I on Z^T M Z, delta = min(err, 1e-2): vanishes with the error (quadratic rate kept)
        delta = min(KKT_REG * err, KKT_CAP)
    modify = method == NEWTON
    nvec = qi.size
    at_low = np.empty(nvec, dtype=np.bool_)
    at_high = np.empty(nvec, dtype=np.bool_)
    for t in range(nvec):
        at_low[t] = q[qi[t]] <= lower[qi[t]]
        at_high[t] = q[qi[t]] >= upper[qi[t]]
    frozen = frozen_mask.copy()
    violation = 0.0
    for i in range(m):
        violation = max(violation, abs(c[i]))
    for i in range(nv):
        for j in range(m):
            out_corr[i, j] = 0.0
    while True:
        nf = 0
        for j in range(nv):
            if not frozen[j]:
                nf += 1
        if nf == 0:  # every joint locked or pushed against a limit: no step
            for j in range(nv):
                out_dq[j] = 0.0
            for i in range(m):
                out_lam[i] = 0.0
            for i in range(out_info.size):
                out_info[i] = 0.0
            out_info[VIOLATION] = violation
            return
        free = np.empty(nf, dtype=np.int64)
        nf = 0
        for j in range(nv):
            if not frozen[j]:
                free[nf] = j
                nf += 1
        Af = np.empty((m, nf))
        Mf = np.empty((nf, nf))
        gf = np.empty(nf)
        for a in range(nf):
            gf[a] = g[free[a]]
            for i in range(m):
                Af[i, a] = A[i, free[a]]
            for b in range(nf):
                Mf[a, b] = Mw[free[a], free[b]]
        k = min(m, nf)
        U = np.empty((m, k))
        s = np.empty(k)
        V = np.empty((nf, nf))
        svd_full_v(Af, U, s, V)  # A_f = U S V^T
        rank = 0
        for i in range(k):
            if s[i] > KKT_RANK_REL * max(1.0, s[0]):
                rank += 1
        # C = -Y S_r^-1 U_r^T (nf x m): dn = C c, lambda = C^T (g + M dq), the correction C c_new
        C = np.zeros((nf, m))
        for a in range(nf):
            for i in range(m):
                t = 0.0
                for p in range(rank):
                    t += V[a, p] * U[i, p] / s[p]
                C[a, i] = -t
        dn = np.empty(nf)
        dn_norm = 0.0
        for a in range(nf):
            t = 0.0
            for i in range(m):
                t += C[a, i] * c[i]
            dn[a] = t  # dn = -Y S^-1 U^T c
            dn_norm = max(dn_norm, abs(t))
        if dn_norm > MAX_STEP:  # far from the constraint set: toward it by at most MAX_STEP
            for a in range(nf):
                dn[a] *= MAX_STEP / dn_norm
        nz = nf - rank
        h = np.empty(nf)  # g + M dn
        for a in range(nf):
            t = gf[a]
            for b in range(nf):
                t += Mf[a, b] * dn[b]
            h[a] = t
        MZ = np.empty((nf, nz))  # M Z, Z = V[:, r:]
        for a in range(nf):
            for j in range(nz):
                t = 0.0
                for b in range(nf):
                    t += Mf[a, b] * V[b, rank + j]
                MZ[a, j] = t
        Mz = np.empty((nz, nz))  # Z^T M Z
        bz = np.empty(nz)  # -Z^T (g + M dn)
        for i in range(nz):
            t = 0.0
            for a in range(nf):
                t += V[a, rank + i] * h[a]
            bz[i] = -t
            for j in range(nz):
                t = 0.0
                for a in range(nf):
                    t += V[a, rank + i] * MZ[a, j]
                Mz[i, j] = t
        y = np.empty(nz)
        psd_solve(Mz, bz, modify, delta, rho, y)
        dt = np.empty(nf)
        dt_norm = 0.0
        for a in range(nf):
            t = 0.0
            for j in range(nz):
                t += V[a, rank + j] * y[j]
            dt[a] = t  # dt = Z y
            dt_norm = max(dt_norm, abs(t))
        if dt_norm > MAX_STEP and dn_norm > MAX_STEP:  # the model is poor this far off: its direction,
            for a in range(nf):                          # not a step longer than the normal one
                dt[a] *= MAX_STEP / dt_norm
        for j in range(nv):
            out_dq[j] = 0.0
        for a in range(nf):
            out_dq[free[a]] = dn[a] + dt[a]
        newly = False  # a joint on its limit that the step pushes outward: frozen, solve again
        for t in range(nvec):
            j = vi[t]
            if (at_low[t] and out_dq[j] < 0.0) or (at_high[t] and out_dq[j] > 0.0):
                if not frozen[j]:
                    newly = True
                frozen[j] = True
        if not newly:
            break
    # lambda = -U_r S_r^-1 Y^T (g + M dq) = C^T (g + M dq)
    h2 = np.empty(nf)
    for a in range(nf):
        t = gf[a]
        for b in range(nf):
            t += Mf[a, b] * out_dq[free[b]]
        h2[a] = t
    for i in range(m):
        t = 0.0
        for a in range(nf):
            t += C[a, i] * h2[a]
        out_lam[i] = t
    grad_l = 0.0  # |g_f + A_f^T lambda|_inf
    gc2 = 0.0  # |A_f^T c|^2
    for a in range(nf):
        t = gf[a]
        u = 0.0
        for i in range(m):
            t += Af[i, a] * out_lam[i]
            u += Af[i, a] * c[i]
        grad_l = max(grad_l, abs(t))
        gc2 += u * u
    for a in range(nf):
        for i in range(m):
            out_corr[free[a], i] = C[a, i]
    # dependent rows of A whose values disagree (y = 0 and y = 0.1): |c - U_r U_r^T c| > max(1e-10, 1e-6 |c|)
    inconsistent = False
    if rank < m:
        proj = np.zeros(m)  # U_r U_r^T c
        for p in range(rank):
            t = 0.0
            for i in range(m):
                t += U[i, p] * c[i]
            for i in range(m):
                proj[i] += U[i, p] * t
        o2 = 0.0
        for i in range(m):
            o2 += (c[i] - proj[i]) ** 2
        inconsistent = math.sqrt(o2) > max(min(1.0, CTOL), KKT_INCONSISTENT_REL * _norm(c))
    gdq = 0.0
    for j in range(nv):
        gdq += g[j] * out_dq[j]
    lc = 0.0
    for i in range(m):
        lc += abs(out_lam[i] * c[i])
    out_info[GRAD_L] = grad_l
    out_info[DECREASE] = abs(gdq) + lc
    out_info[VIOLATION] = violation
    out_info[GRADIENT_C] = math.sqrt(gc2)
    out_info[INCONSISTENT] = 1.0 if inconsistent else 0.0
    out_info[FAR] = 1.0 if dn_norm > MAX_STEP else 0.0
    out_info[RANK] = rank


@kernel_jit(nogil=True, error_model="numpy")
def kkt_stop(info, tol):
    """The termination test of solvers._kkt_stop: a message code, or -1 to go on. A KKT point: the violation
    below min(tol, CTOL), |grad L| < tol and the paper's step 2.3 (decrease < PAPER_EPS tol); infeasible:
    the violation at a local minimum (|A^T c| ~ 0) or the constraints inconsistent (contradictory)."""
    violation = info[VIOLATION]
    if violation < min(tol, CTOL):
        if info[GRAD_L] < tol and info[DECREASE] < PAPER_EPS * tol:
            return KKT_POINT
        return -1
    inconsistent = info[INCONSISTENT] > 0.5
    if info[GRADIENT_C] <= KKT_STATIONARY_REL * violation or inconsistent:
        if inconsistent and info[RANK] > 0:
            return CONTRADICTORY
        return OUT_OF_REACH
    return -1
