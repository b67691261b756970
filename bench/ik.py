"""The IK benchmark: TRAC-IK's protocol, every solver on the same targets, success judged here.

Protocol (TRAC-IK's README): N configurations drawn uniformly within the joint
limits (seeded), their FK poses as targets, full 6-D pose. A solve succeeds when
the q it returns satisfies ||log6(T(q)^-1 T_target)|| < 1e-5 AND lies within
the joint limits, both checked here with Pinocchio's FK on kinik's model; the
solver's own success flag is only recorded (as "false claims" when it is
wrong). Each solve has a time budget (5 ms) spent on random restarts. Times are
time.perf_counter_ns around the solve call alone, with the garbage collector
on (a row may turn it off: `Peer.gc = False`, labelled as such); target
conversions and set-up are outside the timing.

Besides the table (`run_robot`): `methods_check` (every kinik method x residual from the default
start, success within the budget), `iteration_costs` (time per iteration of every method x residual
on the kernel and on the Pinocchio path) and `spread` (kinik over RTB ik_LM across several runs).
"""

from __future__ import annotations

import gc
import importlib.metadata
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .peers import DEFAULT_ROW, KINIK_METHODS, SE3_ROW, Peer, PeerUnavailable, make_peers

__all__ = [
    "SUCCESS_TOL",
    "Checker",
    "make_targets",
    "start_configuration",
    "run_solver",
    "summarize",
    "run_robot",
    "single_call_costs",
    "markdown_table",
    "paper_case",
    "headline",
    "methods_check",
    "iteration_costs",
    "spread",
]

SUCCESS_TOL = 1e-5  # ||log6(T(q)^-1 T_target)||
LIMIT_TOL = 1e-9  # rad or m outside a limit still counts as within (float rounding)
PAPER_Q0 = [0.0, 2.9, 1.3, 4.2, 1.4, 0.0]  # the papers' start, Kinova joint angles
PAPER_TARGET = [-0.2, 0.6, 0.4]
PAPER_REPORTED = {"newton": {"iterations": 46, "seconds": 688.9}, "gauss-newton": {"iterations": 23, "seconds": 397.8}}
REFERENCE_ROW = DEFAULT_ROW  # ratios are to kinik as a user calls it by default
RTB_ROW = "rtb ik_LM"  # the yardstick: kinik's default median over this row's, same run


# --------------------------------------------------------------------------- targets and the check
def start_configuration(robot) -> np.ndarray:
    """The start every solver gets: the papers' q0 for the Kinova j2n6s300, else mid-range (0 for unbounded)."""
    if robot.name == "kinova_j2n6s300" and robot.nq == 6:
        q = np.array(PAPER_Q0)
        if robot.within_limits(q):
            return q
    if robot.nq != robot.nv:  # continuous joints: their neutral (angle 0); the others mid-range
        q = robot.neutral()
    else:
        q = np.zeros(robot.nq)
    finite = np.isfinite(robot.lower) & np.isfinite(robot.upper) & (robot.upper - robot.lower < 1e10)
    q[finite] = 0.5 * (robot.lower[finite] + robot.upper[finite])
    return q


@dataclass
class Target:
    q: np.ndarray  # the configuration it was made from (one solution)
    T: pin.SE3


def make_targets(robot, n: int, seed: int) -> list[Target]:
    """n FK poses of configurations drawn uniformly within the limits (numpy Generator seeded `seed`)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = robot.random_configuration(rng)
        out.append(Target(q, robot.fk(q)))
    return out


class Checker:
    """The benchmark's own verdict on a returned q (Pinocchio FK on kinik's model, its own Data)."""

    def __init__(self, robot, tol: float = SUCCESS_TOL, limit_tol: float = LIMIT_TOL):
        self.robot, self.model, self.tol, self.limit_tol = robot, robot.model, tol, limit_tol
        self.data = robot.model.createData()
        self.fid = robot.frame_id(robot.ee)

    def as_q(self, q) -> np.ndarray | None:
        """kinik's q from what a solver returned (q, or plain angles for continuous joints)."""
        if q is None:
            return None
        q = np.asarray(q, dtype=float).ravel()
        if q.shape == (self.robot.nq,):
            return q
        if q.shape == (self.robot.nv,):
            return self.robot.q_from_angles(q)
        return None

    def __call__(self, q, T: pin.SE3) -> tuple[bool, float, bool]:
        """(success, pose error, within limits); a missing or malformed q is a failure with error inf."""
        q = self.as_q(q)
        if q is None or not np.all(np.isfinite(q)):
            return False, math.inf, False
        pin.forwardKinematics(self.model, self.data, q)
        M = pin.updateFramePlacement(self.model, self.data, self.fid)
        err = float(np.linalg.norm(pin.log6(M.actInv(T)).vector))
        inside = bool(np.all(q >= self.robot.lower - self.limit_tol) and np.all(q <= self.robot.upper + self.limit_tol))
        return (err < self.tol and inside), err, inside


# --------------------------------------------------------------------------- running a solver
def run_solver(peer: Peer, targets: list[Target], check: Checker, warmup: list[Target] = ()) -> dict:
    """Time peer.solve on every target (GC on unless peer.gc is False); return per-target arrays
    (ns, iterations, verdicts)."""
    prepared = [peer.prepare(t.T) for t in targets]
    for t in warmup:  # first calls pay imports and caches: not recorded
        peer.solve(peer.prepare(t.T))
    n = len(targets)
    ns = np.zeros(n, dtype=np.int64)
    attempts = [None] * n
    clock = time.perf_counter_ns
    gc_off = getattr(peer, "gc", True) is False
    if gc_off:  # (the labelled GC-off row: collected, then off, as a user doing so would; the others run as
        gc.collect()  # users do, the collector on and never forced between solves)
        gc.disable()
    try:
        for i, tgt in enumerate(prepared):
            t0 = clock()
            a = peer.solve(tgt)
            ns[i] = clock() - t0
            attempts[i] = a
    finally:
        if gc_off:
            gc.enable()
    ok = np.zeros(n, bool)
    err = np.full(n, math.inf)
    inside = np.zeros(n, bool)
    for i, (a, t) in enumerate(zip(attempts, targets)):
        ok[i], err[i], inside[i] = check(a.q, t.T)
    claimed = np.array([a.claimed for a in attempts], bool)

    def ints(values):
        return None if any(v is None for v in values) else np.array(values, dtype=float)

    return {
        "ns": ns,
        "ok": ok,
        "err": err,
        "inside": inside,
        "claimed": claimed,
        "returned": np.array([a.q is not None for a in attempts], bool),
        "iterations_total": ints([a.iterations_total for a in attempts]),
        "iterations": ints([a.iterations for a in attempts]),
    }


CHUNK = 50  # targets per turn of each solver


def _concat(a: dict, b: dict) -> dict:
    """Two run_solver results, one after the other."""
    return {k: (None if a[k] is None or b[k] is None else np.concatenate([a[k], b[k]])) for k in a}


def _stats(x: np.ndarray | None) -> dict | None:
    if x is None or len(x) == 0:
        return None
    return {"median": float(np.median(x)), "p90": float(np.percentile(x, 90)), "mean": float(np.mean(x))}


def summarize(raw: dict) -> dict:
    """success %, false claims, failure reasons, iteration and time statistics (over every target)."""
    n = len(raw["ok"])
    ok, claimed, returned = raw["ok"], raw["claimed"], raw["returned"]
    pose_ok = raw["err"] < SUCCESS_TOL
    return {
        "n_targets": n,
        "success_pct": 100.0 * ok.mean() if n else float("nan"),
        "successes": int(ok.sum()),
        "claimed": int(claimed.sum()),
        "false_claims": int((claimed & ~ok).sum()),  # said success, the check says no
        "fail_no_answer": int((~returned).sum()),
        "fail_pose": int((returned & ~pose_ok).sum()),
        "fail_limits_only": int((returned & pose_ok & ~raw["inside"]).sum()),
        "iterations": _stats(raw["iterations_total"]),
        "iterations_winning_run": _stats(raw["iterations"]),
        "time_us": _stats(raw["ns"] / 1e3),
    }


def _ratio(a, b):
    if a is None or b is None or not b or not np.isfinite(a) or not np.isfinite(b):
        return None
    return a / b


def add_ratios(row: dict, ref: dict) -> None:
    """row["ratio"]: each statistic over the reference row's (kinik LM on the same targets)."""
    r = {"success_pct": _ratio(row["success_pct"], ref["success_pct"])}
    for key in ("iterations", "time_us"):
        for s in ("median", "p90", "mean"):
            a = row[key][s] if row.get(key) else None
            b = ref[key][s] if ref.get(key) else None
            r[f"{key}_{s}"] = _ratio(a, b)
    row["ratio"] = r


# --------------------------------------------------------------------------- single-call costs
def _per_call(fn, k: int = 2000, repeat: int = 5) -> float:
    best = math.inf
    clock = time.perf_counter_ns
    for _ in range(repeat):  # (the garbage collector on, as users run)
        t0 = clock()
        for _ in range(k):
            fn()
        best = min(best, (clock() - t0) / k)
    return best / 1e3


def single_call_costs(robot, seed: int = 0, rtb: bool = True, k: int = 2000) -> dict:
    """Microseconds per call (best of 5 loops of k): Pinocchio, kinik's API, and RTB's C++ if installed."""
    q = robot.random_configuration(np.random.default_rng(seed + 7))
    T = robot.fk(robot.random_configuration(np.random.default_rng(seed + 8)))
    model, data, fid = robot.model, robot.model.createData(), robot.frame_id()
    _per_call_us = lambda fn: _per_call(fn, k)  # noqa: E731
    out = {
        "pinocchio FK (forwardKinematics + updateFramePlacement)": _per_call_us(
            lambda: (pin.forwardKinematics(model, data, q), pin.updateFramePlacement(model, data, fid))),
        "pinocchio frame Jacobian (computeFrameJacobian, LOCAL)": _per_call_us(
            lambda: pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)),
        "pinocchio pose error (log6(oMf.actInv(T)))": _per_call_us(lambda: pin.log6(data.oMf[fid].actInv(T))),
        "kinik robot.fk(q)": _per_call_us(lambda: robot.fk(q)),
        "kinik robot.jacobian(q)": _per_call_us(lambda: robot.jacobian(q)),
    }
    if rtb:
        try:
            from .peers import _angles_of, rtb_ets

            ets = rtb_ets(robot)
            a = _angles_of(robot, q)
            out["rtb ets.fkine(q) (returns an SE3 object)"] = _per_call_us(lambda: ets.fkine(a))
            out["rtb ets.jacobe(q)"] = _per_call_us(lambda: ets.jacobe(a))
        except (ImportError, PeerUnavailable) as err:
            out["rtb"] = f"unavailable: {err}"
    return out


def machine_probe_ms() -> float:
    """The machine's speed now: ms for a pure-Python loop of 100,000 additions (best of 3); lower is
    faster, and a shared VM under load gives more. Recorded with each run to compare runs, not a result."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        s = 0
        for i in range(100_000):
            s += i
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


# --------------------------------------------------------------------------- one robot
def _kinik_source() -> dict:
    """Which kinik was measured: the git commit, and a hash of kinik/*.py (the tree may be ahead of it)."""
    import hashlib
    import subprocess

    import kinik

    pkg = Path(kinik.__file__).resolve().parent
    digest = hashlib.sha1()
    for f in sorted(pkg.glob("*.py")) + sorted(pkg.glob("kernel/*.py")):
        digest.update(f.name.encode() + b"\0" + f.read_bytes())
    out = {"kinik/*.py + kernel/*.py sha1": digest.hexdigest()[:12]}
    try:
        git = lambda *a: subprocess.run(["git", *a], cwd=pkg, capture_output=True, text=True, timeout=10).stdout.strip()  # noqa: E731
        out["git commit"] = git("rev-parse", "--short", "HEAD") or None
        out["kinik/ uncommitted changes"] = bool(git("status", "--porcelain", "--", "."))
    except (OSError, subprocess.SubprocessError):
        pass
    return out


_VERSIONS: dict = {}


def _versions() -> dict:
    """Versions of everything measured, read once per process: the kinik this process imported (its
    source may change on disk during a long run)."""
    if _VERSIONS:
        return dict(_VERSIONS)
    out = {"python": sys.version.split()[0], **_kinik_source()}
    for dist in ("kinik", "pin", "numpy", "roboticstoolbox-python", "pytracik", "pin-pink", "qpsolvers", "daqp", "ikpy"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    _VERSIONS.update(out)
    return out


def run_robot(robot_name: str, n: int = 1000, seed: int = 0, budget: float = 0.005,
              peers: list[str] | list[Peer] = ("kinik", "rtb", "tracik", "pink", "ikpy"),
              out: str | Path | None = None, warmup: int = 3, max_targets: dict | None = None,
              log=print, command: str | None = None, call_loops: int = 2000) -> dict:
    """Run every solver on the same n targets; write out/{robot}.json and .md when `out` is given.
    call_loops: calls per timing loop of the single-call costs (a smoke test takes few)."""
    import kinik

    probe_start = machine_probe_ms()
    versions = _versions()  # read once per process: the code it runs (the tree may move during a run)
    robot = kinik.load(robot_name) if isinstance(robot_name, str) else robot_name
    name = robot_name if isinstance(robot_name, str) else robot.name
    start = start_configuration(robot)
    targets = make_targets(robot, n, seed)
    warm = make_targets(robot, warmup, seed + 10_000)
    check = Checker(robot)
    adapters = make_peers(list(peers)) if peers and isinstance(next(iter(peers)), str) else list(peers)
    rows, raws, ready = [], {}, []
    for peer in adapters:
        row = {"name": peer.name, "available": True}
        try:
            peer.setup(robot, start.copy(), budget, seed)
        except PeerUnavailable as err:
            row.update(available=False, reason=str(err), settings=peer.settings)
            log(f"  {peer.name}: NOT AVAILABLE - {err}")
        else:
            limit = (max_targets or {}).get(peer.name.split()[0], peer.max_targets)
            ready.append((peer, row, targets[: limit] if limit else targets))
            for t in warm:  # first calls pay imports and caches: not recorded
                peer.solve(peer.prepare(t.T))
        rows.append(row)
    # the solvers take turns, CHUNK targets at a time, so that a change in the machine's speed
    # during the run (a shared VM) falls on every row alike
    seconds = {peer.name: 0.0 for peer, _, _ in ready}
    for lo in range(0, n, CHUNK):
        for peer, row, subset in ready:
            if lo < len(subset):
                t0 = time.perf_counter()
                part = run_solver(peer, subset[lo: lo + CHUNK], check)
                seconds[peer.name] += time.perf_counter() - t0
                raws[peer.name] = part if peer.name not in raws else _concat(raws[peer.name], part)
    for peer, row, subset in ready:
        row.update(summarize(raws[peer.name]), name=peer.name, settings=peer.settings)
        log(f"  {peer.name}: {row['success_pct']:.1f} % on {len(subset)} targets, median "
            f"{row['time_us']['median']:.0f} us ({seconds[peer.name]:.1f} s)")
    ref_raw = raws.get(REFERENCE_ROW)
    if ref_raw is None:  # no kinik row: the first row that ran is the reference
        ref_name = next((r["name"] for r in rows if r["available"]), None)
        ref_raw = raws.get(ref_name)
    else:
        ref_name = REFERENCE_ROW
    for row in rows:
        if row["available"] and ref_raw is not None:
            m = row["n_targets"]  # the reference on the same targets (ikpy runs on the first few)
            ref = summarize({k: (v[:m] if v is not None else None) for k, v in ref_raw.items()})
            add_ratios(row, ref)
    per_iter = {}
    for row in rows:
        raw = raws.get(row["name"])
        if raw is not None and raw["iterations_total"] is not None and raw["iterations_total"].sum() > 0:
            per_iter[row["name"]] = float(raw["ns"].sum() / raw["iterations_total"].sum() / 1e3)
    costs = single_call_costs(robot, seed, rtb=any(r["name"].startswith("rtb") for r in rows), k=call_loops)
    result = {
        "robot": name,
        "nq": robot.nq,
        "nv": robot.nv,
        "ee": robot.ee,
        "urdf": robot.source,
        "start": [float(x) for x in start],
        "n_targets": n,
        "seed": seed,
        "budget_s": budget,
        "success": f"||log6(T(q)^-1 T_target)|| < {SUCCESS_TOL} and q within limits (+{LIMIT_TOL}), checked by the benchmark",
        "reference_row": ref_name,
        "command": command,
        "load_average_1_5_15min_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "cpus": os.cpu_count(),
        "machine_probe_ms_start_end": [probe_start, machine_probe_ms()],
        "machine": f"{platform.machine()} {platform.processor() or ''} {platform.system()} {platform.release()}".strip(),
        "versions": versions,
        "rows": rows,
        "single_call_us": costs,
        "us_per_iteration (time / iterations, whole run)": per_iter,
    }
    result["headline"] = headline(result)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{_slug(name)}.json").write_text(json.dumps(_jsonable(result), indent=1) + "\n")
        (out / f"{_slug(name)}.md").write_text(markdown_report(result))
    return result


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in Path(str(name)).stem)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def headline(result: dict) -> dict:
    """The issue's criteria, per kinik row: median and p90 over RTB ik_LM's (same run, same targets),
    success %, and whether its p90 is below every other solver's (the peers' rows on the full target list;
    kinik's other rows are variants of the same solver, not competitors)."""
    rows = {r["name"]: r for r in result["rows"] if r["available"]}
    rtb = rows.get(RTB_ROW)
    full = [r for r in rows.values() if r["n_targets"] == result["n_targets"] and not r["name"].startswith("kinik")]
    best_p90 = min((r["time_us"]["p90"] for r in full), default=None)
    out = {}
    for name, r in rows.items():
        if not name.startswith("kinik"):
            continue
        out[name] = {
            "median_us": r["time_us"]["median"],
            "p90_us": r["time_us"]["p90"],
            "success_pct": r["success_pct"],
            "median_over_rtb_ik_LM": _ratio(r["time_us"]["median"], rtb["time_us"]["median"]) if rtb else None,
            "p90_over_rtb_ik_LM": _ratio(r["time_us"]["p90"], rtb["time_us"]["p90"]) if rtb else None,
            "best_p90": bool(best_p90 is not None and r["time_us"]["p90"] <= best_p90),
        }
    return out


def headline_markdown(result: dict) -> str:
    """The default call (4x4 and SE3) against RTB ik_LM, in one line per row."""
    h = result.get("headline") or headline(result)
    lines = []
    for name in (DEFAULT_ROW, SE3_ROW):
        r = h.get(name)
        if r is None:
            continue
        ratio = "–" if r["median_over_rtb_ik_LM"] is None else f"{r['median_over_rtb_ik_LM']:.3f}"
        p90 = "–" if r["p90_over_rtb_ik_LM"] is None else f"{r['p90_over_rtb_ik_LM']:.3f}"
        lines.append(f"- `{name}`: median {r['median_us']:.1f} µs = **{ratio}x RTB ik_LM's** (p90 {p90}x), "
                     f"success {r['success_pct']:.1f} %, p90 {r['p90_us']:.0f} µs "
                     f"{'below every other solver' if r['best_p90'] else 'NOT below every other solver'}")
    return "\n".join(lines) + ("\n" if lines else "")


# --------------------------------------------------------------------------- Markdown
def _cell(value, ratio, fmt="{:.0f}") -> str:
    if value is None:
        return "–"
    s = fmt.format(value)
    return f"{s} ({ratio:.2f})" if ratio is not None else s


def markdown_table(result: dict) -> str:
    head = ("| solver | targets | success % | false claims | fails: pose / limits | iterations median | p90 "
            "| µs median | p90 | mean |")
    lines = [head, "|" + "---|" * 10]
    for row in result["rows"]:
        if not row["available"]:
            lines.append(f"| {row['name']} | – | not available: {row['reason']} | | | | | | | |")
            continue
        r, it, tm = row.get("ratio", {}), row["iterations"] or {}, row["time_us"]
        lines.append(
            f"| {row['name']} | {row['n_targets']} | {_cell(row['success_pct'], r.get('success_pct'), '{:.1f}')} "
            f"| {row['false_claims']} | {row['fail_pose'] + row['fail_no_answer']} / {row['fail_limits_only']} "
            f"| {_cell(it.get('median'), r.get('iterations_median'))} | {_cell(it.get('p90'), r.get('iterations_p90'))} "
            f"| {_cell(tm['median'], r.get('time_us_median'))} | {_cell(tm['p90'], r.get('time_us_p90'))} "
            f"| {_cell(tm['mean'], r.get('time_us_mean'))} |"
        )
    return "\n".join(lines) + "\n"


def markdown_report(result: dict) -> str:
    lines = [
        f"## {result['robot']}: {result['n_targets']} random reachable poses, seed {result['seed']}, "
        f"budget {result['budget_s'] * 1e3:g} ms",
        "",
        f"Success: {result['success']}. Ratios in parentheses: over {result['reference_row']} on the same targets. "
        "Iterations: all iterations of the call (restarts included); – where the solver does not report them. "
        "\"false claims\": the solver said success, the check said no. "
        f"Start: {np.round(result['start'], 4).tolist()}. End frame: `{result['ee']}`.",
        "",
        headline_markdown(result),
        markdown_table(result),
        "Single calls (µs):",
        "",
        "| call | µs |",
        "|---|---|",
    ]
    for k, v in result["single_call_us"].items():
        lines.append(f"| {k} | {v:.2f} |" if isinstance(v, float) else f"| {k} | {v} |")
    for k, v in result["us_per_iteration (time / iterations, whole run)"].items():
        lines.append(f"| one iteration of {k} (run time / iterations) | {v:.2f} |")
    lines += ["", "Settings:", ""]
    for row in result["rows"]:
        if row.get("settings"):
            s = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in row["settings"].items())
            lines.append(f"- {row['name']}: {s}")
    lines += ["", f"Command: `{result['command']}`" if result.get("command") else "",
              f"Machine: {result['machine']}, {result['cpus']} CPUs, load average at the end "
              f"{np.round(result['load_average_1_5_15min_at_end'] or [], 2).tolist()}, speed probe (ms for "
              f"100k Python additions: lower is faster) {np.round(result.get('machine_probe_ms_start_end', []), 1).tolist()}; versions: "
              + ", ".join(f"{k} {v}" for k, v in result["versions"].items() if v), ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- the paper's case
def paper_case(robot_name: str = "kinova_j2n6s300", repeats: int = 30, tols=(1e-3, 1e-6), log=print,
               out: str | Path | None = None, command: str | None = None) -> dict:
    """Position only, from the paper's q0 to (-0.2, 0.6, 0.4), one run (no restarts): every kinik
    method and RTB's NR/GN/LM with a position mask; iterations, final distance, time per solve."""
    import kinik

    robot = kinik.load(robot_name)
    q0 = np.array(PAPER_Q0) if robot.nq == 6 else start_configuration(robot)
    p_star = np.array(PAPER_TARGET)
    T = pin.SE3(robot.fk(q0).rotation, p_star)  # only its translation matters (position residual / mask)
    solve = kinik.solve
    rows = []

    def dist(q):
        qq = Checker(robot).as_q(q)
        return float(np.linalg.norm(robot.fk(qq).translation - p_star)), robot.within_limits(qq)

    for tol in tols:
        for method in KINIK_METHODS:
            call = lambda: solve(robot, T.translation, q0=q0, method=method, residual="position",  # noqa: E731
                                 tol=tol, restarts=0, record_path=False)
            res = call()
            d, inside = dist(res.q)
            rows.append({"solver": f"kinik {method}", "tol": tol, "iterations": getattr(res, "iterations", None),
                         "claimed": bool(res.success), "distance": d, "within_limits": inside,
                         "success": d < tol and inside, "time_us": _median_us(call, repeats)})
        try:
            from .peers import _angles_of, rtb_ets

            ets = rtb_ets(robot)
            Tep = np.ascontiguousarray(T.homogeneous)
            mask = np.array([1.0, 1, 1, 0, 0, 0])
            for m in ("NR", "GN", "LM"):
                for jl in (True, False):
                    ik = getattr(ets, f"ik_{m}")
                    call = lambda: ik(Tep, q0=_angles_of(robot, q0), ilimit=1000, slimit=1,  # noqa: E731
                                      tol=0.5 * tol**2, mask=mask, joint_limits=jl)
                    s = call()
                    d, inside = dist(s.q)
                    rows.append({"solver": f"rtb ik_{m}" + ("" if jl else " (joint_limits=False)"), "tol": tol,
                                 "iterations": int(s.iterations), "claimed": bool(s.success), "distance": d,
                                 "within_limits": inside, "success": d < tol and inside,
                                 "time_us": _median_us(call, repeats)})
        except (ImportError, PeerUnavailable) as err:
            rows.append({"solver": "rtb", "tol": tol, "unavailable": str(err)})
    result = {"robot": robot_name, "q0": list(map(float, q0)), "target": PAPER_TARGET, "fk_q0": robot.fk(q0).translation.tolist(),
              "paper": PAPER_REPORTED, "rows": rows, "command": command,
              "solve": f"{solve.__module__}.{solve.__name__}", "versions": _versions()}
    md = paper_markdown(result)
    log(md)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "paper.json").write_text(json.dumps(_jsonable(result), indent=1) + "\n")
        (out / "paper.md").write_text(md)
    return result


def _median_us(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):  # (the garbage collector on, as users run)
        t0 = time.perf_counter_ns()
        fn()
        ts.append(time.perf_counter_ns() - t0)
    return float(np.median(ts) / 1e3)


def paper_markdown(result: dict) -> str:
    lines = [
        f"## The paper's case: {result['robot']}, position only, q0 = {result['q0']} "
        f"(FK {np.round(result['fk_q0'], 4).tolist()}) to {result['target']}, one run, no restarts",
        "",
        "Paper (section 4.1): Newton 46 iterations, 688.9 s; Gauss-Newton 23 iterations, 397.8 s "
        "(tolerance 0.001 on the distance; its runs did not reach the target). The paper's runs also kept the "
        "end effector on the plane y = -0.2327 (a constraint); this is the unconstrained position-only problem. "
        "kinik and RTB times are µs per solve (median of repeats), the paper's are seconds as printed.",
        "",
        "| solver | tol (distance) | iterations | final distance (m) | within limits | success | µs per solve |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, rep in result["paper"].items():
        lines.append(f"| the paper's {name} (with the plane) | 0.001 | {rep['iterations']} | did not converge | | no | "
                     f"{rep['seconds']} s (as printed) |")
    for r in result["rows"]:
        if "unavailable" in r:
            lines.append(f"| {r['solver']} | {r['tol']:g} | not available: {r['unavailable']} | | | | |")
            continue
        lines.append(f"| {r['solver']} | {r['tol']:g} | {r['iterations']} | {r['distance']:.2e} | "
                     f"{'yes' if r['within_limits'] else 'NO'} | {'yes' if r['success'] else 'no'} | {r['time_us']:.0f} |")
    lines += ["", f"kinik solver: `{result['solve']}`. RTB: slimit=1, ilimit=1000, tol = tol²/2 "
              "(it bounds 1/2 |e|²), mask [1,1,1,0,0,0].", ""]
    if result.get("command"):
        lines += [f"Command: `{result['command']}`", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- README
def update_readme(results: str | Path = "bench/results", readme: str | Path | None = None) -> list[str]:
    """Copy results/*.md into bench/README.md between <!-- results:NAME --> and <!-- /results:NAME --> markers."""
    import re

    results = Path(results)
    readme = Path(readme) if readme else Path(__file__).with_name("README.md")
    text, done = readme.read_text(), []
    for name in re.findall(r"<!-- results:([\w.-]+) -->", text):
        md = results / f"{name}.md"
        if not md.is_file():
            continue
        body = re.sub(r"^## ", "#### ", md.read_text().strip(), flags=re.M)
        text = re.sub(rf"(<!-- results:{re.escape(name)} -->\n).*?(<!-- /results:{re.escape(name)} -->)",
                      lambda m: m.group(1) + body + "\n" + m.group(2), text, flags=re.S)
        done.append(name)
    readme.write_text(text)
    return done


# --------------------------------------------------------------------------- every method x residual
RESIDUALS = ("position", "pose", "matrix")


def _position_check(robot, check: Checker, q, T: pin.SE3) -> tuple[bool, float]:
    """(success, |p(q) - p_target|) for the position residual: it only reaches the position."""
    q = check.as_q(q)
    if q is None or not np.all(np.isfinite(q)):
        return False, math.inf
    pin.forwardKinematics(check.model, check.data, q)
    M = pin.updateFramePlacement(check.model, check.data, check.fid)
    err = float(np.linalg.norm(M.translation - T.translation))
    inside = bool(np.all(q >= robot.lower - check.limit_tol) and np.all(q <= robot.upper + check.limit_tol))
    return err < check.tol and inside, err


def methods_check(robot_name: str = "kinova_j2n6s300", n: int = 500, seed: int = 0, budget: float = 0.005,
                  backend: str = "compiled", log=print, out: str | Path | None = None,
                  command: str | None = None) -> dict:
    """Every method x residual from the default start (q0=None: the seed table), restarts until `budget`:
    kinik.solve(robot, T, method=m, residual=r, timeout=budget, restarts=10**6, backend=backend), T 4x4.

    Success is the benchmark's check on the returned q: ||log6|| < SUCCESS_TOL and within the limits; for
    the position residual |p(q) - p*| < SUCCESS_TOL m (it does not aim at the orientation). The
    configurations take turns, CHUNK targets at a time."""
    import kinik

    robot = kinik.load(robot_name)
    targets = make_targets(robot, n, seed)
    mats = [np.array(t.T.homogeneous, order="C") for t in targets]
    check = Checker(robot)
    robot.seed_table()
    configs = [(m, r) for m in KINIK_METHODS for r in RESIDUALS]
    from kinik.compiled import compile_kernels
    compile_kernels(robot)  # (compiled or loaded first: else the first solves run on the Pinocchio path meanwhile)
    for m, r in configs:  # warm-up, not recorded
        kinik.solve(robot, mats[0], method=m, residual=r, timeout=budget, restarts=10**6, backend=backend)
    raw = {c: {"ok": [], "err": [], "ns": [], "it": [], "backend": set(), "fail": {}, "fail_starts": []} for c in configs}
    clock = time.perf_counter_ns
    for lo in range(0, n, CHUNK):
        for m, r in configs:
            acc = raw[(m, r)]
            for T, tgt in zip(mats[lo:lo + CHUNK], targets[lo:lo + CHUNK]):
                t0 = clock()
                res = kinik.solve(robot, T, method=m, residual=r, timeout=budget, restarts=10**6, backend=backend)
                acc["ns"].append(clock() - t0)
                ok, err = _position_check(robot, check, res.q, tgt.T) if r == "position" else check(res.q, tgt.T)[:2]
                acc["ok"].append(ok)
                acc["err"].append(err)
                acc["it"].append(res.iterations_total)
                acc["backend"].add(res.backend)
                if not ok:  # why: the budget ran out ("timeout") or every start stalled; and how many starts
                    why = res.message.split(" (")[0]
                    acc["fail"][why] = acc["fail"].get(why, 0) + 1
                    acc["fail_starts"].append(res.starts)
    rows = []
    for m, r in configs:
        acc = raw[(m, r)]
        ns = np.array(acc["ns"]) / 1e3
        rows.append({"method": m, "residual": r, "success_pct": 100.0 * float(np.mean(acc["ok"])),
                     "failures": int(n - np.sum(acc["ok"])), "median_us": float(np.median(ns)),
                     "p90_us": float(np.percentile(ns, 90)), "iterations_median": float(np.median(acc["it"])),
                     "backend": ",".join(sorted(acc["backend"])), "failure_messages": acc["fail"],
                     "failure_starts_median": float(np.median(acc["fail_starts"])) if acc["fail_starts"] else None})
        log(f"  {m:20s} {r:8s} {rows[-1]['success_pct']:6.1f} %  median {rows[-1]['median_us']:.0f} us")
    result = {"robot": robot_name, "n_targets": n, "seed": seed, "budget_s": budget, "backend": backend,
              "call": f"kinik.solve(robot, T, method=m, residual=r, timeout={budget:g}, restarts=10**6, "
                      f"backend={backend!r}), T 4x4, q0=None (the seed table)",
              "success": f"||log6(T(q)^-1 T*)|| < {SUCCESS_TOL} (position residual: |p(q) - p*| < {SUCCESS_TOL} m) "
                         "and q within limits, checked by the benchmark",
              "command": command, "load_average_1_5_15min_at_end": list(os.getloadavg()),
              "versions": _versions(), "rows": rows}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"methods_{_slug(robot_name)}.json").write_text(json.dumps(_jsonable(result), indent=1) + "\n")
        (out / f"methods_{_slug(robot_name)}.md").write_text(methods_markdown(result))
    return result


def methods_markdown(result: dict) -> str:
    by = {(r["method"], r["residual"]): r for r in result["rows"]}
    lines = [f"## Every method x residual, {result['robot']}: {result['n_targets']} random poses (seed "
             f"{result['seed']}), {result['budget_s'] * 1e3:g} ms of restarts, backend {result['backend']!r}", "",
             f"Call: `{result['call']}`. Success: {result['success']}. Cell: success % (median µs, median "
             "iterations); the position column reaches the position only, and is judged on it.", "",
             "| method | " + " | ".join(RESIDUALS) + " |", "|---|" + "---|" * len(RESIDUALS)]
    for m in KINIK_METHODS:
        cells = []
        for r in RESIDUALS:
            row = by[(m, r)]
            flag = "" if row["success_pct"] >= 99.0 else " **< 99 %**"
            cells.append(f"{row['success_pct']:.1f} %{flag} ({row['median_us']:.0f} µs, {row['iterations_median']:.0f} it)")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    fails = [r for r in result["rows"] if r["failures"]]
    if fails:
        lines += ["", "Failures: why the solve stopped (kinik's message) and the median number of starts it tried:", ""]
        lines += [f"- {r['method']} x {r['residual']}: {r['failures']} — "
                  + ", ".join(f"{k}: {v}" for k, v in r["failure_messages"].items())
                  + f"; {r['failure_starts_median']:.0f} starts" for r in fails]
    worst = min(result["rows"], key=lambda r: r["success_pct"])
    lines += ["", f"Lowest: {worst['method']} x {worst['residual']}, {worst['success_pct']:.1f} % "
              f"({worst['failures']} failures). Backends that ran: "
              f"{', '.join(sorted({r['backend'] for r in result['rows']}))}.", ""]
    if result.get("command"):
        lines += [f"Command: `{result['command']}`; load average at the end "
                  f"{np.round(result['load_average_1_5_15min_at_end'], 2).tolist()}; kinik "
                  f"{result['versions'].get('git commit')}", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- cost of an iteration
def iteration_costs(robot_name: str = "kinova_j2n6s300", n: int = 40, rounds: int = 5, seed: int = 0,
                    max_iter: int = 30, noise: float = 0.3, backends=("compiled", "pinocchio"), log=print,
                    out: str | Path | None = None, command: str | None = None) -> dict:
    """Microseconds per iteration of each method x residual x backend: a fixed set of n solves, each from a
    fixed start (its target's q plus N(0, noise) rad, clipped to the limits), one run (restarts=0), timed
    twice: with max_iter=1 and with max_iter. Per round and configuration: time / iterations over the
    set (max_iter); the spread is over rounds. Then, from each solve's fastest time over the rounds
    (preemption on a shared machine only ever adds time), the marginal cost of an iteration
    (T_max - T_1) / (I_max - I_1) and what is left, (T_1 - I_1 * marginal) / n, the fixed cost per
    solve (argument checks, set-up, the result). The configurations take turns inside each round."""
    import kinik

    robot = kinik.load(robot_name)
    rng = np.random.default_rng(seed + 99)
    targets = make_targets(robot, n, seed + 1)
    mats = [np.array(t.T.homogeneous, order="C") for t in targets]
    starts = [np.clip(t.q + rng.normal(0.0, noise, robot.nq), robot.lower, robot.upper) for t in targets]
    configs = [(b, m, r) for b in backends for m in KINIK_METHODS for r in RESIDUALS]
    for b, m, r in configs:  # warm-up (compiles on a cold cache), not recorded
        res = kinik.solve(robot, mats[0], q0=starts[0], method=m, residual=r, backend=b, restarts=0, max_iter=2)
        assert res.backend == b, (res.backend, b)
    per = {c: {"ratio": [], "full": [], "one": [], "i_full": 0, "i_one": 0} for c in configs}
    clock = time.perf_counter_ns

    def timed_set(b, m, r, k):
        us, its = np.zeros(n), 0
        for i in range(n):
            t0 = clock()
            res = kinik.solve(robot, mats[i], q0=starts[i], method=m, residual=r, backend=b, restarts=0, max_iter=k)
            us[i] = (clock() - t0) / 1e3
            its += res.iterations_total
        return us, its

    for k in range(rounds):
        for c in configs:
            t_full, per[c]["i_full"] = timed_set(*c, max_iter)
            t_one, per[c]["i_one"] = timed_set(*c, 1)
            per[c]["ratio"].append(t_full.sum() / per[c]["i_full"])
            per[c]["full"].append(t_full)
            per[c]["one"].append(t_one)
        log(f"  round {k + 1}/{rounds} done")
    rows = []
    for (b, m, r), v in per.items():
        t_full, t_one = np.min(v["full"], axis=0).sum(), np.min(v["one"], axis=0).sum()  # each solve's fastest
        di = v["i_full"] - v["i_one"]
        marginal = (t_full - t_one) / di if di > 0 else math.nan
        rows.append({"backend": b, "method": m, "residual": r, "iterations_per_set": v["i_full"],
                     "us_per_iteration": _spread_of(v["ratio"]), "marginal_us_per_iteration": marginal,
                     "fixed_us_per_solve": (t_one - v["i_one"] * marginal) / n if di > 0 else math.nan})
    result = {"machine_probe_ms_end": machine_probe_ms(), "robot": robot_name, "n_solves": n, "rounds": rounds,
              "seed": seed, "max_iter": max_iter, "start": f"target q + N(0, {noise}) rad, clipped to the limits",
              "command": command,
              "call": f"kinik.solve(robot, T, q0=start, method=m, residual=r, backend=b, restarts=0, max_iter={max_iter} or 1)",
              "load_average_1_5_15min_at_end": list(os.getloadavg()), "versions": _versions(), "rows": rows}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"iterations_{_slug(robot_name)}.json").write_text(json.dumps(_jsonable(result), indent=1) + "\n")
        (out / f"iterations_{_slug(robot_name)}.md").write_text(iterations_markdown(result))
    return result


def _spread_of(xs) -> dict:
    xs = np.asarray(xs, dtype=float)
    return {"median": float(np.median(xs)), "min": float(np.min(xs)), "max": float(np.max(xs))}


def iterations_markdown(result: dict) -> str:
    by = {(r["backend"], r["method"], r["residual"]): r for r in result["rows"]}
    backends = list(dict.fromkeys(r["backend"] for r in result["rows"]))
    lines = [f"## µs per iteration, {result['robot']}: {result['n_solves']} fixed solves x {result['rounds']} "
             "interleaved rounds", "",
             f"Call: `{result['call']}`, start: {result['start']}. µs / iteration: time / iterations over the set "
             f"(max_iter={result['max_iter']}), median over the rounds [min–max]. Marginal: (T_max − T_1) / (I_max − I_1) "
             "between the set at max_iter and at max_iter=1, each solve's fastest time over the rounds (preemption only "
             "adds time): the cost of one more iteration; fixed: what a solve costs besides its iterations, the same "
             "way. Iterations in one set in the last column.", "",
             "| backend | method | residual | µs / iteration | marginal µs per iteration | fixed µs per solve | iterations |",
             "|---|---|---|---|---|---|---|"]
    for b in backends:
        for m in KINIK_METHODS:
            for r in RESIDUALS:
                row = by[(b, m, r)]
                u, s, a = row["us_per_iteration"], row["marginal_us_per_iteration"], row["fixed_us_per_solve"]
                lines.append(f"| {b} | {m} | {r} | {u['median']:.2f} [{u['min']:.2f}–{u['max']:.2f}] | "
                             f"{s:.2f} | {a:.1f} | {row['iterations_per_set']} |")
    if len(backends) == 2:
        lines += ["", f"Ratio {backends[1]} / {backends[0]} (marginal µs per iteration, medians):", "",
                  "| method | " + " | ".join(RESIDUALS) + " |", "|---|" + "---|" * len(RESIDUALS)]
        for m in KINIK_METHODS:
            cells = [f"{by[(backends[1], m, r)]['marginal_us_per_iteration'] / by[(backends[0], m, r)]['marginal_us_per_iteration']:.1f}x"
                     for r in RESIDUALS]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
    lines += ["", f"Command: `{result.get('command')}`; load average at the end "
              f"{np.round(result['load_average_1_5_15min_at_end'], 2).tolist()}, speed probe "
              f"{result.get('machine_probe_ms_end', float('nan')):.1f} ms (100k Python additions: lower is faster); kinik "
              f"{result['versions'].get('git commit')}", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- several runs
def spread(folders, out: str | Path | None = None) -> dict:
    """kinik's default (4x4, SE3) over RTB ik_LM across runs: each folder holds one run's {robot}.json."""
    runs = {}
    for folder in map(Path, folders):
        for f in sorted(folder.glob("*.json")):
            data = json.loads(f.read_text())
            if "rows" not in data or "headline" not in data:  # (a `python -m bench` robot file; not methods_*.json)
                continue
            data["headline"] = headline(data)  # recomputed: the same criteria for every run
            runs.setdefault(data["robot"], []).append((str(folder), data))
    result = {}
    for robot, items in runs.items():
        per = []
        for folder, data in items:
            h = data["headline"]
            rtb = next((r for r in data["rows"] if r["name"] == RTB_ROW and r["available"]), None)
            entry = {"run": folder, "commit": data["versions"].get("git commit"),
                     "kinik sha1": next((v for k, v in data["versions"].items() if k.startswith("kinik/")), None),
                     "load": data.get("load_average_1_5_15min_at_end"),
                     "rtb_median_us": rtb["time_us"]["median"] if rtb else None,
                     "rtb_success_pct": rtb["success_pct"] if rtb else None,
                     "probe_ms": data.get("machine_probe_ms_start_end")}
            for key, name in (("4x4", DEFAULT_ROW), ("se3", SE3_ROW)):
                r = h.get(name)
                if r:
                    entry[key] = {k: r[k] for k in ("median_us", "p90_us", "success_pct", "median_over_rtb_ik_LM",
                                                    "p90_over_rtb_ik_LM", "best_p90")}
            per.append(entry)
        result[robot] = per
    if out is not None:
        Path(out).write_text(spread_markdown(result))
    return result


def spread_markdown(result: dict) -> str:
    lines = ["## kinik's default call over RTB ik_LM, across runs", "",
             "Each run: `python -m bench` on both robots, every solver interleaved 50 targets at a time. "
             "Ratio = kinik's median / RTB ik_LM's median in the same run. Speed probe: ms for 100k Python "
             "additions at the start and end of the robot's run (lower is faster: it tracks the load).", ""]
    for robot, per in result.items():
        lines += [f"### {robot}", "",
                  "| run | commit | kinik sources sha1 | 4x4: median µs | ratio | p90 ratio | success % | best p90 "
                  "| SE3: median µs | ratio | p90 ratio | success % | best p90 | RTB median µs | RTB success % | load "
                  "| speed probe ms |", "|" + "---|" * 17]
        for e in per:
            cells = []
            for key in ("4x4", "se3"):
                r = e.get(key) or {}
                cells += [f"{r.get('median_us', float('nan')):.1f}", f"{r.get('median_over_rtb_ik_LM') or float('nan'):.3f}",
                          f"{r.get('p90_over_rtb_ik_LM') or float('nan'):.3f}", f"{r.get('success_pct', float('nan')):.1f}",
                          "yes" if r.get("best_p90") else "no"]
            lines.append(f"| {e['run']} | {e['commit']} | {e['kinik sha1']} | " + " | ".join(cells) +
                         f" | {e['rtb_median_us'] or float('nan'):.1f} | {e['rtb_success_pct'] or float('nan'):.1f} | "
                         f"{np.round(e['load'] or [], 1).tolist()} | {np.round(e.get('probe_ms') or [], 1).tolist()} |")
        for key in ("4x4", "se3"):
            ratios = [e[key]["median_over_rtb_ik_LM"] for e in per if e.get(key) and e[key]["median_over_rtb_ik_LM"]]
            if ratios:
                lines.append(f"\n{key}: median ratio over {len(ratios)} runs {np.median(ratios):.3f}, "
                             f"range {min(ratios):.3f}–{max(ratios):.3f}")
        lines.append("")
    return "\n".join(lines) + "\n"
