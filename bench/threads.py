"""Throughput of `kinik.solve` from 1 and from 2 threads sharing one Robot (the issue's 1.6x bar).

python -m bench threads [--robot NAME] [-n N] [--rounds R] [--out DIR]

Each round times the same N targets (4x4 arrays, the default call `kinik.solve(robot, T)`) solved by one
thread, then split in two halves solved by two threads at once (started together by a barrier);
rounds alternate which goes first, so a change in the machine's speed falls on both. The ratio is
(one thread's time) / (two threads' time): 2.0 is perfect scaling. The answers of the two threads are
checked equal to the single thread's, q bit for bit. The load average is recorded: another process
on the machine takes a core from the two threads and not from the one, and so does the hypervisor:
each round records the share of CPU time it took ("steal", `bench.machine`), and runs a control, the
same split for a compiled loop that never touches the GIL nor memory (`_spin`), whose ratio is what the
machine gave two threads at that moment: kinik's ratio is read against it.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import numpy as np
from numba import njit

import kinik
from kinik.compiled import compile_kernels

from .ik import make_targets
from .machine import cpu_ticks, steal_share


def _solve_all(robot, Ts, out, idx):
    for i in idx:
        out[i] = kinik.solve(robot, Ts[i]).q


@njit(cache=True, nogil=True)
def _spin(n: int) -> float:
    """n steps of a dependent floating-point recurrence: compute alone (no memory, no GIL)."""
    x = 0.5
    for _ in range(n):
        x = x * 0.9999999 + 1e-9
    return x


def _timed_threads(parts, work):
    """Wall time (s) of len(parts) threads started at once, each running work(part)."""
    barrier = threading.Barrier(len(parts) + 1)

    def run(part):
        barrier.wait()
        work(part)

    threads = [threading.Thread(target=run, args=(p,)) for p in parts]
    for t in threads:
        t.start()
    barrier.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    return time.perf_counter() - t0


def _spin_seconds(steps: int) -> float:
    _spin(10)
    t0 = time.perf_counter()
    _spin(steps)
    return time.perf_counter() - t0


def run_threads(robot_name: str = "kinova_j2n6s300", n: int = 2000, rounds: int = 6, seed: int = 0,
                out: str | None = "bench/results", log=print) -> dict:
    robot = kinik.load(robot_name)
    Ts = [np.array(t.T.homogeneous) for t in make_targets(robot, n, seed)]
    compile_kernels(robot)  # (compiled or loaded first: else the first solves run on the Pinocchio path meanwhile)
    for T in Ts[:20]:  # warm-up: the seed table, the kernel, every cache
        kinik.solve(robot, T)
    everything = np.arange(n)
    halves = [everything[0::2], everything[1::2]]
    t0 = time.perf_counter()
    _solve_all(robot, Ts, [None] * n, everything[:200])
    steps = int(200_000 * n / 200 * (time.perf_counter() - t0) / _spin_seconds(200_000))  # the control's work: about a round's
    stack = np.array(Ts)  # (n, 4, 4): the same targets for solve_many
    kinik.solve_many(robot, stack[:20], workers=2, progress=False)  # (its kernel loaded before the clock)
    ratios, one_us, two_us, steal, control, batched = [], [], [], [], [], []
    same = True
    start = cpu_ticks()
    for k in range(rounds):
        times, stolen, spin, batch = {}, {}, {}, {}
        for threads in ((1, 2) if k % 2 == 0 else (2, 1)):
            answers = [None] * n
            before = cpu_ticks()
            times[threads] = _timed_threads([everything] if threads == 1 else halves,
                                            lambda idx: _solve_all(robot, Ts, answers, idx))
            stolen[threads] = steal_share(before, cpu_ticks())
            if threads == 1:
                ref = answers
            else:
                two = answers
            spin[threads] = _timed_threads([steps] if threads == 1 else [steps // 2] * 2, _spin)
            t0 = time.perf_counter()
            kinik.solve_many(robot, stack, workers=threads, progress=False)
            batch[threads] = time.perf_counter() - t0
        same = same and all(np.array_equal(a, b) for a, b in zip(ref, two))
        ratios.append(times[1] / times[2])
        control.append(spin[1] / spin[2])
        batched.append(batch[1] / batch[2])
        one_us.append(1e6 * times[1] / n)
        two_us.append(1e6 * times[2] / n)
        steal.append([stolen[1], stolen[2]])
        log(f"round {k + 1}: 1 thread {one_us[-1]:.1f} us/solve, 2 threads {two_us[-1]:.1f} us/solve -> "
            f"throughput x{ratios[-1]:.2f}; control x{control[-1]:.2f}; solve_many x{batched[-1]:.2f}" + ("" if None in stolen.values() else
                                               f" (steal {100 * stolen[1]:.0f} % / {100 * stolen[2]:.0f} %)"))
    res = {"robot": robot_name, "n": n, "rounds": rounds, "ratio": ratios, "control_ratio": control,
           "solve_many_ratio": batched,
           "one_thread_us": one_us, "two_threads_us": two_us, "steal_share": steal,
           "steal_share_run": steal_share(start, cpu_ticks()),
           "answers_equal": bool(same), "load_average": list(os.getloadavg()),
           "cores": os.cpu_count(), "kinik": kinik.__version__ if hasattr(kinik, "__version__") else ""}
    log(threads_markdown(res))
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / f"threads_{robot_name}.json").write_text(json.dumps(res, indent=1) + "\n")
        (Path(out) / f"threads_{robot_name}.md").write_text(threads_markdown(res))
    return res


def threads_markdown(res: dict) -> str:
    r = np.array(res["ratio"])
    c = np.array(res.get("control_ratio", r))
    b = np.array(res.get("solve_many_ratio", r))
    return (f"## 2 threads on one Robot, {res['robot']}: {res['n']} targets x {res['rounds']} interleaved rounds\n\n"
            f"Call: `kinik.solve(robot, T)` (T 4x4), 1 thread over all targets vs 2 threads over halves.\n\n"
            f"| | median | min–max |\n|---|---|---|\n"
            f"| throughput, 2 threads / 1 thread | **{np.median(r):.2f}x** | {r.min():.2f}–{r.max():.2f} |\n"
            + ("" if "control_ratio" not in res else
               f"| control (a compiled loop, no GIL, no memory): 2 threads / 1 | {np.median(c):.2f}x | "
               f"{c.min():.2f}–{c.max():.2f} |\n"
               f"| kinik's ratio over the control's, round by round | {np.median(r / c):.2f} | "
               f"{(r / c).min():.2f}–{(r / c).max():.2f} |\n") +
            ("" if "solve_many_ratio" not in res else
             f"| `solve_many(robot, Ts, workers=2)` / `workers=1` (the GIL released once a chunk) | "
             f"{np.median(b):.2f}x | {b.min():.2f}–{b.max():.2f} |\n") +
            f"| µs per solve, 1 thread | {np.median(res['one_thread_us']):.1f} | "
            f"{min(res['one_thread_us']):.1f}–{max(res['one_thread_us']):.1f} |\n"
            f"| µs per solve, 2 threads | {np.median(res['two_threads_us']):.1f} | "
            f"{min(res['two_threads_us']):.1f}–{max(res['two_threads_us']):.1f} |\n\n"
            f"Answers of the 2 threads equal to the single thread's (q bit for bit): {res['answers_equal']}. "
            f"Load average at the end: {', '.join(f'{x:.2f}' for x in res['load_average'])} on {res['cores']} cores"
            + ("" if res.get("steal_share_run") is None else
               f"; CPU time taken by the hypervisor (steal) during the run: {100 * res['steal_share_run']:.0f} %")
            + ".\n")
