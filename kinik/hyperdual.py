"""Exact second derivatives of log6 by hyper-dual numbers (Fike and Alonso, 2011).

Pinocchio gives log6 and its first derivative Jlog6, not the second. A
hyper-dual number x = x0 + x1 e1 + x2 e2 + x12 e1 e2 with e1^2 = e2^2 = 0 carries
them exactly: for a smooth f,

    f(x) = f(x0) + f'(x0) x1 e1 + f'(x0) x2 e2 + (f'(x0) x12 + f''(x0) x1 x2) e1 e2,

so the e1 e2 part of log6(M exp(e1 A) exp(e2 B)) is d2/ds dt log6(M exp(s A) exp(t B))
at 0 — no step size, no truncation: derivatives to machine precision, not finite
differences. Arrays here have a leading axis of 4: (x0, x1, x2, x12).

log6 is written with the branches that keep it smooth: omega = k(|a|^2) a with
a = vee(R - R^T) / 2 = sin(theta) axis and k(s^2) = asin(s) / s while cos(theta) >= 0,
theta / sin(theta) a beyond; v = p - 1/2 omega x p + g(theta^2) omega x (omega x p),
g = (1 - (theta/2) cot(theta/2)) / theta^2; series where a ratio would lose digits.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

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


def _asin(x):
    u = 1.0 - x[0] ** 2
    return _fun(x, np.arcsin(x[0]), 1.0 / np.sqrt(u), x[0] / u**1.5)


def _acos(x):
    u = 1.0 - x[0] ** 2
    return _fun(x, np.arccos(x[0]), -1.0 / np.sqrt(u), -x[0] / u**1.5)


def _sin(x):
    return _fun(x, np.sin(x[0]), np.cos(x[0]), -np.sin(x[0]))


def _cos(x):
    return _fun(x, np.cos(x[0]), -np.sin(x[0]), -np.cos(x[0]))


def _poly(x, coeffs):
    """sum_n coeffs[n] x^n, from the polynomial and its two derivatives at x0."""
    P = np.polynomial.Polynomial(coeffs)
    return _fun(x, P(x[0]), P.deriv(1)(x[0]), P.deriv(2)(x[0]))


def _branch(mask, if_true, if_false):
    """np.where(mask, if_true(), if_false()), computing only the branch that is needed
    (in jlog6_derivatives every element shares one pose, so one branch)."""
    if mask.all():
        return if_true()
    if not mask.any():
        return if_false()
    return np.where(mask, if_true(), if_false())


def _scalar(x):  # broadcast a hyper-dual scalar over a trailing vector axis
    return x[..., None]


# asin(s)/s = sum (2n)! / (4^n (n!)^2 (2n+1)) s^2n ; (1 - x cot x)/(4x^2) with x = theta/2
_ASIN_OVER_S = [1.0, 1 / 6, 3 / 40, 5 / 112, 35 / 1152, 63 / 2816]
_G_SERIES = [1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160]


def log6(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """log6 of hyper-dual poses: R (4, N, 3, 3), p (4, N, 3) -> (4, N, 6) as (v, omega), Pinocchio's order.

    Rotations within 1e-6 rad of a half turn (where log6 is not smooth) give NaN.
    """
    a = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2])  # cos(theta) = (trace R - 1) / 2
    c[0] = np.clip(c[0] - 0.5, -1.0, 1.0)  # (a constant changes the value part only)
    with np.errstate(all="ignore"):
        s2 = _dot(a, a)  # sin(theta)^2

        def k_acute():  # theta / sin(theta) = asin(s) / s while cos(theta) >= 0
            return _branch(s2[0] < 1e-4, lambda: _poly(s2, _ASIN_OVER_S),
                           lambda: _mul(_asin(_sqrt(s2)), _recip(_sqrt(s2))))

        def k_obtuse():
            theta = _acos(c)
            return _mul(theta, _recip(_sin(theta)))

        k = _branch(c[0] >= 0, k_acute, k_obtuse)
        omega = _mul(_scalar(k), a)
        t = _dot(omega, omega)  # theta^2

        def g_far():  # (1 - x cot x) / theta^2, x = theta / 2
            half = 0.5 * _sqrt(t)
            x_cot_x = _mul(half, _mul(_cos(half), _recip(_sin(half))))
            x_cot_x[0] -= 1.0
            return -_mul(x_cot_x, _recip(t))

        g = _branch(t[0] < 1e-2, lambda: _poly(t, _G_SERIES), g_far)
        wxp = _cross(omega, p)
        v = p - 0.5 * wxp + _mul(_scalar(g), _cross(omega, wxp))
    bad = (c[0] < 0) & (np.sqrt(np.maximum(1.0 - c[0] ** 2, 0.0)) < 1e-6)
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
