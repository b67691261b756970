"""The call where applications make it: between calls, real programs do other work and the caches go cold.

python -m bench sweep [--robot NAME] [-n N] [--sizes 0,4,32] [--seed S] [--out DIR]

For each sweep size (MB) and each of N targets (FK poses of random configurations), in turns: a numpy
sweep of that size (every 8 bytes of a buffer written, evicting the caches), then one timed call of
each solver, each after its own sweep:

    kinik      kinik.solve(robot, T)                   T a 4x4 array, defaults
    kinik q0   kinik.solve(robot, T, q0=q_near)        a warm start: the target's q plus 0.05 rad noise
    rtb        RTB ik_LM (C++), from the benchmark's start, as `python -m bench` runs it

Reported: the median and p90 (us) of each, and kinik's median over RTB's in the same sweep.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import kinik
from kinik.compiled import compile_kernels

from .ik import Checker
from .peers import PeerUnavailable, RTBPeer

SIZES_MB = (0, 4, 32)


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def run_sweep(robot_name: str = "panda", n: int = 300, sizes=SIZES_MB, seed: int = 0, out: str | None = None,
              command: str = "", log=print) -> dict:
    robot = kinik.load(robot_name)
    rng = np.random.default_rng(seed)
    qs = robot.random_configurations(n, rng)
    targets = [robot.fk(q).homogeneous for q in qs]
    near = [np.clip(q + rng.normal(0, 0.05, q.size), robot.lower, robot.upper) for q in qs]
    start = robot.neutral()
    rtb = RTBPeer()
    try:
        rtb.setup(robot, start, 0.005, seed)
    except PeerUnavailable as err:
        log(f"rtb: {err}")
        rtb = None
    check = Checker(robot)
    prepared = [rtb.prepare(pin.SE3(T)) if rtb is not None else None for T in targets]  # (untimed, as in bench.ik)
    compile_kernels(robot)  # (compiled or loaded first: else the first solves run on the Pinocchio path meanwhile)
    for T in targets[:20]:  # (compiled, seed table built: the first solve is `python -m bench first`'s)
        kinik.solve(robot, T)
    rows = []
    for mb in sizes:
        buf = np.zeros(max(1, int(mb * 2**20) // 8))
        times = {"kinik": [], "kinik q0": [], "rtb": []}
        ok = {"kinik": 0, "kinik q0": 0, "rtb": 0}
        for T, T_rtb, q_near in zip(targets, prepared, near):
            calls = {"kinik": lambda: kinik.solve(robot, T), "kinik q0": lambda: kinik.solve(robot, T, q0=q_near)}
            if rtb is not None:
                calls["rtb"] = lambda: rtb.solve(T_rtb)
            for name, fn in calls.items():
                if mb:
                    buf += 1.0  # the other work: every cache line of the buffer written
                t = time.perf_counter()
                res = fn()
                times[name].append(time.perf_counter() - t)
                ok[name] += check(res.q, pin.SE3(T))[0]  # (the benchmark's own verdict: FK and the limits)
        row = {"sweep MB": mb}
        for name, ts in times.items():
            if ts:
                row[name] = {"median us": float(np.median(ts) * 1e6), "p90 us": float(np.percentile(ts, 90) * 1e6),
                             "success": ok[name] / len(ts)}
        if times["rtb"]:
            row["kinik / rtb"] = row["kinik"]["median us"] / row["rtb"]["median us"]
            row["kinik q0 / rtb"] = row["kinik q0"]["median us"] / row["rtb"]["median us"]
        rows.append(row)
        log(json.dumps(row))
    result = {"robot": robot_name, "n": n, "seed": seed, "command": command, "rows": rows,
              "kinik": kinik.__version__, "date": time.strftime("%Y-%m-%d")}
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / f"sweep_{robot_name}.json").write_text(json.dumps(result, indent=1) + "\n")
        (Path(out) / f"sweep_{robot_name}.md").write_text(sweep_markdown(result))
    return result


def sweep_markdown(result: dict) -> str:
    lines = [f"Cold caches between calls, {result['robot']}, {result['n']} targets ({result['date']}; "
             f"`{result['command']}`): median (p90) us per call",
             "", "| sweep before each call | kinik default | kinik warm start (q0) | RTB ik_LM | kinik / RTB | "
             "warm start / RTB |", "|---|---|---|---|---|---|"]
    for row in result["rows"]:
        def cell(name):
            r = row.get(name)
            return "–" if r is None else f"{r['median us']:.0f} ({r['p90 us']:.0f})"
        ratio = f"{row['kinik / rtb']:.2f}" if "kinik / rtb" in row else "–"
        ratio_q0 = f"{row['kinik q0 / rtb']:.2f}" if "kinik q0 / rtb" in row else "–"
        lines.append(f"| {row['sweep MB']} MB | {cell('kinik')} | {cell('kinik q0')} | {cell('rtb')} | {ratio} | "
                     f"{ratio_q0} |")
    return "\n".join(lines) + "\n"
