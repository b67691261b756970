"""The three residuals F(q) of kinik.residuals, their Jacobians and second-order terms, compiled.

    position   F = p - p*                        (3, m)          dF/dq = J_lwa[:3]
    pose       F = log6(T*^-1 T)                 (6, m and rad)  dF/dq = Jlog6 J_local (LM: J_local)
    matrix     F = the upper 3x4 of T - T*, row by row (12)      dR/dq_j = [w_j]x R, dp/dq_j = v_j

`frame_axes(res)` says which Jacobian a residual is built from (local for the pose); the second-order
terms S = sum_i F_i d2F_i/dq2 are Newton's (kinik.residuals' `second_order`).

`shape` weighs a position or pose residual's components (kinik.tasks.WeightedResidual, the same rule):

    e = A F,   F_w,i = w_i dz(e_i, t_i),   dz(e, t) = e - t sign(e) where |e| >= t, else 0
    A = I, or the target's rotation R* on each 3-block (a pose in world axes), or R*^T (a position in the
    target's axes)
"""

from __future__ import annotations

import numpy as np

from .jit import kernel_jit
from .rules import POSE, POSITION, TARGET_AXES, WORLD_AXES
from .se3 import log6_act_inv, pose_residual

__all__ = ["size", "local_axes", "value", "residual", "shape", "pull_back", "position_second_order", "matrix_second_order"]


@kernel_jit(nogil=True, inline="always")
def size(res):
    """The number of entries of F."""
    return 3 if res == POSITION else (6 if res == POSE else 12)


@kernel_jit(nogil=True, inline="always")
def local_axes(res):
    """Whether the residual's Jacobian is built from the LOCAL frame Jacobian (the pose) or the
    LOCAL_WORLD_ALIGNED one (position, matrix)."""
    return res == POSE


@kernel_jit(nogil=True, error_model="numpy", inline="always")
def value(res, T, target, r):
    """r = F at the frame's pose T."""
    if res == POSITION:
        for a in range(3):
            r[a] = T[a, 3] - target[a, 3]
    elif res == POSE:
        log6_act_inv(target, T, r)
    else:
        for a in range(3):
            for c in range(4):
                r[4 * a + c] = T[a, c] - target[a, c]


@kernel_jit(nogil=True, error_model="numpy", inline="always")
def residual(res, T, target, Jf, exact, r, J):
    """r = F and J = dF/dq from the frame Jacobian Jf (LOCAL for the pose, else LOCAL_WORLD_ALIGNED:
    see local_axes). exact: the pose's Jlog6 factor (without it, J_local: Levenberg-Marquardt's J)."""
    nv = Jf.shape[1]
    if res == POSITION:
        for a in range(3):
            r[a] = T[a, 3] - target[a, 3]
            for j in range(nv):
                J[a, j] = Jf[a, j]
    elif res == POSE:
        pose_residual(T, target, Jf, exact, r, J)
    else:
        for a in range(3):
            for c in range(4):
                r[4 * a + c] = T[a, c] - target[a, c]
        for j in range(nv):
            wx, wy, wz = Jf[3, j], Jf[4, j], Jf[5, j]
            for c in range(3):  # (w_j x R[:, c]) into rows c, 4 + c, 8 + c
                Rx, Ry, Rz = T[0, c], T[1, c], T[2, c]
                J[c, j] = wy * Rz - wz * Ry
                J[4 + c, j] = wz * Rx - wx * Rz
                J[8 + c, j] = wx * Ry - wy * Rx
            J[3, j], J[7, j], J[11, j] = Jf[0, j], Jf[1, j], Jf[2, j]


@kernel_jit(nogil=True, error_model="numpy")
def position_second_order(r, H_lwa, S):
    """S = sum_i F_i d2p_i/dq2 for the position residual (H_lwa's rows 0-2 are d2p/dq2)."""
    nv = S.shape[0]
    for j in range(nv):
        for k in range(nv):
            S[j, k] = r[0] * H_lwa[0, j, k] + r[1] * H_lwa[1, j, k] + r[2] * H_lwa[2, j, k]


@kernel_jit(nogil=True, error_model="numpy")
def matrix_second_order(r, T, J_lwa, H_lwa, S):
    """S = sym(sum_i F_i d2F_i/dq2) for the matrix residual (kinik.residuals.MatrixResidual.second_order).

    With E = F as 3x4, G = E_R R^T, g = (G21 - G12, G02 - G20, G10 - G01) and W the angular rows of J_lwa:
    S = sum_l g_l H_w,l + W^T G^T W - tr(G) W^T W + sum_a E[a, 3] H_v,a, then (S + S^T) / 2
    (d2R/dq_j dq_k = [dw_j/dq_k]x R + [w_j]x [w_k]x R, and [a]x [b]x = b a^T - (a . b) I)."""
    nv = S.shape[0]
    G = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            G[a, b] = r[4 * a] * T[b, 0] + r[4 * a + 1] * T[b, 1] + r[4 * a + 2] * T[b, 2]
    g0, g1, g2 = G[2, 1] - G[1, 2], G[0, 2] - G[2, 0], G[1, 0] - G[0, 1]
    trG = G[0, 0] + G[1, 1] + G[2, 2]
    e0, e1, e2 = r[3], r[7], r[11]
    for j in range(nv):
        w0, w1, w2 = J_lwa[3, j], J_lwa[4, j], J_lwa[5, j]
        u0 = G[0, 0] * w0 + G[0, 1] * w1 + G[0, 2] * w2  # u = G w_j
        u1 = G[1, 0] * w0 + G[1, 1] * w1 + G[1, 2] * w2
        u2 = G[2, 0] * w0 + G[2, 1] * w1 + G[2, 2] * w2
        for k in range(nv):
            x0, x1, x2 = J_lwa[3, k], J_lwa[4, k], J_lwa[5, k]
            s = g0 * H_lwa[3, j, k] + g1 * H_lwa[4, j, k] + g2 * H_lwa[5, j, k]
            s += u0 * x0 + u1 * x1 + u2 * x2 - trG * (w0 * x0 + w1 * x1 + w2 * x2)
            s += e0 * H_lwa[0, j, k] + e1 * H_lwa[1, j, k] + e2 * H_lwa[2, j, k]
            S[j, k] = s
    for j in range(nv):
        for k in range(j + 1, nv):
            m = 0.5 * (S[j, k] + S[k, j])
            S[j, k] = m
            S[k, j] = m



@kernel_jit(nogil=True, error_model="numpy")
def _rotate(res, axes, target, X, back):
    """Each column of X (3 or 6 rows) <- A x (back: A^T x), A on the 3-blocks (see the module's docstring)."""
    if res == POSE and axes == WORLD_AXES:
        transpose = back
    elif res == POSITION and axes == TARGET_AXES:
        transpose = not back
    else:
        return
    for j in range(X.shape[1]):
        for b in range(0, X.shape[0], 3):
            x0, x1, x2 = X[b, j], X[b + 1, j], X[b + 2, j]
            for a in range(3):
                if transpose:
                    X[b + a, j] = target[0, a] * x0 + target[1, a] * x1 + target[2, a] * x2
                else:
                    X[b + a, j] = target[a, 0] * x0 + target[a, 1] * x1 + target[a, 2] * x2


@kernel_jit(nogil=True, error_model="numpy")
def shape(res, axes, target, weights, tolerance, r, J, jacobian):
    """r <- F_w = w o dz(A r, t) and, with `jacobian`, J <- dF_w/dq (rows of A J, zero inside the dead
    zone, times w): the weighted, tolerated residual of the module's docstring (m, rad)."""
    _rotate(res, axes, target, r.reshape((r.size, 1)), bool(False))
    if jacobian:
        _rotate(res, axes, target, J, bool(False))
    for i in range(r.size):
        e, t, w = r[i], tolerance[i], weights[i]
        if abs(e) < t:  # (strictly: with t = 0 the component and its row are F's and J's own)
            e, w = 0.0, 0.0
        elif e > 0.0:
            e -= t
        else:
            e += t
        r[i] = w * e
        if jacobian:
            for j in range(J.shape[1]):
                J[i, j] *= w


@kernel_jit(nogil=True, error_model="numpy")
def pull_back(res, axes, target, weights, r, out):
    """out = A^T (w o F_w): the vector whose sum_k out_k d2F_k/dq2 is the weighted residual's second-order
    term sum_i F_w,i d2F_w,i/dq2 (the dead zone's F_w,i are 0; e is linear in F)."""
    for i in range(r.size):
        out[i] = weights[i] * r[i]
    _rotate(res, axes, target, out.reshape((out.size, 1)), bool(True))
