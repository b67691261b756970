"""python -m bench branches: kinik.solve_all against EAIK's analytic branches on example-robot-data's UR5.

Per pose (FK of a random configuration within the limits): EAIK's branches within the limits (their FK
checked here, its end frame mapped to kinik's tool0 by a fixed offset found from one pose), and kinik's
`solve_all(robot, T)` with its defaults. Reported: the share of EAIK's branches kinik finds (the same
within 1e-3 rad, every angle modulo 2 pi), kinik's branches failing FK (pose error over 1e-5), and the
median and p90 time of each (EAIK and kinik interleaved pose by pose).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pinocchio as pin


def _wrapped(a, b) -> float:
    d = (np.asarray(a) - np.asarray(b) + math.pi) % (2 * math.pi) - math.pi
    return float(np.abs(d).max())


def run_branches(n: int = 200, seed: int = 0, out: str | None = "bench/results", command: str = "") -> dict:
    import kinik
    from eaik.IK_URDF import UrdfRobot
    from kinik.compiled import compile_kernels
    from kinik.loading import ERD_ROBOTS, erd_share_dir

    from .ik import _kinik_source, _versions

    robot = kinik.load("ur5")
    compile_kernels(robot)
    robot.seed_table()
    bot = UrdfRobot(str(erd_share_dir() / "example-robot-data" / "robots" / ERD_ROBOTS["ur5"].urdf))
    q = robot.random_configuration(seed + 12345)
    offset = np.linalg.inv(bot.fwdKin(q)) @ robot.fk(q).homogeneous
    inverse = np.linalg.inv(offset)
    kinik.solve_all(robot, robot.fk(q).homogeneous)  # (one untimed call: first-use caches)
    rng = np.random.default_rng(seed)
    theirs_total = found = bad = ours_total = 0
    t_eaik, t_kinik, counts = [], [], []
    for _ in range(n):
        T = robot.fk(robot.random_configuration(rng)).homogeneous
        t = time.perf_counter()
        sol = bot.IK(T @ inverse)
        t_eaik.append(time.perf_counter() - t)
        theirs = [x for x in sol.Q if robot.within_limits(x)
                  and np.linalg.norm(pin.log6(robot.fk(x).inverse() * pin.SE3(T)).vector) < 1e-6]
        t = time.perf_counter()
        ours = kinik.solve_all(robot, T)
        t_kinik.append(time.perf_counter() - t)
        theirs_total += len(theirs)
        ours_total += len(ours)
        found += int(sum(min((_wrapped(x, y) for y in ours.q), default=np.inf) < 1e-3 for x in theirs))
        bad += int(sum(np.linalg.norm(pin.log6(robot.fk(y).inverse() * pin.SE3(T)).vector) > 1e-5 for y in ours.q))
        counts.append(ours.starts)
    result = {"command": command, "n": n, "seed": seed, "versions": {**_versions(), **_kinik_source()},
              "eaik branches within limits": theirs_total, "kinik branches": ours_total,
              "eaik branches kinik found %": 100.0 * found / max(theirs_total, 1), "kinik branches failing FK": bad,
              "eaik median us": float(np.median(t_eaik) * 1e6), "eaik p90 us": float(np.percentile(t_eaik, 90) * 1e6),
              "kinik median ms": float(np.median(t_kinik) * 1e3), "kinik p90 ms": float(np.percentile(t_kinik, 90) * 1e3),
              "kinik starts median": float(np.median(counts))}
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "branches.json").write_text(json.dumps(result, indent=1) + "\n")
        (Path(out) / "branches.md").write_text(branches_markdown(result))
    return result


def branches_markdown(r: dict) -> str:
    return "\n".join([
        f"# Every branch of the UR5: `{r['command'] or 'python -m bench branches'}`", "",
        f"{r['n']} poses (FK of random configurations), seed {r['seed']}, kinik {r['versions'].get('git commit')}.", "",
        "| | branches (within the limits) | found of EAIK's | failing FK | median | p90 |", "|---|---|---|---|---|---|",
        f"| EAIK (analytic) | {r['eaik branches within limits']} | – | – | {r['eaik median us']:.0f} µs | {r['eaik p90 us']:.0f} µs |",
        f"| `kinik.solve_all(robot, T)` | {r['kinik branches']} | {r['eaik branches kinik found %']:.2f} % | "
        f"{r['kinik branches failing FK']} | {r['kinik median ms']:.2f} ms | {r['kinik p90 ms']:.2f} ms |", "",
        f"kinik's median number of single starts per pose: {r['kinik starts median']:.0f}.", ""])
