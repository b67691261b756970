"""Broken joints (the first paper): the Kinova j2n6s300 with a joint stuck, reaching a pose or not.

    python examples/broken_joints.py

1. joint_3 breaks at 1.3 rad (its angle in the paper's start posture); a target made with
   joint_3 = 1.3 is reached by the five joints left, with each of the three treatments.
2. joint_2 breaks at 2.9 rad; a target the healthy arm reaches (it needs joint_2 = 3.6) is
   out of reach of the broken one: solve reports success=False, whatever the start.
"""

import numpy as np

import kinik

robot = kinik.load("kinova_j2n6s300")
q0 = np.array([0.0, 2.9, 1.3, 4.2, 1.4, 0.0])  # the paper's start posture (rad)


def show(label, res):
    state = "reached" if res.success else "NOT reached"
    print(f"  {label:26s} {state:12s} |dp| = {res.position_error:.1e} m, |dR| = {res.orientation_error:.1e} rad, "
          f"{res.starts} start(s), {res.message}")


print("1. joint_3 broken at 1.3 rad; target reachable by the other five joints")
target = robot.fk([0.7, 3.4, 1.3, 2.0, 2.2, -1.0])
for locking in kinik.solvers.LOCKING:
    res = kinik.solve(robot, target, q0=q0, locked={"joint_3": 1.3}, locking=locking, restarts=20)
    show(f'locking="{locking}"', res)
    print(f"  {'':26s} q = {np.array2string(res.q, precision=4)} (joint_3 = {res.q[2]})")

print("2. joint_2 broken at 2.9 rad; the target needs joint_2 = 3.6")
target = robot.fk([0.3, 3.6, 1.8, 4.2, 1.4, 0.5])
show("healthy arm", kinik.solve(robot, target, q0=q0, restarts=20))
arm = robot.lock({"joint_2": 2.9})  # the reduced robot: five joints, q of size 5
res = kinik.solve(arm, target, q0=arm.reduce(q0), restarts=50)
show("joint_2 broken", res)
if not res.success:
    print("  -> unreachable with joint_2 broken: the closest pose the arm finds is "
          f"{res.position_error * 100:.1f} cm and {np.degrees(res.orientation_error):.1f} deg away")
