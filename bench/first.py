"""The first solve in a fresh process: `import kinik`, `kinik.load`, the first `kinik.solve` and the next.

python -m bench first [--robot NAME] [--runs R] [--caches warm|table|cold] [--compile] [--python EXE] [--out DIR]

Each run is a new interpreter (`--python`, default this one) timing, step by step,

    import kinik; robot = kinik.load(name); T = robot.fk(robot.neutral()).homogeneous
    kinik.solve(robot, T)   # the first solve
    kinik.solve(robot, T)   # the second
    kinik.compiled.wait_for_kernel(); kinik.solve(robot, T)   # the kernel ready (cold: compiled meanwhile)

with the disk caches (see the README's "Disk caches") `warm` (numba's compiled kernel and the seed table
stored by a run before, not recorded), `table` (the kernel warm, the seed table built: a robot met for the
first time) or `cold` (both empty: a fresh install; numba compiles the kernel in the background, and the
first solves run on the Pinocchio path meanwhile: each solve's backend is recorded). `kernel_ready_s` is
the time from the start of the process until the kernel is ready. Whether scipy is importable is recorded:
numba's first compiled call imports scipy.linalg when it can (its BLAS check).

With --compile, each run (a fresh cache for `cold`) times `kinik compile` instead: every kernel compiled
ahead of use, as in a container image's build.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from .machine import cpu_ticks, steal_share

_SCRIPT = r"""
import json, sys, time
t0 = time.perf_counter()
import kinik
t1 = time.perf_counter()
robot = kinik.load(sys.argv[1])
T = robot.fk(robot.neutral()).homogeneous
t2 = time.perf_counter()
res = kinik.solve(robot, T)
t3 = time.perf_counter()
kinik.solve(robot, T)
t4 = time.perf_counter()
import kinik.compiled
kinik.compiled.wait_for_kernel()
t5 = time.perf_counter()
then = kinik.solve(robot, T)
print(json.dumps({"import_s": t1 - t0, "load_s": t2 - t1, "first_solve_s": t3 - t2, "second_solve_us": 1e6 * (t4 - t3),
                  "kernel_ready_s": t5 - t0, "success": bool(res.success), "backend": res.backend,
                  "backend_once_ready": then.backend, "scipy_loaded": "scipy" in sys.modules}))
"""

_COMPILE = r"""
import json, subprocess, sys, time
t0 = time.perf_counter()
subprocess.run([sys.executable, "-c", "import sys, kinik.cli; sys.exit(kinik.cli.main(['compile']))"], check=True,
               capture_output=True)  # (what the `kinik compile` script runs)
print(json.dumps({"compile_s": time.perf_counter() - t0}))
"""


def _run(python: str, robot: str, env: dict, script: str = _SCRIPT) -> dict:
    out = subprocess.run([python, "-c", script, robot], env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"the timed process failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_first(robot: str = "kinova_j2n6s300", runs: int = 5, caches: str = "warm", python: str | None = None,
              out: str | None = "bench/results", log=print, compile: bool = False) -> dict:
    if caches not in ("warm", "table", "cold"):
        raise ValueError(f"caches must be 'warm', 'table' or 'cold', got {caches!r}")
    python = python or sys.executable
    base = dict(os.environ)
    if caches == "warm":
        _run(python, robot, base)  # (fills both caches; not recorded)
    rows = []
    start = cpu_ticks()
    for k in range(runs):
        env = dict(base)
        with tempfile.TemporaryDirectory(prefix="kinik-first-") as tmp:
            if caches in ("table", "cold"):
                env["KINIK_CACHE_DIR"] = str(Path(tmp) / "kinik")
            if caches == "cold":
                env["NUMBA_CACHE_DIR"] = str(Path(tmp) / "numba")
            if compile:
                rows.append(_run(python, robot, env, _COMPILE))
                log(f"run {k + 1}: kinik compile {rows[-1]['compile_s']:.1f} s")
                continue
            rows.append(_run(python, robot, env))
        log(f"run {k + 1}: import {rows[-1]['import_s']:.2f} s, first solve {rows[-1]['first_solve_s']:.2f} s "
            f"({rows[-1]['backend']}), second {rows[-1]['second_solve_us']:.0f} us, kernel ready at "
            f"{rows[-1]['kernel_ready_s']:.1f} s")
    res = {"robot": robot, "runs": rows, "caches": caches, "python": python,
           "load_average": list(os.getloadavg()), "steal_share": steal_share(start, cpu_ticks())}
    if compile:
        x = np.array([r["compile_s"] for r in rows])
        name = "compile"
        text = (f"## `kinik compile` in a fresh process, caches {caches}, {runs} runs\n\n"
                f"median {np.median(x):.1f} s, min–max {x.min():.1f}–{x.max():.1f} s. Load average at the end: "
                f"{', '.join(f'{v:.2f}' for v in res['load_average'])}.\n")
    else:
        name = "first"
        res["scipy_loaded"] = sorted({r["scipy_loaded"] for r in rows})
        text = first_markdown(res)
    log(text)
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / f"{name}_{caches}.json").write_text(json.dumps(res, indent=1) + "\n")
        (Path(out) / f"{name}_{caches}.md").write_text(text)
    return res


def first_markdown(res: dict) -> str:
    def cell(key, scale=1.0, fmt="{:.2f}"):
        x = scale * np.array([r[key] for r in res["runs"]])
        return f"{fmt.format(np.median(x))} | {fmt.format(x.min())}–{fmt.format(x.max())}"

    what = {"warm": "numba's kernel and the seed table on disk", "table": "numba's kernel on disk, the seed table built",
            "cold": "nothing on disk: numba compiles the kernel"}[res["caches"]]
    return (f"## First solve in a fresh process, {res['robot']}: caches {res['caches']} ({what}), {len(res['runs'])} runs\n\n"
            f"| step | median | min–max |\n|---|---|---|\n"
            f"| `import kinik` (s) | {cell('import_s')} |\n"
            f"| `kinik.load` (s) | {cell('load_s')} |\n"
            f"| **first `kinik.solve`** (s) | {cell('first_solve_s')} |\n"
            f"| second `kinik.solve` (µs) | {cell('second_solve_us', fmt='{:.0f}')} |\n"
            f"| the kernel ready, from the process's start (s) | {cell('kernel_ready_s')} |\n\n"
            f"Every first solve succeeded: {all(r['success'] for r in res['runs'])}; first solves' backend "
            f"{', '.join(sorted({r['backend'] for r in res['runs']}))}, once the kernel is ready "
            f"{', '.join(sorted({r.get('backend_once_ready', '?') for r in res['runs']}))}. scipy imported (numba's BLAS check): "
            f"{', '.join(map(str, res['scipy_loaded']))}. Interpreter: `{res['python']}`. Load average at the end: "
            f"{', '.join(f'{x:.2f}' for x in res['load_average'])}"
            + ("" if res.get("steal_share") is None else f"; CPU time stolen by the hypervisor: {100 * res['steal_share']:.0f} %")
            + ".\n")
