"""Specification tests for kinik.Scene and its obstacle shapes (kinik/scene.py).

What a shape means is judged by coal itself on the geometry kinik hands it, against plain numpy
geometry: a tiny ball at a point inside a box (full side lengths, at its pose) collides with it, one just
outside does not; a sphere's signed distance to a half-space is n.c - offset - r. Scene.from_urdf is
checked against placements computed here from the URDF's numbers (rpy by hand), and against an arm
that reaches into the cell.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import pickle

import coal
import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik import SceneError

TINY = 1e-5  # m: the radius of the ball that probes a point


# ------------------------------------------------------------------ helpers (independent of kinik)
def rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF's rpy: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def pose(xyz=(0.0, 0.0, 0.0), angles=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy(*angles)
    T[:3, 3] = xyz
    return T


def tf(T: np.ndarray) -> coal.Transform3s:
    return coal.Transform3s(np.array(T[:3, :3]), np.array(T[:3, 3]))


def touches(shape: kinik.Shape, center, radius: float = TINY) -> bool:
    """coal's verdict on a ball of `radius` at `center` (world frame) against the shape at its pose."""
    return coal.collide(shape.geometry(), tf(shape.matrix), coal.Sphere(radius), tf(pose(center)),
                        coal.CollisionRequest(), coal.CollisionResult())


def signed_distance(shape: kinik.Shape, center, radius: float) -> float:
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    return coal.distance(shape.geometry(), tf(shape.matrix), coal.Sphere(radius), tf(pose(center)), request,
                         coal.DistanceResult())


def write_cube_stl(path, half: float = 0.1) -> None:
    """An ASCII STL of the cube [-half, half]^3 (12 triangles, outward normals)."""
    V = np.array(list(itertools.product([-half, half], repeat=3)))
    lines = ["solid cube"]
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for side in (-1.0, 1.0):
            quad = sorted((i for i in range(8) if np.sign(V[i, axis]) == side),
                          key=lambda i: math.atan2(V[i, v], V[i, u]))
            for tri in ((quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])):
                a, b, c = V[list(tri)]
                n = np.cross(b - a, c - a)
                if n[axis] * side < 0:  # (outward)
                    tri, n = tri[::-1], -n
                n = n / np.linalg.norm(n)
                lines.append(f"facet normal {n[0]} {n[1]} {n[2]}")
                lines.append(" outer loop")
                lines += [f"  vertex {V[i][0]} {V[i][1]} {V[i][2]}" for i in tri]
                lines.append(" endloop")
                lines.append("endfacet")
    lines.append("endsolid cube")
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def cube_stl(tmp_path):
    path = tmp_path / "cube.stl"
    write_cube_stl(path)
    return path


T_BOX = pose((0.5, -0.2, 0.3), (0.3, -0.2, 0.7))


# ------------------------------------------------------------------ what each shape is
def test_a_box_has_full_side_lengths_centred_on_its_pose():
    size = np.array([0.4, 0.8, 0.02])
    box = kinik.Box(size, pose=T_BOX, name="shelf")
    assert box.size == (0.4, 0.8, 0.02) and box.name == "shelf" and box.kind == "box"
    np.testing.assert_allclose(box.matrix, T_BOX, atol=1e-12)
    h = size / 2
    for corner in itertools.product([-1, 1], repeat=3):
        local = 0.95 * h * np.array(corner)  # just inside each corner
        assert touches(box, T_BOX[:3, :3] @ local + T_BOX[:3, 3])
    for axis in range(3):
        for side in (-1, 1):
            out = np.zeros(3)
            out[axis] = side * (h[axis] + 0.005)  # 5 mm outside each face
            assert not touches(box, T_BOX[:3, :3] @ out + T_BOX[:3, 3])
            assert signed_distance(box, T_BOX[:3, :3] @ out + T_BOX[:3, 3], TINY) == pytest.approx(0.005 - TINY,
                                                                                                   abs=1e-7)


def test_a_pose_may_be_an_se3_or_a_4x4_array_and_defaults_to_the_identity():
    M = pin.SE3(T_BOX)
    a, b = kinik.Box((0.1, 0.2, 0.3), pose=M), kinik.Box((0.1, 0.2, 0.3), pose=T_BOX)
    assert a == b and hash(a) == hash(b)
    assert a.placement.isApprox(M, 1e-12)
    np.testing.assert_allclose(kinik.Box((1, 1, 1)).matrix, np.eye(4))
    assert isinstance(a.pose, tuple) and len(a.pose) == 16


def test_a_sphere_is_the_ball_of_its_radius_about_its_center():
    s = kinik.Sphere(0.1, center=(0.5, 0.0, 0.3))
    np.testing.assert_allclose(s.matrix, pose((0.5, 0.0, 0.3)))
    for d in np.eye(3):
        assert touches(s, np.array([0.5, 0.0, 0.3]) + 0.099 * d)
        assert not touches(s, np.array([0.5, 0.0, 0.3]) - 0.101 * d)
    c = np.array([0.7, 0.2, 0.1])
    expected = np.linalg.norm(c - (0.5, 0.0, 0.3)) - 0.1 - 0.02
    assert signed_distance(s, c, 0.02) == pytest.approx(expected, abs=1e-7)


def test_a_capsule_is_the_points_within_its_radius_of_a_segment_along_local_z():
    R, L = 0.05, 0.4
    cap = kinik.Capsule(R, L, pose=T_BOX)
    z = T_BOX[:3, 2]
    c = T_BOX[:3, 3]
    assert touches(cap, c + (L / 2 + 0.9 * R) * z)  # in the end cap (length excludes the caps)
    assert not touches(cap, c + (L / 2 + 1.1 * R) * z)
    assert touches(cap, c + 0.9 * R * T_BOX[:3, 0])
    assert not touches(cap, c + 1.1 * R * T_BOX[:3, 0])
    # next to the end cap, off axis: within the radius of the segment's end, not of its line
    p = c + (L / 2 + 0.6 * R) * z + 0.6 * R * T_BOX[:3, 1]  # (0.85 R from the end point)
    assert touches(cap, p)


def test_a_cylinder_is_a_solid_with_flat_ends_along_local_z():
    R, L = 0.05, 0.4
    cyl = kinik.Cylinder(R, L, pose=T_BOX)
    x, y, z, c = T_BOX[:3, 0], T_BOX[:3, 1], T_BOX[:3, 2], T_BOX[:3, 3]
    assert touches(cyl, c)
    assert touches(cyl, c + (L / 2 - 0.01) * z + 0.95 * R * x)  # by the rim, inside
    assert not touches(cyl, c + (L / 2 + 0.01) * z)  # past the flat end (a capsule would hold it)
    assert touches(kinik.Capsule(R, L, pose=T_BOX), c + (L / 2 + 0.01) * z)
    assert not touches(cyl, c + 0.75 * R * (x + y))  # (1.06 R from the axis: outside the round side)


def test_a_halfspace_is_the_solid_below_its_plane():
    table = kinik.HalfSpace(normal=(0, 0, 1), offset=0.0)  # z <= 0
    assert touches(table, (0.3, -2.0, -0.01)) and touches(table, (5.0, 5.0, -3.0))
    assert not touches(table, (0.3, -2.0, 0.01)) and not touches(table, (-5.0, 5.0, 3.0))
    rng = np.random.default_rng(0)
    n = np.array([1.0, -2.0, 2.0]) / 3.0
    wall = kinik.HalfSpace(normal=n, offset=0.25)
    for _ in range(20):
        c, r = rng.uniform(-1, 1, 3), rng.uniform(0.01, 0.2)
        expected = n @ c - 0.25 - r  # (> 0: the ball is above the plane, clear of the solid)
        assert signed_distance(wall, c, r) == pytest.approx(expected, abs=1e-6)
        if abs(expected) > 1e-6:
            assert touches(wall, c, r) == (expected < 0)


def test_a_halfspace_normal_is_made_unit_and_its_offset_scaled_with_it():
    h = kinik.HalfSpace(normal=(0, 0, 2), offset=1.0)  # 2 z <= 1: z <= 0.5
    assert h.normal == pytest.approx((0, 0, 1)) and h.offset == pytest.approx(0.5)
    assert h == kinik.HalfSpace((0, 0, 1), 0.5)
    assert touches(h, (0, 0, 0.49)) and not touches(h, (0, 0, 0.51))
    tilted = kinik.HalfSpace(normal=(3, 0, 4), offset=10.0)  # 3x + 4z <= 10: 0.6 x + 0.8 z <= 2
    assert np.linalg.norm(tilted.normal) == pytest.approx(1.0)
    assert tilted.normal == pytest.approx((0.6, 0.0, 0.8)) and tilted.offset == pytest.approx(2.0)
    on_plane = np.array([2.0, 7.0, 1.0])  # 3*2 + 4*1 = 10
    assert touches(tilted, on_plane - 0.01 * np.array(tilted.normal))
    assert not touches(tilted, on_plane + 0.01 * np.array(tilted.normal))


def test_a_mesh_is_read_from_its_file_scaled_and_placed(cube_stl):
    T = pose((1.0, 0.5, 0.2), (0.0, 0.0, 0.4))
    one, two = kinik.Mesh(cube_stl, pose=T), kinik.Mesh(cube_stl, pose=T, scale=2.0)
    assert two.scale == (2.0, 2.0, 2.0) and kinik.Mesh(cube_stl, scale=(1, 2, 3)).scale == (1.0, 2.0, 3.0)
    vertices = np.array(two.geometry().vertices())
    np.testing.assert_allclose(vertices.min(axis=0), [-0.2] * 3)
    np.testing.assert_allclose(vertices.max(axis=0), [0.2] * 3)
    x = T[:3, 0]
    face = T[:3, 3] + 0.2 * x  # a face of the scaled cube; 0.1 m outside the unscaled one
    assert touches(two, face, 0.01) and not touches(one, face, 0.01)
    outside = T[:3, 3] + 0.35 * x
    assert signed_distance(two, outside, 0.05) == pytest.approx(0.35 - 0.2 - 0.05, abs=1e-6)
    assert signed_distance(one, outside, 0.05) == pytest.approx(0.35 - 0.1 - 0.05, abs=1e-6)


def test_a_mesh_path_is_kept_absolute(cube_stl, monkeypatch):
    monkeypatch.chdir(cube_stl.parent)
    m = kinik.Mesh("cube.stl")
    assert m.path == str(cube_stl.resolve())
    assert m == kinik.Mesh(cube_stl)
    monkeypatch.chdir(cube_stl.parent.parent)  # (still the same file from elsewhere)
    assert m.geometry().num_tris == 12


# ------------------------------------------------------------------ scenes
def test_a_scene_names_each_obstacle_by_its_own_name_or_its_kind_and_position():
    table = kinik.HalfSpace((0, 0, 1), 0.0, name="table")
    scene = kinik.Scene([table, kinik.Box((1, 1, 1)), kinik.Sphere(0.1), kinik.Capsule(0.1, 0.2, name="rod")])
    assert scene.names == ("table", "box_1", "sphere_2", "rod")
    assert len(scene) == 4 and list(scene) == list(scene.shapes)
    assert scene["table"] is table and scene[0] is table and scene["rod"] is scene[3]
    with pytest.raises(KeyError, match="shelf"):
        scene["shelf"]
    assert "table" in repr(scene) and "halfspace" in repr(scene)


def test_a_scene_takes_one_shape_or_any_iterable_of_shapes():
    ball = kinik.Sphere(0.1, (0, 0, 1))
    assert kinik.Scene(ball) == kinik.Scene([ball]) == kinik.Scene(s for s in [ball]) == kinik.Scene((ball,))
    assert len(kinik.Scene()) == 0 and kinik.Scene().names == ()


def test_geometry_objects_are_the_obstacles_fixed_to_the_world_at_their_poses(cube_stl):
    shapes = [kinik.Box((0.1, 0.2, 0.3), T_BOX), kinik.Sphere(0.1, (1, 2, 3)), kinik.Capsule(0.1, 0.3, T_BOX),
              kinik.Cylinder(0.2, 0.1), kinik.HalfSpace((0, 0, 1), -0.1), kinik.Mesh(cube_stl, T_BOX, 0.5)]
    scene = kinik.Scene(shapes)
    objects = scene.geometry_objects()
    assert [g.name for g in objects] == list(scene.names)
    for g, s in zip(objects, shapes):
        assert g.parentJoint == 0
        np.testing.assert_allclose(g.placement.homogeneous, s.matrix, atol=1e-12)
    assert isinstance(objects[0].geometry, coal.Box)
    np.testing.assert_allclose(objects[0].geometry.halfSide, [0.05, 0.1, 0.15])
    assert isinstance(objects[1].geometry, coal.Sphere) and objects[1].geometry.radius == 0.1
    assert isinstance(objects[4].geometry, coal.Halfspace)
    assert scene.geometry_objects() is objects  # (built once)


@pytest.fixture
def every_shape(cube_stl):
    return [kinik.Box((0.1, 0.2, 0.3), T_BOX, name="b"), kinik.Sphere(0.1, (1, 2, 3)),
            kinik.Capsule(0.1, 0.3, T_BOX), kinik.Cylinder(0.2, 0.1, name="c"),
            kinik.HalfSpace((0, 1, 1), 0.2), kinik.Mesh(cube_stl, T_BOX, (1, 2, 3))]


def test_shapes_and_scenes_are_immutable(every_shape):
    for shape in every_shape:
        field = dataclasses.fields(shape)[0].name
        with pytest.raises(AttributeError):
            setattr(shape, field, 1.0)
        with pytest.raises(AttributeError):
            shape.name = "other"
    scene = kinik.Scene(every_shape)
    for attribute in ("shapes", "names", "anything"):
        with pytest.raises(AttributeError, match="immutable"):
            setattr(scene, attribute, ())
    assert isinstance(scene.shapes, tuple) and isinstance(scene.names, tuple)
    listed = list(every_shape)
    frozen = kinik.Scene(listed)
    listed.pop()
    assert len(frozen) == len(every_shape)  # (a copy, not the caller's list)


def test_shapes_and_scenes_survive_pickling_equal_and_usable(every_shape):
    for shape in every_shape:
        back = pickle.loads(pickle.dumps(shape))
        assert back == shape and hash(back) == hash(shape) and back is not shape
    scene = kinik.Scene(every_shape)
    scene.geometry_objects()  # (built before pickling: the coal objects are not pickled, but rebuilt)
    back = pickle.loads(pickle.dumps(scene))
    assert back == scene and hash(back) == hash(scene) and back.names == scene.names
    probe = coal.Sphere(0.05)
    for g_old, g_new in zip(scene.geometry_objects(), back.geometry_objects()):
        assert g_new.geometry is not g_old.geometry
        for center in [(0.5, -0.2, 0.3), (1, 2, 3.12), (0, 0, 0), (3, 3, 3), (0, 0.3, 0)]:
            verdict = [coal.collide(g.geometry, tf(g.placement.homogeneous), probe, tf(pose(center)),
                                    coal.CollisionRequest(), coal.CollisionResult()) for g in (g_old, g_new)]
            assert verdict[0] == verdict[1]


def test_equal_scenes_are_equal_and_hash_equal_and_others_differ(every_shape):
    def build():
        return kinik.Scene([kinik.HalfSpace((0, 0, 1), 0.0, name="table"), kinik.Box((0.2, 0.2, 0.2), T_BOX),
                            kinik.Sphere(0.05, (0.4, 0.0, 0.2))])

    a, b = build(), build()
    assert a is not b and a == b and hash(a) == hash(b)
    assert {a: "cell"}[b] == "cell"
    others = [
        kinik.Scene(list(a)[::-1]),  # another order
        kinik.Scene([kinik.HalfSpace((0, 0, 1), 0.0, name="floor")] + list(a)[1:]),  # another name
        kinik.Scene(list(a)[:2] + [kinik.Sphere(0.06, (0.4, 0.0, 0.2))]),  # another size
        kinik.Scene(list(a)[:2]),
    ]
    for other in others:
        assert other != a
    assert a != list(a) and a != "cell"
    assert kinik.Sphere(0.1, (0, 0, 0)) != kinik.Box((0.2, 0.2, 0.2))
    assert kinik.Capsule(0.1, 0.2) != kinik.Cylinder(0.1, 0.2)  # (same numbers, other kinds)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("make, match", [
    (lambda: kinik.Box((-0.1, 0.2, 0.3)), "Box size.*positive"),
    (lambda: kinik.Box((0.0, 0.2, 0.3)), "Box size.*positive"),
    (lambda: kinik.Box((0.1, 0.2)), "Box size.*3"),
    (lambda: kinik.Box((0.1, np.nan, 0.3)), "Box size.*finite"),
    (lambda: kinik.Box((True, 0.2, 0.3)), "Box size"),
    (lambda: kinik.Box("big"), "Box size"),
    (lambda: kinik.Box((1, 1, 1), pose=np.diag([2.0, 1.0, 1.0, 1.0])), "not a rigid transform"),
    (lambda: kinik.Box((1, 1, 1), pose=np.eye(3)), "4x4"),
    (lambda: kinik.Box((1, 1, 1), pose=np.full((4, 4), np.nan)), "NaN"),
    (lambda: kinik.Box((1, 1, 1), pose=np.eye(4, dtype=bool)), "pose"),
    (lambda: kinik.Box((1, 1, 1), pose="identity"), "pose"),
    (lambda: kinik.Box((1, 1, 1), name=""), "name"),
    (lambda: kinik.Box((1, 1, 1), name=3), "name"),
    (lambda: kinik.Sphere(-0.1), "Sphere radius.*positive"),
    (lambda: kinik.Sphere(0.0), "Sphere radius.*positive"),
    (lambda: kinik.Sphere(True), "Sphere radius"),
    (lambda: kinik.Sphere(np.nan), "Sphere radius"),
    (lambda: kinik.Sphere(math.inf), "Sphere radius"),
    (lambda: kinik.Sphere("0.1"), "Sphere radius"),
    (lambda: kinik.Sphere(0.1, center=(0, 0)), "Sphere center"),
    (lambda: kinik.Sphere(0.1, center=(0, np.inf, 0)), "Sphere center"),
    (lambda: kinik.Capsule(0.1, -0.2), "Capsule length"),
    (lambda: kinik.Capsule(False, 0.2), "Capsule radius"),
    (lambda: kinik.Capsule(0.1, 0.2, pose=np.diag([1.0, 1.0, -1.0, 1.0])), "not a rigid transform"),
    (lambda: kinik.Cylinder(0.1, np.nan), "Cylinder length"),
    (lambda: kinik.Cylinder(-1, 0.2), "Cylinder radius"),
    (lambda: kinik.HalfSpace((0, 0, 0)), "normal must not be zero"),
    (lambda: kinik.HalfSpace((0, 0, 1), np.nan), "offset"),
    (lambda: kinik.HalfSpace((0, 0, 1), True), "offset"),
    (lambda: kinik.HalfSpace((0, 0, 1), "0"), "offset"),
    (lambda: kinik.HalfSpace((0, np.nan, 1)), "normal"),
    (lambda: kinik.HalfSpace((0, 1)), "normal"),
    (lambda: kinik.Mesh("/no/such/file.stl"), "does not exist"),
    (lambda: kinik.Mesh(3), "path"),
    (lambda: kinik.Scene([kinik.Box((1, 1, 1), name="a"), kinik.Sphere(0.1, name="a")]), "repeated: a"),
    (lambda: kinik.Scene([kinik.Box((1, 1, 1)), kinik.Box((2, 2, 2), name="box_0")]), "repeated: box_0"),
    (lambda: kinik.Scene([kinik.Box((1, 1, 1)), "table"]), "obstacle 1 is a str"),
    (lambda: kinik.Scene([coal.Box(1, 1, 1)]), "obstacle 0"),
    (lambda: kinik.Scene(3), "list of shapes"),
])
def test_bad_shapes_and_scenes_are_refused_saying_what_is_wrong(make, match):
    with pytest.raises(SceneError, match=match):
        make()


def test_a_mesh_file_coal_cannot_read_is_refused_when_its_scene_is_built(tmp_path, cube_stl):
    bad = tmp_path / "not_a_mesh.stl"
    bad.write_text("this is not a mesh\n")
    scene = kinik.Scene([kinik.Mesh(bad)])  # (the file exists: it is read when first used)
    with pytest.raises(SceneError, match="not_a_mesh.stl"):
        scene.geometry_objects()
    with pytest.raises(SceneError, match="scale"):
        kinik.Mesh(cube_stl, scale=-1.0)
    with pytest.raises(SceneError, match="scale"):
        kinik.Mesh(cube_stl, scale=(1, 0, 1))
    with pytest.raises(SceneError, match="scale"):
        kinik.Mesh(cube_stl, scale=True)


# ------------------------------------------------------------------ Scene.from_urdf
CELL_URDF = """<?xml version="1.0"?>
<robot name="cell">
  <link name="world"/>
  <link name="table">
    <collision><origin xyz="0.5 0 -0.05" rpy="0 0 0.3"/><geometry><box size="1.0 0.8 0.1"/></geometry></collision>
  </link>
  <link name="ball">
    <collision><origin xyz="0.1 0.2 0.3"/><geometry><sphere radius="0.07"/></geometry></collision>
  </link>
  <link name="post">
    <collision><origin xyz="0 0 0.25" rpy="0.2 0 0"/>
      <geometry><cylinder radius="0.04" length="0.5"/></geometry></collision>
  </link>
  <link name="crate">
    <collision><origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/>
      <geometry><mesh filename="{mesh}" scale="2 1 0.5"/></geometry></collision>
  </link>
  <joint name="j_table" type="fixed"><parent link="world"/><child link="table"/></joint>
  <joint name="j_ball" type="fixed"><parent link="table"/><child link="ball"/>
    <origin xyz="0.2 0 0" rpy="0 0 1.5707963267948966"/></joint>
  <joint name="j_post" type="fixed"><parent link="world"/><child link="post"/><origin xyz="-0.3 0.4 0"/></joint>
  <joint name="j_crate" type="fixed"><parent link="world"/><child link="crate"/>
    <origin xyz="0 -0.6 0.3" rpy="0 0 -0.5"/></joint>
</robot>
"""


def test_from_urdf_places_each_collision_element_where_the_urdf_puts_it(tmp_path, cube_stl):
    path = tmp_path / "cell.urdf"
    path.write_text(CELL_URDF.format(mesh=cube_stl))
    scene = kinik.Scene.from_urdf(path)
    assert sorted(scene.names) == ["ball_0", "crate_0", "post_0", "table_0"]

    table = scene["table_0"]
    assert isinstance(table, kinik.Box) and table.size == pytest.approx((1.0, 0.8, 0.1))
    np.testing.assert_allclose(table.matrix, pose((0.5, 0, -0.05), (0, 0, 0.3)), atol=1e-12)

    ball = scene["ball_0"]  # the joint's frame (x 0.2 m, turned 90 degrees about z), then the element's origin
    assert isinstance(ball, kinik.Sphere) and ball.radius == pytest.approx(0.07)
    expected = pose((0.2, 0, 0), (0, 0, math.pi / 2)) @ pose((0.1, 0.2, 0.3))
    np.testing.assert_allclose(ball.center, expected[:3, 3], atol=1e-12)  # (0.0, 0.1, 0.3)

    post = scene["post_0"]
    assert isinstance(post, kinik.Cylinder)
    assert (post.radius, post.length) == pytest.approx((0.04, 0.5))
    np.testing.assert_allclose(post.matrix, pose((-0.3, 0.4, 0)) @ pose((0, 0, 0.25), (0.2, 0, 0)), atol=1e-12)

    crate = scene["crate_0"]
    assert isinstance(crate, kinik.Mesh) and crate.scale == pytest.approx((2.0, 1.0, 0.5))
    assert crate.path == str(cube_stl.resolve())
    T_crate = pose((0, -0.6, 0.3), (0, 0, -0.5)) @ pose((0, 0, 0.1), (0.1, 0.2, 0.3))
    np.testing.assert_allclose(crate.matrix, T_crate, atol=1e-12)
    # coal on the obstacles where they are: the post's top end, and the scaled crate's face along its x
    top = post.matrix[:3, 3] + 0.245 * post.matrix[:3, 2]
    assert touches(post, top) and not touches(post, top + 0.01 * post.matrix[:3, 2])
    face = T_crate[:3, 3] + 0.2 * T_crate[:3, 0]  # (the unit cube's half side 0.1, scaled by 2 along x)
    assert touches(crate, face, 0.01) and not touches(crate, face + 0.03 * T_crate[:3, 0], 0.01)


def test_from_urdf_an_arm_collides_with_the_cell_where_it_reaches_into_it(tmp_path):
    arm = kinik.load("kinova_j2n6s300")
    q = arm.neutral()
    q[1] = q[1] + 0.4  # (a pose of the arm away from its neutral)
    reach = arm.fk(q, "end_effector").translation

    def cell(name, center):
        x, y, z = center
        path = tmp_path / f"{name}.urdf"
        path.write_text(f"""<robot name="{name}"><link name="world"/>
            <link name="block"><collision><origin xyz="{x} {y} {z}"/>
              <geometry><box size="0.2 0.2 0.2"/></geometry></collision></link>
            <joint name="j" type="fixed"><parent link="world"/><child link="block"/></joint></robot>""")
        return kinik.Scene.from_urdf(path)

    around = cell("around", reach)  # the hand inside the block
    np.testing.assert_allclose(around[0].matrix[:3, 3], reach, atol=1e-12)
    assert arm.in_collision(q, around, self_collision=False)
    assert ("end_effector", "block_0") in arm.collisions(q, around, self_collision=False)
    far = cell("far", reach + (0.0, 0.0, 2.0))  # the same block 2 m higher: out of the arm's reach (under 1 m)
    assert not arm.in_collision(q, far, self_collision=False)
    assert arm.collisions(q, far, self_collision=False) == []


def test_from_urdf_refuses_a_missing_or_broken_file(tmp_path):
    with pytest.raises(SceneError, match="does not exist"):
        kinik.Scene.from_urdf(tmp_path / "nowhere.urdf")
    broken = tmp_path / "broken.urdf"
    broken.write_text('<robot name="cell"><link name="world"></robot>')
    with pytest.raises(SceneError, match="broken.urdf"):
        kinik.Scene.from_urdf(broken)


@pytest.mark.parametrize("body, match", [
    ('<link name="a"><collision><geometry><box size="1 1 x"/></geometry></collision></link>', "box size"),
    ('<link name="a"><collision><geometry><box size="1 1"/></geometry></collision></link>', "3 positive"),
    ('<link name="a"><collision><geometry><sphere radius="-1"/></geometry></collision></link>', "sphere radius"),
    ('<link name="a"><collision><geometry><cylinder radius="0.1"/></geometry></collision></link>', "length"),
    ('<link name="a"><collision><geometry></geometry></collision></link>', "one shape"),
    ('<link name="a"><visual><geometry><box size="1 1 1"/></geometry></visual></link>', "no <collision>"),
    ('<link name="a"><collision><geometry><box size="1 1 1"/></geometry></collision></link><oops', "not XML"),
], ids=["box size not a number", "box size of two", "negative radius", "cylinder without length",
        "empty geometry", "no collision element", "not XML"])
def test_a_work_cell_urdf_with_a_malformed_collision_element_is_refused_saying_which(tmp_path, capfd, body, match):
    path = tmp_path / "cell.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="cell">{body}</robot>')
    with pytest.raises(kinik.SceneError, match=match):
        kinik.Scene.from_urdf(path)
    assert capfd.readouterr().err == ""  # (no urdfdom lines beside the error)
