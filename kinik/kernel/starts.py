"""Where a start begins: q0, the seed table's candidates, or a random configuration, compiled.

Start 0 is q0 (projected into the limits) or, without q0, the seed table's nearest sample; restarts take
the table's next candidates (SEED_RESTARTS quick ones, then PATIENT_SEEDS patient ones), then random
configurations drawn from the stream (seed, start number) by splitmix64, so that an answer never depends
on threads or call order. `row_seed` gives row i of a batch its own stream.

The seed table (kinik.seeds) holds FK samples grouped in clusters. A query scores samples by the dot
product of their flattened 4x4 pose with the target's (`query`): first the clusters' centres, then the
samples of the best cluster. Its columns are stored block by block (the centres', then each cluster's),
each block 16 rows of its samples, so that a score reads one stretch of memory and runs in SIMD lanes.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel_jit
from .kinematics import CONTINUOUS, project
from .records import copy
from .rules import PATIENT_SEEDS, POSITION, SEED_RESTARTS, UNIT_TOL, UNSHAPED

__all__ = ["splitmix", "row_seed", "random_configuration", "valid_start", "query", "best_column", "start_q"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@kernel_jit(nogil=True)
def splitmix(state):
    """splitmix64: (the next state, its 64-bit output)."""
    state = state + _GOLDEN
    z = state
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return state, z ^ (z >> np.uint64(31))


@kernel_jit(nogil=True)
def row_seed(seed, index):
    """Row `index`'s stream seed in a batch seeded `seed`: splitmix64's output for the state
    seed + index * golden, its top 63 bits (an int64, like any seed kinik.solve takes)."""
    _, z = splitmix(np.uint64(seed) + np.uint64(index) * _GOLDEN)
    return np.int64(z >> np.uint64(1))


@kernel_jit(nogil=True, error_model="numpy")
def random_configuration(arm, seed, stream, out):
    """A configuration drawn from the stream (seed, stream): revolute and prismatic joints uniform on
    [sample_lower, sample_lower + sample_span] (kernel.chain.sample_range), continuous joints a uniform
    angle in [-pi, pi)."""
    state, _ = splitmix(np.uint64(seed) ^ (np.uint64(stream) * _GOLDEN))
    for k in range(arm.kind.size):
        state, z = splitmix(state)
        u = (z >> np.uint64(11)) * (1.0 / 9007199254740992.0)  # uniform in [0, 1): the top 53 bits
        i = arm.iq[k]
        if arm.kind[k] == CONTINUOUS:
            t = -math.pi + 2.0 * math.pi * u
            out[i] = math.cos(t)
            out[i + 1] = math.sin(t)
        else:
            out[i] = arm.sample_lower[k] + arm.sample_span[k] * u


@kernel_jit(nogil=True)
def valid_start(arm, q0):
    """Whether q0 is a start Robot.check_q accepts: finite, each continuous joint's (cos, sin) of unit
    length to UNIT_TOL (the limits are applied by projection)."""
    for i in range(q0.size):
        x = q0[i]
        if not (x - x == 0.0):  # NaN or inf
            return False
    for k in range(arm.kind.shape[0]):
        if arm.kind[k] == CONTINUOUS:
            c, s = q0[arm.iq[k]], q0[arm.iq[k] + 1]
            if abs(c * c + s * s - 1.0) > UNIT_TOL:
                return False
    return True


@kernel_jit(nogil=True, error_model="numpy")
def query(res, target, v):
    """The seed table's query vector (16, float32): the target's 4x4 flattened with v[12] = 1 (pose); for a
    position its translation entries and v[15] = 1 alone (kinik.seeds' scores)."""
    for i in range(16):
        v[i] = 0.0
    if res == POSITION:
        for i in range(3):
            v[4 * i + 3] = target[i, 3]
        v[15] = 1.0
    else:
        for i in range(4):
            for j in range(4):
                v[4 * i + j] = target[i, j]
        v[12] = 1.0


@kernel_jit(nogil=True, error_model="numpy")
def _scores(columns, a, b, v, scores, position):
    """scores[i] = sample a + i's column . v over the block of samples a..b-1 (float32), summed in the order
    j = 0..15 over the rows that can count (a pose's 0..12 and 15; a position's 3, 7, 11 and 15, the query's
    only entries: `query`): the others' products are exact zeros (rows 13 and 14 hold zeros in every seed
    table, kinik.seeds), so the sum is the full one's bit for bit, and their rows are not read. One sample's
    sum at a time: the loop over the samples runs in SIMD lanes, each sum in a register."""
    n = b - a
    blk = columns[16 * a:16 * b].reshape((16, n))
    if position:
        for i in range(n):
            scores[i] = blk[3, i] * v[3] + blk[7, i] * v[7] + blk[11, i] * v[11] + blk[15, i] * v[15]
    else:
        for i in range(n):
            s = blk[0, i] * v[0]
            for j in range(1, 13):
                s += blk[j, i] * v[j]
            scores[i] = s + blk[15, i] * v[15]


@kernel_jit(nogil=True, error_model="numpy")
def best_column(columns, a, b, v, position, scores):
    """The index (from a) of the best-scoring sample of the block a..b-1, the first of ties; scores: room for
    b - a scores (`_scores`)."""
    _scores(columns, a, b, v, scores, position)
    return _first_best(scores, b - a)


@kernel_jit(nogil=True)
def _first_best(scores, n):
    """The index of the largest of scores[:n] (n >= 1), the first of ties: the top score, then its first index
    (a max runs in SIMD lanes, an argmax's compare-and-keep does not)."""
    top = scores[0]
    for i in range(1, n):
        top = max(top, scores[i])
    for i in range(n):
        if scores[i] == top:
            return i
    return 0


@kernel_jit(nogil=True)
def _ranked(scores, ranks, taken, s):
    """The cluster of rank s (0: the best score; ties: the lower index first, as a stable sort), the ranks
    0..s-1 chosen before it being in ranks[:s] (-1: not yet): one selection pass per new rank."""
    for k in range(s + 1):
        if ranks[k] >= 0:
            continue
        if k == 0:  # (nothing taken yet: the first best, the usual call's only rank)
            best = _first_best(scores, scores.size)
        else:
            best = -1
            for i in range(scores.size):
                if not taken[i] and (best < 0 or scores[i] > scores[best]):
                    best = i
        ranks[k] = best
        taken[best] = True
    return ranks[s]


@kernel_jit(nogil=True, error_model="numpy")
def start_q(arm, table, problem, options, ws, s):
    """ws.q_start = start s's configuration; returns whether the start is patient (never abandoned early:
    the table's later candidates and random starts). With the seed table, the clusters' scores are taken
    once a call (ws.scores32) and ranked as far as the starts need (ws.ranks)."""
    clusters = ws.scores32.size
    if s == 0 and not options.seeded:
        copy(problem.q0, ws.q_start)
        project(arm, ws.q_start)  # a start outside the limits: projected into them
        return False
    if options.seeded and s <= SEED_RESTARTS + PATIENT_SEEDS and s < clusters:
        if ws.ranks[0] < 0:  # the centres' scores, once a call (the table's first block)
            query(options.residual, problem.target, ws.query32)
            if problem.task.axes != UNSHAPED:  # (free axes: the entries they leave free are no guide)
                mask = problem.task.seed_mask
                for i in range(16):
                    ws.query32[i] *= mask[i]
            first = s - s  # (an int64 0, not a literal: one compiled _scores for both calls)
            _scores(table.columns, first, clusters, ws.query32, ws.scores32, options.residual == POSITION)
        c = _ranked(ws.scores32, ws.ranks, ws.taken, s)
        a, b = table.bounds[c, 0], table.bounds[c, 1]
        row = a + best_column(table.columns, clusters + a, clusters + b, ws.query32, options.residual == POSITION,
                              ws.block32)
        copy(table.q[table.order[row]], ws.q_start)
        return s > SEED_RESTARTS
    random_configuration(arm, options.seed, s, ws.q_start)
    return True
