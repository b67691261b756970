"""Specification tests for kinik.loading: robots by name, URDF files, meshes, default end effector,
the installed package's robots/ folder, and every bad input a user can hand the loaders."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import kinik
from kinik.loading import ERD_ROBOTS, erd_share_dir, robots_dir

REPO = Path(__file__).resolve().parents[1]
Q0_PAPER = [0.0, 2.9, 1.3, 4.2, 1.4, 0.0]
P0_PAPER = [-0.269895400271165, -0.232693755610215, 0.619562132325957]

#: primitive geometry types (no mesh file behind them)
PRIMITIVES = {"Box", "Sphere", "Cylinder", "Capsule", "Cone", "Ellipsoid", "Plane", "Halfspace"}


def rz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def tr(x, y, z):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def _joint(name, kind, parent, child, xyz, limit=True):
    lim = '<limit lower="-2" upper="2" effort="1" velocity="1"/>' if limit and kind == "revolute" else ""
    axis = '<axis xyz="0 0 1"/>' if kind != "fixed" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="0 0 0"/>{axis}{lim}</joint>')


def branched_urdf() -> str:
    """base - j1 - l1 - j2 - l2 - j3 - l3 - (fixed) - tip   (long chain, 3 joints + a fixed tip)
       base - jb - lb                                      (short branch, declared last)
       base - (fixed) - stand                              (fixed to the root)"""
    links = "".join(f'<link name="{n}"/>' for n in ["base", "l1", "l2", "l3", "tip", "lb", "stand"])
    joints = "".join([
        _joint("j1", "revolute", "base", "l1", "0 0 0.5"),
        _joint("j2", "revolute", "l1", "l2", "0.4 0 0"),
        _joint("j3", "revolute", "l2", "l3", "0.3 0 0"),
        _joint("tip_joint", "fixed", "l3", "tip", "0.1 0 0"),
        _joint("jb", "revolute", "base", "lb", "0 0.2 0"),
        _joint("stand_joint", "fixed", "base", "stand", "0 0 -1"),
    ])
    return f'<?xml version="1.0"?><robot name="branchy">{links}{joints}</robot>'


def branched_fk(q):
    """Poses of the branched robot's links, by hand (q = j1, j2, j3, jb)."""
    l1 = tr(0, 0, 0.5) @ rz(q[0])
    l2 = l1 @ tr(0.4, 0, 0) @ rz(q[1])
    l3 = l2 @ tr(0.3, 0, 0) @ rz(q[2])
    return {"base": np.eye(4), "l1": l1, "l2": l2, "l3": l3, "tip": l3 @ tr(0.1, 0, 0),
            "lb": tr(0, 0.2, 0) @ rz(q[3]), "stand": tr(0, 0, -1)}


@pytest.fixture
def branched(tmp_path) -> Path:
    path = tmp_path / "branchy.urdf"
    path.write_text(branched_urdf())
    return path


# --------------------------------------------------------------- by name
def test_available_robots_lists_own_and_erd_robots():
    names = kinik.available_robots()
    assert names[0] == "kinova_j2n6s300"
    assert set(ERD_ROBOTS) <= set(names)
    assert len(names) == len(set(names))


def test_paper_robot_loads_by_name_and_by_path():
    by_name = kinik.load("kinova_j2n6s300")
    assert (by_name.nq, by_name.nv) == (6, 6)
    assert by_name.ee == "end_effector"
    assert Path(by_name.source) == robots_dir() / "kinova_j2n6s300.urdf"
    by_path = kinik.load(robots_dir() / "kinova_j2n6s300.urdf", ee="end_effector")
    by_toml = kinik.load(robots_dir() / "kinova_j2n6s300.toml")
    for r in (by_name, by_path, by_toml):
        np.testing.assert_allclose(r.position(Q0_PAPER), P0_PAPER, atol=1e-12, rtol=0)


def test_erd_kinova_has_continuous_joints():
    r = kinik.load("kinova")
    assert (r.nq, r.nv) == (9, 6)


def test_panda_fingers_are_locked():
    r = kinik.load("panda")
    assert (r.nq, r.nv) == (7, 7)
    assert r.locked == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert not any("finger" in j for j in r.joint_names)


@pytest.mark.parametrize("name", kinik.available_robots())
def test_robot_loads_with_meshes(name):
    r = kinik.load(name)
    vm = r.visual_model
    assert vm is not None and vm.ngeoms > 0
    assert r.collision_model is not None
    for g in vm.geometryObjects:
        kind = type(g.geometry).__name__
        if kind in PRIMITIVES:
            continue
        assert g.meshPath and os.path.isfile(g.meshPath), f"{name}: {g.name} mesh {g.meshPath!r} missing"
    if name in ERD_ROBOTS:  # example-robot-data's arms are meshes, resolved through its share folder
        meshes = [g.meshPath for g in vm.geometryObjects if type(g.geometry).__name__ not in PRIMITIVES]
        assert meshes and all(Path(m).resolve().is_relative_to(erd_share_dir().resolve()) for m in meshes)


# ----------------------------------------------------- default end effector
def test_default_ee_is_last_link_of_longest_chain(branched):
    r = kinik.load_urdf(branched)
    assert r.ee == "tip"
    assert (r.nq, r.nv) == (4, 4)
    q = np.array([0.3, -0.7, 1.1, 0.5])
    # q follows the joint order; check against the hand-computed poses
    assert r.joint_names == ["j1", "j2", "j3", "jb"]
    np.testing.assert_allclose(r.fk(q).homogeneous, branched_fk(q)["tip"], atol=1e-14)


def test_default_ee_is_never_the_root():
    # the root's only descendants through movable joints are one level deep; fixed frames hang off the root
    urdf = ('<robot name="r"><link name="root"/><link name="a"/><link name="b"/><link name="c"/>'
            + _joint("fa", "fixed", "root", "a", "0 0 1")
            + _joint("fb", "fixed", "a", "b", "0 0 1")
            + _joint("jc", "revolute", "root", "c", "1 0 0") + "</robot>")
    r = kinik.load_urdf_string(urdf)
    assert r.ee == "c"


def test_default_ee_of_erd_ur5_is_deep():
    path = erd_share_dir() / "example-robot-data" / "robots" / ERD_ROBOTS["ur5"].urdf
    r = kinik.load_urdf(path)
    assert r.ee in ("tool0", "ee_link")
    fid = r.frame_id()
    assert len(r.model.supports[r.model.frames[fid].parentJoint]) - 1 == 6  # all six joints above it


def test_ee_override(branched):
    r = kinik.load_urdf(branched, ee="lb")
    assert r.ee == "lb"
    q = np.array([0.3, -0.7, 1.1, 0.5])
    np.testing.assert_allclose(r.fk(q).homogeneous, branched_fk(q)["lb"], atol=1e-14)
    assert kinik.load("ur5", ee="wrist_2_link").ee == "wrist_2_link"
    with pytest.raises(kinik.UnknownNameError, match=r"unknown frame 'nope'.*'tip'"):
        kinik.load_urdf(branched, ee="nope")


def test_fk_of_any_frame(branched):
    r = kinik.load_urdf(branched)
    q = np.array([-1.2, 0.4, 2.0, -0.9])
    expected = branched_fk(q)
    for link, T in expected.items():
        np.testing.assert_allclose(r.fk(q, frame=link).homogeneous, T, atol=1e-14, err_msg=link)
    # a joint's frame sits at its child link's origin
    for joint, child in [("j1", "l1"), ("j2", "l2"), ("j3", "l3"), ("jb", "lb"), ("tip_joint", "tip")]:
        np.testing.assert_allclose(r.fk(q, frame=joint).homogeneous, expected[child], atol=1e-14, err_msg=joint)
    assert r.frame_name(r.frame_id("l2")) == "l2"


def test_urdf_string_and_file_agree(branched):
    a, b = kinik.load_urdf(branched), kinik.load_urdf_string(branched.read_text())
    q = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(a.fk(q).homogeneous, b.fk(q).homogeneous)


# ------------------------------------------------- installed package layout
def test_installed_layout_finds_robots(tmp_path):
    """setuptools lays kinik out as installed (robots/ -> kinik/robots); that copy loads the paper's arm."""
    pytest.importorskip("setuptools")
    lib = tmp_path / "lib"
    proc = subprocess.run([sys.executable, "-c", "import setuptools; setuptools.setup()", "-q", "build_py", "-d", str(lib)],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (lib / "kinik" / "robots" / "kinova_j2n6s300.urdf").is_file()
    assert (lib / "kinik" / "robots" / "kinova_j2n6s300.toml").is_file()
    script = ("import json, kinik; from kinik.loading import robots_dir; "
              "r = kinik.load('kinova_j2n6s300'); "
              "print(json.dumps([kinik.__file__, str(robots_dir()), r.source, r.position(%r).tolist()]))" % Q0_PAPER)
    env = dict(os.environ, PYTHONPATH=str(lib))
    out = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    init, rdir, source, p = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(init).resolve().is_relative_to(lib.resolve()), "the copy under test was not the one imported"
    assert Path(rdir).resolve() == (lib / "kinik" / "robots").resolve()
    assert Path(source).resolve().is_relative_to(lib.resolve())
    np.testing.assert_allclose(p, P0_PAPER, atol=1e-12)


def _can_build_wheel() -> bool:
    try:
        import setuptools
    except ImportError:
        return False
    major_minor = tuple(int(x) for x in setuptools.__version__.split(".")[:2])
    return major_minor >= (70, 1) or importlib.util.find_spec("wheel") is not None


@pytest.mark.skipif(not _can_build_wheel(), reason="no offline wheel builder: setuptools < 70.1 without the 'wheel' package")
def test_wheel_contains_robots(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                           "-w", str(tmp_path), str(REPO)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (wheel,) = tmp_path.glob("kinik-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "kinik/robots/kinova_j2n6s300.urdf" in names
    assert "kinik/robots/kinova_j2n6s300.toml" in names
    assert "kinik/__init__.py" in names


# -------------------------------------------------------------- bad input
def test_urdf_path_that_does_not_exist(tmp_path):
    missing = tmp_path / "nope.urdf"
    with pytest.raises(kinik.RobotFileNotFoundError, match=r"nope\.urdf.*does not exist") as info:
        kinik.load_urdf(missing)
    assert isinstance(info.value, FileNotFoundError)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        kinik.load(str(missing))


def test_file_that_is_not_xml(tmp_path):
    path = tmp_path / "junk.urdf"
    path.write_text("this is { not xml")
    with pytest.raises(kinik.URDFError, match=r"junk\.urdf is not XML") as info:
        kinik.load_urdf(path)
    assert isinstance(info.value, ValueError)


def test_xml_that_is_not_a_urdf(tmp_path):
    path = tmp_path / "scene.urdf"
    path.write_text('<?xml version="1.0"?><sdf version="1.6"><model name="m"/></sdf>')
    with pytest.raises(kinik.URDFError, match=r"not a URDF.*<sdf>.*<robot>") as info:
        kinik.load_urdf(path)
    assert isinstance(info.value, ValueError)


def test_joint_with_missing_parent_link(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text(branched_urdf().replace('<parent link="l2"/>', '<parent link="ghost_link"/>'))
    with pytest.raises(kinik.URDFError, match=r"joint 'j3'.*parent link 'ghost_link'.*does not exist") as info:
        kinik.load_urdf(path)
    assert isinstance(info.value, ValueError)
    with pytest.raises(ValueError, match="ghost_link"):
        kinik.load_urdf_string(path.read_text())


def test_unknown_robot_name_lists_known_ones():
    with pytest.raises(kinik.UnknownNameError, match=r"unknown robot 'pandaa'.*'kinova_j2n6s300'.*'panda'.*'ur5'") as info:
        kinik.load("pandaa")
    assert isinstance(info.value, KeyError)


def test_a_misspelt_robot_name_is_answered_with_the_name_it_was_likely_meant_to_be():
    with pytest.raises(kinik.UnknownNameError, match=r"unknown robot 'UR5' \(did you mean 'ur5'\?\)"):
        kinik.load("UR5")  # (the case alone differs)
    with pytest.raises(kinik.UnknownNameError, match=r"unknown robot 'pandaa' \(did you mean 'panda'\?\)"):
        kinik.load("pandaa")
    with pytest.raises(kinik.UnknownNameError) as info:
        kinik.load("no_such_bot")
    assert "did you mean" not in str(info.value)  # (none near: no guess)


def test_robot_name_not_shadowed_by_a_folder(tmp_path, monkeypatch):
    """A folder called 'ur5' in the working directory must not turn load('ur5') into a path."""
    (tmp_path / "ur5").mkdir()
    monkeypatch.chdir(tmp_path)
    assert kinik.load("ur5").nv == 6


@pytest.mark.parametrize("bad", [5, None, 2.5])
def test_robot_name_of_wrong_type(bad):
    with pytest.raises(kinik.UnknownNameError, match=r"unknown robot .*'kinova_j2n6s300'") as info:
        kinik.load(bad)
    assert isinstance(info.value, KeyError)


# ------------------------------------------- what Pinocchio takes silently (issue 15)
LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'


def one_joint_urdf(joint: str = "elbow", kind: str = "revolute", axis: str = "0 0 1", limit: str = LIMIT) -> str:
    return (f'<robot name="one"><link name="base"/><link name="arm"/>'
            f'<joint name="{joint}" type="{kind}"><parent link="base"/><child link="arm"/>'
            f'<origin xyz="0 0 0.2"/><axis xyz="{axis}"/>{limit}</joint></robot>')


def test_lower_above_upper_names_the_joint(tmp_path):
    text = one_joint_urdf(limit='<limit lower="1.5" upper="-1.5" effort="1" velocity="1"/>')
    with pytest.raises(kinik.URDFError, match=r"joint 'elbow' has lower limit 1\.5 > upper limit -1\.5"):
        kinik.load_urdf_string(text)
    path = tmp_path / "swapped.urdf"
    path.write_text(text)
    with pytest.raises(kinik.URDFError, match=r"swapped\.urdf.*joint 'elbow'.*lower limit 1\.5 > upper"):
        kinik.load(path)
    # equal limits are a legal (if odd) URDF: loaded as they are
    r = kinik.load_urdf_string(one_joint_urdf(limit='<limit lower="0.5" upper="0.5" effort="1" velocity="1"/>'))
    assert (r.lower.tolist(), r.upper.tolist()) == ([0.5], [0.5])


@pytest.mark.parametrize("kind", ["revolute", "continuous", "prismatic"])
def test_zero_axis_names_the_joint(kind):
    with pytest.raises(kinik.URDFError, match=r"joint 'wrist' has axis xyz=\"0 0 0\", of zero length"):
        kinik.load_urdf_string(one_joint_urdf("wrist", kind, axis="0 0 0"))


def test_non_unit_axis_is_normalised_as_pinocchio_and_yourdfpy_do():
    """Kept, not refused: urdfdom and yourdfpy both normalise the axis, so FK agrees with the unit axis."""
    yourdfpy = pytest.importorskip("yourdfpy")
    import io

    text = one_joint_urdf(axis="0 2 2")
    r, unit = kinik.load_urdf_string(text), kinik.load_urdf_string(one_joint_urdf(axis="0 0.7071067811865476 0.7071067811865476"))
    u = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False, build_scene_graph=True)
    for q in (0.3, -1.0):
        u.update_cfg([q])
        T = r.fk([q], frame="arm").homogeneous
        np.testing.assert_allclose(T, unit.fk([q], frame="arm").homogeneous, atol=1e-15)
        np.testing.assert_allclose(T, u.get_transform("arm", "base"), atol=1e-12)


def mimic_urdf(multiplier: float = 2.0, offset: float = 0.1) -> str:
    """base -j1- l1 -j2- l2 -finger- l3, with finger = multiplier * j2 + offset."""
    links = "".join(f'<link name="{n}"/>' for n in ["base", "l1", "l2", "l3"])
    joints = "".join([
        _joint("j1", "revolute", "base", "l1", "0 0 0.3"),
        _joint("j2", "revolute", "l1", "l2", "0.4 0 0"),
        _joint("finger", "revolute", "l2", "l3", "0.2 0 0").replace(
            "</joint>", f'<mimic joint="j2" multiplier="{multiplier}" offset="{offset}"/></joint>'),
    ])
    return f'<robot name="mimicky">{links}{joints}</robot>'


def test_mimic_joint_is_refused_by_name():
    with pytest.raises(kinik.URDFError, match=r"joint 'finger' mimics 'j2': kinik does not support mimic joints yet"):
        kinik.load_urdf_string(mimic_urdf())
    with pytest.raises(kinik.URDFError, match=r"joint 'finger' mimics 'j2'"):  # locking the follower alone breaks the rule
        kinik.load_urdf_string(mimic_urdf(), lock={"finger": 0.0})
    with pytest.raises(kinik.URDFError, match=r"locked at 0\.5 and 0\.3, which do not satisfy it \(expected 0\.7"):
        kinik.load_urdf_string(mimic_urdf(), lock={"j2": 0.3, "finger": 0.5})


def test_mimic_joints_locked_consistently_agree_with_yourdfpy():
    """Locked at values that satisfy finger = 2 j2 + 0.1, the robot is yourdfpy's (which follows mimic joints)."""
    yourdfpy = pytest.importorskip("yourdfpy")
    import io

    text = mimic_urdf()
    r = kinik.load_urdf_string(text, lock={"j2": 0.3, "finger": 0.7})
    assert r.nq == 1 and r.locked == {"j2": 0.3, "finger": 0.7}
    u = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False, build_scene_graph=True)
    assert u.actuated_joint_names == ["j1", "j2"]  # yourdfpy drives finger from j2
    for q in (-0.4, 1.1):
        u.update_cfg([q, 0.3])
        np.testing.assert_allclose(r.fk([q], frame="l3").homogeneous, u.get_transform("l3", "base"), atol=1e-12)


def test_panda_with_its_mimic_finger_still_loads():
    text = (erd_share_dir() / "example-robot-data" / "robots" / ERD_ROBOTS["panda"].urdf).read_text()
    assert '<mimic joint="panda_finger_joint1"' in text  # finger 2 mimics finger 1: locked both at 0 by load()
    assert kinik.load("panda").nv == 7


def chain_urdf(n_revolute: int, n_fixed: int = 0) -> str:
    """A straight chain: n_revolute revolute joints, then n_fixed fixed ones."""
    n = n_revolute + n_fixed
    links = "".join(f'<link name="l{i}"/>' for i in range(n + 1))
    joints = "".join(
        _joint(f"j{i}", "revolute" if i < n_revolute else "fixed", f"l{i}", f"l{i + 1}", "0.01 0 0") for i in range(n)
    )
    return f'<robot name="chain">{links}{joints}</robot>'


def test_5000_link_chain_is_refused_before_pinocchio_parses_it():
    """Pinocchio's parser segfaults on such a chain; the refusal comes first (and fast)."""
    from kinik.loading import MAX_DOF

    with pytest.raises(kinik.URDFError, match=rf"5000 degrees of freedom; kinik loads at most MAX_DOF = {MAX_DOF}"):
        kinik.load_urdf_string(chain_urdf(5000))
    with pytest.raises(kinik.URDFError, match=rf"{MAX_DOF + 1} degrees of freedom"):
        kinik.load_urdf_string(chain_urdf(MAX_DOF + 1))


def test_chain_deeper_than_max_depth_is_refused():
    from kinik.loading import MAX_DEPTH

    with pytest.raises(kinik.URDFError, match=rf"a chain of 5000 joints from the root; kinik loads at most MAX_DEPTH = {MAX_DEPTH}"):
        kinik.load_urdf_string(chain_urdf(1, 4999))
    with pytest.raises(kinik.URDFError, match=rf"a chain of {MAX_DEPTH + 1} joints"):
        kinik.load_urdf_string(chain_urdf(1, MAX_DEPTH))
    deepest = kinik.load_urdf_string(chain_urdf(1, MAX_DEPTH - 1), ee=f"l{MAX_DEPTH}")  # ee given: no search
    np.testing.assert_allclose(deepest.position([0.0], frame=f"l{MAX_DEPTH}"), [0.01 * MAX_DEPTH, 0, 0], atol=1e-12)


# ----------------------------------------------------- urdfdom's own reasons
@pytest.mark.parametrize("text, reason", [
    (one_joint_urdf(limit=""), r"Joint \[elbow\] is of type REVOLUTE but it does not specify limits"),
    ('<robot name="r"><link name="a"/><link name="b"/></robot>', r"Two root links found: \[a\] and \[b\]"),
    (one_joint_urdf(kind="hinge"), r"Joint \[elbow\] has no known type \[hinge\]"),
    (one_joint_urdf(axis="0 0"), r"Malformed axis element for joint \[elbow\]"),
], ids=["no-limit", "two-roots", "unknown-type", "short-axis"])
def test_urdf_error_carries_the_parsers_reason(text, reason, tmp_path, capfd):
    with pytest.raises(kinik.URDFError, match=r"is not a valid robot description: .*" + reason):
        kinik.load_urdf_string(text)
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(kinik.URDFError, match=r"bad\.urdf is not a valid robot description: .*" + reason) as info:
        kinik.load_urdf(path)
    assert "at line" not in str(info.value) and ".cpp" not in str(info.value)  # the reason, not urdfdom's source line
    assert capfd.readouterr().err == ""  # captured into the error, not printed


def test_urdf_error_capture_is_thread_safe(capfd):
    """Threads parsing different bad URDFs at once each get their own joint's reason."""
    from concurrent.futures import ThreadPoolExecutor

    def attempt(k):
        try:
            kinik.load_urdf_string(one_joint_urdf(f"joint_{k}", limit=""))
        except kinik.URDFError as err:
            return str(err)
        return "loaded"

    with ThreadPoolExecutor(4) as pool:
        messages = list(pool.map(attempt, range(40)))
    for k, message in enumerate(messages):
        assert f"Joint [joint_{k}] is of type REVOLUTE but it does not specify limits" in message
        assert "[joint_" not in message.replace(f"[joint_{k}]", "")
    assert capfd.readouterr().err == ""
    print("stderr works", file=sys.stderr)  # fd 2 is restored
    assert "stderr works" in capfd.readouterr().err


# -------------------------------------------------- files read by their content
def test_files_are_read_by_content_whatever_the_extension(tmp_path):
    table_text = (robots_dir() / "kinova_j2n6s300.toml").read_text()
    urdf_text = (robots_dir() / "kinova_j2n6s300.urdf").read_text()
    files = {"K.TOML": table_text, "kinova": table_text, "kinova.txt": table_text,
             "K.URDF": urdf_text, "kinova_urdf": "\ufeff" + urdf_text,
             "bare": "\n  " + urdf_text.split("?>", 1)[1].lstrip()}  # white space before <robot>: no declaration
    for fname, text in files.items():
        (tmp_path / fname).write_text(text, encoding="utf-8")
        r = kinik.load(tmp_path / fname, ee="end_effector")
        np.testing.assert_allclose(r.position(Q0_PAPER), P0_PAPER, atol=1e-12, rtol=0, err_msg=fname)
    with pytest.raises(kinik.RobotFileNotFoundError, match=r"not found.*nope\.TOML"):
        kinik.load(tmp_path / "nope.TOML")


def test_non_utf8_table_is_a_dh_error(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "bras articulé"\n'.encode("latin-1"))
    with pytest.raises(kinik.DHError, match=r"latin1\.toml: not UTF-8 text \(byte 0xe9 at offset 20\)"):
        kinik.load(path)
    with pytest.raises(kinik.DHError, match="not UTF-8"):
        kinik.load(str(path))


def test_load_takes_a_dh_table():
    from kinik.dh import load_dh

    table = load_dh(robots_dir() / "kinova_j2n6s300.toml")
    r = kinik.load(table)
    assert (r.name, r.ee, r.nq) == ("kinova_j2n6s300", "end_effector", 6)
    np.testing.assert_allclose(r.position(Q0_PAPER), P0_PAPER, atol=1e-12, rtol=0)
    assert kinik.load(table, ee="link_3").ee == "link_3"


# ------------------------------------------------------ arguments where they enter
@pytest.mark.parametrize("call, match", [
    (lambda: kinik.load_urdf_string(None), r"load_urdf_string: text must be a str"),
    (lambda: kinik.load_urdf_string(b"<robot/>"), r"text must be a str \(URDF XML\), got bytes"),
    (lambda: kinik.load_urdf_string(branched_urdf(), ee=3), r"ee must be a str or None, got int"),
    (lambda: kinik.load_urdf_string(branched_urdf(), name=["x"]), r"name must be a str or None"),
    (lambda: kinik.load_urdf_string(branched_urdf(), source=1.5), r"source must be a str or None"),
    (lambda: kinik.load_urdf_string(branched_urdf(), lock=["j1"]), r"lock must be a mapping"),
    (lambda: kinik.load_urdf_string(branched_urdf(), lock={"j1": "0.3"}), r"lock\['j1'\] must be a finite number"),
    (lambda: kinik.load_urdf_string(branched_urdf(), lock={"j1": float("nan")}), r"lock\['j1'\] must be a finite"),
    (lambda: kinik.load_urdf(None), r"load_urdf: path must be a str or os.PathLike, got NoneType"),
    (lambda: kinik.load_urdf(robots_dir() / "kinova_j2n6s300.urdf", package_dirs=5), r"package_dirs must be a list"),
    (lambda: kinik.load_urdf(robots_dir() / "kinova_j2n6s300.urdf", ee=5), r"ee must be a str or None"),
    (lambda: kinik.load("panda", ee=7), r"ee must be a str or None, got int"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_bad_arguments_are_kinik_errors_naming_them(call, match):
    with pytest.raises(kinik.InvalidInputError, match=match):
        call()


def test_package_dirs_may_be_one_folder():
    path = erd_share_dir() / "example-robot-data" / "robots" / ERD_ROBOTS["ur5"].urdf
    assert kinik.load_urdf(path, package_dirs=erd_share_dir()).visual_model.ngeoms > 0


# ------------------------------------------- the tree Pinocchio builds is the file's (issue 28)
def tree_urdf(links, *joints) -> str:
    """links by name; joints as (name, parent, child[, axis element[, type]]) revolute joints about z by default."""
    body = "".join(f'<link name="{n}"/>' for n in links)
    for name, parent, child, *rest in joints:
        axis = rest[0] if rest else '<axis xyz="0 0 1"/>'
        kind = rest[1] if len(rest) > 1 else "revolute"
        body += (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                 f'<origin xyz="0 0 0.2"/>{axis}{LIMIT}</joint>')
    return f'<?xml version="1.0"?><robot name="tree">{body}</robot>'


CYCLES = {  # how a URDF can hold a kinematic cycle, and the joint the error must name
    "a joint whose child is the root link": (
        tree_urdf(["base", "l1", "l2"], ("j1", "base", "l1"), ("j2", "l1", "l2"), ("back", "l2", "base")),
        r"joint 'back' closes a kinematic cycle: its child link 'base' is an ancestor of its parent link 'l2' "
        r"\(base -> l1 -> l2 -> base.*no root link"),
    "a link with a second parent": (
        tree_urdf(["base", "l1", "l2"], ("j1", "base", "l1"), ("j2", "l1", "l2"), ("again", "base", "l2")),
        r"joint 'again' gives link 'l2' a second parent \(it is already the child of joint 'j2'\)"),
    "a loop apart from the root's tree (urdfdom leaves it out)": (
        tree_urdf(["base", "l1", "a", "b"], ("j1", "base", "l1"), ("ab", "a", "b"), ("ba", "b", "a")),
        r"joint 'ba' closes a kinematic cycle: its child link 'a' is an ancestor of its parent link 'b' \(a -> b -> a"),
    "a joint from a link to itself": (
        tree_urdf(["base", "l1"], ("j1", "base", "l1"), ("self", "l1", "l1")),
        r"joint 'self' has link 'l1' as both its parent and its child"),
}


@pytest.mark.parametrize("case", CYCLES)
def test_a_kinematic_cycle_is_refused_naming_the_joint(case, tmp_path):
    text, message = CYCLES[case]
    with pytest.raises(kinik.URDFError, match=message):
        kinik.load_urdf_string(text)
    (tmp_path / "cycle.urdf").write_text(text)
    with pytest.raises(kinik.URDFError, match=r"cycle\.urdf is not a valid robot: " + message):
        kinik.load_urdf(tmp_path / "cycle.urdf")


def test_a_joint_pinocchio_leaves_out_is_refused_by_name(monkeypatch):
    """The model is checked against the file after Pinocchio builds it: with the cycle check turned off,
    the detached loop (which urdfdom drops without a word) is still refused, naming its joints."""
    monkeypatch.setattr(kinik.loading, "_find_cycle", lambda links, parents: [])
    text = CYCLES["a loop apart from the root's tree (urdfdom leaves it out)"][0]
    with pytest.raises(kinik.URDFError, match=r"joint\(s\) 'ab', 'ba' are not in the model Pinocchio built"):
        kinik.load_urdf_string(text)


@pytest.mark.parametrize("kind", ["revolute", "continuous", "prismatic"])
@pytest.mark.parametrize("empty", ["<axis/>", "<axis />", "<axis></axis>", '<axis rpy="0 0 0"/>'])
def test_an_axis_without_xyz_is_urdfs_default_1_0_0(kind, empty, tmp_path):
    """urdfdom reads an <axis> without xyz as (0, 0, 0) (FK then gives cos(q) I as a 'rotation');
    URDF's default is (1, 0, 0): the model is the one written with xyz="1 0 0"."""
    import pickle

    given = kinik.load_urdf_string(tree_urdf(["base", "l1"], ("j1", "base", "l1", empty, kind)))
    (tmp_path / "a.urdf").write_text(tree_urdf(["base", "l1"], ("j1", "base", "l1", empty, kind)))
    from_file = kinik.load_urdf(tmp_path / "a.urdf")
    written = kinik.load_urdf_string(tree_urdf(["base", "l1"], ("j1", "base", "l1", '<axis xyz="1 0 0"/>', kind)))
    rebuilt = pickle.loads(pickle.dumps(given))
    for t in (0.3, -0.8):
        q = written.q_from_angles([t])
        expected = written.fk(q, "l1").homogeneous
        for robot in (given, from_file, rebuilt):
            np.testing.assert_allclose(robot.fk(q, "l1").homogeneous, expected, atol=1e-15)
    if kind != "prismatic":  # (independently: a rotation by t about x)
        c, s = math.cos(0.3), math.sin(0.3)
        np.testing.assert_allclose(given.fk(written.q_from_angles([0.3]), "l1").rotation,
                                   [[1, 0, 0], [0, c, -s], [0, s, c]], atol=1e-15)
    else:
        np.testing.assert_allclose(given.fk([0.3], "l1").translation, [0.3, 0, 0.2], atol=1e-15)


def test_invalid_utf8_names_the_file_and_byte_offset(tmp_path):
    good = tree_urdf(["base", "l1"], ("j1", "base", "l1")).encode()
    at = good.index(b"l1")
    path = tmp_path / "latin1.urdf"
    path.write_bytes(good[:at] + b"\xe9" + good[at:])  # a Latin-1 'é' in a link's name
    with pytest.raises(kinik.URDFError, match=rf"latin1\.urdf is not UTF-8 text: byte offset {at} \(line 1\) holds "
                                              r"b'\\xe9'.*save the file as UTF-8"):
        kinik.load(path)
    path.write_bytes(b"\xef\xbb\xbf" + good)  # a UTF-8 byte-order mark is fine
    assert kinik.load_urdf(path).joint_names == ["j1"]
    path.write_bytes(good.decode().encode("utf-16"))  # (with its byte-order mark)
    with pytest.raises(kinik.URDFError, match=r"is not UTF-8 text \(it looks like UTF-16\): byte offset 0"):
        kinik.load_urdf(path)
    with pytest.raises(kinik.URDFError, match=r"URDF text: character \d+ \('\\udce9'\) cannot be written as UTF-8"):
        kinik.load_urdf_string((good[:at] + b"\xe9" + good[at:]).decode("utf-8", errors="surrogateescape"))


def test_utf8_names_load_as_written():
    text = tree_urdf(["base", "bras_é"], ("coude_é", "base", "bras_é"))
    robot = kinik.load_urdf_string(text)
    assert robot.joint_names == ["coude_é"] and robot.ee == "bras_é"


def test_load_by_name_takes_lock_as_load_urdf_does():
    """kinik.load(name, lock=...) is the robot locked at load (its own locks kept: the Panda's fingers)."""
    q = np.array([0.3, 2.9, 1.3, 4.2, 1.4])
    locked = kinik.load("kinova_j2n6s300", lock={"joint_6": 0.3})
    reference = kinik.load("kinova_j2n6s300").lock({"joint_6": 0.3})
    assert locked.nq == 5 and locked.locked == {"joint_6": 0.3} and locked.name == "kinova_j2n6s300"
    np.testing.assert_allclose(locked.fk(q).homogeneous, reference.fk(q).homogeneous, atol=1e-12)
    panda = kinik.load("panda", lock={"panda_joint7": 0.2})
    assert panda.nq == 6 and panda.locked == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0,
                                               "panda_joint7": 0.2}
    with pytest.raises(kinik.LockError, match="unknown joint 'j6'"):
        kinik.load("kinova_j2n6s300", lock={"j6": 0.3})
