"""Make the README's pictures in docs/: the viewer's paper scene, the Panda in a work cell and every branch
of a UR5 pose (headless Chromium), and the convergence plots of `kinik paper` (matplotlib).

    python docs/make_pictures.py                  # every picture
    python docs/make_pictures.py workcell         # some of them: paper, plots, workcell, ghosts

paper: viewer_paper.png; plots: residuals.png and convergence_order.png; workcell: workcell.png;
ghosts: ghosts.png.
Needs the plot and viewer extras and Debian's chromium (apt-get install chromium); Chromium
renders meshcat's WebGL in software (SwiftShader), an exported page over file:// every time.
"""

from __future__ import annotations

import argparse
import functools
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import kinik
from kinik import paper
from kinik.viewer import Viewer, paper_scene

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # (the benchmark's work cells: bench/collisions.py)


def screenshot(html: Path, png: Path, size: tuple[int, int] = (1200, 800)) -> None:
    """Headless Chromium's screenshot of a file:// page, offline, WebGL through SwiftShader."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
             "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
             "--virtual-time-budget=10000", "--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=127.0.0.1:9",
             f"--screenshot={png}", html.resolve().as_uri()],
            capture_output=True, timeout=300, check=True,
        )


@functools.cache
def paper_runs() -> list[paper.PaperRun]:
    """The papers' experiment, solved once for the pictures that show it."""
    return paper.run()


def viewer_paper() -> list[Path]:
    """viewer_paper.png: every method's unconstrained path, the arm at Gauss-Newton's last iterate."""
    free_runs = [r for r in paper_runs() if not r.plane]
    robot = kinik.load("kinova_j2n6s300")
    with tempfile.TemporaryDirectory() as tmp:
        v = Viewer(robot, serve=False)
        paper_scene(v, free_runs, paper.Q0, paper.TARGET)  # the markers, the paths, the camera's direction
        gn = next(r for r in free_runs if r.method == "gauss-newton")
        # a still (an animation would make Chromium render every frame in software): the arm at
        # Gauss-Newton's answer, the default camera framing it with the markers and the paths
        screenshot(v.save_html(Path(tmp) / "paper.html", q_path=[gn.result.q]), DOCS / "viewer_paper.png")
    return [DOCS / "viewer_paper.png"]


def plots() -> list[Path]:
    """residuals.png and convergence_order.png, as `kinik paper` writes them."""
    names = ("residuals.png", "convergence_order.png")
    out = Path(tempfile.mkdtemp())
    for f in paper.plot(paper_runs(), out):
        if f.name in names:
            shutil.copy(f, DOCS / f.name)
    shutil.rmtree(out)
    return [DOCS / n for n in names]


#: the Panda's ready pose (rad), the start of the workcell picture's solve
PANDA_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: the clearance the workcell picture's answer keeps from the obstacles and from itself (m)
WORKCELL_MARGIN = 0.01
#: the workcell picture's obstacles: (colour, opacity) of the table, the shelf's boards (wood) and the boxes
WORKCELL_COLORS = {"table": ("#d8d8d8", 0.35), "shelf": ("#a0703c", 0.85), "boxes": ("#5a7fa8", 0.55)}


def _workcell_part(obstacle: str) -> str:
    """The part of `panda_cell` an obstacle (by name) belongs to: "table", "shelf" or "boxes"."""
    return "table" if obstacle == "table" else "shelf" if obstacle.startswith("shelf") else "boxes"


def workcell() -> list[Path]:
    """workcell.png: the Panda in the benchmark's work cell (`bench.collisions.panda_cell(0)`: a table, a
    shelf of two boards, random boxes), its gripper between the shelf's boards at a collision-free answer."""
    from bench.collisions import panda_cell

    robot, scene = kinik.load("panda"), panda_cell(0)
    # the gripper pointing into the shelf (+x), tilted 15 degrees down, its fingers closing across it (along y);
    # the boards' gap is z 0.31-0.64 m, their front edge at x = 0.45 m: a few depths and heights, the first
    # answer clear of everything by the margin is kept
    tilt = np.radians(15.0)
    c, s = np.cos(tilt), np.sin(tilt)
    R = np.array([[s, 0.0, c], [0.0, -1.0, 0.0], [c, 0.0, -s]])  # columns: the gripper's x, y, z (its approach)
    for p in ((0.65, 0.0, 0.48), (0.6, 0.0, 0.48), (0.6, -0.1, 0.45), (0.55, 0.0, 0.45)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        res = kinik.solve(robot, T, q0=PANDA_READY, scene=scene, self_collision=True, margin=WORKCELL_MARGIN)
        if res.success:
            break
    else:
        raise RuntimeError(f"no collision-free answer between the shelf's boards: {res.message}")
    with tempfile.TemporaryDirectory() as tmp:
        v = Viewer(robot, serve=False)
        # the links in collision would be red (none are: the solve's success says so, the viewer checks again)
        v.show(res.q, scene=scene, self_collision=True, margin=WORKCELL_MARGIN)
        assert not v.collisions, v.collisions
        # the obstacles drawn again, a colour per part (WORKCELL_COLORS)
        v.delete("scene")
        for part, (color, opacity) in WORKCELL_COLORS.items():
            shapes = [shape for name, shape in zip(scene.names, scene.shapes) if _workcell_part(name) == part]
            v.show_scene(kinik.Scene(shapes), name=part, color=color, opacity=opacity)
        v.show_target(T, size=0.1)  # a triad: the gripper's x (red), y (green) and approach z (blue)
        v.show_grid(False)  # (the table is the ground)
        # from the front right, a little above the gap: the arm in profile, the gripper between the boards;
        # the box nearest the camera stays left of the arm
        v.set_camera((1.1, -0.95, 0.7), (0.36, 0.0, 0.4))
        screenshot(v.save_html(Path(tmp) / "workcell.html"), DOCS / "workcell.png")
    return [DOCS / "workcell.png"]


#: the ghosts picture's target: the UR5's tool pointing along +x (its columns: the tool's x, y, z), in front of
#: the base and above it (m)
GHOSTS_TARGET = np.array([[0.0, 0.0, 1.0, 0.5], [0.0, -1.0, 0.0, -0.1], [1.0, 0.0, 0.0, 0.45], [0.0, 0.0, 0.0, 1.0]])


def ghosts() -> list[Path]:
    """ghosts.png: every branch of one UR5 pose (`kinik.solve_all`), the arm at the one nearest its neutral
    configuration and the seven others as ghosts (`Viewer.show_ghosts`), the target's triad."""
    robot = kinik.load("ur5")
    # a generous bound: on a fresh install the kernel is still compiling and the search runs on the Pinocchio path
    sols = kinik.solve_all(robot, GHOSTS_TARGET, q0=robot.neutral(), timeout=2.0)
    if len(sols) != 8:
        raise RuntimeError(f"the UR5 has 8 branches for this pose, solve_all found {len(sols)}")
    with tempfile.TemporaryDirectory() as tmp:
        v = Viewer(robot, serve=False)
        v.show(sols.q[0])
        v.show_ghosts(sols.q[1:], opacity=0.5)  # (half opaque: the links behind one another still read as arms)
        v.show_target(GHOSTS_TARGET, size=0.15)
        v.show_grid(False)
        # from the side of the arm's plane (-y), a little behind the base (-x) and above: the branches' upper arms
        # and forearms draw the edges of a box (a shoulder flip's links just behind those of its pair)
        v.set_camera(view_from=(-0.35, -1.0, 0.5))
        screenshot(v.save_html(Path(tmp) / "ghosts.html"), DOCS / "ghosts.png")
    return [DOCS / "ghosts.png"]


#: the pictures by name, each a function that writes its files and returns their paths
PICTURES = {"paper": viewer_paper, "plots": plots, "workcell": workcell, "ghosts": ghosts}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pictures", nargs="*", metavar="PICTURE",
                        help=f"the pictures to make: {', '.join(PICTURES)} (default: every one)")
    names = parser.parse_args(argv).pictures or list(PICTURES)
    unknown = [n for n in names if n not in PICTURES]
    if unknown:
        parser.error(f"unknown picture {', '.join(map(repr, unknown))}; the pictures: {', '.join(PICTURES)}")
    written = [f for name in PICTURES if name in names for f in PICTURES[name]()]
    print("wrote", ", ".join(str(f) for f in written))


if __name__ == "__main__":
    main()
