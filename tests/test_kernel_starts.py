"""Where the kernel's starts begin (kinik.kernel.starts): the batch rows' stream seeds, random
configurations, the seed table's cluster ranking, and the q0 check, against plain-Python and numpy references."""

from __future__ import annotations

import numpy as np
import pytest

import kinik
from kinik.kernel import starts
from kinik.kernel.chain import build_chain

MASK = 2**64 - 1


def splitmix64_py(state: int) -> int:
    """splitmix64's output for a state (plain Python ints, mod 2^64)."""
    z = state & MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def row_seed_py(seed: int, index: int) -> int:
    """The old formula: splitmix64 of seed + (index + 1) * golden, its top 63 bits."""
    return splitmix64_py(seed + (index + 1) * 0x9E3779B97F4A7C15) >> 1


@pytest.fixture(scope="module")
def arms():
    out = {}
    for name in ("panda", "kinova"):
        robot = kinik.load(name)
        out[name] = robot, build_chain(robot.model, robot.frame_id()).arm()
    return out


def test_row_seed_is_the_old_formula():
    for seed in (0, 1, 7, 2**31, 2**62 + 12345, 2**63 - 1):
        for index in (0, 1, 2, 99, 10**6, 2**40):
            got = starts.row_seed(seed, index)
            assert isinstance(got, (int, np.integer))  # (an int64; boxed as a Python int)
            assert int(got) == row_seed_py(seed, index)
            assert 0 <= int(got) < 2**63
    assert len({int(starts.row_seed(3, i)) for i in range(1000)}) == 1000  # (no collisions among rows)


def test_splitmix_is_splitmix64():
    state = np.uint64(12345)
    s = 12345
    for _ in range(5):
        state, z = starts.splitmix(state)
        s = (s + 0x9E3779B97F4A7C15) & MASK
        assert int(state) & MASK == s and int(z) & MASK == splitmix64_py(s)  # (the bits, however boxed)
        state = np.uint64(int(state) & MASK)  # (the kernel's state is a uint64; a boxed int is retyped int64)


@pytest.mark.parametrize("name", ["panda", "kinova"])
def test_random_configurations_are_within_the_limits_and_repeatable(arms, name):
    robot, arm = arms[name]
    qs = []
    for stream in range(200):
        q = np.full(robot.nq, np.nan)
        starts.random_configuration(arm, 5, stream, q)
        again = np.full(robot.nq, np.nan)
        starts.random_configuration(arm, 5, stream, again)
        np.testing.assert_array_equal(q, again)  # a function of (seed, stream) alone
        assert np.isfinite(q).all() and robot.within_limits(q)
        robot.check_q(q, "q")  # continuous joints: unit (cos, sin) pairs
        qs.append(q)
    Q = np.array(qs)
    assert len({q.tobytes() for q in Q}) == 200
    other = np.empty(robot.nq)
    starts.random_configuration(arm, 6, 0, other)
    assert not np.array_equal(other, Q[0])  # another seed, another draw
    # uniform over each plain joint's range: 200 draws fill it (no draw clustered at one end)
    plain = arm.kind != 2
    lo, span = arm.sample_lower[plain], arm.sample_span[plain]
    u = (Q[:, arm.iq[plain]] - lo) / span
    assert (u >= 0).all() and (u < 1).all()
    assert (u.min(axis=0) < 0.05).all() and (u.max(axis=0) > 0.95).all()
    assert np.abs(u.mean(axis=0) - 0.5).max() < 0.1


@pytest.mark.parametrize("n", [1, 5, 40])
def test_ranked_is_a_stable_argsort(n):
    rng = np.random.default_rng(n)
    for trial in range(5):
        scores = rng.standard_normal(n).astype(np.float32)
        if trial % 2:
            scores = np.round(scores, 0).astype(np.float32)  # ties: the lower index first
        want = np.argsort(-scores, kind="stable")
        ranks, taken = np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=bool)
        for s in range(n):  # one rank at a time, as the restarts ask
            assert starts._ranked(scores, ranks, taken, s) == want[s]
            np.testing.assert_array_equal(ranks[:s + 1], want[:s + 1])
        ranks, taken = np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=bool)
        s = n // 2  # or several ranks at once
        assert starts._ranked(scores, ranks, taken, s) == want[s]
        np.testing.assert_array_equal(ranks[:s + 1], want[:s + 1])
        assert taken.sum() == s + 1


def test_valid_start_is_robot_check_q(arms):
    robot, arm = arms["kinova"]
    q = robot.random_configuration(1)
    assert starts.valid_start(arm, q)
    i = robot.model.joints[1].idx_q  # a continuous joint's (cos, sin)
    for change, ok in (((i, np.nan), False), ((0 + 3, np.inf), False), ((i, q[i] * (1 + 1e-8)), True)):
        bad = q.copy()
        bad[change[0]] = change[1]
        assert starts.valid_start(arm, bad) == ok
    off = q.copy()
    off[i:i + 2] *= 1.01
    assert not starts.valid_start(arm, off)
    with pytest.raises(kinik.InvalidInputError):
        robot.check_q(off, "q0")
    panda, parm = arms["panda"]
    far = panda.upper + 5.0  # outside the limits is valid: projected
    assert starts.valid_start(parm, far)
