"""`kinik.solve` (and solve_many, reachability, trajectory.line) with a scene: a success is at the target,
within the limits and clear of every obstacle and link pair by the margin, judged here by coal directly.

The verdict on each q is computed independently of kinik's collision module: the robot's collision
geometry and the scene's obstacles in a Pinocchio GeometryModel built here, every moving object against
every obstacle, and coal's `distance` per pair.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.kernel import rules

MARGIN = 0.01  # m


def _box(center, size, name=None):
    T = np.eye(4)
    T[:3, 3] = center
    return kinik.Box(size, T, name=name)


@pytest.fixture(scope="module")
def cell():
    """A table top and a shelf of two boards in front of the Panda, and a post beside it."""
    return kinik.Scene([kinik.HalfSpace((0, 0, 1), 0.0, name="table"),
                        _box((0.55, 0.0, 0.45), (0.3, 0.7, 0.02), "board_top"),
                        _box((0.55, 0.0, 0.15), (0.3, 0.7, 0.02), "board_low"),
                        _box((-0.35, 0.35, 0.3), (0.1, 0.1, 0.6), "post")])


def smallest_distance(robot, scene, q) -> float:
    """min over (moving link object, obstacle) of coal's signed distance at q (m), computed here."""
    geometry = robot.collision_model
    data, gdata = robot.model.createData(), geometry.createData()
    pin.updateGeometryPlacements(robot.model, data, geometry, gdata, q)
    best = np.inf
    for g, M in zip(geometry.geometryObjects, gdata.oMg):
        if g.parentJoint == 0:
            continue  # (fixed to the base: the same at every q)
        for shape in scene:
            request, result = coal.DistanceRequest(), coal.DistanceResult()
            request.enable_signed_distance = True
            d = coal.distance(g.geometry, coal.Transform3s(M.rotation, M.translation), shape.geometry(),
                              coal.Transform3s(shape.matrix[:3, :3], shape.matrix[:3, 3]), request, result)
            if d <= 0.0:  # (a mesh in contact reports 0 or less: collision either way)
                collide = coal.collide(g.geometry, coal.Transform3s(M.rotation, M.translation), shape.geometry(),
                                       coal.Transform3s(shape.matrix[:3, :3], shape.matrix[:3, 3]),
                                       coal.CollisionRequest(), coal.CollisionResult())
                d = -1.0 if collide else d
            best = min(best, d)
    return best


def clear_targets(robot, scene, n, seed):
    """FK poses (4x4) of random configurations clear of the scene by 2 * MARGIN."""
    qs = [q for q in robot.random_configurations(20 * n, seed)
          if not robot.in_collision(q, scene, self_collision=True, margin=2 * MARGIN)][:n]
    return np.array([robot.fk(q).homogeneous for q in qs])


def test_a_success_with_a_scene_is_clear_of_it_by_the_margin(panda, cell):
    targets = clear_targets(panda, cell, 40, 3)
    plain_hits = 0
    for T in targets:
        res = kinik.solve(panda, T, scene=cell, self_collision=True, margin=MARGIN)
        assert res.success, res.message
        assert smallest_distance(panda, cell, res.q) >= MARGIN - 1e-9
        assert not panda.collisions(res.q, cell, self_collision=True, margin=MARGIN)
        assert panda.within_limits(res.q)
        assert np.allclose(panda.fk(res.q).homogeneous, T, atol=1e-5)
        assert res.collision is None
        plain = kinik.solve(panda, T)
        plain_hits += smallest_distance(panda, cell, plain.q) < MARGIN
    assert plain_hits > 0  # (the scene changes answers: without it some are in collision)


@pytest.mark.parametrize("seed", range(6))
def test_over_random_scenes_no_success_is_in_collision(panda, seed):
    """A property: random boxes around the arm, random targets (not all reachable clear); every success clear."""
    rng = np.random.default_rng(seed)
    scene = kinik.Scene([_box(rng.uniform([-0.7, -0.7, 0.0], [0.7, 0.7, 0.9]), rng.uniform(0.05, 0.3, 3))
                         for _ in range(rng.integers(3, 8))])
    for q in panda.random_configurations(8, seed):
        res = kinik.solve(panda, panda.fk(q).homogeneous, scene=scene, margin=MARGIN, restarts=5)
        if res.success:
            assert smallest_distance(panda, scene, res.q) >= MARGIN - 1e-9
        else:
            assert res.message


def test_when_every_start_collides_the_failure_names_the_closest_pair(panda):
    q = panda.neutral()
    T = panda.fk(q).homogeneous
    around = kinik.Scene([kinik.Sphere(0.3, T[:3, 3], name="ball")])  # the hand is inside it at every answer
    res = kinik.solve(panda, T, scene=around, restarts=3)
    assert not res.success
    assert res.collision is not None and "ball" in res.collision.pair
    assert res.collision.distance < 0
    assert "in collision" in res.message and "ball" in res.message and "4 starts" in res.message
    assert np.allclose(panda.fk(res.q).homogeneous, T, atol=1e-5)  # (the best iterate: at the target)
    row = kinik.solve_many(panda, T[None], scene=around, restarts=3)[0]  # (a batch's row says the same)
    assert not row.success and row.collision is not None and "ball" in row.collision.pair
    assert row.collision.distance == pytest.approx(panda.distance(row.q, around, self_collision=False).distance)
    assert row.message.startswith("in collision: ") and f"(the best of {row.starts} starts)" in row.message
    assert res.starts == 4


def test_a_margin_larger_than_any_clearance_fails_saying_so(panda, cell):
    T = clear_targets(panda, cell, 1, 5)[0]
    res = kinik.solve(panda, T, scene=cell, margin=5.0, restarts=2)
    assert not res.success and "closer than the margin" in res.message and res.collision.distance >= 0


@pytest.mark.parametrize("backend", ["pinocchio", "compiled"])
def test_both_backends_take_a_scene(panda, cell, backend):
    for T in clear_targets(panda, cell, 5, 11):
        res = kinik.solve(panda, T, scene=cell, self_collision=True, margin=MARGIN, backend=backend)
        assert res.backend == backend
        assert res.success and smallest_distance(panda, cell, res.q) >= MARGIN - 1e-9


def test_locked_joints_and_a_scene(panda, cell):
    T = clear_targets(panda, cell, 1, 7)[0]
    res = kinik.solve(panda, T, locked={"panda_joint7": 0.3}, scene=cell, margin=MARGIN)
    if res.success:
        assert res.q[6] == pytest.approx(0.3) and smallest_distance(panda, cell, res.q) >= MARGIN - 1e-9
    else:
        assert res.message


@pytest.mark.parametrize("bad, match", [
    (dict(scene="table"), "kinik.Scene"),
    (dict(margin=-0.1, self_collision=True), "margin"),
    (dict(margin=True, self_collision=True), "margin"),
    (dict(self_collision="yes"), "self_collision"),
    (dict(margin=0.01), "scene"),
    (dict(margin=np.array([0.01, 0.02]), self_collision=True), "margin"),
    (dict(margin=np.array([0.01, 0.02])), "margin"),
])
def test_bad_collision_options_are_refused(panda, bad, match):
    with pytest.raises(kinik.KinikError, match=match):
        kinik.solve(panda, panda.fk(panda.neutral()).homogeneous, **bad)


def test_a_margin_that_is_no_distance_is_refused_by_every_call_that_takes_one(panda):
    """An array margin, with no scene: a kinik error naming the margin (it was numpy's ValueError)."""
    T = panda.fk(panda.neutral()).homogeneous
    margin = np.array([0.01, 0.02])
    for call in (lambda: kinik.solve(panda, T, margin=margin), lambda: kinik.solve_many(panda, T[None], margin=margin),
                 lambda: kinik.trajectory.line(panda, T, panda.neutral(), margin=margin),
                 lambda: kinik.reachability(panda, resolution=0.5, margin=margin)):
        with pytest.raises(kinik.InvalidInputError, match="margin must be a distance"):
            call()


def test_solve_many_with_a_scene_repairs_the_rows_in_collision(panda, cell):
    targets = clear_targets(panda, cell, 120, 13)
    plain = kinik.solve_many(panda, targets, workers=2)
    clear = kinik.solve_many(panda, targets, scene=cell, self_collision=True, margin=MARGIN, workers=2)
    hit = [i for i in range(len(targets)) if smallest_distance(panda, cell, plain.q[i]) < MARGIN
           or panda.in_collision(plain.q[i], margin=MARGIN)]
    assert hit  # (some plain answers are in collision: the repair has work to do)
    for i in range(len(targets)):
        if clear.success[i]:
            assert smallest_distance(panda, cell, clear.q[i]) >= MARGIN - 1e-9
            assert np.allclose(panda.fk(clear.q[i]).homogeneous, targets[i], atol=1e-5)
        else:
            assert clear.status[i] == rules.IN_COLLISION
    assert clear.success.mean() >= 0.95
    untouched = [i for i in range(len(targets)) if i not in hit and plain.success[i]]
    assert np.array_equal(clear.q[untouched], plain.q[untouched])  # (rows already clear are kept as they are)


def test_a_reachability_map_of_a_work_cell_leaves_out_the_obstacles(panda):
    block = kinik.Scene([_box((0.5, 0.0, 0.4), (0.6, 0.6, 0.6), "block"), kinik.HalfSpace((0, 0, 1), 0.0)])
    free = kinik.reachability(panda, resolution=0.2)
    cell = kinik.reachability(panda, resolution=0.2, scene=block)
    inside = np.all(np.abs(cell.centers - (0.5, 0.0, 0.4)) < 0.3, axis=1) | (cell.centers[:, 2] < 0)
    assert free.position_index[inside].sum() > 0 and cell.position_index[inside].sum() == 0
    reached = np.flatnonzero(cell.position_index > 0)
    assert len(reached) > 0
    for i in reached[::7]:
        assert smallest_distance(panda, block, cell.q[i]) >= -1e-9
    assert cell.position_index.sum() <= free.position_index.sum()


def test_a_line_stops_at_its_first_waypoint_in_collision(panda):
    q0 = panda.neutral()
    p0 = panda.position(q0)
    wall = kinik.Scene([_box(p0 + (0.0, 0.25, 0.0), (0.4, 0.02, 0.4), "wall")])
    through = kinik.trajectory.line(panda, p0 + (0.0, 0.5, 0.0), q0, scene=wall)
    assert not through.success and len(through.q) < 51
    assert through.failed[-1] == len(through.q) - 1
    assert "wall" in through.messages[-1] and "stops here" in through.messages[-1]
    # (a waypoint steered clear of the wall by a large move is a jump: a failure, the line going on)
    assert all(through.messages[k].startswith("jump") for k in through.failed[:-1])
    assert all(smallest_distance(panda, wall, q) >= -1e-9 for q in through.q[:-1])
    away = kinik.trajectory.line(panda, p0 + (0.0, -0.2, 0.0), q0, scene=wall)
    assert away.success and len(away.q) == 51


def test_the_pinocchio_path_and_the_kernel_give_the_same_answers_with_a_scene(panda, cell):
    """Both run the same starts, checked the same way: the same q (to the iterates' agreement) and verdict."""
    for T in clear_targets(panda, cell, 12, 17):
        a = kinik.solve(panda, T, scene=cell, self_collision=True, margin=MARGIN, backend="pinocchio")
        b = kinik.solve(panda, T, scene=cell, self_collision=True, margin=MARGIN, backend="compiled")
        assert (a.success, a.starts) == (b.success, b.starts)
        assert np.allclose(a.q, b.q, atol=1e-8)


def test_a_line_from_a_start_in_collision_stops_at_once(panda):
    q0 = panda.neutral()
    around = kinik.Scene([kinik.Sphere(0.2, panda.position(q0), name="ball")])
    tr = kinik.trajectory.line(panda, panda.position(q0) + (0.0, 0.1, 0.0), q0, scene=around)
    assert not tr.success and len(tr.q) == 1 and list(tr.failed) == [0]
    assert "in collision at the start" in tr.messages[0] and "ball" in tr.messages[0]


def test_threads_sharing_a_robot_and_a_scene_get_the_answers_of_one_thread(panda, cell):
    from concurrent.futures import ThreadPoolExecutor

    targets = clear_targets(panda, cell, 24, 19)
    one = [kinik.solve(panda, T, scene=cell, self_collision=True, margin=MARGIN).q for T in targets]
    with ThreadPoolExecutor(4) as pool:
        many = list(pool.map(lambda T: kinik.solve(panda, T, scene=cell, self_collision=True, margin=MARGIN).q,
                             targets))
    assert all(np.array_equal(a, b) for a, b in zip(one, many))


def test_threads_with_scenes_and_margins_of_their_own_get_the_answers_of_one_thread(panda, cell):
    """Threads solving on one robot, each call with one of two scenes and two margins in turn (the quick
    path's last checks, KernelArm.last_clear, replaced by one thread while another reads them), answer as
    one thread does."""
    from concurrent.futures import ThreadPoolExecutor

    other = kinik.Scene([kinik.HalfSpace((0, 0, 1), 0.0, name="table"),
                         kinik.Sphere(0.1, (0.4, 0.3, 0.4), name="ball")])
    calls = [(T, (cell, other)[i % 2], (MARGIN, 0.03)[(i // 2) % 2])
             for i, T in enumerate(clear_targets(panda, cell, 24, 23))]

    def run(call):
        T, scene, margin = call
        return kinik.solve(panda, T, scene=scene, self_collision=True, margin=margin, timeout=5.0)

    one = [run(c) for c in calls]
    with ThreadPoolExecutor(4) as pool:
        many = list(pool.map(run, calls))
    assert all(np.array_equal(a.q, b.q) and a.success == b.success for a, b in zip(one, many))
    assert sum(res.success for res in many) >= 20
    for (T, scene, margin), res in zip(calls, many):  # (each judged by its own scene and margin, here)
        assert not res.success or smallest_distance(panda, scene, res.q) >= margin - 1e-9


@pytest.mark.parametrize("with_q0", [False, True])
def test_the_usual_collision_free_call_answers_as_the_general_path_does(panda, cell, with_q0):
    """solve(robot, T, scene=, self_collision=, margin=) with every other option at its default (a call of its
    own into the kernel) against the same solve through the general path (rng=0, the default stream, given
    explicitly): the same q, success, counts and message; an SE3 target the same again."""
    rng = np.random.default_rng(12)
    kinik.solve(panda, panda.fk(panda.neutral()), scene=cell, self_collision=True)  # (setup done)
    for _ in range(12):
        T = panda.fk(panda.random_configuration(rng))
        q0 = panda.random_configuration(rng) if with_q0 else None
        usual = kinik.solve(panda, T.homogeneous, q0, scene=cell, self_collision=True, margin=0.01)
        general = kinik.solve(panda, T.homogeneous, q0, scene=cell, self_collision=True, margin=0.01, rng=0)
        se3 = kinik.solve(panda, T, q0, scene=cell, self_collision=True, margin=0.01)
        for other in (general, se3):
            assert other.q.tolist() == usual.q.tolist()
            assert (other.success, other.iterations, other.iterations_total, other.starts, other.message) == \
                (usual.success, usual.iterations, usual.iterations_total, usual.starts, usual.message)
        assert usual.backend == "compiled"
        if usual.success:
            assert smallest_distance(panda, cell, usual.q) >= 0.01 - 1e-9


def test_a_collision_free_call_runs_its_first_start_in_one_kernel_call_and_goes_on_where_it_collides(
        panda, cell, monkeypatch):
    """The first start of solve(robot, T[, q0], scene=, ...) runs in one kernel call (KernelArm.first_start);
    where it does not end the solve (it failed, or it converged in collision: coal says so) the solve runs
    through KernelArm.solve (which steers or rejects that start and goes on). Either way every field is the
    general path's (rng=0 given explicitly), with and without a timeout."""
    from kinik import compiled

    kinik.solve(panda, panda.fk(panda.neutral()), scene=cell, self_collision=True)  # (setup done)
    entered = []
    real = compiled.KernelArm.solve
    monkeypatch.setattr(compiled.KernelArm, "solve", lambda self, *a, **k: entered.append(1) or real(self, *a, **k))
    rng = np.random.default_rng(13)
    cases = [(panda.fk(panda.random_configuration(rng)).homogeneous, None, cell) for _ in range(8)]
    cases.append((panda.fk(ELBOW_Q).homogeneous, ELBOW_Q.copy(), ELBOW_BALL))  # (its first start: q0, in collision)
    fields = ("success", "iterations", "iterations_total", "starts", "message", "error", "position_error",
              "orientation_error", "backend")
    went_on = []
    for T, q0, scene in cases:
        for bound in ({}, {"timeout": 1.0}):
            entered.clear()
            res = kinik.solve(panda, T, q0, scene=scene, self_collision=True, margin=MARGIN, **bound)
            went_on.append(bool(entered))
            assert bool(entered) == (res.starts > 1 or not res.success or q0 is not None)
            general = kinik.solve(panda, T, q0, scene=scene, self_collision=True, margin=MARGIN, rng=0, **bound)
            assert res.q.tolist() == general.q.tolist()
            assert [getattr(res, f) for f in fields] == [getattr(general, f) for f in fields]
            assert (res.collision is None) == (general.collision is None)
            if res.collision is not None:  # (coal's distance at the same q, to its last bits or so)
                assert res.collision.pair == general.collision.pair
                assert res.collision.distance == pytest.approx(general.collision.distance, abs=1e-12)
            if res.success:
                assert smallest_distance(panda, scene, res.q) >= MARGIN - 1e-9
    assert went_on[-1] and not all(went_on)  # (the elbow's start went on; most first starts ended their solve)


def test_the_next_call_with_another_margin_or_scene_is_judged_by_it(panda, cell):
    """The quick path keeps the last collision-free call's checks (KernelArm.last_clear); a call that
    changes the margin or the scene is judged by its own: a margin no answer can keep fails, the same
    margin passes again, and from an answer clear of the cell, a ball put at its elbow is avoided."""
    T = clear_targets(panda, cell, 1, 5)[0]
    q = kinik.solve(panda, T, scene=cell, margin=MARGIN, restarts=2).q
    assert smallest_distance(panda, cell, q) >= MARGIN - 1e-9
    far = kinik.solve(panda, T, scene=cell, margin=5.0, restarts=2)
    assert not far.success and "closer than the margin" in far.message
    assert kinik.solve(panda, T, scene=cell, margin=MARGIN, restarts=2).success
    ball = kinik.Scene([kinik.Sphere(0.08, panda.fk(q, "panda_link4").translation, name="ball")])
    assert smallest_distance(panda, ball, q) < 0  # (q itself: in collision with the ball)
    res = kinik.solve(panda, T, q, scene=ball, margin=MARGIN, restarts=40)
    assert res.q.tolist() != q.tolist()
    assert not res.success or smallest_distance(panda, ball, res.q) >= MARGIN - 1e-9


#: a Panda configuration (rad) and a ball at its elbow: q solves its own pose, in collision with the ball
ELBOW_Q = np.array([1.767, 1.086, 0.089, -2.214, -2.585, 1.428, -0.53])
ELBOW_BALL = kinik.Scene([kinik.Sphere(0.06, (-0.069, 0.31, 0.508), name="ball")])


@pytest.mark.parametrize("backend", ["compiled", "pinocchio"])
def test_a_start_in_collision_is_steered_out_of_it_within_the_task(panda, backend):
    """restarts=0: the one start (q0, which solves the pose) converges in collision with the ball; the null
    space of the 6-D pose (7 joints) swings the elbow out of it: a success in one start, at the target, clear
    by the margin. Without the steering the start was a failure (every start in collision)."""
    T = panda.fk(ELBOW_Q).homogeneous
    assert panda.in_collision(ELBOW_Q, ELBOW_BALL, self_collision=True, margin=MARGIN)
    res = kinik.solve(panda, T, ELBOW_Q, restarts=0, scene=ELBOW_BALL, self_collision=True, margin=MARGIN,
                      backend=backend)
    assert res.success and res.starts == 1, res.message
    assert smallest_distance(panda, ELBOW_BALL, res.q) >= MARGIN - 1e-9
    assert not panda.in_collision(res.q, ELBOW_BALL, self_collision=True, margin=MARGIN)
    assert np.allclose(panda.fk(res.q).homogeneous, T, atol=1e-6) and panda.within_limits(res.q)
    assert 0.05 < np.abs(res.q - ELBOW_Q).max() < 1.5  # (moved, along the elbow's circle: not another branch)


def test_the_kernel_and_the_pinocchio_path_steer_to_the_same_q(panda):
    """The two implementations of the clearance (kernel.clearance, kinik.clearance: Pinocchio's placements and
    joint Jacobians) take the same null-space steps."""
    T = panda.fk(ELBOW_Q).homogeneous
    a, b = (kinik.solve(panda, T, ELBOW_Q, restarts=0, scene=ELBOW_BALL, self_collision=True, margin=MARGIN,
                        backend=backend) for backend in ("compiled", "pinocchio"))
    assert a.backend == "compiled" and b.backend == "pinocchio"
    np.testing.assert_allclose(a.q, b.q, atol=1e-8)


def test_without_a_null_space_a_start_in_collision_is_not_steered(kinova):
    """A 6-joint arm on a pose has no null space: the start in collision stays a failure (restarts=0), and
    restarts find another branch clear of the ball."""
    data = kinova.model.createData()
    for q in kinova.random_configurations(60, 2):
        pin.forwardKinematics(kinova.model, data, q)
        elbow = data.oMi[3].translation  # (the third joint's origin)
        ball = kinik.Scene([kinik.Sphere(0.05, elbow, name="ball")])
        if kinova.in_collision(q, None, self_collision=True, margin=2 * MARGIN) or \
                not kinova.in_collision(q, ball, self_collision=True, margin=MARGIN):
            continue
        T = kinova.fk(q).homogeneous
        one = kinik.solve(kinova, T, q, restarts=0, scene=ball, self_collision=True, margin=MARGIN)
        assert not one.success and one.collision is not None and np.allclose(one.q, q, atol=1e-9)
        more = kinik.solve(kinova, T, q, scene=ball, self_collision=True, margin=MARGIN)
        if more.success:
            assert not kinova.in_collision(more.q, ball, self_collision=True, margin=MARGIN)
            return
    pytest.fail("no configuration with its elbow in the ball and another branch clear of it")


def test_solve_many_repairs_a_row_in_collision_from_its_q0(panda):
    """A row whose q0 solves its pose in collision is solved again from that q0 and steered clear: it stays
    near q0, as the row's own start was."""
    T = panda.fk(ELBOW_Q).homogeneous
    res = kinik.solve_many(panda, np.array([T, T]), q0=np.array([ELBOW_Q, ELBOW_Q]), restarts=0, scene=ELBOW_BALL,
                           self_collision=True, margin=MARGIN, workers=1)
    assert res.success.all()
    for q in res.q:
        assert smallest_distance(panda, ELBOW_BALL, q) >= MARGIN - 1e-9
        assert 0.05 < np.abs(q - ELBOW_Q).max() < 1.5  # (steered along the elbow's circle, near q0)


def test_odd_joints_steer_alike_on_both_paths(odd_arm):
    """The clearance's Jacobian through a continuous joint, a prismatic one and a joint off the chain: the
    kernel (its own chain) and the Pinocchio path (Pinocchio's joint Jacobians) take the same steps."""
    robot = odd_arm
    data = robot.model.createData()
    steered = 0
    for q in robot.random_configurations(12, 3):
        pin.forwardKinematics(robot.model, data, q)
        centre = data.oMi[robot.model.getJointId("j3")].translation + (0.0, 0.03, 0.05)  # (by l3's ball)
        scene = kinik.Scene([kinik.Sphere(0.05, centre, name="ball")])
        if not robot.in_collision(q, scene, margin=MARGIN):
            continue
        p = robot.position(q)
        a, b = (kinik.solve(robot, p, q, restarts=0, scene=scene, margin=MARGIN, backend=backend)
                for backend in ("compiled", "pinocchio"))
        assert a.backend == "compiled" and a.success == b.success
        np.testing.assert_allclose(a.q, b.q, atol=1e-8)
        if a.success:
            assert not robot.in_collision(a.q, scene, margin=MARGIN)
            assert np.linalg.norm(robot.position(a.q) - p) < 1e-6
            steered += np.abs(a.q - q).max() > 1e-3
    assert steered >= 3


def test_solves_in_many_scenes_keep_a_bounded_set_of_plans_and_answer_as_in_a_fresh_process(panda, cell):
    """The kernel's record of a scene solve (a records.Plan: the arm, its table, the scene's sphere covers and the
    margin) is made once per scene and margin and kept for the last PLANS_KEPT of them: solving in more scenes
    than that keeps no more, and a scene met again, its plan made again, gives the same answer bit for bit;
    each answer is clear of its own scene by the margin (coal, here)."""
    from kinik.compiled import PLANS_KEPT, kernel_arm_for

    T = clear_targets(panda, cell, 1, 7)[0]
    scenes = [kinik.Scene([_box((0.5, -0.4 + 0.08 * k, 0.6), (0.05, 0.05, 0.05), f"cube_{k}")])
              for k in range(PLANS_KEPT + 3)]
    first = [kinik.solve(panda, T, scene=s, margin=MARGIN, timeout=0.05) for s in scenes]
    arm = kernel_arm_for(panda, None)
    assert 0 < len(arm._plans) <= PLANS_KEPT
    again = kinik.solve(panda, T, scene=scenes[0], margin=MARGIN, timeout=0.05)  # (its plan was dropped)
    np.testing.assert_array_equal(again.q, first[0].q)
    for s, res in zip(scenes, first):
        assert res.success and smallest_distance(panda, s, res.q) >= MARGIN - 1e-9
