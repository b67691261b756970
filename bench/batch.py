"""Batch IK throughput: kinik.solve_many against loops of RTB's ik_LM and TRAC-IK, same targets, same run.

Protocol (as bench.ik): N configurations drawn within the joint limits (seeded), their FK poses as
targets; a target is solved when the returned q satisfies ||log6(T(q)^-1 T*)|| < 1e-5 and lies
within the limits, checked here (bench.ik.Checker), whatever the solver says. Each solver gets the
whole list; the wall time of the whole batch is measured (target conversion untimed, garbage collector on). The
solvers take turns, in a rotating order, `runs` times (a shared machine's speed changes fall on all
of them); the report gives each one's median and spread, and each kinik row's ratio to the RTB loop
of the same run.

The memory probe (`memory`) runs in a subprocess: peak RSS (getrusage ru_maxrss) of solve_many over N
Kinova position targets against the process's RSS before the batch and the arrays' own size.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

from .ik import Checker, _jsonable, _versions, make_targets, start_configuration
from .peers import PeerUnavailable, RTBPeer, TracIKPeer

__all__ = ["run_batch", "batch_markdown", "measure_memory", "memory_markdown"]


class _Row:
    """One solver of the comparison: `solve()` solves every target and returns the q's (N rows; None: no answer)."""

    def __init__(self, name, solve, settings):
        self.name, self.solve, self.settings = name, solve, settings
        self.seconds, self.success = [], []


def _kinik_rows(robot, T, cores):
    import kinik

    rows = []
    for w in sorted({1, cores}):
        rows.append(_Row(f"kinik solve_many, workers={w}",
                         lambda w=w: kinik.solve_many(robot, T, workers=w, progress=False).q,
                         {"call": f"kinik.solve_many(robot, T, workers={w})", "q0": "None (seed table)",
                          "tol": 1e-6, "restarts": 20, "residual": "pose", "method": "levenberg-marquardt"}))
    return rows


def _peer_row(peer, robot, targets, start, budget, seed):
    peer.setup(robot, start.copy(), budget, seed)
    prepared = [peer.prepare(t.T) for t in targets]

    def loop():
        return [peer.solve(p).q for p in prepared]

    return _Row(f"{peer.name} loop", loop, {**peer.settings, "loop": "one call per target, in Python"})


def _torch_row(robot, targets, start, seed):
    """pytorch-kinematics' batched PseudoInverseIK on the CPU, all targets in one call."""
    try:
        import pytorch_kinematics as pk
        import torch
    except ImportError as err:
        raise PeerUnavailable(f"pytorch-kinematics is not installed ({err})") from None
    from .peers import _need_urdf, urdf_without_geometry

    path = _need_urdf(robot)
    default = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)  # (the URDF's numbers are parsed into the default dtype: float32 loses 1e-7 m)
    try:
        chain = pk.build_serial_chain_from_urdf(urdf_without_geometry(path).encode(), robot.ee)
    finally:
        torch.set_default_dtype(default)
    chain = chain.to(dtype=torch.float64)
    if len(chain.get_joint_parameter_names()) != robot.nv:
        raise PeerUnavailable(f"its chain has {len(chain.get_joint_parameter_names())} joints, kinik's robot {robot.nv}")
    # its FK agrees with Pinocchio's to ~1.5e-7 only (its URDF parsing rounds somewhere; RTB's and TRAC-IK's to
    # 1e-15): 70x below the success threshold, and success is judged with Pinocchio's FK anyway
    fk_rng = np.random.default_rng(seed + 4)
    fk_error = max(float(np.abs(chain.forward_kinematics(torch.tensor(q)[None]).get_matrix()[0].numpy()
                                - robot.fk(q).homogeneous).max()) for q in robot.random_configurations(5, fk_rng))
    if not fk_error < 1e-6:
        raise PeerUnavailable(f"its FK differs from Pinocchio's by {fk_error:.3g} (joint order or end frame differ)")
    lim = torch.tensor(np.stack([robot.lower, robot.upper]), dtype=torch.float64)
    retries, iters = 10, 50
    ik = pk.PseudoInverseIK(chain, max_iterations=iters, num_retries=retries, joint_limits=lim.T,
                            early_stopping_any_converged=True, pos_tolerance=1e-6, rot_tolerance=1e-6)
    M = torch.tensor(np.array([t.T.homogeneous for t in targets]), dtype=torch.float64)
    goal = pk.Transform3d(matrix=M, dtype=torch.float64)
    settings = {"solver": "PseudoInverseIK (its defaults otherwise: lr 1, lm_damping 0.1)", "max_iterations": iters,
                "num_retries": retries, "early_stopping_any_converged": True,
                "tolerances (pos m, rot rad)": 1e-6, "joint_limits": "kinik's", "torch threads": torch.get_num_threads(),
                "fk error vs pinocchio": fk_error, "answer": "the best retry (lowest error) per target"}

    def solve():
        with torch.no_grad():
            sol = ik.solve(goal)
        err = sol.err_pos + sol.err_rot  # (N, retries)
        best = torch.argmin(err, dim=1)
        return sol.solutions[torch.arange(len(targets)), best].numpy()

    return _Row("pytorch-kinematics PseudoInverseIK (batched)", solve, settings)


def run_batch(robot_name: str = "kinova_j2n6s300", n: int = 2000, seed: int = 0, runs: int = 5,
              budget: float = 0.005, peers=("rtb", "tracik", "torch"), out: str | Path | None = None,
              log=print, command: str | None = None) -> dict:
    import kinik

    robot = kinik.load(robot_name)
    cores = os.cpu_count() or 1
    targets = make_targets(robot, n, seed)
    T = np.array([t.T.homogeneous for t in targets])  # (untimed: kinik's input)
    check = Checker(robot)
    start = start_configuration(robot)
    rows, unavailable = _kinik_rows(robot, T, cores), {}
    makers = {"rtb": lambda: _peer_row(RTBPeer("LM", slimit=100), robot, targets, start, budget, seed),  # RTB's default slimit
              "tracik": lambda: _peer_row(TracIKPeer(), robot, targets, start, budget, seed),
              "torch": lambda: _torch_row(robot, targets, start, seed)}
    for p in peers:
        try:
            rows.append(makers[p]())
        except PeerUnavailable as err:
            unavailable[p] = str(err)
            log(f"  {p}: NOT AVAILABLE - {err}")
    for row in rows:  # warm-up, untimed: numba's cache, the seed table, imports
        row.solve()
    for r in range(runs):
        order = rows[r % len(rows):] + rows[:r % len(rows)]
        for row in order:
            t0 = time.perf_counter()
            qs = row.solve()
            dt = time.perf_counter() - t0
            ok = sum(check(q, t.T)[0] for q, t in zip(qs, targets))
            row.seconds.append(dt)
            row.success.append(100.0 * ok / n)
        log(f"  run {r + 1}/{runs}: " + ", ".join(f"{row.name} {row.seconds[-1]:.3f} s" for row in rows))
    rtb = next((row for row in rows if row.name.startswith("rtb")), None)
    table = []
    for row in rows:
        s = np.array(row.seconds)
        entry = {"name": row.name, "seconds": row.seconds, "seconds_median": float(np.median(s)),
                 "seconds_min": float(s.min()), "seconds_max": float(s.max()),
                 "targets_per_s_median": float(n / np.median(s)), "success_pct": row.success,
                 "settings": row.settings}
        if rtb is not None:
            ratio = s / np.array(rtb.seconds)  # the same run's RTB loop
            entry.update(ratio_to_rtb=ratio.tolist(), ratio_to_rtb_median=float(np.median(ratio)),
                         ratio_to_rtb_min=float(ratio.min()), ratio_to_rtb_max=float(ratio.max()))
        table.append(entry)
    result = {"robot": robot_name, "n_targets": n, "seed": seed, "runs": runs, "cpus": cores,
              "success": "||log6(T(q)^-1 T*)|| < 1e-5 and q within the limits, checked from the returned q",
              "rows": table, "unavailable": unavailable, "command": command,
              "load_average_1_5_15min_at_end": list(os.getloadavg()), "versions": _versions()}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "batch.json").write_text(json.dumps(_jsonable(result), indent=1) + "\n")
        (out / "batch.md").write_text(batch_markdown(result))
    return result


def batch_markdown(result: dict) -> str:
    n = result["n_targets"]
    lines = [f"## Batch IK: {result['robot']}, {n} random reachable poses, seed {result['seed']}, "
             f"{result['runs']} interleaved runs, {result['cpus']} CPUs (shared)", "",
             f"Success: {result['success']}. Wall time of the whole batch; ratio: over the RTB loop of the same run.", "",
             "| solver | success % (min-max over runs) | wall s median (min-max) | targets/s (median) "
             "| ratio to RTB loop median (min-max) |", "|---|---|---|---|---|"]
    for r in result["rows"]:
        ok = r["success_pct"]
        ratio = (f"{r['ratio_to_rtb_median']:.3f} ({r['ratio_to_rtb_min']:.3f}-{r['ratio_to_rtb_max']:.3f})"
                 if "ratio_to_rtb_median" in r else "-")
        lines.append(f"| {r['name']} | {min(ok):.2f}-{max(ok):.2f} | {r['seconds_median']:.3f} "
                     f"({r['seconds_min']:.3f}-{r['seconds_max']:.3f}) | {r['targets_per_s_median']:.0f} | {ratio} |")
    for name, why in result["unavailable"].items():
        lines.append(f"| {name} | not available: {why} | | | |")
    lines += ["", "Settings:"]
    for r in result["rows"]:
        lines.append(f"- {r['name']}: " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                                     for k, v in r["settings"].items()))
    lines += ["", f"Command: `{result['command']}`" if result.get("command") else "",
              f"Load average at the end: {np.round(result['load_average_1_5_15min_at_end'], 2).tolist()}; versions: "
              + ", ".join(f"{k} {v}" for k, v in result["versions"].items() if v), ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- memory
_MEMORY_CHILD = textwrap.dedent("""
    import json, os, resource, sys
    import numpy as np
    import kinik

    def rss_kb():  # the current resident set (kB), from /proc
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))

    n, workers = int(sys.argv[1]), int(sys.argv[2])
    robot = kinik.load("kinova_j2n6s300")
    rng = np.random.default_rng(0)
    P = np.empty((n, 3))
    for lo in range(0, n, 10_000):  # reachable positions, made in chunks (no (n, nq) temporary)
        Q = robot.random_configurations(min(10_000, n - lo), rng)
        P[lo:lo + len(Q)] = [robot.fk(q).translation for q in Q]
    kinik.solve_many(robot, P[:200], workers=workers, progress=False)  # numba's cache, the seed table: the baseline
    before_kb = rss_kb()
    peak_before_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    res = kinik.solve_many(robot, P, workers=workers, progress=False)
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    arrays = P.nbytes + sum(getattr(res, k).nbytes for k in kinik.BatchResult._ARRAYS)
    print(json.dumps({"n": n, "workers": workers, "rss_before_batch_kb": before_kb, "maxrss_before_batch_kb": peak_before_kb,
                      "maxrss_after_batch_kb": peak_kb, "arrays_bytes": arrays, "result_arrays_bytes": arrays - P.nbytes,
                      "targets_bytes": P.nbytes, "success_pct": 100 * res.success_rate, "seconds": res.time}))
""")


def measure_memory(n: int = 1_000_000, workers: int | None = None, log=print) -> dict:
    """Peak RSS of solve_many over n Kinova position targets, in a fresh subprocess (so nothing else is counted)."""
    workers = workers or os.cpu_count() or 1
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", _MEMORY_CHILD, str(n), str(workers)], capture_output=True, text=True,
                          env=env, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"the memory probe failed: {proc.stderr.strip()[-2000:]}")
    m = json.loads(proc.stdout.strip().splitlines()[-1])
    m["peak_growth_bytes"] = (m["maxrss_after_batch_kb"] - m["rss_before_batch_kb"]) * 1024
    m["peak_growth_over_result_arrays"] = m["peak_growth_bytes"] / m["result_arrays_bytes"]
    log(memory_markdown(m))
    return m


def memory_markdown(m: dict) -> str:
    mb = 1 / 2**20
    return (f"{m['n']:,} Kinova position targets, workers={m['workers']}: peak RSS {m['maxrss_after_batch_kb'] / 1024:.0f} MB; "
            f"RSS before the batch (kinik, numba, seed table, and the targets: {m['targets_bytes'] * mb:.0f} MB) "
            f"{m['rss_before_batch_kb'] / 1024:.0f} MB; growth during the batch {m['peak_growth_bytes'] * mb:.0f} MB "
            f"against {m['result_arrays_bytes'] * mb:.0f} MB of result arrays "
            f"({m['peak_growth_over_result_arrays']:.2f}x); {m['success_pct']:.2f} % solved in {m['seconds']:.0f} s.")
