"""Exact second derivatives of log6 by hyper-dual numbers (Fike and Alonso, 2011).

Pinocchio gives log6 and its first derivative Jlog6, not the second. A
hyper-dual number x = x0 + x1 e1 + x2 e2 + x12 e1 e2 with e1^2 = e2^2 = 0 carries
them exactly: for a smooth f,

    f(x) = f(x0) + f'(x0) x1 e1 + f'(x0) x2 e2 + (f'(x0) x12 + f''(x0) x1 x2) e1 e2,

so the e1 e2 part of log6(M exp(e1 A) exp(e2 B)) is d2/ds dt log6(M exp(s A) exp(t B))
at 0 — no step size, no truncation: derivatives to machine precision, not finite
differences. Arrays here have a leading axis of 4: (x0, x1, x2, x12).

log6 is written with branches that keep every step well conditioned, so that the
derivatives keep their digits (the derivative of Jlog6 within 2e-15 of a 60-digit
reference from 0 up to the half-turn rule's 1e-6 rad from pi; 6e-14 just above 0.01 rad):

- omega = log3(R) from a = vee(R - R^T) / 2 = sin(theta) axis: omega = (asin(s) / s) a,
  s = |a|, from its series for theta < 0.01 rad; omega = (theta / s) a with
  theta = atan2(s, cos theta) up to pi/2; beyond, from the unit quaternion
  (cos(theta/2), sin(theta/2) axis) by Shepperd's method (no division by sin theta,
  which vanishes at the half turn);
- v = p - 1/2 omega x p + g(theta^2) omega x (omega x p), g = (1 - (theta/2) cot(theta/2)) / theta^2,
  from its series below theta^2 = 0.5.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .kernel.se3 import HALF_TURN_TOL

__all__ = ["log6", "jlog6_derivatives"]


def _bilinear(op, x, y):
    """The hyper-dual product rule for any bilinear op (multiply, cross, dot): every pair of parts
    in one broadcast call, then (x0 y0, x0 y1 + x1 y0, x0 y2 + x2 y0, x0 y12 + x1 y2 + x2 y1 + x12 y0)."""
    P = op(x[:, None], y[None, :])
    return np.stack([P[0, 0], P[0, 1] + P[1, 0], P[0, 2] + P[2, 0], P[0, 3] + P[1, 2] + P[2, 1] + P[3, 0]])


def _mul(x, y):
    return _bilinear(np.multiply, x, y)


def _cross(x, y):
    return _bilinear(lambda a, b: np.cross(a, b, axis=-1), x, y)


def _dot(x, y):  # over the last axis
    return _bilinear(lambda a, b: np.einsum("...i,...i->...", a, b), x, y)


def _fun(x, f0, f1, f2):
    """f(x) from f, f', f'' at x0."""
    return np.stack([f0, f1 * x[1], f1 * x[2], f1 * x[3] + f2 * x[1] * x[2]])


def _sqrt(x):
    s = np.sqrt(x[0])
    return _fun(x, s, 0.5 / s, -0.25 / (x[0] * s))


def _recip(x):
    return _fun(x, 1.0 / x[0], -1.0 / x[0] ** 2, 2.0 / x[0] ** 3)


def _sin(x):
    return _fun(x, np.sin(x[0]), np.cos(x[0]), -np.sin(x[0]))


def _cos(x):
    return _fun(x, np.cos(x[0]), -np.sin(x[0]), -np.cos(x[0]))


def _atan2(y, x):
    """atan2(y, x) of hyper-dual y, x: with r2 = x^2 + y^2 its partials are (-y, x) / r2 and
    (2xy, y^2 - x^2, -2xy) / r2^2 (xx, xy, yy), well conditioned wherever r2 is not small."""
    x0, y0 = x[0], y[0]
    r2 = x0 * x0 + y0 * y0
    fx, fy = -y0 / r2, x0 / r2
    fxx, fxy = 2.0 * x0 * y0 / r2**2, (y0 * y0 - x0 * x0) / r2**2
    return np.stack([np.arctan2(y0, x0), fx * x[1] + fy * y[1], fx * x[2] + fy * y[2],
                     fx * x[3] + fy * y[3] + fxx * x[1] * x[2] + fxy * (x[1] * y[2] + y[1] * x[2])
                     - fxx * y[1] * y[2]])


def _poly(x, coeffs):
    """sum_n coeffs[n] x^n, from the polynomial and its two derivatives at x0."""
    P = np.polynomial.Polynomial(coeffs)
    return _fun(x, P(x[0]), P.deriv(1)(x[0]), P.deriv(2)(x[0]))


def _scalar(x):  # broadcast a hyper-dual scalar over a trailing vector axis
    return x[..., None]


# asin(s)/s = sum (2n)! / (4^n (n!)^2 (2n+1)) s^2n (error < 1e-22 for s^2 < 1e-4);
# g(t) = (1 - x cot x) / (4 x^2), x^2 = t / 4: sum_n |B_2n+2| / (2n+2)! t^n (B_k Bernoulli numbers, error < 1e-18
# and its second derivative < 1e-16 for t < 0.5)
_ASIN_OVER_S = [1.0, 1 / 6, 3 / 40, 5 / 112, 35 / 1152, 63 / 2816]
_G_SERIES = [1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160, 691 / 1307674368000, 1 / 74724249600,
             3617 / 10670622842880000, 43867 / 5109094217170944000]
_SMALL_S2 = 1e-4  # sin(theta)^2 below which (theta < 0.01 rad) theta / sin(theta) comes from its series
_SMALL_T = 0.5  # theta^2 (rad^2) below which g comes from its series


def _sin_axis(R):
    """a = vee(R - R^T) / 2 = sin(theta) axis."""
    return 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)


def _cos_theta(R):
    """cos(theta) = (trace R - 1) / 2."""
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2])
    c[0] -= 0.5  # (a constant changes the value part only)
    return c


def _omega_small(R):
    """omega = (asin(s) / s) a, s = |a| = sin(theta), from the series in s^2 (theta < 0.01 rad)."""
    a = _sin_axis(R)
    return _mul(_scalar(_poly(_dot(a, a), _ASIN_OVER_S)), a)


def _omega_acute(R):
    """omega = (theta / s) a with theta = atan2(s, cos(theta)), s = |a| = sin(theta) (0.01 <= theta <= pi/2:
    s is not small, and atan2 stays well conditioned through pi/2, where asin(s) is not)."""
    a = _sin_axis(R)
    s = _sqrt(_dot(a, a))
    return _mul(_scalar(_mul(_atan2(s, _cos_theta(R)), _recip(s))), a)


def _omega_obtuse(R, i0):
    """omega = theta q / |q| from the unit quaternion (cos(theta/2), q), q = sin(theta/2) axis (theta > pi/2).

    Shepperd's method along the largest diagonal entry i0 (Pinocchio's near a half turn), i1, i2 the next two:
    4 q_i0 (cos(theta/2), q_i0, q_i1, q_i2)
        = (R_i2i1 - R_i1i2, 1 + 2 R_i0i0 - trace R, R_i0i1 + R_i1i0, R_i0i2 + R_i2i0).
    Scaled by |4 q_i0| instead (sign = that of q_i0, which makes cos(theta/2) >= 0) the quaternion gives the same
    theta = 2 atan2(|q|, cos(theta/2)) and q / |q|, with no square root (4 q_i0^2 >= 2/3 here, |q| >= sin(pi/4)).
    Nothing divides by sin(theta), which vanishes at the half turn. (Measured against a 60-digit reference, the
    derivative of Jlog6 lost digits as ~eps / (pi - theta)^3 with the axis a / |a| and theta = atan2(|a|, cos theta),
    0.1 at pi - 1e-5, and as ~eps / (pi - theta)^4 with theta = acos of the trace, 5e3 there; this way, 2e-15.)
    """
    i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
    skew = R[..., i2, i1] - R[..., i1, i2]  # 4 q_i0 cos(theta/2)
    sign = np.where(skew[0] >= 0, 1.0, -1.0)[..., None]  # the sign of q_i0
    diag = 2.0 * R[..., i0, i0] - (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2])
    diag[0] += 1.0  # 4 q_i0^2
    scaled = np.stack([diag, R[..., i0, i1] + R[..., i1, i0], R[..., i0, i2] + R[..., i2, i0]], -1)  # 4 q_i0 q
    u = sign * scaled[..., [(k - i0) % 3 for k in range(3)]]  # |4 q_i0| q, in the order (q_0, q_1, q_2)
    norm_u = _sqrt(_dot(u, u))
    theta = 2.0 * _atan2(norm_u, sign[..., 0] * skew)
    return _mul(_scalar(_mul(theta, _recip(norm_u))), u)


def _g_far(t):
    """g = (1 - x cot x) / theta^2, x = theta / 2, t = theta^2 (its closed form, for t >= 0.5)."""
    half = 0.5 * _sqrt(t)
    x_cot_x = _mul(half, _mul(_cos(half), _recip(_sin(half))))
    x_cot_x[0] -= 1.0
    return -_mul(x_cot_x, _recip(t))


def _by_regime(regime, parts, out, compute):
    """out[:, m] = compute(r, *(x[:, m] for x in parts)) for each regime r, m = (regime == r): each element through
    its own branch (in jlog6_derivatives every element shares one pose, so one branch, on the whole arrays)."""
    if (regime == regime[0]).all():
        out[:] = compute(regime[0], *parts)
        return out
    for r in np.unique(regime):
        m = regime == r
        out[:, m] = compute(r, *(x[:, m] for x in parts))
    return out


def _omega(r, R):
    """omega = log3(R) in regime r: 0, 1, 2 obtuse (largest diagonal entry r), 3 small, 4 acute."""
    if r == 3:
        return _omega_small(R)
    if r == 4:
        return _omega_acute(R)
    return _omega_obtuse(R, int(r))


def _g(r, t):
    """g(t) in regime r: 0 its series (t < 0.5), 1 its closed form."""
    return _poly(t, _G_SERIES) if r == 0 else _g_far(t)


def log6(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """log6 of hyper-dual poses: R (4, N, 3, 3), p (4, N, 3) -> (4, N, 6) as (v, omega) (m, rad), Pinocchio's order.

    Rotations within 1e-6 rad of a half turn (where log6 is not smooth) give NaN.
    """
    N = R.shape[1]
    R0 = R[0]  # the values pick the branches
    cos_theta = np.clip(0.5 * (R0[:, 0, 0] + R0[:, 1, 1] + R0[:, 2, 2]) - 0.5, -1.0, 1.0)
    sin2_theta = (_sin_axis(R0) ** 2).sum(-1)
    diagonal = np.stack([R0[:, 0, 0], R0[:, 1, 1], R0[:, 2, 2]], -1)
    regime = np.where(cos_theta >= 0, np.where(sin2_theta < _SMALL_S2, 3, 4), np.argmax(diagonal, axis=-1))
    with np.errstate(all="ignore"):
        omega = _by_regime(regime, (R,), np.empty((4, N, 3)), _omega)
        t = _dot(omega, omega)  # theta^2
        g = _by_regime((t[0] >= _SMALL_T).astype(int), (t,), np.empty((4, N)), _g)
        wxp = _cross(omega, p)
        v = p - 0.5 * wxp + _mul(_scalar(g), _cross(omega, wxp))  # v = p - 1/2 w x p + g w x (w x p)
    bad = (cos_theta < 0) & (np.sqrt(1.0 - cos_theta**2) < HALF_TURN_TOL)  # (the kernel's rule)
    out = np.concatenate([v, omega], axis=-1)
    out[:, bad] = np.nan
    return out


def _hat(xi: np.ndarray) -> np.ndarray:
    """se3 twists (..., 6) as 4x4 matrices [[w]x, v; 0, 0]."""
    v, w = xi[..., :3], xi[..., 3:]
    H = np.zeros(xi.shape[:-1] + (4, 4))
    H[..., 0, 1], H[..., 0, 2], H[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    H[..., 1, 0], H[..., 2, 0], H[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    H[..., :3, 3] = v
    return H


def jlog6_derivatives(M: pin.SE3, directions: np.ndarray) -> np.ndarray:
    """D[k][:, b] = d/ds Jlog6(M exp(s d_k))[:, b] at s = 0, for twists d_k = directions[:, k].

    Returns (K, 6, 6), or None where M's rotation is a half turn. The e2 part of the
    same evaluation is Jlog6(M) itself (a check kept in the tests).
    """
    K = directions.shape[1]
    A = _hat(directions.T)[:, None]  # (K, 1, 4, 4): along d_k
    B = _hat(np.eye(6))[None]  # (1, 6, 4, 4): along e_b
    Mh = M.homogeneous
    X = np.stack(np.broadcast_arrays(Mh + 0 * A, Mh @ A + 0 * B, Mh @ B + 0 * A, Mh @ A @ B))  # M e^(e1 A) e^(e2 B)
    X = X.reshape(4, K * 6, 4, 4)
    L = log6(X[..., :3, :3], X[..., :3, 3])
    if np.isnan(L).any():
        return None
    return L[3].reshape(K, 6, 6).transpose(0, 2, 1)  # [k, a, b]
