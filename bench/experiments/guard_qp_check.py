import numpy as np, kinik, sys
import kinik.clearance as kcl
from scipy.optimize import minimize
sys.path.insert(0, "/work/main")
from bench.collisions import panda_cell, MARGIN
robot = kinik.load("panda"); scene = panda_cell()
goal = robot._collision_model(scene, True).clearance(robot.frame_id(), MARGIN)
rng = np.random.default_rng(0)
checked = 0; worst = 0
for q in robot.random_configurations(300, 4):
    held = np.zeros(robot.nv, bool)
    G, A = goal.rows(q, held, goal.reach + kcl.GUARD_WINDOW)
    if len(G) < 2: continue
    J = rng.normal(size=(6, robot.nv)); M = J.T @ J + 1e-3 * np.eye(robot.nv)
    dq = rng.normal(size=robot.nv) * 0.3
    x = goal.keep_clear(q, dq, M, held)
    W = M + kcl.GUARD_DAMPING * np.eye(robot.nv)
    b = kcl.GUARD_WINDOW - G; b = np.where(b >= 0, b, kcl.GUARD_GAIN * b)
    r = minimize(lambda y: 0.5 * (y - dq) @ W @ (y - dq), dq, jac=lambda y: W @ (y - dq),
                 constraints=[{"type": "ineq", "fun": lambda y: b - A @ y, "jac": lambda y: -A}], method="SLSQP",
                 options={"ftol": 1e-14, "maxiter": 500})
    worst = max(worst, np.abs(r.x - x).max()); checked += 1
    if np.abs(r.x - x).max() > 1e-5:
        print("differs", np.abs(r.x - x).max(), len(G), (A @ x - b).max(), (A @ r.x - b).max(), r.success)
print(checked, worst)
