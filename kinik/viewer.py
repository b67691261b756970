"""Watch a robot, its targets and its paths in the browser (meshcat), live or as one HTML file.

    from kinik.viewer import Viewer
    with Viewer(robot) as viewer:             # a meshcat server on 127.0.0.1; prints its URL
        viewer.show(q)
        viewer.show_target(target)            # a sphere for a position, a triad for a pose
        viewer.show_path(points, color="green")
        viewer.show_scene(scene)              # the obstacles of a kinik.Scene, translucent
        viewer.show(q, scene=scene)           # the links that touch an obstacle in red
        viewer.show_ghosts(kinik.solve_all(robot, T))   # every branch of a pose, translucent copies of the arm
        viewer.play(q_path, dt=0.05)          # iterates of a solver, or a trajectory
        viewer.save_html("run.html")          # plays the last played path, offline
        html = viewer.static_html()           # the same page, as a string

In Jupyter, a Viewer as a cell's last expression shows inline (an iframe on its page);
`viewer.snapshot()` shows the self-contained page instead, which needs no server.
The default camera frames the robot, its markers and its paths (`frame_camera`).

Needs the optional extra: ``pip install 'kinik[viewer]'`` (meshcat). The robot is
drawn by `pinocchio.visualize.MeshcatVisualizer` from its visual geometry
(example-robot-data meshes, the primitives of a DH-generated URDF, or a stick
figure when a URDF has no visuals). A locked robot (`Robot.lock`) is shown as it
is: its reduced model with the locked joints fixed.

Hygiene:

* the server is kinik's own subprocess, bound to 127.0.0.1 only (meshcat's own
  spawned server listens on every interface);
* a taken port moves to the next free one (port=None) or fails with a clear
  message (an explicit port);
* the process ends with the viewer: `close()`, the context manager, atexit,
  Ctrl-C during `play`, and a watchdog in the server that exits when its parent
  process is gone (even after a SIGKILL);
* every `save_html` uses a fresh server, so no earlier scene leaks into the file;
* a server that has ended is a ViewerError at once (`_WatchedSocket`), not after the
  reply timeout; bad arguments are InvalidInputErrors before any server starts, and
  `save_html` checks its file name before it builds anything.

Units: positions in metres, durations in seconds, angles in radians.
"""

from __future__ import annotations

import atexit
import collections
import contextlib
import os
import queue
import subprocess
import sys
import threading
import time
from html import escape as html_escape
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import pinocchio as pin

from ._compat import keyword_only
from .checks import check_margin
from .errors import InvalidInputError, KinikError, UnknownNameError, known_options
from .robot import Robot
from .scene import Scene

if TYPE_CHECKING:  # (the viewer draws a map; the map knows no viewer)
    from .reachmap import ReachabilityMap

__all__ = ["Viewer", "ViewerError", "frame_camera", "paper_scene", "save_reachability_html", "COLORS", "HOST"]

#: the only interface the server listens on
HOST = "127.0.0.1"

#: colour names accepted wherever a colour is asked for (else 0xRRGGBB, "#rrggbb" or (r, g, b) in [0, 1])
COLORS = {
    "red": 0xE53935, "green": 0x2E9E3E, "blue": 0x1E63D6, "lightblue": 0x64A8F0, "navy": 0x0D2F7A,
    "orange": 0xF08A24, "yellow": 0xF2C80F, "purple": 0x8E44AD, "gray": 0x808080, "grey": 0x808080,
    "black": 0x000000, "white": 0xFFFFFF,
}

_INSTALL_HINT = "kinik's viewer needs meshcat: pip install 'kinik[viewer]' (or pip install meshcat)"

#: seconds to wait for the server to start, and for it to answer one command
_START_TIMEOUT = 20.0
_REPLY_TIMEOUT_MS = 60_000
#: seconds between two looks at kinik's own server process while a reply is awaited
_ALIVE_POLL = 0.1

#: meshcat's camera (a three.js PerspectiveCamera): 75 deg vertical field of view
_FOV_Y = np.radians(75.0)
#: the width / height the default camera frames for: 3:2 (a 16:9 window shows more at the sides,
#: a 4:3 one reaches into the margin: 0.9 x 1.5 / (4/3) = 1.01 of its half-width)
_FRAME_ASPECT = 1.5
#: the share of the view's half-height (and half-width) the framed scene may fill
_FILL = 0.9
#: the default view direction, from the scene's centre towards the camera (world, z up): three-quarter, from -y
_VIEW_FROM = np.array([1.1, -0.9, 0.5])
#: at most this many configurations of a played path are used to frame the camera
_FRAME_SAMPLES = 40

#: the colour of a link in collision (`show(q, scene=...)`)
_COLLISION_COLOR = COLORS["red"]
#: a HalfSpace is drawn as a slab this wide (m, square, centred under the base) and this thick (m)
_HALFSPACE_SIZE, _HALFSPACE_THICKNESS = 4.0, 0.01
#: top-level scene paths the viewer draws in itself (a scene of obstacles cannot be named so)
_RESERVED = ("robot", "markers", "paths")
#: the ghosts' colours, one per configuration in turn (matplotlib's tab10 without its red and grey: red marks
#: collisions and targets, grey is the colour of many robots' own meshes)
_GHOST_COLORS = (0x1F77B4, 0xFF7F0E, 0x2CA02C, 0x9467BD, 0x8C564B, 0xE377C2, 0x17BECF, 0xBCBD22)


class ViewerError(KinikError, RuntimeError):
    """The meshcat server could not start, is gone, or does not answer."""


def _meshcat():
    """Import meshcat and Pinocchio's meshcat visualizer (lazily: slow to import, and an optional extra)."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
        import meshcat.transformations
        from pinocchio.visualize import MeshcatVisualizer
    except ImportError as err:
        raise ImportError(f"{_INSTALL_HINT} ({err})") from err
    return meshcat, MeshcatVisualizer


# ---------------------------------------------------------------------------- the server process

#: run as `python -c _SERVER_CODE HOST PORT PARENT_PID`: meshcat's server, listening on HOST only
_SERVER_CODE = r"""
import os, sys
import tornado.ioloop
from meshcat.servers import zmqserver

host, port, parent = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])

class LocalBridge(zmqserver.ZMQWebSocketBridge):
    # meshcat binds zmq to `host` but its web server to every interface; bind both to `host`
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda p, **kw: listen(p, address=host, **kw)
        return app

try:
    bridge = LocalBridge(host=host, port=port or None)  # port 0: first free from 7000 (zmq: from 6000)
except OSError as err:
    print(f"error=cannot listen on {host}:{port}: {err.strerror or err}", flush=True)
    sys.exit(3)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
# the watchdog: end with the parent process, however it ended
tornado.ioloop.PeriodicCallback(lambda: os.getppid() != parent and os._exit(0), 500).start()
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


def _check_port(port: Any) -> int | None:
    """`port` as an int in 1..65535, or None; else InvalidInputError (True is not a port)."""
    if port is None:
        return None
    if isinstance(port, (bool, np.bool_)) or not isinstance(port, (int, np.integer)) or not 0 < port < 65536:
        raise InvalidInputError(f"port must be an int in 1..65535 or None (the first free one from 7000), got {port!r}")
    return int(port)


class _Server:
    """A meshcat server subprocess listening on 127.0.0.1: `zmq_url`, `web_url`, `pid`, `stop()`."""

    def __init__(self, port: int | None = None, timeout: float = _START_TIMEOUT):
        port = _check_port(port)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE, HOST, str(port or 0), str(os.getpid())],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            env=env, text=True, start_new_session=True,  # a Ctrl-C reaches us, and we end it (not the terminal)
        )
        self.pid = self.proc.pid
        self.log: collections.deque[str] = collections.deque(maxlen=50)  # its last lines, for error messages
        lines: queue.Queue[str | None] = queue.Queue()
        # one thread reads (and keeps draining) the server's output, so its pipe never fills up
        threading.Thread(target=self._drain, args=(lines,), daemon=True, name=f"meshcat-server-{self.pid}").start()
        atexit.register(self.stop)
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        try:
            while len(urls) < 2:
                try:
                    line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    raise ViewerError(f"the meshcat server did not start within {timeout:.0f} s{self._tail()}") from None
                if line is None:
                    raise ViewerError(f"the meshcat server exited (code {self.proc.wait()}){self._tail()}")
                key, _, value = line.partition("=")
                if key == "error":
                    raise ViewerError(f"{value}; pass port=None to use the first free port from 7000")
                if key in ("zmq_url", "web_url"):
                    urls[key] = value
        except BaseException:
            self.stop()
            raise
        self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]

    def _drain(self, lines: "queue.Queue[str | None]") -> None:
        for line in self.proc.stdout:
            self.log.append(line.rstrip())
            lines.put(line.strip())
        lines.put(None)

    def _tail(self) -> str:
        return (":\n  " + "\n  ".join(self.log)) if self.log else ""

    def alive(self) -> bool:
        return self.proc.poll() is None

    def ended(self) -> ViewerError:
        """The error to raise once the process is gone: its pid, exit code and last lines."""
        said = [line for line in self.log if not line.startswith(("zmq_url=", "web_url="))]
        tail = (":\n  " + "\n  ".join(said)) if said else ""
        return ViewerError(f"the meshcat server (pid {self.pid}) has ended (exit code {self.proc.poll()}){tail}; "
                           "make a new Viewer(robot)")

    def stop(self) -> None:
        """End the process (SIGTERM, then SIGKILL after 3 s) and wait for it. Idempotent."""
        atexit.unregister(self.stop)
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


class _WatchedSocket:
    """meshcat's REQ socket to kinik's own server, which gives up at once when that process is gone.

    meshcat sends a command and then blocks in recv() for the reply; a dead server
    never replies. This proxy checks the process before each send and, while it
    waits for a reply, every _ALIVE_POLL s: a dead server is a ViewerError within
    that time, not after the reply timeout. Everything else goes to the socket.
    """

    def __init__(self, sock, server: _Server, timeout_ms: int = _REPLY_TIMEOUT_MS):
        self._sock, self._server, self._timeout_ms = sock, server, timeout_ms

    def __getattr__(self, name: str):
        return getattr(self._sock, name)

    def _require_alive(self) -> None:
        if not self._server.alive():
            raise self._server.ended()

    def send(self, *args, **kwargs):
        self._require_alive()
        return self._sock.send(*args, **kwargs)

    def send_multipart(self, *args, **kwargs):
        self._require_alive()
        return self._sock.send_multipart(*args, **kwargs)

    def recv(self, *args, **kwargs):
        import zmq

        deadline = time.monotonic() + self._timeout_ms / 1000
        while not self._sock.poll(int(_ALIVE_POLL * 1000), zmq.POLLIN):
            self._require_alive()
            if time.monotonic() > deadline:
                raise zmq.Again()
        return self._sock.recv(*args, **kwargs)


def _quiet_window(zmq_url: str):
    """meshcat's ViewerWindow on the running server at `zmq_url`, made as its __init__ makes one but without
    its print() of the URL (the viewer says it once). Nothing process-wide is changed (redirecting sys.stdout
    would swallow, or misplace, what other threads print meanwhile)."""
    import zmq
    from meshcat.visualizer import ViewerWindow

    window = ViewerWindow.__new__(ViewerWindow)
    window.server_proc, window.zmq_url = None, zmq_url
    window.connect_zmq()
    first = window.zmq_socket
    first.setsockopt(zmq.RCVTIMEO, _REPLY_TIMEOUT_MS)  # (a server that does not answer raises, not hangs)
    first.setsockopt(zmq.LINGER, 0)
    try:
        window.web_url = window.request_web_url()
    finally:
        first.close()
    window.connect_zmq()  # (as meshcat does: after the URL request the server answers on a new connection)
    return window


def _writable(filename: Any, name: str = "filename") -> Path:
    """`filename` as a Path, checked before any work is done: a str or path-like, not a folder,
    in a folder that exists, and openable for writing. Raises InvalidInputError naming `name`."""
    if not isinstance(filename, (str, os.PathLike)) or not str(filename).strip():
        raise InvalidInputError(f"{name} must be a file name (str or path), got {filename!r}")
    out = Path(filename)
    try:  # (each step may meet the OS's own refusal: a name too long, a loop of links, no permission)
        if out.is_dir():
            raise InvalidInputError(f"cannot write {name} {str(out)!r}: it is a folder; name a file in it")
        folder = out.parent
        if not folder.is_dir():
            what = "is not a folder" if folder.exists() else "does not exist"
            raise InvalidInputError(f"cannot write {name} {str(out)!r}: the folder {str(folder)!r} {what}")
        existed = out.exists()
        with open(out, "ab"):  # opened to append: an existing file is left as it is until the real write
            pass
        if not existed:
            out.unlink()  # the check leaves nothing behind
    except OSError as err:
        raise InvalidInputError(f"cannot write {name} {str(out)!r}: {err.strerror or err}") from None
    return out


def _check_server(zmq_url: str, timeout: float = 3.0) -> None:
    """Raise ViewerError unless a meshcat server answers at `zmq_url` within `timeout` s
    (meshcat's own client would wait forever)."""
    import zmq

    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        sock.recv()
    except zmq.ZMQError as err:
        raise ViewerError(f"no meshcat server answers at {zmq_url!r} ({err}); "
                          "start one with meshcat-server, or leave zmq_url=None to let kinik start one") from None
    finally:
        sock.close()


# ---------------------------------------------------------------------------- helpers


def color_int(color: int | str | Sequence[float]) -> int:
    """A colour as meshcat's 0xRRGGBB int, from a name in COLORS, 0xRRGGBB, "#rrggbb" or (r, g, b) in [0, 1]."""
    if isinstance(color, (int, np.integer)) and not isinstance(color, bool) and 0 <= color <= 0xFFFFFF:
        return int(color)
    if isinstance(color, str):
        name = color.strip().lower()
        if name in COLORS:
            return COLORS[name]
        if name.startswith("#") and len(name) == 7:
            try:
                return int(name[1:], 16)
            except ValueError:
                pass
        raise InvalidInputError(f"unknown colour {color!r}; use one of {', '.join(COLORS)}, '#rrggbb' or (r, g, b)")
    try:
        rgb = np.asarray(color, dtype=float)
    except (TypeError, ValueError):
        rgb = np.array([])
    if rgb.shape not in ((3,), (4,)) or not np.all((rgb >= 0) & (rgb <= 1)):
        raise InvalidInputError(f"a colour is a name, 0xRRGGBB, '#rrggbb' or (r, g, b) in [0, 1]; got {color!r}")
    r, g, b = (int(round(255 * c)) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def _ghost_colors(color: Any, k: int) -> list[int]:
    """k colours (0xRRGGBB): the default palette in turn (None), one colour k times, or a list of k colours."""
    if color is None:
        return [_GHOST_COLORS[i % len(_GHOST_COLORS)] for i in range(k)]
    try:
        return [color_int(color)] * k
    except InvalidInputError:
        pass
    if isinstance(color, (list, tuple, np.ndarray)) and len(color) == k:
        return [color_int(c) for c in color]
    raise InvalidInputError(f"color is one colour (a name in COLORS, 0xRRGGBB, '#rrggbb' or (r, g, b) in [0, 1]) or a "
                            f"list of {k}, one per configuration; got {color!r}")


def _as_pose(target: Any) -> tuple[str, np.ndarray]:
    """("position" | "pose", 4x4 homogeneous matrix) from a 3-vector, a pinocchio.SE3 or a 4x4 matrix."""
    if isinstance(target, pin.SE3):
        return "pose", target.homogeneous.copy()
    try:
        arr = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        arr = np.array([])
    if arr.shape == (3,) and np.all(np.isfinite(arr)):
        T = np.eye(4)
        T[:3, 3] = arr
        return "position", T
    if arr.shape == (4, 4) and np.all(np.isfinite(arr)) and np.allclose(arr[3], [0, 0, 0, 1]):
        return "pose", arr.copy()
    raise InvalidInputError(f"a target is a 3-vector position (m), a pinocchio.SE3 or a 4x4 pose; got {target!r}")


def _as_points(points: Any) -> np.ndarray:
    """A (k, 3) float array of positions (m), k >= 2."""
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        arr = np.array([])
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) < 2 or not np.all(np.isfinite(arr)):
        raise InvalidInputError(
            f"a path is a (k, 3) array of k >= 2 positions (m), got shape {getattr(arr, 'shape', None)}; "
            "for a path of configurations use viewer.ee_points(q_path)"
        )
    return arr


def _finite(value: Any, name: str) -> float:
    """A real number (not a bool), finite; else InvalidInputError naming `name`."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(value):
        raise InvalidInputError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _positive(value: Any, name: str, zero: bool = False) -> float:
    """A finite number > 0 (>= 0 if `zero`); else InvalidInputError naming `name`."""
    x = _finite(value, name)
    if not (x >= 0 if zero else x > 0):
        raise InvalidInputError(f"{name} must be {'>= 0' if zero else '> 0'}, got {value!r}")
    return x


def _vector3(value: Any, name: str) -> np.ndarray:
    """A finite 3-vector (m); else InvalidInputError naming `name`."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        v = np.array([])
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InvalidInputError(f"{name} must be a 3-vector of finite numbers (m), got {value!r}")
    return v


def _check_name(name: Any) -> str:
    """A scene node's name: a non-empty str without '/'."""
    if not isinstance(name, str) or not name or "/" in name:
        raise InvalidInputError(f"a marker's or path's name is a non-empty str without '/', got {name!r}")
    return name


def _tube(points: np.ndarray, radius: float, sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A triangle mesh (vertices (n, 3), faces (m, 3)) of a tube of `radius` (m) along a polyline:
    one open prism of `sides` faces per segment (zero-length segments skipped)."""
    vertices, faces = [], []
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    for a, b in zip(points[:-1], points[1:]):
        d = b - a
        length = np.linalg.norm(d)
        if length < 1e-9:
            continue
        d /= length
        u = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(d, u)
        ring = radius * (np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v)
        base = len(vertices) * 2 * sides
        vertices.append(np.vstack([a + ring, b + ring]))
        i = np.arange(sides)
        j = (i + 1) % sides
        faces.append(base + np.concatenate([np.stack([i, j, sides + i], 1), np.stack([j, sides + j, sides + i], 1)]))
    if not vertices:  # every point the same: a speck
        return _tube(np.array([points[0], points[0] + [radius, 0, 0]]), radius, sides)
    return np.vstack(vertices), np.vstack(faces)


def frame_camera(
    points: Any,
    pad: float = 0.0,
    view_from: Sequence[float] = _VIEW_FROM,
    aspect: float = _FRAME_ASPECT,
) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, look-at point) (world, m) at which every point, padded by `pad` (m),
    fits in meshcat's 75 deg view seen from the direction `view_from`.

    Across the view (x to the right, y up, z towards the camera, from the look-at point c)
    a point fits when |y| + pad <= fill (D - z) tan(fov / 2) and |x| + pad <= fill (D - z)
    aspect tan(fov / 2); D, the camera's distance from c, is the smallest that fits them all
    (fill = 0.9, a margin). c starts at the middle of the points' bounding box and is moved
    twice so that the points' image is centred.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(P) == 0 or not np.all(np.isfinite(P)):
        raise InvalidInputError("frame_camera needs at least one finite 3-vector (m)")
    u = np.asarray(view_from, dtype=float)
    u = u / np.linalg.norm(u)
    right = np.cross(-u, [0.0, 0.0, 1.0])  # the view's x axis: horizontal (world z is up on screen)
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
    up = np.cross(right, -u)
    ty = _FILL * np.tan(_FOV_Y / 2)  # tan of the usable half-angle, vertically
    tx = ty * aspect  # ... and horizontally
    c = (P.min(axis=0) + P.max(axis=0)) / 2
    for _ in range(3):
        rel = P - c
        x, y, z = rel @ right, rel @ up, rel @ u
        D = float(np.max(np.maximum(z + (np.abs(y) + pad) / ty, z + (np.abs(x) + pad) / tx)))
        D = max(D, float(np.max(z)) + 2 * pad + 0.05)  # never inside the scene
        sx, sy = x / (D - z), y / (D - z)  # where each point lands, as tangents of its angle off the axis
        mx, my = (sx.min() + sx.max()) / 2, (sy.min() + sy.max()) / 2
        c = c + D * (mx * right + my * up)  # turn the axis onto the image's middle
    return c + D * u, c


def _stick_figure(model: pin.Model, ee_frame: int, radius: float = 0.02) -> pin.GeometryModel:
    """A visual model for a robot with none: a sphere per joint, a cylinder per link, a sphere at the end effector."""
    import coal

    gm = pin.GeometryModel()
    joint_color, link_color = np.array([0.95, 0.55, 0.15, 1.0]), np.array([0.55, 0.62, 0.75, 1.0])

    def add(name: str, joint: int, placement: pin.SE3, shape, color) -> None:
        obj = pin.GeometryObject(name, joint, placement, shape)
        obj.meshColor = color
        gm.addGeometryObject(obj)

    def link(name: str, joint: int, to: np.ndarray) -> None:  # a cylinder from joint's origin to `to` (in joint's frame)
        length = float(np.linalg.norm(to))
        if length < 1e-6:
            return
        rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), to / length).matrix()
        add(name, joint, pin.SE3(rotation, to / 2), coal.Cylinder(radius * 0.6, length), link_color)

    for j in range(1, model.njoints):
        add(f"stick_joint_{j}", j, pin.SE3.Identity(), coal.Sphere(radius), joint_color)
        link(f"stick_link_{j}", model.parents[j], model.jointPlacements[j].translation)
    ee = model.frames[ee_frame]
    add("stick_ee", ee.parentJoint, ee.placement, coal.Sphere(radius * 0.8), np.array([0.2, 0.75, 0.3, 1.0]))
    link("stick_tool", ee.parentJoint, ee.placement.translation)
    return gm


class _Inline:
    """HTML that Jupyter shows inline (an object with `_repr_html_`); str() gives the HTML."""

    def __init__(self, html: str):
        self.html = html

    def _repr_html_(self) -> str:
        return self.html

    def __str__(self) -> str:
        return self.html

    def __repr__(self) -> str:
        return f"<kinik viewer scene: {len(self.html) / 1e6:.1f} MB of HTML, shown inline by Jupyter>"


def _iframe(height: int, src: str | None = None, srcdoc: str | None = None) -> str:
    """A resizable iframe of `height` pixels on a page (src) or holding one (srcdoc)."""
    if src is not None:
        attr = f'src="{html_escape(src, quote=True)}"'
    else:
        attr = f'srcdoc="{html_escape(srcdoc, quote=True)}"'
    return (f'<div style="height: {height}px; width: 100%; overflow: hidden; resize: both">'
            f'<iframe {attr} style="width: 100%; height: 100%; border: none" title="kinik viewer"></iframe></div>')


# ---------------------------------------------------------------------------- the viewer


class Viewer:
    """A meshcat scene of one robot, with target markers and polylines, live or for export.

    Args:
        robot: the `Robot` to draw (a locked robot is drawn as its reduced model).
        port: web port; None takes the first free one from 7000 (meshcat's default),
            an int takes that one or raises ViewerError if it is taken.
        zmq_url: connect to a meshcat server that is already running (e.g.
            "tcp://127.0.0.1:6000") instead of starting one; close() leaves it running.
        serve: False draws nothing live (no server): the scene is only recorded,
            for `save_html` / `static_html` (what ``kinik view --html`` does).
        open: open the page in the default web browser.
        verbose: print the page's URL.

    The scene is recorded as well as sent, so that `save_html` can rebuild it on
    a fresh server. Scene paths: the robot under "robot/visuals/<geometry name>",
    markers under "markers/<name>", polylines under "paths/<name>", obstacles
    (`show_scene`) under "<scene name>/<obstacle name>" (default "scene/..."), ghosts of the robot
    (`show_ghosts`) under "<name>/<i>/<geometry name>" (default "ghosts/...").

    The camera frames what is drawn (`frame_camera`): the robot where it stands
    (and along the last played path), its markers and its paths, re-framed as they
    are added; `set_camera` fixes it instead. In Jupyter a Viewer as a cell's last
    expression shows inline (an iframe on its loopback page); `snapshot()` shows
    the self-contained scene, which needs no server (for notebooks kept offline).
    """

    @known_options("kinik.Viewer option")
    def __init__(
        self,
        robot: Robot,
        *,
        port: int | None = None,
        zmq_url: str | None = None,
        serve: bool = True,
        open: bool = False,
        verbose: bool = True,
    ):
        if not isinstance(robot, Robot):
            raise InvalidInputError(f"Viewer needs a kinik.Robot (kinik.load(...)), got {type(robot).__name__}")
        # every argument checked here, before meshcat is imported or a server started
        port = _check_port(port)
        if zmq_url is not None and not (isinstance(zmq_url, str) and zmq_url.startswith("tcp://")):
            raise InvalidInputError(f"zmq_url must be None or a 'tcp://HOST:PORT' string, got {zmq_url!r}")
        for name, value in (("serve", serve), ("open", open), ("verbose", verbose)):
            if not isinstance(value, (bool, np.bool_)):
                raise InvalidInputError(f"{name} must be True or False, got {value!r}")
        if port is not None and (zmq_url is not None or not serve):
            raise InvalidInputError("port is the port of the server kinik starts: give it without zmq_url and "
                                    "with serve=True")
        if zmq_url is not None and not serve:
            raise InvalidInputError("zmq_url connects to a running server: it needs serve=True")
        self._mc, self._MeshcatVisualizer = _meshcat()
        self.robot = robot
        visual = robot.visual_model
        if visual is None or visual.ngeoms == 0:
            visual = robot.collision_model
        if visual is None or visual.ngeoms == 0:
            visual = _stick_figure(robot.model, robot.frame_id())
        self._visual_model = visual
        self._frame_data = (robot.model.createData(), visual.createData())  # for framing: robot.data stays the user's
        self._scene: dict[str, tuple[Any, np.ndarray | None]] = {}  # path -> (meshcat object or None, transform)
        self._properties: dict[tuple[str, str], Any] = {}  # (path, key) -> value, e.g. the grid's visibility
        self._fixed_camera: tuple[np.ndarray, np.ndarray] | None = None  # set_camera's (position, target)
        self._view_from = _VIEW_FROM  # the default camera's direction, from the scene towards it
        self._extents: dict[str, np.ndarray] = {}  # scene path of a marker or path -> its points (m), for framing
        self._scenes: dict[str, Scene] = {}  # name -> the kinik.Scene show_scene drew under it
        self._ghost_shapes: list[tuple[int, Any, bool, np.ndarray]] | None = None  # show_ghosts' meshes, built once
        self._links = self._visual_links()  # the link of each visual geometry, as Robot.collisions names it
        self._red: frozenset[str] = frozenset()  # names of the visual geometries drawn red (in collision)
        self._collisions: list[tuple[str, str]] = []  # the pairs the last show() found in collision
        self.q = robot.neutral()  # the configuration shown now
        self._last_played: tuple[np.ndarray, float] | None = None
        self._server: _Server | None = None
        self._vis = self._viz = None
        self._closed = False
        if serve:
            try:
                if zmq_url is None:
                    self._server = _Server(port=port)
                    zmq_url = self._server.zmq_url
                else:
                    _check_server(zmq_url)
                self._vis, self._viz = self._connect(zmq_url, self._server)
            except BaseException:
                self.close()
                raise
            atexit.register(self.close)
            if verbose:
                pid = f" (server pid {self._server.pid})" if self._server else ""
                print(f"kinik viewer: open {self.url} in a browser{pid}", flush=True)
            if open:
                self._vis.open()

    # ------------------------------------------------------------------ properties
    @property
    def url(self) -> str | None:
        """The page to open in a browser (http://127.0.0.1:PORT/static/), or None if not serving."""
        return self._vis.window.web_url if self._vis is not None else None

    @property
    def zmq_url(self) -> str | None:
        """The server's command socket (tcp://127.0.0.1:PORT), or None if not serving."""
        return self._vis.window.zmq_url if self._vis is not None else None

    @property
    def server_pid(self) -> int | None:
        """Process id of the server this viewer started (None if it started none, or after close())."""
        return self._server.pid if self._server is not None and self._server.alive() else None

    # ------------------------------------------------------------------ connection
    def _connect(self, zmq_url: str, server: _Server | None):
        """A meshcat.Visualizer on `zmq_url` and Pinocchio's MeshcatVisualizer of the robot on it,
        the robot loaded and shown at `self.q`, the camera set. `server`: kinik's own process
        behind `zmq_url`, watched so that its end is an error at once (None: someone else's)."""
        import zmq

        try:
            vis = self._mc.Visualizer(window=_quiet_window(zmq_url))
        except zmq.Again:
            raise ViewerError(f"the meshcat server at {zmq_url} did not answer within "
                              f"{_REPLY_TIMEOUT_MS / 1000:.0f} s") from None
        sock = vis.window.zmq_socket
        sock.setsockopt(zmq.RCVTIMEO, _REPLY_TIMEOUT_MS)  # a server that does not answer raises, not hangs
        sock.setsockopt(zmq.LINGER, 0)
        if server is not None:
            vis.window.zmq_socket = _WatchedSocket(sock, server)
        viz = self._MeshcatVisualizer(self.robot.model, None, self._visual_model)
        self._call(viz.initViewer, viewer=vis)
        self._call(viz.loadViewerModel, rootNodeName="robot")
        for g in self._visual_model.geometryObjects:  # the links in collision at self.q, red
            if g.name in self._red:
                self._paint(viz, g, red=True)
        self._call(viz.display, self.q)
        self._send_camera(vis, self._camera())
        return vis, viz

    def _call(self, fn, *args, **kwargs):
        """Run a meshcat call; a server that does not answer becomes a ViewerError."""
        import zmq

        try:
            return fn(*args, **kwargs)
        except zmq.Again:
            raise ViewerError(f"the meshcat server did not answer within {_REPLY_TIMEOUT_MS / 1000:.0f} s") from None

    def _require_open(self) -> None:
        if self._closed:
            raise ViewerError("this viewer is closed; make a new Viewer(robot)")

    # ------------------------------------------------------------------ the scene
    def _put(self, path: str, obj: Any, transform: np.ndarray | None = None) -> None:
        """Set (and record) a node: its object (None: keep it) and its transform (None: identity)."""
        self._scene[path] = (obj, transform)
        if self._vis is not None:
            self._send(self._vis, path, obj, transform)

    def _send(self, vis, path: str, obj: Any, transform: np.ndarray | None) -> None:
        node = vis[path]
        if obj is not None:
            self._call(node.set_object, obj)
        self._call(node.set_transform, np.eye(4) if transform is None else transform)

    def delete(self, name: str) -> None:
        """Remove a marker or path (by the name show_target / show_path returned), a scene of obstacles
        (by the name show_scene returned), or a whole group ("markers", "paths")."""
        self._require_open()
        if not isinstance(name, str):
            raise InvalidInputError(f"name must be a str (a marker's or path's name), got {name!r}")
        if not self._remove(name):
            names = sorted({"/".join(p.split("/")[:2]) for p in self._scene})
            if not names:
                raise UnknownNameError("scene node", name, names, "nothing is drawn yet (show_target, show_path, "
                                       "show_scene and the others return the names delete takes)")
            raise UnknownNameError("scene node", name, names)
        self._reframe()

    def _remove(self, name: str, exact: bool = False) -> bool:
        """Delete a node and everything under it from the scene (and its points from the framing);
        False if there was nothing of that name. A bare name is looked for among the markers and
        the paths first, unless `exact` (a scene of obstacles: the path as it is)."""
        def under(prefix: str) -> list[str]:
            return [p for p in self._scene if p == prefix or p.startswith(prefix + "/")]

        prefix = name.strip("/")
        if not exact and not prefix.startswith(("markers", "paths")):
            prefix = next((p for p in ("markers/" + prefix, "paths/" + prefix) if under(p)), prefix)
        gone = under(prefix)
        if not gone:
            return False
        for p in gone:
            del self._scene[p]
        for p in [p for p in self._extents if p == prefix or p.startswith(prefix + "/")]:
            del self._extents[p]
        for n in [n for n in self._scenes if prefix == n or prefix.startswith(n + "/")]:
            del self._scenes[n]  # (no longer drawn whole: show(q, scene=...) draws it again)
        if self._vis is not None:
            self._call(self._vis[prefix].delete)
        return True

    @known_options("Viewer.show option")
    def show(self, q: Sequence[float] | np.ndarray, *, scene: Scene | None = None, self_collision: bool = False,
             margin: float = 0.0) -> None:
        """Place the robot at configuration q (size robot.nq; rad / m).

        With a `kinik.Scene` and/or self_collision=True, the links in collision at q (closer than
        `margin`, m: `Robot.collisions`) are drawn red and the others in their own colours; `collisions`
        lists the pairs found. A scene that is not drawn yet is drawn first (`show_scene(scene)`).
        Without either, the robot is drawn in its own colours (a link red before is restored).
        """
        self._require_open()
        q = self.robot.check_q(q).copy()
        if scene is not None and not isinstance(scene, Scene):
            raise InvalidInputError(f"scene must be a kinik.Scene (kinik.Scene([kinik.Box(...), ...])) or None, "
                                    f"got {type(scene).__name__}")
        if not isinstance(self_collision, (bool, np.bool_)):
            raise InvalidInputError(f"self_collision must be True or False, got {self_collision!r}")
        margin = check_margin(margin)
        # the link of each pair, and both links of a self-collision pair (asked apart: an obstacle's
        # name may be a link's)
        obstacle_pairs = [] if scene is None else self.robot.collisions(q, scene, self_collision=False, margin=margin)
        self_pairs = self.robot.collisions(q, None, self_collision=True, margin=margin) if self_collision else []
        links = {a for a, _ in obstacle_pairs} | {link for pair in self_pairs for link in pair}
        red = frozenset(g.name for g, link in zip(self._visual_model.geometryObjects, self._links) if link in links)
        if scene is not None and scene not in self._scenes.values():
            self.show_scene(scene)
        self.q = q
        self._collisions = list(dict.fromkeys(obstacle_pairs + self_pairs))  # (a pair once, if two of its bodies touch)
        if self._viz is not None:
            self._call(self._viz.display, self.q)
        self._repaint(red)

    @property
    def collisions(self) -> list[tuple[str, str]]:
        """The pairs (link, link or obstacle) in collision that the last `show` found (with a scene or
        self_collision=True; else [])."""
        return list(self._collisions)

    def _visual_links(self) -> list[str]:
        """The link (frame name, as `Robot.collisions` names it) of each visual geometry."""
        model = self.robot.model
        links = []
        for g in self._visual_model.geometryObjects:
            if g.parentFrame < model.nframes:
                links.append(model.frames[g.parentFrame].name)
            else:  # (the stick figure's geometries name only their joint: the first frame on that joint)
                links.append(next((f.name for f in model.frames if f.parentJoint == g.parentJoint
                                   and f.type == pin.FrameType.BODY), model.names[g.parentJoint]))
        return links

    def _repaint(self, red: frozenset[str]) -> None:
        """Draw the visual geometries named in `red` red, and those red before in their own colours again."""
        changed = red ^ self._red
        self._red = red
        if self._viz is not None and changed:
            for g in self._visual_model.geometryObjects:
                if g.name in changed:
                    self._paint(self._viz, g, red=g.name in red)

    def _paint(self, viz, g: pin.GeometryObject, red: bool) -> None:
        """Set one visual geometry's object again: red, or as Pinocchio draws it (its own colours).

        The node's transform (the link's placement, set by `display` and animated in an export) is kept:
        only its object is replaced. Pinocchio sends a .dae mesh with the file's own materials, which
        meshcat keeps whatever material comes with it; a red one is sent as meshcat's plain mesh geometry."""
        if not red:
            self._call(viz.loadViewerGeometryObject, g, pin.GeometryType.VISUAL)
            return
        import coal

        g_ = self._mc.geometry
        if not isinstance(g.geometry, coal.ShapeBase) and g.meshPath.lower().endswith(".dae"):
            node = viz.viewer[viz.getViewerNodeName(g, pin.GeometryType.VISUAL)]
            self._call(node.set_object, g_.Mesh(g_.DaeMeshGeometry.from_file(g.meshPath),
                                                g_.MeshPhongMaterial(color=_COLLISION_COLOR)))
        else:
            rgba = [((_COLLISION_COLOR >> shift) & 255) / 255 for shift in (16, 8, 0)] + [1.0]
            self._call(viz.loadViewerGeometryObject, g, pin.GeometryType.VISUAL, rgba)

    @known_options("Viewer.show_target option")
    @keyword_only("name", "color", "size")
    def show_target(
        self,
        target: Any,
        *,
        name: str = "target",
        color: int | str | Sequence[float] = "red",
        size: float = 0.1,
    ) -> str:
        """Mark a target: a sphere (of `color`) for a 3-vector position (m), an x/y/z triad
        (red/green/blue axes, a `color` dot at the origin) for a pose (pinocchio.SE3 or 4x4 matrix).

        size: the triad's axis length (m); a sphere's radius is size / 4.
        Returns the marker's name (for `delete`); showing the same name again replaces it.
        """
        self._require_open()
        g = self._mc.geometry
        kind, T = _as_pose(target)
        size = _positive(size, "size")
        path = f"markers/{_check_name(name)}"
        c = color_int(color)
        self._remove(path)
        if kind == "position":
            self._put(f"{path}/sphere", g.Mesh(g.Sphere(size / 4), g.MeshLambertMaterial(color=c)))
        else:
            radius = size / 25
            turn = {  # meshcat's cylinder lies along its y axis: turn it onto x, y or z, centred at size / 2
                "x": (self._mc.transformations.rotation_matrix(-np.pi / 2, [0, 0, 1]), [size / 2, 0, 0], "red"),
                "y": (np.eye(4), [0, size / 2, 0], "green"),
                "z": (self._mc.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]), [0, 0, size / 2], "blue"),
            }
            for axis, (R, offset, axis_color) in turn.items():
                local = R.copy()
                local[:3, 3] = offset
                cyl = g.Mesh(g.Cylinder(size, radius), g.MeshLambertMaterial(color=COLORS[axis_color]))
                self._put(f"{path}/{axis}", cyl, local)
            self._put(f"{path}/origin", g.Mesh(g.Sphere(radius * 1.8), g.MeshLambertMaterial(color=c)))
        self._put(path, None, T)
        # for the camera: the sphere's extent, or the triad's origin and axis tips
        reach = size / 4 if kind == "position" else size
        self._extents[path] = T[:3, 3] + reach * np.vstack([np.zeros(3), np.eye(3), -np.eye(3)])
        self._reframe()
        return name

    @known_options("Viewer.show_path option")
    @keyword_only("color", "name", "dots", "width", "dot_size")
    def show_path(
        self,
        points: Any,
        *,
        color: int | str | Sequence[float] = "blue",
        name: str | None = None,
        dots: bool = False,
        width: float = 0.006,
        dot_size: float = 0.02,
    ) -> str:
        """Draw a polyline through `points` ((k, 3) positions, m), e.g. the straight start-target
        line or the end effector's travelled path (see `ee_points`).

        width: the line's thickness (m), drawn as a tube; 0 draws a 1-pixel line
            (WebGL ignores line widths). dots: also draw a dot (dot_size, m) at each
            point, e.g. one per solver iterate.

        Returns its name (default "path0", "path1", ...); showing the same name again replaces it.
        """
        self._require_open()
        g = self._mc.geometry
        pts = _as_points(points)
        c = color_int(color)
        width = _positive(width, "width", zero=True)
        dot_size = _positive(dot_size, "dot_size")
        if name is None:
            used = {p.split("/")[1] for p in self._scene if p.startswith("paths/")}
            name = next(f"path{i}" for i in range(len(used) + 1) if f"path{i}" not in used)
        path = f"paths/{_check_name(name)}"
        self._remove(path)
        if width > 0:
            vertices, faces = _tube(pts, width / 2)
            self._put(f"{path}/line", g.Mesh(g.TriangularMeshGeometry(vertices, faces), g.MeshLambertMaterial(color=c)))
        else:
            self._put(f"{path}/line", g.Line(g.PointsGeometry(pts.T.astype(np.float32)), g.LineBasicMaterial(color=c)))
        if dots:
            rgb = np.array([(c >> 16) & 255, (c >> 8) & 255, c & 255], dtype=np.float32) / 255
            colors = np.repeat(rgb[:, None], len(pts), axis=1)
            self._put(f"{path}/dots", g.Points(g.PointsGeometry(pts.T.astype(np.float32), colors),
                                               g.PointsMaterial(size=dot_size)))
        self._extents[path] = pts
        self._reframe()
        return name

    @known_options("Viewer.show_plane option")
    @keyword_only("center", "size", "color", "opacity", "name")
    def show_plane(
        self,
        normal: Sequence[float],
        offset: float,
        *,
        center: Sequence[float] | None = None,
        size: float = 1.2,
        color: int | str | Sequence[float] = "gray",
        opacity: float = 0.25,
        name: str = "plane",
    ) -> str:
        """Draw the plane {x : normal . x = offset} (normal need not be unit) as a translucent
        size x size square (m) around `center` (projected onto the plane; default: the origin's projection)."""
        self._require_open()
        g = self._mc.geometry
        n = _vector3(normal, "normal")
        if not np.linalg.norm(n) > 0:
            raise InvalidInputError(f"normal must be a non-zero 3-vector, got {normal!r}")
        offset = _finite(offset, "offset")
        size = _positive(size, "size")
        opacity = _finite(opacity, "opacity")
        if not 0 <= opacity <= 1:
            raise InvalidInputError(f"opacity must be in [0, 1], got {opacity!r}")
        norm = np.linalg.norm(n)
        n, offset = n / norm, offset / norm
        c = np.zeros(3) if center is None else _vector3(center, "center")
        c = c - (n @ c - offset) * n  # the centre projected onto the plane
        T = np.eye(4)
        T[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), n).matrix()
        T[:3, 3] = c
        box = g.Box([size, size, 0.002])
        path = f"markers/{_check_name(name)}"
        self._put(path, g.Mesh(box, g.MeshLambertMaterial(color=color_int(color), opacity=opacity)), T)
        self._extents[path] = c[None, :]  # a plane is framed by its centre only: it is the backdrop
        self._reframe()
        return name

    @known_options("Viewer.show_scene option")
    def show_scene(
        self,
        scene: Scene,
        *,
        name: str = "scene",
        color: int | str | Sequence[float] = "gray",
        opacity: float = 0.5,
    ) -> str:
        """Draw every obstacle of a `kinik.Scene` (robot base frame, m), each under "name/<obstacle name>".

        A box, sphere or cylinder is drawn as itself, a capsule as a cylinder and two spheres, a
        HalfSpace as a 4 m x 4 m slab 1 cm thick whose top face lies on its plane (centred where the
        plane is nearest the base), a Mesh from its file (STL, OBJ, DAE; other formats from the
        triangles coal read). color, opacity: of every obstacle (translucent by default, so that the
        robot shows through). Recorded with the scene (`save_html` includes it) and framed by the
        default camera (a HalfSpace by its centre only). Returns its name (for `delete`); showing
        the same name again replaces it.
        """
        self._require_open()
        if not isinstance(scene, Scene):
            raise InvalidInputError(f"show_scene takes a kinik.Scene (kinik.Scene([kinik.Box(...), ...])), got "
                                    f"{type(scene).__name__}")
        if not isinstance(name, str) or not name or "/" in name or name in _RESERVED:
            raise InvalidInputError(f"a scene's name is a non-empty str without '/', not {', '.join(_RESERVED)}; "
                                    f"got {name!r}")
        c = color_int(color)
        opacity = _finite(opacity, "opacity")
        if not 0 <= opacity <= 1:
            raise InvalidInputError(f"opacity must be in [0, 1], got {opacity!r}")
        drawn = [(obstacle, shape, *self._obstacle(shape, c, opacity))  # all built before the old drawing goes
                 for obstacle, shape in zip(scene.names, scene.shapes)]
        self._remove(name, exact=True)
        for obstacle, shape, parts, extent in drawn:
            root = f"{name}/{obstacle}"
            for part, obj, local in parts:
                self._put(f"{root}/{part}", obj, local)
            self._put(root, None, shape.matrix)
            self._extents[root] = extent
        self._scenes[name] = scene
        self._reframe()
        return name

    def _obstacle(self, shape, color: int, opacity: float) -> tuple[list, np.ndarray]:
        """The meshcat objects of one obstacle, each (part name, object, transform in the obstacle's frame),
        and the world points (m) that frame it."""
        g = self._mc.geometry
        T = shape.matrix

        def mesh(geometry):
            return g.Mesh(geometry, g.MeshLambertMaterial(color=color, opacity=opacity))

        def corners(half) -> np.ndarray:  # the world corners of a box of half-sides `half` in the obstacle's frame
            signs = np.array(np.meshgrid([-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0])).reshape(3, -1).T
            return (signs * np.asarray(half, dtype=float)) @ T[:3, :3].T + T[:3, 3]

        def at(z: float = 0.0, R: np.ndarray | None = None) -> np.ndarray:
            local = np.eye(4) if R is None else R.copy()
            local[2, 3] = z
            return local

        upright = self._mc.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])  # meshcat's cylinder: y onto z
        kind = shape.kind
        if kind == "box":
            return [("box", mesh(g.Box(list(shape.size))), None)], corners(np.array(shape.size) / 2)
        if kind == "sphere":
            return [("sphere", mesh(g.Sphere(shape.radius)), None)], corners([shape.radius] * 3)
        if kind == "cylinder":
            r, length = shape.radius, shape.length
            return [("cylinder", mesh(g.Cylinder(length, r)), at(R=upright))], corners([r, r, length / 2])
        if kind == "capsule":
            r, length = shape.radius, shape.length
            parts = [("cylinder", mesh(g.Cylinder(length, r)), at(R=upright)),
                     ("cap_top", mesh(g.Sphere(r)), at(length / 2)),
                     ("cap_bottom", mesh(g.Sphere(r)), at(-length / 2))]
            return parts, corners([r, r, length / 2 + r])
        if kind == "halfspace":
            n = np.array(shape.normal)
            slab = np.eye(4)
            slab[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), n).matrix()
            slab[:3, 3] = (shape.offset - _HALFSPACE_THICKNESS / 2) * n  # its top face on n . x = offset
            box = g.Box([_HALFSPACE_SIZE, _HALFSPACE_SIZE, _HALFSPACE_THICKNESS])
            return [("slab", mesh(box), slab)], (shape.offset * n)[None, :]
        if kind == "mesh":
            triangles = shape.geometry()  # coal's, scaled (a SceneError if it cannot be read)
            vertices = np.asarray(triangles.vertices(), dtype=float)
            loader = {".stl": g.StlMeshGeometry, ".obj": g.ObjMeshGeometry, ".dae": g.DaeMeshGeometry}.get(
                Path(shape.path).suffix.lower())
            if loader is not None:
                obj, local = loader.from_file(shape.path), np.diag([*shape.scale, 1.0])
            else:  # a format meshcat cannot read: the triangles coal read
                from pinocchio.visualize.meshcat_visualizer import loadMesh

                obj, local = loadMesh(triangles), None
            lo, hi = vertices.min(axis=0), vertices.max(axis=0)
            box = (hi - lo) / 2
            return [("mesh", mesh(obj), local)], corners(box) + T[:3, :3] @ ((lo + hi) / 2)
        raise InvalidInputError(f"the viewer cannot draw a {kind!r} obstacle")  # pragma: no cover

    @known_options("Viewer.show_ghosts option")
    def show_ghosts(
        self,
        qs: Any,
        *,
        name: str = "ghosts",
        color: int | str | Sequence[float] | Sequence[int | str | Sequence[float]] | None = None,
        opacity: float = 0.35,
        highlight: int | None = None,
    ) -> str:
        """Draw each configuration of `qs` as a ghost: a translucent copy of the robot's visual geometry,
        each geometry at its FK placement oMg(q_i); e.g. every branch `kinik.solve_all` found for one pose.

        Args:
            qs: (k, nq) configurations (rad / m), one of size nq, or a `kinik.Solutions` (its .q).
            name: the ghosts' name, for `delete`; showing the same name again replaces them.
            color: one colour for every ghost, or a list of k, one per configuration (default: a colour
                each, in turn, from matplotlib's tab10 less its red and grey).
            opacity: every ghost's, in [0, 1].
            highlight: the index of one configuration drawn opaque (opacity 1).

        Ghost i is under "name/i/<geometry name>", one node per visual geometry, its transform oMg; the
        geometry fixed to the world (a base link) is the same in every configuration and is not drawn again.
        Recorded with the scene (`save_html` includes it) and framed by the default camera. Returns `name`.
        """
        self._require_open()
        qs = self._as_configurations(qs)
        k = len(qs)
        if not isinstance(name, str) or not name or "/" in name or name in _RESERVED:
            raise InvalidInputError(f"the ghosts' name is a non-empty str without '/', not {', '.join(_RESERVED)}; "
                                    f"got {name!r}")
        colors = _ghost_colors(color, k)
        opacity = _finite(opacity, "opacity")
        if not 0 <= opacity <= 1:
            raise InvalidInputError(f"opacity must be in [0, 1], got {opacity!r}")
        if highlight is not None:
            if isinstance(highlight, (bool, np.bool_)) or not isinstance(highlight, (int, np.integer)) \
                    or not -k <= highlight < k:
                raise InvalidInputError(f"highlight is None or the index of one of the {k} configurations "
                                        f"(an int in 0..{k - 1}), got {highlight!r}")
            highlight = int(highlight) % k
        g_ = self._mc.geometry
        shapes = self._ghost_meshes()
        model, visual = self.robot.model, self._visual_model
        data, gdata = self._frame_data
        placed, points = [], []  # every ghost's geometries' world transforms, before the old drawing goes
        for q in qs:
            pin.forwardKinematics(model, data, q)
            pin.updateGeometryPlacements(model, data, visual, gdata)
            placed.append([gdata.oMg[j].homogeneous @ (np.diag([*visual.geometryObjects[j].meshScale, 1.0])
                                                       if scaled else np.eye(4)) for j, _, scaled, _ in shapes])
            # for the camera: the corners of each geometry's box, where the geometry is
            points += [box @ T[:3, :3].T + T[:3, 3] for (*_, box), T in zip(shapes, placed[-1])]
        self._remove(name, exact=True)
        for i, transforms in enumerate(placed):
            alpha = 1.0 if i == highlight else opacity
            for (j, geometry, _, _), T in zip(shapes, transforms):
                # triangles without normals (coal's, a capsule's) are lit per face (flatShading), not left dark
                flat = isinstance(geometry, g_.TriangularMeshGeometry)
                material = g_.MeshPhongMaterial(color=colors[i], opacity=alpha, transparent=alpha < 1,
                                                flatShading=flat)
                self._put(f"{name}/{i}/{visual.geometryObjects[j].name}", g_.Mesh(geometry, material), T)
        self._extents[name] = np.vstack(points or [self._robot_points(q) for q in qs])
        self._reframe()
        return name

    def _as_configurations(self, qs: Any) -> np.ndarray:
        """A (k, nq) array, k >= 1, of finite configurations from an array, one q, or a `kinik.Solutions`."""
        if hasattr(qs, "q") and not isinstance(qs, np.ndarray):  # a Solutions (or an IKResult: one ghost)
            qs = qs.q
        nq = self.robot.nq
        hint = (f"pass a (k, {nq}) array of configurations of robot {self.robot.name!r} (nq = {nq}) or a "
                "kinik.Solutions (kinik.solve_all(robot, T))")
        try:
            if np.asarray(qs).dtype == bool or np.iscomplexobj(qs):  # (not silently made numbers)
                raise TypeError
            arr = np.asarray(qs, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"show_ghosts: {hint}; got {type(qs).__name__}") from None
        if arr.size == 0:
            raise InvalidInputError(f"show_ghosts: no configuration to draw (an empty Solutions: no branch within the "
                                    f"limits?); {hint}")
        if arr.ndim == 1 and arr.shape == (nq,):
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != nq:
            raise InvalidInputError(f"show_ghosts: {hint}; got shape {arr.shape}" + (
                " (configurations of the unlocked robot? use robot.reduce(q) per row)" if self.robot.locked else ""))
        for i, q in enumerate(arr):
            self.robot.check_q(q, name=f"qs[{i}]")
        return arr

    def _ghost_meshes(self) -> list[tuple[int, Any, bool, np.ndarray]]:
        """(visual geometry index, meshcat geometry, whether its meshScale is still to be applied, the 8 corners
        of its box in its frame (m)) of each visual geometry that moves, built once by Pinocchio's meshcat
        loaders: a primitive as itself, a mesh as the triangles coal read (already scaled; binary, a few times
        smaller than the DAE files of example-robot-data's meshes)."""
        if self._ghost_shapes is None:
            import coal
            from pinocchio.visualize.meshcat_visualizer import loadMesh, loadPrimitive

            shapes = []
            for j, g in enumerate(self._visual_model.geometryObjects):
                if g.parentJoint == 0:  # fixed to the world: where the robot's own is, in every configuration
                    continue
                if isinstance(g.geometry, coal.ShapeBase):
                    obj, scaled = loadPrimitive(g), not isinstance(g.geometry, coal.ConvexBase)
                    shape = g.geometry.clone()  # (the robot's own geometry is left as it is)
                    shape.computeLocalAABB()
                    lo, hi = shape.aabb_local.min_, shape.aabb_local.max_
                elif isinstance(g.geometry, coal.BVHModelBase) and g.geometry.num_tris > 0:
                    obj, scaled = loadMesh(g.geometry), False
                    vertices = np.asarray(g.geometry.vertices(), dtype=float)
                    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
                else:
                    obj = None
                if isinstance(obj, self._mc.geometry.Geometry):  # (what cannot be drawn is left out, as Pinocchio does)
                    box = np.array([[(lo, hi)[(c >> axis) & 1][axis] for axis in range(3)] for c in range(8)])
                    shapes.append((j, obj, scaled, box))
            self._ghost_shapes = shapes
        return self._ghost_shapes

    @known_options("Viewer.show_points option")
    @keyword_only("size", "name")
    def show_points(self, points: np.ndarray, colors: np.ndarray, *, size: float = 0.01, name: str = "points") -> str:
        """A point cloud: points (N, 3) in m, colors (N, 3) RGB in [0, 1], each a square of edge `size` (m).
        Recorded with the scene (so `save_html` includes it) and framed by the default camera. Returns its name."""
        self._require_open()
        points = np.asarray(points, dtype=float)
        colors = np.asarray(colors, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or colors.shape != points.shape:
            raise InvalidInputError(f"show_points takes points (N, 3) and colors (N, 3), got {points.shape} and "
                                    f"{colors.shape}")
        if not (np.isfinite(points).all() and np.isfinite(colors).all()):
            raise InvalidInputError("show_points: points and colors must be finite")
        if not (isinstance(size, (int, float)) and not isinstance(size, bool) and 0 < size < np.inf):
            raise InvalidInputError(f"show_points: size must be a positive number (m), got {size!r}")
        g = self._mc.geometry
        path = f"markers/{name}"
        self._put(path, g.Points(g.PointsGeometry(points.T.astype(np.float32), colors.T.astype(np.float32)),
                                 g.PointsMaterial(size=float(size))))
        if len(points):  # the default camera frames the cloud too (its bounding box)
            self._extents[path] = np.array([points.min(axis=0), points.max(axis=0)])
            self._reframe()
        return name

    def show_reachability(self, m: ReachabilityMap, *, size: float | None = None, name: str = "reachability",
                          cmap: str = "viridis", where: np.ndarray | None = None) -> str:
        """Draw a `kinik.ReachabilityMap`'s reachable voxels as a point cloud coloured by the index
        (matplotlib's `cmap`, 0 to 1). size: the points' edge (m; default 0.4 x the resolution, so that the
        cloud can be seen into); where: an (M,) bool mask of the voxels to draw (default all; e.g.
        ``m.centers[:, 1] <= 0`` cuts the cloud open). It is recorded with the scene, so `save_html`
        includes it, and the default camera frames it. Returns its name (for `delete`)."""
        import matplotlib

        from .reachmap import ReachabilityMap  # (the viewer draws a map; the map knows no viewer)

        if not isinstance(m, ReachabilityMap):
            raise InvalidInputError(f"m must be a kinik.ReachabilityMap, got {type(m).__name__}")
        keep = m.reachable
        if where is not None:
            where = np.asarray(where)
            if where.shape != keep.shape or where.dtype != bool:
                raise InvalidInputError(f"where must be a bool mask of shape {keep.shape}, got {where.dtype} "
                                        f"{where.shape}")
            keep = keep & where
        colours = matplotlib.colormaps[cmap](m.index[keep])[:, :3]  # (N, 3), RGB in [0, 1]
        return self.show_points(m.centers[keep], colours, size=float(size or 0.4 * m.resolution), name=name)

    def show_grid(self, visible: bool = True) -> None:
        """Show or hide meshcat's ground grid (0.5 m squares) and world axes."""
        self._require_open()
        if not isinstance(visible, (bool, np.bool_)):
            raise InvalidInputError(f"visible must be True or False, got {visible!r}")
        for node in ("/Grid", "/Axes"):
            self._put_property(node, "visible", bool(visible))

    def _put_property(self, path: str, key: str, value: Any) -> None:
        self._properties[(path, key)] = value
        if self._vis is not None:
            self._call(self._vis[path].set_property, key, value)

    # ------------------------------------------------------------------ the camera
    @known_options("Viewer.set_camera option")
    @keyword_only("view_from")
    def set_camera(
        self,
        position: Sequence[float] | None = None,
        target: Sequence[float] = (0.0, 0.0, 0.0),
        *,
        view_from: Sequence[float] | None = None,
    ) -> None:
        """Put the camera at `position`, looking at (and orbiting about) `target` (world, m);
        it stays there. Without a position, the camera frames what is drawn (the default),
        seen from the direction `view_from` (a 3-vector from the scene towards the camera;
        default (1.1, -0.9, 0.5), a three-quarter view from +x and -y, above).

        meshcat 0.3.2 has no camera-target command (setCameraPreset fails) and its
        camera always looks at the scene's origin; so the scene (robot, markers, grid)
        is shifted by -target under a fixed camera, and the camera is placed at
        position - target in meshcat's y-up frame.
        """
        self._require_open()
        if view_from is not None:
            if position is not None:
                raise InvalidInputError("set_camera takes a position (and target) or a view_from direction, not both")
            direction = _vector3(view_from, "view_from")
            if not np.linalg.norm(direction) > 0:
                raise InvalidInputError(f"view_from must be a non-zero 3-vector, got {view_from!r}")
            self._view_from = direction
        if position is None:
            self._fixed_camera = None
        else:
            pos, tgt = _vector3(position, "position"), _vector3(target, "target")
            if np.allclose(pos, tgt):
                raise InvalidInputError("set_camera needs two different 3-vectors (m): position and target")
            self._fixed_camera = (pos, tgt)
        if self._vis is not None:
            self._send_camera(self._vis, self._camera())

    def _send_camera(self, vis, camera: tuple[np.ndarray, np.ndarray]) -> None:
        pos, tgt = camera
        shift = np.eye(4)
        shift[:3, 3] = -tgt
        for node in ("/meshcat", "/Grid", "/Axes"):  # "/meshcat" holds everything kinik draws
            self._call(vis[node].set_transform, shift)
        d = pos - tgt
        # the camera node is turned +90 deg about x (three.js is y-up): world (x, y, z) is local (x, z, -y)
        self._call(vis["/Cameras/default/rotated/<object>"].set_property, "position", [d[0], d[2], -d[1]])

    def _camera(self, q_path: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(position, target) (m): set_camera's, else `frame_camera` of the robot at self.q and along
        q_path (default: the last played path), its markers and its paths."""
        if self._fixed_camera is not None:
            return self._fixed_camera
        if q_path is None and self._last_played is not None:
            q_path = self._last_played[0]
        configurations = [self.q] if q_path is None else []
        if q_path is not None:  # at most _FRAME_SAMPLES of the path, evenly spread, both ends kept
            configurations += list(q_path[np.unique(np.linspace(0, len(q_path) - 1, _FRAME_SAMPLES).round().astype(int))])
        robot_points = np.vstack([self._robot_points(q) for q in configurations])
        points = np.vstack([robot_points, *self._extents.values()])
        extent = float(np.max(points.max(axis=0) - points.min(axis=0)))
        # link origins and meshes' origins are framed: pad them by about a link's radius
        return frame_camera(points, pad=0.02 + 0.06 * extent, view_from=self._view_from)

    def _robot_points(self, q: np.ndarray) -> np.ndarray:
        """Where the robot is at q (m): its joints' origins, its end effector and each visual geometry's origin."""
        model = self.robot.model
        data, gdata = self._frame_data
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, self.robot.frame_id())
        pin.updateGeometryPlacements(model, data, self._visual_model, gdata)
        return np.array([data.oMi[j].translation for j in range(model.njoints)]
                        + [data.oMf[self.robot.frame_id()].translation]
                        + [gdata.oMg[i].translation for i in range(self._visual_model.ngeoms)])

    def _reframe(self) -> None:
        """Send the default camera again (after the scene changed), unless set_camera fixed one."""
        if self._vis is not None and self._fixed_camera is None:
            self._send_camera(self._vis, self._camera())

    # ------------------------------------------------------------------ motion
    @known_options("Viewer.ee_points option")
    @keyword_only("frame")
    def ee_points(self, q_path: Any, *, frame: str | int | None = None) -> np.ndarray:
        """Positions (m) of the end effector (or `frame`) along a path of configurations: (k, 3)."""
        return np.array([self.robot.position(q, frame) for q in self._as_q_path(q_path)])

    def _as_q_path(self, q_path: Any) -> np.ndarray:
        """A (k, nq) array from an array, a list of q, or anything with a `.path` (an IKResult)."""
        if hasattr(q_path, "path") and not isinstance(q_path, np.ndarray):
            q_path = q_path.path
        try:
            arr = np.asarray(q_path, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"a path is a (k, nq) array of configurations, got {type(q_path).__name__}") from None
        if arr.ndim == 1 and arr.shape == (self.robot.nq,):
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.robot.nq or len(arr) == 0:
            raise InvalidInputError(
                f"a path is a (k, nq) array with nq = {self.robot.nq} for robot {self.robot.name!r}, got shape {arr.shape}"
                + (" (a path for the unlocked robot? use robot.reduce(q) per row)" if self.robot.locked else "")
            )
        for i, q in enumerate(arr):
            self.robot.check_q(q, name=f"q_path[{i}]")
        return arr

    @known_options("Viewer.play option")
    @keyword_only("dt")
    def play(self, q_path: Any, *, dt: float = 0.05, scene: Scene | None = None, self_collision: bool = False,
             margin: float = 0.0) -> None:
        """Show each configuration of a path in turn, dt seconds apart (0: as fast as possible).

        q_path: (k, nq) array, or an IKResult (its .path). The path is kept for
        `save_html`. Ctrl-C stops the playback and closes the viewer (its server ends).
        scene, self_collision, margin: as for `show`, at every configuration (the links in collision red).
        """
        self._require_open()
        path = self._as_q_path(q_path)
        dt = _positive(dt, "dt", zero=True)
        if path.shape[0]:  # (the options checked once, on the first configuration, before the playback)
            self.show(path[0], scene=scene, self_collision=self_collision, margin=margin)
        self._last_played = (path, dt)
        self._reframe()  # the camera frames the whole path before it plays
        start = time.monotonic()
        try:
            for i, q in enumerate(path):
                self.show(q, scene=scene, self_collision=self_collision, margin=margin)
                if dt > 0 and self._vis is not None:
                    time.sleep(max(0.0, start + (i + 1) * dt - time.monotonic()))
        except KeyboardInterrupt:
            self.close()
            raise

    def wait(self, seconds: float | None = None) -> None:
        """Keep the server up until Ctrl-C (or `seconds` pass), then close the viewer."""
        self._require_open()
        if seconds is not None:
            seconds = _positive(seconds, "seconds", zero=True)
        try:
            deadline = None if seconds is None else time.monotonic() + seconds
            while deadline is None or time.monotonic() < deadline:
                if self._server is not None and not self._server.alive():
                    raise ViewerError("the meshcat server has ended")
                time.sleep(0.2 if deadline is None else max(0.0, min(0.2, deadline - time.monotonic())))
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    # ------------------------------------------------------------------ export
    @known_options("Viewer.save_html option")
    @keyword_only("dt", "loop")
    def save_html(
        self,
        filename: str | os.PathLike,
        q_path: Any = None,
        *,
        dt: float | None = None,
        loop: bool = False,
    ) -> Path:
        """Write `static_html(q_path, dt, loop)` to `filename`: a self-contained HTML file (no
        network needed) that plays a path of configurations. The file name is checked
        (its folder exists, it can be written) before the scene is built. Returns the file's path.
        """
        self._require_open()
        out = _writable(filename, "filename")
        html = self.static_html(q_path, dt=dt, loop=loop)
        try:
            out.write_text(html, encoding="utf-8")
        except OSError as err:  # e.g. the disk filled up while writing
            raise InvalidInputError(f"cannot write filename {str(out)!r}: {err.strerror or err}") from None
        return out

    @known_options("Viewer.static_html option")
    @keyword_only("dt", "loop")
    def static_html(self, q_path: Any = None, *, dt: float | None = None, loop: bool = False) -> str:
        """The scene as one self-contained HTML page (meshcat's JavaScript and the meshes inline,
        no server or network needed), playing a path of configurations.

        q_path: the path to play (default: the last one played; if none, the current
        pose, still). dt: seconds per configuration (default: the last play's if > 0, else 0.05).
        loop: repeat the animation forever (else it plays once and stays at the end).
        The scene (robot, markers, paths, camera) is rebuilt on a fresh server, so no
        older scene leaks into the page; the default camera frames the whole path.
        """
        self._require_open()
        if q_path is None and self._last_played is not None:
            path, last_dt = self._last_played
        else:
            path = self._as_q_path(self.q if q_path is None else q_path)
            last_dt = 0.05 if self._last_played is None else self._last_played[1]
        dt = (last_dt or 0.05) if dt is None else dt  # a path played at dt = 0 exports at 0.05 s per frame
        dt = _positive(dt, "dt (s per frame of an exported animation)")
        if not isinstance(loop, (bool, np.bool_)):
            raise InvalidInputError(f"loop must be True or False, got {loop!r}")
        server, vis = _Server(), None
        try:
            vis, viz = self._connect(server.zmq_url, server)
            self._call(viz.display, path[0])
            for node, (obj, T) in self._scene.items():
                self._send(vis, node, obj, T)
            for (node, key), value in self._properties.items():
                self._call(vis[node].set_property, key, value)
            self._send_camera(vis, self._camera(path))
            if len(path) > 1:
                anim = self._mc.animation.Animation(default_framerate=1.0 / dt)
                for i, q in enumerate(path):
                    # let Pinocchio place the geometry (its node names, its mesh scaling), but into frame i
                    viz.viewer = anim.at_frame(vis, i)
                    viz.display(q)
                viz.viewer = vis
                self._call(vis.set_animation, anim, play=True, repetitions=(np.inf if loop else 1))
            return self._call(vis.static_html)
        finally:
            if vis is not None:
                vis.window.zmq_socket.close(linger=0)
            server.stop()

    @known_options("Viewer.snapshot option")
    @keyword_only("dt", "loop", "height")
    def snapshot(self, q_path: Any = None, *, dt: float | None = None, loop: bool = False,
                 height: int = 400) -> _Inline:
        """The self-contained scene (`static_html`) in an iframe, for Jupyter: shown inline as a
        cell's last expression, it needs no server, so it stays in a saved notebook and plays offline.
        height: the iframe's height (pixels)."""
        if isinstance(height, (bool, np.bool_)) or not isinstance(height, (int, np.integer)) or height < 50:
            raise InvalidInputError(f"height must be an int >= 50 (pixels), got {height!r}")
        return _Inline(_iframe(int(height), srcdoc=self.static_html(q_path, dt=dt, loop=loop)))

    def _repr_html_(self) -> str:
        """Jupyter's inline display: an iframe on the live page (served), else the self-contained scene."""
        if self._closed:
            return f"<pre>{html_escape(repr(self))}</pre>"
        if self._vis is not None:
            return _iframe(400, src=self.url)
        return _iframe(400, srcdoc=self.static_html())

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Disconnect, and end the server if this viewer started it. Idempotent."""
        atexit.unregister(self.close)
        self._closed = True
        if self._vis is not None:
            with contextlib.suppress(Exception):
                self._vis.window.zmq_socket.close(linger=0)
        self._vis = self._viz = None
        if self._server is not None:
            self._server.stop()

    def __enter__(self) -> "Viewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else (self.url or "not serving")
        return f"Viewer({self.robot.name!r}, {state})"


# ---------------------------------------------------------------------------- scenes

#: colours of the methods' travelled paths in the paper scene (shades of blue)
PATH_BLUES = [0x1E63D6, 0x0D2F7A, 0x64A8F0, 0x3F8FD2, 0x123E9C, 0x8CC4F7]


def paper_scene(viewer: Viewer, runs: Sequence[Any], q0: Any, target: Sequence[float],
                plane: bool = False, substeps: int = 10, hold: int = 20) -> np.ndarray:
    """Draw the papers' experiment in `viewer` and return the path of configurations to play.

    runs: `kinik.paper.run(...)` results (.method, .result.path in the viewer's
    robot's q, or in its parent's q when the viewer shows a locked robot).
    Draws the target (red sphere), the straight start-target line (green), each
    method's travelled end-effector path (a shade of blue, a dot per iterate) and,
    if `plane`, the plane y = the start's y. The returned path plays the methods one
    after the other: `substeps` frames from one iterate to the next (interpolated
    in joint space), then the last iterate held for `hold` frames.
    """
    robot = viewer.robot
    q_start = _to_viewer_q(robot, q0)
    start, goal = robot.position(q_start), np.asarray(target, dtype=float)
    viewer.show_target(goal, name="target", color="red", size=0.16)  # a sphere of radius 4 cm
    viewer.show_path([start, goal], color="green", name="straight")
    if plane:
        viewer.show_plane((0.0, 1.0, 0.0), start[1], center=(start + goal) / 2, size=1.0)
    frames = [q_start[None, :]]
    for i, run in enumerate(runs):
        iterates = np.array([_to_viewer_q(robot, q) for q in run.result.path])
        viewer.show_path(viewer.ee_points(iterates), color=PATH_BLUES[i % len(PATH_BLUES)], name=str(run.method), dots=True)
        for a, b in zip(iterates[:-1], iterates[1:]):
            frames.append([pin.interpolate(robot.model, a, b, t) for t in np.arange(1, substeps + 1) / substeps])
        frames.append(np.repeat(iterates[-1:], hold, axis=0))
        if i + 1 < len(runs):  # back to the start for the next method
            frames.append(np.repeat(q_start[None, :], hold // 2, axis=0))
    # the default camera frames the arm along the path, the markers and the paths; seen from +x, where the
    # free paths spread out, or (with the plane) from the front-right, where the plane's paths do
    if viewer._fixed_camera is None:  # a camera the caller put somewhere stays there
        viewer.set_camera(view_from=(1.0, -0.6, 0.5) if plane else (1.0, 0.3, 0.5))
    return np.vstack(frames)


def _to_viewer_q(robot: Robot, q: Any) -> np.ndarray:
    """q for `robot`: as is, or reduced if `robot` is locked and q is its parent's."""
    q = np.asarray(q, dtype=float)
    if q.shape == (robot.nq,):
        return q
    if robot.parent is not None and q.shape == (robot.parent.nq,):
        return robot.reduce(q)
    raise InvalidInputError(f"configuration of size {q.size} does not fit robot {robot.name!r} (nq = {robot.nq})")


def save_reachability_html(robot: Robot, m, path: str | os.PathLike, q: np.ndarray | None = None,
                           cut: bool = True) -> Path:
    """A self-contained HTML file (plays offline): the robot at q (default its neutral) and the
    `kinik.ReachabilityMap` m as a point cloud (cut: only the half y >= the base's y, so the inside shows),
    seen from -y. Starts a meshcat server for the export and stops it. Returns the file's path."""
    viewer = Viewer(robot, serve=False, verbose=False)
    try:
        if q is not None:
            viewer.show(q)
        viewer.show_reachability(m, where=(m.centers[:, 1] >= m.sphere_center[1] - 1e-9) if cut else None)
        c, r = m.sphere_center, min(m.sphere_radius, float(np.max(m.bounds[1] - m.bounds[0])) / 2)
        view = np.array([0.55, -0.75, 0.35])  # from -y (facing the cut), a little from +x and above
        viewer.set_camera(position=c + 2.3 * r * view / np.linalg.norm(view), target=c)
        return viewer.save_html(path)
    finally:
        viewer.close()
