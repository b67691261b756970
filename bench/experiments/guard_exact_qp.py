import numpy as np, kinik, sys, collections, time
import kinik.solvers as ks, kinik.clearance as kcl
from scipy.optimize import minimize
sys.path.insert(0, "/work/main")
from bench.collisions import panda_cell, kinova_cell, targets, MARGIN, Verdict
name = sys.argv[1]
robot = kinik.load(name); scene = panda_cell() if name == "panda" else kinova_cell()
verdict = Verdict(robot, scene, MARGIN)
uni, near = targets(robot, scene, 60, 0)
model = robot._collision_model(scene, True)
goal = model.clearance(robot.frame_id(), MARGIN)
mode = sys.argv[2]; gain = float(sys.argv[3])
fails = collections.Counter()
def kc(self, q, dq, M, held):
    G, A = self.rows(q, held, self.reach + kcl.GUARD_WINDOW)
    if not G.size: return dq
    W = M + kcl.GUARD_DAMPING * np.eye(len(dq))
    b = kcl.GUARD_WINDOW - G; b = np.where(b >= 0, b, gain * b)
    if (A @ dq - b).max() <= 0: return dq
    r = minimize(lambda y: 0.5 * (y - dq) @ W @ (y - dq), dq, jac=lambda y: W @ (y - dq),
                 constraints=[{"type": "ineq", "fun": lambda y: b - A @ y, "jac": lambda y: -A}], method="SLSQP",
                 options={"ftol": 1e-12, "maxiter": 200})
    fails[r.success] += 1
    return r.x if r.success else dq
kcl.Clearance.keep_clear = kc
orig = ks._run
msgs = collections.Counter()
def run(robot_, res, *a, **k):
    if mode == "all": k["guard"] = goal
    elif mode == "none": k["guard"] = None
    r = orig(robot_, res, *a, **k)
    msgs[(k.get("guard") is not None, r.message.split(" (")[0][:30], bool(r.converged))] += 1
    return r
ks._run = run
starts, succ, t0 = [], [], time.time()
for T in near:
    res = kinik.solve(robot, T.homogeneous, scene=scene, self_collision=True, margin=MARGIN, restarts=40, backend="pinocchio")
    starts.append(res.starts); succ.append(res.success and verdict.success(res.q, T))
s = np.array(starts)
print(f"{name} {mode} gain {gain}: success {np.mean(succ)*100:.1f} mean starts {s.mean():.2f} multi {np.sum(s>1)} qp {dict(fails)} {time.time()-t0:.1f}s")
for k, v in msgs.most_common(5): print("   ", v, k)
