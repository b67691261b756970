"""kinik.hyperdual: log6 and the derivative of Jlog6, exact, against Pinocchio and finite differences."""

import numpy as np
import pinocchio as pin
import pytest

from kinik import hyperdual as hd


def pose(rng, angle):
    axis = rng.normal(size=3)
    return pin.exp6(np.r_[rng.normal(size=3) * 0.5, axis / np.linalg.norm(axis) * angle])


def parts(M, directions):
    """log6(M e^(e1 A) e^(e2 B)) for every direction A and unit twist B: (4, K, 6 [b], 6)."""
    A, B = hd._hat(directions.T)[:, None], hd._hat(np.eye(6))[None]
    Mh = M.homogeneous
    X = np.stack(np.broadcast_arrays(Mh + 0 * A, Mh @ A + 0 * B, Mh @ B + 0 * A, Mh @ A @ B))
    K = directions.shape[1]
    X = X.reshape(4, K * 6, 4, 4)
    return hd.log6(X[..., :3, :3], X[..., :3, 3]).reshape(4, K, 6, 6)


@pytest.mark.parametrize("angle", [0.0, 1e-7, 0.003, 0.05, 0.099, 0.101, 0.5, 1.5, 1.6, 2.5, np.pi - 1e-2])
def test_value_and_first_derivative_are_pinocchios(angle):
    rng = np.random.default_rng(int(angle * 1000))
    M = pose(rng, angle)
    L = parts(M, rng.normal(size=(6, 2)))
    np.testing.assert_allclose(L[0, 0, 0], pin.log6(M).vector, atol=1e-14)
    # e2 part, column b: Jlog6 e_b. (Below ~0.003 rad Pinocchio's own Jlog6 loses digits, to ~1e-7)
    np.testing.assert_allclose(L[2, 0].T, pin.Jlog6(M), atol=1e-12 if angle == 0 or angle > 2e-3 else 1e-6)


@pytest.mark.parametrize("angle", [0.01, 0.05, 0.099, 0.101, 0.5, 1.5, 1.6, 2.5, 3.0])
def test_second_derivative_matches_finite_differences_of_jlog6(angle):
    rng = np.random.default_rng(int(angle * 1000) + 1)
    M, D = pose(rng, angle), rng.normal(size=(6, 3))
    dJ = hd.jlog6_derivatives(M, D)
    eps = 1e-6
    for k in range(3):
        fd = (pin.Jlog6(M * pin.exp6(eps * D[:, k])) - pin.Jlog6(M * pin.exp6(-eps * D[:, k]))) / (2 * eps)
        np.testing.assert_allclose(dJ[k], fd, atol=1e-7 * max(1.0, np.abs(fd).max()))


@pytest.mark.parametrize("angle", [0.0, 1e-6, 1e-3, 0.0099, 0.0101])
def test_small_angles_use_series_without_losing_digits(angle):
    # near the identity, compare with finite differences of the hyper-dual first derivative itself
    rng = np.random.default_rng(7)
    M, D = pose(rng, angle), rng.normal(size=(6, 2))
    dJ = hd.jlog6_derivatives(M, D)
    eps = 1e-6
    for k in range(2):
        Jp = parts(M * pin.exp6(eps * D[:, k]), D)[2, 0].T
        Jm = parts(M * pin.exp6(-eps * D[:, k]), D)[2, 0].T
        np.testing.assert_allclose(dJ[k], (Jp - Jm) / (2 * eps), atol=1e-7)


def test_a_half_turn_is_reported():
    M = pin.SE3(pin.exp3(np.array([np.pi, 0, 0])), np.array([0.1, 0.2, 0.3]))
    assert hd.jlog6_derivatives(M, np.eye(6)[:, :2]) is None
