"""Specification tests for kinik.Robot: FK, Jacobians, Hessians, configurations, bad input.

Every number is checked against an independent source: central finite
differences of Pinocchio's forward kinematics (moved along
pinocchio.integrate, so continuous joints stay on their circle), yourdfpy's
own URDF forward kinematics, the paper's printed start position, or values
built by hand.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pinocchio as pin
import pytest

import kinik

#: the papers' arm (DH, revolute), example-robot-data's Panda (fingers locked) and j2s6s200 (continuous joints)
ARMS = ["kinova_j2n6s300", "panda", "kinova"]
SEEDS = [0, 1, 2, 3]
EPS = 1e-6

Q0_PAPER = [0.0, 2.9, 1.3, 4.2, 1.4, 0.0]
P0_PAPER = np.array([-0.269895400271165, -0.232693755610215, 0.619562132325957])


@functools.lru_cache(maxsize=None)
def robot(name: str) -> kinik.Robot:
    return kinik.load(name)


def step(r: kinik.Robot, q: np.ndarray, k: int, h: float) -> np.ndarray:
    """q moved by h along tangent direction k (pinocchio.integrate, never q + dq)."""
    dq = np.zeros(r.nv)
    dq[k] = h
    return pin.integrate(r.model, q, dq)


def fd_twist(r: kinik.Robot, q: np.ndarray, reference: str, frame=None, eps: float = EPS) -> np.ndarray:
    """Central finite-difference Jacobian (6 x nv) from Pinocchio FK and log6 in the matching frame."""
    T = r.fk(q, frame)
    J = np.zeros((6, r.nv))
    for k in range(r.nv):
        Tp, Tm = r.fk(step(r, q, k, eps), frame), r.fk(step(r, q, k, -eps), frame)
        if reference == "local":  # body twist: T(q+) = T(q) exp(J dq)
            d = pin.log6(T.actInv(Tp)).vector - pin.log6(T.actInv(Tm)).vector
        elif reference == "world":  # spatial twist: T(q+) = exp(J dq) T(q)
            d = pin.log6(Tp * T.inverse()).vector - pin.log6(Tm * T.inverse()).vector
        else:  # local_world_aligned: dp/dq, and the world angular velocity
            d = np.concatenate([
                Tp.translation - Tm.translation,
                pin.log3(Tp.rotation @ T.rotation.T) - pin.log3(Tm.rotation @ T.rotation.T),
            ])
        J[:, k] = d / (2 * eps)
    return J


# ------------------------------------------------------------------ Jacobians
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("reference", ["local_world_aligned", "local", "world"])
@pytest.mark.parametrize("name", ARMS)
def test_jacobian_matches_finite_differences_of_fk(name, reference, seed):
    r = robot(name)
    q = r.random_configuration(seed)
    J = r.jacobian(q, reference=reference)
    assert J.shape == (6, r.nv)
    np.testing.assert_allclose(J, fd_twist(r, q, reference), atol=1e-6, rtol=0)


def test_jacobian_default_reference_is_local_world_aligned():
    r = robot("panda")
    q = r.random_configuration(7)
    np.testing.assert_allclose(r.jacobian(q), fd_twist(r, q, "local_world_aligned"), atol=1e-6, rtol=0)
    # and it is not one of the other two (the three really differ here)
    assert np.abs(r.jacobian(q) - r.jacobian(q, reference="local")).max() > 1e-2
    assert np.abs(r.jacobian(q) - r.jacobian(q, reference="world")).max() > 1e-2


@pytest.mark.parametrize("reference", ["local_world_aligned", "local", "world"])
@pytest.mark.parametrize("name", ARMS)
def test_jacobian_of_a_mid_chain_frame(name, reference):
    r = robot(name)
    frame = r.frame_names[len(r.frame_names) // 2]
    q = r.random_configuration(11)
    np.testing.assert_allclose(r.jacobian(q, frame=frame, reference=reference),
                               fd_twist(r, q, reference, frame=frame), atol=1e-6, rtol=0)


# ------------------------------------------------------------------- Hessians
@pytest.mark.parametrize("seed", SEEDS[:3])
@pytest.mark.parametrize("reference", ["local_world_aligned", "local", "world"])
@pytest.mark.parametrize("name", ARMS)
def test_hessian_is_derivative_of_jacobian(name, reference, seed):
    """H[:, :, k] = dJ/dq_k (locks in the column-major reordering of Pinocchio's buffer)."""
    r = robot(name)
    q = r.random_configuration(100 + seed)
    H = r.hessian(q, reference=reference)
    assert H.shape == (6, r.nv, r.nv)
    H_fd = np.zeros_like(H)
    for k in range(r.nv):
        H_fd[:, :, k] = (r.jacobian(step(r, q, k, EPS), reference=reference)
                         - r.jacobian(step(r, q, k, -EPS), reference=reference)) / (2 * EPS)
    assert np.abs(H).max() > 0.1  # not trivially zero
    np.testing.assert_allclose(H, H_fd, atol=1e-6, rtol=0)


# ------------------------------------------------------------ forward kinematics
def test_fk_of_paper_start_configuration():
    """Section 4.1 of the paper: FK(q0) of the j2n6s300, end of link 6."""
    r = kinik.load("kinova_j2n6s300")
    np.testing.assert_allclose(r.fk(Q0_PAPER).translation, P0_PAPER, atol=1e-12, rtol=0)
    np.testing.assert_allclose(r.position(Q0_PAPER), P0_PAPER, atol=1e-12, rtol=0)
    assert r.within_limits(Q0_PAPER)


def _yourdfpy_cfg(r: kinik.Robot, q: np.ndarray) -> dict[str, float]:
    """yourdfpy's configuration (one angle per joint, by name) for kinik's q; locked joints at their values."""
    angles = r.angles_from_q(q)
    cfg = {r.model.names[j]: float(angles[r.model.joints[j].idx_v]) for j in range(1, r.model.njoints)}
    cfg.update(r.locked)
    return cfg


@pytest.mark.parametrize("name", kinik.available_robots())
def test_fk_agrees_with_yourdfpy(name):
    yourdfpy = pytest.importorskip("yourdfpy")
    r = robot(name)
    u = yourdfpy.URDF.load(r.source, load_meshes=False, build_scene_graph=True)
    links = [f.name for f in r.model.frames if f.type == pin.FrameType.BODY]
    assert set(links) == set(u.link_map), "kinik and yourdfpy read different links"
    for seed in (0, 1, 2):
        q = r.random_configuration(seed)
        cfg = _yourdfpy_cfg(r, q)
        # every actuated joint of the file is set (mimic joints follow their leader in yourdfpy)
        assert set(u.actuated_joint_names) <= set(cfg)
        u.update_cfg({j: cfg[j] for j in u.actuated_joint_names})
        for link in links:
            expected = u.get_transform(link, u.base_link)
            np.testing.assert_allclose(r.fk(q, frame=link).homogeneous, expected, atol=1e-12, rtol=0,
                                       err_msg=f"{name}: link {link}")
        np.testing.assert_allclose(r.fk(q).homogeneous, u.get_transform(r.ee, u.base_link), atol=1e-12, rtol=0)


def test_fk_frame_by_index_and_name_agree():
    r = robot("panda")
    q = r.random_configuration(5)
    for i, name in enumerate(r.frame_names):
        fid = r.frame_id(name)
        assert r.frame_names[fid] == name
        np.testing.assert_array_equal(r.fk(q, frame=fid).homogeneous, r.fk(q, frame=name).homogeneous)
    assert r.frame_id(None) == r.frame_id(r.ee)


def test_fk_returns_a_copy():
    r = robot("kinova_j2n6s300")
    T = r.fk(Q0_PAPER)
    r.fk(r.random_configuration(3))
    np.testing.assert_allclose(T.translation, P0_PAPER, atol=1e-12)


# ------------------------------------------------------------- configurations
def test_q_from_angles_builds_cos_sin_pairs_by_hand():
    r = robot("kinova")
    angles = np.array([0.3, 1.9, 2.2, -2.5, 1.1, 3.0])
    q = r.q_from_angles(angles)
    # joints 1, 4, 6 are continuous: (cos, sin); 2, 3, 5 copy the angle
    expected = [math.cos(0.3), math.sin(0.3), 1.9, 2.2, math.cos(-2.5), math.sin(-2.5), 1.1, math.cos(3.0), math.sin(3.0)]
    np.testing.assert_allclose(q, expected, atol=1e-15)
    np.testing.assert_allclose(r.angles_from_q(q), angles, atol=1e-12)


@pytest.mark.parametrize("name", ARMS + ["ur5"])
def test_angles_round_trip(name):
    r = robot(name)
    rng = np.random.default_rng(4)
    for seed in range(5):
        q = r.random_configuration(seed)
        np.testing.assert_allclose(r.q_from_angles(r.angles_from_q(q)), q, atol=1e-12)
        angles = rng.uniform(-3.0, 3.0, r.nv)  # inside (-pi, pi): continuous angles come back unchanged
        np.testing.assert_allclose(r.angles_from_q(r.q_from_angles(angles)), angles, atol=1e-12)


def test_revolute_q_is_the_angles():
    r = robot("kinova_j2n6s300")
    np.testing.assert_array_equal(r.q_from_angles(Q0_PAPER), Q0_PAPER)
    np.testing.assert_array_equal(r.angles_from_q(Q0_PAPER), Q0_PAPER)


@pytest.mark.parametrize("name", kinik.available_robots())
def test_random_configurations_draw_many_at_once_within_limits(name):
    r = robot(name)
    qs = r.random_configurations(2000, 5)
    assert qs.shape == (2000, r.nq)
    for q in qs[:200]:
        assert r.within_limits(q)
        r.check_q(q)  # valid: finite, unit (cos, sin) pairs
    np.testing.assert_array_equal(qs, r.random_configurations(2000, 5))
    # uniform: each plain joint's mean near the middle of its (sampled) range
    angles = np.array([r.angles_from_q(q) for q in qs[:2000]])
    vq, vv = r.vector_indices
    lo, hi = np.where(np.isfinite(r.lower[vq]), r.lower[vq], -np.pi), np.where(np.isfinite(r.upper[vq]), r.upper[vq], np.pi)
    assert np.all(np.abs(angles[:, vv].mean(axis=0) - 0.5 * (lo + hi)) < 0.05 * (hi - lo) + 1e-12)


@pytest.mark.parametrize("name", kinik.available_robots())
def test_random_configuration_within_limits_and_repeatable(name):
    r = robot(name)
    lower, upper = r.model.lowerPositionLimit, r.model.upperPositionLimit
    qs = [r.random_configuration(seed) for seed in range(20)]
    for q in qs:
        assert q.shape == (r.nq,)
        assert np.all(q >= lower) and np.all(q <= upper)
        assert r.within_limits(q)
        r.check_q(q)  # valid: finite, unit pairs
    np.testing.assert_array_equal(r.random_configuration(3), r.random_configuration(3))
    np.testing.assert_array_equal(r.random_configuration(), r.random_configuration())
    assert not np.allclose(r.random_configuration(3), r.random_configuration(4))
    # a Generator is consumed: two draws differ, and equal the same draws from an equal Generator
    g1, g2 = np.random.default_rng(9), np.random.default_rng(9)
    a, b = r.random_configuration(g1), r.random_configuration(g1)
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(a, r.random_configuration(g2))


def test_random_configuration_unit_pairs_on_continuous_joints():
    r = robot("kinova")
    continuous = [j for j in r.model.joints[1:] if j.nq == 2]
    assert len(continuous) == 3
    angles = []
    for seed in range(50):
        q = r.random_configuration(seed)
        for j in continuous:
            c, s = q[j.idx_q : j.idx_q + 2]
            assert abs(c * c + s * s - 1.0) < 1e-12
            angles.append(math.atan2(s, c))
    # spread around the circle, not stuck near the neutral angle
    assert min(angles) < -2.0 and max(angles) > 2.0


def test_random_configuration_covers_the_range():
    r = robot("panda")
    qs = np.array([r.random_configuration(seed) for seed in range(200)])
    span = r.upper - r.lower
    assert np.all(qs.min(axis=0) < r.lower + 0.1 * span)
    assert np.all(qs.max(axis=0) > r.upper - 0.1 * span)


@pytest.mark.parametrize("name", kinik.available_robots())
def test_neutral_within_limits(name):
    r = robot(name)
    q = r.neutral()
    assert q.shape == (r.nq,)
    assert np.all(q >= r.model.lowerPositionLimit) and np.all(q <= r.model.upperPositionLimit)
    r.check_q(q)
    q[:] = 123.0  # a copy: the robot's neutral is untouched
    assert np.all(np.abs(r.neutral()) < 100)


# ------------------------------------------------------------------ bad input
def test_unknown_frame_lists_valid_frames():
    r = robot("kinova_j2n6s300")
    with pytest.raises(kinik.UnknownNameError, match=r"unknown frame 'tool99'.*'end_effector'") as info:
        r.fk(Q0_PAPER, frame="tool99")
    assert isinstance(info.value, KeyError)
    with pytest.raises(KeyError, match=r"unknown frame 999.*indices go from 0"):
        r.jacobian(Q0_PAPER, frame=999)


def test_unknown_joint_lists_valid_joints():
    r = robot("kinova_j2n6s300")
    with pytest.raises(kinik.UnknownNameError, match=r"unknown joint 'joint_7'.*'joint_1'.*'joint_6'") as info:
        r.joint_id("joint_7")
    assert isinstance(info.value, KeyError)


def test_unknown_reference_lists_valid_references():
    r = robot("kinova_j2n6s300")
    with pytest.raises(kinik.UnknownNameError, match=r"unknown reference 'global'.*'local_world_aligned'.*'local'.*'world'") as info:
        r.jacobian(Q0_PAPER, reference="global")
    assert isinstance(info.value, KeyError)
    with pytest.raises(KeyError, match="unknown reference"):
        r.hessian(Q0_PAPER, reference="LOCAL")


@pytest.mark.parametrize("bad", [[0.0] * 5, [0.0] * 7, np.zeros((6, 1)), 0.0])
def test_q_of_wrong_size(bad):
    r = robot("kinova_j2n6s300")
    with pytest.raises(kinik.InvalidInputError, match=r"nq = 6") as info:
        r.fk(bad)
    assert isinstance(info.value, ValueError)


def test_q_of_wrong_size_for_continuous_joints_hints_q_from_angles():
    r = robot("kinova")
    with pytest.raises(ValueError, match=r"nq = 9.*q_from_angles"):
        r.jacobian(np.zeros(6))


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_q_not_finite(value):
    r = robot("kinova_j2n6s300")
    q = list(Q0_PAPER)
    q[2] = value
    with pytest.raises(kinik.InvalidInputError, match="NaN or inf") as info:
        r.fk(q)
    assert isinstance(info.value, ValueError)
    with pytest.raises(ValueError, match="NaN or inf"):
        r.hessian(q)


def test_continuous_pair_not_unit():
    r = robot("kinova")
    q = r.neutral()
    q[0:2] = (0.5, 0.5)
    with pytest.raises(kinik.InvalidInputError, match=r"not a unit \(cos, sin\) pair.*j2s6s200_joint_1") as info:
        r.fk(q)
    assert isinstance(info.value, ValueError)


def test_q_from_angles_wrong_size():
    r = robot("kinova")
    with pytest.raises(kinik.InvalidInputError, match="6 finite numbers"):
        r.q_from_angles(np.zeros(9))


def test_q_complex_is_rejected_not_truncated():
    r = robot("kinova_j2n6s300")
    with pytest.raises(kinik.InvalidInputError, match="must be a vector of 6 numbers"):
        r.fk(np.array(Q0_PAPER) + 1e-3j)
