"""FK samples for the seed table (kinik.seeds), compiled: 100,000 poses in a fraction of a second.

`frame_samples` is what `kinik.seeds.SeedTable` computes with Pinocchio for a model the kernel
cannot take, and equal to it to rounding (tests/test_seeds.py).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel_jit
from .kinematics import forward, jacobian
from .linalg import cholesky

__all__ = ["frame_samples"]


@kernel_jit(nogil=True, error_model="numpy")
def frame_samples(arm, Q, H, log_manipulability):
    """For each row q of Q (n x nq): H[s] = the frame's pose at q, flattened row by row (16), and
    log_manipulability[s] = log sqrt(det(J J^T)) = sum_j log L_jj (J J^T = L L^T, J the 6 x nv frame
    Jacobian); -inf where J J^T is not positive definite (singular, or nv < 6)."""
    n_path = max(arm.path.size, 1)
    cs, zo = np.empty((n_path, 2)), np.empty((n_path, 6))
    T = np.empty((4, 4))
    J = np.zeros((6, arm.nv))
    G = np.empty((6, 6))
    L = np.empty((6, 6))
    for s in range(Q.shape[0]):
        forward(arm, Q[s], cs, zo, T)
        for a in range(4):
            for b in range(4):
                H[s, 4 * a + b] = T[a, b]
        jacobian(arm, T, zo, False, J)  # (det(J J^T) is the same in LOCAL)
        for a in range(6):
            for b in range(a + 1):
                t = 0.0
                for k in range(arm.nv):
                    t += J[a, k] * J[b, k]
                G[a, b] = t
                G[b, a] = t
        if cholesky(G, L):
            t = 0.0
            for j in range(6):
                t += math.log(L[j, j])
            log_manipulability[s] = t
        else:
            log_manipulability[s] = -np.inf
