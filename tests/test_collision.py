"""Specification tests for collision queries (kinik/collision.py): Robot.in_collision, collisions, distance
and collision_pairs.

Every verdict is checked against a source independent of kinik's collision module:

- a probe robot (a ball of radius R moved by three prismatic joints, q = its centre) against obstacles
  whose signed distances plain numpy computes (box, sphere, capsule, cylinder, half-space);
- the Panda and the Kinova against a GeometryModel built here (the robot's collision objects, the
  obstacles made from their numbers, the pairs chosen from the URDF's joints and the SRDF file read
  here with xml.etree), run through Pinocchio's computeCollisions or coal.distance pair by pair.
"""

from __future__ import annotations

import itertools
import math
import threading
import xml.etree.ElementTree as ET

import coal
import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik import CollisionError, InvalidInputError
from kinik.collision import HULL_SLACK
from kinik.loading import erd_share_dir

R = 0.05  # m: the probe ball's radius
REASONS = {"adjacent", "srdf", "always touching", "same link"}
PANDA_SRDF = erd_share_dir() / "example-robot-data/robots/panda_description/srdf/panda.srdf"


# ------------------------------------------------------------------ the probe robot and numpy geometry
def probe_urdf(collision: bool = True) -> str:
    """A ball of radius R (link "probe") whose centre is q = (x, y, z) (m), within [-2, 2] each."""
    ball = f'<collision><geometry><sphere radius="{R}"/></geometry></collision>' if collision else ""
    joints = "".join(
        f'<joint name="{j}" type="prismatic"><parent link="{a}"/><child link="{b}"/><axis xyz="{axis}"/>'
        f'<limit lower="-2" upper="2" effort="1" velocity="1"/></joint>'
        for j, a, b, axis in [("x", "base", "lx", "1 0 0"), ("y", "lx", "ly", "0 1 0"), ("z", "ly", "probe", "0 0 1")])
    return (f'<robot name="probe"><link name="base"/><link name="lx"/><link name="ly"/>'
            f'<link name="probe">{ball}</link>{joints}</robot>')


@pytest.fixture(scope="module")
def probe():
    return kinik.load_urdf_string(probe_urdf())


def rot(axis, angle) -> np.ndarray:
    return pin.AngleAxis(angle, np.array(axis, dtype=float) / np.linalg.norm(axis)).toRotationMatrix()


def pose(R_, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_, t
    return T


def tf(M) -> coal.Transform3s:
    M = M.homogeneous if isinstance(M, pin.SE3) else np.asarray(M)
    return coal.Transform3s(np.array(M[:3, :3]), np.array(M[:3, 3]))


def to_local(T, c):
    return T[:3, :3].T @ (np.asarray(c) - T[:3, 3])


def sd_box(c, T, size):
    q = np.abs(to_local(T, c)) - np.asarray(size) / 2
    return np.linalg.norm(np.maximum(q, 0)) + min(q.max(), 0.0)


def sd_sphere(c, center, radius):
    return np.linalg.norm(np.asarray(c) - center) - radius


def sd_capsule(c, T, radius, length):
    p = to_local(T, c)
    return np.linalg.norm(p - (0, 0, np.clip(p[2], -length / 2, length / 2))) - radius


def sd_cylinder(c, T, radius, length):
    p = to_local(T, c)
    dr, dz = math.hypot(p[0], p[1]) - radius, abs(p[2]) - length / 2
    return min(max(dr, dz), 0.0) + math.hypot(max(dr, 0.0), max(dz, 0.0))


def sd_halfspace(c, normal, offset):
    """n.x <= offset with n not unit: the signed distance is (n.c - offset) / |n|."""
    n = np.asarray(normal, dtype=float)
    return (n @ c - offset) / np.linalg.norm(n)


T_BOX = pose(rot((1, 2, 3), 0.7), (0.3, -0.2, 0.1))
T_CAP = pose(rot((1, 0, 0), 1.2), (-0.3, 0.25, 0.0))
T_CYL = pose(rot((0, 1, 1), 0.5), (0.0, 0.0, 0.4))
WALL = ((1.0, 1.0, -0.5), -0.45)  # (normal, offset), not unit: the solid n.x <= offset

#: (kinik shape, signed distance of a point to it, m) for the probe tests
PROBE_OBSTACLES = [
    (kinik.Box((0.3, 0.2, 0.4), T_BOX, name="box"), lambda c: sd_box(c, T_BOX, (0.3, 0.2, 0.4))),
    (kinik.Sphere(0.15, (-0.2, -0.3, 0.2), name="ball"), lambda c: sd_sphere(c, (-0.2, -0.3, 0.2), 0.15)),
    (kinik.Capsule(0.08, 0.3, T_CAP, name="rod"), lambda c: sd_capsule(c, T_CAP, 0.08, 0.3)),
    (kinik.Cylinder(0.1, 0.25, T_CYL, name="can"), lambda c: sd_cylinder(c, T_CYL, 0.1, 0.25)),
    (kinik.HalfSpace(*WALL, name="wall"), lambda c: sd_halfspace(c, *WALL)),
]


@pytest.fixture(scope="module")
def probe_scene():
    return kinik.Scene([shape for shape, _ in PROBE_OBSTACLES])


def expected_distances(c) -> dict:
    """{obstacle name: signed distance (m) from the probe ball at c}, by numpy."""
    return {shape.name: sd(np.asarray(c)) - R for shape, sd in PROBE_OBSTACLES}


def probe_points(n, seed):
    """Ball centres around the obstacles, none within 0.2 mm of touching any (coal's GJK works to ~1e-6)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        c = rng.uniform([-0.6, -0.6, -0.3], [0.6, 0.6, 0.7])
        d = np.array(list(expected_distances(c).values()))
        if np.all(np.abs(d) > 2e-4) and np.all(np.abs(d - 0.03) > 2e-4):
            out.append(c)
    return out


# ------------------------------------------------------------------ probe: exact answers
def test_a_ball_below_a_table_collides_and_above_it_does_not(probe):
    table = kinik.Scene([kinik.HalfSpace((0, 0, 1), 0.1, name="table")])  # z <= 0.1
    for z, inside in [(0.0, True), (0.1 + R - 0.001, True), (0.1 + R + 0.001, False), (0.6, False), (-1.5, True)]:
        q = np.array([0.3, -0.4, z])
        assert probe.in_collision(q, table) is inside
        assert probe.collisions(q, table) == ([("probe", "table")] if inside else [])
        assert probe.distance(q, table).distance == pytest.approx(z - 0.1 - R, abs=1e-9)  # (n.c - offset - r)


@pytest.mark.parametrize("normal", [(0, 0, 1), (0, 0.3, 1), (-1, 2, 0.5)])
def test_a_margin_larger_than_the_gap_collides_and_a_smaller_one_does_not(probe, normal):
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    scene = kinik.Scene([kinik.HalfSpace(normal, 0.2 * np.linalg.norm(normal), name="floor")])  # n.x <= 0.2
    for gap in (0.0005, 0.004, 0.008, 0.03):
        c = np.array([0.1, -0.2, 0.3])
        c = c + (0.2 + R + gap - n @ c) * n  # the ball `gap` above the plane
        assert not probe.in_collision(c, scene)
        assert probe.in_collision(c, scene, margin=1.25 * gap), gap
        assert probe.collisions(c, scene, margin=1.25 * gap) == [("probe", "floor")]
        assert not probe.in_collision(c, scene, margin=0.8 * gap)
        assert probe.collisions(c, scene, margin=0.8 * gap) == []


def test_the_probe_against_every_kind_of_obstacle_agrees_with_numpy_geometry(probe, probe_scene):
    hits = near = 0
    for c in probe_points(300, seed=1):
        d = expected_distances(c)
        inside = {name for name, v in d.items() if v < 0}
        within = {name for name, v in d.items() if v < 0.03}
        hits += bool(inside)
        near += bool(within - inside)
        assert probe.in_collision(c, probe_scene) == bool(inside)
        assert {b for _, b in probe.collisions(c, probe_scene)} == inside
        assert probe.in_collision(c, probe_scene, margin=0.03) == bool(within)
        assert {b for _, b in probe.collisions(c, probe_scene, margin=0.03)} == within
        best = min(d, key=d.get)
        got = probe.distance(c, probe_scene)
        assert (got.distance < 0) == bool(inside)
        if d[best] > 0 or best != "can":  # (coal's depth into a cylinder is EPA's estimate: up to 1 cm off here)
            assert got.distance == pytest.approx(d[best], abs=2e-5)
        if sorted(d.values())[1] - d[best] > 1e-3:
            assert got.pair == ("probe", best)
        if got.distance > 0:
            assert np.linalg.norm(got.points[0] - got.points[1]) == pytest.approx(got.distance, abs=1e-6)
            assert np.linalg.norm(got.points[0] - c) == pytest.approx(R, abs=1e-6)  # (on the ball)
    assert 30 < hits < 270 and near > 10  # (both verdicts, and the margin's band, are exercised)


def test_without_a_pair_to_check_nothing_collides_and_the_distance_is_infinite(probe):
    q = np.zeros(3)  # one collision object: no self-collision pair
    assert probe.collision_pairs().checked == ()
    assert not probe.in_collision(q) and probe.collisions(q) == []
    d = probe.distance(q)
    assert d.distance == math.inf and d.pair is None and np.isnan(d.points).all()
    empty = kinik.Scene([])
    assert not probe.in_collision(q, empty, self_collision=False)


def test_obstacle_names_are_the_scenes(probe):
    scene = kinik.Scene([kinik.Box((0.2, 0.2, 0.2)), kinik.Sphere(0.1, (0.05, 0, 0)), kinik.Sphere(0.1, (1, 1, 1))])
    assert probe.collisions(np.zeros(3), scene) == [("probe", "box_0"), ("probe", "sphere_1")]
    assert probe.collisions(np.ones(3), scene) == [("probe", "sphere_2")]


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("call, match", [
    (lambda r, q: r.in_collision(q, [kinik.Box((1, 1, 1))]), "kinik.Scene"),
    (lambda r, q: r.in_collision(q, kinik.Box((1, 1, 1))), "kinik.Scene"),
    (lambda r, q: r.collisions(q, "table"), "kinik.Scene"),
    (lambda r, q: r.distance(q, {"table": kinik.HalfSpace()}), "kinik.Scene"),
    (lambda r, q: r.in_collision(q, margin=-0.01), "margin"),
    (lambda r, q: r.collisions(q, margin=np.nan), "margin"),
    (lambda r, q: r.in_collision(q, margin=math.inf), "margin"),
    (lambda r, q: r.in_collision(q, margin=True), "margin"),
    (lambda r, q: r.in_collision(q, margin="0.01"), "margin"),
    (lambda r, q: r.in_collision(q, self_collision=1), "self_collision"),
    (lambda r, q: r.distance(q, self_collision="yes"), "self_collision"),
    (lambda r, q: r.in_collision(q, None, self_collision=False), "nothing to check"),
    (lambda r, q: r.in_collision(q[:2]), "q"),
    (lambda r, q: r.collisions(np.array([0.0, np.nan, 0.0])), "q"),
])
def test_bad_queries_are_refused_saying_what_is_wrong(probe, call, match):
    with pytest.raises(InvalidInputError, match=match):
        call(probe, np.zeros(3))


def test_a_robot_without_collision_geometry_cannot_be_checked_for_self_collision():
    bare = kinik.load_urdf_string(probe_urdf(collision=False))
    for call in (lambda: bare.in_collision(np.zeros(3)), lambda: bare.collisions(np.zeros(3)),
                 lambda: bare.distance(np.zeros(3)), bare.collision_pairs):
        with pytest.raises(CollisionError, match="no collision geometry.*<collision>"):
            call()


# ------------------------------------------------------------------ which self-collision pairs (independent)
def linked(robot: kinik.Robot):
    """(links with <collision>, adjacent(a, b)) from the URDF text, read here.

    Two links are adjacent when they move as one body (fixed joints, or joints locked by `lock`, between
    them), or when one joint of the URDF joins their bodies (the bodies its fixed joints make: locking a
    joint makes no new neighbours)."""
    root = ET.fromstring(robot.urdf)
    links = [link.get("name") for link in root.iter("link")]
    joints = [(j.get("name"), j.get("type"), j.find("parent").get("link"), j.find("child").get("link"))
              for j in root.iter("joint")]
    locked, r = set(), robot
    while r is not None:
        locked |= set(r.locked)
        r = r.parent

    def bodies(rigid):
        up = {link: link for link in links}

        def find(x):
            while up[x] != x:
                x = up[x]
            return x

        for name, kind, a, b in joints:
            if rigid(name, kind):
                up[find(b)] = find(a)
        return find

    urdf_body = bodies(lambda name, kind: kind == "fixed")
    robot_body = bodies(lambda name, kind: kind == "fixed" or name in locked)
    neighbours = {frozenset((urdf_body(a), urdf_body(b))) for name, kind, a, b in joints if kind != "fixed"}

    def adjacent(a, b):
        return (robot_body(a) == robot_body(b) or urdf_body(a) == urdf_body(b)
                or frozenset((urdf_body(a), urdf_body(b))) in neighbours)

    with_geometry = [link.get("name") for link in root.iter("link") if link.find("collision") is not None]
    return with_geometry, adjacent


def srdf_disabled(path) -> set:
    return {frozenset((d.get("link1"), d.get("link2"))) for d in ET.parse(path).getroot().iter("disable_collisions")}


def expected_self_pairs(robot, disabled=frozenset()) -> set:
    links, adjacent = linked(robot)
    return {frozenset(p) for p in itertools.combinations(links, 2)
            if not adjacent(*p) and frozenset(p) not in disabled}


def test_every_dropped_pair_of_the_panda_says_why(panda):
    pairs = panda.collision_pairs()
    _, adjacent = linked(panda)
    disabled = srdf_disabled(PANDA_SRDF)
    assert set(pairs.dropped.values()) <= REASONS
    for (a, b), why in pairs.dropped.items():
        assert (why == "same link") == (a == b)
        if why == "adjacent":
            assert adjacent(a, b), (a, b)
        if why == "srdf":
            assert frozenset((a, b)) in disabled and not adjacent(a, b), (a, b)
    assert not {frozenset(p) for p in pairs.checked} & {frozenset(p) for p in pairs.dropped}


def test_the_panda_checks_exactly_its_non_adjacent_pairs_the_srdf_leaves(panda):
    disabled = srdf_disabled(PANDA_SRDF)
    assert len(disabled) > 20  # (the file was read)
    checked = [frozenset(p) for p in panda.collision_pairs().checked]
    assert len(checked) == len(set(checked))
    assert not set(checked) & disabled  # no disable_collisions pair is ever checked, in either order
    _, adjacent = linked(panda)
    assert not any(adjacent(*p) for p in checked)
    assert set(checked) == expected_self_pairs(panda, disabled)


def test_without_an_srdf_only_pairs_touching_everywhere_are_dropped_beyond_adjacent_ones(kinova):
    assert kinova.srdf is None
    pairs = kinova.collision_pairs()
    assert set(pairs.dropped.values()) <= REASONS and "srdf" not in pairs.dropped.values()
    always = {frozenset(p) for p, why in pairs.dropped.items() if why == "always touching"}
    assert always  # (link_2 and link_4: the short link 3 keeps their balls together)
    checked = {frozenset(p) for p in pairs.checked}
    _, adjacent = linked(kinova)
    assert not any(adjacent(*p) for p in checked)
    assert checked | always == expected_self_pairs(kinova) and not checked & always

    # every "always touching" pair is in collision at configurations drawn here (coal on the objects directly)
    geometry = kinova.collision_model
    link_of = [kinova.model.frames[g.parentFrame].name for g in geometry.geometryObjects]
    data, gdata = kinova.model.createData(), geometry.createData()
    rng = np.random.default_rng(2024)
    for _ in range(100):
        q = rng.uniform(kinova.lower, kinova.upper)
        pin.updateGeometryPlacements(kinova.model, data, geometry, gdata, q)
        for pair in always:
            a, b = tuple(pair)
            assert any(coal.collide(geometry.geometryObjects[i].geometry, tf(gdata.oMg[i]),
                                    geometry.geometryObjects[j].geometry, tf(gdata.oMg[j]),
                                    coal.CollisionRequest(), coal.CollisionResult())
                       for i in range(geometry.ngeoms) for j in range(geometry.ngeoms)
                       if link_of[i] == a and link_of[j] == b)


# ------------------------------------------------------------------ the Panda in a cell
#: the cell: a table top (z <= 0), two boxes and a ball, as numbers kinik's shapes and coal's are made from
CELL = [
    ("table", "halfspace", ((0.0, 0.0, 1.0), 0.0)),
    ("crate", "box", ((0.3, 0.3, 0.3), pose(rot((0, 0, 1), 0.4), (0.5, 0.0, 0.3)))),
    ("shelf", "box", ((0.1, 0.6, 0.2), pose(rot((1, 1, 0), 0.3), (0.0, 0.5, 0.5)))),
    ("ball", "sphere", (0.1, (-0.4, -0.3, 0.6))),
]


def kinik_cell() -> kinik.Scene:
    make = {"halfspace": lambda n, d, name: kinik.HalfSpace(n, d, name=name),
            "box": lambda size, T, name: kinik.Box(size, T, name=name),
            "sphere": lambda r, c, name: kinik.Sphere(r, c, name=name)}
    return kinik.Scene([make[kind](*args, name) for name, kind, args in CELL])


def coal_cell() -> list:
    """[(name, coal geometry, 4x4 placement)], made here from CELL's numbers."""
    out = []
    for name, kind, args in CELL:
        if kind == "halfspace":
            out.append((name, coal.Halfspace(np.array(args[0]), args[1]), np.eye(4)))
        elif kind == "box":
            out.append((name, coal.Box(*args[0]), args[1]))
        else:
            out.append((name, coal.Sphere(args[0]), pose(np.eye(3), args[1])))
    return out


@pytest.fixture(scope="module")
def cell():
    return kinik_cell()


class Reference:
    """The robot's collision objects and the cell's obstacles in a GeometryModel built here, with the pairs
    this file expects (self pairs from the URDF and SRDF, every moving object against every obstacle)."""

    def __init__(self, robot, expected_pairs, obstacles):
        geometry = pin.GeometryModel()
        for g in robot.collision_model.geometryObjects:
            geometry.addGeometryObject(g.copy())
        n = geometry.ngeoms
        names = [robot.model.frames[g.parentFrame].name for g in geometry.geometryObjects]
        for name, geom, T in obstacles:
            geometry.addGeometryObject(pin.GeometryObject(name, 0, 0, pin.SE3(T), geom))
            names.append(name)
        self.pairs = [(a, b) for a in range(n) for b in range(a + 1, n)
                      if frozenset((names[a], names[b])) in expected_pairs]
        self.pairs += [(a, b) for a in range(n) if geometry.geometryObjects[a].parentJoint != 0
                       for b in range(n, geometry.ngeoms)]
        for a, b in self.pairs:
            geometry.addCollisionPair(pin.CollisionPair(a, b))
        self.robot, self.geometry, self.names = robot, geometry, names
        self.data = robot.model.createData()

    def collisions(self, q, margin=0.0) -> set:
        gdata = self.geometry.createData()
        for request in gdata.collisionRequests:
            request.security_margin = margin
        pin.computeCollisions(self.robot.model, self.data, self.geometry, gdata, q, False)
        return {(self.names[a], self.names[b]) for (a, b), r in zip(self.pairs, gdata.collisionResults)
                if r.isCollision()}

    def distances(self, q) -> list:
        """[(coal's distance, (name, name), the pair's objects), ...] pair by pair."""
        gdata = self.geometry.createData()
        pin.updateGeometryPlacements(self.robot.model, self.data, self.geometry, gdata, q)
        out = []
        for a, b in self.pairs:
            request = coal.DistanceRequest()
            request.enable_signed_distance = True
            d = coal.distance(self.geometry.geometryObjects[a].geometry, tf(gdata.oMg[a]),
                              self.geometry.geometryObjects[b].geometry, tf(gdata.oMg[b]), request,
                              coal.DistanceResult())
            out.append((d, (self.names[a], self.names[b])))
        return out


@pytest.fixture(scope="module")
def reference(panda):
    return Reference(panda, expected_self_pairs(panda, srdf_disabled(PANDA_SRDF)), coal_cell())


@pytest.fixture(scope="module")
def panda_qs(panda):
    return panda.random_configurations(300, rng=11)


def test_in_collision_agrees_with_collisions_and_margins_only_add_collisions(panda, cell, panda_qs):
    hits = added = 0
    for q in panda_qs:
        plain, wide = set(panda.collisions(q, cell)), set(panda.collisions(q, cell, margin=0.02))
        assert panda.in_collision(q, cell) == bool(plain)
        assert panda.in_collision(q, cell, margin=0.02) == bool(wide)
        assert plain <= wide  # (a margin never removes a collision)
        hits += bool(plain)
        added += bool(wide - plain)
    assert 30 < hits < 270 and added > 10  # (both verdicts, and the margin's band, are exercised)


def test_collisions_are_those_pinocchio_finds_on_a_geometry_model_built_here(panda, cell, reference, panda_qs):
    for q in panda_qs[:150]:
        for margin in (0.0, 0.02):
            assert set(panda.collisions(q, cell, margin=margin)) == reference.collisions(q, margin)
    for q in panda_qs[150:200]:  # self-collision alone, and the obstacles alone
        expected = reference.collisions(q)
        obstacles = {pair for pair in expected if pair[1] in cell.names}
        assert set(panda.collisions(q)) == expected - obstacles
        assert set(panda.collisions(q, cell, self_collision=False)) == obstacles


def test_the_distance_is_negative_exactly_when_in_collision(panda, cell, panda_qs):
    for q in panda_qs:
        d = panda.distance(q, cell)
        assert (d.distance < 0) == panda.in_collision(q, cell)
        if d.distance < 0:
            assert d.pair in panda.collisions(q, cell)  # (the deepest pair)


@pytest.mark.parametrize("x", [0.5, 0.13, 0.06])
def test_the_witness_points_are_each_body_s_nearest_or_deepest_point(probe, x):
    """A ball of radius R at (x, 0, 0) beside a ball of 0.1 m at the origin: clear or penetrating, the points
    lie on the line of centres, on each ball's surface, |x| - R - 0.1 apart (signed)."""
    d = probe.distance(np.array([x, 0.0, 0.0]), kinik.Scene([kinik.Sphere(0.1, (0.0, 0.0, 0.0))]),
                       self_collision=False)
    assert d.distance == pytest.approx(x - R - 0.1, abs=1e-9)
    np.testing.assert_allclose(d.points, [[x - R, 0.0, 0.0], [0.1, 0.0, 0.0]], atol=1e-9)
    assert np.linalg.norm(d.points[1] - d.points[0]) == pytest.approx(abs(d.distance), abs=1e-9)


def test_when_clear_the_distance_is_coals_smallest_over_the_pairs(panda, cell, reference, panda_qs):
    clear = [q for q in panda_qs if not panda.in_collision(q, cell)][:6]
    assert len(clear) == 6
    for q in clear:
        d = panda.distance(q, cell)
        pairs = reference.distances(q)
        best, pair = min(pairs, key=lambda p: p[0])
        assert d.distance == pytest.approx(best, abs=1e-7)
        assert d.pair == pair
        assert np.linalg.norm(d.points[0] - d.points[1]) == pytest.approx(d.distance, abs=1e-6)


def test_each_mesh_s_hull_bounds_its_distances_from_below(panda, cell, panda_qs):
    """The first stage of the exact check: a mesh's convex hull holds the mesh, so a pair's hull distance is at
    most its mesh distance, and hulls clear by the margin mean meshes clear by it."""
    model = panda._collision_model(cell, True)
    assert model._hulls is not None  # (the Panda's links are meshes)
    data = panda.model.createData()
    meshes, hulls = model.geometry.createData(), model._hulls.createData()
    for q in panda_qs[:40]:
        pin.updateGeometryPlacements(panda.model, data, model.geometry, meshes, q)
        pin.updateGeometryPlacements(panda.model, data, model._hulls, hulls, q)
        for k in range(len(model.pairs)):
            d_mesh = pin.computeDistance(model.geometry, meshes, k).min_distance
            d_hull = pin.computeDistance(model._hulls, hulls, k).min_distance
            assert d_hull <= d_mesh + HULL_SLACK / 10  # (GJK's tolerance: the slack the first stage allows for)


def test_a_pair_whose_hulls_touch_is_decided_by_its_meshes(panda, cell):
    """The fingers' meshes are not convex: where their hulls come within the margin and the meshes do not,
    the meshes decide (the answer is coal's on the meshes, the hulls only skip the pairs they prove clear)."""
    model = panda._collision_model(cell, True)
    margin = 0.01
    data = panda.model.createData()
    meshes, hulls = model.geometry.createData(), model._hulls.createData()
    for g in (meshes, hulls):
        for request in g.collisionRequests:
            request.security_margin = margin
    decided = 0
    for q in panda.random_configurations(400, rng=0):
        bound = model.bounds(q)
        flagged = np.flatnonzero(bound < margin).tolist()
        pin.updateGeometryPlacements(panda.model, data, model.geometry, meshes, q)
        pin.updateGeometryPlacements(panda.model, data, model._hulls, hulls, q)
        by_mesh = [k for k in flagged if pin.computeCollision(model.geometry, meshes, k)]
        by_hull = [k for k in flagged if pin.computeCollision(model._hulls, hulls, k)]
        assert set(by_mesh) <= set(by_hull)
        decided += len(set(by_hull) - set(by_mesh))
        assert model.collides(q, bound, margin) == bool(by_mesh)
    assert decided > 0  # (some pair's hulls touched where its meshes were clear)


# ------------------------------------------------------------------ locked joints
def test_the_panda_as_loaded_has_its_fingers_locked(panda):
    assert set(panda.locked) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert all("finger" not in name for name in panda.joint_names)


@pytest.fixture(scope="module")
def locked(panda):
    return panda.lock({"panda_joint7": 0.3})


def test_a_locked_robot_checks_its_non_adjacent_pairs_and_answers_as_its_parent(panda, locked, cell):
    disabled = srdf_disabled(PANDA_SRDF)
    assert {frozenset(p) for p in locked.collision_pairs().checked} == expected_self_pairs(locked, disabled)
    for q in locked.random_configurations(120, rng=5):
        full = locked.expand(q)
        assert locked.in_collision(q, cell) == panda.in_collision(full, cell)
        assert set(locked.collisions(q, cell, margin=0.02)) == set(panda.collisions(full, cell, margin=0.02))


def test_a_locked_robot_still_checks_link5_against_the_fingers(panda, locked):
    """Joint 7 locked makes link 7, the hand and the fingers one body with link 6; link 5 and the fingers
    stay apart by joint 6 (not adjacent, not in the SRDF): near the lower limit of joint 6 they are the
    closest pair, within 1 cm (coal, pair by pair, on the locked robot's own geometry)."""
    q = locked.reduce(panda.neutral())
    q[5] = locked.lower[5]
    reference = Reference(locked, expected_self_pairs(locked, srdf_disabled(PANDA_SRDF)), [])
    gap, pair = min(reference.distances(q), key=lambda p: p[0])
    assert pair[0] == "panda_link5" and "finger" in pair[1] and 0 < gap < 0.01
    assert not locked.in_collision(q) and not locked.collisions(q)
    assert locked.in_collision(q, margin=0.01) and pair in locked.collisions(q, margin=0.01)
    assert panda.in_collision(locked.expand(q), margin=0.01)
    d = locked.distance(q)
    assert d.distance == pytest.approx(gap, abs=1e-7) and d.pair == pair


# ------------------------------------------------------------------ threads
def test_four_threads_at_once_answer_as_one_thread_does(panda):
    scene = kinik_cell()  # (a new Scene, equal to the cell: its collision model is found again)
    qs = panda.random_configurations(40, rng=99)

    def answers(q):
        d = panda.distance(q, scene)
        return (panda.in_collision(q, scene), panda.in_collision(q, scene, margin=0.03),
                frozenset(panda.collisions(q, scene)), d.distance, d.pair)

    start = threading.Barrier(4)
    results: dict = {}
    errors: list = []

    def work(k):
        try:
            start.wait()
            order = range(len(qs)) if k % 2 == 0 else range(len(qs) - 1, -1, -1)
            results[k] = {i: answers(qs[i]) for i in order}
        except Exception as err:  # pragma: no cover - reported below
            errors.append(err)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    alone = {i: answers(q) for i, q in enumerate(qs)}
    assert any(a[0] for a in alone.values()) and not all(a[0] for a in alone.values())
    for k in range(4):
        for i, (hit, near, pairs, distance, pair) in results[k].items():
            assert (hit, near, pairs, pair) == alone[i][:3] + (alone[i][4],)
            assert distance == pytest.approx(alone[i][3], abs=1e-9)
