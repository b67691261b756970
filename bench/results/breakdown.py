"""Where a default solve's time goes, from min-of-100 timings per target (robust to preemption), 20 targets.

A measurement script, not part of the harness: it reads kinik's kernel internals (kernel_arm,
solve_packed), which may change. Run: PYTHONPATH=. python bench/results/breakdown.py [robot] > bench/results/breakdown_{robot}.txt
"""
import sys
import time

import numpy as np
from numba import njit

import kinik
from bench import ik
from bench.peers import rtb_ets
from kinik.kernel.arm import kernel_arm
from kinik.kernel.solve import RESIDUAL_CODES, out_size, solve_packed
from kinik.residuals import target_matrix

name = sys.argv[1] if len(sys.argv) > 1 else "kinova_j2n6s300"
r = kinik.load(name)
tg = ik.make_targets(r, 20, 0)
Ts = [np.array(t.T.homogeneous) for t in tg]
arm = kernel_arm(r, r.frame_id(r.ee))
(mi, mf, tab), (pi, pf, ptab) = arm.packed(True), arm.packed(False)
planes, code, z = np.zeros((0, 4)), RESIDUAL_CODES["pose"], np.zeros(r.nq)
starts = [kinik.solve(r, T, restarts=0, record_path=True).path[0].copy() for T in Ts]
its = [kinik.solve(r, T).iterations_total for T in Ts]
ets, q_rtb = rtb_ets(r), ik.start_configuration(r)


@njit(nogil=True)
def nothing(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16, a17):
    return True


def packed(i, seeded, mx=100):
    out = np.empty(out_size(r.nq, 0, 1))
    if seeded:
        solve_packed(mi, mf, tab, Ts[i], planes, z, out, code, 0, True, True, 1e-6, mx, 20, 0, False, 0, 21)
    else:
        solve_packed(pi, pf, ptab, Ts[i], planes, starts[i], out, code, 0, False, True, 1e-6, mx, 20, 0, False, 0, 1)


out0 = np.empty(out_size(r.nq, 0, 1))
args = (mi, mf, tab, Ts[0], planes, z, out0, code, 0, True, True, 1e-6, 100, 20, 0, False, 0, 21)
nothing(*args)
fns = {
    "kinik.solve(robot, T), 4x4": lambda i: kinik.solve(r, Ts[i]),
    "kinik.solve(robot, T, q0=the table's start, restarts=0) (no table query)":
        lambda i: kinik.solve(r, Ts[i], q0=starts[i], restarts=0),
    "compiled call, seeded (table query + the run)": lambda i: packed(i, True),
    "compiled call, from the table's start (no query)": lambda i: packed(i, False),
    "compiled call, from the table's start, max_iter=1": lambda i: packed(i, False, 1),
    "numba dispatch alone: an empty njit function, the same 18 arguments": lambda i: nothing(*args),
    "target_matrix(T) (the 4x4 target check)": lambda i: target_matrix(Ts[i]),
    "rtb ik_LM from the start (tol 5e-13, slimit 1)":
        lambda i: ets.ik_LM(Ts[i], q0=q_rtb, ilimit=30, slimit=1, tol=5e-13, joint_limits=True),
}
clock = time.perf_counter_ns
res = {}
for k, f in fns.items():
    per = []
    for i in range(len(Ts)):
        best = 1e18
        for _ in range(100):
            t0 = clock()
            f(i)
            best = min(best, clock() - t0)
        per.append(best / 1e3)
    res[k] = float(np.median(per))
    print(f"{res[k]:8.2f} us  {k}")
print(f"median iterations of the default call: {np.median(its):.0f}")
a = res["compiled call, from the table's start (no query)"]
b = res["compiled call, from the table's start, max_iter=1"]
seeded = res["compiled call, seeded (table query + the run)"]
print(f"-> Python around the compiled call: {res['kinik.solve(robot, T), 4x4'] - seeded:.2f} us; "
      f"table query: {seeded - a:.2f} us; "
      f"per LM iteration ~{(a - b) / max(np.median(its) - 1, 1):.2f} us; fixed in the compiled call {b:.2f} us")
t0 = time.perf_counter()
s = 0
for i in range(100000):
    s += i
print(f"speed probe {1e3 * (time.perf_counter() - t0):.1f} ms")
