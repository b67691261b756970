"""A broken joint in the browser: the Kinova j2n6s300 with joint_3 stuck, reaching a target.

    python examples/view_broken_arm.py                      # served on 127.0.0.1 until Ctrl-C
    python examples/view_broken_arm.py --html broken.html   # a file that plays offline

The arm is the reduced model (`robot.lock`): five joints move, joint_3 stays at
1.3 rad (its angle in the papers' start posture). Levenberg-Marquardt brings the
end effector from the start to a target the five joints can reach; the viewer plays
the iterates and draws the straight start-target line (green) and the travelled
path (blue, a dot per iterate). Needs the viewer extra: pip install -e ".[viewer]".
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

import kinik
from kinik.viewer import Viewer

Q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])  # the papers' start posture (rad)
BROKEN = {"joint_3": 1.3}  # joint_3 stuck at 1.3 rad


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--html", metavar="FILE", help="write a self-contained HTML file instead of serving")
    parser.add_argument("--seconds", type=float, default=None, help="serve this long (default: until Ctrl-C)")
    args = parser.parse_args(argv)

    robot = kinik.load("kinova_j2n6s300")
    arm = robot.lock(BROKEN)  # the reduced robot: 5 joints, q of size 5
    target = robot.position([0.6, 3.5, 1.3, 3.0, 2.0, 0.0])  # made with joint_3 = 1.3: reachable
    res = kinik.solve(arm, target, q0=arm.reduce(Q0), residual="position", record_path=True)
    print(f"joint_3 broken at {BROKEN['joint_3']} rad: {res.iterations} iterations, "
          f"|dp| = {res.position_error:.1e} m, {res.message}")

    # 8 frames between iterates (interpolated in joint space), so the motion is visible
    frames = [res.path[:1]] + [[pin.interpolate(arm.model, a, b, t) for t in np.arange(1, 9) / 8]
                               for a, b in zip(res.path[:-1], res.path[1:])]
    q_path = np.vstack(frames)
    with Viewer(arm, serve=args.html is None) as viewer:
        viewer.show_target(target, name="target")
        viewer.show_path([arm.position(res.path[0]), target], color="green", name="straight")
        viewer.show_path(viewer.ee_points(res.path), color="blue", name="travelled", dots=True)
        viewer.play(q_path, dt=0.05)
        if args.html:
            out = viewer.save_html(args.html)
            print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB): open it in a browser")
        else:
            viewer.wait(args.seconds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
