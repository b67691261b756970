"""Levenberg-Marquardt without constraints, the default solve's loop, compiled lean.

`kinik.kernel.solve.run_start` runs the other methods, and LM with constraints (KKT steps); a plain
LM start (what `kinik.solve(robot, T)` runs) comes here and takes the Pinocchio path's iterates
(tests/test_kernel_lm.py), with less work an iteration:

    F, J    FK keeps each joint's axis z and origin o in the world (all the Jacobian needs), and the
            sines and cosines are taken before the chain product (a call inside that loop makes the
            compiler spill the running pose); J is the LM Jacobian (pose: J_local, no Jlog6)
    dq      -(J^T J + lambda I)^-1 J^T F,  lambda = 0.01 |F|^2 + 1e-9: normal equations and Cholesky fused
    q       clip(q + dq, lower, upper); joints on a limit that dq pushes outward are frozen (dq_j = 0)

A start stops when |F| < tol (converged), after `patience` iterations without a relative decrease
`rel` of f = |F|^2 / 2, after ABANDON increases of f when it may be abandoned, or at max_iter.
Units: m and rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kinematics import (CONTINUOUS, IDENTITY_3X4, PRISMATIC, frame_pose, integrate, joint_frame, on_a_limit,
                         project, pushed_out, rotated)
from .linalg import unconstrained_step
from .rules import CONVERGED, LM, LM_MIN, LM_W, LOCAL_MIN, MAX_ITER, NO_PROGRESS, NOT_FINITE, POSE, POSITION, ROSE
from .se3 import log6_act_inv

__all__ = ["evaluate", "residual_value", "half_sq", "normal_step", "final_errors", "lm_start"]


@njit(cache=True, nogil=True, error_model="numpy")
def evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, cs, zo, T, r, J):
    """T = the frame's pose at q, r = F(q) and J = its LM Jacobian (position: dp/dq; pose: J_local;
    matrix: d vec(T - T*)/dq). Only the columns of joints on the path are written (the others stay
    as the caller zeroed them). cs (n_path x 2) and zo (n_path x 6, z then o): scratch."""
    n = path.shape[0]
    for i in range(n):  # the sines and cosines first: no call in the chain product below
        k = path[i]
        j = iq[k]
        if kind[k] == CONTINUOUS:  # (cos t, sin t) = q[j], q[j + 1], used as given
            cs[i, 0], cs[i, 1] = q[j], q[j + 1]
        elif kind[k] != PRISMATIC:
            cs[i, 0], cs[i, 1] = math.cos(q[j]), math.sin(q[j])
    P = IDENTITY_3X4  # the running pose (a 3x4 12-tuple, kinematics.joint_frame), from the world
    for i in range(n):
        k = path[i]
        A = joint_frame(P, placement, k)  # A = P X (the joint's frame at q = 0)
        a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23 = A
        ax, ay, az = axis[k, 0], axis[k, 1], axis[k, 2]
        zx = a00 * ax + a01 * ay + a02 * az  # z = R_A a (the joint's motion leaves its axis and origin)
        zy = a10 * ax + a11 * ay + a12 * az
        zz = a20 * ax + a21 * ay + a22 * az
        zo[i, 0], zo[i, 1], zo[i, 2], zo[i, 3], zo[i, 4], zo[i, 5] = zx, zy, zz, a03, a13, a23
        if kind[k] == PRISMATIC:  # P = A [I, a x]
            x = q[iq[k]]
            P = (a00, a01, a02, a03 + zx * x, a10, a11, a12, a13 + zy * x, a20, a21, a22, a23 + zz * x)
        else:  # P = A [R, 0]
            P = rotated(A, ax, ay, az, cs[i, 0], cs[i, 1])
    frame_pose(P, tool, T)  # T = P tool
    px, py, pz = T[0, 3], T[1, 3], T[2, 3]
    for i in range(n):  # the Jacobian's columns: revolute [z x (p - o); z], prismatic [z; 0] (world axes)
        k = path[i]
        zx, zy, zz = zo[i, 0], zo[i, 1], zo[i, 2]
        if kind[k] == PRISMATIC:
            vx, vy, vz = zx, zy, zz
            wx, wy, wz = 0.0, 0.0, 0.0
        else:
            dx, dy, dz = px - zo[i, 3], py - zo[i, 4], pz - zo[i, 5]
            vx, vy, vz = zy * dz - zz * dy, zz * dx - zx * dz, zx * dy - zy * dx
            wx, wy, wz = zx, zy, zz
        col = iv[k]
        if res == POSITION:  # dp/dq
            J[0, col], J[1, col], J[2, col] = vx, vy, vz
        elif res == POSE:  # J_local = [R^T v; R^T w]
            for a in range(3):
                J[a, col] = T[0, a] * vx + T[1, a] * vy + T[2, a] * vz
                J[3 + a, col] = T[0, a] * wx + T[1, a] * wy + T[2, a] * wz
        else:  # d R[:, c] / dq = w x R[:, c] (rows 4 a + c), dp/dq = v (rows 3, 7, 11)
            for c in range(3):
                Rx, Ry, Rz = T[0, c], T[1, c], T[2, c]
                J[c, col] = wy * Rz - wz * Ry
                J[4 + c, col] = wz * Rx - wx * Rz
                J[8 + c, col] = wx * Ry - wy * Rx
            J[3, col], J[7, col], J[11, col] = vx, vy, vz
    residual_value(res, T, target, r)


@njit(cache=True, nogil=True, error_model="numpy")
def residual_value(res, T, target, r):
    """r = F at the frame's pose T: position p - p* (m), pose log6(T*^-1 T), matrix the upper 3x4 of T - T*."""
    if res == POSITION:
        for a in range(3):
            r[a] = T[a, 3] - target[a, 3]  # F = p - p*
    elif res == POSE:
        log6_act_inv(target, T, r)  # F = log6(T*^-1 T)
    else:
        for a in range(3):
            for c in range(4):
                r[4 * a + c] = T[a, c] - target[a, c]  # F = upper 3x4 of T - T*


@njit(cache=True, nogil=True, inline="always")  # (inlined: no call, no reference counts)
def half_sq(r):
    """f = |r|^2 / 2."""
    s = 0.0
    for x in r:
        s += x * x
    return 0.5 * s


@njit(cache=True, nogil=True, error_model="numpy")
def normal_step(J, r, lam, M, L, g, dq):
    """The LM step: g = J^T F, M = J^T J + lam I, dq = -M^-1 g by Cholesky (L its factor); returns |g|^2.
    (M is positive definite when lam > 0; where it is not, or J or F hold a NaN, dq is NaN: the caller's
    next |F| is then not finite.)"""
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
    for a in range(nv):
        M[a, a] += lam
    for j in range(nv):  # L L^T = M
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        ljj = math.sqrt(d) if d > 0.0 else math.nan
        L[j, j] = ljj
        for i in range(j + 1, nv):
            t = M[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / ljj
    for i in range(nv):  # L y = g
        t = g[i]
        for k in range(i):
            t -= L[i, k] * dq[k]
        dq[i] = t / L[i, i]
    for i in range(nv - 1, -1, -1):  # L^T x = y, dq = -x
        t = dq[i]
        for k in range(i + 1, nv):
            t -= L[k, i] * dq[k]
        dq[i] = t / L[i, i]
    for i in range(nv):
        dq[i] = -dq[i]
    return gg


@njit(cache=True, nogil=True, error_model="numpy")
def final_errors(T, target, f, pose_target, stats, e):
    """A start's final errors at its returned q (T its frame's pose, f = |F|^2 / 2), into stats[7:10]:
    |F|, |p - p*| (m) and, for a pose target, the angle of R^T R* (rad; else 0); e: 6 floats of scratch."""
    stats[7] = math.sqrt(2.0 * f)
    d = 0.0
    for a in range(3):
        d += (T[a, 3] - target[a, 3]) ** 2
    stats[8] = math.sqrt(d)
    stats[9] = 0.0
    if pose_target:
        log6_act_inv(target, T, e)
        stats[9] = math.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2)


@njit(cache=True, nogil=True, error_model="numpy")
def lm_start(kind, axis, placement, iq, iv, path, tool, lower, upper, vq, vv, nv, res, target, pose_target, q0,
             tol, max_iter, patience, rel, abandon, record, q_out, stats, path_buf, err_buf):
    """One LM start from q0 (the rules in the module's docstring; abandon: increases of f that end it, 0 never).

    Writes q_out (the converged or the best iterate), the path (path_buf[:k+1], err_buf) when record,
    and stats as kinik.kernel.solve.run_start does: [converged, f, iterations, message, violation (0),
    path length, patience, |F(q_out)|, position error (m), orientation error (rad; 0 unless pose_target)]."""
    nq, n = q0.size, path.shape[0]
    n_res = 3 if res == POSITION else (6 if res == POSE else 12)
    # the start's arrays: views of one zeroed block (one allocation; J's columns of joints off the path stay 0)
    nj = max(n, 1)
    ws = np.zeros(8 * nj + 16 + 6 + 2 * n_res * (nv + 1) + 2 * nv * nv + 3 * nq + 2 * nv)
    cs = ws[:2 * nj].reshape((nj, 2))
    zo = ws[2 * nj:8 * nj].reshape((nj, 6))
    o = 8 * nj
    T = ws[o:o + 16].reshape((4, 4))
    e = ws[o + 16:o + 22]  # (final_errors' scratch)
    o += 22
    Js = ws[o:o + 2 * n_res * nv].reshape((2, n_res, nv))
    J, J_new = Js[0], Js[1]
    o += 2 * n_res * nv
    ML = ws[o:o + 2 * nv * nv].reshape((2, nv, nv))
    M, L = ML[0], ML[1]  # J^T J + lambda I, its Cholesky factor
    o += 2 * nv * nv
    r, r_new = ws[o:o + n_res], ws[o + n_res:o + 2 * n_res]
    o += 2 * n_res
    q, q_new, best_q = ws[o:o + nq], ws[o + nq:o + 2 * nq], ws[o + 2 * nq:o + 3 * nq]
    o += 3 * nq
    g, dq = ws[o:o + nv], ws[o + nv:o + 2 * nv]
    q[:] = q0
    best_q[:] = q0
    active = np.zeros(nv, dtype=np.bool_)
    tol2 = tol * tol

    evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, cs, zo, T, r, J)
    f = half_sq(r)  # f = |F|^2 / 2
    best_seen = f
    at_bound = on_a_limit(q, lower, upper)
    n_path = 0
    if record:
        path_buf[0, :] = q
        err_buf[0] = math.sqrt(2.0 * f)
        n_path = 1
    increases = 0
    best_f = f
    best_it = 0
    message = MAX_ITER
    converged = False
    iterations = max_iter
    done = False
    for it in range(1, max_iter + 1):
        if 2.0 * f < tol2:
            message, converged, iterations, done = CONVERGED, True, it - 1, True
            break
        gg = normal_step(J, r, LM_W * (2.0 * f) + LM_MIN, M, L, g, dq)  # lambda = 0.01 |F|^2 + 1e-9
        if at_bound:
            for a in range(nv):
                active[a] = False
            if pushed_out(q, dq, lower, upper, vq, vv, active):  # freeze them, solve again
                unconstrained_step(LM, M, J, r, g, active, dq)
                for a in range(nv):
                    if active[a]:
                        dq[a] = 0.0  # exactly: a frozen joint stays on its limit
        if gg < 1e-28:
            message, iterations, done = LOCAL_MIN, it - 1, True
            break
        integrate(kind, iq, iv, q, dq, q_new)
        at_bound = project(lower, upper, q_new)
        evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q_new, cs, zo, T, r_new, J_new)
        f_new = half_sq(r_new)
        if not f_new < np.inf:  # NaN or inf: a singular step; back to q
            evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, cs, zo, T, r, J)
            message, iterations, done = NOT_FINITE, it - 1, True
            break
        r, r_new = r_new, r
        J, J_new = J_new, J
        rose = f_new > f
        q, q_new = q_new, q
        f = f_new
        if record:
            path_buf[n_path, :] = q
            err_buf[n_path] = math.sqrt(2.0 * f)
            n_path += 1
        if rose:
            increases += 1
            if abandon > 0 and increases >= abandon:
                message, iterations, done = ROSE, it, True
                if f < best_seen:
                    best_q[:] = q
                    best_seen = f
                break
        if f < best_seen:
            best_q[:] = q
            best_seen = f
        if f < best_f * (1 - rel):
            best_f, best_it = f, it
        elif it - best_it >= patience:
            message, iterations, done = NO_PROGRESS, it, True
            break
    if not done:  # max_iter
        converged = math.sqrt(2.0 * f) < tol
        message = CONVERGED if converged else MAX_ITER
    if not converged and best_seen < f:  # a failed start returns its best iterate
        q[:] = best_q
        f = best_seen
        evaluate(kind, axis, placement, iq, iv, path, tool, res, target, q, cs, zo, T, r, J)  # (its T, below)
    final_errors(T, target, f, pose_target, stats, e)
    q_out[:] = q
    stats[0] = 1.0 if converged else 0.0
    stats[1] = f
    stats[2] = iterations
    stats[3] = message
    stats[4] = 0.0
    stats[5] = n_path
    stats[6] = patience
