"""Forward kinematics, the frame Jacobian and the kinematic Hessian of a serial chain, compiled.

The arm is a `records.Arm` (conventions in `kinik.kernel`). There is one FK and one Jacobian:

    forward(arm, q, cs, zo, T)          T = the frame's pose at q; zo[i] = (z_i, o_i) of the i-th joint on
                                        the path: its axis and origin in the world, all the Jacobian needs
    jacobian(arm, T, zo, local, J)      J = [v; w] (6 x nv): revolute [z x (p - o); z], prismatic [z; 0]
                                        (world axes); local: both halves rotated into the frame, R^T v, R^T w
    hessian(arm, T, J_lwa, local, H)    H[:, j, k] = d(column j of J)/dq_k, from J_lwa alone

Everything writes into the arrays it is given and agrees with Pinocchio to 1e-12
(tests/test_kernel_kinematics.py). Units: m and rad.
"""

from __future__ import annotations

import math

from .jit import kernel_jit


__all__ = ["REVOLUTE", "PRISMATIC", "CONTINUOUS", "forward", "joint_poses", "jacobian", "hessian", "integrate",
           "project", "on_a_limit", "pushed_out"]

#: values of ``Arm.kind``
REVOLUTE, PRISMATIC, CONTINUOUS = 0, 1, 2

_WORLD = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # the world's pose, a 3x4 12-tuple


@kernel_jit(nogil=True)
def _joint_frame(P, placement, k):
    """A = P X_k as a 12-tuple (3x4, row-major): joint k's frame at q = 0 from its parent's pose P.
    (Poses are kept in scalars, not arrays: the chain product then stays in registers.)"""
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


@kernel_jit(nogil=True)
def _rotated(A, ax, ay, az, c, s):
    """A [R, 0]: the pose A turned about its unit axis a by the angle of cosine c, sine s;
    Rodrigues: R = c I + s [a]x + (1 - c) a a^T."""
    a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23 = A
    d = 1.0 - c
    r00, r01, r02 = c + d * ax * ax, d * ax * ay - s * az, d * ax * az + s * ay
    r10, r11, r12 = d * ay * ax + s * az, c + d * ay * ay, d * ay * az - s * ax
    r20, r21, r22 = d * az * ax - s * ay, d * az * ay + s * ax, c + d * az * az
    return (a00 * r00 + a01 * r10 + a02 * r20, a00 * r01 + a01 * r11 + a02 * r21, a00 * r02 + a01 * r12 + a02 * r22, a03,
            a10 * r00 + a11 * r10 + a12 * r20, a10 * r01 + a11 * r11 + a12 * r21, a10 * r02 + a11 * r12 + a12 * r22, a13,
            a20 * r00 + a21 * r10 + a22 * r20, a20 * r01 + a21 * r11 + a22 * r21, a20 * r02 + a21 * r12 + a22 * r22, a23)


@kernel_jit(nogil=True, error_model="numpy", inline="always")
def forward(arm, q, cs, zo, T):
    """T (4x4) = the frame's pose at q: T = prod_k placement_k M_k(q) tool over the joints on the path.

    M_k is a rotation about axis a by t (revolute: t = q[iq]; continuous: (cos t, sin t) = q[iq], q[iq + 1]
    as given) or a translation a x (prismatic, x = q[iq], m). zo[i] = (z, o) of the i-th joint on the path
    (its axis R a and origin in the world); cs (n_path x 2): scratch for the sines and cosines, taken before
    the product (a call inside that loop makes the compiler spill the running pose)."""
    # (each field read once: a record's field read inside a loop would count a reference at every turn)
    path, kind, iq, axis, placement, tool = arm.path, arm.kind, arm.iq, arm.axis, arm.placement, arm.tool
    n = path.shape[0]
    for i in range(n):
        k = path[i]
        j = iq[k]
        if kind[k] == CONTINUOUS:
            cs[i, 0], cs[i, 1] = q[j], q[j + 1]
        elif kind[k] != PRISMATIC:
            cs[i, 0], cs[i, 1] = math.cos(q[j]), math.sin(q[j])
    P = _WORLD
    for i in range(n):
        k = path[i]
        A = _joint_frame(P, placement, k)
        a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23 = A
        ax, ay, az = axis[k, 0], axis[k, 1], axis[k, 2]
        zx = a00 * ax + a01 * ay + a02 * az  # z = R_A a (the joint's own motion keeps its axis and origin)
        zy = a10 * ax + a11 * ay + a12 * az
        zz = a20 * ax + a21 * ay + a22 * az
        zo[i, 0], zo[i, 1], zo[i, 2], zo[i, 3], zo[i, 4], zo[i, 5] = zx, zy, zz, a03, a13, a23
        if kind[k] == PRISMATIC:  # P = A [I, a x]
            x = q[iq[k]]
            P = (a00, a01, a02, a03 + zx * x, a10, a11, a12, a13 + zy * x, a20, a21, a22, a23 + zz * x)
        else:  # P = A [R, 0]
            P = _rotated(A, ax, ay, az, cs[i, 0], cs[i, 1])
    p00, p01, p02, p03, p10, p11, p12, p13, p20, p21, p22, p23 = P
    for c in range(4):  # T = P tool
        t0, t1, t2 = tool[0, c], tool[1, c], tool[2, c]
        T[0, c] = p00 * t0 + p01 * t1 + p02 * t2
        T[1, c] = p10 * t0 + p11 * t1 + p12 * t2
        T[2, c] = p20 * t0 + p21 * t1 + p22 * t2
        T[3, c] = 0.0
    T[0, 3] += p03
    T[1, 3] += p13
    T[2, 3] += p23
    T[3, 3] = 1.0


@kernel_jit(nogil=True, error_model="numpy")
def joint_poses(arm, q, poses):
    """poses[i] (3x4, row-major [R | o]) = the pose of the i-th joint on the path at q, in the world: the
    product `forward` takes, kept after each joint (where the links' collision geometry hangs)."""
    path, kind, iq, axis, placement = arm.path, arm.kind, arm.iq, arm.axis, arm.placement
    P = _WORLD
    for i in range(path.shape[0]):
        k = path[i]
        A = _joint_frame(P, placement, k)
        if kind[k] == PRISMATIC:  # P = A [I, a x]
            a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23 = A
            x = q[iq[k]]
            zx = a00 * axis[k, 0] + a01 * axis[k, 1] + a02 * axis[k, 2]
            zy = a10 * axis[k, 0] + a11 * axis[k, 1] + a12 * axis[k, 2]
            zz = a20 * axis[k, 0] + a21 * axis[k, 1] + a22 * axis[k, 2]
            P = (a00, a01, a02, a03 + zx * x, a10, a11, a12, a13 + zy * x, a20, a21, a22, a23 + zz * x)
        else:  # P = A [R, 0]
            c, s = (q[iq[k]], q[iq[k] + 1]) if kind[k] == CONTINUOUS else (math.cos(q[iq[k]]), math.sin(q[iq[k]]))
            P = _rotated(A, axis[k, 0], axis[k, 1], axis[k, 2], c, s)
        for r in range(3):
            for c4 in range(4):
                poses[i, r, c4] = P[4 * r + c4]


@kernel_jit(nogil=True, error_model="numpy", inline="always")
def jacobian(arm, T, zo, local, J):
    """The frame Jacobian J (6 x nv, rows [v; w]) at the q of the last `forward` (T, zo).

    LOCAL_WORLD_ALIGNED: a revolute or continuous column is [z x (p - o); z], a prismatic one [z; 0];
    local: R^T v, R^T w. Columns of joints off the path are zero."""
    for a in range(6):
        for b in range(J.shape[1]):
            J[a, b] = 0.0
    px, py, pz = T[0, 3], T[1, 3], T[2, 3]
    path, kind, iv = arm.path, arm.kind, arm.iv
    for i in range(path.shape[0]):
        k = path[i]
        zx, zy, zz = zo[i, 0], zo[i, 1], zo[i, 2]
        if kind[k] == PRISMATIC:
            vx, vy, vz = zx, zy, zz
            wx, wy, wz = 0.0, 0.0, 0.0
        else:
            dx, dy, dz = px - zo[i, 3], py - zo[i, 4], pz - zo[i, 5]  # p - o
            vx, vy, vz = zy * dz - zz * dy, zz * dx - zx * dz, zx * dy - zy * dx  # z x (p - o)
            wx, wy, wz = zx, zy, zz
        col = iv[k]
        if local:
            for r in range(3):
                J[r, col] = T[0, r] * vx + T[1, r] * vy + T[2, r] * vz
                J[3 + r, col] = T[0, r] * wx + T[1, r] * wy + T[2, r] * wz
        else:
            J[0, col], J[1, col], J[2, col] = vx, vy, vz
            J[3, col], J[4, col], J[5, col] = wx, wy, wz


@kernel_jit(nogil=True, error_model="numpy")
def hessian(arm, T, J_lwa, local, H):
    """The kinematic Hessian H (6 x nv x nv), H[:, j, k] = d(column j of J)/dq_k, from J_lwa = [v; w] alone.

    LOCAL_WORLD_ALIGNED: a joint k upstream of j turns the part of the chain carrying column j, so
    H[:, j, k] = [w_k x v_j; w_k x w_j]; for k = j or downstream only the frame's origin moves:
    H[:, j, k] = [w_j x v_k; 0]. LOCAL: dR/dq_k = [w_k]x R gives
    H_local[:, j, k] = R^T (H_lwa[:, j, k] - [w_k x v_j; w_k x w_j]). Prismatic joints have w = 0."""
    nv = H.shape[1]
    for a in range(6):
        for b in range(nv):
            for c in range(nv):
                H[a, b, c] = 0.0
    path, iv = arm.path, arm.iv
    n = path.shape[0]
    for i in range(n):
        cj = iv[path[i]]
        vjx, vjy, vjz = J_lwa[0, cj], J_lwa[1, cj], J_lwa[2, cj]
        wjx, wjy, wjz = J_lwa[3, cj], J_lwa[4, cj], J_lwa[5, cj]
        for m in range(n):
            ck = iv[path[m]]
            vkx, vky, vkz = J_lwa[0, ck], J_lwa[1, ck], J_lwa[2, ck]
            wkx, wky, wkz = J_lwa[3, ck], J_lwa[4, ck], J_lwa[5, ck]
            ux, uy, uz = wky * vjz - wkz * vjy, wkz * vjx - wkx * vjz, wkx * vjy - wky * vjx  # w_k x v_j
            sx, sy, sz = wky * wjz - wkz * wjy, wkz * wjx - wkx * wjz, wkx * wjy - wky * wjx  # w_k x w_j
            if m < i:  # k upstream of j (zero in LOCAL)
                if local:
                    continue
                hvx, hvy, hvz = ux, uy, uz
                hwx, hwy, hwz = sx, sy, sz
            else:  # k = j or downstream: [w_j x v_k; 0]
                hvx = wjy * vkz - wjz * vky
                hvy = wjz * vkx - wjx * vkz
                hvz = wjx * vky - wjy * vkx
                hwx, hwy, hwz = 0.0, 0.0, 0.0
                if local:
                    hvx, hvy, hvz = hvx - ux, hvy - uy, hvz - uz
                    hwx, hwy, hwz = -sx, -sy, -sz
            if local:
                for r in range(3):
                    H[r, cj, ck] = T[0, r] * hvx + T[1, r] * hvy + T[2, r] * hvz
                    H[3 + r, cj, ck] = T[0, r] * hwx + T[1, r] * hwy + T[2, r] * hwz
            else:
                H[0, cj, ck], H[1, cj, ck], H[2, cj, ck] = hvx, hvy, hvz
                H[3, cj, ck], H[4, cj, ck], H[5, cj, ck] = hwx, hwy, hwz


@kernel_jit(nogil=True, error_model="numpy", inline="always")
def integrate(arm, q, dq, out):
    """out = pinocchio.integrate(model, q, dq) (out may be q): revolute and prismatic q + dq (rad, m);
    continuous (c, s) turned by dq then scaled by (3 - |.|^2) / 2, as Pinocchio does."""
    kind, iq, iv = arm.kind, arm.iq, arm.iv
    for k in range(kind.shape[0]):
        i, v = iq[k], iv[k]
        if kind[k] == CONTINUOUS:
            c, s = q[i], q[i + 1]
            cd, sd = math.cos(dq[v]), math.sin(dq[v])
            c2, s2 = c * cd - s * sd, s * cd + c * sd
            scale = 0.5 * (3.0 - (c2 * c2 + s2 * s2))  # one Newton step towards a unit pair
            out[i], out[i + 1] = c2 * scale, s2 * scale
        else:
            out[i] = q[i] + dq[v]


@kernel_jit(nogil=True, error_model="numpy", inline="always")
def project(arm, q):
    """Clip q in place to [lower, upper]; True if some entry is on or beyond a limit. (A continuous joint's
    (cos, sin) entries have limits +-1.01 or +-inf, which a unit pair never reaches.)"""
    hit = False
    lower, upper = arm.lower, arm.upper
    for i in range(q.shape[0]):
        if q[i] <= lower[i]:
            q[i] = lower[i]
            hit = True
        elif q[i] >= upper[i]:
            q[i] = upper[i]
            hit = True
    return hit


@kernel_jit(nogil=True, inline="always")
def on_a_limit(arm, q):
    """Whether some entry of q is on (or beyond) its limit."""
    lower, upper = arm.lower, arm.upper
    for k in range(q.shape[0]):
        if q[k] <= lower[k] or q[k] >= upper[k]:
            return True
    return False


@kernel_jit(nogil=True, inline="always")
def pushed_out(arm, q, dq, mask):
    """mask[v] = True for the joints on a limit that the step dq pushes outward (the joints whose q is a
    plain coordinate: arm.vq, arm.vv); returns whether there is one."""
    found = False
    vq, vv, lower, upper = arm.vq, arm.vv, arm.lower, arm.upper
    for t in range(vq.size):
        i, j = vq[t], vv[t]
        if (q[i] <= lower[i] and dq[j] < 0.0) or (q[i] >= upper[i] and dq[j] > 0.0):
            mask[j] = True
            found = True
    return found
