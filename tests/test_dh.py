"""Specification tests of kinik.dh: DH tables, their TOML files, and the URDF they generate."""

from __future__ import annotations

import io
import itertools
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kinik.dh import (
    JOINT_TYPES,
    DHJoint,
    DHTable,
    dh_classic,
    dh_modified,
    dh_to_urdf,
    dump_dh,
    evaluate_expression,
    load_dh,
    matrix_to_xyz_rpy,
    parse_dh,
    save_dh,
    write_urdf,
    xyz_rpy_to_matrix,
)
from kinik.errors import DHError, RobotFileNotFoundError

ROOT = Path(__file__).resolve().parents[1]
KINOVA_TOML = ROOT / "robots" / "kinova_j2n6s300.toml"
KINOVA_URDF = ROOT / "robots" / "kinova_j2n6s300.urdf"
Q0 = [0.0, 2.9, 1.3, 4.2, 1.4, 0.0]  # rad, section 4.1 of the second paper
FK_Q0 = (-0.269895400271165, -0.232693755610215, 0.619562132325957)  # m


# ---------------------------------------------------------------- elementary maths


def Rz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def Rx(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def Tx(x):
    T = np.eye(4)
    T[0, 3] = x
    return T


def Tz(z):
    T = np.eye(4)
    T[2, 3] = z
    return T


@pytest.mark.parametrize("alpha, a, d, theta", [(0.3, 0.2, -0.1, 1.1), (math.pi / 2, 0.0, 0.5, -2.0), (math.pi, -0.4, 0.0, 3.0)])
def test_dh_matrices_are_the_products_of_their_definitions(alpha, a, d, theta):
    assert np.allclose(dh_classic(alpha, a, d, theta), Rz(theta) @ Tz(d) @ Tx(a) @ Rx(alpha), atol=1e-15)
    assert np.allclose(dh_modified(alpha, a, d, theta), Rx(alpha) @ Tx(a) @ Rz(theta) @ Tz(d), atol=1e-15)


def planar_2r(convention: str, L1: float = 0.7, L2: float = 0.4) -> DHTable:
    """The same planar 2R arm in both conventions (modified: a_{i-1} moves to the next row, L2 to the tool)."""
    if convention == "classic":
        rows, tool = [(0.0, L1), (0.0, L2)], np.eye(4)
    else:
        rows, tool = [(0.0, 0.0), (0.0, L1)], Tx(L2)
    joints = [DHJoint(f"j{i}", "revolute", al, a, 0.0, 0.0, 0.0, -4.0, 4.0) for i, (al, a) in enumerate(rows, 1)]
    return DHTable("planar", convention, joints, tool=tool)


@pytest.mark.parametrize("convention", ["classic", "modified"])
def test_planar_2r_end_point_is_textbook(convention):
    L1, L2, q1, q2 = 0.7, 0.4, 0.6, -1.1
    T = planar_2r(convention, L1, L2).transform([q1, q2])
    x, y = L1 * math.cos(q1) + L2 * math.cos(q1 + q2), L1 * math.sin(q1) + L2 * math.sin(q1 + q2)
    assert np.allclose(T[:3, 3], [x, y, 0.0], atol=1e-15)
    assert math.isclose(math.atan2(T[1, 0], T[0, 0]), q1 + q2, abs_tol=1e-15)


def test_frames_are_base_then_cumulative_products_then_tool():
    base, tool = xyz_rpy_to_matrix((0.1, -0.2, 0.3), (0.4, 0.5, 0.6)), Tz(0.05)
    j = [
        DHJoint("r", "revolute", 0.3, 0.2, 0.1, 0.0, 0.25, -3, 3),
        DHJoint("p", "prismatic", -0.7, 0.1, 0.0, 0.9, 0.05, -0.5, 0.5),
    ]
    table = DHTable("t", "standard", j, tool=tool, base=base)
    q = [0.4, 0.2]
    frames = table.frames(q)
    assert table.convention == "classic" and len(table) == table.n == 2 and len(frames) == 4
    A1 = Rz(0.4 + 0.25) @ Tz(0.1) @ Tx(0.2) @ Rx(0.3)  # revolute: theta = q + offset
    A2 = Rz(0.9) @ Tz(0.2 + 0.05) @ Tx(0.1) @ Rx(-0.7)  # prismatic: d = q + offset
    for got, want in zip(frames, [base, base @ A1, base @ A1 @ A2, base @ A1 @ A2 @ tool]):
        assert np.allclose(got, want, atol=1e-15)
    assert np.array_equal(table.transform(q), frames[-1])
    assert table.frame_names == ("base_link", "link_1", "link_2", "end_effector")


@pytest.mark.parametrize("alias, stored", [("standard", "classic"), ("distal", "classic"), ("Craig", "modified"), ("proximal", "modified")])
def test_convention_aliases_are_normalised(alias, stored):
    assert DHTable("t", alias, [DHJoint("j", "revolute", 0, 0, 0, 0, 0, -1, 1)]).convention == stored


def quarter_turns():
    """The 24 rotations with entries exactly 0 and +-1 (as 4x4): products give exact gimbal locks."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product([1.0, -1.0], repeat=3):
            R = np.zeros((3, 3))
            R[range(3), perm] = signs
            if np.linalg.det(R) > 0:
                T = np.eye(4)
                T[:3, :3] = R
                out.append(T)
    return out


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-7, -math.pi / 2 + 1e-9, 0.0, math.pi])
def test_rpy_reproduces_the_matrix_even_at_gimbal_lock(pitch):
    rng = np.random.default_rng(0)
    for roll, yaw in rng.uniform(-math.pi, math.pi, size=(50, 2)):
        T = xyz_rpy_to_matrix((0.1, 0.2, 0.3), (roll, pitch, yaw))
        xyz, rpy = matrix_to_xyz_rpy(T)
        assert np.abs(xyz_rpy_to_matrix(xyz, rpy) - T).max() < 1e-15


def test_rpy_of_products_with_exact_quarter_turns():
    """R00 and R10 exactly 0 (or rounding noise around 0): a naive atan2 extraction loses the roll."""
    rng = np.random.default_rng(1)
    for P in quarter_turns():
        for roll, yaw in rng.uniform(-math.pi, math.pi, size=(20, 2)):
            for T in (P @ Rx(roll), Rz(yaw) @ P @ Rx(roll), Rz(yaw) @ P):
                xyz, rpy = matrix_to_xyz_rpy(T)
                assert np.abs(xyz_rpy_to_matrix(xyz, rpy) - T).max() < 1e-15


@pytest.mark.parametrize("pitch", [math.pi / 2 - 1e-6, -math.pi / 2 + 1e-7, math.pi / 2 - 1e-10])
def test_rpy_near_gimbal_lock_with_rounding_noise(pitch):
    """T = R X X^T carries ~1e-16 absolute noise; near cos(pitch) = 0 a naive extraction amplifies it."""
    rng = np.random.default_rng(2)
    for roll, yaw, *xs in rng.uniform(-math.pi, math.pi, size=(50, 5)):
        X = xyz_rpy_to_matrix((0, 0, 0), xs)
        T = xyz_rpy_to_matrix((0, 0, 0), (roll, pitch, yaw)) @ X @ X.T
        xyz, rpy = matrix_to_xyz_rpy(T)
        assert np.abs(xyz_rpy_to_matrix(xyz, rpy) - T).max() < 1e-14


# --------------------------------------------------------------- the Kinova table


def test_kinova_table_matches_the_reference():
    table = load_dh(KINOVA_TOML)
    assert table.name == "kinova_j2n6s300" and table.convention == "classic"
    assert table.joint_names == tuple(f"joint_{i}" for i in range(1, 7))
    assert all(j.type == "revolute" for j in table.joints)
    d = [j.d for j in table.joints]
    k = math.sin(math.pi / 6) / math.sin(math.pi / 3)  # sa / s2a
    assert d[:3] == [0.2755, 0.0, -0.0098]
    assert d[3] == pytest.approx(-0.25008, abs=1e-5) and d[3] == pytest.approx(-(0.2073 + k * 0.0741), abs=1e-16)
    assert d[4] == pytest.approx(-0.08556, abs=1e-5) and d[4] == pytest.approx(-(k * 0.0741 + k * 0.0741), abs=1e-16)
    assert d[5] == pytest.approx(-0.20278, abs=1e-5) and d[5] == pytest.approx(-(k * 0.0741 + 0.16), abs=1e-16)
    assert [j.alpha for j in table.joints] == pytest.approx([math.pi / 2, math.pi, math.pi / 2, math.pi / 3, math.pi / 3, math.pi], abs=1e-16)
    assert [j.a for j in table.joints] == [0.0, 0.41, 0.0, 0.0, 0.0, 0.0]
    assert [j.offset for j in table.joints] == pytest.approx([0, -math.pi / 2, math.pi / 2, 0, math.pi, 0], abs=1e-16)
    two_pi = 2 * math.pi
    assert table.lower == pytest.approx([-two_pi, math.pi - 2.35, math.pi - 2.65, -two_pi, -two_pi, -two_pi], abs=1e-15)
    assert table.upper == pytest.approx([two_pi, math.pi + 2.35, math.pi + 2.65, two_pi, two_pi, two_pi], abs=1e-15)
    assert np.all(table.lower < Q0) and np.all(np.array(Q0) < table.upper)


def test_kinova_fk_at_q0_numpy_and_pinocchio_on_the_committed_urdf():
    table = load_dh(KINOVA_TOML)
    assert np.abs(table.transform(Q0)[:3, 3] - FK_Q0).max() < 1e-12
    model = pin.buildModelFromUrdf(str(KINOVA_URDF))
    assert model.nq == 6 and list(model.names)[1:] == list(table.joint_names)
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.array(Q0))
    for name in ("link_6", "end_effector"):
        assert np.abs(data.oMf[model.getFrameId(name)].translation - FK_Q0).max() < 1e-12, name
    assert np.allclose(model.lowerPositionLimit, table.lower, atol=0) and np.allclose(model.upperPositionLimit, table.upper, atol=0)


def test_committed_kinova_urdf_is_up_to_date():
    expected = dh_to_urdf(load_dh(KINOVA_TOML))
    assert KINOVA_URDF.read_text(encoding="utf-8") == expected, (
        "robots/kinova_j2n6s300.urdf is stale; regenerate it with: python -c \"from kinik.dh import "
        "load_dh, write_urdf; write_urdf(load_dh('robots/kinova_j2n6s300.toml'), 'robots/kinova_j2n6s300.urdf')\""
    )


def test_urdf_is_deterministic_valid_and_has_visuals(tmp_path):
    table = load_dh(KINOVA_TOML)
    text = dh_to_urdf(table)
    assert text == dh_to_urdf(load_dh(KINOVA_TOML))
    robot = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=False)
    assert robot.validate()
    links = {link.name: link for link in robot.robot.links}
    assert set(table.frame_names) <= set(links)
    assert all(link.inertial is not None and link.inertial.mass > 0 for link in links.values())
    assert sum(v.geometry.cylinder is not None for link in links.values() for v in link.visuals) >= 6
    assert sum(v.geometry.sphere is not None for link in links.values() for v in link.visuals) >= 6
    write_urdf(table, tmp_path / "k.urdf")
    assert (tmp_path / "k.urdf").read_text(encoding="utf-8") == text


# ------------------------------------------------------- generated URDF == numpy

# trimesh's scene graph (under yourdfpy's get_transform) drops every edge within 1e-8 of the
# identity, so a non-zero angle or length below ~1e-6 would make yourdfpy, not the URDF, wrong:
# such values are drawn as an exact 0 instead.
def _not_tiny(x: float) -> float:
    return 0.0 if abs(x) < 1e-6 else x


ANGLES = st.one_of(
    st.sampled_from([0.0, math.pi / 2, -math.pi / 2, math.pi, -math.pi]), st.floats(-math.pi, math.pi).map(_not_tiny)
)
LENGTHS = st.one_of(st.just(0.0), st.floats(-1.0, 1.0).map(_not_tiny))
QUARTER_TURNS = quarter_turns()


@st.composite
def transforms(draw):
    if draw(st.booleans()):
        return np.eye(4)
    xyz = [draw(LENGTHS) for _ in range(3)]
    T = xyz_rpy_to_matrix(xyz, [draw(ANGLES), draw(ANGLES), draw(ANGLES)])  # pitch +-pi/2: gimbal lock
    return T @ draw(st.sampled_from(QUARTER_TURNS))  # exact zeros in R: gimbal lock without rounding


@st.composite
def dh_tables(draw):
    joints = []
    for i in range(1, draw(st.integers(1, 7)) + 1):
        jtype = draw(st.sampled_from(JOINT_TYPES))
        alpha, a = draw(ANGLES), draw(LENGTHS)
        if jtype == "revolute":
            d, theta, offset = draw(LENGTHS), 0.0, draw(ANGLES)
            lower = draw(st.floats(-2 * math.pi, 2 * math.pi - 0.1))
            upper = draw(st.floats(lower + 0.05, 2 * math.pi))
        else:
            d, theta, offset = 0.0, draw(ANGLES), draw(LENGTHS)
            lower = draw(st.floats(-1.0, 0.9))
            upper = draw(st.floats(lower + 0.01, 1.0))
        joints.append(DHJoint(f"joint_{i}", jtype, alpha, a, d, theta, offset, lower, upper))
    convention = draw(st.sampled_from(["classic", "modified"]))
    return DHTable("random_arm", convention, joints, tool=draw(transforms()), base=draw(transforms()))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(table=dh_tables(), seed=st.integers(0, 2**32 - 1))
def test_urdf_fk_equals_numpy_dh_product_in_pinocchio_and_yourdfpy(tmp_path, table, seed):
    text = dh_to_urdf(table)
    model = pin.buildModelFromXML(text)
    data = model.createData()
    assert model.nq == table.n and list(model.names)[1:] == list(table.joint_names)
    frame_ids = [model.getFrameId(name) for name in table.frame_names]
    path = tmp_path / "arm.urdf"
    path.write_text(text, encoding="utf-8")
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    assert robot.validate()
    order = [table.joint_names.index(name) for name in robot.actuated_joint_names]
    rng = np.random.default_rng(seed)
    for q in rng.uniform(table.lower, table.upper, size=(40, table.n)):
        expected = table.frames(q)
        pin.framesForwardKinematics(model, data, q)
        robot.update_cfg(q[order])
        for name, fid, want in zip(table.frame_names, frame_ids, expected):
            assert np.abs(data.oMf[fid].homogeneous - want).max() < 1e-12, f"pinocchio, {name}"
            got = robot.get_transform(frame_to=name, frame_from=robot.base_link)
            assert np.abs(got - want).max() < 1e-12, f"yourdfpy, {name}"


@settings(max_examples=50, deadline=None)
@given(table=dh_tables())
def test_toml_round_trip_gives_an_equal_table(table):
    assert parse_dh(dump_dh(table)) == table


# ------------------------------------------------------------------- TOML files

GOOD = """
name = "arm"
convention = "classic"
description = "a test arm"

[parameters]
L = 0.5
H = "L / 2 + sqrt(4) * sin(pi/6)"

[tool]
xyz = [0, 0, "H"]
rpy = ["radians(90)", 0, 0]

[[joint]]
name = "shoulder"
alpha = "pi/2"
a = "L"
d = 0.1
offset = "-pi/2"
lower = "-degrees(pi)/180*pi"
upper = "pi"

[[joint]]
name = "slide"
type = "prismatic"
alpha = 0
a = 0
theta = "pi/4"
lower = 0
upper = "2**-1"
effort = 50
velocity = 0.25
"""


def test_parse_evaluates_expressions_and_defaults():
    table = parse_dh(GOOD)
    shoulder, slide = table.joints
    assert table.description == "a test arm" and table.n == 2
    assert (shoulder.alpha, shoulder.a, shoulder.d, shoulder.offset) == (math.pi / 2, 0.5, 0.1, -math.pi / 2)
    assert (shoulder.type, shoulder.theta, shoulder.lower, shoulder.upper) == ("revolute", 0.0, -math.pi, math.pi)
    assert (slide.type, slide.theta, slide.d, slide.offset) == ("prismatic", math.pi / 4, 0.0, 0.0)
    assert (slide.lower, slide.upper, slide.effort, slide.velocity) == (0.0, 0.5, 50.0, 0.25)
    assert shoulder.effort == 100.0 and shoulder.velocity == 1.0  # defaults
    H = 0.5 / 2 + 2 * math.sin(math.pi / 6)
    assert np.array_equal(table.tool, xyz_rpy_to_matrix((0, 0, H), (math.pi / 2, 0, 0)))


def test_the_module_docstring_example_parses():
    import textwrap

    import kinik.dh

    example = kinik.dh.__doc__.split("A table file (TOML)::")[1].split("Every number")[0]
    table = parse_dh(textwrap.dedent(example), source="kinik.dh docstring")
    assert table.name == "demo_arm" and table.joints[0].d == 0.3 and table.tool[2, 3] == 0.15


def test_urdf_limits_are_the_table_limits():
    table = parse_dh(GOOD)
    model = pin.buildModelFromXML(dh_to_urdf(table))
    assert list(model.lowerPositionLimit) == [-math.pi, 0.0] and list(model.upperPositionLimit) == [math.pi, 0.5]
    assert list(model.effortLimit) == [100.0, 50.0] and list(model.velocityLimit) == [1.0, 0.25]


def test_dump_and_save_round_trip(tmp_path):
    table = parse_dh(GOOD)
    assert parse_dh(dump_dh(table)) == table
    save_dh(table, tmp_path / "arm.toml")
    assert load_dh(tmp_path / "arm.toml") == table
    kinova = load_dh(KINOVA_TOML)
    assert parse_dh(dump_dh(kinova)) == kinova
    assert parse_dh(dump_dh(kinova)) != table


def test_expression_evaluator():
    assert evaluate_expression("-(2 + 3) * 2 ** 3 / 4") == -10.0
    assert evaluate_expression("degrees(radians(30)) + cos(0) + tan(0)") == pytest.approx(31.0, abs=1e-14)
    assert evaluate_expression("a * b", {"a": 2.0, "b": 4.0}) == 8.0


# ----------------------------------------------------------------- bad input


def broken(old: str, new: str) -> str:
    assert old in GOOD
    return GOOD.replace(old, new, 1)


def test_missing_field_names_file_joint_and_field():
    with pytest.raises(DHError, match=r"arm\.toml: joint 1 \('shoulder'\): missing field 'a'"):
        parse_dh(broken('a = "L"\n', ""), source="arm.toml")


def test_missing_lower_limit():
    with pytest.raises(DHError, match=r"joint 2 \('slide'\): missing field 'lower'"):
        parse_dh(broken("lower = 0\n", ""))


def test_non_numeric_value():
    with pytest.raises(DHError, match=r"joint 1 \('shoulder'\): field 'd': expected a number or an expression string, got True"):
        parse_dh(broken("d = 0.1", "d = true"))


def test_unknown_parameter_in_expression():
    with pytest.raises(DHError, match=r"field 'a': bad expression 'L2 \* 2': unknown name 'L2'; known names: pi, L, H"):
        parse_dh(broken('a = "L"', 'a = "L2 * 2"'))


@pytest.mark.parametrize("expr", ["__import__('os').system('echo hacked')", "pi.real", "(1).__class__", "[1][0]", "'a'", "lambda: 1", "max(1)", "sin(x=1)"])
def test_forbidden_expression(expr):
    with pytest.raises(DHError, match=r"field 'a': bad expression .*(not allowed|not a number)"):
        parse_dh(broken('a = "L"', f"a = {json.dumps(expr)}"))  # a JSON string is a TOML string


def test_expression_that_cannot_be_evaluated():
    with pytest.raises(DHError, match=r"field 'a': bad expression '1/0': cannot be evaluated"):
        parse_dh(broken('a = "L"', 'a = "1/0"'))
    with pytest.raises(DHError, match=r"bad expression 'sqrt\(-1\)'"):
        parse_dh(broken('a = "L"', 'a = "sqrt(-1)"'))


def test_unknown_convention_lists_the_valid_ones():
    with pytest.raises(DHError, match=r"unknown convention 'hartenberg'; valid conventions: classic, standard, distal, modified, craig, proximal"):
        parse_dh(broken('convention = "classic"', 'convention = "hartenberg"'))


def test_unknown_joint_type():
    with pytest.raises(DHError, match=r"joint 2 \('slide'\): field 'type': unknown joint type 'spherical'; valid types: revolute, prismatic"):
        parse_dh(broken('type = "prismatic"', 'type = "spherical"'))


def test_unknown_field_is_a_typo():
    with pytest.raises(DHError, match=r"joint 1 \('shoulder'\): unknown field 'alfa'"):
        parse_dh(broken('alpha = "pi/2"', 'alfa = "pi/2"'))


def test_bad_toml_syntax_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(broken('name = "arm"', "name = "), encoding="utf-8")
    with pytest.raises(DHError, match=r"broken\.toml: bad TOML syntax"):
        load_dh(path)


def test_missing_file(tmp_path):
    with pytest.raises(RobotFileNotFoundError, match=r"DH table file not found: .*nope\.toml"):
        load_dh(tmp_path / "nope.toml")
    with pytest.raises(FileNotFoundError):
        load_dh(tmp_path / "nope.toml")


def test_lower_not_below_upper():
    with pytest.raises(DHError, match=r"arm\.toml: joint 1 \('shoulder'\): .*field 'lower' \(3\.14159\d*\) must be < 'upper' \(3\.14159\d*\)"):
        parse_dh(broken('lower = "-degrees(pi)/180*pi"', 'lower = "pi"'), source="arm.toml")
    with pytest.raises(DHError, match=r"'lower' \(2\.0\) must be < 'upper' \(1\.0\)"):
        DHJoint("j", "revolute", 0, 0, 0, 0, 0, 2.0, 1.0)


def test_joint_value_checks_name_the_joint_and_field():
    with pytest.raises(DHError, match=r"DH joint 'j': field 'a' must be finite"):
        DHJoint("j", "revolute", 0, float("nan"), 0, 0, 0, -1, 1)
    with pytest.raises(DHError, match=r"DH joint 'j': field 'theta' must be 0 for a revolute joint"):
        DHJoint("j", "revolute", 0, 0, 0, 0.5, 0, -1, 1)
    with pytest.raises(DHError, match=r"DH joint 'j': field 'd' must be 0 for a prismatic joint"):
        DHJoint("j", "prismatic", 0, 0, 0.5, 0, 0, -1, 1)
    with pytest.raises(DHError, match=r"duplicate joint name 'j'"):
        DHTable("t", "classic", [DHJoint("j", "revolute", 0, 0, 0, 0, 0, -1, 1)] * 2)
    with pytest.raises(DHError, match=r"field 'tool': the 3x3 block is not a rotation"):
        DHTable("t", "classic", [DHJoint("j", "revolute", 0, 0, 0, 0, 0, -1, 1)], tool=np.diag([2.0, 1, 1, 1]))


# ------------------------------------- tables as the Robotics Toolbox writes them (issue 15)

PUMA_LIKE = """
name = "puma_like"
convention = "classic"

[[joint]]
alpha = "pi/2"
a = 0
d = 0.6718

[[joint]]
a = 0.4318
alpha = 0
d = 0

[[joint]]
name = "elbow"
alpha = "-pi/2"
a = 0.0203
d = 0.15005
lower = "-pi/2"
upper = "pi/2"
"""


def test_omitted_names_default_to_joint_i():
    table = parse_dh(PUMA_LIKE)
    assert table.joint_names == ("joint_1", "joint_2", "elbow")
    with pytest.raises(DHError, match=r"joint 2: duplicate joint name 'joint_1'"):
        parse_dh(PUMA_LIKE.replace("a = 0.4318", 'name = "joint_1"\na = 0.4318'))


def test_omitted_revolute_limits_mean_a_free_joint_of_two_turns():
    """No limits: revolute in [-2 pi, 2 pi] (one q entry per joint), documented in kinik.dh and docs/robots.md."""
    import kinik
    from kinik.dh import FREE_LIMITS

    assert FREE_LIMITS == (-2 * math.pi, 2 * math.pi)
    table = parse_dh(PUMA_LIKE)
    assert table.lower.tolist() == [-2 * math.pi, -2 * math.pi, -math.pi / 2]
    assert table.upper.tolist() == [2 * math.pi, 2 * math.pi, math.pi / 2]
    root = ET.fromstring(dh_to_urdf(table))
    joint = root.find("joint[@name='joint_1']")
    assert joint.get("type") == "revolute"
    assert float(joint.find("limit").get("upper")) == 2 * math.pi
    robot = kinik.load(table)
    assert (robot.nq, robot.nv) == (3, 3)  # not a continuous joint's (cos, sin) pair
    q = [4.0, -5.5, 0.3]  # beyond +-pi: inside the free joints' limits
    np.testing.assert_allclose(robot.fk(q).homogeneous, table.transform(q), atol=1e-12)


def test_one_limit_without_the_other_is_refused():
    with pytest.raises(DHError, match=r"joint 3 \('elbow'\): field 'upper' without 'lower': give both, or neither"):
        parse_dh(PUMA_LIKE.replace('lower = "-pi/2"\n', ""))
    prismatic = PUMA_LIKE.replace('name = "elbow"', 'name = "elbow"\ntype = "prismatic"').replace("d = 0.15005\n", 'theta = 0\n')
    with pytest.raises(DHError, match=r"joint 3 \('elbow'\): missing field 'lower' \(a prismatic joint needs limits, in m\)"):
        parse_dh(prismatic.replace('lower = "-pi/2"\n', "").replace('upper = "pi/2"\n', ""))


ROUNDED = """
name = "rounded"
convention = "modified"

[tool]
matrix = [[0.7071, -0.7071, 0, 0], [0.7071, 0.7071, 0, 0], [0, 0, 1, 0.1], [0, 0, 0, 1]]

[[joint]]
alpha = 0
a = 0
d = 0
"""


def test_rounded_rotation_says_how_far_off_and_what_to_write():
    c = 0.7071
    off = abs(2 * c * c - 1)  # R^T R = diag(2 c^2, 2 c^2, 1): the diagonal is off by |2 c^2 - 1|
    with pytest.raises(DHError, match=r"\[tool\]: the 3x3 block is not a rotation") as info:
        parse_dh(ROUNDED, source="rounded.toml")
    message = str(info.value)
    assert f"max |R^T R - I| = {off:.2g}, over the tolerance 1e-09" in message
    assert 'the expression "sqrt(2)/2"' in message and "xyz and rpy" in message
    exact = parse_dh(ROUNDED.replace("-0.7071", '"-sqrt(2)/2"').replace("0.7071", '"sqrt(2)/2"'))
    np.testing.assert_allclose(exact.tool[:3, :3], xyz_rpy_to_matrix((0, 0, 0), (0, 0, math.pi / 4))[:3, :3], atol=1e-15)
    with pytest.raises(DHError, match=r"det R = -1 < 0 \(a reflection\)"):
        DHTable("t", "classic", [DHJoint("j", "revolute", 0, 0, 0, 0, 0, -1, 1)], base=np.diag([1.0, 1, -1, 1]))


def test_non_utf8_file_is_a_dh_error(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GOOD.replace('"arm"', '"bras articulé"').encode("latin-1"))
    with pytest.raises(DHError, match=r"latin1\.toml: not UTF-8 text \(byte 0xe9 at offset \d+\); .*save it as UTF-8"):
        load_dh(path)
    path.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())  # a UTF-8 byte-order mark is fine
    assert load_dh(path).name == "arm"


def test_a_urdf_given_as_a_table_says_so(tmp_path):
    with pytest.raises(DHError, match=r"kinova_j2n6s300\.urdf: this is XML \(a URDF\?\), not a DH table"):
        load_dh(KINOVA_URDF)
    with pytest.raises(RobotFileNotFoundError, match=r"not found: .* \(it is a folder\)"):
        load_dh(tmp_path)

@pytest.mark.parametrize("call, match", [
    (lambda: parse_dh(None), r"parse_dh: text must be a str \(TOML text\), got NoneType"),
    (lambda: parse_dh(GOOD.encode()), r"parse_dh: text must be a str .*got bytes"),
    (lambda: parse_dh(GOOD, source=3), r"parse_dh: source must be a str, got int"),
    (lambda: load_dh(None), r"load_dh: path must be a str or os.PathLike, got NoneType"),
    (lambda: dump_dh(None), r"dump_dh: table must be a DHTable, got NoneType"),
    (lambda: save_dh("arm.toml", "out.toml"), r"save_dh: table must be a DHTable, got str"),
    (lambda: save_dh(parse_dh(GOOD), None), r"save_dh: path must be a str or os.PathLike, got NoneType"),
    (lambda: dh_to_urdf({"joints": []}), r"dh_to_urdf: table must be a DHTable, got dict"),
    (lambda: write_urdf(None, "x.urdf"), r"write_urdf: table must be a DHTable"),
    (lambda: write_urdf(parse_dh(GOOD), 3), r"write_urdf: path must be a str or os.PathLike, got int"),
    (lambda: evaluate_expression(None), r"evaluate_expression: text must be a str, got NoneType"),
    (lambda: evaluate_expression("a", names=["a"]), r"evaluate_expression: names must be a mapping"),
    (lambda: evaluate_expression("a", names={"a": "1"}), r"evaluate_expression: names\['a'\] must be a number"),
    (lambda: dh_classic(None, 0, 0, 0), r"dh_classic: alpha must be a real number, got None"),
    (lambda: dh_modified(0, 0, 0, float("inf")), r"dh_modified: theta must be finite, got inf"),
    (lambda: xyz_rpy_to_matrix([0, 0], [0, 0, 0]), r"xyz_rpy_to_matrix: xyz must be 3 finite numbers"),
    (lambda: xyz_rpy_to_matrix([0, 0, 0], None), r"xyz_rpy_to_matrix: rpy must be 3 finite numbers"),
    (lambda: matrix_to_xyz_rpy(np.eye(3)), r"matrix_to_xyz_rpy: T must be a finite 4x4 matrix, got shape \(3, 3\)"),
    (lambda: matrix_to_xyz_rpy("T"), r"matrix_to_xyz_rpy: T must be a 4x4 numeric matrix"),
    (lambda: DHJoint("j", "revolute", 0, 0, 0, 0, 0, -1, 1).values(None), r"DHJoint 'j'.values: q must be a real number"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_bad_arguments_are_kinik_errors_naming_them(call, match):
    from kinik.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=match):
        call()


@pytest.mark.parametrize("joints", [None, 5, "joint_1", {"name": "j"}])
def test_table_joints_must_be_a_sequence_of_dh_joints(joints):
    with pytest.raises(DHError, match=r"DH table 't': field 'joints' must be a sequence of DHJoint"):
        DHTable("t", "classic", joints)
    with pytest.raises(DHError, match=r"joints must be DHJoint, got int"):
        DHTable("t", "classic", [1, 2])
