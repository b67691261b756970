"""Show any robot in the browser: a kinik name, an example-robot-data name, or a URDF path.

    python examples/view_robot.py                    # the Panda, served on 127.0.0.1 until Ctrl-C
    python examples/view_robot.py ur5 --seconds 30   # serve for 30 s
    python examples/view_robot.py my_arm.urdf --html my_arm.html   # a file that plays offline

The arm sweeps from its neutral pose to a random pose and back; the random pose's
end-effector frame is marked (a triad) and the end effector's path drawn (blue).
Needs the viewer extra: pip install -e ".[viewer]".
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

import kinik
from kinik.viewer import Viewer


def sweep(robot: kinik.Robot, frames: int = 80, seed: int = 1) -> np.ndarray:
    """neutral -> a random configuration -> neutral, smooth in joint space: (frames, nq)."""
    q0, q1 = robot.neutral(), robot.random_configuration(seed)
    s = (1 - np.cos(np.linspace(0.0, 2 * np.pi, frames))) / 2  # 0 -> 1 -> 0
    return np.array([pin.interpolate(robot.model, q0, q1, t) for t in s])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", nargs="?", default="panda", help="a name (kinik.available_robots()) or a .urdf path")
    parser.add_argument("--html", metavar="FILE", help="write a self-contained HTML file instead of serving")
    parser.add_argument("--seconds", type=float, default=None, help="serve this long (default: until Ctrl-C)")
    args = parser.parse_args(argv)

    robot = kinik.load(args.robot)
    q_path = sweep(robot)
    with Viewer(robot, serve=args.html is None) as viewer:
        viewer.show_target(robot.fk(q_path[len(q_path) // 2]), name="random pose")
        viewer.show_path(viewer.ee_points(q_path), color="blue")
        viewer.play(q_path, dt=0.04)
        if args.html:
            out = viewer.save_html(args.html, loop=True)
            print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB): open it in a browser")
        else:
            viewer.wait(args.seconds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
