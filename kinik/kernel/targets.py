"""Checking a 4x4 target in compiled code: a rigid transform, its rotation made exactly orthonormal.

`as_target` calls this for every 4x4 numpy target: in numpy the same checks (two `np.allclose`, a
determinant, a quaternion) would cost many times a short solve; compiled, they are a few hundred flops.
"""

from __future__ import annotations

import numpy as np
from .jit import kernel_jit

__all__ = ["ROTATION_TOL", "rigid_transform"]

#: max |R R^T - I| accepted for a target's rotation block (hand-typed or float32 poses land within it)
ROTATION_TOL = 1e-6


@kernel_jit(error_model="numpy")  # (the GIL kept: called from Python once a solve; shorter than a hand-over)
def rigid_transform(A, out):
    """out = A with its rotation block R orthonormalised; returns a code: 0 ok, 1 NaN/inf, 2 last row
    not (0, 0, 0, 1), 3 R not a rotation (max |R R^T - I| > ROTATION_TOL, or det R < 0).

    One Newton step of the polar decomposition, R <- R (3 I - R^T R) / 2, brings an error e in
    R^T R = I down to ~e^2 (1e-6 -> 1e-12); a second one to rounding. A rotation already orthonormal
    to 1e-14 is kept bit for bit.
    """
    for i in range(4):
        for j in range(4):
            x = A[i, j]
            if not (x - x == 0.0):  # NaN or inf
                return 1
            out[i, j] = x
    if A[3, 0] != 0.0 or A[3, 1] != 0.0 or A[3, 2] != 0.0 or abs(A[3, 3] - 1.0) > 1e-12:
        return 2
    worst = 0.0
    for i in range(3):
        for j in range(3):
            d = A[i, 0] * A[j, 0] + A[i, 1] * A[j, 1] + A[i, 2] * A[j, 2] - (1.0 if i == j else 0.0)  # (R R^T - I)_ij
            worst = max(worst, abs(d))
    det = (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
           + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))
    if worst > ROTATION_TOL or det < 0.0:
        return 3
    out[3, 3] = 1.0
    if worst <= 1e-14:  # orthonormal to rounding already (an SE3's rotation): kept as is, so that checking
        return 0         # a checked target again changes nothing
    R = np.empty((3, 3))
    for _ in range(2):
        for i in range(3):
            for j in range(3):
                R[i, j] = out[i, j]
        for i in range(3):
            for j in range(3):
                # (R^T R)_kj, then out_ij = sum_k R_ik (3 delta_kj - (R^T R)_kj) / 2
                s = 0.0
                for k in range(3):
                    rtr = R[0, k] * R[0, j] + R[1, k] * R[1, j] + R[2, k] * R[2, j]
                    s += R[i, k] * ((3.0 if k == j else 0.0) - rtr)
                out[i, j] = 0.5 * s
    return 0
