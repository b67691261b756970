"""The `kinik` command.

    kinik paper [--plane | --free] [--broken joint_3=0.4] [--out DIR] [--json]
    kinik urdf robots/kinova_j2n6s300.toml -o out.urdf
    kinik view ROBOT [--paper] [--broken ...] [--plane] [--html FILE]
    kinik reach ROBOT [--resolution 0.05] [--orientations K] [--out DIR] [--workers N] [--scheduler ADDRESS]
    kinik solve ROBOT --targets FILE --out FILE.npz [--workers N] [--scheduler ADDRESS]
    kinik robots
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Sequence

from .errors import KinikError, OutputPathError

__all__ = ["main"]


def _joint_value(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected JOINT=ANGLE (rad), e.g. joint_3=0.4; got {text!r}") from None


def _check_output_file(path: str) -> None:
    """OutputPathError unless `path` can be written as a file (checked before any work is done).

    Opening is the one test that works for every case (a folder, a missing parent,
    /proc, a read-only mount, and root, for whom os.access says yes to everything);
    a file this check creates is removed again.
    """
    target = Path(path)
    if target.is_dir():
        raise OutputPathError(f"cannot write {path!r}: it is a folder; give a file name")
    existed = target.exists()
    try:
        with open(target, "a", encoding="utf-8"):
            pass
    except OSError as err:
        raise OutputPathError(f"cannot write {path!r}: {err.strerror or err}") from None
    if not existed:
        target.unlink()


def _check_output_dir(path: str) -> None:
    """OutputPathError unless `path` is, or can be made, a writable folder (nothing is created)."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise OutputPathError(f"cannot write plots into {path!r}: it is a file, not a folder")
    existing = target
    while not existing.exists():  # the nearest existing ancestor must be a writable folder
        existing = existing.parent
    if not existing.is_dir():
        raise OutputPathError(f"cannot make the folder {path!r}: {str(existing)!r} is a file")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as err:
        raise OutputPathError(f"cannot write plots into {path!r}: {err.strerror or err} in {str(existing)!r}") from None


def _cmd_paper(args) -> int:
    from . import paper

    if not args.json:  # plots go to --out: check it before solving
        _check_output_dir(args.out)
    plane = None if args.plane == "both" else args.plane == "plane"
    runs = paper.run(plane=plane, broken=dict(args.broken or []), tol=args.tol)
    if args.json:
        print(paper.to_json(runs))
        return 0
    print("The papers' experiment: Kinova j2n6s300, q0 = [0, 2.9, 1.3, 4.2, 1.4, 0] rad -> target (-0.2, 0.6, 0.4) m")
    print(paper.table(runs))
    tracked = None
    if any(r.plane for r in runs):  # the paper's figures also show the straight line tracked on the plane
        traj = paper.track_line(runs[0].c, broken=dict(args.broken or []))
        tracked = {f"tracked line ({len(traj.positions) - 1} segments)": traj.positions}
    try:
        files = paper.plot(runs, args.out, tracked=tracked)
        print("plots: " + ", ".join(str(f) for f in files))
    except ImportError as err:
        print(f"plots skipped: {err}")
    except OSError as err:  # the folder changed since it was checked
        raise OutputPathError(f"cannot write plots into {args.out!r}: {err.strerror or err}") from None
    return 0


def _cmd_urdf(args) -> int:
    from .dh import dh_to_urdf, load_dh

    to_file = args.output not in (None, "-")
    if to_file:
        _check_output_file(args.output)
    text = dh_to_urdf(load_dh(args.table))
    if not to_file:
        sys.stdout.write(text)
        return 0
    try:
        with open(args.output, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as err:
        raise OutputPathError(f"cannot write {args.output!r}: {err.strerror or err}") from None
    print(f"wrote {args.output}")
    return 0


def _cmd_view(args) -> int:
    try:
        from .viewer import view_command
    except ImportError as err:
        print(err, file=sys.stderr)
        return 2
    return view_command(args.robot, paper=args.paper, broken=dict(args.broken or []) or None, plane=args.plane,
                        html=args.html, dt=args.dt)


def _cmd_reach(args) -> int:
    """The reachability map of a robot: reachability.npz, .png (slices) and .html (meshcat) in args.out."""
    import time
    from pathlib import Path

    from .loading import load
    from .reachmap import reachability

    robot = load(args.robot)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    client = executor = None
    if args.scheduler:  # a Dask cluster runs the solves (pip install distributed)
        try:
            from distributed import Client
        except ImportError as err:
            print(f"kinik: error: --scheduler needs Dask's distributed ({err}): pip install distributed", file=sys.stderr)
            return 2
        client = executor = Client(args.scheduler)  # solve_many maps its chunks over the cluster
    try:
        start = time.perf_counter()
        m = reachability(robot, resolution=args.resolution, orientations=args.orientations, workers=args.workers,
                         executor=executor, progress=not args.quiet)
        wall = time.perf_counter() - start
    finally:
        if client is not None:
            client.close()
    files = [m.save(out / "reachability.npz")]
    fig = m.plot()
    fig.savefig(out / "reachability.png", dpi=110)
    files.append(out / "reachability.png")
    try:
        from .reachmap import save_reachability_html

        files.append(save_reachability_html(robot, m, out / "reachability.html"))
    except ImportError as err:
        print(f"reachability.html skipped: {err}")
    inside = (((m.centers - m.sphere_center) ** 2).sum(axis=1) <= m.sphere_radius ** 2).sum()
    reach = m.index > 0
    print(f"{robot.name}: {m.index.size} voxels of {m.resolution:g} m ({inside} in the reach sphere, "
          f"{m.solves} solves), {100 * reach.mean():.1f} % reachable, mean index "
          f"{m.index[reach].mean() if reach.any() else 0.0:.3f} (over the reachable), {wall:.2f} s")
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def _cmd_solve(args) -> int:
    from .batch import solve_command

    return solve_command(args.robot, args.targets, args.out, workers=args.workers, scheduler=args.scheduler,
                         method=args.method, tol=args.tol, restarts=args.restarts)


def _cmd_robots(args) -> int:
    from .loading import available_robots

    print("\n".join(available_robots()))
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kinik", description="Robot-arm kinematics and IK on Pinocchio.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("paper", help="the papers' experiment: Newton vs Gauss-Newton (and more) on the Kinova")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--plane", dest="plane", action="store_const", const="plane", default="both",
                       help="only the runs constrained to the plane y = c")
    group.add_argument("--free", dest="plane", action="store_const", const="free", help="only the unconstrained runs")
    p.add_argument("--broken", type=_joint_value, action="append", metavar="JOINT=ANGLE",
                   help="lock a joint at an angle (rad); repeat for several")
    p.add_argument("--tol", type=float, default=1e-3, help="tolerance on the distance (m); the paper's: 0.001")
    p.add_argument("--out", default="kinik-out", help="folder for the plots (default: kinik-out)")
    p.add_argument("--json", action="store_true", help="print the results as JSON, no table or plots")
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser("urdf", help="a URDF from a DH table (.toml)")
    p.add_argument("table", help="DH table file, e.g. robots/kinova_j2n6s300.toml")
    p.add_argument("-o", "--output", help="output file (default: standard output)")
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("view", help="show a robot in the browser (meshcat; pip install 'kinik[viewer]')")
    p.add_argument("robot", help="a name from `kinik robots`, or a .urdf / .toml path")
    p.add_argument("--paper", action="store_true", help="play the papers' experiment")
    p.add_argument("--broken", type=_joint_value, action="append", metavar="JOINT=ANGLE")
    p.add_argument("--plane", action="store_true", help="with --paper: the runs on the plane y = c")
    p.add_argument("--html", help="write a self-contained HTML file instead of serving")
    p.add_argument("--dt", type=float, default=0.05, help="seconds per frame")
    p.set_defaults(func=_cmd_view)

    p = sub.add_parser("reach", help="a reachability map: where the end effector reaches (npz, png, html)")
    p.add_argument("robot", help="a name from `kinik robots`, or a .urdf / .toml path")
    p.add_argument("--resolution", type=float, default=0.05, help="voxel edge (m; default 0.05)")
    p.add_argument("--orientations", type=int, default=0, metavar="K",
                   help="orientations tried per voxel (default 0: a position map)")
    p.add_argument("--out", default="kinik-out", help="folder for the files (default: kinik-out)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="solver threads (default: solve_many's)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler to run the solves on (tcp://...)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_reach)

    p = sub.add_parser("solve", help="IK for many targets from a file (kinik.solve_many) -> .npz")
    p.add_argument("robot", help="a name from `kinik robots`, or a .urdf / .toml path")
    p.add_argument("--targets", required=True, metavar="FILE",
                   help=".npy ((N, 4, 4), (N, 3) or (N, 7)) or .csv: x y z [qx qy qz qw] per line (m)")
    p.add_argument("--out", required=True, metavar="FILE.npz", help="where to write the BatchResult")
    p.add_argument("--workers", type=int, help="threads (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://host:8786 (pip install 'kinik[dask]')")
    p.add_argument("--method", default="levenberg-marquardt")
    p.add_argument("--tol", type=float, default=1e-6)
    p.add_argument("--restarts", type=int, default=20)
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("robots", help="list the robot names `kinik.load` knows")
    p.set_defaults(func=_cmd_robots)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except KinikError as err:
        print(f"kinik: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
