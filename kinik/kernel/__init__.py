"""The compiled kernel: kinematics and IK of a serial chain in numba (nopython, GIL released).

The lowest layer of kinik: it imports nothing of kinik above it but `kinik.errors`. Built from a
Pinocchio model and checked against it when built (`chain`), it is plain functions of a few records
(`records`: the arm, its seed table, the problem, the options, the output, the workspace), compiled by
`jit.kernel_jit` (numba's njit with its disk cache). The one piece of shared state is a hint:
`handoff.BATON`, which tells a thread back from the kernel whether another solving thread is about to
release the GIL (no answer depends on it).

    chain       the serial chain of a Pinocchio model (`Chain`, `Chain.arm()`), checked to 1e-12
    kinematics  one FK (`forward`), one frame Jacobian, the kinematic Hessian, integrate, limits
    residual    the position, pose and matrix residuals, their Jacobians and second-order terms
    se3, linalg log6 / Jlog6 and small dense algebra (Cholesky, Jacobi SVD and eigensolver, least squares)
    kkt         the constrained step (the KKT system by the null-space method)
    steps       the step rules: Levenberg-Marquardt, Gauss-Newton, Newton, Newton-Raphson, constrained
    starts      q0, the seed table's candidates, random configurations (one splitmix64, one rule)
    loop        the one iteration loop (the step rule chosen at run time) and the starts' loop
    entries     what Python calls: the solve, the batch's rows, the null-space phase, the branch search
    records     the records the entries take (arm, table, problem, options, out, workspace) and their makers
    batch       the records of a batch's rows (kinik.solve_many)
    nullspace   the null-space phase of a converged start (a posture objective)
    clearance   the null-space objective that steers a start out of collision (the sphere covers' clearance)
    cover       the sphere covers' distance bounds (kinik.spheres fits them)
    samples     the seed table's FK samples
    targets     the target check (a rigid transform, made exactly orthonormal)
    turns       joint-space distances modulo whole turns (the branch search)
    handoff     the GIL hand-off between threads
    rules       the numbers and codes both implementations follow

Conventions (float64 / int64, C-contiguous):

- A chain is the model's joints 1..njoints-1 (index k = Pinocchio's joint id - 1): ``kind[k]`` 0
  revolute (one angle in q), 1 prismatic (one offset), 2 continuous (q holds (cos t, sin t));
  ``axis[k]`` the unit axis in the joint's frame; ``placement[k]`` the 4x4
  ``model.jointPlacements[k + 1]``; ``iq[k]``, ``iv[k]`` its first q and v index; ``path`` the indices k
  of the joints that move the frame, root first; ``tool`` the frame's 4x4 placement in its parent joint.
- Jacobians are 6 x nv, rows [v; w]; Hessians 6 x nv x nv with ``H[:, :, k] = dJ/dq_k``
  (kinik.robot.frame_hessian's order), in "local_world_aligned" or "local".
- Residuals: position F = p - p* (3); pose F = log6(T*^-1 T) (6); matrix F = the upper 3x4 of T - T*,
  row by row (12).
- A kernel function calls another with no literal int or bool argument and no default left out: numba
  compiles a function once per literal (``f(x, True)`` and ``f(x, False)`` would compile f twice), so a
  constant goes in as ``bool(True)`` or ``int(0)``, a run-time value (tests/test_layers.py checks).
- Linear algebra is written by hand on these small matrices (numba's np.linalg needs scipy, which kinik
  does not depend on).
"""
