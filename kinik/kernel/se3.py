"""SE(3) for the pose residual, compiled: A^-1 B, log3, log6, Jlog6, and the derivative of Jlog6.

log3 / log6 / Jlog6 follow Pinocchio 4.1's ``spatial/log.hxx`` branch by branch (same
thresholds, same series, same order of operations, down to Eigen's order of summation in a
trace, which matters near a half turn): log3 and log6 give Pinocchio's numbers bit for bit
(checked on 7000 poses), Jlog6 to ~1 ulp. The twist order is Pinocchio's: [v; w] (m, rad).

The derivative of Jlog6 (which Pinocchio lacks) is analytic. Jlog6 depends on the pose
through w = log3(R) and p only:

    Jlog6 = [[A, C A], [0, A]],  A = Jlog3 = b w w^T + (1 - s b) I + [w/2]x,
    C = v3 w^T + b w p^T + (w.p) b I + [p/2]x,  v3 = c (w.p) w - (s c + 2 b) p,

with s = theta^2 = |w|^2, b(s) = (1 - (theta/2) cot(theta/2)) / theta^2 and c = 2 b'(s).
Along M exp(t xi) (xi = [xi_v; xi_w]): dw/dt = A xi_w and dp/dt = R xi_v, and the chain
rule through b, b', b'' gives d Jlog6 / dt exactly (`jlog6_derivative`). b and its two
derivatives come from their Taylor series in s below s = 0.5 and the closed forms above,
both good to ~1e-14 (no finite differences anywhere).

Small matrices live in tuples of 9 (row-major 3x3) and 3 so that the hot functions
(`log6`, `jlog6`, `pose_residual`) allocate nothing.
"""

from __future__ import annotations

import math

import numpy as np
from .jit import kernel_jit
from .rules import EPS

__all__ = ["HALF_TURN_TOL", "act_inv", "jlog6", "jlog6_derivative", "log3", "log6", "log6_act_inv", "pose_residual",
           "pose_second_order"]

_PREC2 = EPS ** (1.0 / 3.0)  # Pinocchio's TaylorSeriesExpansion<double>::precision<2>() = eps^(1/3)
_PREC3 = EPS ** (1.0 / 4.0)  # ... precision<3>() = eps^(1/4)
#: within this angle (rad) of a half turn the derivative of Jlog6 is not used (log6 is not smooth there)
HALF_TURN_TOL = 1e-6
_B_SERIES_MAX = 0.5  # b(s), b'(s), b''(s) from the series below this s = theta^2 (rad^2), closed forms above

# b(s) = sum_n |B_2n+2| / (2n+2)! s^n (B_k Bernoulli numbers): (1 - x cot x) / (4 x^2), x^2 = s / 4
_B0, _B1, _B2, _B3, _B4 = 1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160
_B5, _B6, _B7, _B8 = 691 / 1307674368000, 1 / 74724249600, 3617 / 10670622842880000, 43867 / 5109094217170944000


# ------------------------------------------------------------------ 3x3 tuples (row-major) and 3-vectors

@kernel_jit(nogil=True, error_model="numpy")
def _rot(M):
    """The 3x3 block of a 4x4 array as a 9-tuple, row-major."""
    return (M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], M[2, 0], M[2, 1], M[2, 2])


@kernel_jit(nogil=True, error_model="numpy")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@kernel_jit(nogil=True, error_model="numpy")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel_jit(nogil=True, error_model="numpy")
def _scale(k, a):
    return (k * a[0], k * a[1], k * a[2])


@kernel_jit(nogil=True, error_model="numpy")
def _outer(a, b):
    """a b^T"""
    return (a[0] * b[0], a[0] * b[1], a[0] * b[2],
            a[1] * b[0], a[1] * b[1], a[1] * b[2],
            a[2] * b[0], a[2] * b[1], a[2] * b[2])


@kernel_jit(nogil=True, error_model="numpy")
def _diag_skew(d, k):
    """d I + [k]x"""
    return (d, -k[2], k[1],
            k[2], d, -k[0],
            -k[1], k[0], d)


@kernel_jit(nogil=True, error_model="numpy")
def _add(X, Y):
    return (X[0] + Y[0], X[1] + Y[1], X[2] + Y[2], X[3] + Y[3], X[4] + Y[4], X[5] + Y[5],
            X[6] + Y[6], X[7] + Y[7], X[8] + Y[8])


@kernel_jit(nogil=True, error_model="numpy")
def _mm(X, Y):
    """X Y (3x3)"""
    return (X[0] * Y[0] + X[1] * Y[3] + X[2] * Y[6], X[0] * Y[1] + X[1] * Y[4] + X[2] * Y[7],
            X[0] * Y[2] + X[1] * Y[5] + X[2] * Y[8],
            X[3] * Y[0] + X[4] * Y[3] + X[5] * Y[6], X[3] * Y[1] + X[4] * Y[4] + X[5] * Y[7],
            X[3] * Y[2] + X[4] * Y[5] + X[5] * Y[8],
            X[6] * Y[0] + X[7] * Y[3] + X[8] * Y[6], X[6] * Y[1] + X[7] * Y[4] + X[8] * Y[7],
            X[6] * Y[2] + X[7] * Y[5] + X[8] * Y[8])


@kernel_jit(nogil=True, error_model="numpy")
def _mv(X, a):
    """X a"""
    return (X[0] * a[0] + X[1] * a[1] + X[2] * a[2],
            X[3] * a[0] + X[4] * a[1] + X[5] * a[2],
            X[6] * a[0] + X[7] * a[1] + X[8] * a[2])


@kernel_jit(nogil=True, error_model="numpy")
def _mtv(X, a):
    """X^T a"""
    return (X[0] * a[0] + X[3] * a[1] + X[6] * a[2],
            X[1] * a[0] + X[4] * a[1] + X[7] * a[2],
            X[2] * a[0] + X[5] * a[1] + X[8] * a[2])


@kernel_jit(nogil=True, error_model="numpy")
def _put(out, r0, c0, X):
    """out[r0:r0+3, c0:c0+3] = X"""
    for i in range(3):
        for j in range(3):
            out[r0 + i, c0 + j] = X[3 * i + j]


@kernel_jit(nogil=True, error_model="numpy")
def _unskew(R):
    """vee((R - R^T) / 2) = sin(theta) axis"""
    return (0.5 * (R[7] - R[5]), 0.5 * (R[2] - R[6]), 0.5 * (R[3] - R[1]))


# ------------------------------------------------------------------ rigid transforms

@kernel_jit(nogil=True, error_model="numpy")
def _act_inv_rp(A, B):
    """(R, p) of A^-1 B = (Ra^T Rb, Ra^T (pb - pa)), as a 9-tuple and a 3-tuple."""
    R = _mm((A[0, 0], A[1, 0], A[2, 0], A[0, 1], A[1, 1], A[2, 1], A[0, 2], A[1, 2], A[2, 2]), _rot(B))
    d = (B[0, 3] - A[0, 3], B[1, 3] - A[1, 3], B[2, 3] - A[2, 3])
    p = (A[0, 0] * d[0] + A[1, 0] * d[1] + A[2, 0] * d[2],
         A[0, 1] * d[0] + A[1, 1] * d[1] + A[2, 1] * d[2],
         A[0, 2] * d[0] + A[1, 2] * d[1] + A[2, 2] * d[2])
    return R, p


@kernel_jit(nogil=True, error_model="numpy")
def act_inv(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = A^-1 B for 4x4 rigid transforms: [Ra^T Rb, Ra^T (pb - pa); 0 0 0 1] (no general inverse)."""
    R, p = _act_inv_rp(A, B)
    _put(out, int(0), int(0), R)
    for i in range(3):
        out[i, 3] = p[i]
        out[3, i] = 0.0
    out[3, 3] = 1.0


# ------------------------------------------------------------------ log3

@kernel_jit(nogil=True, error_model="numpy")
def _renormalized(R):
    """Pinocchio's renormalize_rotation_matrix: c0 = R e0 / |R e0|, c1 = R e1 / |R e1|, c2 = c0 x c1, c0 = c1 x c2."""
    n0 = math.sqrt(R[0] * R[0] + R[3] * R[3] + R[6] * R[6])
    n1 = math.sqrt(R[1] * R[1] + R[4] * R[4] + R[7] * R[7])
    c0 = (R[0] / n0, R[3] / n0, R[6] / n0)
    c1 = (R[1] / n1, R[4] / n1, R[7] / n1)
    c2 = _cross(c0, c1)
    c0 = _cross(c1, c2)
    return (c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2])


@kernel_jit(nogil=True, error_model="numpy")
def _theta_axis_entry(R, i0, k, s, inv):
    """Entry k of Pinocchio's sin(theta/2) axis (compute_theta_axis): s/2 at i0, (R_k,i0 + R_i0,k) / (2 s) elsewhere.

    With R = cos(theta) I + sin(theta) [a]x + (1 - cos(theta)) a a^T: R_k,i0 + R_i0,k = 4 sin^2(theta/2) a_k a_i0
    and s = 2 sin(theta/2) a_i0, so each entry is sin(theta/2) a_k.
    """
    if k == i0:
        return s / 2.0
    return inv * (R[3 * k + i0] + R[3 * i0 + k])


@kernel_jit(nogil=True, error_model="numpy")
def _log3(R):
    """(w, theta, sin(theta)): w = log3 of a 9-tuple rotation = theta axis (rad), theta in [0, pi],
    Pinocchio's log3_impl (the sine handed on: log6 and Jlog6 use it).

    theta is Pinocchio's, from the trace: below ~2e-3 rad its absolute error is up to ~eps / theta (no
    digits left below ~1e-8 rad; |w| is the accurate angle there). At those angles it enters only
    Pinocchio's series terms in theta^2 and, between 1.2e-4 and 2.4e-3 rad, its Jlog6 closed forms.
    """
    Rn = _renormalized(R)
    tr = Rn[0] + (Rn[4] + Rn[8])  # (Eigen's order for trace(): the last two first; it matters near pi)
    cos_value = (tr - 1.0) / 2.0  # cos(theta)
    if cos_value >= -1.0 + _PREC2:
        # nominal: w = theta / sin(theta) * vee((R - R^T) / 2)
        if tr <= 3.0 - _PREC2:
            theta = math.acos(cos_value)
        else:
            theta = math.sqrt(2.0 * (1.0 - cos_value) + EPS * EPS)  # acos(c) ~ sqrt(2 (1 - c)) near c = 1
        a = _unskew(Rn)
        st = math.sin(theta)
        if theta >= _PREC2:
            t = theta / st
        else:
            n2 = _dot(a, a)  # sin(theta)^2
            t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0  # theta / sin(theta) = asin(x)/x, x^2 = n2
        return (t * a[0], t * a[1], t * a[2]), theta, st
    # near a half turn: the axis from R + R^T along the largest diagonal entry i0 (compute_theta_axis)
    v0, v1, v2 = 2.0 * Rn[0] - tr + 1.0, 2.0 * Rn[4] - tr + 1.0, 2.0 * Rn[8] - tr + 1.0  # 4 sin^2(theta/2) a_i^2
    if v0 >= v1:
        i0 = 0 if v0 >= v2 else 2
    else:
        i0 = 1 if v1 >= v2 else 2
    val = v0 if i0 == 0 else (v1 if i0 == 1 else v2)
    i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
    sign = 1.0 if Rn[3 * i2 + i1] >= Rn[3 * i1 + i2] else -1.0
    s = math.sqrt(val + EPS + EPS * EPS) * sign  # 2 sin(theta/2) a_i0 (never 0; its sign makes cos(theta/2) >= 0)
    inv = 1.0 / (2.0 * s)
    x = (_theta_axis_entry(Rn, i0, int(0), s, inv), _theta_axis_entry(Rn, i0, int(1), s, inv),
         _theta_axis_entry(Rn, i0, int(2), s, inv))  # sin(theta/2) a
    c = inv * (Rn[3 * i2 + i1] - Rn[3 * i1 + i2])  # (R_i2,i1 - R_i1,i2) / (2 s) = cos(theta/2)
    nx = math.sqrt(_dot(x, x))
    theta = 2.0 * math.atan2(nx, c)  # theta = 2 atan2(sin(theta/2), cos(theta/2))
    return (theta * (x[0] / nx), theta * (x[1] / nx), theta * (x[2] / nx)), theta, math.sin(theta)


@kernel_jit(nogil=True, error_model="numpy")
def log3(R: np.ndarray, out3: np.ndarray) -> None:
    """out3 = log3(R) = theta axis (rad), theta in [0, pi], as `pinocchio.log3`."""
    w, _, _ = _log3((R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2]))
    out3[0], out3[1], out3[2] = w[0], w[1], w[2]


# ------------------------------------------------------------------ log6 and Jlog6 (Pinocchio's formulas)

@kernel_jit(nogil=True, error_model="numpy")
def _log6_v(R, p, w, theta, st, ct):
    """The linear part of log6: v = alpha p - 1/2 w x p + beta (w.p) w, Pinocchio's log6_impl.

    alpha = theta sin / (2 (1 - cos)) = (theta/2) cot(theta/2), beta = 1/theta^2 - sin / (2 theta (1 - cos));
    for trace R >= 3 - eps^(1/3) their series in t2 = |vee((R - R^T)/2)|^2 (= sin^2 theta, Pinocchio's choice).
    st, ct = sin(theta), cos(theta).
    """
    tr = R[0] + (R[4] + R[8])
    if tr >= 3.0 - _PREC2:
        a = _unskew(R)
        t2 = _dot(a, a)
        alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
        beta = 1.0 / 12.0 + t2 / 720.0
    else:
        alpha = theta * st / (2.0 * (1.0 - ct))
        beta = 1.0 / (theta * theta) - st / (2.0 * theta * (1.0 - ct))
    wxp = _cross(w, p)
    k = beta * _dot(w, p)
    return (alpha * p[0] - 0.5 * wxp[0] + k * w[0], alpha * p[1] - 0.5 * wxp[1] + k * w[1],
            alpha * p[2] - 0.5 * wxp[2] + k * w[2])


@kernel_jit(nogil=True, error_model="numpy")
def log6(M: np.ndarray, out6: np.ndarray) -> None:
    """out6 = log6(M) = [v; w] (m, rad), as `pinocchio.log6(pinocchio.SE3(M)).vector`."""
    _log6_rp(_rot(M), (M[0, 3], M[1, 3], M[2, 3]), out6)


@kernel_jit(nogil=True, error_model="numpy")
def log6_act_inv(A: np.ndarray, B: np.ndarray, out6: np.ndarray) -> None:
    """out6 = log6(A^-1 B) (m, rad), as `log6` of `act_inv(A, B)`, bit for bit, without the 4x4 in between."""
    R, p = _act_inv_rp(A, B)
    _log6_rp(R, p, out6)


@kernel_jit(nogil=True, error_model="numpy", inline="always")  # (inlined: no call, no reference counts)
def _log6_rp(R, p, out6):
    """out6 = log6 of the transform (R, p) (9- and 3-tuples): [v; w] (m, rad)."""
    w, theta, st = _log3(R)
    v = _log6_v(R, p, w, theta, st, math.cos(theta))
    for i in range(3):
        out6[i] = v[i]
        out6[3 + i] = w[i]


@kernel_jit(nogil=True, error_model="numpy")
def _jlog3(theta, st, ct, w):
    """Jlog3 = alpha w w^T + diag I + [w/2]x, Pinocchio's Jlog3_impl (9-tuple):
    alpha = 1/theta^2 - sin / (2 theta (1 - cos)), diag = (theta/2) sin / (1 - cos); series below eps^(1/4).
    st, ct = sin(theta), cos(theta)."""
    if theta < _PREC3:
        alpha = 1.0 / 12.0 + theta * theta / 720.0
        diag = 0.5 * (2.0 - theta * theta / 6.0)
    else:
        st_1mct = st / (1.0 - ct)  # cot(theta/2)
        alpha = 1.0 / (theta * theta) - st_1mct / (2.0 * theta)
        diag = 0.5 * (theta * st_1mct)
    return _add(_outer(_scale(alpha, w), w), _diag_skew(diag, _scale(0.5, w)))


@kernel_jit(nogil=True, error_model="numpy")
def _jlog6_B(theta, st, ct, w, p, A):
    """The upper-right block of Jlog6, B = C A, Pinocchio's Jlog6_impl (9-tuple):
    C = v3 w^T + beta w p^T + beta (w.p) I + [p/2]x, v3 = beta' (w.p) w - (theta^2 beta' + 2 beta) p,
    beta as in log6, beta' = (d beta / d theta) / theta; series below eps^(1/4)."""
    t2 = theta * theta
    if theta < _PREC3:
        beta = 1.0 / 12.0 + t2 / 720.0
        beta_dot_over_theta = 1.0 / 360.0
    else:
        tinv = 1.0 / theta
        t2inv = tinv * tinv
        inv_2_2ct = 1.0 / (2.0 * (1.0 - ct))
        beta = t2inv - st * tinv * inv_2_2ct
        beta_dot_over_theta = -2.0 * t2inv * t2inv + (1.0 + st * tinv) * t2inv * inv_2_2ct
    wTp = _dot(w, p)
    k1, k2 = beta_dot_over_theta * wTp, t2 * beta_dot_over_theta + 2.0 * beta
    v3 = (k1 * w[0] - k2 * p[0], k1 * w[1] - k2 * p[1], k1 * w[2] - k2 * p[2])
    C = _add(_add(_outer(v3, w), _outer(_scale(beta, w), p)), _diag_skew(wTp * beta, _scale(0.5, p)))
    return _mm(C, A)


@kernel_jit(nogil=True, error_model="numpy")
def _put_jlog6(out, A, B):
    """out (6x6) = [[A, B], [0, A]]"""
    zero = int(0)
    three = int(3)
    _put(out, zero, zero, A)
    _put(out, zero, three, B)
    _put(out, three, zero, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    _put(out, three, three, A)


@kernel_jit(nogil=True, error_model="numpy")
def jlog6(M: np.ndarray, out6x6: np.ndarray) -> None:
    """out6x6 = Jlog6(M) = d log6(M exp(e)) / de at e = 0, as `pinocchio.Jlog6(pinocchio.SE3(M))` ([v; w] order)."""
    p = (M[0, 3], M[1, 3], M[2, 3])
    w, theta, st = _log3(_rot(M))
    ct = math.cos(theta)
    A = _jlog3(theta, st, ct, w)
    _put_jlog6(out6x6, A, _jlog6_B(theta, st, ct, w, p, A))


# ------------------------------------------------------------------ the pose residual

@kernel_jit(nogil=True, error_model="numpy", inline="always")
def pose_residual(T: np.ndarray, T_target: np.ndarray, J_local: np.ndarray, exact: bool, r: np.ndarray,
                  Jr: np.ndarray) -> None:
    """r = F = log6(M), M = T_target^-1 T (m, rad); Jr = Jlog6(M) J_local if exact else J_local (6 x nv).

    J_local is the frame Jacobian in LOCAL (6 x nv).
    """
    R, p = _act_inv_rp(T_target, T)  # M = T*^-1 T
    w, theta, st = _log3(R)
    ct = math.cos(theta)
    v = _log6_v(R, p, w, theta, st, ct)
    for i in range(3):
        r[i] = v[i]
        r[3 + i] = w[i]
    nv = J_local.shape[1]
    if not exact:
        for i in range(6):
            for j in range(nv):
                Jr[i, j] = J_local[i, j]  # Levenberg-Marquardt's J_lm = J_local (Jlog6 = I + O(|F|))
        return
    A = _jlog3(theta, st, ct, w)
    B = _jlog6_B(theta, st, ct, w, p, A)
    for j in range(nv):  # [Jr_v; Jr_w] = [[A, B], [0, A]] [J_v; J_w], column by column
        jv = (J_local[0, j], J_local[1, j], J_local[2, j])
        jw = (J_local[3, j], J_local[4, j], J_local[5, j])
        top, bottom, bjw = _mv(A, jv), _mv(A, jw), _mv(B, jw)
        for i in range(3):
            Jr[i, j] = top[i] + bjw[i]
            Jr[3 + i, j] = bottom[i]


# ------------------------------------------------------------------ the derivative of Jlog6

@kernel_jit(nogil=True, error_model="numpy")
def _b_and_derivatives(s):
    """b(s) = (1 - (theta/2) cot(theta/2)) / theta^2 and db/ds, d2b/ds2, s = theta^2 (rad^2).

    Below s = 0.5 the Bernoulli series (truncated at s^8: error < 1e-14); above, the closed forms
    b = 1/s - sin / (2 theta (1 - cos)), c = 2 b' = -2/s^2 + (1 + sin/theta) / (2 s (1 - cos)) (Pinocchio's
    beta_dot_over_theta) and b'' = (dc/dtheta) / (4 theta).
    """
    if s < _B_SERIES_MAX:
        b = _B0 + s * (_B1 + s * (_B2 + s * (_B3 + s * (_B4 + s * (_B5 + s * (_B6 + s * (_B7 + s * _B8)))))))
        b1 = _B1 + s * (2 * _B2 + s * (3 * _B3 + s * (4 * _B4 + s * (5 * _B5 + s * (6 * _B6 + s * (7 * _B7
                                                                                           + s * 8 * _B8))))))
        b2 = 2 * _B2 + s * (6 * _B3 + s * (12 * _B4 + s * (20 * _B5 + s * (30 * _B6 + s * (42 * _B7
                                                                                          + s * 56 * _B8)))))
        return b, b1, b2
    t = math.sqrt(s)
    st, ct = math.sin(t), math.cos(t)
    q = 1.0 / (1.0 - ct)
    b = 1.0 / s - 0.5 * st * q / t
    h = 0.5 * (1.0 / s + st / (s * t))  # c = -2/s^2 + q h
    dh = 0.5 * ((ct - 2.0) / (s * t) - 3.0 * st / (s * s))  # dh/dtheta
    c = -2.0 / (s * s) + q * h
    dc = 8.0 / (s * s * t) - st * q * q * h + q * dh  # dc/dtheta, with dq/dtheta = -sin q^2
    return b, 0.5 * c, dc / (4.0 * t)


@kernel_jit(nogil=True, error_model="numpy")
def _is_half_turn(R):
    """kinik.hyperdual's rule: cos(theta) < 0 and sin(theta) < HALF_TURN_TOL (theta within ~1e-6 rad of pi)."""
    c = min(max(0.5 * (R[0] + R[4] + R[8]) - 0.5, -1.0), 1.0)  # cos(theta) = (trace R - 1) / 2
    return c < 0.0 and math.sqrt(max(1.0 - c * c, 0.0)) < HALF_TURN_TOL


@kernel_jit(nogil=True, error_model="numpy")
def _jlog6_parts(p, w):
    """What the derivative of Jlog6 needs of the pose alone (w = log3(R), p): (s, b, b', b'', A, C, v3, y, k).

    A = b w w^T + d I + [w/2]x (d = 1 - s b), C = v3 w^T + b w p^T + y b I + [p/2]x,
    v3 = c y w - k p, with s = |w|^2, y = w.p, c = 2 b'(s), k = s c + 2 b (so Jlog6 = [[A, C A], [0, A]]).
    """
    s = _dot(w, w)
    b, b1, b2 = _b_and_derivatives(s)
    c, d = 2.0 * b1, 1.0 - s * b
    A = _add(_outer(_scale(b, w), w), _diag_skew(d, _scale(0.5, w)))
    y = _dot(w, p)
    k = s * c + 2.0 * b
    v3 = (c * y * w[0] - k * p[0], c * y * w[1] - k * p[1], c * y * w[2] - k * p[2])
    C = _add(_add(_outer(v3, w), _outer(_scale(b, w), p)), _diag_skew(y * b, _scale(0.5, p)))
    return s, b, b1, b2, A, C, v3, y, k


@kernel_jit(nogil=True, error_model="numpy")
def _jlog6_dot(R, p, w, parts, xi):
    """(dA, dB): the derivative of Jlog6 = [[A, B], [0, A]] along M exp(t xi) at t = 0 (module docstring).

    w = log3(R), parts = _jlog6_parts(p, w), xi = [xi_v; xi_w] a 6-sequence: product and chain rules
    on the formulas of _jlog6_parts.
    """
    s, b, b1, b2, A, C, v3, y, k = parts
    c = 2.0 * b1
    # the rates: dw = A xi_w (Jlog3), dp = R xi_v (M exp(t xi) moves p along R xi_v)
    dw = _mv(A, (xi[3], xi[4], xi[5]))
    dp = _mv(R, (xi[0], xi[1], xi[2]))
    ds = 2.0 * _dot(w, dw)
    db, dc = b1 * ds, 2.0 * b2 * ds
    dd = -(ds * b + s * db)
    dy = _dot(dw, p) + _dot(w, dp)
    dk = ds * c + s * dc + 2.0 * db
    # dA = db w w^T + b (dw w^T + w dw^T) + dd I + [dw/2]x
    dA = _add(_add(_outer(_scale(db, w), w), _outer(_scale(b, dw), w)),
              _add(_outer(_scale(b, w), dw), _diag_skew(dd, _scale(0.5, dw))))
    # dv3 = (dc y + c dy) w + c y dw - dk p - k dp
    e1, e2 = dc * y + c * dy, c * y
    dv3 = (e1 * w[0] + e2 * dw[0] - dk * p[0] - k * dp[0], e1 * w[1] + e2 * dw[1] - dk * p[1] - k * dp[1],
           e1 * w[2] + e2 * dw[2] - dk * p[2] - k * dp[2])
    # dC = dv3 w^T + v3 dw^T + (db w + b dw) p^T + b w dp^T + (dy b + y db) I + [dp/2]x
    bw_dot = (db * w[0] + b * dw[0], db * w[1] + b * dw[1], db * w[2] + b * dw[2])
    dC = _add(_add(_outer(dv3, w), _outer(v3, dw)),
              _add(_add(_outer(bw_dot, p), _outer(_scale(b, w), dp)), _diag_skew(dy * b + y * db, _scale(0.5, dp))))
    dB = _add(_mm(dC, A), _mm(C, dA))  # d(C A) = dC A + C dA
    return dA, dB


@kernel_jit(nogil=True, error_model="numpy")
def jlog6_derivative(M: np.ndarray, xi: np.ndarray, out6x6: np.ndarray) -> bool:
    """out6x6 = d/dt Jlog6(M exp6(t xi)) at t = 0, exact (xi a twist [v; w], m and rad).

    Returns False (out6x6 zeroed) within HALF_TURN_TOL rad of a half turn, where log6 is not smooth
    (kinik.hyperdual's rule), True otherwise.
    """
    R = _rot(M)
    if _is_half_turn(R):
        for i in range(6):
            for j in range(6):
                out6x6[i, j] = 0.0
        return False
    p = (M[0, 3], M[1, 3], M[2, 3])
    w, _, _ = _log3(R)
    dA, dB = _jlog6_dot(R, p, w, _jlog6_parts(p, w), xi)
    _put_jlog6(out6x6, dA, dB)
    return True


@kernel_jit(nogil=True, error_model="numpy")
def pose_second_order(M: np.ndarray, F: np.ndarray, J_local: np.ndarray, H_local: np.ndarray,
                      S: np.ndarray) -> bool:
    """S (nv x nv) = sym(sum_i F_i d2F_i/dq2) for F = log6(M), M = T*^-1 T(q): PoseResidual.second_order.

    S[:, k] = (dJ/dq_k)^T F with dJ/dq_k = D_k J_local + Jlog6(M) H_local[:, :, k], D_k the derivative of
    Jlog6 along the twist J_local[:, k]; then S = (S + S^T) / 2. J_local (6 x nv) and H_local
    (6 x nv x nv, H[:, :, k] = dJ/dq_k) in LOCAL. Within HALF_TURN_TOL rad of a half turn the D_k term
    is left out and False returned (True otherwise).
    """
    nv = J_local.shape[1]
    R = _rot(M)
    p = (M[0, 3], M[1, 3], M[2, 3])
    w, theta, st = _log3(R)
    ct = math.cos(theta)
    A = _jlog3(theta, st, ct, w)
    B = _jlog6_B(theta, st, ct, w, p, A)
    Fv, Fw = (F[0], F[1], F[2]), (F[3], F[4], F[5])
    gv, gw_B, gw_A = _mtv(A, Fv), _mtv(B, Fv), _mtv(A, Fw)
    g = (gv[0], gv[1], gv[2], gw_B[0] + gw_A[0], gw_B[1] + gw_A[1], gw_B[2] + gw_A[2])  # Jlog6^T F
    g0, g1, g2, g3, g4, g5 = g
    for j in range(nv):
        for k in range(nv):  # S[j, k] = sum_a (Jlog6^T F)_a H[a, j, k]
            S[j, k] = (g0 * H_local[0, j, k] + g1 * H_local[1, j, k] + g2 * H_local[2, j, k]
                       + g3 * H_local[3, j, k] + g4 * H_local[4, j, k] + g5 * H_local[5, j, k])
    smooth = not _is_half_turn(R)
    if smooth:
        parts = _jlog6_parts(p, w)  # (the pose's share of D_k, once for all k)
        for k in range(nv):
            dA, dB = _jlog6_dot(R, p, w, parts, J_local[:, k])
            uv, uw_B, uw_A = _mtv(dA, Fv), _mtv(dB, Fv), _mtv(dA, Fw)
            u0, u1, u2 = uv  # u = D_k^T F
            u3, u4, u5 = uw_B[0] + uw_A[0], uw_B[1] + uw_A[1], uw_B[2] + uw_A[2]
            for j in range(nv):  # S[:, k] += J_local^T u
                S[j, k] += (J_local[0, j] * u0 + J_local[1, j] * u1 + J_local[2, j] * u2
                            + J_local[3, j] * u3 + J_local[4, j] * u4 + J_local[5, j] * u5)
    for j in range(nv):
        for k in range(j + 1, nv):
            m = 0.5 * (S[j, k] + S[k, j])
            S[j, k] = m
            S[k, j] = m
    return smooth
