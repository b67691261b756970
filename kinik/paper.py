"""The papers' experiment: Newton vs Gauss-Newton IK on the Kinova Jaco2 j2n6s300.

From the start angles Q0 to the position TARGET, every kinik method, without
and with the second paper's constraint y = c (c = the start's y), next to the
paper's own figures. A user of the library like any other: it calls
`kinik.solve` and `kinik.trajectory`, nothing private.

    runs = kinik.paper.run(plane=True)
    print(kinik.paper.table(runs))
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from . import trajectory
from .constraints import Plane
from .loading import load
from .residuals import make_residual
from .robot import Robot
from .solvers import METHODS, IKResult, solve

__all__ = ["Q0", "TARGET", "START", "PAPER", "PaperRun", "run", "track_line", "table", "to_json", "convergence",
           "observed_orders", "plot", "plot_files"]

#: the start joint angles of section 4.1 (rad, Kinova's joint angles)
Q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])
#: the target position (m)
TARGET = np.array([-0.2, 0.6, 0.4])
#: FK(Q0) as the paper prints it (m)
START = np.array([-0.269895400271165, -0.232693755610215, 0.619562132325957])
#: what the paper reports (its solvers stopped at the tolerance 0.001 without reaching the target)
PAPER = {
    "newton": {"iterations": 46, "time": 688.8872308731079,
               "position": (-0.200734813393614, -0.232642445544987, 0.602854017242225)},
    "gauss-newton": {"iterations": 23, "time": 397.81528997421265,
                     "position": (-0.200512665156810, -0.232707102568481, 0.648695385511730)},
}
#: the paper's tolerance on the distance to the target (m)
PAPER_TOL = 1e-3


@dataclass
class PaperRun:
    """One solve of the experiment.

    Attributes:
        method: the kinik method name.
        plane: True when the end effector was held on the plane y = c.
        result: the `IKResult` (its `path` holds every iterate's q).
        positions: end-effector position of every iterate (k x 3, m).
        c: the plane's y (m), the start's y.
        broken: the locked joints {name: angle}, if any.
    """

    method: str
    plane: bool
    result: IKResult
    positions: np.ndarray
    c: float
    broken: dict = field(default_factory=dict)

    @property
    def distance(self) -> float:
        """Distance from the final position to the target (m)."""
        return float(np.linalg.norm(self.positions[-1] - TARGET))

    @property
    def optimum(self) -> np.ndarray:
        """The best position there is: the target, or on the plane its projection (-0.2, c, 0.4) (m)."""
        return np.array([TARGET[0], self.c, TARGET[2]]) if self.plane else TARGET.copy()

    @property
    def to_optimum(self) -> float:
        """Distance from the final position to `optimum` (m)."""
        return float(np.linalg.norm(self.positions[-1] - self.optimum))

    @property
    def plane_error(self) -> float:
        """|y - c| at the final position (m)."""
        return float(abs(self.positions[-1][1] - self.c))


def run(
    plane: bool | None = None,
    broken: Mapping[str, float] | None = None,
    methods: Sequence[str] = METHODS,
    tol: float = PAPER_TOL,
    robot: Robot | None = None,
) -> list[PaperRun]:
    """Solve the paper's case with every method: unconstrained (plane=False), on the
    plane y = c (plane=True), or both (plane=None, the default)."""
    robot = robot or load("kinova_j2n6s300")
    c = float(robot.position(Q0)[1])
    runs = []
    for constrained in ((False, True) if plane is None else (bool(plane),)):
        constraints = [Plane(normal=(0.0, 1.0, 0.0), offset=c)] if constrained else None
        for method in methods:
            res = solve(robot, TARGET, q0=Q0, method=method, residual="position", tol=tol, restarts=0,
                        constraints=constraints, locked=dict(broken) if broken else None, record_path=True)
            positions = np.array([robot.position(q) for q in res.path])
            runs.append(PaperRun(method, constrained, res, positions, c, dict(broken or {})))
    return runs


def track_line(c: float, broken: Mapping[str, float] | None = None, steps: int = 50,
               robot: Robot | None = None) -> "trajectory.Trajectory":
    """The straight line from FK(Q0) to the target's projection on y = c, tracked on that plane
    with warm-started IK (`kinik.trajectory.line`), with the broken joints locked."""
    robot = robot or load("kinova_j2n6s300")
    q0 = Q0
    if broken:
        robot = robot.lock(dict(broken))
        q0 = robot.reduce(Q0)
    return trajectory.line(robot, TARGET, q0, steps=steps, constraints=[Plane(normal=(0.0, 1.0, 0.0), offset=c)])


def table(runs: Sequence[PaperRun]) -> str:
    """A plain-text table of the runs beside the paper's figures."""
    head = (f"{'method':<20} {'plane':<6} {'ok':<4} {'iter':>4} {'time ms':>8} {'on':<9}  {'final position (m)':<28} "
            f"{'to target':>9} {'to optimum':>10} {'|y-c|':>8}  {'paper: iter, time, final position':<}")
    lines = [head, "-" * len(head)]
    for r in runs:
        p = r.positions[-1]
        paper = PAPER.get(r.method)
        ref = (f"{paper['iterations']}, {paper['time']:.1f} s, ({', '.join(f'{x:.4f}' for x in paper['position'])})"
               if paper and r.plane else "")
        lines.append(
            f"{r.method:<20} {'y=c' if r.plane else '-':<6} {'yes' if r.result.success else 'NO':<4} "
            f"{r.result.iterations:>4} {r.result.time * 1e3:>8.2f} {r.result.backend:<9}  ({p[0]:+.4f}, {p[1]:+.4f}, {p[2]:+.4f})    "
            f"{r.distance:>9.2e} {r.to_optimum:>10.2e} {r.plane_error:>8.1e}  {ref}")
    lines.append("")
    lines.append(f"start FK(q0) = ({', '.join(f'{x:.6f}' for x in runs[0].positions[0])}), "
                 f"target = ({', '.join(f'{x:g}' for x in TARGET)}), c = {runs[0].c:.6f} m; "
                 "the optimum on the plane is the target's projection (-0.2, c, 0.4)")
    if any(r.result.backend == "pinocchio" for r in runs):
        lines.append("on: the implementation that ran (the Pinocchio path while the compiled kernel compiles, once "
                     "per machine; the same algorithm and starts)")
    lines.append("the paper ran in ROS on its own code; its times are for its whole runs, ours per solve. "
                 "Its final positions lie on y = c, so it compares with the plane runs.")
    if runs[0].broken:
        lines.append("broken joints: " + ", ".join(f"{k} = {v:g} rad" for k, v in runs[0].broken.items()))
    return "\n".join(lines)


def to_json(runs: Sequence[PaperRun]) -> str:
    """The runs as JSON (for scripts): one object per run, plus the paper's figures."""
    out = {
        "q0": Q0.tolist(), "target": TARGET.tolist(), "start": runs[0].positions[0].tolist() if runs else None,
        "paper": PAPER,
        "runs": [{
            "method": r.method, "plane": r.plane, "c": r.c, "success": r.result.success,
            "message": r.result.message, "iterations": r.result.iterations, "time_s": r.result.time,
            "q": r.result.q.tolist(), "position": r.positions[-1].tolist(), "distance": r.distance,
            "plane_error": r.plane_error, "to_optimum": r.to_optimum, "errors": r.result.errors.tolist(),
            "multipliers": r.result.multipliers.tolist(), "broken": r.broken,
        } for r in runs],
    }
    return json.dumps(out, indent=2)


# ---------------------------------------------------------------------------- convergence, and the plots

#: errors below this (m) are at the rounding level of FK: left out of the order estimates and plots
ROUNDING_FLOOR = 1e-14


def convergence(run: PaperRun, robot: Robot | None = None) -> dict[str, np.ndarray]:
    """How far each iterate q_k of `run` is from the solution, from its path (public API only).

    "distance": |p(q_k) - p*| (m), p* the optimum: the target, or on the plane y = c the
    target's projection (`Plane.project`). For the plane runs also the KKT error of
    min 1/2 |F|^2 s.t. c(q) = 0, with F = p(q) - target and its Jacobian J (`make_residual`),
    c and A = dc/dq (`Plane.bind(robot).evaluate`): g = J^T F (m^2/rad), the least-squares
    multiplier lambda = argmin |g + A^T lambda|, "kkt" = |g + A^T lambda| and "constraint" = |c| (m).
    A run with broken joints is measured on the locked robot (its free joints only).
    """
    robot = robot or load("kinova_j2n6s300")
    arm = robot.lock(dict(run.broken)) if run.broken else robot
    path = np.array([arm.reduce(q) for q in run.result.path]) if run.broken else run.result.path
    if len(path) == 0:
        raise ValueError("the run kept no path: solve with record_path=True")
    plane = Plane(normal=(0.0, 1.0, 0.0), offset=run.c)
    optimum = plane.project(TARGET) if run.plane else TARGET.copy()
    positions = np.array([arm.position(q) for q in path])
    out = {"distance": np.linalg.norm(positions - optimum, axis=1)}
    if run.plane:
        residual, bound = make_residual(arm, TARGET, "position"), plane.bind(arm)
        kkt, constraint = [], []
        for q in path:
            g = residual.jacobian(q).T @ residual.value(q)  # g = J^T F, the gradient of 1/2 |F|^2
            c, A = bound.evaluate(q)
            lam = np.linalg.lstsq(A.T, -g, rcond=None)[0]  # lambda = argmin |g + A^T lambda|
            kkt.append(np.linalg.norm(g + A.T @ lam))
            constraint.append(abs(c[0]))
        out["kkt"], out["constraint"] = np.array(kkt), np.array(constraint)
    return out


def observed_orders(errors: Sequence[float], floor: float = ROUNDING_FLOOR) -> np.ndarray:
    """The order of convergence seen at each step: p_k = log(e_{k+1} / e_k) / log(e_k / e_{k-1})
    (2 for quadratic, 1 for linear convergence), over the errors above `floor`."""
    e = np.asarray(errors, dtype=float)
    e = e[: np.argmax(e < floor)] if np.any(e < floor) else e  # stop at the rounding level
    if len(e) < 3:
        return np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(e[2:] / e[1:-1]) / np.log(e[1:-1] / e[:-2])


def plot_files(plane: bool | None = None) -> list[str]:
    """The file names `plot` writes for runs that are all free (plane=False), all on the plane (True) or both
    (None): the paths in 2-D and 3-D per group, residuals.png, convergence_order.png."""
    groups = [name for name, flag in (("free", False), ("plane", True)) if plane is None or plane == flag]
    return [f"paths_{kind}_{name}.png" for name in groups for kind in ("2d", "3d")] + \
        ["residuals.png", "convergence_order.png"]


def plot(runs: Sequence[PaperRun], out: str | Path, tracked: dict | None = None) -> list[Path]:
    """Write the paper's figures 2, 3 and 5 for these runs, the convergence of every run and its
    observed order.

    Paths of the iterates in blue, the straight start-target line in green: in
    2-D (x-z, the plane y = c) and in 3-D; `tracked` maps a name to (k x 3)
    positions of a tracked Cartesian line, drawn the same way. residuals.png: per
    iteration, on a log scale, the distance to the optimum and, on the plane, the KKT
    error and |c| (`convergence`). convergence_order.png: log e_{k+1} against log e_k
    (slope 2: quadratic, 1: linear). Needs matplotlib (pip install "kinik[plot]").
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise ImportError('plots need matplotlib: pip install "kinik[plot]" (or pip install matplotlib)') from err
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    start = runs[0].positions[0]
    groups = [(name, [r for r in runs if r.plane == flag]) for name, flag in (("free", False), ("plane", True))]
    groups = [(n, g) for n, g in groups if g]
    for name, group in groups:
        n = len(group) + (1 if tracked and name == "plane" else 0)
        fig2, axes2 = plt.subplots(1, n, figsize=(4 * n, 4), squeeze=False)
        fig3 = plt.figure(figsize=(4 * n, 4))
        items = [(r.method, r.positions) for r in group]
        if tracked and name == "plane":
            items += list(tracked.items())
        for k, (label, P) in enumerate(items):
            ax = axes2[0, k]
            ax.plot([start[0], TARGET[0]], [start[2], TARGET[2]], "g-", label="straight line")
            ax.plot(P[:, 0], P[:, 2], "b.-", label="travelled")
            ax.plot(*TARGET[[0, 2]], "r*", ms=10, label="target")
            ax.set(title=label, xlabel="x (m)", ylabel="z (m)")
            ax.axis("equal")
            ax3 = fig3.add_subplot(1, n, k + 1, projection="3d")
            ax3.plot(*np.c_[start, TARGET], "g-")
            ax3.plot(P[:, 0], P[:, 1], P[:, 2], "b.-")
            ax3.plot(*TARGET[:, None], "r*", ms=10)
            ax3.set(title=label, xlabel="x", ylabel="y", zlabel="z")
        axes2[0, 0].legend(fontsize=8)
        suffix = "on the plane y = c" if name == "plane" else "unconstrained"
        fig2.suptitle(f"End-effector path of the iterates, x-z ({suffix})")
        fig3.suptitle(f"End-effector path of the iterates, 3-D ({suffix})")
        for fig, kind in ((fig2, "2d"), (fig3, "3d")):
            path = out / f"paths_{kind}_{name}.png"
            fig.tight_layout()
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)
    written.append(_plot_residuals(plt, runs, groups, out / "residuals.png"))
    written.append(_plot_orders(plt, runs, groups, out / "convergence_order.png"))
    return written


def _colors(runs: Sequence[PaperRun]) -> dict[str, str]:
    """One colour per method, the same in every panel."""
    methods = list(dict.fromkeys(r.method for r in runs))
    return {m: f"C{i}" for i, m in enumerate(methods)}


def _labels(group: Sequence[PaperRun]) -> list[str]:
    """Each run's method, and "(= other)" when its iterates are exactly another's, drawn beneath it."""
    labels = []
    for i, r in enumerate(group):
        same = [o.method for o in group[:i] if o.positions.shape == r.positions.shape
                and np.array_equal(o.positions, r.positions)]
        labels.append(f"{r.method} (= {same[0]})" if same else r.method)
    return labels


def _above_floor(e: np.ndarray) -> np.ndarray:
    """e with the values below the rounding floor (and exact zeros) as NaN: not drawn on a log scale."""
    return np.where(e >= ROUNDING_FLOOR, e, np.nan)


def _plot_residuals(plt, runs, groups, path: Path) -> Path:
    """residuals.png: per iteration, log scale; unconstrained |p - target|; on the plane the distance to the
    projection (solid), |g + A^T lambda| (dashed) and |c| (dotted)."""
    colors = _colors(runs)
    fig, axes = plt.subplots(1, len(groups), figsize=(6.2 * len(groups), 4.4), squeeze=False)
    for ax, (name, group) in zip(axes[0], groups):
        for r, label in zip(group, _labels(group)):
            conv = convergence(r)
            k = np.arange(len(conv["distance"]))
            ax.semilogy(k, _above_floor(conv["distance"]), "o-", color=colors[r.method], ms=4, label=label)
            if r.plane:
                ax.semilogy(k, _above_floor(conv["kkt"]), "s--", color=colors[r.method], ms=3, lw=1)
                ax.semilogy(k, _above_floor(conv["constraint"]), "^:", color=colors[r.method], ms=3, lw=1)
        if name == "plane":
            from matplotlib.lines import Line2D

            styles = [Line2D([], [], color="k", ls=ls, marker=mk, ms=4, label=lab) for ls, mk, lab in (
                ("-", "o", "distance to the projection (m)"), ("--", "s", "KKT error |g + A^T lambda| (m^2)"),
                (":", "^", "|c| = |y - c| (m)"))]
            first = ax.legend(fontsize=7, loc="lower left")
            ax.add_artist(first)
            ax.legend(handles=styles, fontsize=7, loc="upper right")
            ax.set(title="on the plane y = c: to the constrained optimum", ylabel="error")
        else:
            ax.legend(fontsize=7, loc="lower left")
            ax.set(title="unconstrained: to the target", ylabel="|p(q) - target| (m)")
        ax.set_xlabel("iteration")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"Convergence of every run (values below {ROUNDING_FLOOR:g}, the rounding level, not drawn)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_orders(plt, runs, groups, path: Path) -> Path:
    """convergence_order.png: log10 e_{k+1} against log10 e_k, e the distance to the optimum, with the
    slopes 1 and 2 drawn for reference; the legend gives each run's last observed order."""
    colors = _colors(runs)
    fig, axes = plt.subplots(1, len(groups), figsize=(5.6 * len(groups), 5.0), squeeze=False)
    for ax, (name, group) in zip(axes[0], groups):
        lows = []
        for r, name_ in zip(group, _labels(group)):
            e = convergence(r)["distance"]
            e = e[: np.argmax(e < ROUNDING_FLOOR)] if np.any(e < ROUNDING_FLOOR) else e
            if len(e) < 2:
                continue
            x, y = np.log10(e[:-1]), np.log10(e[1:])
            p = observed_orders(e)
            label = f"{name_}: last order {p[-1]:.2f}" if len(p) else name_
            ax.plot(x, y, "o-", color=colors[r.method], ms=4, label=label)
            lows.append((x[-1], y[-1]))
        if lows:  # the reference slopes, through the lowest point reached
            x0, y0 = min(lows, key=lambda xy: xy[1])
            xs = np.array([x0, 0.0])
            ax.plot(xs, y0 + 2 * (xs - x0), color="0.4", ls="--", lw=1, label="slope 2 (quadratic)")
            ax.plot(xs, y0 + 1 * (xs - x0), color="0.4", ls=":", lw=1, label="slope 1 (linear)")
        suffix = "on the plane y = c: e = distance to the projection" if name == "plane" else \
            "unconstrained: e = distance to the target"
        ax.set(title=suffix, xlabel="log10 e_k  (m)", ylabel="log10 e_k+1  (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Observed order of convergence: the slope of log e_k+1 against log e_k", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
