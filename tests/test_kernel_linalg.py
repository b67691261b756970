"""The kernel's linear algebra and KKT step against numpy and against kinik.solvers' own helpers.

This file (only) reads solvers' private names: it locks the compiled functions to them.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from kinik import solvers
from kinik.kernel import kkt as K
from kinik.kernel import linalg as L
from kinik.kernel import records, rules, steps

TOL = 1e-10


def close(a, b, tol=TOL):
    """|a - b|_inf <= tol max(1, |b|_inf): relative to b's size, absolute below 1."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    scale = max(1.0, float(np.abs(b).max(initial=0.0)))
    err = float(np.abs(a - b).max(initial=0.0))
    assert err <= tol * scale, f"max |a - b| = {err:.3g} over a scale {scale:.3g}"


def spd(rng, n, cond=1e3):
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    return (Q * np.geomspace(1.0, 1.0 / cond, n)) @ Q.T


def sym(rng, n):
    X = rng.standard_normal((n, n))
    return X + X.T


# --------------------------------------------------------------------------- Cholesky


@pytest.mark.parametrize("n", [1, 2, 6, 7, 12])
def test_cholesky_and_spd_solve_match_numpy(n):
    rng = np.random.default_rng(n)
    for _ in range(5):
        M = spd(rng, n)
        Lm = np.full((n, n), np.nan)
        assert L.cholesky(M, Lm)
        close(Lm, np.linalg.cholesky(M), 1e-12)
        b = rng.standard_normal(n)
        x = np.empty(n)
        assert L.spd_solve(M, b, x)
        close(x, np.linalg.solve(M, b))
        y = b.copy()
        L.cholesky_solve(Lm, y, y)  # in place
        close(y, x)


def test_cholesky_reads_the_lower_triangle_and_refuses_indefinite_matrices():
    rng = np.random.default_rng(1)
    M = spd(rng, 6)
    garbage = M + np.triu(rng.standard_normal((6, 6)), 1)  # upper triangle ignored, as Eigen's LLT
    Lm = np.empty((6, 6))
    assert L.cholesky(garbage, Lm)
    close(Lm, np.linalg.cholesky(M), 1e-12)
    for _ in range(10):
        S = sym(rng, 6)
        w = np.linalg.eigvalsh(S)
        x = np.zeros(6)
        assert L.spd_solve(S, np.ones(6), x) == (w.min() > 0)
        assert not x.any() or w.min() > 0  # out untouched on failure
    assert not L.cholesky(np.diag([1.0, 0.0, 1.0]), np.empty((3, 3)))  # semidefinite: a zero pivot


@pytest.mark.parametrize("n", [1, 6, 7])
def test_the_lm_step_is_the_unconstrained_lm_step(n):
    """steps._normal_equations (M = J^T J, g = J^T F, returns |g|^2) and steps._cholesky_step on M + lambda I
    (the LM rule's direction) = solvers._unconstrained_step's LM step = -M^-1 g; a matrix that is not
    positive definite gives a NaN step."""
    rng = np.random.default_rng(n)
    J, r = rng.standard_normal((6, n)), rng.standard_normal(6)
    lam = 0.1
    M, Lf, g, dq = np.full((n, n), np.nan), np.empty((n, n)), np.full(n, np.nan), np.full(n, np.nan)
    gg = steps._normal_equations(J, r, M, g)
    close(M, J.T @ J)
    close(g, J.T @ r)
    assert gg == pytest.approx(float(g @ g), rel=1e-14)
    M_ref = J.T @ J + lam * np.eye(n)
    M += lam * np.eye(n)
    steps._cholesky_step(M, g, np.zeros(n, dtype=bool), Lf, dq)
    close(dq, solvers._unconstrained_step("levenberg-marquardt", M_ref, J, r, J.T @ r, None))
    close(dq, -np.linalg.solve(M_ref, g))
    steps._cholesky_step(J.T @ J - 1e3 * np.eye(n), g, np.zeros(n, dtype=bool), Lf, dq)  # indefinite
    assert np.isnan(dq).all()


# --------------------------------------------------------------------------- eigenvalues


@pytest.mark.parametrize("n", [1, 2, 3, 6, 12])
def test_sym_eig_matches_eigh(n):
    rng = np.random.default_rng(10 + n)
    for M in [sym(rng, n), spd(rng, n, 1e8), sym(rng, n) * 1e-6]:
        w, V = np.empty(n), np.empty((n, n))
        L.sym_eig(M, w, V)
        w_np = np.linalg.eigh(M)[0]
        scale = np.abs(w_np).max()
        assert np.abs(w - w_np).max() <= 1e-12 * scale
        assert np.all(np.diff(w) >= 0)  # ascending
        assert np.abs((V * w) @ V.T - M).max() <= 1e-12 * scale  # V diag(w) V^T = M
        assert np.abs(V.T @ V - np.eye(n)).max() <= 1e-13


def test_sym_eig_with_repeated_eigenvalues_and_the_lower_triangle():
    rng = np.random.default_rng(3)
    Q = np.linalg.qr(rng.standard_normal((6, 6)))[0]
    lam = np.array([-2.0, 1.0, 1.0, 1.0, 0.0, 3.0])
    M = (Q * lam) @ Q.T
    M = np.tril(M) + np.triu(rng.standard_normal((6, 6)), 1)  # only the lower triangle is M
    w, V = np.empty(6), np.empty((6, 6))
    L.sym_eig(M, w, V)
    close(w, np.sort(lam), 1e-13)
    P = V[:, 2:5] @ V[:, 2:5].T  # the eigenspace of 1: basis-invariant
    Qk = Q[:, lam == 1.0]
    close(P, Qk @ Qk.T, 1e-12)


# --------------------------------------------------------------------------- SVD and least squares


SHAPES = [(1, 6), (2, 6), (3, 7), (6, 6), (7, 3), (12, 6), (12, 12)]


@pytest.mark.parametrize("m,n", SHAPES)
def test_svd_matches_numpy(m, n):
    rng = np.random.default_rng(100 * m + n)
    k = min(m, n)
    A = rng.standard_normal((m, n))
    U, s, Vt = np.empty((m, k)), np.empty(k), np.empty((k, n))
    L.svd(A, U, s, Vt)
    s_np = np.linalg.svd(A, compute_uv=False)
    close(s, s_np, 1e-13)
    close((U * s) @ Vt, A, 1e-13)
    close(U.T @ U, np.eye(k), 1e-13)
    close(Vt @ Vt.T, np.eye(k), 1e-13)
    # full V: V's columns k.. complete the basis; for m < n they span the null space of A
    U2, s2, V = np.empty((m, k)), np.empty(k), np.empty((n, n))
    L.svd_full_v(A, U2, s2, V)
    close(V.T @ V, np.eye(n), 1e-13)
    close(A @ V[:, k:], np.zeros((m, n - k)), 1e-13)
    Vn = np.linalg.svd(A)[2].T
    close(V[:, k:] @ V[:, k:].T, Vn[:, k:] @ Vn[:, k:].T, 1e-12)  # the same null-space projector


@pytest.mark.parametrize("case", ["equal rows", "zero row", "rank 1", "zero matrix"])
def test_svd_null_space_of_rank_deficient_wide_matrices(case):
    rng = np.random.default_rng(7)
    A = rng.standard_normal((3, 6))
    if case == "equal rows":
        A[2] = A[0]
    elif case == "zero row":
        A[1] = 0.0
    elif case == "rank 1":
        A = np.outer(rng.standard_normal(3), rng.standard_normal(6))
    else:
        A[:] = 0.0
    U, s, V = np.empty((3, 3)), np.empty(3), np.empty((6, 6))
    L.svd_full_v(A, U, s, V)
    U_np, s_np, Vt_np = np.linalg.svd(A)
    close(s, s_np, 1e-13)
    r = int((s_np > 1e-10 * max(1.0, s_np[0])).sum())
    assert int((s > 1e-10 * max(1.0, s[0])).sum()) == r
    Z, Z_np = V[:, r:], Vt_np[r:].T
    close(Z @ Z.T, Z_np @ Z_np.T, 1e-12)  # null-space projectors
    close(U[:, :r] @ U[:, :r].T, U_np[:, :r] @ U_np[:, :r].T, 1e-12)  # range projectors
    close(U.T @ U, np.eye(3), 1e-13)
    close(V.T @ V, np.eye(6), 1e-13)


def lstsq_cases(rng):
    yield "square", rng.standard_normal((6, 6))
    yield "tall 12 x 6", rng.standard_normal((12, 6))
    yield "wide 3 x 6", rng.standard_normal((3, 6))
    yield "position 3 x 7", rng.standard_normal((3, 7))
    D = rng.standard_normal((12, 6))
    D[:, 4] = D[:, 1]
    yield "duplicated column", D
    Zc = rng.standard_normal((6, 6))
    Zc[:, 2] = 0.0
    yield "zero column", Zc
    Fz = rng.standard_normal((6, 7))
    Fz[:, [0, 5, 6]] = 0.0  # a pose Jacobian with three joints frozen at a limit (Jacobi once swept 60 times here)
    yield "wide 6 x 7, three zero columns", Fz
    W = rng.standard_normal((3, 6))
    W[2] = W[0]
    yield "duplicated row", W
    yield "rank 2 tall", rng.standard_normal((12, 2)) @ rng.standard_normal((2, 6))
    yield "zero", np.zeros((6, 6))
    yield "ill-conditioned", rng.standard_normal((6, 6)) @ np.diag(np.geomspace(1.0, 1e-6, 6))


@pytest.mark.parametrize("rcond", [None, 1e-10])
def test_lstsq_is_numpys_minimum_norm_solution(rcond):
    rng = np.random.default_rng(11)
    for name, J in lstsq_cases(rng):
        r = rng.standard_normal(J.shape[0])
        x = np.empty(J.shape[1])
        L.lstsq(J, r, -1.0 if rcond is None else rcond, x)
        x_np = np.linalg.lstsq(J, r, rcond=rcond)[0]
        scale = max(1.0, np.abs(x_np).max())
        assert np.abs(x - x_np).max() <= 1e-10 * scale * (1e6 if name == "ill-conditioned" else 1), name


def test_lstsq_rcond_drops_small_singular_values():
    rng = np.random.default_rng(12)
    Q1, Q2 = np.linalg.qr(rng.standard_normal((6, 6)))[0], np.linalg.qr(rng.standard_normal((6, 6)))[0]
    J = (Q1 * np.array([1.0, 0.5, 0.1, 1e-3, 1e-8, 1e-12])) @ Q2.T
    r = rng.standard_normal(6)
    for rcond in (1e-2, 1e-6, 1e-10):
        x = np.empty(6)
        L.lstsq(J, r, rcond, x)
        close(x, np.linalg.lstsq(J, r, rcond=rcond)[0], 1e-8)  # up to the conditioning of the kept part


# --------------------------------------------------------------------------- solvers' helpers


def test_make_positive_definite_is_solvers():
    rng = np.random.default_rng(20)
    for n in (1, 3, 6, 7):
        for M in [spd(rng, n), sym(rng, n), sym(rng, n) * 1e-10, -spd(rng, n)]:
            out = np.empty((n, n))
            L.make_positive_definite(M, out)
            ref = solvers._make_positive_definite(M)
            close(out, ref, 1e-12)
            assert np.linalg.eigvalsh(out).min() > 0


def test_psd_solve_is_solvers():
    rng = np.random.default_rng(21)
    for k in (0, 1, 2, 5, 6):
        for trial in range(6):
            X = rng.standard_normal((k, k))
            if trial % 3 == 0:
                Mz = X @ X.T  # positive semidefinite
            elif trial % 3 == 1:
                Mz = X + 0.3 * X.T  # not symmetric, indefinite: symmetrised
            else:  # singular: rank k - 2, the minimum-norm solution
                Y = rng.standard_normal((k, max(k - 2, 0)))
                Mz = Y @ Y.T
            b = rng.standard_normal(k)
            for modify in (False, True):
                for delta, rho in [(0.0, 0.0), (1e-3, 0.0), (0.0, 1e-2), (1e-4, 1e-6)]:
                    out = np.full(k, np.nan)
                    L.psd_solve(Mz, b, modify, delta, rho, out)
                    ref = solvers._psd_solve(Mz, b, modify, delta, rho)
                    close(out, ref, 1e-10)


def test_psd_solve_drops_eigenvalues_of_a_singular_matrix():
    rng = np.random.default_rng(22)
    Y = rng.standard_normal((5, 3))
    Mz = Y @ Y.T  # two zero eigenvalues: without the drop rule the solution would blow up
    b = rng.standard_normal(5)
    out = np.empty(5)
    L.psd_solve(Mz, b, False, 0.0, 0.0, out)
    close(out, np.linalg.pinv(Mz, rcond=1e-12) @ b, 1e-10)
    close(out, solvers._psd_solve(Mz, b, False), 1e-10)


def unconstrained_inputs(rng, rows, nv, method):
    J = rng.standard_normal((rows, nv))
    r = rng.standard_normal(rows)
    g = J.T @ r
    M = J.T @ J
    if method == "levenberg-marquardt":
        M += (rules.LM_W * float(r @ r) + rules.LM_MIN) * np.eye(nv)
    elif method == "newton":
        M += 3.0 * sym(rng, nv)  # J^T J + S, indefinite
    return M, J, r, g


def kernel_direction(method, M, J, r, g, mask, out):
    """The direction of the method's step rule (kernel.steps) with the joints in mask frozen."""
    Lf = np.empty(M.shape)
    if method == "levenberg-marquardt":
        steps._cholesky_step(M, g, mask, Lf, out)
    elif method == "newton":
        steps._newton_direction(M, g, mask, Lf, out)
    else:
        steps._least_squares_step(J, r, mask, rules.GN_RCOND if method == "gauss-newton" else -1.0, out)


@pytest.mark.parametrize("method", solvers.METHODS)
@pytest.mark.parametrize("rows,nv", [(6, 6), (12, 7), (3, 6), (6, 7)])
def test_unconstrained_step_is_solvers(method, rows, nv):
    rng = np.random.default_rng(rows * nv)
    for trial in range(4):
        M, J, r, g = unconstrained_inputs(rng, rows, nv, method)
        if method == "newton" and trial == 0:
            assert np.linalg.eigvalsh(M).min() < 0  # the modified Newton's branch is exercised
        if method == "gauss-newton" and trial == 1:
            J[:, 1] = J[:, 0]  # rank-deficient: the minimum-norm step
            g = J.T @ r
        for active in (None, np.array([1]), np.array([0, nv - 1])):
            mask = np.zeros(nv, dtype=bool)
            if active is not None:
                mask[active] = True
            out = np.full(nv, np.nan)
            M_in = M.copy()
            kernel_direction(method, M, J, r, g, mask, out)
            np.testing.assert_array_equal(M, M_in)  # (M unchanged: the step rule may solve again)
            ref = solvers._unconstrained_step(method, None if method == "newton-raphson" else M, J, r, g, active)
            close(out, ref, 1e-10)
            assert not out[mask].any()


def test_method_codes_are_solvers_methods():
    assert tuple(rules.METHOD_CODES) == solvers.METHODS == rules.METHODS
    assert sorted(rules.METHOD_CODES.values()) == list(range(4))
    assert (rules.LM, rules.GN, rules.NEWTON, rules.NR) == tuple(rules.METHOD_CODES[m] for m in solvers.METHODS)


# --------------------------------------------------------------------------- the KKT step


def test_the_rules_have_one_home():
    """kernel.rules declares the numbers both paths follow; kinik.solvers takes them from it, and holds no copy
    of its own (a re-declared equal number would pass an equality test and drift later)."""
    names = [n for n in dir(rules) if n.isupper() and isinstance(getattr(rules, n), (int, float))]
    assert {"LM_W", "LM_MIN", "KKT_REG", "KKT_CAP", "MAX_STEP", "CTOL", "PD_FLOOR", "GN_RCOND"} <= set(names)
    for name in names:
        if hasattr(solvers, name):
            assert getattr(solvers, name) is getattr(rules, name), name
        assert not hasattr(solvers, "_" + name), name  # (the old private copies: _LM_W, _CTOL, ...)
    assert solvers.rules is rules
    assert solvers.LM_W is rules.LM_W and solvers.CTOL is rules.CTOL and solvers.MAX_STEP is rules.MAX_STEP
    assert solvers.METHODS is rules.METHODS
    assert (K.LM_W, K.KKT_REG, K.CTOL) == (rules.LM_W, rules.KKT_REG, rules.CTOL)


def test_multiplier_estimate_is_solvers():
    rng = np.random.default_rng(30)
    for m in (1, 2, 3):
        A = rng.standard_normal((m, 6))
        if m == 3:
            A[2] = A[1]  # dependent rows: the minimum-norm multipliers
        g = rng.standard_normal(6)
        out = np.empty(m)
        K.multiplier_estimate(A, g, out)
        close(out, solvers._multiplier_estimate(A, g))


# a robot of nv = 6 with a continuous joint second (nq = 7): q and v indices differ after it
QV = np.array([(0, 0), (3, 2), (4, 3), (5, 4), (6, 5)])
NQ, NV = 7, 6


def fake_robot(rng):
    """What solvers._kkt_step reads of a Robot: lower, upper, vector_indices."""
    lower = np.full(NQ, -1.0)
    upper = np.full(NQ, 1.0)
    lower[1:3], upper[1:3] = -1.01, 1.01  # the continuous joint's (cos, sin): never "at a limit"
    return SimpleNamespace(lower=lower, upper=upper, vector_indices=(QV[:, 0].copy(), QV[:, 1].copy()))


def kkt_inputs(rng, m, method, c_scale=1e-2):
    J = rng.standard_normal((6, NV))
    r = rng.standard_normal(6)
    g = J.T @ r
    M = J.T @ J
    if method == "newton":
        M = M + 3.0 * sym(rng, NV)  # the Lagrangian's Hessian, indefinite
    A = rng.standard_normal((m, NV))
    c = c_scale * rng.standard_normal(m)
    q = rng.uniform(-0.5, 0.5, NQ)
    return M, g, c, A, q


def fake_arm(robot):
    """The kernel's Arm of fake_robot (what kkt_step reads of it: lower, upper, vq, vv)."""
    kind = np.array([0, 2, 0, 0, 0, 0])
    iq, iv = np.array([0, 1, 3, 4, 5, 6]), np.arange(NV)
    return records.Arm(kind, np.tile([0.0, 0.0, 1.0], (NV, 1)), np.tile(np.eye(4), (NV, 1, 1)), iq, iv,
                       np.arange(NV), np.eye(4), robot.lower.copy(), robot.upper.copy(), QV[:, 0].copy(),
                       QV[:, 1].copy(), np.full(NV, -1.0), np.full(NV, 2.0), NV)


def run_kernel(M, g, c, A, q, robot, method, frozen=None, rho=0.0):
    """kkt_step(arm, ws, method, rho) on a Work made by records.work, its inputs filled in."""
    m = c.size
    arm = fake_arm(robot)
    opts = records.options(rules.POSITION, rules.METHOD_CODES[method], False, False, 1e-6, 5, 0, 0, False)
    problem = records.problem(np.eye(4), np.zeros((m, 4)), q.copy())
    ws = records.work(arm, records.no_table(NQ), problem, opts, records.out(NQ, m, 0))
    ws.M[:], ws.g[:], ws.c[:], ws.A[:], ws.q[:] = M, g, c, A, q
    ws.active[:] = False
    if frozen is not None:
        ws.active[frozen] = True
    for a in (ws.dq, ws.lam_new, ws.kkt, ws.corr):
        a[...] = np.nan
    active_in = ws.active.copy()
    K.kkt_step(arm, ws, rules.METHOD_CODES[method], rho)
    np.testing.assert_array_equal(ws.M, M)  # M unchanged
    np.testing.assert_array_equal(ws.active, active_in)  # the held joints unchanged
    return SimpleNamespace(dq=ws.dq.copy(), lam=ws.lam_new.copy(), info=ws.kkt[:K.INFO_SIZE].copy(),
                           corr=ws.corr.copy())


def check_same(out, ref, rng):
    close(out.dq, ref.dq)
    close(out.lam, ref.lam)
    i = out.info
    close(i[K.GRAD_L], ref.grad_l)
    close(i[K.DECREASE], ref.decrease)
    close(i[K.VIOLATION], ref.violation)
    close(i[K.GRADIENT_C], ref.gradient_c)
    assert bool(i[K.INCONSISTENT]) == ref.inconsistent
    assert bool(i[K.FAR]) == ref.far
    assert int(i[K.RANK]) == ref.rank
    c_new = rng.standard_normal(ref.lam.size) * 1e-3
    d = np.empty(ref.dq.size)
    K.kkt_correction(out.corr, c_new, d)
    close(d, ref.correction(c_new))


@pytest.mark.parametrize("method", solvers.METHODS)
@pytest.mark.parametrize("m", [1, 2])
def test_kkt_step_is_solvers(method, m):
    rng = np.random.default_rng(40 + m)
    robot = fake_robot(rng)
    for trial in range(5):
        M, g, c, A, q = kkt_inputs(rng, m, method, c_scale=[1e-2, 1e-6, 0.3, 5.0, 1e-2][trial])
        frozen = np.array([4]) if trial == 4 else None  # a locked joint
        rho = 1e-3 if trial == 2 else 0.0
        M_in = M.copy()
        ref = solvers._kkt_step(M, g, c, A, q, robot, method, frozen, rho)
        out = run_kernel(M, g, c, A, q, robot, method, frozen, rho)
        np.testing.assert_array_equal(M, M_in)  # M unchanged
        check_same(out, ref, rng)
        if trial == 3:
            assert ref.far  # c = 5: the normal step is shortened
        if frozen is not None:
            assert out.dq[4] == 0.0


@pytest.mark.parametrize("method", solvers.METHODS)
def test_kkt_step_with_inconsistent_constraints(method):
    rng = np.random.default_rng(50)
    robot = fake_robot(rng)
    M, g, c, A, q = kkt_inputs(rng, 2, method)
    A[1] = A[0]  # the same constraint twice with different values: y = 0 and y = 0.1
    c = np.array([0.0, 0.1])
    ref = solvers._kkt_step(M, g, c, A, q, robot, method)
    assert ref.inconsistent and ref.rank == 1
    out = run_kernel(M, g, c, A, q, robot, method)
    check_same(out, ref, rng)
    # the same rows with equal values: dependent but consistent
    c = np.array([0.05, 0.05])
    ref = solvers._kkt_step(M, g, c, A, q, robot, method)
    assert not ref.inconsistent and ref.rank == 1
    check_same(run_kernel(M, g, c, A, q, robot, method), ref, rng)


@pytest.mark.parametrize("method", solvers.METHODS)
def test_kkt_step_freezes_joints_pushed_out_of_a_limit(method):
    rng = np.random.default_rng(60)
    robot = fake_robot(rng)
    hits = 0
    for _ in range(6):
        M, g, c, A, q = kkt_inputs(rng, 1, method)
        free_step = solvers._kkt_step(M, g, c, A, q, robot, method).dq
        # put every vector joint on the limit its free step moves toward: all pushed out at once would
        # freeze all; put the two with the largest steps there
        order = np.argsort(-np.abs(free_step[QV[:, 1]]))[:2]
        for t in order:
            qi, vi = QV[t]
            q[qi] = robot.lower[qi] if free_step[vi] < 0 else robot.upper[qi]
        ref = solvers._kkt_step(M, g, c, A, q, robot, method)
        out = run_kernel(M, g, c, A, q, robot, method)
        check_same(out, ref, rng)
        hits += int((ref.dq[QV[order, 1]] == 0.0).any())
    assert hits > 0  # the freeze loop ran


def test_kkt_step_with_every_joint_frozen():
    rng = np.random.default_rng(70)
    robot = fake_robot(rng)
    M, g, c, A, q = kkt_inputs(rng, 2, "gauss-newton")
    ref = solvers._kkt_step(M, g, c, A, q, robot, "gauss-newton", np.arange(NV))
    out = run_kernel(M, g, c, A, q, robot, "gauss-newton", np.arange(NV))
    check_same(out, ref, rng)
    assert not out.dq.any()


def test_kkt_stop_is_solvers():
    """kkt_stop(ws.kkt, tol) gives solvers._kkt_stop's verdict on the same step: a KKT point, infeasible
    (contradictory or out of reach), or go on (-1), across the thresholds."""
    seen = set()
    for violation in (0.0, 1e-12, 1e-6, 0.5):
        for grad_l in (0.0, 1e-7, 1e-3):
            for decrease in (0.0, 1e-11, 1e-6):
                for gradient_c in (0.0, 1e-9, 1.0):
                    for inconsistent, rank in ((False, 1), (True, 1), (True, 0)):
                        for tol in (1e-6, 1e-12):
                            ref = solvers._KKT(dq=np.zeros(2), lam=np.zeros(1), grad_l=grad_l, decrease=decrease,
                                               violation=violation, gradient_c=gradient_c,
                                               inconsistent=inconsistent, far=False, rank=rank, correction=None)
                            info = np.zeros(K.INFO_SIZE)
                            info[K.GRAD_L], info[K.DECREASE], info[K.VIOLATION] = grad_l, decrease, violation
                            info[K.GRADIENT_C], info[K.INCONSISTENT], info[K.RANK] = gradient_c, inconsistent, rank
                            code = K.kkt_stop(info, tol)
                            want = solvers._kkt_stop(ref, tol)
                            if want is None:
                                assert code == -1
                            else:
                                word = {rules.KKT_POINT: "KKT point", rules.CONTRADICTORY: "contradictory",
                                        rules.OUT_OF_REACH: "out of reach"}[code]
                                assert word in want[0] and want[1] == (code == rules.KKT_POINT)
                            seen.add(code)
    assert seen == {-1, rules.KKT_POINT, rules.CONTRADICTORY, rules.OUT_OF_REACH}
