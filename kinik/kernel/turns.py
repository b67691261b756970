"""Joint-space distances with revolute angles taken modulo a whole turn (kinik.branches' search).

    gap = nearest_gap(q, found, k, wrapped)   # min over the first k rows of found of max_j |d_j|

d_j = found[i, j] - q[j], wrapped into [-pi, pi) where wrapped[j] (a revolute joint's angle); q is its
own tangent here (no continuous joints: kinik.branches falls back to Pinocchio's difference for them).
"""

from __future__ import annotations

import math

from .jit import kernel_jit
from .rules import LIMIT_SLACK, REFLECTION_MIN, TURN as _TURN

__all__ = ["nearest_gap", "nearest_copy", "reflections"]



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


@kernel_jit(nogil=True, error_model="numpy")
def nearest_copy(q, reference, turn_q, lower, upper, out):
    """out = q with each angle q[turn_q[i]] shifted by whole turns to the copy nearest the reference within
    [lower, upper] (of k, k - 1, k + 1 and 0 turns, k = round((reference - q) / 2 pi), the first nearest);
    an angle with no copy within the limits stays as it is (kinik.branches.nearest_copy)."""
    for j in range(q.size):
        out[j] = q[j]
    for t in range(turn_q.size):
        i = turn_q[t]
        a, ref, lo, hi = q[i], reference[i], lower[i], upper[i]
        k = float(round((ref - a) / _TURN))
        best, gap = a, math.inf
        for shift in (k, k - 1.0, k + 1.0, 0.0):
            angle = a + shift * _TURN
            if lo - LIMIT_SLACK <= angle <= hi + LIMIT_SLACK and abs(angle - ref) < gap:
                best, gap = angle, abs(angle - ref)
        if gap < math.inf:
            out[i] = min(max(best, lo), hi)


@kernel_jit(nogil=True, error_model="numpy")
def reflections(q, turn_q, lower, upper, queue, tail):
    """Appends to queue[tail:], angle by angle, q with that angle turned by half a turn (the first of +pi, -pi
    within the limits) or, where neither is, negated (kinik.branches._reflections); returns the new tail (rows
    past the queue's end are dropped)."""
    for t in range(turn_q.size):
        i = turn_q[t]
        a = q[i]
        for c in range(3):
            angle = a + math.pi if c == 0 else (a - math.pi if c == 1 else -a)
            if lower[i] <= angle <= upper[i] and abs(angle - a) > REFLECTION_MIN:
                if tail < queue.shape[0]:
                    for j in range(q.size):
                        queue[tail, j] = q[j]
                    queue[tail, i] = angle
                    tail += 1
                if angle != -a:  # (a half turn taken: the next angle)
                    break
    return tail
