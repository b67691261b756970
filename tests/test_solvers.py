"""kinik.solve: every method on every residual, limits, convergence rates, results and bad input.

Success is always judged here from the returned q with Pinocchio's FK, never from
the solver's own claim.
"""

import inspect
import itertools
import numpy as np
import pinocchio as pin
import pytest

import kinik
import kinik.solvers as solvers
from kinik.seeds import SeedTable
from kinik import InvalidInputError, UnknownNameError, compiled

METHODS = ["levenberg-marquardt", "gauss-newton", "newton", "newton-raphson"]
RESIDUALS = ["position", "pose", "matrix"]
TOL = 1e-8  # asked of the solver; the check below is 1e-6


@pytest.fixture(scope="module")
def robots():
    return {name: kinik.load(name) for name in ("kinova_j2n6s300", "panda", "kinova")}


def distance(robot, q, target, residual):
    """Independent error: position distance (m), or |log6(T(q)^-1 T*)| for poses."""
    T = robot.fk(q)
    if residual == "position":
        return float(np.linalg.norm(T.translation - target.translation))
    return float(np.linalg.norm(pin.log6(T.actInv(target)).vector))


def on_circle(robot, q):
    """Continuous joints' (cos, sin) pairs are unit vectors."""
    return all(abs(np.hypot(*q[robot.model.joints[j].idx_q:][:2]) - 1) < 1e-9 for j in robot._continuous)


@pytest.mark.parametrize("robot_name,n", [("kinova_j2n6s300", 300), ("panda", 300), ("kinova", 60)])
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("residual", RESIDUALS)
def test_every_method_and_residual_reaches_random_reachable_targets(robots, robot_name, n, method, residual):
    robot = robots[robot_name]
    ok, limits_kept, circles_kept = 0, True, True
    for i in range(n):
        target = robot.fk(robot.random_configuration(10_000 + i))
        goal = target.translation if residual == "position" else target
        res = kinik.solve(robot, goal, method=method, residual=residual, tol=TOL, restarts=100, rng=i)
        ok += distance(robot, res.q, target, residual) < 1e-6
        limits_kept &= all(robot.within_limits(q, tol=0.0) for q in res.path)
        circles_kept &= all(on_circle(robot, q) for q in res.path)
    assert ok >= 0.99 * n, f"{method}/{residual} on {robot_name}: {ok}/{n} reached"
    assert limits_kept, "an iterate left the joint limits"
    assert circles_kept, "a continuous joint left its circle"


def test_default_residual_is_pose_for_a_pose_and_position_for_a_point(robots):
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(2))
    assert kinik.solve(robot, T).residual == "pose"
    assert kinik.solve(robot, T.translation).residual == "position"
    assert kinik.solve(robot, T.homogeneous).residual == "pose"


def test_a_4x4_target_is_the_same_as_its_se3(robots):
    robot = robots["kinova_j2n6s300"]
    T = robot.fk(robot.random_configuration(3))
    a = kinik.solve(robot, T, q0=robot.neutral())
    b = kinik.solve(robot, T.homogeneous, q0=robot.neutral())
    np.testing.assert_allclose(a.q, b.q, atol=1e-12)


def _errors_to_solution(robot, path, q_star):
    return np.array([np.linalg.norm(pin.difference(robot.model, q_star, q)) for q in path])


@pytest.mark.parametrize("residual", ["matrix", "pose"])
def test_exact_newton_converges_quadratically_where_gauss_newton_is_linear(robots, residual):
    # a non-zero-residual problem: a pose the arm with two joints locked cannot reach;
    # F = the papers' 12-entry matrix residual, or log6. Newton's Hessian has the term sum F_i d2F_i,
    # which Gauss-Newton drops: near the solution Newton's error squares, Gauss-Newton's shrinks by a factor.
    arm = robots["kinova_j2n6s300"].lock({"joint_5": 0.7, "joint_6": -0.3})
    target = robots["kinova_j2n6s300"].fk(robots["kinova_j2n6s300"].random_configuration(3))
    start = arm.random_configuration(5)
    newton = kinik.solve(arm, target, q0=start, method="newton", residual=residual, tol=1e-14, max_iter=200,
                         restarts=0, record_path=True)
    gn = kinik.solve(arm, target, q0=start, method="gauss-newton", residual=residual, tol=1e-14, max_iter=200,
                     restarts=0, record_path=True)
    assert newton.error > 0.1 and abs(newton.error - gn.error) < 1e-6  # same local minimum, F != 0 there
    e = _errors_to_solution(arm, newton.path, newton.q)
    window = [k for k in range(len(e) - 1) if 1e-7 < e[k] < 1e-2]
    assert len(window) >= 2
    ratios = [e[k + 1] / e[k] ** 2 for k in window]
    assert max(ratios) < 10, f"Newton: e_k+1 / e_k^2 = {ratios}"
    e = _errors_to_solution(arm, gn.path, newton.q)
    window = [k for k in range(len(e) - 1) if 1e-5 < e[k] < 1e-2]
    linear = [e[k + 1] / e[k] for k in window]
    assert len(linear) >= 3 and min(linear) > 0.05, f"Gauss-Newton: e_k+1 / e_k = {linear}"


def test_unreachable_target_returns_best_iterate_and_says_so(robots):
    robot = robots["kinova_j2n6s300"]
    far = np.array([2.0, 0.0, 0.5])  # 2 m away: beyond the arm's ~1 m reach
    for method in METHODS:
        res = kinik.solve(robot, far, method=method, restarts=2, rng=0, record_path=True)
        assert not res.success
        assert res.message and res.message != "converged"
        # the best iterate: no iterate of the returned run is better than the returned q
        assert res.error <= min(res.errors) + 1e-9
        assert res.position_error == pytest.approx(np.linalg.norm(robot.position(res.q) - far), abs=1e-12)
        assert res.position_error > 0.9


def test_result_fields_agree_with_an_independent_fk(robots):
    robot = robots["panda"]
    q_target = robot.random_configuration(11)
    T = robot.fk(q_target)
    q0 = np.clip(q_target + 0.1, robot.lower, robot.upper)  # near: one start converges
    res = kinik.solve(robot, T, q0=q0, tol=1e-10, restarts=0, record_path=True)
    assert res.success and res.message == "converged"
    np.testing.assert_array_equal(res.path[0], q0)
    np.testing.assert_array_equal(res.path[-1], res.q)
    assert len(res.path) == res.iterations + 1 == len(res.errors)
    Tq = robot.fk(res.q)
    assert res.position_error == pytest.approx(np.linalg.norm(Tq.translation - T.translation), abs=1e-15)
    assert res.orientation_error == pytest.approx(np.linalg.norm(pin.log3(Tq.rotation.T @ T.rotation)), abs=1e-12)
    assert res.error < 1e-10 and res.time > 0 and res.method == "levenberg-marquardt" and res.residual == "pose"
    assert res.iterations_total >= res.iterations and res.starts == 1
    assert res.multipliers.shape == (0,) and res.constraint_violation == 0.0  # no constraints


def test_max_iter_stops_and_reports(robots):
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(12))
    res = kinik.solve(robot, T, q0=robot.neutral(), max_iter=1, restarts=0)
    assert not res.success and res.message == "max_iter" and res.iterations == 1
    res = kinik.solve(robot, T, q0=robot.neutral(), max_iter=1, restarts=3)
    assert res.message == "max_iter (the best of 4 starts)" and res.starts == 4 and res.iterations_total == 4


def test_restarts_are_repeatable_and_bounded_by_timeout(robots):
    robot = robots["kinova_j2n6s300"]
    far = np.array([2.0, 0.0, 0.5])
    a = kinik.solve(robot, far, restarts=5, rng=7)
    b = kinik.solve(robot, far, restarts=5, rng=7)
    c = kinik.solve(robot, far, restarts=5)  # default: seed 0, repeatable too
    d = kinik.solve(robot, far, restarts=5)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(c.q, d.q)
    assert a.starts == 6
    res = kinik.solve(robot, far, restarts=10**6, timeout=0.02)  # (a million starts: the clock stops it first)
    assert not res.success and res.message.startswith("timeout") and 1 < res.starts < 10**6 + 1


def test_a_first_solve_does_not_spend_its_timeout_on_building_the_seed_table(monkeypatch):
    monkeypatch.setenv("KINIK_CACHE_DIR", "")  # (no disk cache: the table is built, not read)
    robot = kinik.load("kinova_j2n6s300")  # a fresh robot: no seed table yet (its build takes ~0.5 s)
    T = robot.fk(robot.random_configuration(3))
    res = kinik.solve(robot, T, timeout=0.005)
    assert res.success and res.message == "converged" and res.setup_time > 0.0  # (the build: setup, not time)


@pytest.mark.parametrize("method", METHODS)
def test_solve_leaves_its_target_and_q0_unchanged(robots, method):
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(5))
    q0 = robot.random_configuration(6)
    T_before, q0_before = T.homogeneous.copy(), q0.copy()
    kinik.solve(robot, T, q0=q0, method=method, restarts=2)
    np.testing.assert_array_equal(T.homogeneous, T_before)
    np.testing.assert_array_equal(q0, q0_before)
    for backend in ("compiled", "pinocchio"):
        at = kinik.solve(robot, robot.fk(q0), q0=q0, method=method, backend=backend)  # converged at iteration 0
        assert at.success and at.iterations == 0 and at.q is not q0
        np.testing.assert_array_equal(at.q, q0)
        at.q[:] = 0.0  # ... a copy, the caller's own: writing it leaves q0 as it was
        np.testing.assert_array_equal(q0, q0_before)
        nearest = robot.seed_table().nearest(T)
        seeded = kinik.solve(robot, robot.fk(nearest), method=method, backend=backend, record_path=True)
        np.testing.assert_array_equal(seeded.path[0], nearest)
        seeded.q[:] = 0.0  # writing the answer leaves the table as it was
        np.testing.assert_array_equal(robot.seed_table().nearest(T), nearest)


def test_q0_none_starts_from_the_seed_table(robots):
    robot = robots["kinova_j2n6s300"]
    for i in range(5):
        T = robot.fk(robot.random_configuration(21 + i))
        res = kinik.solve(robot, T, restarts=0, record_path=True)  # one start: the nearest sample's
        np.testing.assert_array_equal(res.path[0], robot.seed_table().nearest(T))
        assert res.starts == 1 and len(res.path) > 1


def test_restarts_after_the_seed_try_the_next_clusters_then_random_draws(robots):
    robot = robots["kinova_j2n6s300"]
    table = robot.seed_table()
    seen = set()
    for i in range(60):
        T = robot.fk(robot.random_configuration(700 + i))
        candidates = list(table.candidates(T, 1 + solvers.SEED_RESTARTS + solvers.PATIENT_SEEDS))
        np.testing.assert_array_equal(candidates[0], table.nearest(T))
        assert len({c.tobytes() for c in candidates}) == len(candidates)  # one per cluster: all different
        res = kinik.solve(robot, T, rng=0, record_path=True)
        assert res.success
        if res.starts > 1:  # the winning run began at the start-th candidate, or at a random draw after them
            seen.add(res.starts <= len(candidates))
            if res.starts <= len(candidates):
                np.testing.assert_array_equal(res.path[0], candidates[res.starts - 1])
    assert True in seen  # some target needed a restart from the table


def bench_target(robot, index):
    """The benchmark's index-th target (bench: seed 0)."""
    rng = np.random.default_rng(0)
    return robot.fk([robot.random_configuration(rng) for _ in range(index + 1)][index])


@pytest.mark.parametrize("name,index", [("kinova_j2n6s300", 944), ("panda", 322), ("panda", 958)])
def test_hard_targets_are_reached_by_patient_restarts(robots, name, index):
    # benchmark targets that neither the nearest sample nor the next, quickly abandoned, candidates
    # reach: later starts, never abandoned early, do (their solutions lie near a joint limit or a singularity)
    robot = robots[name]
    res = kinik.solve(robot, bench_target(robot, index))
    assert res.success and res.starts > 1 + solvers.SEED_RESTARTS  # a patient start won
    assert robot.within_limits(res.q)


def test_with_q0_restarts_are_random_draws_in_order_on_the_pinocchio_path(robots):
    robot = robots["kinova_j2n6s300"]
    far = np.array([2.0, 0.0, 0.5])  # out of reach: every start fails; the best is returned
    res = kinik.solve(robot, far, q0=robot.neutral(), restarts=3, rng=0, record_path=True, backend="pinocchio")
    rng = np.random.default_rng(0)
    draws = [robot.neutral()] + [robot.random_configuration(rng) for _ in range(3)]
    assert res.starts == 4 and any(np.array_equal(res.path[0], d) for d in draws)


def test_compiled_restarts_are_seeded_draws_within_the_limits(robots):
    robot = robots["panda"]
    far = np.array([2.0, 0.0, 0.5])
    a = kinik.solve(robot, far, q0=robot.neutral(), restarts=6, rng=3, record_path=True)
    b = kinik.solve(robot, far, q0=robot.neutral(), restarts=6, rng=3, record_path=True)
    c = kinik.solve(robot, far, q0=robot.neutral(), restarts=6, rng=4, record_path=True)
    assert a.backend == "compiled" and a.starts == 7
    np.testing.assert_array_equal(a.q, b.q)  # the same seed, the same draws
    assert not np.array_equal(a.path[0], c.path[0]) or not np.array_equal(a.q, c.q)
    assert robot.within_limits(a.path[0]) and robot.within_limits(a.q)


@pytest.mark.parametrize("name", ["panda", "kinova"])  # kinova: continuous joints (cos, sin)
def test_seed_table_samples_lie_within_the_limits_and_match_their_poses(robots, name):
    robot = robots[name]
    table = robot.seed_table()
    assert table.q.shape == (100_000, robot.nq)
    assert np.all(table.q >= robot.lower) and np.all(table.q <= robot.upper)
    for j in robot._continuous:
        i = robot.model.joints[j].idx_q
        np.testing.assert_allclose(np.hypot(table.q[:, i], table.q[:, i + 1]), 1.0, atol=1e-12)
    positions, rotations = table.positions, table.rotations
    for k in range(0, 100_000, 9973):  # the stored poses are the samples' FK
        T = robot.fk(table.q[k])
        np.testing.assert_allclose(positions[k], T.translation, atol=1e-6)  # (stored as float32)
        np.testing.assert_allclose(rotations[k], T.rotation, atol=1e-6)


@pytest.mark.parametrize("name", ["panda", "kinova"])
def test_seed_table_finds_each_sample_from_its_own_pose(robots, name):
    # without the conditioning terms: a sample joins the cluster whose centre scores best against its pose,
    # and nothing scores better than distance 0, so the two-level search must return the sample itself
    robot = robots[name]
    table = SeedTable(robot, n=20_000, manipulability_weight=0.0, limit_weight=0.0)
    for k in range(7, 20_000, 997):
        np.testing.assert_array_equal(table.nearest(robot.fk(table.q[k])), table.q[k])


def log_manipulability(robot, q):
    J = robot.jacobian(q, reference="local")
    return 0.5 * np.linalg.slogdet(J @ J.T)[1]


def log_margin(robot, q):
    # over the joints with finite limits that are plain angles or lengths (not a continuous joint's cos, sin)
    iq = [j.idx_q for j in robot.model.joints[1:] if j.nq == j.nv == 1
          and np.isfinite(robot.lower[j.idx_q]) and np.isfinite(robot.upper[j.idx_q])]
    u = (q[iq] - robot.lower[iq]) / (robot.upper[iq] - robot.lower[iq])
    return np.log(np.minimum(u, 1 - u).min())


def conditioning(robot, table, q):
    return table.m * log_manipulability(robot, q) + table.l * log_margin(robot, q)


@pytest.mark.parametrize("name", ["panda", "kinova"])
def test_seed_table_score_is_pose_distance_plus_conditioning(robots, name):
    # score(s) = -|p_s - p*|^2 - w (3 - tr(R_s^T R*)) + m log manip(q_s) + l log margin(q_s): from a sample's
    # own pose, the answer scores at least as well as that sample (distance 0, same cluster), both
    # recomputed here from FK, J and the limits
    robot = robots[name]
    table = robot.seed_table()
    assert table.m > 0 and table.l > 0  # (the defaults)
    for k in range(7, 100_000, 4999):
        T = robot.fk(table.q[k])
        assert table.log_manipulability[k] == pytest.approx(log_manipulability(robot, table.q[k]), abs=1e-9)
        assert np.log(table.limit_margin[k]) == pytest.approx(log_margin(robot, table.q[k]), abs=1e-9)
        s = table.nearest(T)
        Ts = robot.fk(s)
        score = (-np.sum((Ts.translation - T.translation) ** 2) - table.w * (3 - np.trace(Ts.rotation.T @ T.rotation))
                 + conditioning(robot, table, s))
        assert score >= conditioning(robot, table, table.q[k]) - 1e-6  # (the table scores in float32)


@pytest.mark.parametrize("kwargs", [dict(n=0), dict(clusters=0), dict(n=2.5), dict(orientation_weight=-1.0),
                                    dict(manipulability_weight=float("nan")), dict(limit_weight=-0.1)])
def test_seed_table_rejects_bad_sizes_and_weights(robots, kwargs):
    with pytest.raises(ValueError, match="n and clusters|weights"):
        SeedTable(robots["panda"], **kwargs)


def test_seed_table_finds_a_sample_near_the_target(robots):
    robot = robots["panda"]
    table = robot.seed_table()
    positions = table.positions
    for i in range(20):
        T = robot.fk(robot.random_configuration(500 + i))
        near = robot.fk(table.nearest(T))
        # against the whole table's best position: the cluster search loses little
        best = np.min(np.linalg.norm(positions - T.translation, axis=1))
        assert np.linalg.norm(near.translation - T.translation) < best + 0.25


@pytest.mark.parametrize("target", [
    [np.nan, 0.0, 0.3], [0.1, np.inf, 0.3], [0.1, 0.2], np.eye(3), np.zeros((4, 4)), "up",
])
def test_bad_targets_are_refused(robots, target):
    with pytest.raises(InvalidInputError, match="target"):
        kinik.solve(robots["panda"], target)


def test_bad_arguments_are_refused(robots):
    robot = robots["panda"]
    T = robot.fk(robot.neutral())
    with pytest.raises(InvalidInputError, match="nq = 7"):
        kinik.solve(robot, T, q0=np.zeros(6))
    with pytest.raises(UnknownNameError, match="levenberg-marquardt"):
        kinik.solve(robot, T, method="bfgs")
    for short, full in (("LM", "levenberg-marquardt"), ("gn", "gauss-newton"), ("NR", "newton-raphson")):
        with pytest.raises(UnknownNameError, match=f"'{short}' is '{full}' in kinik"):  # (the Robotics Toolbox's names)
            kinik.solve(robot, T, method=short)
        with pytest.raises(UnknownNameError, match=f"'{short}' is '{full}' in kinik"):
            kinik.solve_many(robot, [T], method=short)
    with pytest.raises(UnknownNameError, match="position"):
        kinik.solve(robot, T, residual="angle")
    with pytest.raises(InvalidInputError, match="pose target"):
        kinik.solve(robot, T.translation, residual="pose")
    with pytest.raises(InvalidInputError, match="tol"):
        kinik.solve(robot, T, tol=-1)
    with pytest.raises(InvalidInputError, match="restarts"):
        kinik.solve(robot, T, restarts=-2)
    with pytest.raises(UnknownNameError, match="panda_hand"):
        kinik.solve(robot, T, frame="hand")


# ------------------------------------------------------ hardening (issue 15): no false success, no raw error
BACKENDS = ["compiled", "pinocchio"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_residual_aimed_elsewhere_is_refused_not_silently_used(robots, backend):
    robot = robots["kinova_j2n6s300"]
    T1, T2 = robot.fk(robot.random_configuration(1)), robot.fk(robot.random_configuration(2))
    with pytest.raises(InvalidInputError, match="aimed at another target"):
        kinik.solve(robot, T2, residual=kinik.make_residual(robot, T1, "pose"), backend=backend)
    res = kinik.solve(robot, T2, residual=kinik.make_residual(robot, T2, "pose"), backend=backend)  # aimed at it
    assert res.success and np.linalg.norm(pin.log6(robot.fk(res.q).actInv(T2)).vector) < 1e-5
    with pytest.raises(InvalidInputError, match="made for robot"):
        kinik.solve(robot, T2, residual=kinik.make_residual(robots["panda"], robots["panda"].fk(robots["panda"].neutral())))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", METHODS)
def test_a_start_outside_the_limits_is_projected_and_every_answer_is_within_them(robots, method, backend):
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(8))
    q0 = robot.neutral()
    q0[3] = robot.upper[3] + 1.0  # outside
    for restarts in (0, 20):
        res = kinik.solve(robot, T, q0=q0, method=method, backend=backend, record_path=True, restarts=restarts)
        assert robot.within_limits(res.q, tol=0.0)
        assert all(robot.within_limits(q, tol=0.0) for q in res.path)
        if restarts == 0:
            assert res.path[0][3] == robot.upper[3]  # the start, projected


def test_limits_are_read_only_and_with_limits_makes_a_new_robot(robots):
    robot = kinik.load("panda")
    with pytest.raises(ValueError):
        robot.upper[0] = 0.3  # read-only: never silently ignored
    with pytest.raises(AttributeError, match="immutable"):
        robot.ee = "panda_link7"
    upper = robot.upper.copy()
    upper[0] = 0.3
    tight = robot.with_limits(upper=upper)
    assert tight.upper[0] == 0.3 and robot.upper[0] > 2  # the original is unchanged
    T = robot.fk(robot.random_configuration(4))
    for backend in BACKENDS:
        res = kinik.solve(tight, T, backend=backend)
        assert tight.within_limits(res.q, tol=0.0) and res.q[0] <= 0.3
    with pytest.raises(InvalidInputError, match="lower > upper"):
        robot.with_limits(lower=np.full(robot.nq, 5.0))
    with pytest.raises(InvalidInputError, match="7 numbers"):
        robot.with_limits(upper=[1.0, 2.0])


@pytest.mark.parametrize("bad", [True, float("inf"), float("nan"), -1e-3, 0.0, "1e-6", None])
def test_tol_must_be_a_positive_finite_number(robots, bad):
    robot = robots["panda"]
    with pytest.raises(InvalidInputError, match="tol"):
        kinik.solve(robot, robot.fk(robot.neutral()), tol=bad)


def test_tol_may_be_a_numpy_float32(robots):
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(3))
    res = kinik.solve(robot, T, tol=np.float32(1e-6))
    assert res.success and res.error < 1e-6


@pytest.mark.parametrize("kwargs", [dict(max_iter=2.5), dict(max_iter="10"), dict(max_iter=float("nan")),
                                    dict(max_iter=0), dict(max_iter=-5), dict(max_iter=True), dict(timeout="1"),
                                    dict(timeout=-1), dict(timeout=float("nan")), dict(restarts=1.5),
                                    dict(record_path="yes"), dict(rng="seed"), dict(backend="gpu")])
def test_bad_solve_arguments_are_kinik_errors_naming_them(robots, kwargs):
    robot = robots["panda"]
    name = next(iter(kwargs))
    with pytest.raises(kinik.KinikError, match=name if name != "backend" else "backend"):
        kinik.solve(robot, robot.fk(robot.neutral()), **kwargs)


@pytest.mark.parametrize("name", [p.name for p in inspect.signature(kinik.solve).parameters.values()
                                  if p.kind is p.KEYWORD_ONLY])
def test_any_option_off_its_default_is_checked_by_the_general_path(robots, name):
    """The usual call goes straight to the kernel (solvers._solve_plain); an option given any other value,
    here a bare object, must not: it reaches the checks, which refuse it with a kinik error naming it."""
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(3)).homogeneous
    kinik.solve(robot, T)  # (the kernel and the seed table ready: the lean path would take the call)
    with pytest.raises(kinik.KinikError):
        kinik.solve(robot, T, **{name: object()})


def test_a_call_without_keywords_skips_solve_s_own_argument_handling(robots, monkeypatch):
    """kinik.solve(robot, T) and solve(robot, T, q0) (q0 by keyword too) go to the kernel before the general
    path runs (the public solve answers them itself); an option, even at its default, goes through the
    general path, whose comparison with the defaults then hands it back to the same kernel call."""
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(5)).homogeneous
    kinik.solve(robot, T)  # (the kernel and the seed table ready)
    compared = []

    class Defaults(tuple):  # (solve's body compares its options with solvers._DEFAULTS: seen here)
        def __eq__(self, other):
            compared.append(other)
            return tuple.__eq__(self, other)

        __hash__ = tuple.__hash__

    from kinik import solvers

    monkeypatch.setattr(solvers, "_DEFAULTS", Defaults(solvers._DEFAULTS))
    fast, fast_q0 = kinik.solve(robot, T), kinik.solve(robot, T, robot.neutral())
    keyword_q0 = kinik.solve(robot, T, q0=robot.neutral())
    assert not compared and fast.success and fast_q0.success and keyword_q0.q.tolist() == fast_q0.q.tolist()
    assert kinik.solve(robot, T, tol=1e-6).q.tolist() == fast.q.tolist()
    assert len(compared) == 1


def test_the_usual_call_refuses_what_the_kernel_refuses_as_the_general_path_does(robots):
    """A target or q0 the kernel refuses, given without keywords once the kernel and the seed table are
    ready (the call the fast path takes), raises the general path's kinik error: the kernel's refusal hands
    the call on, it does not come back as a result."""
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(8)).homogeneous
    kinik.solve(robot, T)  # (the kernel and the seed table ready)
    nan, stretched, bad_q0 = T.copy(), T.copy(), robot.neutral()
    nan[1, 3], bad_q0[2] = np.nan, np.inf
    stretched[:3, 1] *= 1.05
    for target, match in ((nan, "NaN or inf"), (stretched, "not a rotation")):
        with pytest.raises(kinik.InvalidInputError, match=match):
            kinik.solve(robot, target)
        with pytest.raises(kinik.InvalidInputError, match=match):
            kinik.solve(robot, target, robot.neutral())
    with pytest.raises(kinik.InvalidInputError, match="q0"):
        kinik.solve(robot, T, bad_q0)


@pytest.mark.parametrize("with_q0", [False, True])
def test_the_usual_call_answers_as_the_general_path_does(robots, with_q0):
    """kinik.solve(robot, T[, q0]) with the defaults (one kernel call) against the same solve through the
    general path (rng=0 is the default stream, given explicitly, so the call is not the usual one): the
    same q, counts and message, bit for bit; an SE3 target and a list q0 the same again."""
    robot = robots["panda"]
    rng = np.random.default_rng(11)
    kinik.solve(robot, robot.fk(robot.neutral()).homogeneous)  # (the seed table built: no setup below)
    for _ in range(20):
        q = robot.random_configuration(rng)
        T = robot.fk(q).homogeneous
        q0 = np.clip(q + rng.normal(0, 0.3, robot.nq), robot.lower, robot.upper) if with_q0 else None
        plain = kinik.solve(robot, T, q0)
        general = kinik.solve(robot, T, q0, rng=0)
        se3 = kinik.solve(robot, pin.SE3(T), None if q0 is None else list(q0))
        assert plain.backend == general.backend == "compiled"
        for res in (general, se3):  # (the usual call builds its IKResult itself: every field as the general path's)
            np.testing.assert_array_equal(plain.q, res.q)
            for name in ("path", "errors", "multipliers"):
                np.testing.assert_array_equal(getattr(plain, name), getattr(res, name))
            fields = ("success", "iterations", "iterations_total", "starts", "message", "error", "position_error",
                      "orientation_error", "constraint_violation", "method", "residual", "backend", "collision",
                      "objective")
            assert [getattr(plain, f) for f in fields] == [getattr(res, f) for f in fields]
        assert plain.success and distance(robot, plain.q, pin.SE3(T), "pose") < 1e-6
        assert plain.time > 0 and plain.setup_time == 0.0


@pytest.mark.parametrize("bound", [dict(timeout=1.0), dict(restarts=3), dict(timeout=1.0, restarts=0),
                                   dict(timeout=1e-9)])
def test_a_bounded_call_runs_its_first_start_as_the_usual_call_and_answers_as_the_general_path(robots, bound,
                                                                                             monkeypatch):
    """solve(robot, T[, q0], timeout= / restarts=): the first start in one kernel call (KernelArm.first_start),
    the next ones through KernelArm.solve where it fails, restarts remain and the timeout is not spent; every
    field as the general path's (rng=0 given explicitly: the general path), reached targets and an unreachable
    one alike (a timeout the first start spends: a failure after one start, saying "timeout")."""
    robot = robots["panda"]
    rng = np.random.default_rng(12)
    kinik.solve(robot, robot.fk(robot.neutral()).homogeneous)  # (the kernel and the seed table ready)
    entered = []
    real = compiled.KernelArm.solve
    monkeypatch.setattr(compiled.KernelArm, "solve", lambda self, *a, **k: entered.append(1) or real(self, *a, **k))
    far = robot.fk(robot.random_configuration(9)).homogeneous
    far[:3, 3] += 10.0
    cases = [(robot.fk(q).homogeneous, q0) for q in robot.random_configurations(8, rng)
             for q0 in (None, np.clip(q + rng.normal(0, 0.3, robot.nq), robot.lower, robot.upper))] + [(far, None)]
    fields = ("success", "iterations", "iterations_total", "starts", "message", "error", "position_error",
              "orientation_error", "constraint_violation", "method", "residual", "backend", "collision", "objective")
    for T, q0 in cases:
        entered.clear()
        bounded = kinik.solve(robot, T, q0, **bound)
        first_start_failed = bounded.starts > 1 or not bounded.success
        goes_on = first_start_failed and bound.get("restarts", 1) > 0 and bound.get("timeout", 1.0) > 1e-3
        assert len(entered) == (1 if goes_on else 0)
        general = kinik.solve(robot, T, q0, rng=0, **bound)
        np.testing.assert_array_equal(bounded.q, general.q)
        assert [getattr(bounded, f) for f in fields] == [getattr(general, f) for f in fields]
        assert bounded.backend == "compiled" and bounded.success == (T is not far)
        if T is far and bound.get("timeout") == 1e-9:
            assert bounded.starts == 1 and bounded.message == "timeout"


def test_the_usual_call_s_failure_reads_as_the_general_path_s(robots):
    """An unreachable pose (10 m away): the usual call's IKResult, failed after every start, says what the
    general path's says (the best start, its message with the starts counted, its errors)."""
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(9)).homogeneous
    T[:3, 3] += 10.0
    kinik.solve(robot, robot.fk(robot.neutral()).homogeneous)  # (the kernel and the seed table ready)
    plain, general = kinik.solve(robot, T), kinik.solve(robot, T, rng=0)
    assert not plain.success and plain.starts > 1 and plain.backend == "compiled"
    np.testing.assert_array_equal(plain.q, general.q)
    fields = ("success", "iterations", "iterations_total", "starts", "message", "error", "position_error",
              "orientation_error", "constraint_violation", "backend")
    assert [getattr(plain, f) for f in fields] == [getattr(general, f) for f in fields]
    assert "best of" in plain.message


def test_the_usual_call_is_one_kernel_call_past_the_general_path(robots, monkeypatch):
    """With every option at its default, neither the general kernel path (KernelArm.solve) nor the Pinocchio
    path runs: q0 by keyword, or an option given at its default value (restarts=20 compares equal), is still
    the usual call."""
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(5)).homogeneous
    kinik.solve(robot, T)

    def general(*args, **kwargs):
        raise AssertionError("the general path ran")
    monkeypatch.setattr(kinik.compiled.KernelArm, "solve", general)
    monkeypatch.setattr(solvers, "_solve_pinocchio", general)
    for res in (kinik.solve(robot, T), kinik.solve(robot, T, robot.neutral()), kinik.solve(robot, T, q0=robot.neutral()),
                kinik.solve(robot, T, restarts=20), kinik.solve(robot, pin.SE3(T))):
        assert res.success and res.backend == "compiled"
    with pytest.raises(AssertionError, match="general path"):
        kinik.solve(robot, T, restarts=3)


@pytest.mark.parametrize("options", [dict(restarts=3), dict(timeout=5.0), dict(timeout=5.0, restarts=10**6)])
def test_a_call_with_restarts_or_a_timeout_answers_as_the_general_path_does(robots, monkeypatch, options):
    """solve(robot, T, restarts=, timeout=) with every other option at its default skips solve's general
    argument handling (solve_options is not called) and answers as the general path (rng=0, the default
    stream, given explicitly) does: the same q, counts and message."""
    from kinik import checks, solvers

    robot = robots["panda"]
    rng = np.random.default_rng(13)
    kinik.solve(robot, robot.fk(robot.neutral()).homogeneous)  # (the kernel and the seed table ready)
    called = []
    monkeypatch.setattr(solvers, "solve_options", lambda *a: called.append(a) or checks.solve_options(*a))
    for _ in range(10):
        T = robot.fk(robot.random_configuration(rng)).homogeneous
        quick = kinik.solve(robot, T, **options)
        assert not called
        general = kinik.solve(robot, T, rng=0, **options)
        assert len(called) == 1
        called.clear()
        np.testing.assert_array_equal(quick.q, general.q)
        assert (quick.success, quick.iterations, quick.iterations_total, quick.starts, quick.message) == \
            (general.success, general.iterations, general.iterations_total, general.starts, general.message)
        assert quick.backend == "compiled" and quick.success


@pytest.mark.parametrize("options, wrong, meant", [(dict(max_iters=10), "max_iters", "max_iter"),
                                                   (dict(timeout=0.1, Method="newton"), "Method", "method"),
                                                   (dict(seed=3), "seed", None)])
def test_an_option_solve_does_not_take_is_refused_naming_the_valid_ones(robots, options, wrong, meant):
    """A misspelt keyword is a kinik error (and a TypeError, as Python's own for an unexpected keyword) that lists
    solve's options and the one it was likely meant to be (none where no option is near)."""
    robot = robots["panda"]
    T = robot.fk(robot.neutral()).homogeneous
    with pytest.raises(kinik.UnknownOptionError, match=f"unknown kinik.solve option '{wrong}'") as info:
        kinik.solve(robot, T, **options)
    assert isinstance(info.value, TypeError) and isinstance(info.value, kinik.KinikError)
    assert "'max_iter'" in str(info.value) and "'timeout'" in str(info.value)
    assert (f"did you mean '{meant}'" in str(info.value)) if meant else ("did you mean" not in str(info.value))


def test_restarts_a_timeout_or_a_scene_go_past_the_general_function(robots, monkeypatch):
    """The public solve hands restarts=, timeout=, scene=, self_collision= and margin= (of the types the
    general path takes unchanged) straight to the kernel path: the general function is not entered. Any other
    option, or one of another type, is."""
    from kinik import solvers

    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(17)).homogeneous
    scene = kinik.Scene([kinik.HalfSpace((0, 0, 1), -0.5)])
    kinik.solve(robot, T, scene=scene, margin=0.01)  # (the kernel, the seed table, the collision model ready)
    entered = []

    def general(*args, **options):
        entered.append(sorted(options))
        return "general"

    monkeypatch.setattr(solvers, "_general", general)
    for options in (dict(timeout=0.005), dict(restarts=10**6, timeout=0.005), dict(restarts=3),
                    dict(scene=scene, margin=0.01), dict(scene=scene, self_collision=True, margin=0.01, timeout=0.01),
                    dict(q0=robot.neutral(), timeout=0.005)):  # (a controller's call: q0 by keyword too)
        res = kinik.solve(robot, T, **options)
        assert res != "general" and res.success and res.backend == "compiled", options
    assert not entered
    assert kinik.solve(robot, T, timeout=1) == "general"  # (an int: the general path converts it)
    assert kinik.solve(robot, T, margin=0.01) == "general"  # (a margin alone: refused or kept there)
    assert kinik.solve(robot, T, tol=1e-7) == "general"
    assert entered == [["timeout"], ["margin"], ["tol"]]


@pytest.mark.parametrize("options", [dict(restarts=-1), dict(timeout=0.0), dict(timeout=float("nan")),
                                     dict(timeout=True), dict(restarts=2.0)])
def test_bad_restarts_or_timeout_are_refused_past_the_quick_path(robots, options):
    robot = robots["panda"]
    T = robot.fk(robot.neutral()).homogeneous
    kinik.solve(robot, T)
    with pytest.raises(InvalidInputError, match=next(iter(options))):
        kinik.solve(robot, T, **options)


def test_the_usual_call_refuses_a_bad_target_or_q0_as_the_general_path_does(robots):
    robot = robots["panda"]
    T = robot.fk(robot.neutral()).homogeneous
    kinik.solve(robot, T)
    bad = T.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InvalidInputError, match="target"):
        kinik.solve(robot, bad)
    q0 = robot.neutral()
    q0[2] = np.inf
    with pytest.raises(InvalidInputError, match="q0"):
        kinik.solve(robot, T, q0)


def test_solve_without_a_robot_says_so():
    with pytest.raises(InvalidInputError, match="robot must be a kinik.Robot"):
        kinik.solve(None, np.eye(4))


@pytest.mark.parametrize("backend", BACKENDS)
def test_one_dof_robots_solve(backend):
    arm6 = kinik.load("kinova_j2n6s300")
    q = arm6.random_configuration(5)
    locked = {name: float(q[i]) for i, name in enumerate(arm6.joint_names) if i != 0}  # five of six broken
    one = arm6.lock(locked)
    assert one.nv == 1 and one.jacobian(one.neutral()).shape == (6, 1)
    target = arm6.position(q)
    res = kinik.solve(arm6, target, locked=locked, backend=backend)
    assert res.success and np.linalg.norm(arm6.position(res.q) - target) < 1e-5
    res = kinik.solve(one, arm6.fk(q), backend=backend)  # the whole pose: reachable, as q is on the arm's circle
    assert res.success


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_end_effector_fixed_to_the_base_fails_cleanly(backend):
    robot = kinik.load("panda", ee="panda_link0")
    res = kinik.solve(robot, (0.3, 0.2, 0.5), backend=backend, restarts=2)
    assert not res.success and res.message
    assert robot.within_limits(res.q)


def test_any_int_seed_is_taken(robots):
    robot = robots["panda"]
    far = np.array([2.0, 0.0, 0.5])
    a = kinik.solve(robot, far, q0=robot.neutral(), restarts=2, rng=1)
    b = kinik.solve(robot, far, q0=robot.neutral(), restarts=2, rng=2**63 + 1)  # (the kernel's seed is an int64)
    assert a.starts == b.starts == 3


@pytest.mark.parametrize("backend", ["compiled", "pinocchio"])
@pytest.mark.parametrize("timeout", [None, 0.05])
def test_a_bad_4x4_target_is_refused_on_either_backend(backend, timeout):
    """The compiled path checks a 4x4 target inside the kernel (targets.rigid_transform), the Pinocchio path in
    Python: the same errors either way, before any work; a rotation off by rounding is accepted on both."""
    robot = kinik.load("kinova_j2n6s300")
    T = robot.fk(robot.random_configuration(4)).homogeneous
    stretched, nan, last_row = T.copy(), T.copy(), T.copy()
    stretched[0, 0] *= 1.1
    nan[1, 3] = np.nan
    last_row[3, 0] = 0.5
    for bad, match in ((stretched, "not a rotation"), (nan, "NaN or inf"), (last_row, "last row")):
        with pytest.raises(kinik.InvalidInputError, match=match):
            kinik.solve(robot, bad, backend=backend, timeout=timeout)
    rounded = T.copy()
    rounded[:3, :3] += 1e-9  # within ROTATION_TOL: made orthonormal, then solved
    res = kinik.solve(robot, rounded, backend=backend, timeout=timeout)
    assert res.success and res.backend == backend


@pytest.mark.parametrize("backend", ["compiled", "pinocchio"])
@pytest.mark.parametrize("timeout", [None, 0.05])
def test_a_bad_q0_is_refused_on_either_backend(backend, timeout):
    """The compiled path checks a float64 q0 of size nq inside the kernel (solve.valid_start), the Pinocchio
    path in Python (Robot.check_q): the same errors either way, as arrays or as lists."""
    robot = kinik.load("kinova")  # example-robot-data's: continuous joints, nq = 9, nv = 6
    q = robot.random_configuration(3)
    T = robot.fk(q)
    nan, inf, off_circle = q.copy(), q.copy(), q.copy()
    nan[0] = np.nan
    inf[-1] = -np.inf
    continuous = [j for j in range(1, robot.model.njoints) if robot.model.joints[j].nq == 2]
    i = robot.model.joints[continuous[0]].idx_q
    off_circle[i:i + 2] *= 1.01  # (cos, sin) no longer a unit pair
    for bad, match in ((nan, "NaN or inf"), (inf, "NaN or inf"), (off_circle, "not a unit")):
        for given in (bad, bad.tolist()):
            with pytest.raises(kinik.InvalidInputError, match=match):
                kinik.solve(robot, T, q0=given, backend=backend, timeout=timeout)
    with pytest.raises(kinik.InvalidInputError, match="nq = 9"):
        kinik.solve(robot, T, q0=np.zeros(6), backend=backend)
    res = kinik.solve(robot, T, q0=q, backend=backend, timeout=timeout)
    assert res.success and res.backend == backend and res.iterations == 0


def test_a_q0_is_projected_by_the_kernel_as_numpy_clips_it(robots):
    """The compiled path projects a float64 q0 itself: the same solve as from np.clip(q0), bit for bit."""
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(8))
    q0 = robot.random_configuration(9) * 3.0  # mostly outside the limits
    a = kinik.solve(robot, T, q0=q0, restarts=3, record_path=True)
    b = kinik.solve(robot, T, q0=np.clip(q0, robot.lower, robot.upper), restarts=3, record_path=True)
    assert a.backend == b.backend == "compiled"
    np.testing.assert_array_equal(a.path, b.path)
    np.testing.assert_array_equal(a.q, b.q)


def test_the_arm_lookup_by_frame_never_lets_a_bad_frame_through(robots):
    """solve finds its compiled arm by the frame as given: after a name, an index and None have been
    solved, an unknown name, a bool (equal to 1 as a dict key) and a list are still refused."""
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(2))
    fid = robot.frame_id(None)
    for frame in (None, robot.ee, fid, 1):
        assert kinik.solve(robot, T if frame != 1 else robot.fk(robot.neutral(), 1).translation, frame=frame).success
    for bad in ("nope", True, ["x"]):
        with pytest.raises(kinik.UnknownNameError, match="unknown frame"):
            kinik.solve(robot, T, frame=bad)


def test_odd_array_layouts_are_copied_not_compiled_for(robots):
    """The kernel is compiled for writable C-contiguous arrays, and called without numba's type checks: a
    read-only or strided q0 and a transposed or read-only 4x4 target are copied before the call (another
    layout would compile another kernel, a minute, or, unchecked, be read wrongly): the same answers, bit
    for bit, as from plain copies."""
    from kinik.kernel.entries import solve as solve_entry
    robot = robots["panda"]
    q = robot.random_configuration(4)
    T = robot.fk(q).homogeneous.copy()
    kinik.solve(robot, T, q0=robot.neutral())
    versions = len(solve_entry.signatures)  # (the default entry's compiled versions)
    start = robot.random_configuration(5)
    frozen_q0 = start.copy()
    frozen_q0.flags.writeable = False
    strided_q0 = np.repeat(start, 2)[::2]
    frozen_T = T.copy()
    frozen_T.flags.writeable = False
    transposed_T = np.asfortranarray(T)  # (the same matrix, column-major)
    plain = kinik.solve(robot, T, q0=start.copy(), restarts=0, record_path=True)
    for q0 in (frozen_q0, strided_q0, start.tolist()):
        res = kinik.solve(robot, T, q0=q0, restarts=0, record_path=True)
        np.testing.assert_array_equal(res.path, plain.path)
    plain = kinik.solve(robot, T.copy())
    for target in (frozen_T, transposed_T, robot.fk(q)):
        res = kinik.solve(robot, target)
        assert res.success and res.backend == "compiled"
        np.testing.assert_array_equal(res.q, plain.q)
    assert len(solve_entry.signatures) == versions


def test_the_direct_kernel_call_answers_as_numba_s_dispatcher(robots):
    """KernelArm calls its compiled solve without numba's type dispatch (kinik.compiled.direct_call): the
    same result and Out as the dispatched call, for a seeded and a started solve, with the LM and the GN method."""
    from kinik.compiled import direct_call, kernel_arm
    from kinik.kernel import records
    from kinik.kernel.entries import solve as solve_entry
    from kinik.kernel.handoff import BATON

    robot = robots["panda"]
    arm = kernel_arm(robot, robot.frame_id(None))
    T = robot.fk(robot.random_configuration(6)).homogeneous.copy()
    for (seeded, q0), method in itertools.product(((True, np.zeros(robot.nq)), (False, robot.neutral())), (0, 1)):
        entry = solve_entry
        table = arm.table() if seeded else records.no_table(robot.nq)
        problem = records.problem(T, np.zeros((0, 4)), q0)
        example = (BATON, *records.entry_arguments(
            arm.arm, table, problem, records.options(1, method, seeded, True, 1e-6, 1, 0, 0, False), records.out(robot.nq, 0, 0)))
        outs, results = [], []
        for call in (entry, direct_call(entry, example)):
            out = records.out(robot.nq, 0, 0)
            results.append(call(BATON, *records.entry_arguments(
                arm.arm, table, problem, records.options(1, method, seeded, True, 1e-6, 100, 20, 0, False), out)))
            outs.append(out)
        assert results[0] == results[1] and results[0][1]  # (converged)
        np.testing.assert_array_equal(outs[0].q, outs[1].q)
        np.testing.assert_array_equal(outs[0].info, outs[1].info)


def test_a_bad_q0_is_refused_before_the_kernel_says_it_cannot_run():
    robot = kinik.load("panda")
    T = robot.fk(robot.neutral())

    python_constraint = kinik.FunctionConstraint(lambda q: np.zeros(1), lambda q: np.zeros((1, robot.nv)), 1)
    for q0 in (np.full(robot.nq, np.nan), [np.nan] * robot.nq):  # (the kernel cannot take a Python constraint)
        with pytest.raises(kinik.InvalidInputError, match="NaN or inf"):
            kinik.solve(robot, T, q0=q0, constraints=[python_constraint], backend="compiled")


@pytest.mark.parametrize("backend", ["compiled", "pinocchio"])
def test_counts_beyond_int64_mean_as_many_as_wanted(robots, backend):
    """restarts and max_iter past what the kernel's int64 holds are taken as checks.MAX_COUNT (no solve
    gets near it): the same answer as a modest count, no OverflowError."""
    from kinik.checks import MAX_COUNT
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(11))
    plain = kinik.solve(robot, T, backend=backend)
    for kwargs in ({"restarts": 2**63 - 1}, {"restarts": 2**70}, {"restarts": np.uint64(2**63 - 1)},
                   {"max_iter": 2**63}, {"max_iter": 2**70, "restarts": MAX_COUNT + 5}):
        res = kinik.solve(robot, T, backend=backend, **kwargs)
        assert res.success and res.backend == backend
        np.testing.assert_array_equal(res.q, plain.q)


def test_an_se3_subclass_is_read_as_the_se3_it_holds(robots):
    """A pinocchio.SE3 subclass may give any `homogeneous` (here column-major): the solve reads the
    transform itself, so the same answer as from the plain SE3."""
    class Odd(pin.SE3):
        @property
        def homogeneous(self):
            return np.asfortranarray(pin.SE3(self).homogeneous)

    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(12))
    plain = kinik.solve(robot, T)
    res = kinik.solve(robot, Odd(T))
    assert res.success and res.backend == "compiled"
    np.testing.assert_array_equal(res.q, plain.q)


def test_constraints_given_as_a_generator_are_all_kept(robots):
    """constraints is read once: a generator of planes is the same solve as their list (the kernel's
    refusal check does not use it up)."""
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(13))
    planes = [kinik.Plane(normal=(0, 1, 0), offset=float(T.translation[1]) + 0.05)]
    listed = kinik.solve(robot, T, constraints=planes)
    generated = kinik.solve(robot, T, constraints=(c for c in planes))
    assert listed.backend == generated.backend == "compiled" and len(generated.multipliers) == 1
    np.testing.assert_array_equal(generated.q, listed.q)
    assert abs(robot.fk(generated.q).translation[1] - planes[0].offset) < 1e-9


def test_a_plane_whose_normal_was_changed_to_another_size_is_refused(robots):
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(14))
    plane = kinik.Plane(normal=(0, 1, 0), offset=0.1)
    plane.normal = np.array([0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0])
    with pytest.raises(kinik.InvalidInputError, match="normal must be 3 numbers"):
        kinik.solve(robot, T, constraints=[plane], backend="compiled")


def test_direct_call_without_numba_s_jit_is_the_function_itself():
    """Where numba's JIT is disabled the kernel's functions are plain Python: direct_call gives the
    function back without calling it (an example call could not run there)."""
    from kinik.compiled import direct_call
    calls = []

    def plain(*args):
        calls.append(args)

    assert direct_call(plain, (1, 2)) is plain and calls == []


def test_a_recorded_path_of_huge_max_iter_runs_on_pinocchio_or_says_why(robots):
    """The kernel preallocates a recorded path ((max_iter + 1) x nq floats): past MAX_RECORDED iterations
    "auto" records on the Pinocchio path (its list grows as it goes) and "compiled" says why it cannot."""
    from kinik.solvers import MAX_RECORDED
    robot = robots["panda"]
    T = robot.fk(robot.random_configuration(15))
    res = kinik.solve(robot, T, record_path=True, max_iter=2**40)
    assert res.success and res.backend == "pinocchio" and len(res.path) == res.iterations + 1
    assert kinik.solve(robot, T, record_path=True, max_iter=MAX_RECORDED - 1).backend == "compiled"
    with pytest.raises(kinik.KernelError, match="max_iter < 1,000,000"):
        kinik.solve(robot, T, record_path=True, max_iter=MAX_RECORDED, backend="compiled")


@pytest.mark.parametrize("backend", ["compiled", "pinocchio"])
def test_a_solve_the_clock_ends_says_timeout_on_either_backend(robots, backend):
    robot = robots["kinova_j2n6s300"]
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.0]  # out of reach: every start fails, until the clock ends the solve
    res = kinik.solve(robot, T, timeout=5e-3, restarts=10**6, backend=backend)
    assert not res.success and res.starts > 1
    assert res.message == f"timeout (the best of {res.starts} starts)"
    assert kinik.solve(robot, T, restarts=3, backend=backend).message.endswith("(the best of 4 starts)")
