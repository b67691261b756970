"""kinik.tasks: free axes and tolerances on the pose error, pointing targets, and a posture kept in the
null space; on the kernel and on the Pinocchio path, which take the same iterates."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.errors import InvalidInputError, UnknownNameError
from kinik.residuals import make_residual
from kinik.tasks import WeightedResidual, check_shaping

BACKENDS = ("compiled", "pinocchio")


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _turned(T: np.ndarray, R: np.ndarray, world: bool = False) -> np.ndarray:
    """T with its rotation turned by R, about the target's own axes (T R) or the world's (R T)."""
    out = T.copy()
    out[:3, :3] = R @ T[:3, :3] if world else T[:3, :3] @ R
    return out


def _angle(R: np.ndarray) -> float:
    """The rotation angle of R (rad), from its trace (numpy only)."""
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


# ----------------------------------------------------------------------------- the weighted residual
@pytest.mark.parametrize("name, axes", [("pose", "target"), ("pose", "world"), ("position", "target"),
                                        ("position", "world")])
def test_the_weighted_residual_s_jacobian_is_its_finite_differences(panda, name, axes):
    rng = np.random.default_rng(3)
    q = panda.random_configuration(rng)
    T = panda.fk(panda.random_configuration(rng)).homogeneous
    n = 6 if name == "pose" else 3
    w, t, code = check_shaping(name, rng.uniform(0.2, 2.0, n), np.full(n, 1e-3), axes)
    res = WeightedResidual(make_residual(panda, T, name), w, t, code)
    F, J = (a.copy() for a in res.evaluate(q))
    eps = 1e-6
    fd = np.column_stack([(res.value(pin.integrate(panda.model, q, eps * e)) -
                           res.value(pin.integrate(panda.model, q, -eps * e))) / (2 * eps) for e in np.eye(panda.nv)])
    assert np.abs(F).min() > 0  # (every component outside its dead zone here)
    np.testing.assert_allclose(J, fd, atol=1e-7)


@pytest.mark.parametrize("name", ["pose", "position"])
def test_the_weighted_residual_s_newton_term_is_the_finite_differences_of_its_gradient(panda, name):
    """d(J_w^T F_w)/dq = J_w^T J_w + S_w."""
    rng = np.random.default_rng(4)
    q = panda.random_configuration(rng)
    T = panda.fk(panda.random_configuration(rng)).homogeneous
    n = 6 if name == "pose" else 3
    w, t, code = check_shaping(name, rng.uniform(0.2, 2.0, n), np.full(n, 1e-3), "world")
    res = WeightedResidual(make_residual(panda, T, name), w, t, code)

    def gradient(x):
        F, J = res.evaluate(x)
        return J.T @ F

    eps = 1e-6
    fd = np.column_stack([(gradient(pin.integrate(panda.model, q, eps * e)) -
                           gradient(pin.integrate(panda.model, q, -eps * e))) / (2 * eps) for e in np.eye(panda.nv)])
    F, J = (a.copy() for a in res.evaluate(q))
    np.testing.assert_allclose(J.T @ J + res.second_order(q), 0.5 * (fd + fd.T), atol=1e-6)


def test_inside_its_half_width_a_component_counts_as_zero(panda):
    q = panda.random_configuration(5)
    T = _turned(panda.fk(q).homogeneous, _rot("x", 0.03))
    w, t, code = check_shaping("pose", None, (0, 0, 0, 0.05, 0.05, 0.05), "target")
    F, J = WeightedResidual(make_residual(panda, T), w, t, code).evaluate(q)
    assert np.allclose(F, 0) and np.allclose(J[3:], 0) and not np.allclose(J[:3], 0)


# ----------------------------------------------------------------------------- free axes
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("axes", ["target", "world"])
def test_a_zero_weight_frees_that_rotation(panda, backend, axes):
    """Targets turned about their z (or the world's): reached with any spin about it, and only so."""
    rng = np.random.default_rng(6)
    for _ in range(10):
        T = panda.fk(panda.random_configuration(rng)).homogeneous
        T2 = _turned(T, _rot("z", rng.uniform(-3, 3)), world=axes == "world")
        res = kinik.solve(panda, T2, weights=(1, 1, 1, 1, 1, 0), axes=axes, backend=backend)
        Tq = panda.fk(res.q).homogeneous
        assert res.success and res.backend == backend and "weighted" in res.message
        assert np.linalg.norm(Tq[:3, 3] - T2[:3, 3]) < 1e-6
        if axes == "target":  # the tool's z axis is the target's
            assert np.linalg.norm(Tq[:3, 2] - T2[:3, 2]) < 1e-6
        else:  # R R*^T turns about the world's z: the z row of R is R*'s
            assert np.linalg.norm(Tq[2, :3] - T2[2, :3]) < 1e-6


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_free_axis_far_from_the_answer_s_spin_still_converges(kinova, backend):
    """Targets turned by nearly half a turn about the free axis: the free component stays large at the answer
    (a weighted error steps with the exact Jacobian, not LM's J_local)."""
    # (configurations and turns where every one of 21 starts failed with J_local)
    cases = [([5.76894, 2.527793, 3.420434, 1.180286, 4.376756, -4.455111], -2.445785),
             ([0.888251, 1.232665, 2.565909, -5.356528, -0.299495, -0.897998], 2.852583),
             ([3.141037, 1.562123, 4.144892, -1.814118, 5.216534, 3.160941], 2.132199),
             ([1.160666, 1.764627, 3.725173, -6.106514, -4.878921, -4.257388], 2.967607),
             ([5.120782, 4.329036, 3.118391, 4.320122, -6.235171, 2.085482], -2.377085)]
    for q, angle in cases:
        T = kinova.fk(np.array(q)).homogeneous
        T2 = _turned(T, _rot("z", angle), world=True)
        res = kinik.solve(kinova, T2, weights=(1, 1, 1, 1, 1, 0), axes="world", backend=backend)
        Tq = kinova.fk(res.q).homogeneous
        assert res.success and np.linalg.norm(Tq[:3, 3] - T2[:3, 3]) < 1e-6
        assert np.linalg.norm(Tq[2, :3] - T2[2, :3]) < 1e-6


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_target_with_play_converges_within_its_tolerance(kinova, backend):
    rng = np.random.default_rng(7)
    for _ in range(10):
        T = kinova.fk(kinova.random_configuration(rng)).homogeneous
        T2 = _turned(T, _rot("x", 0.04) @ _rot("y", -0.03))
        res = kinik.solve(kinova, T2, tolerance=(0, 0, 0, 0.05, 0.05, 0.05), backend=backend)
        Tq = kinova.fk(res.q).homogeneous
        assert res.success and np.linalg.norm(Tq[:3, 3] - T2[:3, 3]) < 1e-6
        error = pin.log3(T2[:3, :3].T @ Tq[:3, :3])
        assert np.all(np.abs(error) <= 0.05 + 1e-6)
        assert _angle(T2[:3, :3].T @ Tq[:3, :3]) == pytest.approx(res.orientation_error, abs=1e-9)


@pytest.mark.parametrize("method", kinik.solvers.METHODS)
@pytest.mark.parametrize("residual, axes", [("pose", "target"), ("pose", "world"), ("position", "target")])
def test_the_kernel_and_the_pinocchio_path_take_the_same_weighted_iterates(panda, method, residual, axes):
    rng = np.random.default_rng(8)
    T = panda.fk(panda.random_configuration(rng)).homogeneous
    q0 = panda.random_configuration(rng)
    n = 6 if residual == "pose" else 3
    options = dict(q0=q0, method=method, residual=residual, weights=rng.uniform(0.5, 1.5, n), tolerance=np.full(n, 1e-4),
                   axes=axes, restarts=0, record_path=True, max_iter=30)
    a, b = (kinik.solve(panda, T, backend=backend, **options) for backend in BACKENDS)
    assert a.backend == "compiled" and b.backend == "pinocchio"
    assert len(a.path) == len(b.path) > 2
    np.testing.assert_allclose(a.path, b.path, atol=1e-8)
    assert a.error == pytest.approx(b.error, abs=1e-9)


@pytest.mark.parametrize("axes", ["target", "world"])
def test_a_seeded_weighted_solve_starts_from_the_same_sample_on_both_paths(panda, axes):
    """The seed table is asked about what the free axes leave fixed (kinik.tasks.seed_mask), by both."""
    rng = np.random.default_rng(17)
    for _ in range(3):
        T = _turned(panda.fk(panda.random_configuration(rng)).homogeneous, _rot("z", 2.0), world=axes == "world")
        a, b = (kinik.solve(panda, T, weights=(1, 1, 1, 1, 1, 0), axes=axes, restarts=3, record_path=True,
                            backend=backend) for backend in BACKENDS)
        assert a.success and b.success
        np.testing.assert_allclose(a.path, b.path, atol=1e-8)


def test_the_seed_mask_keeps_what_a_free_rotation_leaves_fixed():
    from kinik.kernel import rules
    from kinik.tasks import seed_mask

    # (the query's entries: the target's T[i, j] at 4 i + j)
    tool = seed_mask(np.array([1, 1, 1, 1, 1, 0.0]), rules.TARGET_AXES).reshape(4, 4)
    assert (tool[:3, :3] == [[0, 0, 1]] * 3).all() and (tool[:, 3] == 1).all() and (tool[3] == 1).all()
    world = seed_mask(np.array([1, 0, 1, 1, 1, 0.0]), rules.WORLD_AXES).reshape(4, 4)
    assert (world[:3, :3] == [[0, 0, 0], [0, 0, 0], [1, 1, 1]]).all() and world[1, 3] == 0 and world[0, 3] == 1
    none = seed_mask(np.array([1, 1, 1, 0, 1, 0.0]), rules.TARGET_AXES).reshape(4, 4)
    assert not none[:3, :3].any() and none[:3, 3].all()


def test_pointing_puts_the_tool_axis_along_the_direction(panda):
    rng = np.random.default_rng(9)
    for tool_axis, k in (("z", 2), ("x", 0)):
        T = panda.fk(panda.random_configuration(rng)).homogeneous
        axis = T[:3, k] * 2.0  # (a reachable direction, not normalised)
        target = kinik.pointing(T[:3, 3], axis, tool_axis=tool_axis)
        assert np.allclose(target.pose[:3, k], axis / 2.0) and np.allclose(np.linalg.det(target.pose[:3, :3]), 1)
        res = kinik.solve(panda, target)
        Tq = panda.fk(res.q).homogeneous
        assert res.success and np.linalg.norm(Tq[:3, 3] - T[:3, 3]) < 1e-6
        assert np.linalg.norm(Tq[:3, k] - axis / 2.0) < 1e-6


@pytest.mark.parametrize("options, error, words", [
    (dict(weights=(1, 1, 1)), InvalidInputError, "6 finite numbers"),
    (dict(weights=(1, 1, 1, 1, 1, -1)), InvalidInputError, ">= 0"),
    (dict(weights=(0, 0, 0, 0, 0, 0)), InvalidInputError, "some axis"),
    (dict(weights=(1, 1, 1, 1, 1, np.nan)), InvalidInputError, "finite"),
    (dict(tolerance="wide"), InvalidInputError, "tolerance"),
    (dict(weights=(1, 1, 1, 1, 1, 0), axes="tool"), UnknownNameError, "target"),
    (dict(weights=(1, 1, 1, 1, 1, 0), residual="matrix"), InvalidInputError, "residual='pose'"),
    (dict(posture=np.zeros(3)), InvalidInputError, "posture"),
    (dict(posture=np.zeros(7), objective="limits"), InvalidInputError, "not both"),
    (dict(objective="comfort"), UnknownNameError, "limits"),
])
def test_bad_task_options_are_refused_saying_what_to_give(panda, options, error, words):
    T = panda.fk(panda.neutral()).homogeneous
    with pytest.raises(error, match=words):
        kinik.solve(panda, T, **options)


def test_a_position_takes_three_weights_or_six_without_orientation(panda):
    p = panda.fk(panda.random_configuration(10)).translation
    assert kinik.solve(panda, p, weights=(1, 1, 0)).success
    with pytest.raises(InvalidInputError, match="no orientation"):
        kinik.solve(panda, p, weights=(1, 1, 1, 1, 0, 0))


def test_a_pointing_target_carries_its_own_weights(panda):
    target = kinik.pointing((0.4, 0.0, 0.4), (0, 0, -1))
    with pytest.raises(InvalidInputError, match="its own weights"):
        kinik.solve(panda, target, weights=(1, 1, 1, 1, 1, 1))


# ----------------------------------------------------------------------------- posture
def _distance(q, ref):
    return float(np.linalg.norm(q - ref))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_posture_brings_a_redundant_arm_nearer_without_leaving_the_task(panda, backend):
    rng = np.random.default_rng(11)
    ref = panda.neutral()
    plain, kept = [], []
    for _ in range(8):
        p = panda.fk(panda.random_configuration(rng)).translation
        a = kinik.solve(panda, p, backend=backend)
        b = kinik.solve(panda, p, posture=ref, backend=backend)
        assert a.success and b.success and b.position_error < 1e-6
        start, end = b.objective
        assert type(start) is float and type(end) is float  # (plain floats: they print as numbers)
        assert end <= start and end == pytest.approx(0.5 * _distance(b.q, ref) ** 2, rel=1e-12)
        plain.append(_distance(a.q, ref))
        kept.append(_distance(b.q, ref))
    assert np.mean(kept) < 0.75 * np.mean(plain)


@pytest.mark.parametrize("backend", BACKENDS)
def test_without_q0_a_posture_returns_the_nearest_of_several_refined_answers(panda, backend):
    """The posture's own start is one of the answers compared, so the answer is never farther than it; on
    some targets another start's answer is nearer, and the solve returns that one."""
    rng = np.random.default_rng(31)
    ref = panda.neutral()
    nearer = 0
    for _ in range(12):
        p = panda.fk(panda.random_configuration(rng)).translation
        best = kinik.solve(panda, p, posture=ref, backend=backend)
        alone = kinik.solve(panda, p, posture=ref, backend=backend, restarts=0)  # (the posture's start only)
        assert best.success and best.position_error < 1e-6 and alone.starts == 1
        assert best.starts >= kinik.solvers.OBJECTIVE_ANSWERS  # (it ran on past the first convergence)
        if alone.success:
            # (answers are compared refined to NULL_REL_COMPARE: two that end in one minimum tie to that)
            assert best.objective[1] <= alone.objective[1] * (1 + kinik.kernel.rules.NULL_REL_COMPARE)
            nearer += best.objective[1] < 0.9 * alone.objective[1]
        assert best.objective[1] == pytest.approx(0.5 * _distance(best.q, ref) ** 2, rel=1e-12)
    assert nearer >= 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_answer_kept_is_refined_on_past_the_comparison_s_precision(panda, backend):
    """The answers are compared refined to NULL_REL_COMPARE; the one kept is refined on to NULL_REL, so that
    refining it again from there gains next to nothing."""
    rng = np.random.default_rng(34)
    ref = panda.neutral()
    gains = []
    for _ in range(12):
        p = panda.fk(panda.random_configuration(rng)).translation
        res = kinik.solve(panda, p, posture=ref, backend=backend)
        again = kinik.solve(panda, p, q0=res.q, posture=ref, restarts=0, backend=backend)
        assert again.objective[0] == pytest.approx(res.objective[1], rel=1e-9)
        gains.append(1 - again.objective[1] / res.objective[1])
    assert max(gains) < 0.1 * kinik.kernel.rules.NULL_REL_COMPARE


def test_with_q0_a_posture_refines_the_first_answer_only(panda):
    """A q0 (a controller's current configuration) keeps the answer near it: no other start is tried."""
    q = panda.random_configuration(32)
    p = panda.fk(q).translation
    res = kinik.solve(panda, p, q0=q + 0.05, posture=panda.neutral())
    assert res.success and res.starts == 1 and res.objective[1] < res.objective[0]


def test_without_q0_both_paths_take_the_same_iterates_from_the_posture(panda):
    rng = np.random.default_rng(33)
    for _ in range(4):
        p = panda.fk(panda.random_configuration(rng)).translation
        a, b = (kinik.solve(panda, p, posture=panda.neutral(), backend=backend, restarts=0) for backend in BACKENDS)
        assert a.starts == b.starts == 1
        np.testing.assert_allclose(a.q, b.q, atol=1e-8)
        np.testing.assert_allclose(a.objective, b.objective, rtol=1e-8, atol=1e-12)


def test_the_kernel_and_the_pinocchio_path_end_the_null_space_phase_at_the_same_q(panda):
    rng = np.random.default_rng(12)
    for residual in ("pose", "position"):
        T = panda.fk(panda.random_configuration(rng)).homogeneous
        q0 = panda.random_configuration(rng)
        a, b = (kinik.solve(panda, T, q0=q0, residual=residual, posture=panda.neutral(), backend=backend,
                            restarts=0) for backend in BACKENDS)
        if a.success:
            assert a.objective[1] < a.objective[0]
        np.testing.assert_allclose(a.q, b.q, atol=1e-8)
        np.testing.assert_allclose(a.objective, b.objective, rtol=1e-8, atol=1e-12)


def test_objective_limits_stays_near_the_middle_of_the_limits_and_a_zero_weight_frees_a_joint(panda):
    rng = np.random.default_rng(13)
    mid = 0.5 * (panda.lower + panda.upper)
    half = 0.5 * (panda.upper - panda.lower)
    p = panda.fk(panda.random_configuration(rng)).translation
    res = kinik.solve(panda, p, objective="limits")
    assert res.success
    assert res.objective[1] == pytest.approx(0.5 * np.sum(((res.q - mid) / half) ** 2), rel=1e-12)
    weights = np.ones(panda.nv)
    weights[0] = 0.0
    res = kinik.solve(panda, p, objective=kinik.Posture(panda.neutral(), weights))
    assert res.success
    assert res.objective[1] == pytest.approx(0.5 * np.sum((res.q - panda.neutral())[1:] ** 2), rel=1e-12)


def test_a_posture_with_locked_joints_keeps_them_and_reduces_the_objective(panda):
    p = panda.fk(panda.random_configuration(14)).translation
    name = panda.model.names[2]
    res = kinik.solve(panda, p, posture=panda.neutral(), locked={name: 0.3})
    assert res.success and res.q[1] == pytest.approx(0.3) and res.objective[1] <= res.objective[0]
    assert res.starts >= kinik.solvers.OBJECTIVE_ANSWERS  # (no q0: the reduced solve compares answers too)


def test_a_posture_and_constraints_are_refused_together(panda):
    with pytest.raises(InvalidInputError, match="not both"):
        kinik.solve(panda, (0.4, 0.0, 0.4), posture=panda.neutral(), constraints=[kinik.Plane((0, 0, 1), 0.4)])


def test_solve_many_weighs_every_row_alike(kinova):
    rng = np.random.default_rng(16)
    targets = np.array([_turned(kinova.fk(kinova.random_configuration(rng)).homogeneous, _rot("z", a), world=True)
                        for a in rng.uniform(-3, 3, 12)])
    batch = kinik.solve_many(kinova, targets, weights=(1, 1, 1, 1, 1, 0), axes="world", workers=2)
    assert batch.success.all()
    for q, T in zip(batch.q, targets):
        Tq = kinova.fk(q).homogeneous
        assert np.linalg.norm(Tq[:3, 3] - T[:3, 3]) < 1e-6 and np.linalg.norm(Tq[2, :3] - T[2, :3]) < 1e-6
    plain = kinik.solve_many(kinova, targets, workers=2)
    assert not plain.success.all()  # (the full poses, turned about z: most out of reach)


# ----------------------------------------------------------------------------- a preferred orientation
@pytest.mark.parametrize("backend", BACKENDS)
def test_preferring_reaches_the_position_and_turns_the_frame_to_a_reachable_orientation(panda, backend):
    rng = np.random.default_rng(18)
    for _ in range(4):
        q_true = panda.random_configuration(rng)
        T = panda.fk(q_true).homogeneous
        start = np.clip(q_true + rng.uniform(-0.15, 0.15, panda.nq), panda.lower, panda.upper)
        res = kinik.solve(panda, kinik.preferring(T[:3, 3], T[:3, :3]), q0=start, backend=backend)
        Tq = panda.fk(res.q).homogeneous
        assert res.success and np.linalg.norm(Tq[:3, 3] - T[:3, 3]) < 1e-6
        assert _angle(T[:3, :3].T @ Tq[:3, :3]) < 1e-5 < _angle(T[:3, :3].T @ panda.fk(start).rotation)
        assert res.objective[1] < res.objective[0]


def test_an_unreachable_preferred_orientation_is_approached_on_both_paths_alike(panda):
    rng = np.random.default_rng(19)
    for _ in range(4):
        T = panda.fk(panda.random_configuration(rng))
        R = T.rotation @ pin.exp3(rng.normal(0.0, 0.6, 3))
        a, b = (kinik.solve(panda, kinik.preferring(T.translation, R), backend=backend) for backend in BACKENDS)
        assert a.success and b.success and a.position_error < 1e-6
        np.testing.assert_allclose(a.q, b.q, atol=1e-8)
        start, end = a.objective
        assert end <= start
        assert end == pytest.approx(0.5 * _angle(R.T @ panda.fk(a.q).rotation) ** 2, rel=1e-9, abs=1e-15)


def test_a_free_spin_can_prefer_an_orientation_too(panda):
    """A pointing target (the tool's z fixed, its spin free) with an Orientation: the spin turns towards it."""
    rng = np.random.default_rng(20)
    T = panda.fk(panda.random_configuration(rng)).homogeneous
    spin = _turned(T, _rot("z", 0.3))  # the preferred rotation: T's turned about the tool's z
    a, b = (kinik.solve(panda, T, weights=(1, 1, 1, 1, 1, 0), objective=kinik.Orientation(spin), backend=backend)
            for backend in BACKENDS)
    np.testing.assert_allclose(a.q, b.q, atol=1e-8)
    Tq = panda.fk(a.q).homogeneous
    plain = panda.fk(kinik.solve(panda, T, weights=(1, 1, 1, 1, 1, 0)).q).homogeneous
    assert a.success and np.linalg.norm(Tq[:3, 2] - T[:3, 2]) < 1e-6
    assert _angle(spin[:3, :3].T @ Tq[:3, :3]) < 0.5 * _angle(spin[:3, :3].T @ plain[:3, :3])
    assert a.objective[1] < a.objective[0]


@pytest.mark.parametrize("objective, words", [
    (kinik.Orientation(np.ones((3, 3))), "rotation matrix"),
    (kinik.Orientation(np.eye(3), weight=0.0), "weight must be"),
    (kinik.Orientation("up"), "rotation"),
])
def test_a_bad_orientation_objective_is_refused(panda, objective, words):
    with pytest.raises(InvalidInputError, match=words):
        kinik.solve(panda, (0.4, 0.0, 0.4), objective=objective)
    with pytest.raises(InvalidInputError, match="its own objective"):
        kinik.solve(panda, kinik.preferring((0.4, 0.0, 0.4), np.eye(3)), posture=panda.neutral())


# ----------------------------------------------------------------------------- the manipulability
def _yoshikawa(robot, q) -> float:
    """sqrt(det(J J^T)) of the end frame's Jacobian, from Pinocchio directly."""
    J = robot.jacobian(q)
    return float(np.sqrt(np.linalg.det(J @ J.T)))


def test_the_manipulability_s_gradient_is_its_finite_differences(panda, kinova):
    from kinik.tasks import _manipulability

    for robot, seed in ((panda, 1), (kinova, 2)):
        q = robot.random_configuration(seed)
        m, grad = _manipulability(robot, q, robot.frame_id(), gradient=True)
        assert m == pytest.approx(_yoshikawa(robot, q), rel=1e-9)
        eps = 1e-6
        fd = [(np.log(_yoshikawa(robot, q + eps * e)) - np.log(_yoshikawa(robot, q - eps * e))) / (2 * eps)
              for e in np.eye(robot.nv)]
        np.testing.assert_allclose(grad, fd, atol=1e-6)


def test_objective_manipulability_raises_it_without_leaving_the_task(panda):
    rng = np.random.default_rng(21)
    raised = []
    for _ in range(6):
        p = panda.fk(panda.random_configuration(rng)).translation
        a, b = (kinik.solve(panda, p, objective="manipulability", backend=backend) for backend in BACKENDS)
        np.testing.assert_allclose(a.q, b.q, atol=1e-8)
        assert a.success and a.position_error < 1e-6
        assert a.objective[1] == pytest.approx(0.5 / _yoshikawa(panda, a.q) ** 2, rel=1e-8)
        raised.append(_yoshikawa(panda, a.q) / _yoshikawa(panda, kinik.solve(panda, p).q))
    assert np.median(raised) > 1.2


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_null_space_phase_never_leaves_an_answer_in_collision(panda, backend):
    """A posture pulls the arm back towards its home through the table and itself: a refined q that coal
    finds in collision goes back to the task's first answer (which is clear)."""
    rng = np.random.default_rng(22)
    scene = kinik.Scene([kinik.HalfSpace((0, 0, 1), 0.0), kinik.Sphere(0.12, (0.3, 0.0, 0.45))])
    solved = 0
    for _ in range(8):
        q = panda.random_configuration(rng)
        if panda.in_collision(q, scene, self_collision=True, margin=0.01):
            continue
        res = kinik.solve(panda, panda.fk(q).translation, posture=panda.neutral(), scene=scene, self_collision=True,
                          margin=0.01, backend=backend)
        if res.success:
            solved += 1
            assert not panda.in_collision(res.q, scene, self_collision=True, margin=0.01)
            assert res.objective[1] <= res.objective[0] and res.position_error < 1e-6
    assert solved >= 4  # (the check above ran)


def test_solve_many_takes_pointing_targets_as_solve_takes_each(panda):
    """Rows made by kinik.pointing (the same weights): each row's answer is kinik.solve's for that target."""
    Ts = [panda.fk(q).homogeneous for q in panda.random_configurations(4, 3)]
    targets = [kinik.pointing(T[:3, 3], T[:3, 2]) for T in Ts]
    batch = kinik.solve_many(panda, targets)
    for i, target in enumerate(targets):
        alone = kinik.solve(panda, target)
        assert batch.success[i] and alone.success
        np.testing.assert_array_equal(batch.q[i], alone.q)
        np.testing.assert_allclose(panda.fk(batch.q[i]).translation, Ts[i][:3, 3], atol=1e-9)
        assert panda.fk(batch.q[i]).rotation[:, 2] @ Ts[i][:3, 2] == pytest.approx(1.0, abs=1e-9)  # (the axis)


def test_functions_without_free_axes_refuse_pointing_and_preferring_targets_saying_what_to_give(panda):
    T = panda.fk(panda.neutral()).homogeneous
    pointed, preferred = kinik.pointing(T[:3, 3], T[:3, 2]), kinik.preferring(T[:3, 3], T[:3, :3])
    q0 = panda.neutral()
    for call, what in ((lambda t: kinik.solve_all(panda, t), "solve_all"),
                       (lambda t: kinik.trajectory.line(panda, t, q0), "trajectory.line"),
                       (lambda t: kinik.solve(panda, t, q0, prefer="nearest"), "prefer='nearest'")):
        with pytest.raises(InvalidInputError, match=f"{what} takes .* not a kinik.pointing target.*target.pose"):
            call(pointed)
        with pytest.raises(InvalidInputError, match=f"{what} takes .* not a kinik.preferring target.*target.position"):
            call(preferred)
    about_x = kinik.pointing(T[:3, 3], T[:3, 0], tool_axis="x")  # (its free rotation: another weight)
    for targets, words in (([pointed, T], "mixes kinik.pointing targets with others"),
                           ([preferred], "no kinik.preferring targets"), ([pointed, about_x], "different weights")):
        with pytest.raises(InvalidInputError, match=words):
            kinik.solve_many(panda, targets)
    with pytest.raises(InvalidInputError, match="give no weights= or axes="):
        kinik.solve_many(panda, [pointed], weights=[1] * 6)
