"""The meshcat viewer: a server on 127.0.0.1 only, that ends with the viewer; play; HTML export
that plays offline and renders in a real (headless) browser; `kinik view`; the examples.

Every server a test starts is stopped by the test (fixtures close their viewers;
`no_stray_servers` checks that no meshcat server outlives a test).
"""

from __future__ import annotations

import base64
import contextlib
import io
import os
import re
import runpy
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import kinik

pytest.importorskip("meshcat", reason="the viewer extra is not installed: pip install 'kinik[viewer]'")

import umsgpack  # noqa: E402  (comes with meshcat)

from kinik import viewer as viewer_module  # noqa: E402
from kinik.cli import view_command  # noqa: E402
from kinik.viewer import Viewer, ViewerError, color_int  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
Q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])  # the papers' start posture (rad)
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


# ---------------------------------------------------------------------------- helpers


def child_pids(pid: int) -> set[int]:
    """Processes whose parent is `pid` (from /proc)."""
    kids = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.add(int(entry))
    return kids


def running(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_gone(pid: int, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while running(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not running(pid)


def listening(pid: int) -> list[tuple[str, str, int]]:
    """(family, address, port) of every TCP socket in LISTEN state that process `pid` holds."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    found = []
    for family in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{family}").read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == "0A" and inode in inodes:  # 0A: LISTEN
                addr, port = local.split(":")
                if family == "tcp":
                    addr = socket.inet_ntoa(bytes.fromhex(addr)[::-1])
                found.append((family, addr, int(port, 16)))
    return found


def html_commands(html: str) -> list[dict]:
    """The meshcat commands a static HTML file replays (base64 msgpack blobs)."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def geometry_placements(robot: kinik.Robot, visual: pin.GeometryModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """World position (m) of each visual geometry at q, by meshcat node path."""
    data, gdata = robot.model.createData(), visual.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, visual, gdata)
    return {f"/meshcat/robot/visuals/{g.name}": gdata.oMg[i].translation.copy()
            for i, g in enumerate(visual.geometryObjects)}


def straight_path(robot: kinik.Robot, n: int, seed: int = 3) -> np.ndarray:
    q0, q1 = robot.neutral(), robot.random_configuration(seed)
    return np.array([pin.interpolate(robot.model, q0, q1, t) for t in np.linspace(0, 1, n)])


def run_python(code: str, timeout: float = 60, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, **kwargs)


def meshcat_servers() -> set[int]:
    """Our meshcat server processes still running (children of this test process)."""
    return {p for p in child_pids(os.getpid()) if running(p) and "zmqserver" in Path(f"/proc/{p}/cmdline").read_text()}


@pytest.fixture(autouse=True)
def no_stray_servers():
    before = meshcat_servers()
    yield
    stray = meshcat_servers() - before
    for pid in stray:  # stop them anyway, then fail
        os.kill(pid, signal.SIGKILL)
    assert not stray, f"meshcat server(s) {stray} outlived the test"


@pytest.fixture(scope="module")
def kinova() -> kinik.Robot:
    return kinik.load("kinova_j2n6s300")


@pytest.fixture(scope="module")
def panda() -> kinik.Robot:
    return kinik.load("panda")


@pytest.fixture
def viewer(kinova):
    with Viewer(kinova, verbose=False) as v:
        yield v


# ---------------------------------------------------------------------------- import hygiene


def test_import_kinik_does_not_import_meshcat():
    out = run_python("""
        import sys, kinik, kinik.viewer
        heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('meshcat', 'zmq', 'tornado')
                       or m.startswith('pinocchio.visualize'))
        print(heavy)
    """)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_without_meshcat_viewer_says_which_pip_install():
    out = run_python("""
        import sys
        sys.modules['meshcat'] = None           # as if the extra were not installed
        import kinik
        from kinik.viewer import Viewer
        try:
            Viewer(kinik.load('kinova_j2n6s300'))
        except ImportError as err:
            print('ImportError:', err)
    """)
    assert out.returncode == 0, out.stderr
    assert "ImportError:" in out.stdout and "pip install 'kinik[viewer]'" in out.stdout
    assert "pip install meshcat" in out.stdout


# ---------------------------------------------------------------------------- the server


def test_server_answers_on_loopback_only(viewer):
    assert viewer.url.startswith("http://127.0.0.1:") and viewer.zmq_url.startswith("tcp://127.0.0.1:")
    with urllib.request.urlopen(viewer.url, timeout=10) as page:
        assert page.status == 200
        assert b"meshcat" in page.read().lower()
    web_port = int(viewer.url.split(":")[2].split("/")[0])
    zmq_port = int(viewer.zmq_url.rsplit(":", 1)[1])
    sockets = listening(viewer.server_pid)
    assert {port for _, _, port in sockets} == {web_port, zmq_port}, sockets
    assert all(family == "tcp" and addr == "127.0.0.1" for family, addr, _ in sockets), sockets
    # another address of this host (127.0.0.2 is on lo too) is refused: the server is not on 0.0.0.0
    for port in (web_port, zmq_port):
        with pytest.raises(OSError), socket.create_connection(("127.0.0.2", port), timeout=2):
            pass


def test_taken_port_moves_to_a_free_one_or_fails_clearly(viewer, kinova):
    with Viewer(kinova, verbose=False) as second:  # default port taken by `viewer`: moves on
        assert second.url != viewer.url and second.zmq_url != viewer.zmq_url
    taken = int(viewer.url.split(":")[2].split("/")[0])
    with pytest.raises(ViewerError, match=f"cannot listen on 127.0.0.1:{taken}.*pass port=None"):
        Viewer(kinova, port=taken, verbose=False)
    with socket.socket() as busy:  # taken by someone else, on every interface
        busy.bind(("0.0.0.0", 0))
        busy.listen()
        with pytest.raises(ViewerError, match="cannot listen"):
            Viewer(kinova, port=busy.getsockname()[1], verbose=False)


def test_connects_to_a_running_server(viewer, kinova):
    with Viewer(kinova, zmq_url=viewer.zmq_url, verbose=False) as guest:
        assert guest.server_pid is None and guest.url == viewer.url
        guest.show(Q0)
    assert running(viewer.server_pid)  # not the guest's to end
    viewer.show(Q0)
    with socket.socket() as s:  # a port where nothing answers
        s.bind(("127.0.0.1", 0))
        dead = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    raised = []

    def connect():
        try:
            Viewer(kinova, zmq_url=dead, verbose=False)
        except ViewerError as err:
            raised.append(err)
    worker = threading.Thread(target=connect, daemon=True)
    worker.start()
    worker.join(timeout=60)
    assert not worker.is_alive(), "Viewer(zmq_url=...) is still waiting for a server that is not there"
    assert len(raised) == 1 and "no meshcat server answers" in str(raised[0])


def test_close_ends_the_server(kinova):
    v = Viewer(kinova, verbose=False)
    pid = v.server_pid
    assert running(pid)
    v.close()
    assert not running(pid) and v.server_pid is None
    v.close()  # idempotent
    with pytest.raises(ViewerError, match="closed"):
        v.show(Q0)
    with Viewer(kinova, verbose=False) as v2:
        pid2 = v2.server_pid
    assert not running(pid2)


@pytest.mark.parametrize("how", ["exit", "ctrl-c", "sigkill"])
def test_server_ends_with_the_process(how, interruptible):
    """A script that never calls close(): its server ends on exit (atexit), on Ctrl-C during
    play (KeyboardInterrupt), and on SIGKILL of the script (the server's watchdog)."""
    code = textwrap.dedent(f"""
        import numpy as np, sys, time, kinik
        from kinik.viewer import Viewer
        robot = kinik.load('kinova_j2n6s300')
        v = Viewer(robot)
        sys.stdout.flush()
        if {how!r} == 'exit':
            sys.exit(0)
        v.play(np.tile(robot.neutral(), (10000, 1)), dt=0.05)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            **interruptible)
    try:
        line = proc.stdout.readline()
        m = re.search(r"open (http://127\.0\.0\.1:\d+/static/) in a browser \(server pid (\d+)\)", line)
        assert m, f"no URL line from the script: {line!r}"
        server = int(m.group(2))
        if how == "ctrl-c":
            time.sleep(0.3)
            proc.send_signal(signal.SIGINT)
        elif how == "sigkill":
            proc.kill()
        proc.wait(timeout=20)
        assert wait_gone(server, timeout=5), f"server {server} still running after the script ended ({how})"
        if how == "ctrl-c":
            assert "KeyboardInterrupt" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # (its group: the server too)
            proc.wait()


@pytest.mark.parametrize("kwargs, name", [
    ({"port": True}, "port"), ({"port": 0}, "port"), ({"port": 70000}, "port"), ({"port": "7000"}, "port"),
    ({"port": 7000.0}, "port"), ({"zmq_url": 6000}, "zmq_url"), ({"zmq_url": "127.0.0.1:6000"}, "zmq_url"),
    ({"serve": "yes"}, "serve"), ({"open": 1}, "open"), ({"verbose": None}, "verbose"),
    ({"port": 7000, "serve": False}, "port"), ({"zmq_url": "tcp://127.0.0.1:6000", "serve": False}, "zmq_url"),
])
def test_bad_viewer_arguments_are_kinik_errors_before_any_server_starts(kinova, kwargs, name):
    """issue 15, item 15: Viewer(port=True) raised a ViewerError holding the server's raw traceback."""
    before = child_pids(os.getpid())
    with pytest.raises(kinik.InvalidInputError, match=name) as err:
        Viewer(kinova, verbose=False, **kwargs) if "verbose" not in kwargs else Viewer(kinova, **kwargs)
    assert "Traceback" not in str(err.value) and "\n" not in str(err.value)
    assert child_pids(os.getpid()) <= before  # no server was started


def test_a_dead_server_is_an_error_at_once(kinova):
    """issue 15, item 13: a server killed under a live viewer made show(q) block for 60 s. kinik
    owns the process: the next call says it has ended (the thread bounds the test's time if not)."""
    import threading

    v = Viewer(kinova, verbose=False)
    pid = v.server_pid
    try:
        os.kill(pid, signal.SIGKILL)
        assert wait_gone(pid)
        for call in (lambda: v.show(Q0), lambda: v.show_target([0.1, 0.2, 0.3])):
            raised = []

            def run(call=call, raised=raised):
                try:
                    call()
                except BaseException as err:  # noqa: BLE001 - handed to the test's thread
                    raised.append(err)

            worker = threading.Thread(target=run, daemon=True)
            worker.start()
            worker.join(timeout=20)  # well below the 60 s reply timeout
            assert not worker.is_alive(), "show(q) is still waiting on a dead server"
            assert len(raised) == 1 and isinstance(raised[0], ViewerError), raised
            assert f"pid {pid}" in str(raised[0]) and "has ended" in str(raised[0]) and "-9" in str(raised[0])
    finally:
        v.close()
    assert v.server_pid is None


# ---------------------------------------------------------------------------- drawing, playing


def test_play_runs_a_50_frame_path(viewer, kinova, monkeypatch):
    """Each frame is shown, paced at dt: the clock play reads (a fake one here) has moved on 50 dt when it ends,
    frame i shown at i dt."""
    q_path = straight_path(kinova, 50)
    shown = []

    class Clock:  # (time as play sees it: sleeping moves it on)
        now = 100.0

        @classmethod
        def monotonic(cls):
            return cls.now

        @classmethod
        def sleep(cls, seconds):
            assert seconds >= 0.0
            cls.now += seconds

    real_show = Viewer.show
    monkeypatch.setattr(Viewer, "show", lambda self, q, **k: shown.append(Clock.now) or real_show(self, q, **k))
    monkeypatch.setattr(viewer_module, "time", Clock)
    viewer.play(q_path, dt=0.01)
    monkeypatch.undo()
    assert len(shown) == 51  # (the first configuration once before the playback: the options checked)
    np.testing.assert_allclose(np.array(shown[1:]) - 100.0, 0.01 * np.arange(50), atol=1e-9)
    np.testing.assert_allclose(Clock.now - 100.0, 0.5, atol=1e-9)
    np.testing.assert_allclose(viewer.q, q_path[-1])
    # the server holds the last frame: every geometry where Pinocchio puts it at q_path[-1]
    scene = html_commands(viewer._vis.static_html())
    placed = {c["path"]: np.array(c["matrix"]).reshape(4, 4, order="F")[:3, 3]
              for c in scene if c["type"] == "set_transform" and c["path"].startswith("/meshcat/robot/visuals/")}
    expected = geometry_placements(kinova, viewer._visual_model, q_path[-1])
    assert set(placed) == set(expected) and len(expected) == 14
    for path, p in expected.items():
        np.testing.assert_allclose(placed[path], p, atol=1e-6)
    with pytest.raises(kinik.InvalidInputError, match="nq = 6"):
        viewer.play(np.zeros((5, 7)))


def test_markers_paths_and_colors(viewer, kinova):
    assert viewer.show_target([0.1, 0.2, 0.3]) == "target"
    viewer.show_target(kinova.fk(Q0), name="pose")
    viewer.show_target(kinova.fk(Q0).homogeneous, name="pose4x4")
    assert viewer.show_path([[0, 0, 0], [0.1, 0, 0.2], [0.2, 0.1, 0.3]], color="green") == "path0"
    assert viewer.show_path(viewer.ee_points(straight_path(kinova, 5)), color=(0, 0, 1), dots=True) == "path1"
    viewer.show_plane((0, 1, 0), -0.23)
    scene = set(viewer._scene)
    assert {"markers/target/sphere", "markers/pose/x", "markers/pose/y", "markers/pose/z",
            "markers/pose4x4/z", "paths/path0/line", "paths/path1/line", "paths/path1/dots",
            "markers/plane"} <= scene
    T = viewer._scene["markers/pose"][1]
    np.testing.assert_allclose(T, kinova.fk(Q0).homogeneous)
    viewer.delete("path0")
    assert "paths/path0/line" not in viewer._scene
    with pytest.raises(KeyError):
        viewer.delete("no such thing")
    with pytest.raises(kinik.InvalidInputError, match="3-vector"):
        viewer.show_target([1, 2])
    with pytest.raises(kinik.InvalidInputError, match=r"\(k, 3\)"):
        viewer.show_path([[0, 0, 0]])
    assert color_int("green") == 0x2E9E3E and color_int("#00ff00") == 0x00FF00
    assert color_int((1, 0, 0)) == 0xFF0000 and color_int(0x123456) == 0x123456
    with pytest.raises(kinik.InvalidInputError, match="colour"):
        color_int("greenish")


def test_locked_robot_is_shown_as_its_reduced_model(kinova):
    arm = kinova.lock({"joint_3": 1.3})
    q_path = straight_path(arm, 20)
    with tempfile.TemporaryDirectory() as tmp, Viewer(arm, verbose=False) as v:
        v.play(q_path, dt=0)
        html = v.save_html(Path(tmp) / "locked.html").read_text()
    anim = next(c for c in html_commands(html) if c["type"] == "set_animation")
    last = {a["path"]: a["clip"]["tracks"][0]["keys"][-1]["value"] for a in anim["animations"]}
    # the reduced arm's geometry, where the full robot (joint_3 at 1.3) puts it
    expected = geometry_placements(kinova, kinova.visual_model, arm.expand(q_path[-1]))
    assert set(last) == set(expected)
    for path, p in expected.items():
        np.testing.assert_allclose(last[path], p, atol=1e-6)


def test_urdf_without_visuals_gets_a_stick_figure():
    urdf = """<robot name="bare">
      <link name="base"/><link name="l1"/><link name="l2"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
        <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/>
        <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    </robot>"""
    robot = kinik.load_urdf_string(urdf, ee="l2")
    v = Viewer(robot, serve=False)
    names = [g.name for g in v._visual_model.geometryObjects]
    assert {"stick_joint_1", "stick_joint_2", "stick_link_2", "stick_ee"} <= set(names)
    v.play(np.array([[0.0, 0.0], [0.5, 1.0]]))
    with tempfile.TemporaryDirectory() as tmp:
        html = v.save_html(Path(tmp) / "bare.html").read_text()
    objects = {c["path"] for c in html_commands(html) if c["type"] == "set_object"}
    assert "/meshcat/robot/visuals/stick_joint_2" in objects


# ---------------------------------------------------------------------------- obstacles and collisions

RED = 0xE53935  # kinik.viewer.COLORS["red"]: a link in collision


def scene_commands(html: str) -> tuple[dict[str, dict], dict[str, np.ndarray]]:
    """What a page (or a server's scene) holds: {path: the object set there}, {path: its 4x4 transform}."""
    objects, transforms = {}, {}
    for c in html_commands(html):
        if c["type"] == "set_object":
            objects[c["path"]] = c["object"]
        elif c["type"] == "set_transform":
            transforms[c["path"]] = np.array(c["matrix"]).reshape(4, 4, order="F")
    return objects, transforms


def link_colours(objects: dict[str, dict]) -> dict[str, int]:
    """The colour of each of the robot's visual geometries, by geometry name."""
    prefix = "/meshcat/robot/visuals/"
    return {p[len(prefix):]: o["materials"][0]["color"] for p, o in objects.items() if p.startswith(prefix)}


def own_colour(g: pin.GeometryObject) -> int:
    """The colour Pinocchio draws a geometry in (its meshColor, as 0xRRGGBB)."""
    r, gr, b = (int(c * 255) for c in g.meshColor[:3])
    return (r << 16) | (gr << 8) | b


def geometries_of(viewer: Viewer, links: set[str]) -> set[str]:
    """The viewer's visual geometries on these links (frame names, as Robot.collisions gives them)."""
    model = viewer.robot.model
    return {g.name for g in viewer._visual_model.geometryObjects if model.frames[g.parentFrame].name in links}


def cube_stl(path: Path) -> Path:
    """A binary STL of the unit cube centred on the origin (12 triangles)."""
    import struct

    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float) - 0.5
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for a, b, c in faces:
            f.write(struct.pack("<12fH", 0, 0, 0, *v[a], *v[b], *v[c], 0))
    return path


def test_show_scene_draws_each_obstacle_with_its_size_where_it_is(viewer, tmp_path):
    pose = np.eye(4)
    pose[:3, :3] = pin.rpy.rpyToMatrix(0.3, -0.2, 0.5)
    pose[:3, 3] = [0.4, -0.2, 0.3]
    scene = kinik.Scene([
        kinik.Box((0.4, 0.2, 0.1), pose=pose, name="crate"),
        kinik.Sphere(0.05, center=(0.5, 0.0, 0.3)),
        kinik.Cylinder(0.03, 0.5, pose=pose, name="post"),
        kinik.Capsule(0.04, 0.3, pose=pose, name="pipe"),
        kinik.HalfSpace((0, 1, 1), offset=0.2, name="ramp"),  # the solid y + z <= 0.2
        kinik.Mesh(cube_stl(tmp_path / "cube.stl"), pose=pose, scale=(0.1, 0.2, 0.3), name="part"),
    ])
    assert viewer.show_scene(scene) == "scene"
    objects, transforms = scene_commands(viewer._vis.static_html())  # what the server was sent
    drawn = {p.split("/")[3] for p in objects if p.startswith("/meshcat/scene/")}
    assert drawn == set(scene.names) == {"crate", "sphere_1", "post", "pipe", "ramp", "part"}

    def world(part: str) -> np.ndarray:  # the part's placement: its obstacle's, then its own in it
        return transforms["/meshcat/scene/" + part.split("/")[0]] @ transforms[f"/meshcat/scene/{part}"]

    def geometry(part: str) -> dict:
        (g,) = objects[f"/meshcat/scene/{part}"]["geometries"]
        return g

    box = geometry("crate/box")
    assert (box["type"], box["width"], box["height"], box["depth"]) == ("BoxGeometry", 0.4, 0.2, 0.1)
    np.testing.assert_allclose(world("crate/box"), pose, atol=1e-12)
    assert geometry("sphere_1/sphere")["radius"] == 0.05
    np.testing.assert_allclose(world("sphere_1/sphere")[:3, 3], [0.5, 0.0, 0.3], atol=1e-12)
    for name, radius, length in (("post", 0.03, 0.5), ("pipe", 0.04, 0.3)):
        cylinder = geometry(f"{name}/cylinder")
        assert (cylinder["type"], cylinder["radiusTop"], cylinder["height"]) == ("CylinderGeometry", radius, length)
        W = world(f"{name}/cylinder")
        np.testing.assert_allclose(W[:3, 1], pose[:3, 2], atol=1e-12)  # meshcat's axis (y) on the shape's z
        np.testing.assert_allclose(W[:3, 3], pose[:3, 3], atol=1e-12)
    for cap, side in (("cap_top", 1), ("cap_bottom", -1)):  # the capsule's spheres, at its segment's ends
        assert geometry(f"pipe/{cap}")["radius"] == 0.04
        np.testing.assert_allclose(world(f"pipe/{cap}")[:3, 3], pose[:3, 3] + side * 0.15 * pose[:3, 2], atol=1e-12)
    slab = geometry("ramp/slab")
    assert (slab["width"], slab["height"], slab["depth"]) == (4.0, 4.0, 0.01)
    W, n = world("ramp/slab"), np.array([0.0, 1.0, 1.0]) / np.sqrt(2)
    np.testing.assert_allclose(W[:3, 2], n, atol=1e-12)  # the slab's thin side along the normal ...
    top = W[:3, 3] + 0.005 * n
    assert top @ [0.0, 1.0, 1.0] == pytest.approx(0.2)  # ... its top face on the plane, where it is nearest the base
    np.testing.assert_allclose(top, 0.2 / 2 * np.array([0.0, 1.0, 1.0]), atol=1e-12)
    assert (geometry("part/mesh")["type"], geometry("part/mesh")["format"]) == ("_meshfile", "stl")
    np.testing.assert_allclose(world("part/mesh"), pose @ np.diag([0.1, 0.2, 0.3, 1.0]), atol=1e-12)
    material = objects["/meshcat/scene/crate/box"]["materials"][0]
    assert (material["color"], material["opacity"], material["transparent"]) == (0x808080, 0.5, True)

    # shown again: the new drawing replaces the old, and the camera frames it
    far = kinik.Scene([kinik.Sphere(0.1, center=(2.0, 1.0, 1.5), name="ball")])
    viewer.show_scene(far, color="orange", opacity=1.0)
    html = viewer._vis.static_html()
    objects, _ = scene_commands(html)
    assert {p for p in objects if p.startswith("/meshcat/scene/")} == {"/meshcat/scene/ball/sphere"}
    assert objects["/meshcat/scene/ball/sphere"]["materials"][0]["color"] == 0xF08A24
    assert np.abs(image_of([[2.0, 1.0, 1.5]], camera_of(html))).max() <= 1.0
    viewer.delete("scene")
    assert not [p for p in scene_commands(viewer._vis.static_html())[0] if p.startswith("/meshcat/scene")]


def test_show_scene_and_show_check_their_arguments(kinova):
    v = Viewer(kinova, serve=False)
    scene = kinik.Scene([kinik.Sphere(0.1, center=(0.5, 0.0, 0.3))])
    for call, message in [
        (lambda: v.show_scene([kinik.Sphere(0.1)]), "kinik.Scene"),
        (lambda: v.show_scene(None), "kinik.Scene"),
        (lambda: v.show_scene(scene, name="robot"), "name"),  # the robot's own group
        (lambda: v.show_scene(scene, name="a/b"), "name"),
        (lambda: v.show_scene(scene, name=""), "name"),
        (lambda: v.show_scene(scene, opacity=1.5), "opacity"),
        (lambda: v.show_scene(scene, color="greenish"), "colour"),
        (lambda: v.show(Q0, scene="cell.urdf"), "kinik.Scene"),
        (lambda: v.show(Q0, scene=scene, self_collision="yes"), "self_collision"),
        (lambda: v.show(Q0, scene=scene, margin=-0.01), "margin"),
        (lambda: v.show(Q0, self_collision=True, margin=True), "margin"),
    ]:
        with pytest.raises(kinik.InvalidInputError, match=message):
            call()
    assert v._scene == {} and v.collisions == [] and np.array_equal(v.q, kinova.neutral())  # nothing was drawn
    bare = kinik.load_urdf_string("""<robot name="bare"><link name="base"/><link name="l1"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3"/>
        <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>""", ee="l1")
    stick = Viewer(bare, serve=False)  # no geometry at all: a stick figure
    with pytest.raises(kinik.KinikError, match="no collision geometry"):
        stick.show([0.5], self_collision=True)
    assert stick.collisions == [] and stick._red == frozenset() and np.array_equal(stick.q, [0.0])


def test_links_in_collision_are_red_and_get_their_own_colours_back(viewer, kinova):
    def colours() -> dict[str, int]:
        return link_colours(scene_commands(viewer._vis.static_html())[0])

    own = colours()
    assert len(own) == 14 and RED not in own.values()
    crate = kinik.Scene([kinik.Box((0.1, 0.1, 0.1), pose=kinova.fk(Q0), name="crate")])  # around the tool
    touching = {link for link, _ in kinova.collisions(Q0, crate, self_collision=False)}
    red = geometries_of(viewer, touching)
    assert touching and 0 < len(red) < 14, touching
    viewer.show(Q0, scene=crate)
    assert sorted(viewer.collisions) == sorted({(link, "crate") for link in touching})
    objects, transforms = scene_commands(viewer._vis.static_html())
    assert link_colours(objects) == {name: RED if name in red else c for name, c in own.items()}
    assert "/meshcat/scene/crate/box" in objects  # a scene not drawn yet is drawn
    for path, p in geometry_placements(kinova, viewer._visual_model, Q0).items():  # red where the links are
        np.testing.assert_allclose(transforms[path][:3, 3], p, atol=1e-6)

    viewer.show(Q0)  # no scene: the robot's own colours again
    assert colours() == own and viewer.collisions == []
    clear = kinik.Scene([kinik.Sphere(0.05, center=kinova.position(Q0) + [0.0, 0.0, 0.2], name="near")])
    d = kinova.distance(Q0, clear, self_collision=False).distance
    assert 0 < d < 0.2, d
    viewer.show(Q0, scene=clear, margin=d / 2)  # clear of it, by more than the margin
    assert colours() == own and viewer.collisions == []
    viewer.show(Q0, scene=clear, margin=d + 0.01)  # within the margin: counted as a collision
    assert viewer.collisions and RED in colours().values()
    viewer.show(Q0, scene=clear)
    assert colours() == own and viewer.collisions == []

    # self-collision: both links of a pair
    q = next(q for q in (kinova.random_configuration(seed) for seed in range(1000)) if kinova.collisions(q))
    links = {link for pair in kinova.collisions(q) for link in pair}
    viewer.show(q, self_collision=True)
    assert {link for pair in viewer.collisions for link in pair} == links
    assert {name for name, c in colours().items() if c == RED} == geometries_of(viewer, links)
    viewer.show(q)
    assert colours() == own


def test_save_html_holds_the_scene_and_the_red_links(kinova, tmp_path):
    v = Viewer(kinova, serve=False)  # recorded only: the export rebuilds it all on a fresh server
    crate = kinik.Scene([kinik.Box((0.1, 0.1, 0.1), pose=kinova.fk(Q0), name="crate"),
                         kinik.HalfSpace((0, 0, 1), -0.05, name="floor")])
    assert v.show_scene(crate, name="cell") == "cell"
    v.show(Q0, scene=crate)  # drawn already, under "cell": not drawn again
    red = geometries_of(v, {link for link, _ in kinova.collisions(Q0, crate, self_collision=False)})
    assert red
    objects, transforms = scene_commands(v.save_html(tmp_path / "cell.html").read_text())
    assert {p for p in objects if not p.startswith("/meshcat/robot/")} == {"/meshcat/cell/crate/box",
                                                                           "/meshcat/cell/floor/slab"}
    np.testing.assert_allclose(transforms["/meshcat/cell/crate"] @ transforms["/meshcat/cell/crate/box"],
                               kinova.fk(Q0).homogeneous, atol=1e-12)
    own = {g.name: own_colour(g) for g in v._visual_model.geometryObjects}
    assert link_colours(objects) == {name: RED if name in red else c for name, c in own.items()}
    v.show(Q0)
    objects, _ = scene_commands(v.save_html(tmp_path / "clear.html").read_text())
    assert link_colours(objects) == own and "/meshcat/cell/crate/box" in objects  # the scene stays until deleted


def test_a_red_dae_link_is_a_plain_red_mesh(panda):
    """Pinocchio sends a .dae link with the file's own materials, which meshcat keeps whatever material comes
    with it: a red one is sent as meshcat's plain mesh geometry with a red material, and back as it was."""
    v = Viewer(panda, serve=False)
    T = np.eye(4)
    T[:3, 3] = panda.position(panda.neutral())
    crate = kinik.Scene([kinik.Box((0.2, 0.2, 0.2), pose=T, name="crate")])
    v.show(panda.neutral(), scene=crate)
    red = geometries_of(v, {link for link, _ in v.collisions})
    assert red and len(red) < v._visual_model.ngeoms
    objects, _ = scene_commands(v.static_html())
    for g in v._visual_model.geometryObjects:
        obj = objects[f"/meshcat/robot/visuals/{g.name}"]
        if g.name in red:
            (geometry,) = obj["geometries"]
            assert (geometry["type"], geometry["format"], obj["materials"][0]["color"]) == ("_meshfile", "dae", RED)
        else:
            assert obj["object"]["type"] == "_meshfile_object" and not obj["materials"]


# ---------------------------------------------------------------------------- ghosts (every branch of a pose)


@pytest.fixture(scope="module")
def ur5() -> kinik.Robot:
    return kinik.load("ur5")


def fk_placements(robot: kinik.Robot, q: np.ndarray) -> dict[str, np.ndarray]:
    """Pinocchio's world placement (4x4) of each of the robot's visual geometries that moves, at q, by name."""
    visual = robot.visual_model
    data, gdata = robot.model.createData(), visual.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, visual, gdata)
    return {g.name: gdata.oMg[i].homogeneous.copy() for i, g in enumerate(visual.geometryObjects) if g.parentJoint}


def test_show_ghosts_draws_each_configuration_where_fk_puts_it_and_save_html_keeps_them(ur5, tmp_path):
    # a Solutions as solve_all returns it, of configurations chosen here: the viewer's test needs no search
    k = 4
    sols = kinik.Solutions(q=np.array([ur5.random_configuration(seed) for seed in range(k)]), errors=np.zeros(k))
    v = Viewer(ur5, serve=False)
    assert v.show_ghosts(sols, opacity=0.4, highlight=1) == "ghosts"
    objects, transforms = scene_commands(v.save_html(tmp_path / "ghosts.html").read_text())  # the exported page
    moving = {g.name for g in ur5.visual_model.geometryObjects if g.parentJoint}
    assert 0 < len(moving) < ur5.visual_model.ngeoms  # (the base link is the robot's own: not drawn again)
    assert {p for p in objects if p.startswith("/meshcat/ghosts/")} == {
        f"/meshcat/ghosts/{i}/{name}" for i in range(k) for name in moving}  # one ghost per configuration
    colours = []
    for i, q in enumerate(sols.q):
        for name, placement in fk_placements(ur5, q).items():
            path = f"/meshcat/ghosts/{i}/{name}"
            np.testing.assert_allclose(transforms[path], placement, atol=1e-9)
            obj = objects[path]
            (geometry,) = obj["geometries"]
            assert geometry["type"] == "BufferGeometry"  # coal's triangles of the link's mesh
            (material,) = obj["materials"]
            assert (material["opacity"], material["transparent"]) == ((1.0, False) if i == 1 else (0.4, True))
        colours.append(material["color"])
    assert len(set(colours)) == k  # a colour each
    # the default camera frames them: every ghost's links in view
    look = camera_of(v.static_html())
    corners = np.vstack([P[:3, 3] for q in sols.q for P in fk_placements(ur5, q).values()])
    assert np.abs(image_of(corners, look)).max() <= 1.0

    # one colour for all, a q alone, a list of one colour: as asked
    v.show_ghosts(sols.q[0], name="one", color="orange")
    v.show_ghosts([sols.q[1]], name="result", color=[(0.0, 0.5, 1.0)])
    objects, transforms = scene_commands(v.static_html())
    assert {p.split("/")[3] for p in objects if p.startswith("/meshcat/one/")} == {"0"}
    assert {o["materials"][0]["color"] for p, o in objects.items() if p.startswith("/meshcat/one/")} == {0xF08A24}
    assert {o["materials"][0]["color"] for p, o in objects.items() if p.startswith("/meshcat/result/")} == {0x0080FF}
    for name, placement in fk_placements(ur5, sols.q[1]).items():
        np.testing.assert_allclose(transforms[f"/meshcat/result/0/{name}"], placement, atol=1e-9)


def test_show_ghosts_of_a_robot_drawn_with_primitives(kinova):
    qs = np.array([Q0, kinova.neutral(), kinova.random_configuration(4)])
    v = Viewer(kinova, serve=False)
    v.show_ghosts(qs, color=["red", "green", "#0000ff"], opacity=0.6)
    objects, transforms = scene_commands(v.static_html())
    for i, q in enumerate(qs):
        placements = fk_placements(kinova, q)
        assert {p.split("/")[4] for p in objects if p.startswith(f"/meshcat/ghosts/{i}/")} == set(placements)
        for name, placement in placements.items():
            np.testing.assert_allclose(transforms[f"/meshcat/ghosts/{i}/{name}"], placement, atol=1e-9)
            assert objects[f"/meshcat/ghosts/{i}/{name}"]["materials"][0]["color"] == (0xE53935, 0x2E9E3E, 0x0000FF)[i]
    assert {objects[f"/meshcat/ghosts/0/{g.name}"]["geometries"][0]["type"] for g in kinova.visual_model.geometryObjects
            if g.parentJoint} == {"SphereGeometry", "CylinderGeometry"}  # the DH URDF's shapes, as they are


def test_show_ghosts_refuses_bad_input_with_kinik_errors(kinova):
    v = Viewer(kinova, serve=False)
    qs = np.array([Q0, kinova.neutral()])
    nan = qs.copy()
    nan[1, 2] = np.nan
    empty = kinik.Solutions(q=np.zeros((0, kinova.nq)), errors=np.zeros(0))
    for call, message in [
        (lambda: v.show_ghosts(np.zeros((3, 5))), r"nq = 6\) or a kinik\.Solutions .*got shape \(3, 5\)"),
        (lambda: v.show_ghosts(np.zeros(7)), "nq = 6"),
        (lambda: v.show_ghosts(nan), r"qs\[1\] has NaN"),
        (lambda: v.show_ghosts(empty), "no configuration to draw"),
        (lambda: v.show_ghosts([]), "no configuration to draw"),
        (lambda: v.show_ghosts("ur5"), r"\(k, 6\) array"),
        (lambda: v.show_ghosts(np.ones((2, 6), dtype=bool)), r"\(k, 6\) array"),
        (lambda: v.show_ghosts(qs, color="greenish"), "colour"),
        (lambda: v.show_ghosts(qs, color=["red", "blue", "green"]), "one per configuration"),
        (lambda: v.show_ghosts(qs, opacity=1.5), "opacity"),
        (lambda: v.show_ghosts(qs, opacity=True), "opacity"),
        (lambda: v.show_ghosts(qs, highlight=2), "highlight"),
        (lambda: v.show_ghosts(qs, highlight=True), "highlight"),
        (lambda: v.show_ghosts(qs, name="robot"), "name"),
        (lambda: v.show_ghosts(qs, name="a/b"), "name"),
    ]:
        with pytest.raises(kinik.InvalidInputError, match=message):
            call()
    assert v._scene == {} and v._extents == {}  # nothing was drawn
    v.close()
    with pytest.raises(ViewerError, match="closed"):
        v.show_ghosts(qs)


def test_delete_removes_the_ghosts_and_showing_them_again_replaces_them(viewer, kinova):
    def ghosts() -> set[str]:  # what the server holds
        return {p for p in scene_commands(viewer._vis.static_html())[0] if p.startswith("/meshcat/ghosts/")}

    qs = np.array([kinova.random_configuration(seed) for seed in range(3)])
    viewer.show_ghosts(qs)
    assert {p.split("/")[3] for p in ghosts()} == {"0", "1", "2"}
    viewer.show_ghosts(qs[:1])  # the same name: the three replaced by one
    assert {p.split("/")[3] for p in ghosts()} == {"0"}
    viewer.show_target([0.1, 0.2, 0.3])
    viewer.delete("ghosts")
    assert not ghosts() and not [p for p in viewer._scene if p.startswith("ghosts")] and "ghosts" not in viewer._extents
    assert "markers/target/sphere" in viewer._scene  # the rest stays
    with pytest.raises(KeyError):
        viewer.delete("ghosts")  # gone already
    fresh = Viewer(kinova, serve=False)
    with pytest.raises(kinik.UnknownNameError, match="valid scene nodes: none; nothing is drawn yet"):
        fresh.delete("ghosts")


# ---------------------------------------------------------------------------- HTML export

ALLOWED_URLS = {"http://www.w3.org/1999/xhtml", "ws://${location.host}"}  # an XML namespace; a template never used offline


def test_save_html_holds_the_animation_and_no_external_urls(viewer, kinova, tmp_path):
    q_path = straight_path(kinova, 50)
    viewer.show_target(kinova.position(q_path[-1]), name="goal")
    viewer.show_path(viewer.ee_points(q_path), color="blue", name="travelled")
    viewer.play(q_path, dt=0)
    # a stranger's object on the live server: it must not leak into the export (a fresh server)
    import meshcat

    with contextlib.redirect_stdout(io.StringIO()):
        stranger = meshcat.Visualizer(zmq_url=viewer.zmq_url)
    stranger["stranger"].set_object(meshcat.geometry.Box([0.1, 0.1, 0.1]))
    stranger.window.zmq_socket.close(linger=0)
    assert "/meshcat/stranger" in {c.get("path") for c in html_commands(viewer._vis.static_html())}

    start = time.perf_counter()
    out = viewer.save_html(tmp_path / "run.html", dt=0.04)
    took = time.perf_counter() - start
    html = out.read_text()
    print(f"kinova export: {out.stat().st_size / 1e6:.2f} MB in {took:.2f} s")
    commands = html_commands(html)
    paths = {c.get("path") for c in commands}
    assert "/meshcat/stranger" not in paths
    assert {"/meshcat/markers/goal/sphere", "/meshcat/paths/travelled/line"} <= paths
    # the animation: one clip per geometry, 50 key frames at 25 fps, ending where Pinocchio says
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    expected = geometry_placements(kinova, viewer._visual_model, q_path[-1])
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    assert set(clips) == set(expected)
    for path, clip in clips.items():
        assert clip["fps"] == pytest.approx(25.0)
        position = next(t for t in clip["tracks"] if t["name"] == ".position")
        assert [k["time"] for k in position["keys"]] == list(range(50))
        np.testing.assert_allclose(position["keys"][-1]["value"], expected[path], atol=1e-6)
    # self-contained: meshcat's JavaScript inline, no URL to fetch
    assert "new MeshCat.Viewer" in html and not re.search(r"<script[^>]*\ssrc\s*=", html)
    urls = set(re.findall(r"(?:https?|wss?|ftp)://[^\s\"'`<>)]*", html))
    assert urls <= ALLOWED_URLS, urls - ALLOWED_URLS
    assert not re.search(r"""(?:src|href)\s*=\s*["'](?!data:|#)""", html)


def test_save_html_defaults(kinova, tmp_path):
    v = Viewer(kinova, serve=False)  # no server at all
    assert v.url is None and v.server_pid is None and not meshcat_servers()
    v.show(Q0)
    still = html_commands(v.save_html(tmp_path / "still.html").read_text())
    assert not [c for c in still if c["type"] == "set_animation"]  # nothing played: the current pose, still
    v.play(straight_path(kinova, 7), dt=0.1)
    (anim,) = [c for c in html_commands(v.save_html(tmp_path / "last.html").read_text()) if c["type"] == "set_animation"]
    assert anim["animations"][0]["clip"]["fps"] == pytest.approx(10.0)  # the last played path, at its dt
    assert len(anim["animations"][0]["clip"]["tracks"][0]["keys"]) == 7
    assert anim["options"]["repetitions"] == 1
    (anim,) = [c for c in html_commands(v.save_html(tmp_path / "loop.html", loop=True).read_text())
               if c["type"] == "set_animation"]
    assert anim["options"]["repetitions"] == float("inf")


@pytest.mark.parametrize("where, message", [
    ("/nonexistent/x.html", "does not exist"),
    ("{tmp}", "is a folder"),
    ("{tmp}/file.txt/x.html", "is not a folder"),
    ("/proc/x.html", "(No such file|denied|Read-only)"),  # the folder exists, the file cannot be made
])
def test_save_html_checks_the_file_name_before_building_the_scene(kinova, tmp_path, monkeypatch, where, message):
    """issue 15, item 12: save_html raised a plain FileNotFoundError after building the whole scene."""
    (tmp_path / "file.txt").write_text("a file, not a folder")
    v = Viewer(kinova, serve=False)
    v.show_target([0.1, 0.2, 0.3])

    def no_server(*args, **kwargs):
        raise AssertionError("a meshcat server was started before the file name was checked")

    monkeypatch.setattr(kinik.viewer, "_Server", no_server)
    with pytest.raises(kinik.InvalidInputError, match=f"^cannot write filename '.*': .*{message}"):
        v.save_html(where.format(tmp=tmp_path))
    with pytest.raises(kinik.InvalidInputError, match="filename"):
        v.save_html(None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]  # the checks leave nothing behind


@pytest.mark.parametrize("where, message", [
    ("{tmp}/" + "x" * 300 + ".html", "File name too long"),
    ("{tmp}/missing/x.html", "the folder '.*/missing' does not exist"),
    ("{tmp}/" + "d" * 300 + "/x.html", "File name too long"),
])
def test_save_html_turns_the_os_refusal_of_a_file_name_into_a_kinik_error(kinova, tmp_path, where, message):
    """A name the OS refuses (longer than 255 bytes, here) raised a raw OSError from a check."""
    v = Viewer(kinova, serve=False)
    path = where.format(tmp=tmp_path)
    with pytest.raises(kinik.InvalidInputError, match=f"^cannot write filename '{re.escape(path)}': {message}"):
        v.save_html(path)
    assert list(tmp_path.iterdir()) == []


def test_three_viewers_made_in_three_threads_leave_sys_stdout_alone(kinova):
    """Each Viewer says its URL once, on sys.stdout as it is; none swaps sys.stdout (redirect_stdout did,
    process-wide: other threads' output went missing, and two at once could leave it swapped)."""
    import threading

    class Recorder(io.StringIO):
        pass

    recorder, saved = Recorder(), sys.stdout
    swapped: set[str] = set()
    done = threading.Event()
    viewers, errors = [], []
    start = threading.Barrier(3)

    def watch():
        while not done.is_set():
            if sys.stdout is not recorder:
                swapped.add(type(sys.stdout).__name__)
            time.sleep(0)

    def make():
        start.wait()
        try:
            viewers.append(Viewer(kinova))
        except BaseException as err:  # (reported below)
            errors.append(err)

    sys.stdout = recorder
    try:
        watcher = threading.Thread(target=watch)
        watcher.start()
        threads = [threading.Thread(target=make) for _ in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        done.set()
        watcher.join()
        still = sys.stdout
        urls = {v.url for v in viewers}
    finally:
        done.set()
        sys.stdout = saved
        for v in viewers:
            v.close()
    assert not errors and len(viewers) == 3
    assert still is recorder and not swapped
    said = recorder.getvalue()
    assert said.count("kinik viewer: open http://127.0.0.1:") == 3 and "You can open the visualizer" not in said
    assert len(urls) == 3


@pytest.mark.parametrize("args", [["ur5"], ["kinova_j2n6s300", "--paper"]])
def test_kinik_view_with_an_unwritable_html_is_one_line_and_exit_2(args):
    """issue 15, item 12: `kinik view ... --html /nonexistent/x.html` printed a traceback, exit 1 (after
    loading, solving and building the scene)."""
    done = subprocess.run([sys.executable, "-m", "kinik.cli", "view", *args, "--html", "/nonexistent/x.html"],
                          capture_output=True, text=True, timeout=900, cwd=ROOT, check=False)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "kinik view: cannot write --html '/nonexistent/x.html': the folder '/nonexistent' does not exist"]
    assert done.stdout == ""  # nothing was solved or built


def test_static_html_is_what_save_html_writes(kinova, tmp_path):
    v = Viewer(kinova, serve=False)
    v.show_target([-0.2, 0.6, 0.4])
    v.play(straight_path(kinova, 5), dt=0.1)
    text = v.static_html()
    written = v.save_html(tmp_path / "scene.html").read_text()

    def summary(html: str) -> list:  # the commands, less the uuids meshcat draws anew for each build
        return sorted((c["type"], c.get("path", ""), c.get("property", "")) for c in html_commands(html))

    assert isinstance(text, str) and "new MeshCat.Viewer" in text
    assert summary(text) == summary(written) and len(summary(text)) > 20
    with pytest.raises(kinik.InvalidInputError, match="dt"):
        v.static_html(dt="fast")
    with pytest.raises(kinik.InvalidInputError, match="loop"):
        v.static_html(loop="yes")


def test_jupyter_shows_the_live_page_or_the_self_contained_scene(viewer, kinova):
    live = viewer._repr_html_()
    assert f'<iframe src="{viewer.url}"' in live and viewer.url.startswith("http://127.0.0.1:")
    offline = Viewer(kinova, serve=False)
    snapshot = viewer.snapshot(height=300)._repr_html_()
    for html in (offline._repr_html_(), snapshot):
        srcdoc = re.search(r'<iframe srcdoc="([^"]*)"', html)
        assert srcdoc, html[:200]
        page = __import__("html").unescape(srcdoc.group(1))
        assert "new MeshCat.Viewer" in page and html_commands(page)  # the whole scene, inline
    assert 'height: 300px' in snapshot
    with pytest.raises(kinik.InvalidInputError, match="height"):
        viewer.snapshot(height="big")
    offline.close()
    assert "closed" in offline._repr_html_()


# ---------------------------------------------------------------------------- the camera


def camera_of(html: str) -> tuple[np.ndarray, np.ndarray]:
    """(position, look-at point) (world, m) of the camera a static page sets: the last shift of
    "/meshcat" is -look-at, the camera's position property is position - look-at in three.js's y-up frame."""
    commands = html_commands(html)
    shift = [c for c in commands if c["type"] == "set_transform" and c["path"] == "/meshcat"][-1]
    look_at = -np.array(shift["matrix"]).reshape(4, 4, order="F")[:3, 3]
    x, y, z = [c for c in commands if c["type"] == "set_property" and c["path"].startswith("/Cameras/default")
               and c["property"] == "position"][-1]["value"]
    return look_at + np.array([x, -z, y]), look_at  # three.js local (x, y, z) is world (x, -z, y)


def image_of(points: np.ndarray, camera: tuple[np.ndarray, np.ndarray], aspect: float = 1.5) -> np.ndarray:
    """Where points land in a 75 deg (vertical) pinhole view from `camera`: (k, 2) in [-1, 1] across
    the width and the height (|x|, |y| <= 1: in view)."""
    position, look_at = camera
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = np.asarray(points) - position
    depth = rel @ forward
    assert np.all(depth > 0), "a point behind the camera"
    t = np.tan(np.radians(75.0) / 2)
    return np.c_[(rel @ right) / depth / (t * aspect), (rel @ up) / depth / t]


def test_default_camera_frames_the_robot_markers_and_paths(kinova):
    """Every framed point is in view, and the framing is tight (something reaches near an edge);
    a marker far away is framed too; an explicit set_camera stays where it was put."""
    v = Viewer(kinova, serve=False)
    q_path = straight_path(kinova, 10)
    v.play(q_path, dt=0.05)
    v.show_path(v.ee_points(q_path), name="travelled")
    for far in ([-0.2, 0.6, 0.4], [2.0, 1.0, 1.5]):
        v.show_target(far, name="goal")
        look = camera_of(v.static_html())
        data = kinova.model.createData()
        robot = []
        for q in q_path:
            pin.forwardKinematics(kinova.model, data, q)
            robot += [data.oMi[j].translation.copy() for j in range(kinova.model.njoints)]
        xy = image_of(np.vstack([robot, v.ee_points(q_path), [far]]), look)
        print("reach of the framed points across the view (1: its edge):", np.abs(xy).max(axis=0))
        assert np.abs(xy).max() <= 1.0, np.abs(xy).max(axis=0)  # all in view (a 3:2 window) ...
        assert np.abs(xy).max() > 0.6, np.abs(xy).max(axis=0)  # ... and filling it
        assert np.abs(image_of([far], look)).max() <= 1.0
    v.set_camera((3.0, -2.0, 1.5), (0.0, 0.0, 0.5))
    v.show_target([5.0, 5.0, 5.0], name="far away")
    np.testing.assert_allclose(np.concatenate(camera_of(v.static_html())), [3.0, -2.0, 1.5, 0.0, 0.0, 0.5], atol=1e-9)
    v.set_camera()  # back to framing what is drawn
    assert np.abs(image_of([[5.0, 5.0, 5.0]], camera_of(v.static_html()))).max() <= 1.0
    with pytest.raises(kinik.InvalidInputError, match="view_from"):
        v.set_camera(view_from=(0, 0, 0))


# ---------------------------------------------------------------------------- a real browser


def screenshot(html: Path, png: Path, size: tuple[int, int] = (1024, 768)) -> np.ndarray:
    """Headless Chromium's screenshot of a file:// page (WebGL through SwiftShader: --enable-unsafe-swiftshader
    with --disable-gpu, as --use-gl=swiftshader gives a blank page; offline: every host
    name unresolvable, a dead proxy), as an (h, w, 3) array."""
    for attempt in range(3):  # headless Chromium now and then never finishes a --screenshot (seen here, a page it
        try:                  # renders in 10 s on other runs): a fresh browser, up to three times
            with tempfile.TemporaryDirectory() as profile:
                subprocess.run(
                    [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                     "--disable-quic", "--no-first-run", "--disable-background-networking",
                     "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
                     f"--window-size={size[0]},{size[1]}", "--virtual-time-budget=10000",
                     "--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=127.0.0.1:9",
                     f"--screenshot={png}", html.resolve().as_uri()],
                    capture_output=True, timeout=90, check=True,
                )
            break
        except subprocess.TimeoutExpired:
            if attempt == 2:
                raise
    from PIL import Image

    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def screenshots(*shots: tuple) -> list[np.ndarray]:
    """screenshot(*shot) of each (html, png[, size]) shot, in browsers running at once: a headless Chromium
    spends most of a screenshot waiting, not computing."""
    with ThreadPoolExecutor(len(shots)) as pool:
        return list(pool.map(lambda shot: screenshot(*shot), shots))


def drawn_pixels(image: np.ndarray) -> int:
    """Pixels that differ from the background: meshcat's background is a vertical gradient,
    so each row's background is its left-most pixel (the top rows hold meshcat's menu)."""
    diff = np.abs(image - image[:, :1, :]).max(axis=2)
    return int((diff[30:] > 20).sum())


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium chromium-driver)")
def test_chromium_renders_the_exported_html(kinova, panda, tmp_path):
    shots = {}
    for robot in (kinova, panda):
        v = Viewer(robot, serve=False)
        v.show_grid(False)  # a plain gradient background, so that what differs from it is the robot
        v.play(straight_path(robot, 20), dt=0.05)
        shots[robot.name] = (v.save_html(tmp_path / f"{robot.name}.html"), tmp_path / f"{robot.name}.png")
    # the control: the same page with the robot's geometry hidden is background only
    blank = Viewer(kinova, serve=False)
    blank.show_grid(False)
    blank._put_property("/meshcat/robot", "visible", False)
    shots["blank"] = (blank.save_html(tmp_path / "blank.html"), tmp_path / "blank.png")
    counts = dict(zip(shots, map(drawn_pixels, screenshots(*shots.values()))))
    print("pixels that differ from the background:", counts)
    assert counts["blank"] < 100, counts  # measured: 0
    assert counts["kinova_j2n6s300"] > 2000 and counts["panda"] > 15000, counts  # measured: ~3800 and ~34800


def red_pixels(image: np.ndarray) -> int:
    """Pixels of the target marker's red (0xE53935, lit): strongly red, little green or blue."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(((r > 150) & (g < 100) & (b < 100) & (r - np.maximum(g, b) > 90)).sum())


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium chromium-driver)")
def test_chromium_shows_the_paper_scene_framed(kinova, tmp_path):
    """issue 16: the papers' arm along its Gauss-Newton path, exported and rendered at 1200 x 800,
    fills most of the frame and its target is there to see (before: a sixth of the height, the
    marker not to be made out)."""
    from kinik import paper
    from kinik.viewer import paper_scene

    runs = paper.run(plane=False, methods=["gauss-newton"])
    v = Viewer(kinova, serve=False)
    q_path = paper_scene(v, runs, paper.Q0, paper.TARGET)
    v.show_grid(False)  # a plain gradient background
    html = v.save_html(tmp_path / "paper.html", q_path=q_path, dt=0.005)  # a short animation: few renders
    blank = Viewer(kinova, serve=False)  # the control, below: the arm alone has no such red
    blank.show_grid(False)
    blank.show(paper.Q0)
    image, control = screenshots((html, tmp_path / "paper.png", (1200, 800)),
                                 (blank.save_html(tmp_path / "arm.html"), tmp_path / "arm.png", (1200, 800)))
    drawn = np.abs(image - image[:, :1, :]).max(axis=2)[30:] > 20  # below meshcat's menu bar
    rows, cols = np.nonzero(drawn)
    share = drawn.mean()
    height = (rows.max() - rows.min()) / drawn.shape[0]
    width = (cols.max() - cols.min()) / drawn.shape[1]
    red = red_pixels(image)
    print(f"drawn: {share:.1%} of the frame, {height:.0%} of its height, {width:.0%} of its width; red: {red} px")
    # measured: 5.6 %, 68 %, 53 %, 2462 red pixels; before (issue 16): 1.4 %, 47 %, 24 %, 29
    assert share > 0.04 and height > 0.6 and width > 0.45, (share, height, width)
    assert red > 1000, red  # the target sphere (r = 4 cm) ...
    assert red_pixels(control) < 50  # ... and the control: the arm alone has no such red


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium chromium-driver)")
def test_chromium_renders_the_ghosts(ur5, tmp_path):
    """A ghost's mesh (coal's triangles, lit per face) and its opacity reach the rendered page."""
    green = 0x00FF00

    def page(opacity: float) -> tuple:
        """The ghost alone on meshcat's blue gradient: the screenshot's (html, png, size)."""
        v = Viewer(ur5, serve=False)
        v.show_grid(False)
        v._put_property("/meshcat/robot", "visible", False)
        v.show_ghosts(ur5.random_configuration(3), color=green, opacity=opacity)
        return v.save_html(tmp_path / f"ghost{opacity}.html"), tmp_path / f"ghost{opacity}.png", (600, 400)

    def drawn(image: np.ndarray) -> tuple[int, np.ndarray]:
        """The pixels that differ from the background, and their mean colour (RGB, 0-255)."""
        image = image[30:]  # (below meshcat's menu bar)
        mask = np.abs(image - image[:, :1, :]).max(axis=2) > 20
        return int(mask.sum()), image[mask].mean(axis=0)

    (opaque, solid), (ghost, tint) = map(drawn, screenshots(page(1.0), page(0.35)))
    print(f"opaque: {opaque} px, mean RGB {solid.round()}; a ghost: {ghost} px, mean RGB {tint.round()}")
    assert opaque > 3000 and solid[1] > 150 and solid[2] < 60, (opaque, solid)  # the arm drawn, green ...
    assert ghost > opaque / 2 and tint[2] > solid[2] + 30, (ghost, tint)  # ... and, translucent, the blue through it


CHROMEDRIVER = shutil.which("chromedriver")


@pytest.mark.skipif(CHROMIUM is None or CHROMEDRIVER is None,
                    reason="Chromium or chromedriver is not installed (Debian: apt-get install chromium chromium-driver)")
def test_chromium_follows_the_live_viewer(kinova):
    """The live page over http://127.0.0.1: a browser (selenium) gets the robot and then each show()."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed: pip install selenium")
    from selenium.webdriver.chrome.service import Service

    node = 'viewer.scene_tree.find(["meshcat", "robot", "visuals", "end_effector_0"])'
    with Viewer(kinova, verbose=False) as v, tempfile.TemporaryDirectory() as profile:
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic",
                     "--no-first-run", "--disable-background-networking", "--disable-component-update",
                     "--disable-sync", f"--user-data-dir={profile}", "--window-size=800,600"):
            options.add_argument(flag)
        driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
        try:
            driver.get(v.url)

            def tool_position(expected: np.ndarray, timeout: float = 15.0) -> list:
                deadline = time.monotonic() + timeout
                while True:
                    got = driver.execute_script(f"let n = {node}; return n.children['<object>'] && "
                                                f"n.children['<object>'].object.type == 'Mesh' ? n.object.position.toArray() : null")
                    if (got is not None and np.allclose(got, expected, atol=1e-5)) or time.monotonic() > deadline:
                        return got
                    time.sleep(0.05)

            expected = geometry_placements(kinova, v._visual_model, v.q)["/meshcat/robot/visuals/end_effector_0"]
            np.testing.assert_allclose(tool_position(expected), expected, atol=1e-5)
            v.show(Q0)  # a live update reaches the page
            expected = geometry_placements(kinova, v._visual_model, Q0)["/meshcat/robot/visuals/end_effector_0"]
            np.testing.assert_allclose(tool_position(expected), expected, atol=1e-5)
        finally:
            driver.quit()


# ---------------------------------------------------------------------------- kinik view


def test_view_command_writes_html(tmp_path, capsys):
    out = tmp_path / "ur5.html"
    assert view_command("ur5", html=str(out)) == 0
    assert out.stat().st_size > 1_000_000  # the UR5's meshes
    assert "wrote" in capsys.readouterr().out
    assert view_command("ur5", broken={"elbow_joint": 0.5}, html=str(tmp_path / "locked.html")) == 0


@pytest.mark.parametrize("kwargs, message", [
    ({"robot": "no_such_robot"}, "unknown robot"),
    ({"robot": "panda", "paper": True}, "kinova_j2n6s300"),
    ({"robot": "kinova_j2n6s300", "plane": True}, "--paper"),
    ({"robot": "kinova_j2n6s300", "broken": {"joint_9": 0.1}}, "joint_9"),
])
def test_view_command_errors(kwargs, message, capsys, tmp_path):
    assert view_command(html=str(tmp_path / "x.html"), **kwargs) == 2
    assert message in capsys.readouterr().err


CELL_URDF = """<robot name="cell">
  <link name="world"/>
  <link name="table">
    <collision><origin xyz="0 0.064 1.18"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
    <collision><origin xyz="1 1 0.2"/><geometry><sphere radius="0.1"/></geometry></collision>
  </link>
  <joint name="fix" type="fixed"><parent link="world"/><child link="table"/></joint>
</robot>"""  # a box around the Kinova's tool at its neutral configuration, a sphere far from it


def test_view_command_draws_a_scene_and_the_links_touching_it(tmp_path, capsys):
    """`kinik view kinova_j2n6s300 --scene cell.urdf --html FILE`."""
    cell = tmp_path / "cell.urdf"
    cell.write_text(CELL_URDF)
    out = tmp_path / "cell.html"
    assert view_command("kinova_j2n6s300", scene=str(cell), html=str(out)) == 0
    robot, scene = kinik.load("kinova_j2n6s300"), kinik.Scene.from_urdf(cell)
    pairs = list(dict.fromkeys(robot.collisions(robot.neutral(), scene, self_collision=False)))
    assert {b for _, b in pairs} == {"table_0"}  # the box, not the sphere
    printed = capsys.readouterr().out
    assert f"2 obstacles; in collision (red): {', '.join(f'{a}-{b}' for a, b in pairs)}" in printed
    objects, _ = scene_commands(out.read_text())
    assert {"/meshcat/scene/table_0/box", "/meshcat/scene/table_1/sphere"} <= set(objects)
    model = robot.model
    red = {g.name for g in robot.visual_model.geometryObjects if model.frames[g.parentFrame].name in {a for a, _ in pairs}}
    assert {name for name, c in link_colours(objects).items() if c == RED} == red != set()
    assert view_command("kinova_j2n6s300", html=str(tmp_path / "plain.html")) == 0  # without --scene: no red
    assert RED not in link_colours(scene_commands((tmp_path / "plain.html").read_text())[0]).values()


def test_view_command_serves_until_ctrl_c(interruptible):
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from kinik.cli import view_command; sys.exit(view_command('kinova_j2n6s300'))"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, **interruptible)
    try:
        m = re.search(r"open (\S+) in a browser \(server pid (\d+)\)", proc.stdout.readline())
        assert m, proc.stderr.read() if proc.poll() is not None else "no URL printed"
        with urllib.request.urlopen(m.group(1), timeout=10) as page:
            assert page.status == 200
        assert "Ctrl-C to stop" in proc.stdout.readline()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        assert wait_gone(int(m.group(2)))
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # (its group: the server too)
            proc.wait()


# ---------------------------------------------------------------------------- the paper's experiment


@pytest.mark.parametrize("plane, broken", [(False, None), (True, None), (False, {"joint_3": 1.3})])
def test_paper_playback(tmp_path, plane, broken, capsys):
    """`kinik view kinova_j2n6s300 --paper [--plane] [--broken joint_3=1.3] --html FILE`."""
    from kinik import paper

    out = tmp_path / "paper.html"
    assert view_command("kinova_j2n6s300", paper=True, plane=plane, broken=broken, html=str(out)) == 0
    printed = capsys.readouterr().out
    commands = html_commands(out.read_text())
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {"/meshcat/markers/target/sphere", "/meshcat/paths/straight/line"} <= objects
    for method in paper.METHODS:  # each method's travelled path, a dot per iterate
        assert {f"/meshcat/paths/{method}/line", f"/meshcat/paths/{method}/dots"} <= objects
        assert method in printed
    assert ("/meshcat/markers/plane" in objects) == plane
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    assert len(anim["animations"]) == 14  # every geometry, of the locked robot too (its reduced model keeps them)
    frames = len(anim["animations"][0]["clip"]["tracks"][0]["keys"])
    runs = paper.run(plane=plane, broken=broken)
    assert frames == 1 + sum(10 * (len(r.result.path) - 1) + 20 for r in runs) + 10 * (len(runs) - 1)
    (line,) = [c for c in commands if c["type"] == "set_object" and c["path"] == "/meshcat/paths/straight/line"]
    assert line["object"]["object"]["type"] == "Mesh"  # a tube, not a 1-pixel line
    assert line["object"]["materials"][0]["color"] == 0x2E9E3E  # green
    # the last frame: the end effector where the last method's last iterate puts it
    robot = kinik.load("kinova_j2n6s300")
    tool = next(a for a in anim["animations"] if a["path"].endswith("/end_effector_0"))
    last = tool["clip"]["tracks"][0]["keys"][-1]["value"]
    np.testing.assert_allclose(last, robot.position(runs[-1].result.path[-1]), atol=1e-6)


def example_main(script: str):
    """The example's main(argv) (run as its `if __name__ == "__main__"` block runs it, in this process: the
    examples are run as scripts, in a process of their own, by test_example_serves_then_stops)."""
    return runpy.run_path(str(EXAMPLES / script))["main"]


def test_paper_example_runs(tmp_path, capsys):
    out = tmp_path / "paper.html"
    assert example_main("view_paper.py")(["--plane", "--html", str(out)]) == 0
    assert out.stat().st_size > 100_000 and "gauss-newton" in capsys.readouterr().out


# ---------------------------------------------------------------------------- the other examples


@pytest.mark.parametrize("script, args", [
    ("view_robot.py", ["ur5"]),
    ("view_robot.py", ["kinova_j2n6s300"]),
    ("view_broken_arm.py", []),
])
def test_examples_write_html(script, args, tmp_path):
    out = tmp_path / "out.html"
    assert example_main(script)([*args, "--html", str(out)]) == 0
    assert [c for c in html_commands(out.read_text()) if c["type"] == "set_animation"]


def test_example_serves_then_stops():
    done = subprocess.run([sys.executable, str(EXAMPLES / "view_robot.py"), "kinova_j2n6s300", "--seconds", "0.5"],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    m = re.search(r"server pid (\d+)", done.stdout)
    assert m and not running(int(m.group(1)))


def test_play_with_a_scene_paints_each_configuration_s_collisions(viewer, kinova):
    v = viewer
    crate = kinik.Scene([kinik.Box((0.1, 0.1, 0.1), pose=kinova.fk(Q0), name="crate")])  # around the tool at Q0
    far = next(q for q in (kinova.random_configuration(s) for s in range(100))
               if not kinova.in_collision(q, crate, self_collision=False))
    touching = {link for link, _ in kinova.collisions(Q0, crate, self_collision=False)}
    own = {g.name: own_colour(g) for g in v._visual_model.geometryObjects}
    v.play(np.array([far, Q0]), dt=0.0, scene=crate)  # ends in collision: its links red
    assert sorted(v.collisions) == sorted({(link, "crate") for link in touching})
    red = geometries_of(v, touching)
    assert link_colours(scene_commands(v._vis.static_html())[0]) == {n: RED if n in red else c for n, c in own.items()}
    v.play(np.array([Q0, far]), dt=0.0, scene=crate)  # ends clear: its own colours
    assert v.collisions == [] and link_colours(scene_commands(v._vis.static_html())[0]) == own
