"""Sphere covers (kinik.spheres) are conservative: every point of a collision object lies in one of its
spheres, checked on each shape's own points (mesh vertices and points on its triangles, points sampled
inside primitives); and the kernel's bounds (kinik.kernel.cover) never exceed coal's distances."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik.kernel import records
from kinik.kernel.chain import build_chain
from kinik.kernel.cover import bounds
from kinik.kernel.kinematics import joint_poses
from kinik.loading import erd_share_dir
from kinik.spheres import object_spheres, robot_cover, scene_obstacles


def inside_some(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    return (np.linalg.norm(points[:, None] - centres[None], axis=2) <= radii[None] + 1e-12).any(axis=1)


def triangle_points(vertices, triangles, rng, per=5):
    """The vertices, and random points on every triangle (barycentric)."""
    w = rng.dirichlet(np.ones(3), size=(len(triangles), per))
    on = np.einsum("tkv,tvd->tkd", w, vertices[triangles]).reshape(-1, 3)
    return np.vstack([vertices, on])


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_every_point_of_every_mesh_is_inside_its_cover(name):
    robot = kinik.load(name)
    rng = np.random.default_rng(0)
    meshes = [g for g in robot.collision_model.geometryObjects if isinstance(g.geometry, coal.BVHModelBase)]
    assert meshes
    for g in meshes:
        m = g.geometry
        v = np.asarray(m.vertices(), dtype=float)
        t = np.array([[m.tri_indices(i)[k] for k in range(3)] for i in range(m.num_tris)])
        c, r = object_spheres(m)
        assert 1 <= len(r) <= 16
        assert inside_some(triangle_points(v, t, rng), c, r).all(), g.name
        assert r.max() < np.ptp(v, axis=0).max()  # (the cover is tighter than one sphere around the mesh)


def test_a_tube_s_cover_reaches_little_past_its_surface():
    """A closed tube mesh (radius 5 cm, 30 cm long) is covered by spheres centred on its axis: beside the
    tube, no point of any sphere lies more than 5 mm outside it (a sphere around a patch of its surface
    would reach out by its own radius), and the cover is still conservative."""
    r, h, k = 0.05, 0.15, 24
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    ring = np.c_[r * np.cos(a), r * np.sin(a)]
    v = np.r_[np.c_[ring, np.full(k, -h)], np.c_[ring, np.full(k, h)], [[0, 0, -h], [0, 0, h]]]
    tris = [t for i in range(k) for t in ((i, (i + 1) % k, k + i), ((i + 1) % k, k + (i + 1) % k, k + i),
                                           (2 * k, (i + 1) % k, i), (2 * k + 1, k + i, k + (i + 1) % k))]
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(tris), len(v))
    for t in tris:
        mesh.addTriangle(*(v[i].astype(float) for i in t))
    mesh.endModel()
    c, radii = object_spheres(mesh)
    assert inside_some(triangle_points(v, np.array(tris), np.random.default_rng(1)), c, radii).all()
    d = _ball(np.random.default_rng(2), 400)
    d /= np.linalg.norm(d, axis=1)[:, None]  # (directions: points on each sphere's surface)
    surface = (c[:, None] + radii[:, None, None] * d[None]).reshape(-1, 3)
    beside = surface[np.abs(surface[:, 2]) <= h]  # (past the flat ends, any sphere holding a disc bulges out)
    assert np.hypot(beside[:, 0], beside[:, 1]).max() - r < 0.005


def test_a_cylinder_s_cover_reaches_an_eighth_of_its_radius_past_its_side():
    """A cylinder (radius 3 cm, 30 cm long: two pieces per width) is cut into spheres on its axis, each
    reaching at most an eighth of its radius past its side."""
    c, radii = object_spheres(coal.Cylinder(0.03, 0.3))
    assert np.allclose(c[:, :2], 0.0) and (radii <= 0.03 * 1.125).all()


@pytest.mark.parametrize("shape, sample", [
    (coal.Box(0.4, 0.1, 0.02), lambda rng, n: np.r_[rng.uniform(-1, 1, (n, 3)),  # and the corners:
                                                    np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T]
     * [0.2, 0.05, 0.01]),
    (coal.Sphere(0.07), lambda rng, n: _ball(rng, n) * 0.07),
    (coal.Cylinder(0.03, 0.5), lambda rng, n: np.c_[_disc(rng, n) * 0.03, rng.uniform(-0.25, 0.25, n)]),
    (coal.Capsule(0.03, 0.5), lambda rng, n: np.r_[np.c_[_disc(rng, n) * 0.03, rng.uniform(-0.25, 0.25, n)],
                                                   _ball(rng, n) * 0.03 + [0, 0, 0.25],
                                                   _ball(rng, n) * 0.03 - [0, 0, 0.25]]),
])
def test_every_point_of_a_primitive_is_inside_its_cover(shape, sample):
    rng = np.random.default_rng(1)
    c, r = object_spheres(shape)
    assert inside_some(sample(rng, 20000), c, r).all()


def _ball(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None] * rng.uniform(0, 1, (n, 1)) ** (1 / 3)


def _disc(rng, n):
    a, s = rng.uniform(0, 2 * np.pi, n), np.sqrt(rng.uniform(0, 1, n))
    return np.c_[np.cos(a) * s, np.sin(a) * s]


def test_joint_poses_are_pinocchio_s():
    robot = kinik.load("panda")
    chain = build_chain(robot.model, robot.frame_id(), check=False)
    arm, data = chain.arm(), robot.model.createData()
    poses = np.empty((len(chain.path), 3, 4))
    for q in robot.random_configurations(20, 2):
        joint_poses(arm, q, poses)
        pin.forwardKinematics(robot.model, data, q)
        for i, k in enumerate(chain.path):
            assert np.allclose(poses[i], data.oMi[int(k) + 1].homogeneous[:3], atol=1e-12, rtol=0)


def _cell():
    T = np.eye(4)
    T[:3, 3] = (0.5, 0.1, 0.4)
    T[:3, :3] = pin.rpy.rpyToMatrix(0.3, -0.2, 0.5)
    mesh = erd_share_dir() / "example-robot-data/robots/panda_description/meshes/collision/link4.stl"
    return kinik.Scene([kinik.HalfSpace((0, 0.2, 1), 0.05), kinik.Box((0.3, 0.5, 0.05), T),
                        kinik.Sphere(0.1, (-0.3, 0.4, 0.5)), kinik.Capsule(0.05, 0.4, T @ _shift(0, 0.5, 0)),
                        kinik.Cylinder(0.08, 0.3, T @ _shift(0.2, -0.6, 0.1)),
                        kinik.Mesh(mesh, T @ _shift(-0.6, 0.0, 0.2), scale=1.5)])  # (bounded by its box)


def _shift(x, y, z):
    M = np.eye(4)
    M[:3, 3] = (x, y, z)
    return M


def test_the_kernel_s_bounds_never_exceed_coal_s_distances():
    """For every pair at random q: bound <= coal's distance of the two objects (both signed)."""
    robot, scene = kinik.load("panda"), _cell()
    model = robot._collision_model(scene, True)
    geometry = model.geometry
    data, gdata = robot.model.createData(), geometry.createData()
    checked = 0
    for q in robot.random_configurations(40, 3):
        b = model.bounds(q)
        pin.updateGeometryPlacements(robot.model, data, geometry, gdata, q)
        for k, p in enumerate(geometry.collisionPairs):
            ga, gb = geometry.geometryObjects[p.first], geometry.geometryObjects[p.second]
            Ma, Mb = gdata.oMg[p.first], gdata.oMg[p.second]
            request = coal.DistanceRequest()
            d = coal.distance(ga.geometry, coal.Transform3s(Ma.rotation, Ma.translation), gb.geometry,
                              coal.Transform3s(Mb.rotation, Mb.translation), request, coal.DistanceResult())
            if d > 0:  # (coal's distance is exact when apart; in contact it reports <= 0 for meshes)
                assert b[k] <= d + 1e-9, (model.pairs[k], b[k], d)
                checked += 1
    assert checked > 1000


def test_a_self_pair_s_bound_is_the_least_over_its_sphere_pairs():
    """With an infinite margin (every pair past the surrounding spheres' test), the kernel's bound on a pair of
    links is min over their spheres' pairs of |c_s - c_t| - rho_s - rho_t, every pair tried here in numpy
    (the spheres placed by Pinocchio's joint placements)."""
    robot = kinik.load("panda")
    model = robot._collision_model(None, True)
    arm, clear, _ = model._cover
    center, radius, link = np.array(clear.center), np.array(clear.radius), np.array(clear.link)
    start, pairs, path = np.array(clear.start), np.array(clear.pairs), np.array(arm.path)
    data = robot.model.createData()
    compared = 0
    for q in robot.random_configurations(30, 4):
        out = np.empty(len(pairs))
        bounds(arm, q, clear, np.inf, np.empty((len(path), 3, 4)), np.empty((len(radius), 3)), out)
        pin.forwardKinematics(robot.model, data, q)
        world = np.array([c if j < 0 else data.oMi[int(path[j]) + 1].act(c) for c, j in zip(center, link)])
        for k, (a, o) in enumerate(pairs):
            S, T = np.arange(start[a], start[a + 1]), np.arange(start[o], start[o + 1])
            if not len(S) or not len(T):
                assert out[k] == -np.inf  # (an object without spheres: checked exactly)
                continue
            d = np.linalg.norm(world[S][:, None] - world[T][None], axis=2)
            least = (d - radius[S][:, None] - radius[T][None]).min()
            assert out[k] == pytest.approx(least, abs=1e-12), (model.pairs[k], out[k], least)
            compared += 1
    assert compared > 1000


def test_with_a_margin_a_pair_under_it_gets_its_least_sphere_distance_and_a_clear_one_at_least_the_margin():
    """With a finite margin (most pairs cleared by the spheres around the objects, distances compared squared),
    a self pair whose sphere pairs come under the margin is bounded by the least of them, exactly; any other
    by a bound at least the margin; and the count returned is the pairs under it."""
    robot = kinik.load("panda")
    model = robot._collision_model(None, True)
    arm, clear, _ = model._cover
    radius, pairs = np.array(clear.radius), np.array(clear.pairs)
    poses, centres = np.empty((len(arm.path), 3, 4)), np.empty((len(radius), 3))
    under_seen = 0
    for margin in (0.0, 0.05):
        for q in robot.random_configurations(30, 5):
            exact, out = np.empty(len(pairs)), np.empty(len(pairs))
            bounds(arm, q, clear, np.inf, poses, centres, exact)  # (every sphere pair tried: the least)
            n = bounds(arm, q, clear, margin, poses, centres, out)
            under = exact < margin
            assert n == under.sum()
            assert np.allclose(out[under], exact[under], rtol=0, atol=1e-12)
            assert (out[~under] >= margin).all()
            under_seen += under.sum()
    assert under_seen > 20


def test_an_obstacle_s_primitive_distance_is_exact():
    """sphere_distance against each primitive equals coal's sphere-to-shape distance (a mesh's: at most it),
    and the ball around the obstacle (the kernel's first test) is never farther than the primitive."""
    scene = _cell()
    obstacles = scene_obstacles(scene)
    from kinik.kernel.cover import sphere_distance

    rng = np.random.default_rng(4)
    for b, shape in enumerate(scene):
        geom = shape.geometry()
        M = shape.matrix
        for _ in range(50):
            c, rho = rng.uniform(-1, 1, 3), 0.03
            ours = sphere_distance(obstacles, b, c[0], c[1], c[2], rho)
            ball = obstacles.ball[b]
            assert np.linalg.norm(c - ball[:3]) - rho - ball[3] <= ours + 1e-12, (shape.kind, c)
            request = coal.DistanceRequest()
            request.enable_signed_distance = True
            theirs = coal.distance(coal.Sphere(rho), coal.Transform3s(np.eye(3), c), geom,
                                   coal.Transform3s(M[:3, :3], M[:3, 3]), request, coal.DistanceResult())
            if shape.kind == "mesh":  # (a mesh is bounded by its box: never farther than the mesh)
                assert ours <= theirs + 1e-9 or theirs <= 0
            elif theirs > 0:
                assert ours == pytest.approx(theirs, abs=1e-6), (shape.kind, c)
            else:
                assert ours <= 1e-6


def test_an_object_off_the_chain_gets_no_spheres_and_is_always_checked():
    robot = kinik.load("panda")
    geometry = robot.collision_model
    cover = robot_cover(robot.model, geometry, np.array([0, 1], dtype=np.int64), geometry.ngeoms)  # joints 1-2 only
    for a, g in enumerate(geometry.geometryObjects):
        has = cover.start[a + 1] > cover.start[a]
        assert has == (g.parentJoint in (0, 1, 2))
    poses = np.empty((2, 3, 4))
    pairs = np.array([[geometry.ngeoms - 1, 0]], dtype=np.int64)  # (a finger's object: off the chain)
    out = np.empty(1)
    chain = build_chain(robot.model, robot.frame_id(), check=False)
    arm = build_chain(robot.model, robot.model.getFrameId("panda_link2"), check=False).arm()
    assert chain.path.size == 7 and arm.path.size == 2
    n = bounds(arm, robot.neutral(), records.clear(cover, scene_obstacles(None), pairs), 0.0, poses,
               np.empty((len(cover.radius), 3)), out)
    assert n == 1 and out[0] == -np.inf
