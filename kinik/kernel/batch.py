"""Many targets in one compiled call: the loop of `kinik.solve_many`, no Python per target.

`solve_rows` runs `solve.solve_packed` (one target's whole solve) for a set of rows of a chunk and
writes each row's answer into preallocated arrays. It releases the GIL, so `kinik.batch` calls it
from several threads on different chunks at once.

Determinism: row i's random restarts draw from the stream seeded by `row_seed(seed, i)`, a
splitmix64 mix of the batch's seed and the row's index in the whole batch. A row's answer is a
function of (robot, target, q0, options, seed, i) alone, whatever the chunking, the thread or
the process that solves it.

`check_poses` checks a batch of 4x4 targets in one compiled pass (`targets.rigid_transform`
on each row) and returns the first bad row.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .solve import N_INFO, solve_packed
from .targets import rigid_transform

__all__ = ["row_seed", "row_seed_py", "solve_rows", "check_poses", "work_size"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_MASK = (1 << 64) - 1


@njit(cache=True, nogil=True, error_model="numpy")
def row_seed(seed, index):
    """Row `index`'s stream seed: splitmix64's output for the state seed + (index + 1) * golden (mod 2^64),
    its top 63 bits (an int64: the kernel's seed argument, and any Python int a user passes to kinik.solve)."""
    z = np.uint64(seed) + np.uint64(index + 1) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return np.int64((z ^ (z >> np.uint64(31))) >> np.uint64(1))


def row_seed_py(seed: int, index: int) -> int:
    """`row_seed` in plain Python ints (the same number): `kinik.solve(..., rng=row_seed_py(seed, i))`
    solves row i of a batch exactly as `solve_many(..., rng=seed)` does."""
    z = (seed + (index + 1) * 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return (z ^ (z >> 31)) >> 1


def work_size(nq: int) -> int:
    """Floats of one row's solve_packed workspace (no planes, no recorded path): see solve.out_size."""
    return nq + N_INFO + 2 * (nq + 1)


@njit(cache=True, nogil=True, error_model="numpy")
def solve_rows(model_i, model_f, tab, poses, points, q0s, rows, first_index, res, method, seeded, pose_target, tol,
               max_iter, restarts, seed, first_start, last_start, work, done,
               q_out, success, iterations, iterations_total, starts, status, error, position_error,
               orientation_error):
    """Starts first_start ... last_start - 1 of each row r in `rows` (indices into this chunk).

    Targets: poses[r] (4x4, pose_target) or points[r] (3-vector, m; the kernel's target is then
    the identity rotation with that translation). q0s: (0, nq) when seeded (the seed table's
    starts), (1, nq) one start for all, or one per row. Row r is row first_index + r of the batch
    (its stream seed: row_seed(seed, first_index + r)). work: (1, W) scratch, or (rows in the
    chunk, W) to keep each row's state between calls (timeouts: one call per start; W = work_size).
    done[r]: the row's solve is over (converged, or out of restarts). The outputs get each row's
    best answer so far (see solve.INFO for the fields)."""
    nq = q_out.shape[1]
    planes = np.zeros((0, 4))
    target = np.eye(4)
    q0 = np.zeros(nq)
    for k in range(rows.size):
        r = rows[k]
        if pose_target:
            for i in range(4):
                for j in range(4):
                    target[i, j] = poses[r, i, j]
        else:
            for i in range(3):
                target[i, 3] = points[r, i]  # (the rotation block stays the identity)
        if q0s.shape[0] == 1:
            q0[:] = q0s[0]
        elif q0s.shape[0] > 1:
            q0[:] = q0s[r]
        w = work[r] if work.shape[0] > 1 else work[0]
        s = row_seed(seed, first_index + r)
        done[r] = solve_packed(model_i, model_f, tab, target, planes, q0, w, res, method, seeded, pose_target, tol,
                               max_iter, restarts, s, False, first_start, last_start)[0] > 0  # (targets checked: 0 or 1)
        info = w[nq:nq + N_INFO]  # [converged, f, iterations, message, starts, total, violation, pos, ori, error, ...]
        for i in range(nq):
            q_out[r, i] = w[i]
        success[r] = info[0] > 0.5
        iterations[r] = np.int32(info[2])
        iterations_total[r] = np.int32(info[5])
        starts[r] = np.int32(info[4])
        status[r] = np.int8(info[3])
        error[r] = info[9]
        position_error[r] = info[7]
        orientation_error[r] = info[8]


@njit(cache=True, nogil=True, error_model="numpy")
def check_poses(A, out):
    """out[i] = A[i] with its rotation made orthonormal, for each 4x4 row; returns (first bad row, its
    code) with the codes of targets.rigid_transform (1 NaN/inf, 2 last row, 3 not a rotation), or (-1, 0)."""
    for i in range(A.shape[0]):
        code = rigid_transform(A[i], out[i])
        if code != 0:
            return i, code
    return -1, 0
