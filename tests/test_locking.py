"""Locked ("broken") joints: Robot.lock / expand / reduce, solve(..., locked=..., locking=...).

Success is judged here, independently of the solver's own flag: Pinocchio FK of the returned q
against the target, ||log6(T(q)^-1 T_target)|| < 1e-5 (position distance for a position target),
and q within the joint limits.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import functools

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.errors import InvalidInputError, LockError, UnknownNameError

# these tests read every iterate: record the path (off by default)
solve = functools.partial(kinik.solve, record_path=True)

ROOT = Path(__file__).resolve().parents[1]
METHODS = [  # (method, residual): every method with a residual it accepts
    ("levenberg-marquardt", "pose"), ("levenberg-marquardt", "matrix"), ("levenberg-marquardt", "position"),
    ("gauss-newton", "pose"), ("gauss-newton", "matrix"), ("gauss-newton", "position"),
    ("newton", "matrix"), ("newton", "position"), ("newton", "pose"),
    ("newton-raphson", "pose"), ("newton-raphson", "matrix"), ("newton-raphson", "position"),
]
#: (robot, locked joints): the Panda's 7 joints down to 6 and 5, example-robot-data's kinova (continuous
#: joints 1, 4, 6) with a continuous and a revolute joint locked, and the papers' arm
LOCKS = [
    ("panda", {"panda_joint3": 0.4}),
    ("panda", {"panda_joint3": 0.4, "panda_joint5": -1.0}),
    ("kinova", {"j2s6s200_joint_4": 0.4}),
    ("kinova", {"j2s6s200_joint_1": 3.0, "j2s6s200_joint_3": 2.0}),
    ("kinova_j2n6s300", {"joint_3": 1.3, "joint_5": -1.0}),
]
IDS = [f"{name}-{'+'.join(lock)}" for name, lock in LOCKS]

_robots: dict[str, kinik.Robot] = {}


def robot(name: str) -> kinik.Robot:
    if name not in _robots:
        _robots[name] = kinik.load(name)
    return _robots[name]


def reached(rob: kinik.Robot, q: np.ndarray, target, tol: float = 1e-5) -> bool:
    T = rob.fk(q)
    if isinstance(target, pin.SE3):
        err = np.linalg.norm(pin.log6(T.inverse() * target).vector)
    else:
        err = np.linalg.norm(T.translation - target)
    return bool(err < tol and rob.within_limits(q))


def holds_locked(full: kinik.Robot, q_full: np.ndarray, locked: dict) -> bool:
    """q_full carries each locked value exactly: the angle, or (cos, sin) of it for a continuous joint."""
    for name, value in locked.items():
        j = full.model.joints[full.model.getJointId(name)]
        want = [value] if j.nq == 1 else [np.cos(value), np.sin(value)]
        if list(q_full[j.idx_q : j.idx_q + j.nq]) != want:
            return False
    return True


def targets(full: kinik.Robot, arm: kinik.Robot, n: int, seed: int, position: bool = False):
    """Targets from random configurations that share the locked values, made with the FULL robot's FK."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        T = full.fk(arm.expand(arm.random_configuration(rng)))
        yield T.translation.copy() if position else T


def touches_limit(rob: kinik.Robot, path: np.ndarray) -> bool:
    return bool(np.any((path <= rob.lower + 1e-9) | (path >= rob.upper - 1e-9)))


# ------------------------------------------------------------------ the reduced robot
@pytest.mark.parametrize("name,lock", LOCKS, ids=IDS)
def test_locked_robot_reaches_99_percent(name, lock):
    """100 targets with the default method: >= 99 % reached; expand/reduce exact; FK agrees."""
    full = robot(name)
    arm = full.lock(lock)
    assert arm.nv == full.nv - len(lock) and arm.parent is full and arm.locked == lock
    ok = 0
    for i, T in enumerate(targets(full, arm, 100, seed=1)):
        res = solve(arm, T, restarts=100, rng=i)
        assert res.q.shape == (arm.nq,)  # a reduced robot takes and returns its own q
        q_full = arm.expand(res.q)
        assert q_full.shape == (full.nq,) and holds_locked(full, q_full, lock)
        assert np.array_equal(arm.reduce(q_full), res.q)
        # FK of the expanded q on the full robot = FK of the reduced robot
        assert np.allclose(full.fk(q_full).homogeneous, arm.fk(res.q).homogeneous, atol=1e-12, rtol=0)
        ok += reached(full, q_full, T)
    assert ok >= 99, f"{name} locked {lock}: {ok}/100 reached"


@pytest.mark.parametrize("name,lock", LOCKS[1:3], ids=IDS[1:3])
def test_solve_with_locked_takes_and_returns_full_q(name, lock):
    """solve(robot, target, locked=...) = solving the reduced robot, in the full robot's q."""
    full = robot(name)
    arm = full.lock(lock)
    for i, T in enumerate(targets(full, arm, 20, seed=2)):
        q0 = full.random_configuration(i)  # any full q0: its locked entries are replaced
        res = solve(full, T, q0=q0, locked=lock, restarts=100, rng=i)
        assert res.q.shape == (full.nq,) and holds_locked(full, res.q, lock)
        assert reached(full, res.q, T)
        assert res.path.shape[1] == full.nq and all(holds_locked(full, q, lock) for q in res.path)
        alone = solve(arm, T, q0=arm.reduce(q0), restarts=100, rng=i)  # reduce drops the locked entries
        assert np.array_equal(arm.expand(alone.q), res.q)
    # no q0: the reduced robot's own default start, in both forms
    res = solve(full, T, locked=lock)
    assert np.array_equal(res.q, arm.expand(solve(arm, T).q))


@pytest.mark.parametrize("method,residual", METHODS)
@pytest.mark.parametrize("name,lock", [LOCKS[0], LOCKS[2]], ids=[IDS[0], IDS[2]])
def test_every_method_and_residual_on_a_locked_robot(name, lock, method, residual):
    full = robot(name)
    arm = full.lock(lock)
    ok = sum(reached(arm, solve(arm, T, method=method, residual=residual, restarts=50, rng=i).q, T)
             for i, T in enumerate(targets(full, arm, 12, seed=3, position=residual == "position")))
    assert ok >= 11, f"{method}/{residual} on {name} locked {lock}: {ok}/12"


def test_newton_on_the_pose_residual_works_on_a_locked_robot():
    full = robot("panda")
    lock = {"panda_joint3": 0.4}
    arm = full.lock(lock)
    T = full.fk(arm.expand(arm.random_configuration(3)))
    for res in (solve(arm, T, method="newton", residual="pose", restarts=50, rng=0),
                solve(full, T, method="newton", residual="pose", locked=lock, locking="zero-column",
                            restarts=50, rng=0)):
        q = res.q if res.q.size == full.nq else arm.expand(res.q)
        assert np.linalg.norm(pin.log6(full.fk(q).actInv(T)).vector) < 1e-6 and q[2] == 0.4


# ------------------------------------------------------------------ the three treatments
# "zero-column" zeroes the locked joints' columns of J (and, for Newton, the rows and columns of
# S = sum F_i d2F_i, which vanish with them). Then J^T J (+ lambda I, + S) is block-diagonal with
# g = J^T F zero on the locked block: the LM / Newton step is the reduced one with 0 on the locked
# joints, and the least-squares (min-norm) step of GN / NR is the reduced one too. Same steps, same line
# search, same restarts: zero-column follows the reduced robot's iterates exactly, up to rounding, for
# all four methods. Rounding can only matter at a discrete event: a joint landing on a limit (the
# active set) in one run and 1e-16 inside it in the other, or a stall test (|g|^2 < 1e-28) at a local
# minimum; so runs that touch a limit or fail are not compared (their starts are near, 0.2 rad, so
# most converge).
@pytest.mark.parametrize("method,residual", [("levenberg-marquardt", "pose"), ("gauss-newton", "pose"),
                                             ("newton", "matrix"), ("newton-raphson", "matrix")])
@pytest.mark.parametrize("name,lock", [LOCKS[0], LOCKS[2], LOCKS[4]], ids=[IDS[0], IDS[2], IDS[4]])
def test_zero_column_follows_the_reduced_iterates(name, lock, method, residual):
    full = robot(name)
    arm = full.lock(lock)
    rng = np.random.default_rng(4)
    compared = 0
    for _ in range(20):
        q_target = arm.random_configuration(rng)
        T = full.fk(arm.expand(q_target))
        q0 = np.clip(arm.expand(pin.integrate(arm.model, q_target, rng.normal(0, 0.2, arm.nv))), full.lower, full.upper)
        # both on the Pinocchio path (zero-column runs only there): the same random restarts
        kw = dict(q0=q0, method=method, residual=residual, locked=lock, tol=1e-10, backend="pinocchio")
        red = solve(full, T, locking="reduced", **kw)
        zc = solve(full, T, locking="zero-column", **kw)
        assert holds_locked(full, zc.q, lock) and all(holds_locked(full, q, lock) for q in zc.path)
        if touches_limit(full, red.path) or touches_limit(full, zc.path) or not red.success:
            continue
        compared += 1
        assert zc.success and zc.iterations == red.iterations
        assert np.abs(zc.path - red.path).max() < 1e-9
    assert compared >= 8


# "overwrite" (the first paper's first treatment) takes the FULL robot's step and drops its locked
# entries, so its iterates are not the reduced ones (the full (J^T J)^-1 mixes the locked direction in).
# Its fixed points are the same, and where the full arm is not redundant (6 joints) the full step is the
# reduced one to first order near a solution, so from a start close to a solution it converges
# (quadratically, for LM / GN / NR) to that same solution - provided the FULL Jacobian is well
# conditioned: near a singularity of the full arm (the kinova's wrist, joint 5 near pi) the full step is
# dominated by the near-null direction and, cut to the free joints, need not descend, although the
# reduced problem is fine. For a redundant full arm (the Panda) the dropped null-space component makes
# convergence linear; Newton's line search often fails with overwrite for the same reason (the full
# Newton direction, cut to the free joints, need not descend). Those are not claimed here.
@pytest.mark.parametrize("method", ["levenberg-marquardt", "gauss-newton", "newton-raphson"])
@pytest.mark.parametrize("name,lock", [LOCKS[2], LOCKS[4]], ids=[IDS[2], IDS[4]])
def test_overwrite_reaches_the_reduced_solution(name, lock, method):
    full = robot(name)
    arm = full.lock(lock)
    rng = np.random.default_rng(5)
    tested = 0
    while tested < 10:
        q_target = arm.random_configuration(rng)
        if np.linalg.svd(full.jacobian(arm.expand(q_target)), compute_uv=False).min() < 0.05:
            continue  # the full arm near a singularity: overwrite's step is not the reduced one there
        tested += 1
        T = arm.fk(q_target)
        q0 = np.clip(arm.expand(pin.integrate(arm.model, q_target, rng.normal(0, 0.02, arm.nv))), full.lower, full.upper)
        red = solve(full, T, q0=q0, method=method, locked=lock, tol=1e-10)
        ov = solve(full, T, q0=q0, method=method, locked=lock, locking="overwrite", tol=1e-10)
        zc = solve(full, T, q0=q0, method=method, locked=lock, locking="zero-column", tol=1e-10)
        assert red.success and ov.success and zc.success, (red.message, ov.message, zc.message)
        assert holds_locked(full, ov.q, lock) and holds_locked(full, zc.q, lock)
        assert np.abs(ov.q - red.q).max() < 1e-6 and np.abs(zc.q - red.q).max() < 1e-6


def test_first_step_is_the_papers_formula():
    """The first paper on the papers' arm: F = the 12 entries of T(q) - T_aim, J 12 x 6, and
    q <- q - (J^T J)^-1 J^T F with the broken joint reset ("overwrite"), or the pseudo-inverse of J
    with its column zeroed ("zero-column")."""
    full, lock = robot("kinova_j2n6s300"), {"joint_3": 1.3}
    arm = full.lock(lock)
    q_target = arm.random_configuration(12)
    T = arm.fk(q_target)
    q0 = arm.expand(q_target + 0.05)
    F = (full.fk(q0).homogeneous - T.homogeneous)[:3].ravel()
    J = kinik.make_residual(full, T, "matrix").jacobian(q0)
    assert np.allclose(J, np.array([((full.fk(q0 + 1e-7 * e).homogeneous - full.fk(q0 - 1e-7 * e).homogeneous)[:3]
                                     .ravel() / 2e-7) for e in np.eye(6)]).T, atol=1e-7)
    want_ov = q0 - np.linalg.solve(J.T @ J, J.T @ F)
    want_ov[2] = 1.3
    J0 = J.copy()
    J0[:, 2] = 0.0
    want_zc = q0 - np.linalg.pinv(J0) @ F
    for locking, want in (("overwrite", want_ov), ("zero-column", want_zc), ("reduced", want_zc)):
        res = solve(full, T, q0=q0, method="newton-raphson", residual="matrix", locked=lock, locking=locking,
                          max_iter=1)
        assert np.abs(res.path[1] - want).max() < 1e-12, locking
    assert np.abs(want_ov - want_zc).max() > 1e-4  # two different steps


def test_treatments_share_the_default_start_and_restarts():
    """No q0, restarts: the three treatments start and restart from the same configurations."""
    full, lock = robot("panda"), {"panda_joint3": 0.4}
    arm = full.lock(lock)
    for i, T in enumerate(targets(full, arm, 5, seed=6)):
        red = solve(full, T, locked=lock, restarts=20, rng=i, max_iter=8)
        zc = solve(full, T, locked=lock, locking="zero-column", restarts=20, rng=i, max_iter=8)
        assert red.starts == zc.starts and np.abs(red.q - zc.q).max() < 1e-9
        assert np.array_equal(red.path[0], zc.path[0])


# ------------------------------------------------------------------ the reduced model itself
def test_continuous_joints_lock_by_angle():
    full = robot("kinova")  # j2s6s200: joints 1, 4, 6 continuous, nq 9, nv 6
    assert (full.nq, full.nv) == (9, 6)
    arm = full.lock({"j2s6s200_joint_1": 3.0, "j2s6s200_joint_4": -2.5, "j2s6s200_joint_5": 1.0})
    assert (arm.nq, arm.nv) == (4, 3)  # joints 2, 3 (revolute), 6 (continuous: cos, sin)
    assert arm.joint_names == ["j2s6s200_joint_2", "j2s6s200_joint_3", "j2s6s200_joint_6"]
    q = arm.random_configuration(7)
    q_full = arm.expand(q)
    assert list(q_full[0:2]) == [np.cos(3.0), np.sin(3.0)] and list(q_full[4:6]) == [np.cos(-2.5), np.sin(-2.5)]
    assert q_full[6] == 1.0
    angles = full.angles_from_q(q_full)
    assert abs(angles[0] - 3.0) < 1e-15 and abs(angles[3] + 2.5) < 1e-15 and angles[4] == 1.0
    assert np.allclose(full.fk(q_full).homogeneous, arm.fk(q).homogeneous, atol=1e-12, rtol=0)
    # an angle beyond pi is the same (cos, sin) as the wrapped one: accepted, never wrapped to +-pi in q
    a2 = full.lock({"j2s6s200_joint_1": 3.0 + 2 * np.pi})
    assert np.allclose(a2.expand(a2.neutral())[:2], [np.cos(3.0), np.sin(3.0)], atol=1e-15)
    # solve with a locked continuous joint: full q, (cos, sin) exactly
    T = full.fk(arm.expand(arm.random_configuration(8)))
    for locking in kinik.solvers.LOCKING:
        res = solve(full, T, locked=arm.locked, locking=locking, restarts=50)
        assert reached(full, res.q, T) and holds_locked(full, res.q, arm.locked), locking


def test_lock_of_a_lock_expands_one_level():
    panda = robot("panda")  # its fingers are locked at load: panda is itself a lock of the 9-dof URDF
    assert panda.parent is not None and panda.parent.nq == 9 and panda.nq == 7
    arm = panda.lock({"panda_joint3": 0.4, "panda_joint5": -1.0})
    q = arm.random_configuration(9)
    q7 = arm.expand(q)
    assert q7.shape == (7,) and q7[2] == 0.4 and q7[4] == -1.0
    q9 = panda.expand(q7)
    assert q9.shape == (9,) and np.array_equal(panda.reduce(q9), q7)
    assert np.allclose(panda.parent.fk(q9, "panda_hand_tcp").homogeneous, arm.fk(q).homogeneous, atol=1e-12, rtol=0)


@pytest.mark.parametrize("name,lock", [LOCKS[1], LOCKS[2], LOCKS[4]], ids=[IDS[1], IDS[2], IDS[4]])
def test_frames_keep_their_names(name, lock):
    full = robot(name)
    arm = full.lock(lock)
    assert arm.ee == full.ee and set(arm.frame_names) == set(full.frame_names)
    q = arm.random_configuration(10)
    poses, poses_full = arm.fk_all(q), full.fk_all(arm.expand(q))
    for frame, T in poses.items():
        assert np.allclose(T.homogeneous, poses_full[frame].homogeneous, atol=1e-12, rtol=0), frame
    for joint in lock:  # a locked joint's frame stays, as a fixed frame
        assert arm.model.frames[arm.frame_id(joint)].type == pin.FrameType.FIXED_JOINT


@pytest.mark.parametrize("name,lock", [LOCKS[1], LOCKS[2]], ids=[IDS[1], IDS[2]])
def test_geometry_is_reduced_with_the_model(name, lock):
    """Visual and collision geometry follow the locked arm: same objects, same placements."""
    full = robot(name)
    arm = full.lock(lock)
    q = arm.random_configuration(11)
    pin.forwardKinematics(full.model, full.data, arm.expand(q))
    pin.forwardKinematics(arm.model, arm.data, q)
    for kind in ("visual_model", "collision_model"):
        g_full, g_arm = getattr(full, kind), getattr(arm, kind)
        assert g_arm is not None and g_arm.ngeoms == g_full.ngeoms > 0
        d_full, d_arm = g_full.createData(), g_arm.createData()
        pin.updateGeometryPlacements(full.model, full.data, g_full, d_full)
        pin.updateGeometryPlacements(arm.model, arm.data, g_arm, d_arm)
        for k, obj in enumerate(g_full.geometryObjects):
            assert g_arm.geometryObjects[k].name == obj.name
            assert np.allclose(d_arm.oMg[k].homogeneous, d_full.oMg[k].homogeneous, atol=1e-12, rtol=0), obj.name


def test_geometry_with_only_a_visual_model_is_reduced_too():
    full = robot("kinova_j2n6s300")
    visual = full.visual_model
    only_visual = kinik.Robot(full.model, ee=full.ee, visual_model=visual)
    arm = only_visual.lock({"joint_3": 1.3})
    assert arm.collision_model is None
    pin.forwardKinematics(full.model, full.data, arm.expand(arm.neutral()))
    pin.forwardKinematics(arm.model, arm.data, arm.neutral())
    d_full, d_arm = visual.createData(), arm.visual_model.createData()
    pin.updateGeometryPlacements(full.model, full.data, visual, d_full)
    pin.updateGeometryPlacements(arm.model, arm.data, arm.visual_model, d_arm)
    assert all(np.allclose(a.homogeneous, b.homogeneous, atol=1e-12) for a, b in zip(d_arm.oMg, d_full.oMg))


def test_lock_by_index():
    full = robot("kinova_j2n6s300")
    by_index, by_name = full.lock({2: 1.3, 4: -1.0}), full.lock({"joint_3": 1.3, "joint_5": -1.0})
    assert by_index.joint_names == by_name.joint_names == ["joint_1", "joint_2", "joint_4", "joint_6"]
    assert by_index.locked == by_name.locked == {"joint_3": 1.3, "joint_5": -1.0}


# ------------------------------------------------------------------ bad input
def test_unknown_joint_lists_the_joints():
    full = robot("panda")
    with pytest.raises(LockError) as err:
        full.lock({"panda_joint9": 0.0})
    assert "panda_joint9" in str(err.value) and all(n in str(err.value) for n in full.joint_names)
    with pytest.raises(LockError, match="panda_joint1"):
        solve(full, full.fk(full.neutral()), locked={"joint_3": 0.4})
    with pytest.raises(LockError, match="indices go from 0 to 6"):
        full.lock({7: 0.0})


def test_locked_value_outside_limits():
    full = robot("kinova_j2n6s300")  # joint_3 in [pi - 2.65, pi + 2.65]
    with pytest.raises(LockError, match=r"outside its limits \[0\.49"):
        full.lock({"joint_3": 0.4})
    for locking in kinik.solvers.LOCKING:
        with pytest.raises(LockError, match="outside its limits"):
            solve(full, full.fk(full.neutral()), locked={"joint_2": 6.0}, locking=locking)
    with pytest.raises(LockError, match="must be a number"):
        full.lock({"joint_3": "high"})
    with pytest.raises(LockError, match="finite"):
        full.lock({"joint_3": np.nan})


def test_locking_every_joint():
    full = robot("kinova")
    with pytest.raises(LockError, match="every joint"):
        full.lock({name: 1.0 for name in full.joint_names})
    with pytest.raises(LockError, match="non-empty mapping"):
        full.lock({})
    with pytest.raises(LockError, match="mapping"):
        full.lock(["j2s6s200_joint_1"])


def test_locking_a_joint_twice_under_two_names():
    full = robot("panda")
    with pytest.raises(LockError, match="locked twice"):
        full.lock({"panda_joint3": 0.4, 2: 0.4})


def test_expand_and_reduce_check_sizes():
    full = robot("panda")
    arm = full.lock({"panda_joint3": 0.4, "panda_joint5": -1.0})
    with pytest.raises(InvalidInputError, match="nq = 5"):
        arm.expand(np.zeros(7))  # a full q handed to expand
    with pytest.raises(InvalidInputError, match="nq = 7"):
        arm.reduce(np.zeros(5))  # a reduced q handed to reduce
    with pytest.raises(LockError, match="robot.lock"):
        robot("kinova_j2n6s300").expand(np.zeros(6))  # not a locked robot
    with pytest.raises(InvalidInputError, match="q0"):
        solve(full, full.fk(full.neutral()), q0=np.zeros(5), locked={"panda_joint3": 0.4})
    with pytest.raises(UnknownNameError, match="zero-column"):
        solve(full, full.fk(full.neutral()), locked={"panda_joint3": 0.4}, locking="zero-columns")


# ------------------------------------------------------------------ the example
def test_broken_joints_example_runs():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "broken_joints.py")], capture_output=True,
                         text=True, timeout=900, cwd=ROOT)  # (a kernel may compile first)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert sum('locking="' in line and " reached " in line for line in lines) == 3
    assert any("healthy arm" in line and " reached " in line for line in lines)
    assert any("joint_2 broken" in line and "NOT reached" in line for line in lines)
    assert any("unreachable with joint_2 broken" in line for line in lines)
