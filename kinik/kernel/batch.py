"""Many targets in one compiled call: the loop of `kinik.solve_many`, no Python per target.

    Rows = (poses (N, 4, 4), points (N, 3), q0s, rows, first_index, done)
    Solved = (q (N, nq), info (N, rules.N_INFO)): each row's best answer so far

`solve_rows` runs `loop.solve` (one target's whole solve) for the rows `rows` of a chunk, with a step rule
(its entries, one per method, are in kernel.entries); they release the GIL, so kinik.batch calls them
from several threads on different chunks at once. Targets: poses[r]
(4x4) or points[r] (3-vector, m; the target is then the identity rotation with that translation). q0s:
(0, nq) when seeded, (1, nq) one start for all, or one per row. done[r]: the row's solve is over.

Determinism: row i's random restarts draw from the stream `starts.row_seed(seed, first_index + i)`, so a
row's answer is a function of (robot, target, q0, options, seed, its index in the batch) alone, whatever
the chunking, the thread or the process that solves it.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from .jit import kernel_jit
from . import loop
from .records import Options, Out, Problem, copy, copy_matrix
from .starts import row_seed
from .targets import rigid_transform

__all__ = ["Rows", "Solved", "solve_rows", "check_poses"]

Rows = namedtuple("Rows", "poses points q0s rows first_index done")
Solved = namedtuple("Solved", "q info")


@kernel_jit(nogil=True, error_model="numpy")
def solve_rows(arm, table, batch, options, solved, step):
    """Starts options.first_start ... last_start - 1 of each row in batch.rows, with the step rule `step`."""
    nq = solved.q.shape[1]
    target = np.eye(4)
    q0 = np.zeros(nq)
    no_planes = np.zeros((0, 4))
    no_lam, no_path, no_errors = np.zeros(0), np.zeros((0, nq)), np.zeros(0)
    o = options
    for k in range(batch.rows.size):
        r = batch.rows[k]
        if o.pose_target:
            copy_matrix(batch.poses[r], target)
        else:
            for a in range(3):
                target[a, 3] = batch.points[r, a]  # (the rotation block stays the identity)
        if batch.q0s.shape[0] == 1:
            copy(batch.q0s[0], q0)
        elif batch.q0s.shape[0] > 1:
            copy(batch.q0s[r], q0)
        row = Options(o.residual, o.method, o.seeded, o.pose_target, o.tol, o.max_iter, o.restarts,
                      row_seed(o.seed, batch.first_index + r), False, o.first_start, o.last_start)
        out = Out(solved.q[r], no_lam, solved.info[r], no_path, no_errors)
        status = loop.solve(arm, table, Problem(target, no_planes, q0), row, out, step)[0]
        batch.done[r] = status > 0  # (the targets are checked: 0 or 1)


@kernel_jit(nogil=True, error_model="numpy")
def check_poses(A, out):
    """out[i] = A[i] with its rotation made orthonormal, for each 4x4 row; returns (first bad row, its
    code) with the codes of targets.rigid_transform (1 NaN/inf, 2 last row, 3 not a rotation), or (-1, 0)."""
    for i in range(A.shape[0]):
        code = rigid_transform(A[i], out[i])
        if code != 0:
            return i, code
    return -1, 0
