"""The `kinik` command (all of kinik's command-line code: parsing, file readers, output checks).

    kinik paper [--plane | --free] [--broken joint_3=0.4] [--out DIR] [--json] [--force]
    kinik urdf robots/kinova_j2n6s300.toml -o out.urdf [--force]
    kinik view ROBOT [--paper] [--broken ...] [--plane] [--scene FILE.urdf] [--html FILE] [--force]
    kinik reach ROBOT [--resolution 0.05] [--orientations K] [--out DIR] [--workers N] [--scheduler ADDRESS] [--force]
    kinik solve ROBOT --targets FILE --out FILE.npz [--workers N] [--scheduler ADDRESS] [--force]
    kinik robots

Every error kinik raises on purpose (a KinikError) is one line on stderr, ``kinik: error: ...``, and exit
code 2. Every output path is checked before any work is done: its folder exists and can be written, it is
not a folder where a file goes, and an existing file is overwritten only with --force.
"""

from __future__ import annotations

import argparse
import csv
import inspect
import io
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from . import batch
from .errors import BatchError, InvalidInputError, KinikError, OutputPathError
from .paper import PAPER_TOL

__all__ = ["main", "load_targets", "solve_command", "view_command"]

#: solve_many's defaults, which `kinik solve`'s options take
_SOLVE_MANY_DEFAULTS = {name: param.default for name, param in inspect.signature(batch.solve_many).parameters.items()}
#: the columns of a targets CSV, by count: positions (m), or poses with a unit quaternion (scalar last)
CSV_COLUMNS = {3: ("x", "y", "z"), 7: ("x", "y", "z", "qx", "qy", "qz", "qw")}
_CSV_SHAPES = "expected N rows of x,y,z (positions, m) or x,y,z,qx,qy,qz,qw (poses)"
#: the files `kinik reach` writes into its --out folder
REACH_FILES = ("reachability.npz", "reachability.png", "reachability.html")


def _joint_value(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected JOINT=ANGLE (rad), e.g. joint_3=0.4; got {text!r}") from None


# ----------------------------------------------------------------------------- output paths
def _check_output_file(path: str | os.PathLike, *, force: bool = False) -> Path:
    """`path` as a Path; OutputPathError unless it can be written as a file (checked before any work is done):
    not a folder, in a folder that exists, writable, and not an existing file unless `force`.

    Opening is the one test that works for every case (a missing parent, /proc, a read-only mount, and
    root, for whom os.access says yes to everything); a file this check creates is removed again.
    """
    target = Path(path)
    if target.is_dir():
        raise OutputPathError(f"cannot write {str(path)!r}: it is a folder; give a file name")
    existed = target.exists()
    if existed and not force:
        raise OutputPathError(f"cannot write {str(path)!r}: the file exists; give --force to overwrite it")
    try:
        with open(target, "a", encoding="utf-8"):  # (appending: an existing file is unchanged until the real write)
            pass
    except OSError as err:
        parent = target.parent
        why = ""
        if not parent.exists():
            why = f" (the folder {str(parent)!r} does not exist)"
        elif not parent.is_dir():
            why = f" ({str(parent)!r} is a file, not a folder)"
        raise OutputPathError(f"cannot write {str(path)!r}: {err.strerror or err}{why}") from None
    if not existed:
        target.unlink()
    return target


def _check_output_dir(path: str | os.PathLike, files: Iterable[str] = (), *, force: bool = False,
                      what: str = "files") -> Path:
    """`path` as a Path; OutputPathError unless it is, or can be made, a writable folder and each of `files`
    in it can be written (not a folder; an existing one only with `force`). Nothing is created."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise OutputPathError(f"cannot write {what} into {str(path)!r}: it is a file, not a folder")
    existing = target
    while not existing.exists():  # the nearest existing ancestor must be a writable folder
        existing = existing.parent
    if not existing.is_dir():
        raise OutputPathError(f"cannot make the folder {str(path)!r}: {str(existing)!r} is a file")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as err:
        raise OutputPathError(f"cannot write {what} into {str(path)!r}: {err.strerror or err} in "
                             f"{str(existing)!r}") from None
    if target.is_dir():
        for name in files:
            if (target / name).exists():
                _check_output_file(target / name, force=force)
    return target


def _write_failed(path, err: OSError) -> OutputPathError:
    """The error for a write that failed after the checks (the disk filled up, the folder went away)."""
    return OutputPathError(f"cannot write {str(path)!r}: {err.strerror or err}")


# ----------------------------------------------------------------------------- targets files
def load_targets(path: str | os.PathLike) -> np.ndarray:
    """Targets from a file: .npy of shape (N, 4, 4), (N, 3) or (N, 7), or .csv with columns x,y,z (positions, m)
    or x,y,z,qx,qy,qz,qw (poses; the quaternion Hamilton, scalar last, normalised, refused unless |q| is within
    1e-3 of 1). Returns (N, 4, 4) poses or (N, 3) positions (solve_many checks every row).

    A CSV may start with a header naming exactly those columns (any case, a UTF-8 BOM allowed); blank lines
    and lines starting with # are skipped. Refused, naming the line: a field that is not a number (a first
    line with digits in it is a row, a typo in it an error, never a header to skip), a header of other
    names, rows of different lengths, NaN or inf.
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"targets file {str(path)!r} does not exist")
    lines = None
    if path.suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise InvalidInputError(f"cannot read {path} as a .npy array: {err}") from None
    elif path.suffix == ".csv":
        arr, lines = read_csv_targets(path)
    else:
        raise InvalidInputError(f"targets file {path.name!r}: expected a .npy or .csv file")
    if arr.ndim == 2 and arr.shape[1] == 7:
        return _poses_from_quaternions(arr, path.name, lines)
    if (arr.ndim == 2 and arr.shape[1] == 3) or (arr.ndim == 3 and arr.shape[1:] == (4, 4)):
        return arr
    raise InvalidInputError(f"{path.name}: {_CSV_SHAPES}, or an (N, 4, 4) array; got shape {arr.shape}")


def read_csv_targets(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(rows (N, 3) or (N, 7), the file's line number of each row) from a targets CSV (see `load_targets`);
    InvalidInputError naming the line of the first thing that is wrong."""
    path = Path(path)
    name = path.name
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")  # (a BOM, as spreadsheet programs write it, is dropped)
    except UnicodeDecodeError as err:
        raise InvalidInputError(f"cannot read {name}: not UTF-8 text (byte 0x{data[err.start]:02x} at offset "
                                f"{err.start})") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    rows: list[list[float]] = []
    lines: list[int] = []
    header = width_line = None  # the header's line; the line that set the row length
    width = None
    try:
        for fields in reader:
            line = reader.line_num
            fields = [f.strip() for f in fields]
            if not any(fields) or fields[0].startswith("#"):
                continue
            if not rows and header is None and not any(c.isdigit() for f in fields for c in f):  # words: a header
                if tuple(f.lower() for f in fields) not in CSV_COLUMNS.values():
                    raise InvalidInputError(
                        f"cannot read {name}: line {line}: {','.join(fields)!r} is not a header of the columns; "
                        f"{_CSV_SHAPES}, optionally under a header line naming them")
                header, width, width_line = line, len(fields), line
                continue
            if width is None:
                if len(fields) not in CSV_COLUMNS:
                    raise InvalidInputError(f"cannot read {name}: line {line} has {len(fields)} columns; {_CSV_SHAPES}"
                                            f"{_separator_hint(fields)}")
                width, width_line = len(fields), line
            elif len(fields) != width:
                first = "the header" if width_line == header else "the first row"
                raise InvalidInputError(f"cannot read {name}: line {line} has {len(fields)} columns, {first} (line "
                                        f"{width_line}) has {width}: every row must have the same columns")
            values = []
            for k, field in enumerate(fields):
                try:
                    values.append(float(field))
                except ValueError:
                    raise InvalidInputError(
                        f"cannot read {name}: line {line}: column {k + 1} ({CSV_COLUMNS[width][k]}) {field!r} is "
                        f"not a number{_separator_hint([field])}") from None
            if not np.isfinite(values).all():
                raise InvalidInputError(f"{name} line {line}: row {len(rows)} has NaN or inf entries: {values}")
            rows.append(values)
            lines.append(line)
    except csv.Error as err:
        raise InvalidInputError(f"cannot read {name}: line {reader.line_num}: {err}") from None
    if not rows:
        raise InvalidInputError(f"{name} has no targets: {_CSV_SHAPES}")
    return np.array(rows, dtype=np.float64), np.array(lines)


def _separator_hint(fields: Sequence[str]) -> str:
    if any(sep in f for f in fields for sep in (";", "\t", " ")):
        return " (columns are separated by commas)"
    return ""


def _poses_from_quaternions(rows: np.ndarray, name: str, lines: np.ndarray | None = None) -> np.ndarray:
    """(N, 4, 4) from rows x y z qx qy qz qw (Hamilton, scalar last, as ROS and pinocchio.Quaternion(w, x, y, z)):
    R = I + 2 w [v]x + 2 [v]x^2 of the normalised quaternion (v, w); `lines`: each row's line in the file."""
    def where(i: int) -> str:
        return f"{name} line {lines[i]}:" if lines is not None else f"{name}:"

    finite = np.isfinite(rows).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        raise InvalidInputError(f"{where(i)} row {i} has NaN or inf entries: {rows[i].tolist()}")
    norm = np.linalg.norm(rows[:, 3:], axis=1)
    bad = np.abs(norm - 1.0) > 1e-3
    if bad.any():
        i = int(np.argmax(bad))
        raise InvalidInputError(f"{where(i)} row {i}'s quaternion (qx qy qz qw) = {rows[i, 3:].tolist()} is not a "
                                f"unit quaternion (norm {norm[i]:.6g})")
    x, y, z, w = (rows[:, 3 + k] / norm for k in range(4))
    T = np.zeros((len(rows), 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    T[:, 2, 0], T[:, 2, 1], T[:, 2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    T[:, :3, 3] = rows[:, :3]
    T[:, 3, 3] = 1.0
    return T


def _dask_client(scheduler: str):
    """A dask.distributed Client connected to `scheduler`; InvalidInputError if Dask is missing or it does not answer."""
    try:
        from distributed import Client
    except ImportError:
        raise InvalidInputError("--scheduler needs Dask: pip install 'kinik[dask]'") from None
    try:
        return Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as err:
        raise InvalidInputError(f"cannot connect to the Dask scheduler {scheduler!r}: {err}") from None


# ----------------------------------------------------------------------------- the commands
def _cmd_paper(args) -> int:
    from . import paper

    plane = None if args.plane == "both" else args.plane == "plane"
    if not args.json:  # plots go to --out: checked before solving
        _check_output_dir(args.out, paper.plot_files(plane), force=args.force, what="plots")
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
        _check_output_file(args.output, force=args.force)
    text = dh_to_urdf(load_dh(args.table))
    if not to_file:
        sys.stdout.write(text)
        return 0
    try:
        with open(args.output, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as err:
        raise _write_failed(args.output, err) from None
    print(f"wrote {args.output}")
    return 0


def view_command(
    robot: str,
    *,
    paper: bool = False,
    broken: Mapping[str, float] | None = None,
    plane: bool = False,
    html: str | None = None,
    dt: float = 0.05,
    force: bool = False,
    scene: str | os.PathLike | None = None,
) -> int:
    """`kinik view ROBOT [--paper] [--broken J=V ...] [--plane] [--scene FILE.urdf] [--html FILE] [--force]`;
    returns the exit code.

    robot: a built-in or example-robot-data name, or a URDF / DH .toml path.
    paper: play the papers' experiment (kinova_j2n6s300 only): the target, the
        straight line (green) and each method's travelled path (blue).
    broken: {joint name: angle (rad)} joints to lock (the reduced robot is shown;
        with paper, the solvers run with these joints locked).
    plane: with paper, solve with the plane constraint y = start's y, and draw it.
    scene: a work cell described as a URDF (`kinik.Scene.from_urdf`): its obstacles are drawn, and the
        links in collision with them at the configuration shown (the neutral one, or the paper's start)
        in red; the pairs are printed.
    html: write this self-contained HTML file instead of serving (no server left running);
        an existing file only with force.
    dt: seconds per frame of the playback.
    Serving runs until Ctrl-C. Errors are one line on stderr, ``kinik view: ...``, and exit code 2.
    """
    try:
        from .viewer import PATH_BLUES, Viewer, _writable, paper_scene
    except ImportError as err:
        print(f"kinik view: {err}", file=sys.stderr)
        return 2
    from .loading import load

    try:
        if html is not None:  # checked first: a file that cannot be written fails before any work
            html = _writable(html, "--html")
            if html.exists() and not force:
                raise OutputPathError(f"cannot write --html {str(html)!r}: the file exists; give --force to "
                                      "overwrite it")
        full = load(robot)
        shown = full.lock(dict(broken)) if broken else full
        if scene is not None:
            from .scene import Scene

            scene = Scene.from_urdf(scene)  # (refuses a file without a <collision> element)
        if plane and not paper:
            raise InvalidInputError("--plane is part of the paper experiment: use it with --paper")
        if paper and full.name != "kinova_j2n6s300":
            raise InvalidInputError(f"--paper replays the papers' experiment on kinova_j2n6s300, not {full.name!r}")
        if paper:
            from . import paper as paper_module

            runs = paper_module.run(plane=plane, broken=dict(broken) if broken else None)
        viewer = Viewer(shown, serve=html is None)
    except (KinikError, ImportError) as err:
        print(f"kinik view: {err}", file=sys.stderr)
        return 2
    try:
        with viewer:
            if paper:
                q_path = paper_scene(viewer, runs, paper_module.Q0, paper_module.TARGET, plane=plane)
                for i, run in enumerate(runs):
                    blue = PATH_BLUES[i % len(PATH_BLUES)]
                    print(f"  {run.method:<22} {run.result.iterations:>3} iterations  (blue #{blue:06x})")
                q_shown = q_path[0]
            else:
                q_path, q_shown = None, shown.neutral()
            if scene is not None:
                viewer.show_scene(scene)
                viewer.show(q_shown, scene=scene)
                touching = ", ".join(f"{a}-{b}" for a, b in viewer.collisions) or "none"
                print(f"kinik view: {len(scene)} obstacle{'s' * (len(scene) != 1)}; in collision (red): {touching}")
            else:
                viewer.show(q_shown)
            if html is not None:
                t0 = time.perf_counter()
                out = viewer.save_html(html, q_path=q_path, dt=dt)
                print(f"kinik view: wrote {out} ({out.stat().st_size / 1e6:.1f} MB, {time.perf_counter() - t0:.1f} s)")
                return 0
            print("kinik view: Ctrl-C to stop", flush=True)
            while True:  # replay until Ctrl-C, so that a browser opened late sees it too
                if q_path is not None:
                    viewer.play(q_path, dt=dt)
                time.sleep(2.0)
    except KeyboardInterrupt:  # the way to stop serving; the viewer (and its server) is closed
        print(file=sys.stderr)
        return 0 if html is None else 130
    except KinikError as err:  # e.g. the server ended while serving: one line, not a traceback
        print(f"kinik view: {err}", file=sys.stderr)
        return 2


def _cmd_view(args) -> int:
    return view_command(args.robot, paper=args.paper, broken=dict(args.broken or []) or None, plane=args.plane,
                        html=args.html, dt=args.dt, force=args.force, scene=args.scene)


def _cmd_reach(args) -> int:
    """The reachability map of a robot: reachability.npz, .png (slices) and .html (meshcat) in args.out."""
    from .loading import load
    from .reachmap import reachability

    out = _check_output_dir(args.out, REACH_FILES, force=args.force)
    robot = load(args.robot)
    client = _dask_client(args.scheduler) if args.scheduler else None  # solve_many maps its chunks over the cluster
    try:
        start = time.perf_counter()
        m = reachability(robot, resolution=args.resolution, orientations=args.orientations, workers=args.workers,
                         executor=client, progress=not args.quiet)
        wall = time.perf_counter() - start
    finally:
        if client is not None:
            client.close()
    try:
        out.mkdir(parents=True, exist_ok=True)
        files = [m.save(out / "reachability.npz")]
        fig = m.plot()
        fig.savefig(out / "reachability.png", dpi=110)
        files.append(out / "reachability.png")
    except OSError as err:  # the folder changed since it was checked
        raise _write_failed(out, err) from None
    try:
        from .viewer import save_reachability_html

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


def solve_command(robot: str, targets: str, out: str, *, workers: int | None = None, scheduler: str | None = None,
                  force: bool = False, **options) -> int:
    """`kinik solve`: targets from a file (`load_targets`), `kinik.solve_many` (a bar on stderr), the
    `BatchResult` to a .npz, one summary line. `options`: solve_many's (method, tol, restarts, ...).
    If chunks are lost (a worker died twice), the finished rows are written and the BatchError raised."""
    from .loading import load

    path = Path(out)
    if path.suffix != ".npz":  # (as BatchResult.save names it)
        path = path.with_name(path.name + ".npz")
    _check_output_file(path, force=force)
    arm = load(robot)
    rows = load_targets(targets)
    try:
        import tqdm  # noqa: F401
        progress = True
    except ImportError:
        progress = False
        print("kinik: no progress bar (pip install tqdm)", file=sys.stderr)
    client = _dask_client(scheduler) if scheduler is not None else None
    try:
        res = batch.solve_many(arm, rows, workers=workers if client is None else None, executor=client,
                               progress=progress, **options)
    except BatchError as err:
        if err.partial is None:
            raise
        try:
            written = err.partial.save(path)
        except OSError as write_err:
            raise _write_failed(path, write_err) from None
        raise BatchError(f"{err}; the {int(err.done.sum())} finished rows are in {written} (the others: "
                         "success False)", partial=err.partial, lost=err.lost,
                         done=err.done) from err
    finally:
        if client is not None:
            client.close()
    try:
        path = res.save(path)
    except OSError as err:
        raise _write_failed(path, err) from None
    n = len(res)
    rate = f"{100 * res.success_rate:.1f} %" if n else "-"
    print(f"{n} targets, {rate} solved, {res.time:.3g} s wall, {n / res.time:.0f} targets/s -> {path}")
    return 0


def _cmd_solve(args) -> int:
    return solve_command(args.robot, args.targets, args.out, workers=args.workers, scheduler=args.scheduler,
                         force=args.force, method=args.method, tol=args.tol, restarts=args.restarts)


def _cmd_robots(args) -> int:
    from .loading import available_robots

    print("\n".join(available_robots()))
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kinik", description="Robot-arm kinematics and IK on Pinocchio.")
    sub = parser.add_subparsers(dest="command", required=True)
    force = dict(action="store_true", help="overwrite existing output files")

    p = sub.add_parser("paper", help="the papers' experiment: Newton vs Gauss-Newton (and more) on the Kinova")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--plane", dest="plane", action="store_const", const="plane", default="both",
                       help="only the runs constrained to the plane y = c")
    group.add_argument("--free", dest="plane", action="store_const", const="free", help="only the unconstrained runs")
    p.add_argument("--broken", type=_joint_value, action="append", metavar="JOINT=ANGLE",
                   help="lock a joint at an angle (rad); repeat for several")
    p.add_argument("--tol", type=float, default=PAPER_TOL, help=f"tolerance on the distance (m); the paper's: {PAPER_TOL}")
    p.add_argument("--out", default="kinik-out", help="folder for the plots (default: kinik-out)")
    p.add_argument("--json", action="store_true", help="print the results as JSON, no table or plots")
    p.add_argument("--force", **force)
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser("urdf", help="a URDF from a DH table (.toml)")
    p.add_argument("table", help="DH table file, e.g. robots/kinova_j2n6s300.toml")
    p.add_argument("-o", "--output", help="output file (default: standard output)")
    p.add_argument("--force", **force)
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("view", help="show a robot in the browser (meshcat; pip install 'kinik[viewer]')")
    p.add_argument("robot", help="a name from `kinik robots`, or a .urdf / .toml path")
    p.add_argument("--paper", action="store_true", help="play the papers' experiment")
    p.add_argument("--broken", type=_joint_value, action="append", metavar="JOINT=ANGLE")
    p.add_argument("--plane", action="store_true", help="with --paper: the runs on the plane y = c")
    p.add_argument("--scene", metavar="FILE.urdf",
                   help="a work cell (its <collision> elements) to draw; links touching it are red")
    p.add_argument("--html", help="write a self-contained HTML file instead of serving")
    p.add_argument("--dt", type=float, default=0.05, help="seconds per frame")
    p.add_argument("--force", **force)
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
    p.add_argument("--force", **force)
    p.set_defaults(func=_cmd_reach)

    p = sub.add_parser("solve", help="IK for many targets from a file (kinik.solve_many) -> .npz")
    p.add_argument("robot", help="a name from `kinik robots`, or a .urdf / .toml path")
    p.add_argument("--targets", required=True, metavar="FILE",
                   help=".npy ((N, 4, 4), (N, 3) or (N, 7)) or .csv: x,y,z[,qx,qy,qz,qw] per line (m; the quaternion "
                        "scalar last), optionally under a header line naming those columns")
    p.add_argument("--out", required=True, metavar="FILE.npz", help="where to write the BatchResult")
    p.add_argument("--workers", type=int, help="threads (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://host:8786 (pip install 'kinik[dask]')")
    p.add_argument("--method", default=_SOLVE_MANY_DEFAULTS["method"])
    p.add_argument("--tol", type=float, default=_SOLVE_MANY_DEFAULTS["tol"])
    p.add_argument("--restarts", type=int, default=_SOLVE_MANY_DEFAULTS["restarts"])
    p.add_argument("--force", **force)
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("robots", help="list the robot names `kinik.load` knows")
    p.set_defaults(func=_cmd_robots)

    p = sub.add_parser("compile", help="compile every IK kernel now (once per machine; for images and CI)")
    p.set_defaults(func=_cmd_compile)
    return parser


def _cmd_compile(args) -> int:
    """Compile (or load from numba's cache) every kernel entry, printing each one's time."""
    from .compiled import compile_kernels

    t = time.perf_counter()
    compile_kernels(report=lambda what, seconds: print(f"{what}: {seconds:.1f} s", flush=True))
    print(f"every kernel ready in {time.perf_counter() - t:.1f} s (cached by numba: later processes load them)")
    return 0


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
