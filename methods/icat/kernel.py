"""Compiled iCAT recursion (numba), equal to :func:`methods.icat.recursion.solve_recursion_numpy`.

What differs from the numpy reference is only how the same quantities are computed:

* rows with A = 0 are left out of a level (they contribute exactly nothing: the columns of
  ``X^T A A`` and of W for those rows are zero), and a level with no active row is skipped;
* ``X^{#,A,I} = RegPinv(B^T B) B^T A^{3/2}`` with ``B = A^{1/2} X`` is computed in the
  level's row space as ``B^T g(B B^T) A^{3/2}`` (``g(B^T B) B^T = B^T g(B B^T)`` for any
  function g of the eigenvalues), an m x m eigen-decomposition (none for a scalar row)
  instead of an n x n one;
* ``M = X^T A X + eta (I-Q)^T (I-Q)`` of ``W_k`` has its range in the span of the active rows
  of this level and of the levels above (``I - Q_k = sum_i Q_{i-1} X_i^{#,A,I} X_i``), so with
  an orthonormal basis O of that span (kept level to level by Gram-Schmidt, dropping
  directions below a relative :data:`BASIS_TOL`) ``M = O T O^T`` with T of the span's size,
  and ``RegPinv(M) X^T A A = O RegPinv(T) O^T X^T A A``; when every eigenvalue of T is above
  the damping threshold (a Cholesky test of ``T - th I``) ``RegPinv(T) = T^{-1}`` by a
  Cholesky solve, else T's eigen-decomposition is used;
* while ``Q_{k-1}`` is an orthogonal projector (Q_0 = I, and every level above was fully
  active, A = I on its active rows, with no eigenvalue damped), ``X^T A X`` lives in the
  range of Q and ``(I-Q)^T (I-Q) = I - Q`` in the complement, so
  ``RegPinv(M) X^T A A = RegPinv(X^T A X) X^T A A`` and ``W_k = X_k X_k^{#,A,I}`` exactly
  (whatever eta, th, lambda). "Orthogonal projector" is decided with a tolerance
  :data:`PROJ_TOL` on ``s g(s)``, so the paths agree to about 1e-12;
* the final level's ``Q X^{#,I,I} = Q Q^+`` is the orthogonal projector onto the range of Q,
  and W lies in that range, so its step is ``-W rho``, with
  ``Q^T Q + eta (I - Q)^T (I - Q)`` positive definite for eta > 0 (smallest eigenvalue
  >= eta / (1 + eta)): a Cholesky solve.

Status codes: 0 ok, -1 non-finite input, k > 0 failure (non-finite intermediate) at level k
(1-based, the tpik pass-2 vehicle level counted first when present), ``FINAL_FAIL`` in the
final level. Kept in one file so numba's on-disk cache is invalidated when any kernel changes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from methods.icat.regpinv import SINGULAR_EPSILON

FINAL_FAIL = 100000
EPS = SINGULAR_EPSILON
BASIS_TOL = 1e-9
"""Relative residual below which a row adds no direction to the basis of the rows so far."""
QL_MAX = 48
"""Largest symmetric matrix decomposed by :func:`_sym_eig_nb`; larger ones by LAPACK (QL
measured faster here up to 40 rows: 27 against 50 us at 12, 218 against 280 us at 30, 490
against 539 us at 40)."""
QL_ITERATIONS = 60
"""QL iterations per eigenvalue before :func:`_sym_eig_nb` gives up (LAPACK then decides)."""
PROJ_TOL = 1e-12
"""Largest distance of ``s g(s)`` from {0, 1} for which a level's ``X^{#,A,I} X`` counts as
an orthogonal projector (the fast path of the module docstring)."""


@njit(cache=True)
def _all_finite(x) -> bool:  # pragma: no cover
    for v in x.ravel():
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True)
def _gain_nb(s, th, lam, form):  # pragma: no cover
    """What an eigenvalue s of M becomes in RegPinv(M) (regpinv.compute_inverse_gain)."""
    if s < 0.0:
        s = 0.0
    p = 0.0
    if s <= th:
        p = lam * (0.5 * math.cos(math.pi * s / th) + 0.5)
    if form == 0:
        d = s + p
        return 1.0 / d if d > EPS else 0.0
    if s <= EPS:
        return 0.0
    return s / (s * s + p)


@njit(cache=True)
def _sym_eig_nb(a):  # pragma: no cover
    """Eigenvalues (unordered), eigenvectors (columns) and convergence of the symmetric
    (k, k) ``a``: Householder reduction to tridiagonal form then the implicit QL iteration
    (the EISPACK procedures tred2 and tql2 of Wilkinson and Reinsch, Handbook for Automatic
    Computation vol. II, contributions II/2 and II/3, in the form of the public-domain JAMA
    library). Backward stable like LAPACK's dsyevd, two to three times faster at the sizes
    of a level (k <= 11, where LAPACK's call and workspace overhead dominates) and still
    ahead at 40 rows (docs/decisions.md, "Small eigen-decompositions in the icat kernel").
    The third result is False when an eigenvalue took more than :data:`QL_ITERATIONS`
    iterations."""
    n = a.shape[0]
    v = a.copy()
    d = np.empty(n)
    e = np.empty(n)
    for j in range(n):
        d[j] = v[n - 1, j]
    for i in range(n - 1, 0, -1):
        scale = 0.0
        h = 0.0
        for k in range(i):
            scale += abs(d[k])
        if scale == 0.0:
            e[i] = d[i - 1]
            for j in range(i):
                d[j] = v[i - 1, j]
                v[i, j] = 0.0
                v[j, i] = 0.0
        else:
            for k in range(i):
                d[k] /= scale
                h += d[k] * d[k]
            f = d[i - 1]
            g = math.sqrt(h)
            if f > 0.0:
                g = -g
            e[i] = scale * g
            h = h - f * g
            d[i - 1] = f - g
            for j in range(i):
                e[j] = 0.0
            for j in range(i):
                f = d[j]
                v[j, i] = f
                g = e[j] + v[j, j] * f
                for k in range(j + 1, i):
                    g += v[k, j] * d[k]
                    e[k] += v[k, j] * f
                e[j] = g
            f = 0.0
            for j in range(i):
                e[j] /= h
                f += e[j] * d[j]
            hh = f / (h + h)
            for j in range(i):
                e[j] -= hh * d[j]
            for j in range(i):
                f = d[j]
                g = e[j]
                for k in range(j, i):
                    v[k, j] -= f * e[k] + g * d[k]
                d[j] = v[i - 1, j]
                v[i, j] = 0.0
        d[i] = h
    for i in range(n - 1):
        v[n - 1, i] = v[i, i]
        v[i, i] = 1.0
        h = d[i + 1]
        if h != 0.0:
            for k in range(i + 1):
                d[k] = v[k, i + 1] / h
            for j in range(i + 1):
                g = 0.0
                for k in range(i + 1):
                    g += v[k, i + 1] * v[k, j]
                for k in range(i + 1):
                    v[k, j] -= g * d[k]
        for k in range(i + 1):
            v[k, i + 1] = 0.0
    for j in range(n):
        d[j] = v[n - 1, j]
        v[n - 1, j] = 0.0
    v[n - 1, n - 1] = 1.0
    e[0] = 0.0
    # tql2: implicit QL on the tridiagonal (d, e), rotations accumulated in v
    for i in range(1, n):
        e[i - 1] = e[i]
    e[n - 1] = 0.0
    f = 0.0
    tst1 = 0.0
    eps = 2.220446049250313e-16
    for lo in range(n):
        tst1 = max(tst1, abs(d[lo]) + abs(e[lo]))
        m = lo
        while m < n - 1:
            if abs(e[m]) <= eps * tst1:
                break
            m += 1
        if m > lo:
            it = 0
            while True:
                it += 1
                if it > QL_ITERATIONS:
                    return d, v, False
                g = d[lo]
                p = (d[lo + 1] - g) / (2.0 * e[lo])
                r = math.hypot(p, 1.0)
                if p < 0.0:
                    r = -r
                d[lo] = e[lo] / (p + r)
                d[lo + 1] = e[lo] * (p + r)
                dl1 = d[lo + 1]
                h = g - d[lo]
                for i in range(lo + 2, n):
                    d[i] -= h
                f += h
                p = d[m]
                c = 1.0
                c2 = c
                c3 = c
                el1 = e[lo + 1]
                s = 0.0
                s2 = 0.0
                for i in range(m - 1, lo - 1, -1):
                    c3 = c2
                    c2 = c
                    s2 = s
                    g = c * e[i]
                    h = c * p
                    r = math.hypot(p, e[i])
                    e[i + 1] = s * r
                    s = e[i] / r
                    c = p / r
                    p = c * d[i] - s * g
                    d[i + 1] = h + s * (c * g + s * d[i])
                    for k in range(n):
                        h = v[k, i + 1]
                        v[k, i + 1] = s * v[k, i] + c * h
                        v[k, i] = c * v[k, i] - s * h
                p = -s * s2 * c3 * el1 * e[lo] / dl1
                e[lo] = s * p
                d[lo] = c * p
                if not abs(e[lo]) > eps * tst1:
                    break
        d[lo] = d[lo] + f
        e[lo] = 0.0
    return d, v, True


@njit(cache=True)
def _eigh_nb(a):  # pragma: no cover
    """Eigenvalues (unordered) and eigenvectors of the finite symmetric ``a``:
    :func:`_sym_eig_nb` up to :data:`QL_MAX`, LAPACK beyond or if it did not converge."""
    if a.shape[0] <= QL_MAX:
        w, v, ok = _sym_eig_nb(a)
        if ok:
            return w, v
    return np.linalg.eigh(a)


@njit(cache=True)
def _sym_gain_nb(mat, th, lam, form, out):  # pragma: no cover
    """out = V g(S) V^T for the symmetric (k, k) ``mat`` = V S V^T.

    Returns the largest distance of ``s g(s)`` from {0, 1} over the eigenvalues (0 when
    ``V g(S) V^T mat`` is an orthogonal projector: no eigenvalue damped), or -1 when ``mat``
    is not finite.
    """
    k = mat.shape[0]
    if k == 1:
        s0 = mat[0, 0]
        if not math.isfinite(s0):
            return -1.0
        g0 = _gain_nb(s0, th, lam, form)
        out[0, 0] = g0
        sg = max(s0, 0.0) * g0
        return min(sg, abs(1.0 - sg))
    if not _all_finite(mat):
        return -1.0
    w, v = _eigh_nb(mat)
    g = np.empty(k)
    dev = 0.0
    for i in range(k):
        g[i] = _gain_nb(w[i], th, lam, form)
        sg = max(w[i], 0.0) * g[i]
        dev = max(dev, min(sg, abs(1.0 - sg)))
    for i in range(k):
        for j in range(i + 1):
            acc = 0.0
            for r in range(k):
                acc += v[i, r] * g[r] * v[j, r]
            out[i, j] = acc
            out[j, i] = acc
    return dev


@njit(cache=True)
def row_terms_nb(
    jac, value, params, a_p, scale_code, floor, js, act, ref, alpha
):  # pragma: no cover
    """Scaled rows, activations A = a_p A_int, references and A_int of every row (terms.py)."""
    n = jac.shape[1]
    row = np.int64(0)
    for k in range(params.shape[0]):
        kind = int(params[k, 0])
        bound = params[k, 1]
        band = params[k, 2]
        gain = params[k, 3]
        m = int(params[k, 4])
        c = 1.0
        if scale_code == 0:
            if m == 1:
                acc = 0.0
                for j in range(n):
                    acc += jac[row, j] * jac[row, j]
                norm = math.sqrt(acc)
            else:
                gram = np.empty((m, m))
                for i in range(m):
                    for r in range(i + 1):
                        acc = 0.0
                        for j in range(n):
                            acc += jac[row + i, j] * jac[row + r, j]
                        gram[i, r] = acc
                        gram[r, i] = acc
                if not _all_finite(gram):
                    norm = math.inf
                else:
                    norm = math.sqrt(max(_eigh_nb(gram)[0].max(), 0.0))
            c = max(norm, floor)
        inv = 1.0 / c
        for i in range(row, row + m):
            for j in range(n):
                js[i, j] = jac[i, j] * inv
        if kind == 0:
            for i in range(row, row + m):
                alpha[i] = 1.0
                act[i] = a_p[k]
                ref[i] = -gain * (value[i] - bound) * inv
        else:
            sigma = value[row]
            if kind == 1:
                t = (sigma - bound) / band
                r_ = gain * max(0.0, bound + band - sigma)
            else:
                t = (bound - sigma) / band
                r_ = -gain * max(0.0, sigma - (bound - band))
            if t <= 0.0:
                a_int = 1.0
            elif t >= 1.0:
                a_int = 0.0
            else:
                a_int = 0.5 * (1.0 + math.cos(math.pi * t))
            alpha[row] = a_int
            act[row] = a_p[k] * a_int
            ref[row] = r_ * inv
        row += m


@njit(cache=True)
def _saturate_nb(delta, smin, smax, floor):  # pragma: no cover
    """tpik iCAT::Saturate in place (recursion.saturate); returns the factor. ``floor`` (n,)
    is the part of the budget always left to a level."""
    f = 1.0
    for i in range(delta.shape[0]):
        d = delta[i]
        if d != 0.0:
            hi = max(smax[i], floor[i])
            lo = min(smin[i], -floor[i])
            if d > hi:
                f = min(f, abs(hi / d))
            elif d < lo:
                f = min(f, abs(lo / d))
    for i in range(delta.shape[0]):
        delta[i] *= f
        smax[i] = max(smax[i] - delta[i], 0.0)
        smin[i] = min(smin[i] - delta[i], 0.0)
    return f


@njit(cache=True)
def _chol_nb(a, shift, low):  # pragma: no cover
    """Lower Cholesky factor of ``a - shift I`` into ``low``; False if not positive definite."""
    d = a.shape[0]
    for j in range(d):
        acc = a[j, j] - shift
        for r in range(j):
            acc -= low[j, r] * low[j, r]
        if not acc > 0.0:
            return False
        piv = math.sqrt(acc)
        low[j, j] = piv
        for i in range(j + 1, d):
            acc = a[i, j]
            for r in range(j):
                acc -= low[i, r] * low[j, r]
            low[i, j] = acc / piv
        for i in range(j):
            low[i, j] = 0.0
    return True


@njit(cache=True)
def _chol_solve_nb(low, b, out):  # pragma: no cover
    """Solve ``L L^T out = b`` for the (d, k) right-hand sides ``b``."""
    d = low.shape[0]
    tmp = np.empty(d)
    for col in range(b.shape[1]):
        for i in range(d):
            acc = b[i, col]
            for r in range(i):
                acc -= low[i, r] * tmp[r]
            tmp[i] = acc / low[i, i]
        for i in range(d - 1, -1, -1):
            acc = tmp[i]
            for r in range(i + 1, d):
                acc -= low[r, i] * out[r, col]
            out[i, col] = acc / low[i, i]


@njit(cache=True)
def _extend_basis_nb(ob, d, x):  # pragma: no cover
    """Append to the orthonormal columns ``ob[:, :d]`` the directions of the rows of ``x``
    not yet spanned (Gram-Schmidt, twice); returns the new count."""
    n = ob.shape[0]
    v = np.empty(n)
    for i in range(x.shape[0]):
        if d >= n:
            break
        nrm0 = 0.0
        for c in range(n):
            v[c] = x[i, c]
            nrm0 += v[c] * v[c]
        nrm0 = math.sqrt(nrm0)
        if nrm0 == 0.0:
            continue
        for _ in range(2):
            for j in range(d):
                acc = 0.0
                for c in range(n):
                    acc += ob[c, j] * v[c]
                for c in range(n):
                    v[c] -= acc * ob[c, j]
        nrm = 0.0
        for c in range(n):
            nrm += v[c] * v[c]
        nrm = math.sqrt(nrm)
        if nrm > BASIS_TOL * nrm0:
            for c in range(n):
                ob[c, d] = v[c] / nrm
            d += 1
    return d


@njit(cache=True)
def _level_nb(
    jl, al, rl, q, rho, q_is_eye, q_proj, ob, d0, eta, th, lam, form, sat, smin, smax, floor, diag
):  # pragma: no cover
    """One level of the recursion in place (rho, q; the basis ``ob`` of the rows so far).

    ``q_proj``: Q_{k-1} is an orthogonal projector (to rounding), so that
    ``W_k = X_k X_k^{#,A,I}`` without the eta term (module docstring). Returns
    ``(code, d)``: code 0 on a non-finite value, 1 when Q_k is again an orthogonal projector
    (every active row fully active and no eigenvalue of the level damped), 2 otherwise; d the
    new size of the basis.
    """
    m, n = jl.shape
    idx = np.empty(m, dtype=np.int64)
    na = 0
    for i in range(m):
        if al[i] > 0.0:
            idx[na] = i
            na += 1
    if na == 0:
        return (1 if q_proj else 2), d0
    x = np.empty((na, n))  # X = J Q on the active rows
    a = np.empty(na)
    for ii in range(na):
        i = idx[ii]
        a[ii] = al[i]
        if q_is_eye:
            for c in range(n):
                x[ii, c] = jl[i, c]
        else:
            for c in range(n):
                acc = 0.0
                for j in range(n):
                    acc += jl[i, j] * q[j, c]
                x[ii, c] = acc
    if not _all_finite(x):
        return 0, d0
    sa = np.sqrt(a)
    g = np.empty((na, na))  # B B^T, B = A^{1/2} X
    for i in range(na):
        for j in range(i + 1):
            acc = 0.0
            for c in range(n):
                acc += x[i, c] * x[j, c]
            g[i, j] = sa[i] * sa[j] * acc
            g[j, i] = g[i, j]
    f = np.empty((na, na))
    dev = _sym_gain_nb(g, th, lam, form, f)
    if dev < 0.0:
        return 0, d0
    proj_next = q_proj and dev <= PROJ_TOL
    for i in range(na):
        if a[i] != 1.0:
            proj_next = False
    xp = np.empty((n, na))  # X^{#,A,I} = B^T g(B B^T) A^{3/2}
    for c in range(n):
        for j in range(na):
            acc = 0.0
            for i in range(na):
                acc += sa[i] * x[i, c] * f[i, j]
            xp[c, j] = acc * a[j] * sa[j]
    d = _extend_basis_nb(ob, d0, x)  # range(M) lies in the span of the rows so far
    w = np.empty((na, na))
    if q_proj:  # W = X X^{#,A,I}
        for i in range(na):
            for j in range(na):
                acc = 0.0
                for c in range(n):
                    acc += x[i, c] * xp[c, j]
                w[i, j] = acc
    else:  # W = X RegPinv(M) X^T A A, M = X^T A X + eta R^T R = O T O^T, R = I - Q
        xo = np.empty((na, d))  # X O
        for i in range(na):
            for j in range(d):
                acc = 0.0
                for c in range(n):
                    acc += x[i, c] * ob[c, j]
                xo[i, j] = acc
        ro = np.empty((n, d))  # R O = O - Q O
        for r in range(n):
            for j in range(d):
                acc = ob[r, j]
                for c in range(n):
                    acc -= q[r, c] * ob[c, j]
                ro[r, j] = acc
        t = np.empty((d, d))
        for i in range(d):
            for j in range(i + 1):
                acc = 0.0
                for k in range(na):
                    acc += xo[k, i] * a[k] * xo[k, j]
                acc2 = 0.0
                for k in range(n):
                    acc2 += ro[k, i] * ro[k, j]
                t[i, j] = acc + eta * acc2
                t[j, i] = t[i, j]
        if not _all_finite(t):
            return 0, d
        rhs = np.empty((d, na))  # (X O)^T A A
        for i in range(d):
            for j in range(na):
                rhs[i, j] = xo[j, i] * a[j] * a[j]
        z = np.empty((d, na))
        low = np.empty((d, d))
        shift = th if lam > 0.0 else EPS
        if _chol_nb(t, shift, low) and _chol_nb(t, 0.0, low):
            _chol_solve_nb(low, rhs, z)  # no eigenvalue of T damped: RegPinv(T) = T^-1
        else:
            kk = np.empty((d, d))
            _sym_gain_nb(t, th, lam, form, kk)
            for i in range(d):
                for j in range(na):
                    acc = 0.0
                    for k in range(d):
                        acc += kk[i, k] * rhs[k, j]
                    z[i, j] = acc
        for i in range(na):
            for j in range(na):
                acc = 0.0
                for k in range(d):
                    acc += xo[i, k] * z[k, j]
                w[i, j] = acc
    e = np.empty(na)  # xdot - J rho
    for ii in range(na):
        i = idx[ii]
        acc = rl[i]
        for c in range(n):
            acc -= jl[i, c] * rho[c]
        e[ii] = acc
    u = np.empty(na)
    for i in range(na):
        acc = 0.0
        for j in range(na):
            acc += w[i, j] * e[j]
        u[i] = acc
    zz = np.empty(n)
    for c in range(n):
        acc = 0.0
        for j in range(na):
            acc += xp[c, j] * u[j]
        zz[c] = acc
    delta = np.empty(n)
    qxp = np.empty((n, na))
    for r in range(n):
        if q_is_eye:
            delta[r] = zz[r]
            for j in range(na):
                qxp[r, j] = xp[r, j]
        else:
            acc = 0.0
            for c in range(n):
                acc += q[r, c] * zz[c]
            delta[r] = acc
            for j in range(na):
                acc = 0.0
                for c in range(n):
                    acc += q[r, c] * xp[c, j]
                qxp[r, j] = acc
    if not _all_finite(delta):
        return 0, d
    if sat:
        fac = _saturate_nb(delta, smin, smax, floor)
        diag[0] = min(diag[0], fac)
        if fac < 1.0:
            diag[1] += 1.0
    for r in range(n):
        rho[r] += delta[r]
    for r in range(n):  # Q_k = Q_{k-1} - (Q_{k-1} X^#) X
        for c in range(n):
            acc = 0.0
            for j in range(na):
                acc += qxp[r, j] * x[j, c]
            q[r, c] -= acc
    if not _all_finite(q):
        return 0, d
    return (1 if proj_next else 2), d


@njit(cache=True)
def _final_nb(q, rho, q_proj, eta, sat, smin, smax, floor, diag):  # pragma: no cover
    """The paper's last level J = I, A = I, xdot = 0 (unregularized), in place on rho.

    ``Q X^{#,I,I} = Q Q^+`` is the orthogonal projector onto range(Q) and W = Q K Q^T with
    ``K = (Q^T Q + eta R^T R)^+`` lies in that range, so the step is ``-Q K Q^T rho``; K by a
    Cholesky solve (the matrix is positive definite for eta > 0); when Q is an orthogonal
    projector K = Q + (I - Q) / eta and the step is ``-Q rho``.
    """
    n = q.shape[0]
    delta = np.empty(n)
    if q_proj:
        for r in range(n):
            acc = 0.0
            for c in range(n):
                acc -= q[r, c] * rho[c]
            delta[r] = acc
    else:
        qtr = np.empty((n, 1))
        for c in range(n):
            acc = 0.0
            for r in range(n):
                acc += q[r, c] * rho[r]
            qtr[c, 0] = acc
        m1 = np.empty((n, n))
        for i in range(n):
            for j in range(i + 1):
                acc = 0.0
                for k in range(n):
                    rki = (1.0 if k == i else 0.0) - q[k, i]
                    rkj = (1.0 if k == j else 0.0) - q[k, j]
                    acc += q[k, i] * q[k, j] + eta * rki * rkj
                m1[i, j] = acc
                m1[j, i] = acc
        if not _all_finite(m1):
            return False
        z = np.empty((n, 1))
        low = np.empty((n, n))
        if eta >= 1e-6 and _chol_nb(m1, 0.0, low):
            _chol_solve_nb(low, qtr, z)
        else:
            kk = np.empty((n, n))
            _sym_gain_nb(m1, 1.0, 0.0, np.int64(0), kk)
            for i in range(n):
                acc = 0.0
                for k in range(n):
                    acc += kk[i, k] * qtr[k, 0]
                z[i, 0] = acc
        for r in range(n):
            acc = 0.0
            for c in range(n):
                acc -= q[r, c] * z[c, 0]
            delta[r] = acc
    if not _all_finite(delta):
        return False
    if sat:
        fac = _saturate_nb(delta, smin, smax, floor)
        diag[0] = min(diag[0], fac)
        if fac < 1.0:
            diag[1] += 1.0
    for c in range(n):
        rho[c] += delta[c]
    return True


@njit(cache=True)
def recursion_nb(
    js,
    act,
    ref,
    level_rows,
    top_jac,
    top_ref,
    eta,
    th,
    lam,
    form,
    final,
    sat,
    budget,
    budget_floor,
    y,
    diag,
):  # pragma: no cover
    """The whole recursion on scaled rows: optional top level (tpik pass 2), the levels
    (``level_rows[k]`` rows each), the final level. Writes y; ``diag`` = [smallest
    saturation factor, number of saturated levels]. Returns a status code."""
    n = js.shape[1]
    q = np.eye(n)
    ob = np.zeros((n, n))
    d = np.int64(0)
    for c in range(n):
        y[c] = 0.0
    smax = budget.copy()
    smin = -budget
    floor = budget * budget_floor
    diag[0] = 1.0
    diag[1] = 0.0
    q_is_eye: bool | np.bool_ = np.bool_(True)  # not a literal: one compile of _level_nb
    q_proj: bool | np.bool_ = np.bool_(True)
    lev = 0
    if top_jac.shape[0] > 0:
        ones = np.ones(top_jac.shape[0])
        code, d = _level_nb(
            top_jac,
            ones,
            top_ref,
            q,
            y,
            np.bool_(True),
            np.bool_(True),
            ob,
            d,
            eta,
            th,
            lam,
            form,
            sat,
            smin,
            smax,
            floor,
            diag,
        )
        if code == 0:
            return 1
        q_is_eye = False
        q_proj = code == 1
        lev = 1
    r0 = 0
    for k in range(level_rows.shape[0]):
        m = level_rows[k]
        al = act[r0 : r0 + m]
        any_active = False
        for i in range(m):
            if al[i] > 0.0:
                any_active = True
                break
        if any_active:
            code, d = _level_nb(
                js[r0 : r0 + m],
                al,
                ref[r0 : r0 + m],
                q,
                y,
                q_is_eye,
                q_proj,
                ob,
                d,
                eta,
                th,
                lam,
                form,
                sat,
                smin,
                smax,
                floor,
                diag,
            )
            if code == 0:
                return lev + k + 1
            q_is_eye = False
            q_proj = code == 1
        r0 += m
    if final and not q_is_eye:
        if not _final_nb(q, y, q_proj, eta, sat, smin, smax, floor, diag):
            return FINAL_FAIL
    if not _all_finite(y):
        return FINAL_FAIL
    if sat and budget_floor > 0.0:  # the floor may overdraw: y scaled back into the budget
        f = 1.0
        for c in range(n):
            if abs(y[c]) > budget[c]:
                f = min(f, budget[c] / abs(y[c]))
        if f < 1.0:
            for c in range(n):
                y[c] *= f
            diag[0] = min(diag[0], f)
            diag[1] += 1.0
    return 0


@njit(cache=True)
def level_rows_nb(params, level_objectives):  # pragma: no cover
    """(L,) number of rows of each level."""
    out = np.empty(level_objectives.shape[0], dtype=np.int64)
    obj = 0
    for k in range(level_objectives.shape[0]):
        m = 0
        for j in range(obj, obj + level_objectives[k]):
            m += int(params[j, 4])
        out[k] = m
        obj += level_objectives[k]
    return out


@njit(cache=True)
def icat_kernel(
    jac,
    value,
    params,
    level_objectives,
    a_p,
    top_jac,
    top_ref,
    scale_code,
    floor,
    eta,
    th,
    lam,
    form,
    final,
    sat,
    budget,
    budget_floor,
    y,
    alpha,
    diag,
):  # pragma: no cover
    """Row terms then the recursion, in one call. ``alpha`` receives A_int of every row."""
    if not (_all_finite(jac) and _all_finite(value) and _all_finite(top_ref) and _all_finite(a_p)):
        return -1
    r = jac.shape[0]
    js = np.empty_like(jac)
    act = np.empty(r)
    ref = np.empty(r)
    row_terms_nb(jac, value, params, a_p, scale_code, floor, js, act, ref, alpha)
    if not (_all_finite(js) and _all_finite(ref)):
        return -1
    rows = level_rows_nb(params, level_objectives)
    return recursion_nb(
        js,
        act,
        ref,
        rows,
        top_jac,
        top_ref,
        eta,
        th,
        lam,
        form,
        final,
        sat,
        budget,
        budget_floor,
        y,
        diag,
    )
