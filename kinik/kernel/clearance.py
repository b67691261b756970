"""The clearance goal: how far an arm's sphere covers reach inside the margin, and its gradient, compiled.

A converged start that the exact check finds in collision is steered out of it by the null-space phase
(kernel.nullspace.refine with rules.GOAL_CLEARANCE): the task stays solved, and

    phi(q) = 1/2 sum_i G_i^2,   G_i = reach - d_i   over the sphere pairs i with d_i < reach,

reach = margin + CLEAR_EXTRA (m), decreases. The sphere pairs are those of kernel.cover's covers (each
collision pair of the arm: sphere s of its first object against sphere t of its second, or against
obstacle b), with c_s(q) a sphere's centre (m) and rho_s its radius:

    two spheres   d = |c_s - c_t| - rho_s - rho_t     grad d = u^T (J_s - J_t), u = (c_s - c_t) / |c_s - c_t|
    an obstacle   d = sd_b(c_s) - rho_s               grad d = n^T J_s, n = grad sd_b (central differences,
                                                      step CLEAR_FD: sd_b has kinks at a box's edges)

where J_s = d c_s / dq (3 x nv) has a column for each joint on the path up to the sphere's: revolute or
continuous z x (c - o), prismatic z (z, o: the joint's axis and origin in the world, kernel.kinematics'
zo), and dG_i = -grad d_i. phi = 0 once every sphere pair is clear of the margin by CLEAR_EXTRA: each
pair's bound (kernel.cover.bounds, the least of its sphere pairs) is then at least the margin, so the
covers alone show the pair clear. A pair whose objects' surrounding spheres are clear by reach adds nothing.

    place_and_measure(arm, ws, q) -> (phi, rows, least)  at q (the centres placed in ws.centres); least:
                                                   the least sphere-pair distance (m), at least the margin
                                                   once the covers show every pair clear
    fill_rows(arm, ws, zo, held, G, G2)            G, G2 = dG/dq of those rows at the q last placed (zo:
                                                   its joint axes), the held joints' columns zero

ws is the workspace (records.work): ws.clear (the covers, obstacles and pairs), ws.margin, ws.poses and
ws.centres (scratch). Units: m.
"""

from __future__ import annotations

import math

import numpy as np

from .cover import place, sphere_distance
from .jit import kernel_jit
from .kinematics import PRISMATIC
from .linalg import cholesky, cholesky_solve
from .records import copy
from .rules import CLEAR_EXTRA, CLEAR_FD, GUARD_DEPENDENT, GUARD_GAIN, GUARD_SWAPS, GUARD_TOL, GUARD_WINDOW

__all__ = ["place_and_measure", "fill_rows", "keep_clear"]


@kernel_jit(nogil=True, error_model="numpy")
def _visit(arm, ws, reach, zo, held, G, G2, rows):
    """(phi, the number of rows, the least distance among them: inf without) of the sphere pairs under reach
    (m) at the centres in ws.centres; with rows, G[i] and G2[i] of each (see the module's docstring)."""
    clear = ws.clear
    least = math.inf  # (the least sphere-pair distance under reach)
    centers, radius, link, start, around, pairs = ws.centres, clear.radius, clear.link, clear.start, clear.around, \
        clear.pairs
    ball = clear.ball
    n = start.shape[0] - 1
    phi, k = 0.0, 0
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        if start[a] == start[a + 1] or (b < n and start[b] == start[b + 1]):
            continue  # (an object without spheres: the exact check alone decides)
        # (as kernel.cover.bounds: the spheres around the objects (a ball around an obstacle) clear by reach
        # mean every sphere pair is; distances compared squared)
        o = around[a]
        if b < n:
            t = around[b]
            if _gap2(centers, o, centers[t, 0], centers[t, 1], centers[t, 2]) >= (reach + radius[o] + radius[t]) ** 2:
                continue
        else:
            if _gap2(centers, o, ball[b - n, 0], ball[b - n, 1], ball[b - n, 2]) >= (reach + radius[o] + ball[b - n, 3]) ** 2:
                continue
            if _distance(clear, b - n, centers[o, 0], centers[o, 1], centers[o, 2], radius[o]) >= reach:
                continue
        for s in range(start[a], start[a + 1]):
            x, y, z = centers[s, 0], centers[s, 1], centers[s, 2]
            if b < n:
                for t in range(start[b], start[b + 1]):
                    gap2 = _gap2(centers, s, centers[t, 0], centers[t, 1], centers[t, 2])
                    if gap2 >= (reach + radius[s] + radius[t]) ** 2:
                        continue
                    gap = math.sqrt(gap2)
                    d = gap - radius[s] - radius[t]
                    phi, least = phi + 0.5 * (reach - d) * (reach - d), min(least, d)
                    if rows:
                        _open_row(G, G2, k, reach - d)
                        if gap > 0.0:  # -u^T (J_s - J_t), u the unit vector from c_t to c_s
                            ux, uy, uz = (x - centers[t, 0]) / gap, (y - centers[t, 1]) / gap, (z - centers[t, 2]) / gap
                            _add_row(arm, zo, link[s], (x, y, z), (-ux, -uy, -uz), G2[k])
                            _add_row(arm, zo, link[t], (centers[t, 0], centers[t, 1], centers[t, 2]), (ux, uy, uz), G2[k])
                    k += 1
            else:
                d = _distance(clear, b - n, x, y, z, radius[s])
                if d >= reach:
                    continue
                phi, least = phi + 0.5 * (reach - d) * (reach - d), min(least, d)
                if rows:
                    _open_row(G, G2, k, reach - d)
                    h, r = CLEAR_FD, radius[s]  # n = grad sd_b at c_s, by central differences
                    nx = (_distance(clear, b - n, x + h, y, z, r) - _distance(clear, b - n, x - h, y, z, r))
                    ny = (_distance(clear, b - n, x, y + h, z, r) - _distance(clear, b - n, x, y - h, z, r))
                    nz = (_distance(clear, b - n, x, y, z + h, r) - _distance(clear, b - n, x, y, z - h, r))
                    _add_row(arm, zo, link[s], (x, y, z), (-nx / (2 * h), -ny / (2 * h), -nz / (2 * h)), G2[k])
                k += 1
    if rows:
        for i in range(k):
            for j in range(G2.shape[1]):
                if held[j]:
                    G2[i, j] = 0.0
    return phi, k, least


@kernel_jit(nogil=True, error_model="numpy")
def _distance(clear, b, x, y, z, rho):
    """cover.sphere_distance, called rather than inlined (it is inlined where bounds runs it, at every
    converged start; here, at each of the clearance's eight uses, it would only lengthen the compile)."""
    return sphere_distance(clear, b, x, y, z, rho)


@kernel_jit(nogil=True, inline="always")
def _open_row(G, G2, k, g):
    """G[k] = g, row k of G2 zero (its entries then added by _add_row)."""
    G[k] = g
    for j in range(G2.shape[1]):
        G2[k, j] = 0.0


@kernel_jit(nogil=True, inline="always")
def _gap2(centers, s, x, y, z):
    """|c_s - (x, y, z)|^2 (m^2)."""
    dx, dy, dz = centers[s, 0] - x, centers[s, 1] - y, centers[s, 2] - z
    return dx * dx + dy * dy + dz * dz


@kernel_jit(nogil=True, error_model="numpy")
def _add_row(arm, zo, j, c, w, row):
    """row += w^T J_c for the point c (a 3-tuple, m) carried by the j-th joint on the path (j < 0: fixed to
    the world, no columns), w a 3-tuple: w . (z_i x (c - o_i)) = z_i . ((c - o_i) x w) for a revolute joint i,
    w . z_i for a prismatic one."""
    path, kind, iv = arm.path, arm.kind, arm.iv
    x, y, z = c
    wx, wy, wz = w
    for i in range(j + 1):
        col = iv[path[i]]
        zx, zy, zz = zo[i, 0], zo[i, 1], zo[i, 2]
        if kind[path[i]] == PRISMATIC:
            row[col] += wx * zx + wy * zy + wz * zz
        else:
            rx, ry, rz = x - zo[i, 3], y - zo[i, 4], z - zo[i, 5]
            row[col] += zx * (ry * wz - rz * wy) + zy * (rz * wx - rx * wz) + zz * (rx * wy - ry * wx)


@kernel_jit(nogil=True, error_model="numpy")
def place_and_measure(arm, ws, q):
    """(phi, the number of sphere pairs under reach, the least of their distances: inf without) at q;
    ws.centres then hold q's centres."""
    place(arm, q, ws.clear, ws.poses, ws.centres)
    # (no rows written: any arrays of the types)
    return _visit(arm, ws, ws.margin + CLEAR_EXTRA, ws.zo, ws.active, ws.lam, ws.A, bool(False))


@kernel_jit(nogil=True, error_model="numpy")
def fill_rows(arm, ws, zo, held, G, G2):
    """G (rows,) and G2 (rows x nv) of the sphere pairs under reach at the q last placed (place_and_measure),
    zo that q's joint axes and origins; the held joints' columns zero."""
    _visit(arm, ws, ws.margin + CLEAR_EXTRA, zo, held, G, G2, bool(True))


@kernel_jit(nogil=True, error_model="numpy")
def keep_clear(arm, ws):
    """The LM step ws.dq of a guarded start kept clear (kinik.clearance.Clearance.keep_clear is the same in
    numpy). The sphere pairs within reach + GUARD_WINDOW at ws.q (reach = margin + CLEAR_EXTRA, m; G_i =
    reach + GUARD_WINDOW - d_i, a_i = dG_i/dq: the module's rows) enter as constraints on their linearised
    distances, d_i + grad d_i . x >= reach, i.e. a_i x <= b_i = GUARD_WINDOW - G_i = d_i - reach (a pair
    under reach: d_i + GUARD_GAIN (reach - d_i), b_i = -GUARD_GAIN (reach - d_i)), and

        dq <- argmin_x 1/2 (x - dq)^T M (x - dq)   s.t.  a_i x <= b_i

    with M the LM matrix factored in ws.L (so that x is the constrained LM step; a frozen joint has no
    column). An active set: the most violated constraint joins the working set W, whose multipliers solve
    (A_W M^-1 A_W^T) mu = A_W dq - b_W; a constraint with mu < 0 leaves W; x = dq - M^-1 A_W^T mu. At most
    GUARD_SWAPS additions; a constraint dependent on W's (its Schur pivot under GUARD_DEPENDENT of a_i M^-1
    a_i) ends them."""
    window = ws.margin + CLEAR_EXTRA + GUARD_WINDOW
    place(arm, ws.q, ws.clear, ws.poses, ws.centres)
    n = _visit(arm, ws, window, ws.zo, ws.active, ws.lam, ws.A, bool(False))[1]
    if n == 0:
        return
    nv = arm.nv
    G, A, K = np.empty(n), np.empty((n, nv)), np.empty((n, nv))
    _visit(arm, ws, window, ws.zo, ws.active, G, A, bool(True))
    L, dq = ws.L, ws.dq
    b = np.empty(n)
    for i in range(n):
        cholesky_solve(L, A[i], K[i])  # K_i = M^-1 a_i
        u = GUARD_WINDOW - G[i]  # d_i - reach
        b[i] = u if u >= 0.0 else GUARD_GAIN * u
    x = dq.copy()
    working = np.empty(min(n, nv), dtype=np.int64)
    inside = np.zeros(n, dtype=np.bool_)
    k = 0
    for _ in range(GUARD_SWAPS):
        worst, add = GUARD_TOL, -1  # the most violated constraint outside W: a_i x - b_i
        for i in range(n):
            if not inside[i]:
                v = -b[i]
                for j in range(nv):
                    v += A[i, j] * x[j]
                if v > worst:
                    worst, add = v, i
        if add < 0 or k == working.size:
            break
        working[k], inside[add] = add, True
        k += 1
        mu = _multipliers(A, b, K, dq, working[:k])
        if mu.size < k:  # (dependent on W's rows: left out, and the step kept as it was)
            k -= 1
            inside[add] = False
            break
        while k > 0:  # (rows with mu < 0 leave W, the most negative first)
            drop = 0
            for a in range(k):
                if mu[a] < mu[drop]:
                    drop = a
            if mu[drop] >= 0.0:
                break
            inside[working[drop]] = False
            for a in range(drop, k - 1):
                working[a] = working[a + 1]
            k -= 1
            mu = _multipliers(A, b, K, dq, working[:k])
            if mu.size < k:  # (a subset of independent rows found dependent, by rounding: no correction)
                k = 0
        for j in range(nv):  # x = dq - M^-1 A_W^T mu
            t = dq[j]
            for a in range(k):
                t -= K[working[a], j] * mu[a]
            x[j] = t
    copy(x, dq)


@kernel_jit(nogil=True, error_model="numpy")
def _multipliers(A, b, K, dq, rows):
    """mu solving (A_W M^-1 A_W^T) mu = A_W dq - b_W over W = rows (K = M^-1 A^T's rows); fewer entries
    than rows (none) where the last row depends on the others' (keep_clear)."""
    k, nv = rows.size, dq.size
    S, L, rhs, mu = np.empty((k, k)), np.empty((k, k)), np.empty(k), np.empty(k)
    for a in range(k):
        t = -b[rows[a]]
        for j in range(nv):
            t += A[rows[a], j] * dq[j]
        rhs[a] = t
        for b in range(k):
            t = 0.0
            for j in range(nv):
                t += A[rows[a], j] * K[rows[b], j]
            S[a, b] = t
    if k > 0 and (not cholesky(S, L) or L[k - 1, k - 1] ** 2 < GUARD_DEPENDENT * S[k - 1, k - 1]):
        return mu[:0]
    cholesky_solve(L, rhs, mu)
    return mu
