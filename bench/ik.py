"""The IK benchmark: TRAC-IK's protocol, every solver on the same targets, success judged here.

Protocol (TRAC-IK's README): N configurations drawn uniformly within the joint
limits (seeded), their FK poses as targets, full 6-D pose. A solve succeeds when
the q it returns satisfies ||log6(T(q)^-1 T_target)|| < 1e-5 AND lies within
the joint limits, both checked here with Pinocchio's FK on kinik's model; the
solver's own success flag is only recorded (as "false claims" when it is
wrong). Each solve has a time budget (5 ms) spent on random restarts. Times are
time.perf_counter_ns around the solve call alone, with the garbage collector
off; target conversions and set-up are outside the timing.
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

from .peers import DEFAULT_ROW, KINIK_METHODS, Peer, PeerUnavailable, make_peers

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
]

SUCCESS_TOL = 1e-5  # ||log6(T(q)^-1 T_target)||
LIMIT_TOL = 1e-9  # rad or m outside a limit still counts as within (float rounding)
PAPER_Q0 = [0.0, 2.9, 1.3, 4.2, 1.4, 0.0]  # the papers' start, Kinova joint angles
PAPER_TARGET = [-0.2, 0.6, 0.4]
PAPER_REPORTED = {"newton": {"iterations": 46, "seconds": 688.9}, "gauss-newton": {"iterations": 23, "seconds": 397.8}}
REFERENCE_ROW = DEFAULT_ROW  # ratios are to kinik as a user calls it by default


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
    """Time peer.solve on every target (GC off); return per-target arrays (ns, iterations, verdicts)."""
    prepared = [peer.prepare(t.T) for t in targets]
    for t in warmup:  # first calls pay imports and caches: not recorded
        peer.solve(peer.prepare(t.T))
    n = len(targets)
    ns = np.zeros(n, dtype=np.int64)
    attempts = [None] * n
    clock = time.perf_counter_ns
    gc.collect()
    gc.disable()
    try:
        for i, tgt in enumerate(prepared):
            t0 = clock()
            a = peer.solve(tgt)
            ns[i] = clock() - t0
            attempts[i] = a
    finally:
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
def _per_call_us(fn, k: int = 2000, repeat: int = 5) -> float:
    best = math.inf
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for _ in range(repeat):
            t0 = clock()
            for _ in range(k):
                fn()
            best = min(best, (clock() - t0) / k)
    finally:
        gc.enable()
    return best / 1e3


def single_call_costs(robot, seed: int = 0, rtb: bool = True) -> dict:
    """Microseconds per call (best of 5 loops of 2000): Pinocchio, kinik's API, and RTB's C++ if installed."""
    q = robot.random_configuration(np.random.default_rng(seed + 7))
    T = robot.fk(robot.random_configuration(np.random.default_rng(seed + 8)))
    model, data, fid = robot.model, robot.model.createData(), robot.frame_id()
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


# --------------------------------------------------------------------------- one robot
def _kinik_source() -> dict:
    """Which kinik was measured: the git commit, and a hash of kinik/*.py (the tree may be ahead of it)."""
    import hashlib
    import subprocess

    import kinik

    pkg = Path(kinik.__file__).resolve().parent
    digest = hashlib.sha1()
    for f in sorted(pkg.glob("*.py")):
        digest.update(f.name.encode() + b"\0" + f.read_bytes())
    out = {"kinik/*.py sha1": digest.hexdigest()[:12]}
    try:
        git = lambda *a: subprocess.run(["git", *a], cwd=pkg, capture_output=True, text=True, timeout=10).stdout.strip()  # noqa: E731
        out["git commit"] = git("rev-parse", "--short", "HEAD") or None
        out["kinik/ uncommitted changes"] = bool(git("status", "--porcelain", "--", "."))
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def _versions() -> dict:
    out = {"python": sys.version.split()[0], **_kinik_source()}
    for dist in ("kinik", "pin", "numpy", "roboticstoolbox-python", "pytracik", "pin-pink", "qpsolvers", "daqp", "ikpy"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def run_robot(robot_name: str, n: int = 1000, seed: int = 0, budget: float = 0.005,
              peers: list[str] | list[Peer] = ("kinik", "rtb", "tracik", "pink", "ikpy"),
              out: str | Path | None = None, warmup: int = 3, max_targets: dict | None = None,
              log=print, command: str | None = None) -> dict:
    """Run every solver on the same n targets; write out/{robot}.json and .md when `out` is given."""
    import kinik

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
    costs = single_call_costs(robot, seed, rtb=any(r["name"].startswith("rtb") for r in rows))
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
        "machine": f"{platform.machine()} {platform.processor() or ''} {platform.system()} {platform.release()}".strip(),
        "versions": _versions(),
        "rows": rows,
        "single_call_us": costs,
        "us_per_iteration (time / iterations, whole run)": per_iter,
    }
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
              f"{np.round(result['load_average_1_5_15min_at_end'] or [], 2).tolist()}; versions: "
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
    gc.disable()
    try:
        for _ in range(repeats):
            t0 = time.perf_counter_ns()
            fn()
            ts.append(time.perf_counter_ns() - t0)
    finally:
        gc.enable()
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
