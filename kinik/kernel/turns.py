"""Joint-space distances with revolute angles taken modulo a whole turn (kinik.branches' search).

    gap = nearest_gap(q, found, k, wrapped)   # min over the first k rows of found of max_j |d_j|

d_j = found[i, j] - q[j], wrapped into [-pi, pi) where wrapped[j] (a revolute joint's angle); q is its
own tangent here (no continuous joints: kinik.branches falls back to Pinocchio's difference for them).
"""

from __future__ import annotations

import math

from .jit import kernel_jit

__all__ = ["nearest_gap"]

_TURN = 2.0 * math.pi


@kernel_jit(nogil=True, error_model="numpy")
def nearest_gap(q, found, k, wrapped):
    """min over rows i < k of found of max_j |found[i, j] - q[j]| (rad or m), wrapped joints modulo 2 pi."""
    best = math.inf
    for i in range(k):
        worst = 0.0
        for j in range(q.size):
            d = found[i, j] - q[j]
            if wrapped[j]:
                d = (d + math.pi) % _TURN - math.pi
            worst = max(worst, abs(d))
            if worst >= best:
                break
        best = min(best, worst)
    return best
