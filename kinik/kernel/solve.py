"""The compiled IK loop: every method on every residual, limits, restarts, planes (KKT), in numba.

It computes what `kinik.solvers` computes on the Pinocchio path (the reference, tested iterate by
iterate against this), one start at a time:

    LM      dq = -(J^T J + lambda I)^-1 J^T F,   lambda = 0.01 |F|^2 + 1e-9   (pose: J = J_local)
    GN      dq = -J^+ F (minimum norm)            then Armijo backtracking on f = |F|^2 / 2
    Newton  dq = -(J^T J + S)^-1 J^T F, S = sum F_i d2F_i (made positive definite), backtracking
    NR      dq = -J^+ F                           full step
    q <- clip(integrate(q, alpha dq), lower, upper); joints on a limit that dq pushes outward are frozen.

With planes n_i . p = o_i (kinik.Plane, kinik.Coordinate), each step solves the KKT system by the
null-space method (`kkt.kkt_step`) and backtracks on the l1 merit f + mu |c|_1 with a
second-order correction, as `kinik.solvers` does.

`solve_one` runs starts until one converges: start 0 at q0 (or the seed table's nearest sample),
then the table's next candidates, then random configurations from a stream seeded by
(seed, start number), so answers never depend on threads or call order. Nothing here has a clock:
the caller bounds the time by calling again for more starts (see kinik.solvers).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .kinematics import (CONTINUOUS, fk, hessian, integrate, jacobian, matrix_residual, matrix_second_order,
                         on_a_limit, position_residual, position_second_order, project, pushed_out)
from .kkt import kkt_correction, kkt_step, multiplier_estimate
from .linalg import unconstrained_step
from .lm import final_errors, half_sq, lm_start, residual_value
from .rules import (ABANDON, ARMIJO_C, BAD_Q0, NOT_PLAIN_LM, CONTRADICTORY, CONVERGED, CTOL, GN, INFO, KKT_POINT, LM, LOCAL_MIN,
                    LS_FAILED, RESULT, UNIT_TOL,
                    MAX_HALVINGS, MAX_ITER, MAX_STEP, MESSAGES, N_INFO, NEWTON, NO_PROGRESS, NOT_FINITE, NR, OUT_OF_REACH,
                    PAPER_EPS, PATIENCE, PATIENCE_LM, PATIENCE_LM_RESTARTING, PATIENCE_NR, PATIENT_SEEDS, POSE, POSITION,
                    REL, REL_LM, REL_LM_RESTARTING, RESIDUAL_CODES, SEED_RESTARTS, STALL, STALLED_C)
from .se3 import act_inv, pose_residual, pose_second_order
from .targets import rigid_transform

__all__ = ["solve_one", "solve_packed", "solve_packed_lm", "pack_arm", "unpack", "out_size", "random_configuration", "INFO", "N_INFO", "RESULT", "MESSAGES", "RESIDUAL_CODES"]


# ----------------------------------------------------------------------------- evaluation
@njit(cache=True, nogil=True, error_model="numpy")  # (a call, not inlined: run_start evaluates at eight places, and eight copies of FK, Jacobian and residuals made its code 250 KB)
def _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, oMi, T, Jw, r, J, with_j):
    """FK at q (into oMi, T), then r = F(q) and, with_j, J = dF/dq.
    Jw: scratch 6 x nv for the frame Jacobian."""
    fk(kind, axis, placement, iq, path, tool, q, oMi, T)
    if with_j:
        _jacobian_here(kind, axis, iv, path, oMi, T, res, target, Jw, r, J)
    else:
        residual_value(res, T, target, r)


@njit(cache=True, nogil=True, error_model="numpy")  # (a call, like _evaluate)
def _jacobian_here(kind, axis, iv, path, oMi, T, res, target, Jw, r, J):
    """r = F and J at the q of the last FK (oMi, T)."""
    jacobian(kind, axis, iv, path, oMi, T, res == POSE, Jw)
    if res == POSITION:
        position_residual(T, target[:3, 3], Jw, r, J)
    elif res == POSE:
        pose_residual(T, target, Jw, True, r, J)
    else:
        matrix_residual(T, target, Jw, r, J)


@njit(cache=True, nogil=True, error_model="numpy")
def _second_order(kind, axis, iv, path, oMi, T, res, target, r, S, nv):
    """S = sum_i F_i d2F_i/dq2 at the q of the last FK (oMi, T)."""
    J_lwa = np.zeros((6, nv))
    jacobian(kind, axis, iv, path, oMi, T, False, J_lwa)
    H = np.zeros((6, nv, nv))
    if res == POSE:
        J_local = np.zeros((6, nv))
        jacobian(kind, axis, iv, path, oMi, T, True, J_local)
        hessian(kind, axis, iv, path, oMi, T, J_lwa, True, H)
        M = np.empty((4, 4))
        act_inv(target, T, M)
        pose_second_order(M, r, J_local, H, S)
    else:
        hessian(kind, axis, iv, path, oMi, T, J_lwa, False, H)
        if res == POSITION:
            position_second_order(r, H, S)
        else:
            matrix_second_order(r, T, J_lwa, H, S)


@njit(cache=True, nogil=True, error_model="numpy")
def _constraints(kind, axis, iv, path, oMi, T, planes, c, A, with_a, nv):
    """c_i = n_i . p - o_i for the planes (rows n_x n_y n_z o), A_i = n_i^T J_lin (world axes)."""
    m = planes.shape[0]
    for i in range(m):
        c[i] = planes[i, 0] * T[0, 3] + planes[i, 1] * T[1, 3] + planes[i, 2] * T[2, 3] - planes[i, 3]
    if with_a and m > 0:
        J_lwa = np.zeros((6, nv))
        jacobian(kind, axis, iv, path, oMi, T, False, J_lwa)
        for i in range(m):
            for k in range(nv):
                A[i, k] = planes[i, 0] * J_lwa[0, k] + planes[i, 1] * J_lwa[1, k] + planes[i, 2] * J_lwa[2, k]


@njit(cache=True, nogil=True, error_model="numpy")
def _constraint_second_order(kind, axis, iv, path, oMi, T, planes, lam, S, nv):
    """S += sum_i lam_i sum_a n_ia d2p_a/dq2, symmetrised (the planes' part of the Lagrangian's Hessian)."""
    J_lwa = np.zeros((6, nv))
    jacobian(kind, axis, iv, path, oMi, T, False, J_lwa)
    H = np.zeros((6, nv, nv))
    hessian(kind, axis, iv, path, oMi, T, J_lwa, False, H)
    for i in range(planes.shape[0]):
        for j in range(nv):
            for k in range(nv):
                h_jk = 0.0
                h_kj = 0.0
                for a in range(3):
                    h_jk += planes[i, a] * H[a, j, k]
                    h_kj += planes[i, a] * H[a, k, j]
                S[j, k] += lam[i] * 0.5 * (h_jk + h_kj)


@njit(cache=True, nogil=True, inline="always")  # (inlined: no call, no reference counts)
def _step(kind, iq, iv, lower, upper, q, dq, alpha, out, scratch):
    """out = clip(integrate(q, alpha dq), lower, upper); returns whether some joint ended on a limit."""
    for k in range(dq.size):
        scratch[k] = alpha * dq[k]
    integrate(kind, iq, iv, q, scratch, out)
    return project(lower, upper, out)


# ----------------------------------------------------------------------------- one start
@njit(cache=True, nogil=True, error_model="numpy")
def run_start(kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv,
              res, method, target, pose_target, planes, q0, tol, max_iter, record,
              q_out, lam_out, stats, path_buf, err_buf):
    """One start from q0: iterate until converged, stalled or max_iter.

    Writes q_out (the converged or the best iterate), lam_out (multipliers, planes only), the path
    (path_buf[:k+1], err_buf) when record, and stats = [converged, f, iterations, message, violation,
    path length, patience, |F(q_out)|, position error (m), orientation error (rad; 0 unless pose_target)]."""
    nq, n_res, m = q0.size, r_size(res), planes.shape[0]
    # the start's arrays: views of one zeroed block (one allocation instead of two dozen)
    nj = max(kind.size, 1)
    ws = np.zeros(16 * nj + 22 + 6 * nv + 2 * n_res * (nv + 1) + 4 * nq + 3 * nv + 2 * nv * nv + 4 * m
                  + 2 * m * nv + 8 + nv)
    o = 0
    oMi = ws[o:o + 16 * nj].reshape((nj, 4, 4))
    o += 16 * nj
    T = ws[o:o + 16].reshape((4, 4))
    e = ws[o + 16:o + 22]  # (final_errors' scratch)
    o += 22
    Jw = ws[o:o + 6 * nv].reshape((6, nv))
    o += 6 * nv
    r = ws[o:o + n_res]
    o += n_res
    J = ws[o:o + n_res * nv].reshape((n_res, nv))
    o += n_res * nv
    r_new = ws[o:o + n_res]
    o += n_res
    J_new = ws[o:o + n_res * nv].reshape((n_res, nv))
    o += n_res * nv
    q = ws[o:o + nq]
    q[:] = q0
    best_q = ws[o + nq:o + 2 * nq]
    q_new = ws[o + 2 * nq:o + 3 * nq]
    q_soc = ws[o + 3 * nq:o + 4 * nq]
    o += 4 * nq
    scratch = ws[o:o + nv]
    g = ws[o + nv:o + 2 * nv]
    dq = ws[o + 2 * nv:o + 3 * nv]
    o += 3 * nv
    M = ws[o:o + nv * nv].reshape((nv, nv))
    S = ws[o + nv * nv:o + 2 * nv * nv].reshape((nv, nv))
    o += 2 * nv * nv
    c = ws[o:o + m]
    c_new = ws[o + m:o + 2 * m]
    lam = ws[o + 2 * m:o + 3 * m]
    lam_new = ws[o + 3 * m:o + 4 * m]
    o += 4 * m
    A = ws[o:o + m * nv].reshape((m, nv))
    corr = ws[o + m * nv:o + 2 * m * nv].reshape((nv, m))  # the second-order correction's map c_new -> -A^+ c_new (see kkt.kkt_step)
    o += 2 * m * nv
    kkt_info = ws[o:o + 8]
    soc = ws[o + 8:o + 8 + nv]
    o += 8 + nv
    active = np.zeros(nv, dtype=np.bool_)
    tol2 = tol * tol
    ctol = min(tol, CTOL)

    _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, oMi, T, Jw, r, J, True)
    f = half_sq(r)
    best_q[:] = q
    best_seen = f
    at_bound = on_a_limit(q, lower, upper)
    n_path = 0
    if record:
        path_buf[0, :] = q
        err_buf[0] = np.sqrt(2.0 * f)
        n_path = 1
    mu = 1.0
    rho = 0.0
    viol_best = np.inf
    viol_it = 0
    have_lam = False
    best_f = f
    best_it = 0
    patience, rel = (PATIENCE_NR if method == NR else PATIENCE), REL
    stats[6] = patience
    violation = 0.0
    message = MAX_ITER
    converged = False
    iterations = max_iter
    done = False
    it = 0
    for it in range(1, max_iter + 1):
        # G = J^T J, g = J^T F
        for a in range(nv):
            s = 0.0
            for i in range(n_res):
                s += J[i, a] * r[i]
            g[a] = s
            for b in range(a, nv):
                s = 0.0
                for i in range(n_res):
                    s += J[i, a] * J[i, b]
                M[a, b] = s
                M[b, a] = s
        if m > 0:
            _constraints(kind, axis, iv, path, oMi, T, planes, c, A, True, nv)
            if not have_lam:  # lambda_0 (the paper's step 1): the least-squares multipliers
                multiplier_estimate(A, g, lam)
                have_lam = True
            violation = 0.0
            for i in range(m):
                violation = max(violation, abs(c[i]))
            if 2.0 * f < tol2 and violation < ctol:
                message, converged, iterations, done = CONVERGED, True, it - 1, True
                break
        elif 2.0 * f < tol2:
            message, converged, iterations, done = CONVERGED, True, it - 1, True
            break

        # --- the step
        if method == NEWTON:
            _second_order(kind, axis, iv, path, oMi, T, res, target, r, S, nv)
            for a in range(nv):
                for b in range(nv):
                    M[a, b] += S[a, b]
            if m > 0:
                _constraint_second_order(kind, axis, iv, path, oMi, T, planes, lam, M, nv)
        if m > 0:
            frozen = np.zeros(nv, dtype=np.bool_)
            kkt_step(M, g, c, A, q, lower, upper, vq, vv, method, frozen, rho, dq, lam_new, kkt_info, corr)
            stop = _kkt_stop(kkt_info, tol)
            k_violation, k_far = kkt_info[2], kkt_info[5] > 0.5
            if k_violation < viol_best * (1 - 1e-3) or not k_far:
                viol_best, viol_it = min(viol_best, k_violation), it
            elif stop < 0 and it - viol_it >= STALL:
                stop = STALLED_C
            if stop >= 0:
                for i in range(m):
                    lam[i] = lam_new[i]
                message, converged, iterations, violation, done = stop, stop == KKT_POINT, it - 1, k_violation, True
                break
            lam_max = 0.0
            for i in range(m):
                lam_max = max(lam_max, abs(lam_new[i]))
            mu = max(mu, 1.1 * lam_max + 1e-3)
        else:
            for a in range(nv):
                active[a] = False
            unconstrained_step(method, M, J, r, g, active, dq)
            if at_bound and pushed_out(q, dq, lower, upper, vq, vv, active):
                unconstrained_step(method, M, J, r, g, active, dq)
                for a in range(nv):
                    if active[a]:
                        dq[a] = 0.0  # exactly: a frozen joint stays on its limit
            gg = 0.0
            for a in range(nv):
                gg += g[a] * g[a]
            if gg < 1e-28:
                message, iterations, done = LOCAL_MIN, it - 1, True
                break

        # --- globalisation
        alpha = 1.0
        full = True
        if m > 0:  # every method: backtracking on the l1 merit f + mu |c|_1, with a second-order correction
            c1 = 0.0
            lin = 0.0
            gdq = 0.0
            for a in range(nv):
                gdq += g[a] * dq[a]
            for i in range(m):
                c1 += abs(c[i])
                ci = c[i]
                for a in range(nv):
                    ci += A[i, a] * dq[a]
                lin += abs(ci)
            phi0 = f + mu * c1
            slope = min(gdq + mu * (lin - c1), 0.0)
            slack = 1e-14 * max(1.0, phi0)
            alpha = min(1.0, MAX_STEP / max(_max_abs(dq), 1e-300))
            first = True
            accepted = False
            for _ in range(MAX_HALVINGS):
                nb = _step(kind, iq, iv, lower, upper, q, dq, alpha, q_new, scratch)
                _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q_new, oMi, T, Jw, r_new,
                          J_new, False)
                _constraints(kind, axis, iv, path, oMi, T, planes, c_new, A, False, nv)
                f_new = half_sq(r_new)
                if f_new + mu * _sum_abs(c_new) <= phi0 + ARMIJO_C * alpha * slope + slack:
                    accepted = True
                    break
                if first and alpha == 1.0:  # second-order correction of the full step
                    kkt_correction(corr, c_new, soc)  # soc = -A^+ c(q + dq)
                    nb_soc = _step(kind, iq, iv, lower, upper, q_new, soc, 1.0, q_soc, scratch)
                    _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q_soc, oMi, T, Jw,
                              r_new, J_new, False)
                    _constraints(kind, axis, iv, path, oMi, T, planes, c_new, A, False, nv)
                    f_soc = half_sq(r_new)
                    if f_soc + mu * _sum_abs(c_new) <= phi0 + ARMIJO_C * slope + slack:
                        q_new[:] = q_soc
                        nb, f_new = nb_soc, f_soc
                        accepted = True
                        break
                first = False
                alpha *= 0.5
            if not accepted:
                _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, oMi, T, Jw, r, J, True)
                message, iterations, violation, done = LS_FAILED, it - 1, kkt_info[2], True
                break
            full = first
            at_bound = nb
        elif method == GN or method == NEWTON:  # Armijo backtracking on f
            gdq = 0.0
            for a in range(nv):
                gdq += g[a] * dq[a]
            alpha = min(1.0, MAX_STEP / max(_max_abs(dq), 1e-300))
            accepted = False
            for _ in range(MAX_HALVINGS):
                nb = _step(kind, iq, iv, lower, upper, q, dq, alpha, q_new, scratch)
                _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q_new, oMi, T, Jw, r_new,
                          J_new, False)
                f_new = half_sq(r_new)
                if f_new <= f + ARMIJO_C * alpha * min(gdq, 0.0):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, oMi, T, Jw, r, J, True)
                message, iterations, done = LS_FAILED, it - 1, True
                break
            at_bound = nb
        else:  # NR: the full step
            at_bound = _step(kind, iq, iv, lower, upper, q, dq, 1.0, q_new, scratch)
            _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q_new, oMi, T, Jw, r_new,
                      J_new, True)
            f_new = half_sq(r_new)
            if not f_new < np.inf:  # NaN or inf: a singular step
                _evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, oMi, T, Jw, r, J, True)
                message, iterations, done = NOT_FINITE, it - 1, True
                break
        if m == 0 and method == NR:  # r_new, J_new are the new iterate's
            r, r_new = r_new, r
            J, J_new = J_new, J
        else:  # the accepted trial was the last one evaluated, so oMi and T hold its FK: its Jacobian
            _jacobian_here(kind, axis, iv, path, oMi, T, res, target, Jw, r, J)
        if m > 0:  # the paper's step 2.4: lambda_{k+1} = lambda_k + alpha (lambda~ - lambda_k)
            for i in range(m):
                lam[i] += alpha * (lam_new[i] - lam[i])
            rho = rho * 0.1 if full else min(max(10.0 * rho, 1e-6), 1.0)
        q[:] = q_new
        f = f_new
        if record:
            path_buf[n_path, :] = q
            err_buf[n_path] = np.sqrt(2.0 * f)
            n_path += 1
        if f < best_seen:
            best_q[:] = q
            best_seen = f
        if f < best_f * (1 - rel):
            best_f, best_it = f, it
        elif it - best_it >= patience and m == 0:
            message, iterations, done = NO_PROGRESS, it, True
            break
    if not done:  # max_iter
        if m > 0:
            _constraints(kind, axis, iv, path, oMi, T, planes, c, A, False, nv)
            violation = 0.0
            for i in range(m):
                violation = max(violation, abs(c[i]))
            converged = np.sqrt(2.0 * f) < tol and violation < ctol
        else:
            converged = np.sqrt(2.0 * f) < tol
        message = CONVERGED if converged else MAX_ITER
        iterations = max_iter
    if not converged and m == 0 and best_seen < f:  # a failed start returns its best iterate
        q[:] = best_q
        f = best_seen
        fk(kind, axis, placement, iq, path, tool, q, oMi, T)  # (for the final errors below)
    final_errors(T, target, f, pose_target, stats, e)  # (every path above leaves oMi, T at the returned q)
    q_out[:] = q
    for i in range(m):
        lam_out[i] = lam[i]
    stats[0] = 1.0 if converged else 0.0
    stats[1] = f
    stats[2] = iterations
    stats[3] = message
    stats[4] = violation
    stats[5] = n_path


@njit(cache=True, nogil=True, error_model="numpy")
def r_size(res):
    return 3 if res == POSITION else (6 if res == POSE else 12)


@njit(cache=True, nogil=True, inline="always")  # (inlined: no call, no reference counts)
def _max_abs(x):
    s = 0.0
    for v in x:
        s = max(s, abs(v))
    return s


@njit(cache=True, nogil=True, inline="always")  # (inlined: no call, no reference counts)
def _sum_abs(x):
    s = 0.0
    for v in x:
        s += abs(v)
    return s


@njit(cache=True, nogil=True, error_model="numpy")
def _kkt_stop(info, tol):
    """The termination test of solvers._kkt_stop: a message code, or -1 to go on.
    info = [grad_l, decrease, violation, gradient_c, inconsistent, far, rank]."""
    grad_l, decrease, violation, gradient_c, inconsistent, rank = info[0], info[1], info[2], info[3], info[4] > 0.5, info[6]
    if violation < min(tol, CTOL):
        if grad_l < tol and decrease < PAPER_EPS * tol:
            return KKT_POINT
        return -1
    if gradient_c <= 1e-7 * violation or inconsistent:
        if inconsistent and rank > 0:
            return CONTRADICTORY
        return OUT_OF_REACH
    return -1


# ----------------------------------------------------------------------------- starts
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@njit(cache=True, nogil=True, error_model="numpy")
def _splitmix(state):
    """splitmix64: (next state, a uniform float in [0, 1)) — a tiny stateless-seedable generator."""
    state = state + _GOLDEN
    z = state
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return state, (z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, nogil=True, error_model="numpy")
def random_configuration(kind, iq, sample_lower, sample_span, seed, stream, out):
    """A configuration drawn within the limits from the stream (seed, stream): revolute and prismatic
    joints uniform on [lower, upper] (unbounded: [-pi, pi]), continuous joints a uniform angle."""
    state = np.uint64(seed) ^ (np.uint64(stream) * _GOLDEN)
    state, _ = _splitmix(state)
    for k in range(kind.size):
        state, u = _splitmix(state)
        i = iq[k]
        if kind[k] == 2:  # continuous: (cos t, sin t), t uniform in [-pi, pi)
            t = -np.pi + 2.0 * np.pi * u
            out[i] = np.cos(t)
            out[i + 1] = np.sin(t)
        else:
            out[i] = sample_lower[k] + sample_span[k] * u


@njit(cache=True, nogil=True, error_model="numpy")
def valid_start(kind, iq, q0):
    """Whether q0 is a start Robot.check_q accepts: every entry finite, each continuous joint's (cos, sin)
    pair of unit length to UNIT_TOL. (Its size is the caller's to check; the limits are applied later, by
    projection.)"""
    for i in range(q0.size):
        x = q0[i]
        if not (x - x == 0.0):  # NaN or inf
            return False
    for k in range(kind.shape[0]):
        if kind[k] == CONTINUOUS:
            c, s = q0[iq[k]], q0[iq[k] + 1]
            if abs(c * c + s * s - 1.0) > UNIT_TOL:
                return False
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def seed_query(res, target, v):
    """The seed table's query vector: the target's homogeneous matrix flattened, v[12] = 1 (pose); for a
    position the translation entries and v[15] = 1 alone (see kinik.seeds)."""
    for i in range(16):
        v[i] = 0.0
    if res == POSITION:
        for i in range(3):
            v[4 * i + 3] = target[i, 3]
        v[15] = 1.0
    else:
        for i in range(4):
            for j in range(4):
                v[4 * i + j] = target[i, j]
        v[12] = 1.0


@njit(cache=True, nogil=True, error_model="numpy")
def block(tab, a, b):
    """Columns a..b-1 of the packed seed table (see solve_packed) as one (16, b - a) C-contiguous block:
    the table is stored block by block (the centres', then each cluster's), so a query reads one stretch
    of memory per block rather than 16 rows far apart."""
    return tab[16 * a:16 * b].reshape((16, b - a))


@njit(cache=True, nogil=True, error_model="numpy")
def column_scores(blk, v, scores):
    """scores[i] = blk[:, i] . v: the block's columns (samples) scored against v, in float32, summed over j
    in order. Column by column in the inner loop, so the compiler runs it in SIMD lanes; rows with v_j = 0
    are skipped (their terms are exact zeros: the same sums; a position query reads 4 rows of 16)."""
    n = blk.shape[1]
    for i in range(n):
        scores[i] = 0.0
    for j in range(16):
        vj = v[j]
        if vj == 0.0:
            continue
        row = blk[j]
        for i in range(n):
            scores[i] += row[i] * vj


@njit(cache=True, nogil=True, error_model="numpy")
def best_column(blk, v):
    """The column of the block scoring best against v (see column_scores); the first of ties."""
    n = blk.shape[1]
    scores = np.empty(n, dtype=np.float32)
    column_scores(blk, v, scores)
    best = 0
    for i in range(1, n):
        if scores[i] > scores[best]:
            best = i
    return best


@njit(cache=True, nogil=True, error_model="numpy")
def solve_one(kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv, sample_lower, sample_span,
              table_q, table_order, tab, n_clusters, table_bounds,
              res, method, target, pose_target, planes, q0, seeded, tol, max_iter, restarts, seed, record,
              first_start, last_start, q_best, lam_best, info, path_best, err_best, path_cur, err_cur, lm_only):
    """Starts first_start ... last_start - 1 (0 is q0, or the table's nearest sample when seeded), until one
    converges or `restarts` restarts are spent; the best run so far is kept in q_best, lam_best, info
    (see INFO) and path_best / err_best, so a caller can call again for more starts (e.g. until a
    deadline). Returns True when the solve is over (converged, or out of restarts).
    lm_only: None, or True for a version compiled for plain LM alone (numba drops the other methods'
    branch where lm_only is not None: see solve_packed_lm); its caller gives it LM without constraints."""
    nq, m = q0.size, planes.shape[0]
    if not seeded:
        n_clusters = 0
    # the call's arrays: views of one zeroed block, and one of float32 (the seed table's scores)
    ws = np.zeros(2 * nq + m + 10 + 16 + n_clusters)
    q_start, q_run = ws[:nq], ws[nq:2 * nq]
    lam_run = ws[2 * nq:2 * nq + m]
    o = 2 * nq + m
    stats, v, scores = ws[o:o + 10], ws[o + 10:o + 26], ws[o + 26:o + 26 + n_clusters]
    ws32 = np.empty(16 + n_clusters, dtype=np.float32)
    v32, scores32 = ws32[:16], ws32[16:]
    ranks = table_order[:0]  # (an int64 array; sorted clusters once a second start needs them)
    if first_start == 0:
        for i in range(info.size):
            info[i] = 0.0
    if seeded:
        seed_query(res, target, v)
        for j in range(16):
            v32[j] = v[j]  # (float32, as kinik.seeds' query)
        column_scores(block(tab, 0, n_clusters), v32, scores32)  # the centres: the table's first block
        for c in range(n_clusters):
            scores[c] = -scores32[c]
    have_ranks = False
    for s in range(first_start, last_start):
        patient = False
        if s == 0 and not seeded:
            q_start[:] = q0
            project(lower, upper, q_start)  # a start outside the limits: projected into them
        elif seeded and s <= SEED_RESTARTS + PATIENT_SEEDS and s < n_clusters:
            if s == 0:
                c = np.argmin(scores)  # the best cluster (most solves need no other)
            else:
                if not have_ranks:
                    ranks = np.argsort(scores)  # clusters, best first
                    have_ranks = True
                c = ranks[s]
            a, b = table_bounds[c, 0], table_bounds[c, 1]
            row = a + best_column(block(tab, n_clusters + a, n_clusters + b), v32)
            q_start[:] = table_q[table_order[row]]
            patient = s > SEED_RESTARTS
        else:
            random_configuration(kind, iq, sample_lower, sample_span, seed, s, q_start)
            patient = True
        if method == LM and m == 0:  # plain LM: its own loop (kinik.kernel.lm)
            if s + 1 <= restarts and not patient:  # a start that may be abandoned: quicker to give up
                patience, rel, abandon = PATIENCE_LM_RESTARTING, REL_LM_RESTARTING, ABANDON
            else:
                patience, rel, abandon = PATIENCE_LM, REL_LM, 0
            lm_start(kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv, res, target, pose_target,
                     q_start, tol, max_iter, patience, rel, abandon, record, q_run, stats, path_cur, err_cur)
        elif lm_only is None:  # (a branch numba leaves out of the LM-only version)
            run_start(kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv, res, method, target,
                      pose_target, planes, q_start, tol, max_iter, record, q_run, lam_run, stats, path_cur, err_cur)
        info[4] = s + 1  # starts
        info[5] += stats[2]  # iterations over every start
        better = s == 0
        if not better:
            ok, best_ok = stats[0] > 0.5, info[0] > 0.5
            if ok != best_ok:
                better = ok
            elif stats[4] != info[6]:
                better = stats[4] < info[6]
            else:
                better = stats[1] < info[1]
        if better:
            q_best[:] = q_run
            for i in range(m):
                lam_best[i] = lam_run[i]
            info[0], info[1], info[2], info[3], info[6], info[10], info[11] = (
                stats[0], stats[1], stats[2], stats[3], stats[4], stats[5], stats[6])
            info[9], info[7], info[8] = stats[7], stats[8], stats[9]  # |F|, position and orientation errors
            if record:
                n = int(stats[5])
                path_best[:n] = path_cur[:n]
                err_best[:n] = err_cur[:n]
        if info[0] > 0.5 or s + 1 > restarts:
            return True
    return False


# ----------------------------------------------------------------------------- one call from Python
# A compiled call costs about 1 us per array argument (numba types each one), so Python hands the kernel
# its arrays packed: the arm's in two (ints, floats), the seed table's rows in a third, the call's in
# four (target, planes, q0, out). `pack_arm` lays them out; `solve_packed` unpacks views and solves.
_HEADER = 7  # model_i[:7] = n joints, path length, nq, nv, vector coordinates, table rows, clusters


def pack_arm(kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv, sample_lower, sample_span,
             table_q=None, order=None, bounds=None):
    """(model_i, model_f): the arm's arrays (and its seed table's, if given) in one int64 and one float64 array."""
    n, nq = len(kind), len(lower)
    rows = 0 if table_q is None else len(table_q)
    clusters = 0 if bounds is None else len(bounds)
    ints = [np.array([n, len(path), nq, nv, len(vq), rows, clusters]), kind, iq, iv, path, vq, vv]
    floats = [axis.ravel(), placement.ravel(), tool.ravel(), lower, upper, sample_lower, sample_span]
    if rows:
        ints += [order, bounds.ravel()]
        floats.append(table_q.ravel())
    model_i = np.concatenate([np.asarray(a, dtype=np.int64).ravel() for a in ints])
    model_f = np.concatenate([np.asarray(a, dtype=np.float64).ravel() for a in floats])
    return model_i, model_f


@njit(cache=True, nogil=True, error_model="numpy")
def unpack(model_i, model_f):
    n, n_path, nq, nv, n_vec, rows, clusters = (model_i[0], model_i[1], model_i[2], model_i[3], model_i[4],
                                                model_i[5], model_i[6])
    k = _HEADER
    kind = model_i[k:k + n]
    k += n
    iq = model_i[k:k + n]
    k += n
    iv = model_i[k:k + n]
    k += n
    path = model_i[k:k + n_path]
    k += n_path
    vq = model_i[k:k + n_vec]
    k += n_vec
    vv = model_i[k:k + n_vec]
    k += n_vec
    order = model_i[k:k + rows]
    k += rows
    bounds = model_i[k:k + 2 * clusters].reshape((clusters, 2))
    f = 0
    axis = model_f[f:f + 3 * n].reshape((n, 3))
    f += 3 * n
    placement = model_f[f:f + 16 * n].reshape((n, 4, 4))
    f += 16 * n
    tool = model_f[f:f + 16].reshape((4, 4))
    f += 16
    lower = model_f[f:f + nq]
    f += nq
    upper = model_f[f:f + nq]
    f += nq
    sample_lower = model_f[f:f + n]
    f += n
    sample_span = model_f[f:f + n]
    f += n
    table_q = model_f[f:f + rows * nq].reshape((rows, nq))
    return (kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv, sample_lower, sample_span,
            table_q, order, bounds, clusters)


def out_size(nq: int, m: int, rows: int) -> int:
    """The length of solve_packed's out array: q, multipliers, info, and two paths of `rows` iterates."""
    return nq + m + N_INFO + 2 * rows * (nq + 1)


@njit(cache=True, nogil=True, error_model="numpy")
def solve_packed(model_i, model_f, tab, target_in, planes, q0, out, res, method, seeded, pose_target, tol, max_iter,
                 restarts, seed, record, first_start, last_start):
    """solve_one over packed arrays (see pack_arm), for the 4x4 target_in once checked (targets.rigid_transform:
    its rotation made orthonormal). info holds the best start's final errors.
    out = [q (nq) | multipliers (m) | info | best path (rows x nq) | its errors | current path | errors];
    tab = the seed table's rows as columns (16 floats a sample: the centres, then the rows), float32, stored
    block by block: the centres' block (16, clusters) row-major, then each cluster's (16, its rows) (see `block`).
    Returns the tuple RESULT names: the status, 1 when the solve is over, 0 when starts remain (call again
    for them), or -code for a target rigid_transform refuses (code 1, 2 or 3: nothing solved); then the best
    start's info (as in out), ints as ints."""
    return _solve_packed(model_i, model_f, tab, target_in, planes, q0, out, res, method, seeded, pose_target, tol,
                         max_iter, restarts, seed, record, first_start, last_start, None)


@njit(cache=True, nogil=True, error_model="numpy")
def solve_packed_lm(model_i, model_f, tab, target_in, planes, q0, out, res, method, seeded, pose_target, tol,
                    max_iter, restarts, seed, record, first_start, last_start):
    """solve_packed for plain LM (method LM, no planes) alone, the default solve: the same answers, compiled
    without the other methods (less than half the compiled code: quicker to load in a fresh process). Any
    other method, or planes, returns status -NOT_PLAIN_LM (after the target's check: a refused target
    returns its own code first), nothing solved."""
    return _solve_packed(model_i, model_f, tab, target_in, planes, q0, out, res, method, seeded, pose_target, tol,
                         max_iter, restarts, seed, record, first_start, last_start, True)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")  # (inlined: no call of 19 arguments between)
def _solve_packed(model_i, model_f, tab, target_in, planes, q0, out, res, method, seeded, pose_target, tol, max_iter,
                  restarts, seed, record, first_start, last_start, lm_only):
    target = np.empty((4, 4))
    code = rigid_transform(target_in, target)
    if code != 0:
        return -code, False, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0
    (kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv, sample_lower, sample_span,
     table_q, order, bounds, clusters) = unpack(model_i, model_f)
    if lm_only is not None and (method != LM or planes.shape[0] != 0):
        return -NOT_PLAIN_LM, False, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0
    if not seeded and not valid_start(kind, iq, q0):
        return -BAD_Q0, False, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0
    nq, m = q0.size, planes.shape[0]
    n_info = N_INFO
    rows = max_iter + 1 if record else 1
    q_best = out[:nq]
    lam_best = out[nq:nq + m]
    info = out[nq + m:nq + m + n_info]
    k = nq + m + n_info
    path_best = out[k:k + rows * nq].reshape((rows, nq))
    k += rows * nq
    err_best = out[k:k + rows]
    k += rows
    path_cur = out[k:k + rows * nq].reshape((rows, nq))
    k += rows * nq
    err_cur = out[k:k + rows]
    done = solve_one(kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv, sample_lower, sample_span,
                     table_q, order, tab, clusters, bounds, res, method, target, pose_target, planes, q0, seeded, tol,
                     max_iter, restarts, seed, record, first_start, last_start, q_best, lam_best, info, path_best,
                     err_best, path_cur, err_cur, lm_only)
    return (1 if done else 0, info[0] > 0.5, int(info[2]), int(info[5]), int(info[3]), int(info[4]), info[6],
            info[7], info[8], info[9], int(info[10]), int(info[11]))
