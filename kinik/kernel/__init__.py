"""The compiled kernel: kinematics and IK of a serial chain in numba (nopython, GIL released).

Built from a Pinocchio model and checked against Pinocchio when built (`chain.py`);
everything here is a plain function of numpy arrays, compiled with
``@njit(cache=True, nogil=True, error_model="numpy")``, with no state of its own but one
hint: `handoff.BATON`, which tells a thread back from the kernel whether another solving thread
is about to release the GIL (written only by handoff's atomic steps; no answer depends on it).

Conventions shared by the modules (all float64 / int64, C-contiguous):

- A chain is the model's joints 1..njoints-1 (index k = Pinocchio's joint id - 1):
  ``kind[k]`` 0 revolute (one angle in q), 1 prismatic (one offset), 2 continuous
  (q holds (cos t, sin t)); ``axis[k]`` the unit axis in the joint's frame;
  ``placement[k]`` the 4x4 ``model.jointPlacements[k + 1]``; ``iq[k]``, ``iv[k]`` its
  first q and v index; ``path`` the indices k of the joints that move the frame, root
  first; ``tool`` the frame's 4x4 placement in its parent joint (the last of ``path``).
- ``oMi[k]`` (4x4) is joint k's frame in the world at q; ``T`` the frame's pose.
- Jacobians are 6 x nv, rows [v; w]; Hessians 6 x nv x nv with ``H[:, :, k] = dJ/dq_k``
  (kinik.robot.frame_hessian's order), both in "local_world_aligned" or "local".
- Residuals: position F = p - p* (3); pose F = log6(T*^-1 T) (6); matrix F = the upper
  3x4 of T - T*, row by row (12).
- Linear algebra is written by hand on these small matrices (numba's np.linalg needs
  scipy, which kinik does not depend on).
"""
