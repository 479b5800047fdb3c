"""The certificate of a lexicographic optimum, compiled (``verify.certify_lexicographic``).

:func:`certify_nb` is the numpy reference :func:`methods.hqp.verify.certify_lexicographic_numpy`
step for step (the crossover from the candidate's pattern, its KKT conditions, the primal
active-set fallback, the freeze) on the levels packed into five arrays and two offset
vectors, so that a certificate is one compiled call where the reference makes about 2500
numpy calls (4.4 ms of ``hqp_daqp``'s 4.6 ms on the paper Stack). Its SVDs are LAPACK's
``gesdd`` as numpy's, its products plain loops (a different summation order than numpy's
BLAS: the two agree to rounding, tests/test_certify_kernels.py), and its non-negative least
squares is Lawson and Hanson's active-set algorithm (scipy's ``nnls`` is the same
algorithm). The tolerances live here because numba's cache only notices changes to this
file; the reference imports them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

RESIDUAL_TOL = 1e-7
"""A candidate is verified when every level residual is within this fraction of the level
scale of the exact point's (10 times under the benchmark's 1e-6 comparison tolerance)."""
GUESS_TOL = 1e-7
"""A row farther than this past its bound at the candidate (unit rows, times 1 + ||y||)
starts as violated; an earlier satisfied row within it of its bound starts pinned."""
FEAS_TOL = 1e-9
"""Feasibility and membership tolerance of the exact point (unit rows, times 1 + ||x||)."""
STATIONARITY = 1e-13
"""Relative stationarity tolerance of the exact point (to ``||K||_F ||res||``)."""
ROUNDING = 1e-14
"""Rounding floor of the stationarity test (to ``||K||_F (||K||_F s + ||d||)``): a backward
stable solve leaves about machine epsilon times that, times a small constant."""
LSTSQ_RCOND = 1e-13
"""Relative singular-value cut of the level's least-squares solve (to its spectral norm):
rounding only, so that a genuine direction of rows of norm 1e-3 beside rows of norm 1e3
(singular values 1e-6 of the largest) is kept."""
NOISE = 1e-14
"""About a hundred machine epsilons: the factor of the rounding noise of a residual."""
LEVEL_RANK_RTOL = 1e-10
"""Rank cut of a level's rows on the free directions, on rows of unit norm in y."""
PIN_RCOND = 1e-9
"""Singular-value cut of the pinned rows (rows of unit norm: an absolute cut)."""
NULL_RTOL = 1e-9
"""Rank cut of the eliminated rows, on rows of unit norm."""
RESOLUTION = 1e-9
"""A row violated by less than this times the level scale (absolute) is at its bound: its
violation's share of the level's cost (below 1e-18 of its square) is below what the
least-squares solve resolves when huge conflicting rows leak rounding into tiny ones."""
MAX_CHANGES = 10
"""Active-set changes allowed per level in the crossover from the candidate's pattern."""
STEP_TOL = 1e-12
"""A primal step shorter than this times ``1 + ||x||`` is rounding: the piece's optimum."""
MAX_PRIMAL = 200
"""Iterations of the primal active-set method (the crossover's fallback) per level."""
MIN_NORM_TOL = 1e-4
"""A minimum-norm claim holds when ``||y||^2`` exceeds the exact minimum ``||x||^2`` by at
most this times ``(1 + ||x||)^2`` (which bounds ``||y - x||`` by 1e-2 (1 + ||x||) for y in
the optimal set; the cascades' minimum-norm step relaxes the frozen bounds by ten times
their tolerance, and moved y by up to 1.5e-5 on paper_sim). One-sided: a point of smaller
norm (outside the exact set by rounding, where a free direction is nearly parallel to an
active row) is not refused."""
MAX_GROWTH = 1e8
"""An exact point farther than this times ``1 + ||y||`` from 0 is refused (ill-posed)."""
NNLS_MAX_ITER = 3
"""Outer iterations of the non-negative least squares, per column (scipy's ``nnls`` default,
``3 n``); past them the stationarity residual counts as infinite (the level fails)."""

# Why a level's solve failed (the reference's reasons, formatted by the caller).
OK = 0
ILL_POSED = 1  # the crossover's exact point is too large (value: its norm)
STATIONARY = 2  # the gradient is not a non-negative combination of the pinned rows
NO_KKT = 3  # the change budget ran out
GREW = 4  # the primal iterate grew without bound


# The small dense algebra, in plain loops (any memory layout, no BLAS call per product).
@njit(cache=True, nogil=True)
def _mv(M: Array, v: Array) -> Array:  # pragma: no cover - compiled
    """``M @ v``."""
    out = np.zeros(M.shape[0])
    for i in range(M.shape[0]):
        acc = 0.0
        for j in range(M.shape[1]):
            acc += M[i, j] * v[j]
        out[i] = acc
    return out


@njit(cache=True, nogil=True)
def _mtv(M: Array, v: Array) -> Array:  # pragma: no cover - compiled
    """``M.T @ v``."""
    out = np.zeros(M.shape[1])
    for i in range(M.shape[0]):
        vi = v[i]
        for j in range(M.shape[1]):
            out[j] += M[i, j] * vi
    return out


@njit(cache=True, nogil=True)
def _mm(A: Array, B: Array) -> Array:  # pragma: no cover - compiled
    """``A @ B``."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for p in range(A.shape[1]):
            a = A[i, p]
            for j in range(B.shape[1]):
                out[i, j] += a * B[p, j]
    return out


@njit(cache=True, nogil=True)
def _norm(v: Array) -> float:  # pragma: no cover - compiled
    """Euclidean norm of a vector."""
    acc = 0.0
    for i in range(v.size):
        acc += v[i] * v[i]
    return math.sqrt(acc)


@njit(cache=True, nogil=True)
def _fro(M: Array) -> float:  # pragma: no cover - compiled
    """Frobenius norm of a matrix."""
    acc = 0.0
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            acc += M[i, j] * M[i, j]
    return math.sqrt(acc)


@njit(cache=True, nogil=True)
def _row_norms(M: Array) -> Array:  # pragma: no cover - compiled
    """Euclidean norm of every row."""
    out = np.zeros(M.shape[0])
    for i in range(M.shape[0]):
        acc = 0.0
        for j in range(M.shape[1]):
            acc += M[i, j] * M[i, j]
        out[i] = math.sqrt(acc)
    return out


@njit(cache=True, nogil=True)
def _safe(nrm: Array) -> Array:  # pragma: no cover - compiled
    """Row norms with the zero ones replaced by 1."""
    out = nrm.copy()
    for i in range(out.size):
        if not out[i] > 0.0:
            out[i] = 1.0
    return out


@njit(cache=True, nogil=True)
def _stack(M1: Array, M2: Array) -> Array:  # pragma: no cover - compiled
    """``vstack([M1, M2])``."""
    out = np.empty((M1.shape[0] + M2.shape[0], M1.shape[1]))
    out[: M1.shape[0]] = M1
    out[M1.shape[0] :] = M2
    return out


@njit(cache=True, nogil=True)
def _join(v1: Array, v2: Array) -> Array:  # pragma: no cover - compiled
    """``concatenate([v1, v2])``."""
    out = np.empty(v1.size + v2.size)
    out[: v1.size] = v1
    out[v1.size :] = v2
    return out


@njit(cache=True, nogil=True)
def _unit(M: Array, v: Array) -> tuple[Array, Array, Array]:  # pragma: no cover - compiled
    """Rows of M and their right-hand sides v divided by the row norms (and the norms)."""
    nrm = _safe(_row_norms(M))
    Mu = np.empty_like(M)
    vu = np.empty_like(v)
    for i in range(M.shape[0]):
        Mu[i] = M[i] / nrm[i]
        vu[i] = v[i] / nrm[i]
    return Mu, vu, nrm


@njit(cache=True, nogil=True)
def _svd(M: Array, full: bool) -> tuple[Array, Array, Array]:  # pragma: no cover - compiled
    """LAPACK's SVD (``gesdd``, as numpy's) of a copy of M."""
    return np.linalg.svd(np.ascontiguousarray(M), full_matrices=full)


@njit(cache=True, nogil=True)
def _count(sv: Array, cut: float) -> int:  # pragma: no cover - compiled
    """Singular values above the cut."""
    r = 0
    for i in range(sv.size):
        if sv[i] > cut:
            r += 1
    return r


@njit(cache=True, nogil=True)
def _pinv_apply(U: Array, sv: Array, Vt: Array, r: int, d: Array) -> Array:  # pragma: no cover
    """``Vt[:r].T @ ((U[:, :r].T @ d) / sv[:r])``."""
    c = np.zeros(r)
    for k in range(r):
        acc = 0.0
        for i in range(U.shape[0]):
            acc += U[i, k] * d[i]
        c[k] = acc / sv[k]
    out = np.zeros(Vt.shape[1])
    for k in range(r):
        for j in range(Vt.shape[1]):
            out[j] += Vt[k, j] * c[k]
    return out


@njit(cache=True, nogil=True)
def _tail(Vt: Array, r: int) -> Array:  # pragma: no cover - compiled
    """``Vt[r:].T`` (contiguous)."""
    return np.ascontiguousarray(Vt[r:].T)


@njit(cache=True, nogil=True)
def _lstsq_cond(K: Array, d: Array, ref: float) -> tuple[Array, float]:  # pragma: no cover
    """Minimum-norm least squares with singular values below ``LSTSQ_RCOND * ref`` cut, and
    the condition number of the kept part (1 when empty)."""
    if K.shape[0] == 0 or K.shape[1] == 0:
        return np.zeros(K.shape[1]), 1.0
    U, sv, Vt = _svd(K, False)
    r = _count(sv, LSTSQ_RCOND * ref)
    if r == 0:
        return np.zeros(K.shape[1]), 1.0
    return _pinv_apply(U, sv, Vt, r, d), sv[0] / sv[r - 1]


@njit(cache=True, nogil=True)
def _level_lstsq(K: Array, M: Array, d: Array) -> tuple[Array, float]:  # pragma: no cover
    """``min ||M w - d||`` with M = K (N Z), the rank decided on M's rows divided by K's
    (reference: ``methods.hqp.verify._level_lstsq``)."""
    if M.shape[0] == 0 or M.shape[1] == 0:
        return np.zeros(M.shape[1]), 1.0
    nrm = _safe(_row_norms(K))
    Ms = np.empty_like(M)
    for i in range(M.shape[0]):
        Ms[i] = M[i] / nrm[i]
    _, S, Vt = _svd(Ms, False)
    r = _count(S, LEVEL_RANK_RTOL)
    if r == 0:
        return np.zeros(M.shape[1]), 1.0
    B = np.ascontiguousarray(Vt[:r].T)
    c, kappa = _lstsq_cond(_mm(M, B), d, 0.0)
    return _mv(B, c), kappa


@njit(cache=True, nogil=True)
def _noise(K: Array, dd: Array, x: Array) -> float:  # pragma: no cover - compiled
    """The rounding noise of a row's residual at x: ``NOISE (||K||_F (1 + ||x||) + ||d||)``."""
    if K.shape[0] == 0:
        return 0.0
    return NOISE * (_fro(K) * (1.0 + _norm(x)) + _norm(dd))


@njit(cache=True, nogil=True)
def _null_space(rows: Array, N: Array) -> Array:  # pragma: no cover - compiled
    """Basis of the part of span(N) on which ``rows`` (each divided by its norm) vanish."""
    nrm = _row_norms(rows)
    keep = nrm > 0.0
    if not keep.any() or N.shape[1] == 0:
        return N
    M = _mm(rows[keep], N)
    kn = nrm[keep]
    for i in range(M.shape[0]):
        M[i] = M[i] / kn[i]
    _, S, Vt = _svd(M, True)
    return _mm(N, _tail(Vt, _count(S, NULL_RTOL)))


@njit(cache=True, nogil=True)
def nnls_nb(A: Array, b: Array) -> tuple[Array, float, bool]:  # pragma: no cover - compiled
    """``min ||A x - b||`` over ``x >= 0`` (Lawson and Hanson 1974, algorithm NNLS, ch. 23):
    the solution, the residual norm, and False when ``NNLS_MAX_ITER n`` outer iterations did
    not reach the optimality condition (the dual ``w = A'(b - A x) <= tol`` on the free set)."""
    m, n = A.shape
    cn = _safe(_row_norms(np.ascontiguousarray(A.T)))
    A = A / cn  # unit columns (the problem is invariant under positive column scalings)
    x = np.zeros(n)
    passive = np.zeros(n, dtype=np.bool_)
    banned = np.zeros(n, dtype=np.bool_)  # entered with a non-positive value at this x
    tol = 10.0 * 2.220446049250313e-16 * max(m, n) * _norm(b)  # the scale of w = A'(b - Ax)
    converged = False
    for _outer in range(NNLS_MAX_ITER * max(n, 1)):
        w = _mtv(A, b - _mv(A, x))
        j = -1
        best = tol
        for i in range(n):
            if not passive[i] and not banned[i] and w[i] > best:
                best = w[i]
                j = i
        if j < 0:
            converged = True
            break
        passive[j] = True
        for inner in range(3 * n + 1):
            idx = np.flatnonzero(passive)
            sp, _ = _lstsq_cond(np.ascontiguousarray(A[:, idx]), b, 1.0)
            s = np.zeros(n)
            for k in range(idx.size):
                s[idx[k]] = sp[k]
            if inner == 0 and s[j] <= 0.0:  # j cannot enter at this point: the next one
                passive[j] = False
                banned[j] = True
                break
            if idx.size == 0 or sp.min() > 0.0:
                x = s
                banned[:] = False
                break
            alpha, hit = 1.0, -1
            for k in range(idx.size):
                i = idx[k]
                if s[i] <= 0.0 and x[i] / (x[i] - s[i]) < alpha:
                    alpha, hit = x[i] / (x[i] - s[i]), i
            x = x + alpha * (s - x)
            for i in range(n):  # the entry that reached zero first, and any rounded below
                if passive[i] and (i == hit or x[i] <= 0.0):
                    passive[i] = False
                    x[i] = 0.0
    return x / cn, _projected_residual(A, passive, b), converged


@njit(cache=True, nogil=True)
def _projected_residual(A: Array, cols: Mask, b: Array) -> float:  # pragma: no cover
    """``||b - U_r U_r' b||`` with U_r the range of the columns ``cols`` of A: the residual
    of the least squares on them evaluated in their orthonormal basis (Lawson and Hanson's
    ``rnorm``, 0 to rounding of b alone where b is in the range; the product ``A x - b``
    would carry the rounding of ``||A|| ||x||``, which is large for huge multipliers)."""
    if not cols.any():
        return _norm(b)
    U, sv, _ = _svd(np.ascontiguousarray(A[:, np.flatnonzero(cols)]), False)
    r = _count(sv, LSTSQ_RCOND)
    res = b.copy()
    for k in range(r):
        c = 0.0
        for i in range(b.size):
            c += U[i, k] * b[i]
        for i in range(b.size):
            res[i] -= U[i, k] * c
    return _norm(res)


@njit(cache=True, nogil=True)
def _stationarity(
    K: Array, dd: Array, x: Array, N: Array, Hu: Array, P: Mask
) -> tuple[float, float, Array]:  # pragma: no cover - compiled
    """(rho, limit, multipliers) of the level's gradient against the pinned rows P; the
    multipliers (least squares) only when P is not empty and rho exceeds the limit."""
    res = _mv(K, x) - dd
    g = _mtv(N, _mtv(K, res))  # the level's gradient on the free directions
    kn = _fro(K)
    lim = STATIONARITY * kn * _norm(res) + ROUNDING * kn * (kn * (1.0 + _norm(x)) + _norm(dd))
    if not P.any():
        return _norm(g), lim, np.zeros(0)
    HPt = np.ascontiguousarray(_mm(Hu[P], N).T)
    _, rho, converged = nnls_nb(HPt, g)
    if not converged:
        rho = math.inf
    if rho > lim:
        return rho, lim, _lstsq_cond(HPt, g, 1e3)[0]
    return rho, lim, np.zeros(0)


@njit(cache=True, nogil=True)
def _pinned_step(
    N: Array, Hu: Array, hbu: Array, P: Mask, x: Array, s: float
) -> tuple[Array, Array, int]:  # pragma: no cover - compiled
    """(z_p, Z, worst): the pinned rows P met from x by ``x + N (z_p + Z w)``; worst >= 0 is
    a pinned row whose bound is inconsistent with the others (-1 when consistent)."""
    d = N.shape[1]
    if not P.any():
        return np.zeros(d), np.eye(d), -1
    HuP = Hu[P]
    HP = _mm(HuP, N)
    qP = hbu[P] - _mv(HuP, x)
    U, sv, Vt = _svd(HP, True)
    r = _count(sv, PIN_RCOND)  # unit rows: an absolute cut
    zp = _pinv_apply(U, sv, Vt, r, qP)
    gap = _mv(HP, zp) - qP
    if not _norm(gap) <= FEAS_TOL * s * math.sqrt(HP.shape[0]):
        return zp, _tail(Vt, r), int(np.flatnonzero(P)[int(np.argmax(np.abs(gap)))])
    return zp, _tail(Vt, r), -1


@njit(cache=True, nogil=True)
def _piece(
    A: Array, b: Array, G: Array, h: Array, S: Mask, base: Array, N: Array, Z: Array
) -> tuple[Array, Array, Array, Array]:  # pragma: no cover - compiled
    """(K, dd, point): the level's rows K (its equality rows and the rows S of G), their
    right-hand sides, and the least-squares point ``base + N Z w`` on the pinned face."""
    K = _stack(A, G[S])
    dd = _join(b, h[S])
    NZ = _mm(N, Z)
    w, _ = _level_lstsq(K, _mm(K, NZ), dd - _mv(K, base))
    return K, dd, base + _mv(NZ, w), NZ


@njit(cache=True, nogil=True)
def _argbest(
    vals: Array, den: Array, idx: NDArray[np.intp], largest: bool
) -> int:  # pragma: no cover
    """The index in idx of the largest (or smallest) ``vals / den``."""
    best = idx[0]
    for i in idx:
        q = vals[i] / den[i]
        b = vals[best] / den[best]
        if (q > b) if largest else (q < b):
            best = i
    return best


@njit(cache=True, nogil=True)
def _crossover(
    A: Array,
    b: Array,
    G: Array,
    h: Array,
    x: Array,
    N: Array,
    Hu: Array,
    hbu: Array,
    y: Array,
    delta: float,
) -> tuple[Array, Mask, int, int, float, float]:  # pragma: no cover - compiled
    """The exact optimum of the level from the candidate's pattern (reference:
    ``methods.hqp.verify._crossover``): (x, V, changes, code, value 1, value 2)."""
    s = 1.0 + _norm(y)
    Gu, hu, gn = _unit(G, h)
    V = (_mv(Gu, y) - hu) < -GUESS_TOL * s
    P = (_mv(Hu, y) - hbu) <= GUESS_TOL * s
    for it in range(MAX_CHANGES + 1):
        zp, Z, worst = _pinned_step(N, Hu, hbu, P, x, s)
        if worst >= 0:  # dependent pinned rows with inconsistent bounds: release one
            P[worst] = False
            continue
        K, dd, xn, _ = _piece(A, b, G, h, V, x + _mv(N, zp), N, Z)
        sx = 1.0 + _norm(xn)
        if not sx <= MAX_GROWTH * s:
            return x, V, it, ILL_POSED, sx - 1.0, 0.0
        slack = _mv(Hu, xn) - hbu
        if slack.size and slack.min() < -FEAS_TOL * sx:  # an earlier row broken: pin it
            P[int(np.argmin(slack))] = True
            continue
        gz = _mv(G, xn) - h  # > 0 met, < 0 violated [rate units]
        noise = _noise(K, dd, xn)
        bad_in = np.flatnonzero(V & (gz > noise))  # in V but met: release the most inside
        if bad_in.size:
            V[_argbest(gz, gn, bad_in, True)] = False
            continue
        bad_out = np.flatnonzero(~V & (gz < -max(noise, delta)))
        if bad_out.size:  # not in V but violated beyond the resolution: add the worst
            V[_argbest(gz, gn, bad_out, False)] = True
            continue
        rho, lim, nu = _stationarity(K, dd, xn, N, Hu, P)
        if rho <= lim:
            return xn, V, it, OK, 0.0, 0.0
        if nu.size and nu.min() < 0.0:  # release the most negative multiplier
            P[np.flatnonzero(P)[int(np.argmin(nu))]] = False
            continue
        return x, V, it, STATIONARY, rho, lim
    return x, V, MAX_CHANGES, NO_KKT, 0.0, 0.0


@njit(cache=True, nogil=True)
def _ratio(
    M: Array, rhs: Array, x: Array, p: Array, fixed: Mask, tiny: float
) -> Array:  # pragma: no cover - compiled
    """The ratio test of the rows outside ``fixed`` that the step p moves toward their bound
    (``max(M x - rhs, 0) / -(M p)``; inf for the others)."""
    mp = _mv(M, p)
    mx = _mv(M, x) - rhs
    out = np.full(mp.size, math.inf)
    for i in range(mp.size):
        if not fixed[i] and mp[i] < -tiny:
            out[i] = max(mx[i], 0.0) / -mp[i]
    return out


@njit(cache=True, nogil=True)
def _primal(
    A: Array, b: Array, G: Array, h: Array, x: Array, N: Array, Hu: Array, hbu: Array
) -> tuple[Array, Mask, int, int, float, float]:  # pragma: no cover - compiled
    """The exact optimum of the level by the primal active-set method from x (reference:
    ``methods.hqp.verify._primal``; Nocedal and Wright, Algorithm 16.3)."""
    s = 1.0 + _norm(x)
    _, _, gn = _unit(G, h)
    W = (_mv(G, x) - h) < 0.0
    P = (_mv(Hu, x) - hbu) <= FEAS_TOL * s
    for it in range(MAX_PRIMAL):
        sx = 1.0 + _norm(x)
        zp, Z, worst = _pinned_step(N, Hu, hbu, P, x, sx)
        if worst >= 0:
            P[worst] = False
            continue
        K, dd, xn, _ = _piece(A, b, G, h, W, x + _mv(N, zp), N, Z)
        p = xn - x
        if _norm(p) <= STEP_TOL * sx:  # the optimum of the piece on P's face
            x = x + p
            v = h - _mv(G, x)
            out = np.flatnonzero(W & (v < -_noise(K, dd, x)))
            if out.size:  # a soft row met: release the most inside
                W[_argbest(v, gn, out, False)] = False
                continue
            rho, lim, nu = _stationarity(K, dd, x, N, Hu, P)
            if rho <= lim:
                return x, W & (v > 0.0), it, OK, 0.0, 0.0
            if nu.size and nu.min() < 0.0:
                P[np.flatnonzero(P)[int(np.argmin(nu))]] = False
                continue
            return x, W, it, STATIONARY, rho, lim
        tiny = 1e-15 * _norm(p)
        r_soft = _ratio(G, h, x, p, W, tiny)
        r_hard = _ratio(Hu, hbu, x, p, P, tiny)
        a_soft = r_soft.min() if r_soft.size else math.inf
        a_hard = r_hard.min() if r_hard.size else math.inf
        x = x + min(1.0, a_soft, a_hard) * p
        if a_hard <= a_soft and a_hard < 1.0:
            P[int(np.argmin(r_hard))] = True
        elif a_soft < 1.0:
            W[int(np.argmin(r_soft))] = True
        if not _norm(x) <= MAX_GROWTH * s:
            return x, W, it, GREW, 0.0, 0.0
    return x, W, MAX_PRIMAL, NO_KKT, 0.0, 0.0


@njit(cache=True, nogil=True)
def _residual(
    A: Array, b: Array, C: Array, lo: Array, up: Array, z: Array
) -> float:  # pragma: no cover - compiled
    """``||[A z - b; max(0, C z - up) - max(0, lo - C z)]||`` (``LevelTask.residual``)."""
    acc = 0.0
    for e in _mv(A, z) - b:
        acc += e * e
    cz = _mv(C, z)
    for i in range(cz.size):
        e = max(cz[i] - up[i], 0.0) - max(lo[i] - cz[i], 0.0)
        acc += e * e
    return math.sqrt(acc)


@njit(cache=True, nogil=True)
def _level(
    A: Array,
    b: Array,
    C: Array,
    lo: Array,
    up: Array,
    eq_off: NDArray[np.int64],
    in_off: NDArray[np.int64],
    k: int,
) -> tuple[Array, Array, Array, Array, Array]:  # pragma: no cover - compiled
    """Level k's rows and right-hand sides (views of the packed arrays)."""
    e0, e1, i0, i1 = eq_off[k], eq_off[k + 1], in_off[k], in_off[k + 1]
    return A[e0:e1], b[e0:e1], C[i0:i1], lo[i0:i1], up[i0:i1]


@njit(cache=True, nogil=True)
def certify_nb(
    A: Array,
    b: Array,
    C: Array,
    lo: Array,
    up: Array,
    eq_off: NDArray[np.int64],
    in_off: NDArray[np.int64],
    n_tasks: int,
    y: Array,
) -> tuple[Array, int, NDArray[np.int64], Array, int, Array, Array, Array]:  # pragma: no cover
    """The crossover and KKT certificate of candidate y (``certify_lexicographic_numpy``).

    Level k's rows are ``A[eq_off[k]:eq_off[k + 1]]`` (right-hand sides b) and
    ``C[in_off[k]:in_off[k + 1]]`` (bounds lo, up); levels from ``n_tasks`` on (the minimum-norm
    step) have no candidate residual. Returns (x, failed level or -1, [crossover code,
    primal code], [their two values each], changes, candidate residuals, exact residuals
    (NaN when failed), the norms of every finite right-hand side per level).
    """
    n = y.size
    L = eq_off.size - 1
    res_y = np.empty(n_tasks)
    rhsn = np.zeros(L)
    for k in range(L):
        Ak, bk, Ck, lk, uk = _level(A, b, C, lo, up, eq_off, in_off, k)
        acc = 0.0
        for v in np.concatenate((bk, lk, uk)):
            acc += v * v if math.isfinite(v) else 0.0
        rhsn[k] = math.sqrt(acc)
        if k < n_tasks:
            res_y[k] = _residual(Ak, bk, Ck, lk, uk, y)
    x = np.zeros(n)
    N = np.eye(n)
    H = np.zeros((0, n))
    hb = np.zeros(0)
    changes = 0
    codes = np.zeros(2, dtype=np.int64)
    vals = np.zeros(4)
    for k in range(L):
        Ak, bk, Ck, lk, uk = _level(A, b, C, lo, up, eq_off, in_off, k)
        if Ak.shape[0] + Ck.shape[0] == 0:
            continue
        lower = np.isfinite(lk)
        G = np.empty_like(Ck)
        h = np.empty(lk.size)
        for i in range(lk.size):  # the inequality rows as G y >= h (upper rows negated)
            G[i] = Ck[i] if lower[i] else -Ck[i]
            h[i] = lk[i] if lower[i] else -uk[i]
        if Ak.shape[0] == 0 and ((_mv(G, x) - h) >= 0.0).all():
            H, hb = _stack(H, G), _join(hb, h)  # every row met: the level's optimum (zero)
            continue
        delta = RESOLUTION * max(1.0, rhsn[k], res_y[k] if k < n_tasks else 0.0)
        if N.shape[1]:
            Hu, hbu, _ = _unit(H, hb)
            xc, V, ch, code, v1, v2 = _crossover(Ak, bk, G, h, x, N, Hu, hbu, y, delta)
            if code == OK:
                changes += ch
                x = xc
            else:
                xp, W, chp, pcode, p1, p2 = _primal(Ak, bk, G, h, x, N, Hu, hbu)
                changes += chp if pcode != OK else ch + chp
                if pcode != OK:
                    codes[0], codes[1] = code, pcode
                    vals[0], vals[1], vals[2], vals[3] = v1, v2, p1, p2
                    return x, k, codes, vals, changes, res_y, np.full(n_tasks, np.nan), rhsn
                x, V = xp, W
        else:  # no freedom left: the level's value is what it is
            V = (_mv(G, x) - h) < 0.0
        # freeze: equality rows and rows violated beyond the resolution are eliminated
        gn = _safe(_row_norms(G))
        gz = _mv(G, x) - h
        s = 1.0 + _norm(x)
        for i in range(gz.size):
            V[i] = V[i] and gz[i] < -max(FEAS_TOL * s * gn[i], delta)
        N = _null_space(_stack(Ak, G[V]), N)
        H, hb = _stack(H, G[~V]), _join(hb, h[~V])
    res_x = np.empty(n_tasks)
    for k in range(n_tasks):
        res_x[k] = _residual(*_level(A, b, C, lo, up, eq_off, in_off, k), x)
    return x, -1, codes, vals, changes, res_y, res_x, rhsn
