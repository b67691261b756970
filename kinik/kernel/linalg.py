"""Small dense linear algebra in numba, and the unconstrained step of kinik.solvers.

Every function is ``@kernel_jit(nogil=True, error_model="numpy")`` on float64 arrays of a few rows and
columns (nv <= 12, residual rows <= 12): Cholesky, a cyclic Jacobi eigensolver, a
one-sided (Hestenes) Jacobi SVD and the minimum-norm least squares built on it. No
np.linalg (numba's needs scipy). Results agree with numpy's to rounding (the tests
compare them to 1e-10 and 1e-12); eigen- and singular vectors only up to sign, and
within a repeated eigen- or singular value up to a rotation, so callers use them in
sign-invariant products (projectors, solutions).

Symmetric inputs are read from their lower triangle, as np.linalg.eigh (UPLO="L") and
Eigen's LLT (which kinik.solvers uses through eigenpy) read them.

`make_positive_definite` and `psd_solve` are kinik.solvers' `_make_positive_definite` and `_psd_solve`.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel_jit
from .rules import EPS, PD_FLOOR, PSD_DROP

__all__ = [
    "cholesky", "cholesky_solve", "spd_solve", "sym_eig", "svd", "svd_full_v", "lstsq",
    "make_positive_definite", "psd_solve",
]

_MAX_SWEEPS = 60  # Jacobi sweeps at most (convergence is quadratic: far fewer are taken)
_TINY_NORM = 1e-150  # a column this short is zero (its squared norm would underflow)


# --------------------------------------------------------------------------- Cholesky


@kernel_jit(nogil=True, error_model="numpy")
def cholesky(M, L) -> bool:
    """L lower triangular with L L^T = M (n x n, lower triangle of M read). False when a pivot
    M_jj - sum_k L_jk^2 is not > 0 (M not positive definite, as Eigen's LLT info()); L is then partial."""
    n = M.shape[0]
    for j in range(n):
        for i in range(j):
            L[i, j] = 0.0  # upper triangle zero
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]  # L_jj^2 = M_jj - sum_k L_jk^2
        if not d > 0.0:  # also catches NaN
            return False
        ljj = math.sqrt(d)
        L[j, j] = ljj
        inv = 1.0 / ljj  # (one division a column, off the products' dependency chain)
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t * inv  # L_ij = (M_ij - sum_k L_ik L_jk) / L_jj
    return True


@kernel_jit(nogil=True, error_model="numpy")
def cholesky_solve(L, b, out) -> None:
    """out = (L L^T)^-1 b: forward then back substitution (out may be b itself)."""
    # (t * (1 / L_ii): the reciprocal does not wait for t, so the divisions run beside the substitutions'
    # dependency chain, not on it; bench/results/call.md has the per-call cost)
    n = L.shape[0]
    for i in range(n):  # L z = b
        t = b[i]
        for k in range(i):
            t -= L[i, k] * out[k]
        out[i] = t * (1.0 / L[i, i])
    for i in range(n - 1, -1, -1):  # L^T x = z
        t = out[i]
        for k in range(i + 1, n):
            t -= L[k, i] * out[k]
        out[i] = t * (1.0 / L[i, i])


@kernel_jit(nogil=True, error_model="numpy")
def spd_solve(M, b, out) -> bool:
    """out = M^-1 b for M symmetric positive definite (lower triangle read), by Cholesky.
    False (out untouched) when M is not positive definite."""
    n = M.shape[0]
    L = np.empty((n, n))
    if not cholesky(M, L):
        return False
    cholesky_solve(L, b, out)
    return True


@kernel_jit(nogil=True, error_model="numpy")
def sym_eig(M, w, V) -> None:
    """M = V diag(w) V^T for M symmetric (n x n, lower triangle read): cyclic Jacobi.

    w ascending, the eigenvectors V's columns, as np.linalg.eigh (up to their signs)."""
    n = M.shape[0]
    S = np.empty((n, n))
    for i in range(n):
        for j in range(i + 1):
            S[i, j] = M[i, j]
            S[j, i] = M[i, j]
    R = np.eye(n)
    for _ in range(_MAX_SWEEPS):
        rotated = False
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = S[p, q]
                # off-diagonal entries below eps sqrt(|a_pp a_qq|) change no eigenvalue beyond rounding
                if apq == 0.0 or abs(apq) <= EPS * math.sqrt(abs(S[p, p] * S[q, q])):
                    continue
                rotated = True
                # the rotation zeroing a_pq: theta = (a_qq - a_pp) / (2 a_pq), t = tan = sgn/(|theta| + sqrt(1 + theta^2))
                theta = (S[q, q] - S[p, p]) / (2.0 * apq)
                if abs(theta) > 1e150:
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + math.sqrt(1.0 + theta * theta))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                S[p, p] -= t * apq  # a_pp' = a_pp - t a_pq, a_qq' = a_qq + t a_pq
                S[q, q] += t * apq
                S[p, q] = 0.0
                S[q, p] = 0.0
                for r in range(n):
                    if r != p and r != q:
                        arp, arq = S[r, p], S[r, q]
                        S[r, p] = c * arp - s * arq
                        S[p, r] = S[r, p]
                        S[r, q] = s * arp + c * arq
                        S[q, r] = S[r, q]
                    vrp, vrq = R[r, p], R[r, q]  # V <- V G
                    R[r, p] = c * vrp - s * vrq
                    R[r, q] = s * vrp + c * vrq
        if not rotated:
            break
    d = np.empty(n)
    for i in range(n):
        d[i] = S[i, i]
    order = np.argsort(d)  # ascending, as eigh
    for j in range(n):
        k = order[j]
        w[j] = d[k]
        for i in range(n):
            V[i, j] = R[i, k]


# --------------------------------------------------------------------------- SVD


@kernel_jit(nogil=True, error_model="numpy")
def _hestenes(B, R, skip_zero) -> None:
    """One-sided Jacobi: B (p x k, p >= k) <- B R with R (k x k, from I) orthogonal, until B's
    columns are orthogonal (|b_i.b_j| <= p eps |b_i| |b_j|). Then B = U diag(|b_j|) and B_in = U S R^T."""
    p, k = B.shape
    for j in range(k):
        for i in range(k):
            R[i, j] = 0.0
        R[j, j] = 1.0
    # b_i.b_j is a sum of p products, so rounding alone leaves it about p eps |b_i| |b_j|: a bound of eps
    # |b_i| |b_j| is never met by some pairs (a rank-deficient J: every sweep until _MAX_SWEEPS)
    tol = max(p, 1) * EPS
    # skip_zero (least squares): a column shorter than eps |B|_F is zero to rounding (a rank-deficient B:
    # joints frozen at a limit); rotating it against the others can turn rounding noise for all
    # _MAX_SWEEPS sweeps, and lstsq drops it anyway (its singular value is below rcond s_max). The SVDs
    # keep rotating it: their U and V must come out orthonormal.
    floor = -1.0
    if skip_zero:
        frob2 = 0.0
        for j in range(k):
            for r in range(p):
                frob2 += B[r, j] * B[r, j]
        floor = (EPS * EPS) * frob2
    for _ in range(_MAX_SWEEPS):
        rotated = False
        for i in range(k - 1):
            for j in range(i + 1, k):
                alpha, beta, gamma = 0.0, 0.0, 0.0
                for r in range(p):
                    alpha += B[r, i] * B[r, i]  # |b_i|^2
                    beta += B[r, j] * B[r, j]  # |b_j|^2
                    gamma += B[r, i] * B[r, j]  # b_i.b_j
                if gamma == 0.0 or abs(gamma) <= tol * math.sqrt(alpha * beta) or alpha <= floor or beta <= floor:
                    continue
                rotated = True
                # the rotation making b_i, b_j orthogonal: zeta = (beta - alpha) / (2 gamma), t = tan
                zeta = (beta - alpha) / (2.0 * gamma)
                if abs(zeta) > 1e150:
                    t = 0.5 / zeta
                else:
                    t = 1.0 / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                    if zeta < 0.0:
                        t = -t
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                for r in range(p):
                    bi, bj = B[r, i], B[r, j]
                    B[r, i] = c * bi - s * bj
                    B[r, j] = s * bi + c * bj
                for r in range(k):
                    ri, rj = R[r, i], R[r, j]
                    R[r, i] = c * ri - s * rj
                    R[r, j] = s * ri + c * rj
        if not rotated:
            break


@kernel_jit(nogil=True, error_model="numpy")
def _complete_basis(Q, r) -> None:
    """Overwrite Q's columns r.. (Q p x c, c <= p) with an orthonormal basis of the complement of
    its first r columns (orthonormal): columns r.. of the Householder QR's Q of Q[:, :r]."""
    p, c = Q.shape
    H = np.empty((p, r))  # the Householder vectors, H_j = I - beta_j v_j v_j^T, v_j in H[j:, j]
    beta = np.empty(r)
    for i in range(p):
        for j in range(r):
            H[i, j] = Q[i, j]
    for j in range(r):
        x2 = 0.0
        for i in range(j, p):
            x2 += H[i, j] * H[i, j]
        alpha = math.sqrt(x2)
        if H[j, j] > 0.0:
            alpha = -alpha  # v = x - alpha e_1, alpha = -sgn(x_1) |x|: no cancellation
        H[j, j] -= alpha
        v2 = 0.0
        for i in range(j, p):
            v2 += H[i, j] * H[i, j]  # |v|^2
        beta[j] = 2.0 / v2 if v2 > 0.0 else 0.0
        for k in range(j + 1, r):  # H_j applied to the remaining columns
            t = 0.0
            for i in range(j, p):
                t += H[i, j] * H[i, k]
            t *= beta[j]
            for i in range(j, p):
                H[i, k] -= t * H[i, j]
    for col in range(r, c):  # Q e_col = H_0 ... H_{r-1} e_col
        for i in range(p):
            Q[i, col] = 0.0
        Q[col, col] = 1.0
        for j in range(r - 1, -1, -1):
            t = 0.0
            for i in range(j, p):
                t += H[i, j] * Q[i, col]
            t *= beta[j]
            for i in range(j, p):
                Q[i, col] -= t * H[i, j]


@kernel_jit(nogil=True, error_model="numpy")
def _copy_or_transpose(A, transpose):
    """A C-contiguous copy of A, or of A^T."""
    m, n = A.shape
    if transpose:
        B = np.empty((n, m))
        for i in range(m):
            for j in range(n):
                B[j, i] = A[i, j]
    else:
        B = np.empty((m, n))
        for i in range(m):
            for j in range(n):
                B[i, j] = A[i, j]
    return B


@kernel_jit(nogil=True, error_model="numpy")
def svd_full_v(A, U, s, V) -> None:
    """A = U diag(s) V[:, :k]^T (A m x n, k = min(m, n)): U m x k, s descending (k), V n x n, its
    columns k.. an orthonormal basis of the rest of R^n (so V[:, r:] spans the null space of a
    rank-r A): np.linalg.svd(A)[2].T, up to signs and rotations within a repeated singular value."""
    m, n = A.shape
    k = min(m, n)
    # Jacobi on A's columns if m >= n: A R = B, A = (B / s) S R^T; else on A^T's: A^T R = B, A = R S (B / s)^T
    B = _copy_or_transpose(A, m < n)
    R = np.empty((k, k))
    _hestenes(B, R, bool(False))
    p = B.shape[0]
    norms = np.empty(k)
    for j in range(k):
        t = 0.0
        for i in range(p):
            t += B[i, j] * B[i, j]
        norms[j] = math.sqrt(t)
    order = np.argsort(-norms)  # descending
    # W: the normalised columns of B (U if m >= n, else V's first k); R: the other factor
    W = U if m >= n else V
    nonzero = int(0)  # (a run-time int from the start: a literal 0 would compile _complete_basis once more)
    for jj in range(k):
        j = order[jj]
        s[jj] = norms[j]
        if norms[j] > _TINY_NORM:
            nonzero += 1
        for i in range(p):
            W[i, jj] = B[i, j] / norms[j] if norms[j] > _TINY_NORM else 0.0
        for i in range(k):
            if m >= n:
                V[i, jj] = R[i, j]
            else:
                U[i, jj] = R[i, j]
    if m >= n:
        if nonzero < k:
            _complete_basis(U, nonzero)  # zero singular values: any orthonormal completion
    else:
        _complete_basis(V, nonzero)  # the null space


@kernel_jit(nogil=True, error_model="numpy")
def svd(A, U, s, Vt) -> None:
    """Thin SVD A = U diag(s) Vt (A m x n, k = min(m, n); U m x k, s k descending, Vt k x n):
    np.linalg.svd(A, full_matrices=False), up to signs."""
    m, n = A.shape
    V = np.empty((n, n))
    svd_full_v(A, U, s, V)
    for i in range(min(m, n)):
        for j in range(n):
            Vt[i, j] = V[j, i]


@kernel_jit(nogil=True, error_model="numpy")
def lstsq(J, r, rcond, out) -> None:
    """out = J^+ r, the minimum-norm least-squares solution of J x = r (J m x n), singular values
    s_i <= rcond s_max treated as zero: np.linalg.lstsq(J, r, rcond)[0]. rcond < 0: numpy's
    rcond=None, eps max(m, n)."""
    m, n = J.shape
    if rcond < 0.0:
        rcond = EPS * max(m, n)
    tall = m >= n
    # tall: J R = B, x = sum_j R_j (B_j.r) / s_j^2; wide: J^T R = B, J = R S (B/s)^T, x = sum_j B_j (R_j.r) / s_j^2
    B = _copy_or_transpose(J, not tall)
    R = np.empty((min(m, n), min(m, n)))
    _hestenes(B, R, bool(True))
    p, k = B.shape
    s2 = np.empty(k)
    s2max = 0.0
    for j in range(k):
        t = 0.0
        for i in range(p):
            t += B[i, j] * B[i, j]
        s2[j] = t
        s2max = max(s2max, t)
    smax = math.sqrt(s2max)
    for i in range(n):
        out[i] = 0.0
    for j in range(k):
        sj = math.sqrt(s2[j])
        if not sj > rcond * smax:  # dropped (all of them when J = 0)
            continue
        t = 0.0  # the component u_j.r
        if tall:
            for i in range(m):
                t += B[i, j] * r[i]
        else:
            for i in range(m):
                t += R[i, j] * r[i]
        t /= s2[j]
        if tall:
            for i in range(n):
                out[i] += R[i, j] * t
        else:
            for i in range(n):
                out[i] += B[i, j] * t


# --------------------------------------------------------------------------- the solvers' helpers


@kernel_jit(nogil=True, error_model="numpy")
def make_positive_definite(M, out) -> None:
    """out = M when Cholesky succeeds; otherwise V diag(max(|l_i|, delta)) V^T with M = V diag(l) V^T,
    delta = PD_FLOOR max(1, max |l_i|) (a modified Newton): kinik.solvers._make_positive_definite."""
    n = M.shape[0]
    L = np.empty((n, n))
    if cholesky(M, L):
        for i in range(n):
            for j in range(n):
                out[i, j] = M[i, j]
        return
    w = np.empty(n)
    V = np.empty((n, n))
    sym_eig(M, w, V)
    amax = 0.0
    for i in range(n):
        amax = max(amax, abs(w[i]))
    delta = PD_FLOOR * max(1.0, amax)
    for i in range(n):
        w[i] = max(abs(w[i]), delta)  # |l_i| floored at delta
    for i in range(n):
        for j in range(n):
            t = 0.0
            for k in range(n):
                t += V[i, k] * w[k] * V[j, k]  # (V diag(w) V^T)_ij
            out[i, j] = t


@kernel_jit(nogil=True, error_model="numpy")
def psd_solve(Mz, b, modify, delta, rho, out) -> None:
    """out = (Mz + (delta + rho max(max eig, 1e-12)) I)^+ b by eigenvalues of 0.5 (Mz + Mz^T) (k x k);
    modify: their absolute values first (a modified Newton). Shifted eigenvalues w_i <= 1e-12 max(1, max w)
    are dropped (the minimum-norm solution where Mz is singular): kinik.solvers._psd_solve."""
    k = Mz.shape[0]
    if k == 0:
        return
    S = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            S[i, j] = 0.5 * (Mz[i, j] + Mz[j, i])
    w = np.empty(k)
    V = np.empty((k, k))
    sym_eig(S, w, V)
    if modify:
        for i in range(k):
            w[i] = abs(w[i])
    wmax = w[0]
    for i in range(k):
        wmax = max(wmax, w[i])
    shift = delta + rho * max(wmax, PSD_DROP)  # + (delta + rho max eig) I
    for i in range(k):
        w[i] += shift
    wmax += shift
    floor = PSD_DROP * max(1.0, wmax)
    for i in range(k):
        out[i] = 0.0
    for j in range(k):
        if not w[j] > floor:
            continue
        t = 0.0
        for i in range(k):
            t += V[i, j] * b[i]
        t /= w[j]  # (v_j.b) / w_j
        for i in range(k):
            out[i] += V[i, j] * t
