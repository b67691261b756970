"""Throughput of `kinik.solve` from 1 and from 2 threads sharing one Robot (the issue's 1.6x bar).

python -m bench threads [--robot NAME] [-n N] [--rounds R] [--out DIR]

Each round times the same N targets (4x4 arrays, the default call `kinik.solve(robot, T)`) solved by one
thread, then split in two halves solved by two threads at once (started together by a barrier);
rounds alternate which goes first, so a change in the machine's speed falls on both. The ratio is
(one thread's time) / (two threads' time): 2.0 is perfect scaling. The answers of the two threads are
checked equal to the single thread's, q bit for bit. The load average is recorded: another process
on the machine takes a core from the two threads and not from the one.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import numpy as np

import kinik

from .ik import make_targets


def _solve_all(robot, Ts, out, idx):
    for i in idx:
        out[i] = kinik.solve(robot, Ts[i]).q


def _timed_threads(robot, Ts, parts):
    """Wall time (s) of len(parts) threads, each solving its indices, started at once; and the answers."""
    out = [None] * len(Ts)
    barrier = threading.Barrier(len(parts) + 1)

    def work(idx):
        barrier.wait()
        _solve_all(robot, Ts, out, idx)

    threads = [threading.Thread(target=work, args=(p,)) for p in parts]
    for t in threads:
        t.start()
    barrier.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    return time.perf_counter() - t0, out


def run_threads(robot_name: str = "kinova_j2n6s300", n: int = 2000, rounds: int = 6, seed: int = 0,
                out: str | None = "bench/results", log=print) -> dict:
    robot = kinik.load(robot_name)
    Ts = [np.array(t.T.homogeneous) for t in make_targets(robot, n, seed)]
    for T in Ts[:20]:  # warm-up: the seed table, the kernel, every cache
        kinik.solve(robot, T)
    everything = np.arange(n)
    halves = [everything[0::2], everything[1::2]]
    ratios, one_us, two_us = [], [], []
    same = True
    for k in range(rounds):
        order = (1, 2) if k % 2 == 0 else (2, 1)
        times = {}
        for threads in order:
            t, answers = _timed_threads(robot, Ts, [everything] if threads == 1 else halves)
            times[threads] = t
            if threads == 1:
                ref = answers
            else:
                two = answers
        same = same and all(np.array_equal(a, b) for a, b in zip(ref, two))
        ratios.append(times[1] / times[2])
        one_us.append(1e6 * times[1] / n)
        two_us.append(1e6 * times[2] / n)
        log(f"round {k + 1}: 1 thread {one_us[-1]:.1f} us/solve, 2 threads {two_us[-1]:.1f} us/solve -> "
            f"throughput x{ratios[-1]:.2f}")
    res = {"robot": robot_name, "n": n, "rounds": rounds, "ratio": ratios, "one_thread_us": one_us,
           "two_threads_us": two_us, "answers_equal": bool(same), "load_average": list(os.getloadavg()),
           "cores": os.cpu_count(), "kinik": kinik.__version__ if hasattr(kinik, "__version__") else ""}
    log(threads_markdown(res))
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / f"threads_{robot_name}.json").write_text(json.dumps(res, indent=1) + "\n")
        (Path(out) / f"threads_{robot_name}.md").write_text(threads_markdown(res))
    return res


def threads_markdown(res: dict) -> str:
    r = np.array(res["ratio"])
    return (f"## 2 threads on one Robot, {res['robot']}: {res['n']} targets x {res['rounds']} interleaved rounds\n\n"
            f"Call: `kinik.solve(robot, T)` (T 4x4), 1 thread over all targets vs 2 threads over halves.\n\n"
            f"| | median | min–max |\n|---|---|---|\n"
            f"| throughput, 2 threads / 1 thread | **{np.median(r):.2f}x** | {r.min():.2f}–{r.max():.2f} |\n"
            f"| µs per solve, 1 thread | {np.median(res['one_thread_us']):.1f} | "
            f"{min(res['one_thread_us']):.1f}–{max(res['one_thread_us']):.1f} |\n"
            f"| µs per solve, 2 threads | {np.median(res['two_threads_us']):.1f} | "
            f"{min(res['two_threads_us']):.1f}–{max(res['two_threads_us']):.1f} |\n\n"
            f"Answers of the 2 threads equal to the single thread's (q bit for bit): {res['answers_equal']}. "
            f"Load average at the end: {', '.join(f'{x:.2f}' for x in res['load_average'])} on {res['cores']} cores.\n")
