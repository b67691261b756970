"""Forward kinematics, frame Jacobians and kinematic Hessians of a serial chain, compiled.

The arrays are those of `kinik.kernel.chain.Chain` (conventions in `kinik.kernel`):
``kind`` (0 revolute, 1 prismatic, 2 continuous), ``axis`` (unit, joint frame),
``placement`` (4x4 per joint), ``iq``/``iv`` (first q / v index), ``path`` (the joints
moving the frame, root first), ``tool`` (the frame in its parent joint). Every function
writes into the arrays it is given (nothing is allocated) and agrees with Pinocchio to
1e-12 (tests/test_kernel_kinematics.py). Units: m and rad.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "REVOLUTE",
    "PRISMATIC",
    "CONTINUOUS",
    "IDENTITY_3X4",
    "joint_frame",
    "rotated",
    "frame_pose",
    "fk",
    "jacobian",
    "hessian",
    "integrate",
    "project",
    "on_a_limit",
    "pushed_out",
    "position_residual",
    "matrix_residual",
    "position_second_order",
    "matrix_second_order",
]

#: values of ``Chain.kind``
REVOLUTE, PRISMATIC, CONTINUOUS = 0, 1, 2


IDENTITY_3X4 = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)  #: the world's pose, a 3x4 12-tuple


@njit(cache=True, nogil=True, inline="always")  # (inlined: the 12 scalars stay in registers)
def joint_frame(P, placement, k):
    """A = P X_k as a 12-tuple (3x4, row-major): joint k's frame at q = 0, from its parent's pose P
    (a 12-tuple) and X_k = placement[k]."""
    p00, p01, p02, p03, p10, p11, p12, p13, p20, p21, p22, p23 = P
    x00, x01, x02, x03 = placement[k, 0, 0], placement[k, 0, 1], placement[k, 0, 2], placement[k, 0, 3]
    x10, x11, x12, x13 = placement[k, 1, 0], placement[k, 1, 1], placement[k, 1, 2], placement[k, 1, 3]
    x20, x21, x22, x23 = placement[k, 2, 0], placement[k, 2, 1], placement[k, 2, 2], placement[k, 2, 3]
    return (p00 * x00 + p01 * x10 + p02 * x20, p00 * x01 + p01 * x11 + p02 * x21,
            p00 * x02 + p01 * x12 + p02 * x22, p00 * x03 + p01 * x13 + p02 * x23 + p03,
            p10 * x00 + p11 * x10 + p12 * x20, p10 * x01 + p11 * x11 + p12 * x21,
            p10 * x02 + p11 * x12 + p12 * x22, p10 * x03 + p11 * x13 + p12 * x23 + p13,
            p20 * x00 + p21 * x10 + p22 * x20, p20 * x01 + p21 * x11 + p22 * x21,
            p20 * x02 + p21 * x12 + p22 * x22, p20 * x03 + p21 * x13 + p22 * x23 + p23)


@njit(cache=True, nogil=True, inline="always")  # (inlined, like joint_frame)
def rotated(A, ax, ay, az, c, s):
    """A [R, 0] as a 12-tuple: the pose A (12-tuple) turned about its unit axis a by the angle of cosine c,
    sine s; Rodrigues: R = c I + s [a]x + (1 - c) a a^T (the translation is unchanged)."""
    a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23 = A
    d = 1.0 - c
    r00, r01, r02 = c + d * ax * ax, d * ax * ay - s * az, d * ax * az + s * ay
    r10, r11, r12 = d * ay * ax + s * az, c + d * ay * ay, d * ay * az - s * ax
    r20, r21, r22 = d * az * ax - s * ay, d * az * ay + s * ax, c + d * az * az
    return (a00 * r00 + a01 * r10 + a02 * r20, a00 * r01 + a01 * r11 + a02 * r21, a00 * r02 + a01 * r12 + a02 * r22, a03,
            a10 * r00 + a11 * r10 + a12 * r20, a10 * r01 + a11 * r11 + a12 * r21, a10 * r02 + a11 * r12 + a12 * r22, a13,
            a20 * r00 + a21 * r10 + a22 * r20, a20 * r01 + a21 * r11 + a22 * r21, a20 * r02 + a21 * r12 + a22 * r22, a23)


@njit(cache=True, nogil=True, inline="always")  # (inlined, like joint_frame)
def frame_pose(P, tool, T):
    """T (4x4) = P tool: the frame's pose from its joint's pose P (a 12-tuple)."""
    p00, p01, p02, p03, p10, p11, p12, p13, p20, p21, p22, p23 = P
    for c in range(4):
        t0, t1, t2 = tool[0, c], tool[1, c], tool[2, c]
        T[0, c] = p00 * t0 + p01 * t1 + p02 * t2
        T[1, c] = p10 * t0 + p11 * t1 + p12 * t2
        T[2, c] = p20 * t0 + p21 * t1 + p22 * t2
        T[3, c] = 0.0
    T[0, 3] += p03
    T[1, 3] += p13
    T[2, 3] += p23
    T[3, 3] = 1.0


@njit(cache=True, nogil=True, error_model="numpy")
def fk(kind, axis, placement, iq, path, tool, q, oMi, T):
    """Pose of every joint on the path, oMi[k] = oMi[parent] placement[k] M_k(q), and of the frame, T = oMi[last] tool.

    M_k(q) is a rotation about axis a by t (revolute: t = q[iq]; continuous: (cos t, sin t) =
    q[iq], q[iq + 1], used as given) or a translation a x (prismatic, x = q[iq] in m).
    Only the rows oMi[k] of joints on the path are written. An empty path gives T = tool.
    (The running pose is kept in scalars, as 12-tuples, and the arrays indexed in place, not through
    views: a view costs two reference-count updates, and this is the kernel's innermost loop.)
    """
    P = IDENTITY_3X4  # the parent joint's pose (the world for the first joint)
    for i in range(path.shape[0]):
        k = path[i]
        A = joint_frame(P, placement, k)  # A = P X
        ax, ay, az = axis[k, 0], axis[k, 1], axis[k, 2]
        if kind[k] == PRISMATIC:  # A [I, a x]
            a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23 = A
            x = q[iq[k]]
            tx, ty, tz = ax * x, ay * x, az * x
            P = (a00, a01, a02, a03 + (a00 * tx + a01 * ty + a02 * tz),
                 a10, a11, a12, a13 + (a10 * tx + a11 * ty + a12 * tz),
                 a20, a21, a22, a23 + (a20 * tx + a21 * ty + a22 * tz))
        elif kind[k] == CONTINUOUS:  # (cos t, sin t) as given
            P = rotated(A, ax, ay, az, q[iq[k]], q[iq[k] + 1])
        else:
            P = rotated(A, ax, ay, az, np.cos(q[iq[k]]), np.sin(q[iq[k]]))
        oMi[k, 0, 0], oMi[k, 0, 1], oMi[k, 0, 2], oMi[k, 0, 3] = P[0], P[1], P[2], P[3]
        oMi[k, 1, 0], oMi[k, 1, 1], oMi[k, 1, 2], oMi[k, 1, 3] = P[4], P[5], P[6], P[7]
        oMi[k, 2, 0], oMi[k, 2, 1], oMi[k, 2, 2], oMi[k, 2, 3] = P[8], P[9], P[10], P[11]
        oMi[k, 3, 0], oMi[k, 3, 1], oMi[k, 3, 2], oMi[k, 3, 3] = 0.0, 0.0, 0.0, 1.0
    frame_pose(P, tool, T)  # T = oMi[last] tool (tool alone when no joint moves the frame)


@njit(cache=True, nogil=True, error_model="numpy")
def jacobian(kind, axis, iv, path, oMi, T, local, J):
    """Frame Jacobian J (6 x nv, rows [v; w]) from `fk`'s oMi and T.

    LOCAL_WORLD_ALIGNED (local False): with z = R_k a the joint's axis in the world and
    o_k its origin, a revolute or continuous column is [z x (p - o_k); z], a prismatic one
    [z; 0]. LOCAL (local True): both halves rotated into the frame, R^T v, R^T w.
    Columns of joints not on the path are zero.
    """
    for a in range(6):
        for b in range(J.shape[1]):
            J[a, b] = 0.0
    px, py, pz = T[0, 3], T[1, 3], T[2, 3]
    for i in range(path.shape[0]):
        k = path[i]
        ax, ay, az = axis[k, 0], axis[k, 1], axis[k, 2]
        zx = oMi[k, 0, 0] * ax + oMi[k, 0, 1] * ay + oMi[k, 0, 2] * az  # z = R_k a (oMi indexed in place: no view)
        zy = oMi[k, 1, 0] * ax + oMi[k, 1, 1] * ay + oMi[k, 1, 2] * az
        zz = oMi[k, 2, 0] * ax + oMi[k, 2, 1] * ay + oMi[k, 2, 2] * az
        if kind[k] == PRISMATIC:
            vx, vy, vz = zx, zy, zz  # [z; 0]
            wx, wy, wz = 0.0, 0.0, 0.0
        else:
            dx, dy, dz = px - oMi[k, 0, 3], py - oMi[k, 1, 3], pz - oMi[k, 2, 3]  # p - o_k
            vx, vy, vz = zy * dz - zz * dy, zz * dx - zx * dz, zx * dy - zy * dx  # z x (p - o_k)
            wx, wy, wz = zx, zy, zz
        col = iv[k]
        if local:  # R^T v, R^T w
            for r in range(3):
                J[r, col] = T[0, r] * vx + T[1, r] * vy + T[2, r] * vz
                J[3 + r, col] = T[0, r] * wx + T[1, r] * wy + T[2, r] * wz
        else:
            J[0, col], J[1, col], J[2, col] = vx, vy, vz
            J[3, col], J[4, col], J[5, col] = wx, wy, wz


@njit(cache=True, nogil=True, error_model="numpy")
def hessian(kind, axis, iv, path, oMi, T, J_lwa, local, H):
    """Kinematic Hessian H (6 x nv x nv), H[:, j, k] = d(column j of J)/dq_k, from the
    LOCAL_WORLD_ALIGNED Jacobian J_lwa (columns [v_j; w_j]) alone.

    LOCAL_WORLD_ALIGNED: a joint k upstream of j turns (w_k) the part of the chain that
    carries column j, so H[:, j, k] = [w_k x v_j; w_k x w_j]; for k = j or downstream,
    only the frame origin moves (dp = v_k): H[:, j, k] = [w_j x v_k; 0].
    LOCAL: J_local = R^T J_lwa and dR/dq_k = [w_k]x R give
    H_local[:, j, k] = R^T (H_lwa[:, j, k] - [w_k x v_j; w_k x w_j]) (half by half).
    Prismatic joints have w = 0, so the same formulas hold; kind, axis and oMi are unused
    (kept for the kernel's uniform signature). Columns of joints off the path are zero.
    """
    nv = H.shape[1]
    for a in range(6):
        for b in range(nv):
            for c in range(nv):
                H[a, b, c] = 0.0
    n = path.shape[0]
    for i in range(n):
        cj = iv[path[i]]
        vjx, vjy, vjz = J_lwa[0, cj], J_lwa[1, cj], J_lwa[2, cj]
        wjx, wjy, wjz = J_lwa[3, cj], J_lwa[4, cj], J_lwa[5, cj]
        for m in range(n):
            ck = iv[path[m]]
            vkx, vky, vkz = J_lwa[0, ck], J_lwa[1, ck], J_lwa[2, ck]
            wkx, wky, wkz = J_lwa[3, ck], J_lwa[4, ck], J_lwa[5, ck]
            # w_k x v_j and w_k x w_j: what column j turns by when joint k turns
            ux, uy, uz = wky * vjz - wkz * vjy, wkz * vjx - wkx * vjz, wkx * vjy - wky * vjx
            sx, sy, sz = wky * wjz - wkz * wjy, wkz * wjx - wkx * wjz, wkx * wjy - wky * wjx
            if m < i:  # k upstream of j: [w_k x v_j; w_k x w_j] (zero in LOCAL)
                if local:
                    continue
                hvx, hvy, hvz = ux, uy, uz
                hwx, hwy, hwz = sx, sy, sz
            else:  # k = j or downstream: [w_j x v_k; 0]
                hvx = wjy * vkz - wjz * vky
                hvy = wjz * vkx - wjx * vkz
                hvz = wjx * vky - wjy * vkx
                hwx, hwy, hwz = 0.0, 0.0, 0.0
                if local:  # minus [w_k x v_j; w_k x w_j], before R^T
                    hvx, hvy, hvz = hvx - ux, hvy - uy, hvz - uz
                    hwx, hwy, hwz = -sx, -sy, -sz
            if local:  # R^T
                for r in range(3):
                    H[r, cj, ck] = T[0, r] * hvx + T[1, r] * hvy + T[2, r] * hvz
                    H[3 + r, cj, ck] = T[0, r] * hwx + T[1, r] * hwy + T[2, r] * hwz
            else:
                H[0, cj, ck], H[1, cj, ck], H[2, cj, ck] = hvx, hvy, hvz
                H[3, cj, ck], H[4, cj, ck], H[5, cj, ck] = hwx, hwy, hwz


@njit(cache=True, nogil=True, error_model="numpy")
def integrate(kind, iq, iv, q, dq, out):
    """out = pinocchio.integrate(model, q, dq) for every joint of the chain (out may be q).

    Revolute and prismatic: q + dq (rad, m). Continuous: (c, s) turned by dq,
    (c cos dq - s sin dq, s cos dq + c sin dq), then scaled by (3 - |.|^2) / 2 as
    Pinocchio does (one Newton step towards a unit pair).
    """
    for k in range(kind.shape[0]):
        i, v = iq[k], iv[k]
        if kind[k] == CONTINUOUS:
            c, s = q[i], q[i + 1]
            cd, sd = np.cos(dq[v]), np.sin(dq[v])
            c2, s2 = c * cd - s * sd, s * cd + c * sd
            scale = 0.5 * (3.0 - (c2 * c2 + s2 * s2))  # first-order renormalisation
            out[i], out[i + 1] = c2 * scale, s2 * scale
        else:
            out[i] = q[i] + dq[v]


@njit(cache=True, nogil=True, error_model="numpy")
def project(lower, upper, q):
    """Clip q in place to [lower, upper] (the model's position limits); True if any entry
    is on or beyond a limit. Continuous joints' (cos, sin) entries have Pinocchio's limits
    +-1.01 (URDF) or +-inf, which a unit pair never reaches."""
    hit = False
    for i in range(q.shape[0]):
        if q[i] <= lower[i]:
            q[i] = lower[i]
            hit = True
        elif q[i] >= upper[i]:
            q[i] = upper[i]
            hit = True
    return hit


@njit(cache=True, nogil=True, inline="always")  # (inlined: no call, no reference counts)
def on_a_limit(q, lower, upper):
    """Whether some entry of q is on (or beyond) its limit."""
    for k in range(q.shape[0]):
        if q[k] <= lower[k] or q[k] >= upper[k]:
            return True
    return False


@njit(cache=True, nogil=True, inline="always")  # (inlined: no call, no reference counts)
def pushed_out(q, dq, lower, upper, vq, vv, mask):
    """mask[v] = True for the joints on a limit that the step dq pushes outward (vq, vv: the q and v
    indices of the joints whose q is a plain coordinate); returns whether there is one."""
    any_ = False
    for k in range(vq.size):
        i, j = vq[k], vv[k]
        if (q[i] <= lower[i] and dq[j] < 0.0) or (q[i] >= upper[i] and dq[j] > 0.0):
            mask[j] = True
            any_ = True
    return any_


@njit(cache=True, nogil=True, error_model="numpy")
def position_residual(T, p_target, J_lwa, r, Jr):
    """Position residual F = p - p* (3, m) into r and its Jacobian dF/dq = J_lwa[:3] into Jr (3 x nv)."""
    for a in range(3):
        r[a] = T[a, 3] - p_target[a]  # F = p - p*
        for j in range(Jr.shape[1]):
            Jr[a, j] = J_lwa[a, j]  # dp/dq


@njit(cache=True, nogil=True, error_model="numpy")
def matrix_residual(T, T_target, J_lwa, r, Jr):
    """Matrix residual F = the upper 3x4 of T - T*, row by row (12), into r; dF/dq (12 x nv) into Jr.

    With [v_j; w_j] the columns of J_lwa: dR/dq_j = [w_j]x R, so dR[a, c]/dq_j = (w_j x R[:, c])[a];
    dp/dq_j = v_j.
    """
    for a in range(3):
        for c in range(4):
            r[4 * a + c] = T[a, c] - T_target[a, c]  # F = T - T*
    for j in range(Jr.shape[1]):
        wx, wy, wz = J_lwa[3, j], J_lwa[4, j], J_lwa[5, j]
        for c in range(3):
            Rx, Ry, Rz = T[0, c], T[1, c], T[2, c]
            Jr[c, j] = wy * Rz - wz * Ry  # (w_j x R[:, c])[0] -> row 4*0 + c
            Jr[4 + c, j] = wz * Rx - wx * Rz  # [1] -> row 4*1 + c
            Jr[8 + c, j] = wx * Ry - wy * Rx  # [2] -> row 4*2 + c
        Jr[3, j], Jr[7, j], Jr[11, j] = J_lwa[0, j], J_lwa[1, j], J_lwa[2, j]  # dp/dq_j = v_j


@njit(cache=True, nogil=True, error_model="numpy")
def position_second_order(r, H_lwa, S):
    """S = sum_i F_i d2p_i/dq2 (nv x nv) for the position residual F = r (H_lwa's rows 0-2 are d2p/dq2)."""
    nv = S.shape[0]
    for j in range(nv):
        for k in range(nv):
            S[j, k] = r[0] * H_lwa[0, j, k] + r[1] * H_lwa[1, j, k] + r[2] * H_lwa[2, j, k]


@njit(cache=True, nogil=True, error_model="numpy")
def matrix_second_order(r, T, J_lwa, H_lwa, S):
    """S = sum_i F_i d2F_i/dq2 (nv x nv) for the matrix residual F = r (12), symmetrised, as
    kinik.residuals.MatrixResidual.second_order.

    With E = F as 3x4, G = E_R R^T (so <E_R, X R> = <G, X>), g = (G21 - G12, G02 - G20, G10 - G01)
    (<G, [a]x> = g . a) and W the angular rows of J_lwa:
    S = sum_l g_l H_w,l + W^T G^T W - tr(G) W^T W + sum_a E[a, 3] H_v,a, then (S + S^T) / 2
    (d2R/dq_j dq_k = [dw_j/dq_k]x R + [w_j]x [w_k]x R and [a]x [b]x = b a^T - (a . b) I).
    """
    nv = S.shape[0]
    G = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            G[a, b] = r[4 * a] * T[b, 0] + r[4 * a + 1] * T[b, 1] + r[4 * a + 2] * T[b, 2]  # G = E_R R^T
    g0, g1, g2 = G[2, 1] - G[1, 2], G[0, 2] - G[2, 0], G[1, 0] - G[0, 1]
    trG = G[0, 0] + G[1, 1] + G[2, 2]
    e0, e1, e2 = r[3], r[7], r[11]  # the position error E[:, 3]
    for j in range(nv):
        w0, w1, w2 = J_lwa[3, j], J_lwa[4, j], J_lwa[5, j]
        # u = G w_j (so (W^T G^T W)[j, k] = (G w_j) . w_k)
        u0 = G[0, 0] * w0 + G[0, 1] * w1 + G[0, 2] * w2
        u1 = G[1, 0] * w0 + G[1, 1] * w1 + G[1, 2] * w2
        u2 = G[2, 0] * w0 + G[2, 1] * w1 + G[2, 2] * w2
        for k in range(nv):
            x0, x1, x2 = J_lwa[3, k], J_lwa[4, k], J_lwa[5, k]
            s = g0 * H_lwa[3, j, k] + g1 * H_lwa[4, j, k] + g2 * H_lwa[5, j, k]  # <E_R, [dw_j/dq_k]x R>
            s += u0 * x0 + u1 * x1 + u2 * x2 - trG * (w0 * x0 + w1 * x1 + w2 * x2)  # <E_R, [w_j]x [w_k]x R>
            s += e0 * H_lwa[0, j, k] + e1 * H_lwa[1, j, k] + e2 * H_lwa[2, j, k]  # e_p . d2p/dq_j dq_k
            S[j, k] = s
    for j in range(nv):  # S <- (S + S^T) / 2
        for k in range(j + 1, nv):
            m = 0.5 * (S[j, k] + S[k, j])
            S[j, k] = m
            S[k, j] = m
