"""Compiled kernels of ``set_based`` and ``sns``: the whole mode search in one call per tick.

A line-by-line twin of :mod:`methods.set_based._reference` (tested to agree to 1e-10); the
equations are documented in :mod:`methods.set_based` and :mod:`methods.sns`. Every numba
function of both methods lives in this one file so that numba's on-disk cache is invalidated
whenever any of them changes.

Inputs are the arrays of :func:`methods.activation.arrays.flatten_levels`; ``codes`` and ``reals``
pack the parameters (see ``SetTaskMethod.__init__``):

* codes: inner solver (0 srmtp, 1 exact, 2 sns), selection (0 max_norm, 1 min_norm,
  2 fewest_frozen), frozen reference (0 hold, 1 bound), frozen position (0 top,
  1 own_level), bell shape, row scaling (0 spectral, 1 frobenius, 2 none), max_modes;
* reals: near_margin, inward_tolerance, dls_damping, rank_tolerance, singular_threshold,
  singular_damping, scale_floor.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MAX_NEAR_BITS = 62
SNS_TOL = 1e-9
HUGE = 1e150
TIE = 1e-9  # a mode replaces the best so far only when better by this relative margin


@njit(cache=True)
def _all_finite(x) -> bool:  # pragma: no cover
    for v in x.ravel():
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True)
def _pbar(s, eta, beta, shape):  # pragma: no cover
    if s >= eta:
        return 0.0
    x = s / eta
    if shape == 0:
        return beta * 0.5 * (1.0 + math.cos(math.pi * x))
    return beta * (1.0 - x * x) ** 2


@njit(cache=True)
def _chol(a, m, lo_out):  # pragma: no cover
    """Lower Cholesky factor of ``a[:m, :m]`` into ``lo_out``; False if not positive definite."""
    for j in range(m):
        d = a[j, j]
        for r in range(j):
            d -= lo_out[j, r] * lo_out[j, r]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        lo_out[j, j] = d
        for i in range(j + 1, m):
            acc = a[i, j]
            for r in range(j):
                acc -= lo_out[i, r] * lo_out[j, r]
            lo_out[i, j] = acc / d
    return True


@njit(cache=True)
def _chol_solve(lo_f, m, b):  # pragma: no cover
    """Solve ``(L L^T) z = b`` in place (b: (m,))."""
    for i in range(m):
        acc = b[i]
        for r in range(i):
            acc -= lo_f[i, r] * b[r]
        b[i] = acc / lo_f[i, i]
    for i in range(m - 1, -1, -1):
        acc = b[i]
        for r in range(i + 1, m):
            acc -= lo_f[r, i] * b[r]
        b[i] = acc / lo_f[i, i]


@njit(cache=True)
def _eigh(a_in):  # pragma: no cover
    """Eigenvalues and eigenvectors of the small symmetric ``a_in`` by cyclic Jacobi
    rotations (Golub and Van Loan, Alg. 8.4.3; unsorted). Cheaper than a LAPACK call for the
    m <= 14 Gram matrices here."""
    m = a_in.shape[0]
    a = a_in.copy()
    v = np.eye(m)
    for _ in range(60):
        off = 0.0
        tot = 0.0
        for p in range(m):
            tot += a[p, p] * a[p, p]
            for q in range(p + 1, m):
                off += a[p, q] * a[p, q]
        if off <= 1e-32 * (tot + off):
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                tau = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(tau) + math.sqrt(1.0 + tau * tau))
                if tau < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(1.0 + t * t)
                sn = t * c
                for k in range(m):
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - sn * akq
                    a[k, q] = sn * akp + c * akq
                for k in range(m):
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - sn * aqk
                    a[q, k] = sn * apk + c * aqk
                for k in range(m):
                    vkp = v[k, p]
                    vkq = v[k, q]
                    v[k, p] = c * vkp - sn * vkq
                    v[k, q] = sn * vkp + c * vkq
    w = np.empty(m)
    for p in range(m):
        w[p] = a[p, p]
    return w, v


@njit(cache=True)
def _spectral_norm(jac, row, m):  # pragma: no cover
    """Largest singular value of ``jac[row:row+m]`` (from its Gram matrix)."""
    n = jac.shape[1]
    g = np.empty((m, m))
    for i in range(m):
        for k in range(i + 1):
            acc = 0.0
            for c in range(n):
                acc += jac[row + i, c] * jac[row + k, c]
            g[i, k] = acc
            g[k, i] = acc
    w, _ = _eigh(g)
    return math.sqrt(max(w.max(), 0.0))


@njit(cache=True)
def _input_ok(jac, value) -> bool:  # pragma: no cover
    """True when every entry of ``jac`` and ``value`` is finite and at most ``HUGE`` in
    magnitude (the input check of both kernels)."""
    if not (_all_finite(jac) and _all_finite(value)):
        return False
    for v in jac.ravel():
        if abs(v) > HUGE:
            return False
    for v in value:
        if abs(v) > HUGE:
            return False
    return True


@njit(cache=True)
def _row_scale(jac, row, m, scale_code, floor):  # pragma: no cover
    """The row scaling of the objective on rows ``row .. row + m - 1`` (its rows are divided
    by it): 1 (``scale_code`` 2, none), else max(norm, ``floor``) with the Frobenius norm
    (code 1, or a single row) or the spectral norm (code 0)."""
    c = 1.0
    if scale_code != 2:
        if scale_code == 1 or m == 1:
            n = jac.shape[1]
            acc = 0.0
            for i in range(row, row + m):
                for j in range(n):
                    acc += jac[i, j] * jac[i, j]
            norm = math.sqrt(acc)
        else:
            norm = _spectral_norm(jac, row, m)
        c = max(norm, floor)
    return c


@njit(cache=True)
def _pinv(x, mode, thr, beta, shape, rtol, xp):  # pragma: no cover
    """Pseudo-inverse ``xp`` (n, m) of ``x`` (m, n) from its Gram matrix ``G = x x^T``.

    mode 0: exact, singular values below ``thr`` treated as zero; mode 1: bell-damped,
    ``s / (s^2 + p_bar(s))`` with support ``thr`` and ``p_bar(0) = beta``. When every
    singular value is at least ``max(thr, rtol)`` (a Cholesky test) both are ``x^T G^-1``,
    solved by Cholesky; otherwise from ``eigh(G)``. Returns the number of singular values
    above ``rtol`` (the rank).
    """
    m, n = x.shape
    g = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for c in range(n):
                acc += x[i, c] * x[j, c]
            g[i, j] = acc
            g[j, i] = acc
    lo_f = np.zeros((m, m))
    t2 = max(thr, rtol) ** 2
    for i in range(m):
        g[i, i] -= t2
    fast = _chol(g, m, lo_f)
    for i in range(m):
        g[i, i] += t2
    if fast and _chol(g, m, lo_f):
        col = np.empty(m)
        for c in range(n):
            for i in range(m):
                col[i] = x[i, c]
            _chol_solve(lo_f, m, col)
            for i in range(m):
                xp[c, i] = col[i]
        return m
    w, u = _eigh(g)
    inv = np.zeros(m)
    rank = 0
    for i in range(m):
        s = math.sqrt(max(w[i], 0.0))
        if s > rtol:
            rank += 1
        if mode == 0:
            if w[i] > thr * thr:
                inv[i] = 1.0 / w[i]
        else:
            d = s * s + _pbar(s, thr, beta, shape)
            if d > 0.0:
                inv[i] = 1.0 / d
    # xp = x^T U diag(inv) U^T
    ut = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for r in range(m):
                acc += u[i, r] * inv[r] * u[j, r]
            ut[i, j] = acc
    for c in range(n):
        for j in range(m):
            acc = 0.0
            for i in range(m):
                acc += x[i, c] * ut[i, j]
            xp[c, j] = acc
    return rank


@njit(cache=True)
def _matmul(a, b, out):  # pragma: no cover
    """out = a @ b for small dense matrices (loops; no BLAS call overhead)."""
    p, q = a.shape
    r = b.shape[1]
    for i in range(p):
        for j in range(r):
            acc = 0.0
            for k in range(q):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc


@njit(cache=True)
def _copy1(dst, src):  # pragma: no cover
    """dst[:] = src for 1-D arrays by a loop: numba compiles a slice assignment's f-string
    shape error in every process (about 7 s; docs/decisions.md, "Cold compile time")."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@njit(cache=True)
def _copy2(dst, src):  # pragma: no cover
    """dst[:, :] = src for 2-D arrays by a loop (see :func:`_copy1`)."""
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@njit(cache=True)
def _matvec(a, v, out):  # pragma: no cover
    p, q = a.shape
    for i in range(p):
        acc = 0.0
        for k in range(q):
            acc += a[i, k] * v[k]
        out[i] = acc


@njit(cache=True)
def _sub_projection(null, xp, x):  # pragma: no cover
    """null -= xp @ x in place (xp (n, m), x (m, n))."""
    n, m = xp.shape
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(m):
                acc += xp[i, k] * x[k, j]
            null[i, j] -= acc


@njit(cache=True)
def _prepare_rows(
    jac,
    value,
    params,
    level_objectives,
    scale_code,
    floor,
    near_margin,
    ref_code,
    js,
    rate,
    kind,
    level,
    near,
    jl_col,
    jq,
):  # pragma: no cover
    """Scaled rows, rates, kinds, levels and near flags (``build_rows`` of the reference).

    Objectives with ``jl_col[obj] = c >= 0`` whose row is the unit row of column c are joint
    limits for the SNS bounds: their row gets kind -1 (never in a hierarchy) and
    ``jq[:, c]`` = (q, q_min, q_max) is filled in (``jq`` preset to (nan, -inf, inf)).
    """
    n = jac.shape[1]
    row = np.int64(0)
    obj = 0
    for lev in range(level_objectives.shape[0]):
        for _ in range(level_objectives[lev]):
            kd = int(params[obj, 0])
            bound = params[obj, 1]
            band = params[obj, 2]
            gain = params[obj, 3]
            m = int(params[obj, 4])
            col = jl_col[obj]
            if col >= 0 and kd != 0 and m == 1 and jac[row, col] == 1.0:
                unit = True
                for j in range(n):
                    if j != col and jac[row, j] != 0.0:
                        unit = False
                        break
                if unit:
                    jq[0, col] = value[row]
                    jq[kd, col] = bound
                    for j in range(n):
                        js[row, j] = 0.0
                    rate[row] = 0.0
                    kind[row] = -1
                    level[row] = lev
                    near[row] = False
                    row += 1
                    obj += 1
                    continue
            c = _row_scale(jac, row, m, scale_code, floor)
            for i in range(row, row + m):
                for j in range(n):
                    js[i, j] = jac[i, j] / c
                level[i] = lev
            if kd == 0:
                for i in range(row, row + m):
                    rate[i] = -gain * (value[i] - bound) / c
                    kind[i] = 0
                    near[i] = False
            else:
                sigma = value[row]
                if kd == 1:
                    t = (sigma - bound) / band
                else:
                    t = (bound - sigma) / band
                if ref_code == 1:
                    fr = -gain * (sigma - bound)
                elif kd == 1:
                    fr = gain * max(0.0, bound - sigma)
                else:
                    fr = -gain * max(0.0, sigma - bound)
                rate[row] = fr / c
                kind[row] = kd
                near[row] = t < near_margin
            row += m
            obj += 1


@njit(cache=True)
def _rate_bounds(q, qmin, qmax, bparams):  # pragma: no cover
    """(N1) of :mod:`methods.sns` for one joint (``compute_rate_bounds`` there)."""
    vel = bparams[0]
    acc = bparams[1]
    horizon = bparams[2]
    pos_lo = (qmin - q) / horizon if math.isfinite(qmin) else -np.inf
    pos_hi = (qmax - q) / horizon if math.isfinite(qmax) else np.inf
    pos_lo = min(max(pos_lo, -vel), vel)
    pos_hi = min(max(pos_hi, -vel), vel)
    lo = max(pos_lo, -math.sqrt(2.0 * acc * max(q - qmin, 0.0)))
    hi = min(pos_hi, math.sqrt(2.0 * acc * max(qmax - q, 0.0)))
    return min(lo, hi), hi


@njit(cache=True)
def _mode_levels(
    kind, level, frozen, n_levels, position, order, starts, hlevel
):  # pragma: no cover
    """Hierarchy of one mode (``mode_levels`` of the reference): rows in ``order``, level h
    spanning ``order[starts[h]:starts[h+1]]``, ``hlevel[h]`` its Stack level. Returns the
    number of hierarchy levels."""
    r_total = kind.shape[0]
    pos = 0
    nh = np.int64(0)
    if position == 0:
        for stage in range(2):
            for li in range(n_levels):
                start = pos
                for r in range(r_total):
                    if level[r] != li:
                        continue
                    if (stage == 0 and frozen[r]) or (stage == 1 and kind[r] == 0):
                        order[pos] = r
                        pos += 1
                if pos > start:
                    starts[nh] = start
                    hlevel[nh] = li
                    nh += 1
    else:
        for li in range(n_levels):
            start = pos
            for r in range(r_total):
                if level[r] == li and (kind[r] == 0 or frozen[r]):
                    order[pos] = r
                    pos += 1
            if pos > start:
                starts[nh] = start
                hlevel[nh] = li
                nh += 1
    starts[nh] = pos
    return nh


@njit(cache=True)
def _srmtp(jh, rh, starts, nh, dls, rtol, y):  # pragma: no cover
    """(S1): y = sum_i N_{i-1} J_i^dls xdot_i, ``N_i = I - B_i^T B_i`` with ``B_i`` an
    orthonormal basis of the rows of levels 1..i (Gram-Schmidt, twice, rows whose remainder
    is below ``rtol`` skipped). ``jh``/``rh`` hold the mode's rows in hierarchy order, level
    h spanning ``starts[h]:starts[h+1]``."""
    n = jh.shape[1]
    basis = np.empty((n, n))
    nb = 0
    for c in range(n):
        y[c] = 0.0
    w = np.empty(n)
    v = np.empty(n)
    for h in range(nh):
        r0 = starts[h]
        m = starts[h + 1] - r0
        g = np.empty((m, m))
        for i in range(m):
            for k in range(i + 1):
                acc = 0.0
                for c in range(n):
                    acc += jh[r0 + i, c] * jh[r0 + k, c]
                g[i, k] = acc
                g[k, i] = acc
            g[i, i] += dls
        lo_f = np.zeros((m, m))
        if not _chol(g, m, lo_f):
            return False
        z = rh[r0 : r0 + m].copy()
        _chol_solve(lo_f, m, z)
        for c in range(n):
            acc = 0.0
            for i in range(m):
                acc += jh[r0 + i, c] * z[i]
            w[c] = acc
        for k in range(nb):  # y += N_{i-1} w = w - B^T (B w)
            acc = 0.0
            for c in range(n):
                acc += basis[k, c] * w[c]
            for c in range(n):
                w[c] -= acc * basis[k, c]
        for c in range(n):
            y[c] += w[c]
        if h == nh - 1:
            break
        for i in range(m):  # extend the basis with the level's rows
            for c in range(n):
                v[c] = jh[r0 + i, c]
            for _ in range(2):
                for k in range(nb):
                    acc = 0.0
                    for c in range(n):
                        acc += basis[k, c] * v[c]
                    for c in range(n):
                        v[c] -= acc * basis[k, c]
            nv = 0.0
            for c in range(n):
                nv += v[c] * v[c]
            nv = math.sqrt(nv)
            if nv > rtol and nb < n:
                for c in range(n):
                    basis[nb, c] = v[c] / nv
                nb += 1
    return _all_finite(y)


@njit(cache=True)
def _exact(jh, rh, starts, nh, eta, beta, shape, y):  # pragma: no cover
    """(S2): y_i = y_{i-1} + X^# (xdot - J y_{i-1}), N_i = N_{i-1} - X^# X."""
    n = jh.shape[1]
    null = np.eye(n)
    for c in range(n):
        y[c] = 0.0
    for h in range(nh):
        j = jh[starts[h] : starts[h + 1]]
        r = rh[starts[h] : starts[h + 1]]
        m = j.shape[0]
        x = np.empty((m, n))
        _matmul(j, null, x)
        xp = np.empty((n, m))
        _pinv(x, np.int64(1), eta, beta, shape, 0.0, xp)
        e = np.empty(m)
        for i in range(m):
            acc = r[i]
            for c in range(n):
                acc -= j[i, c] * y[c]
            e[i] = acc
        for c in range(n):
            acc = 0.0
            for i in range(m):
                acc += xp[c, i] * e[i]
            y[c] += acc
        if h < nh - 1:
            _sub_projection(null, xp, x)
    return _all_finite(y)


@njit(cache=True)
def _scale_interval(a, b, lo, hi, free):  # pragma: no cover
    """Largest task scale in [0, 1] keeping the free joints in bounds; (s, joint)."""
    eps = 1e-12
    smin = -np.inf
    smax = np.inf
    jc = -1
    for i in range(a.shape[0]):
        if not free[i]:
            continue
        if abs(a[i]) < eps:
            if b[i] < lo[i] - eps or b[i] > hi[i] + eps:
                if smax > -np.inf:
                    smax = -np.inf
                    jc = i
            continue
        s1 = (lo[i] - b[i]) / a[i]
        s2 = (hi[i] - b[i]) / a[i]
        s_lo = min(s1, s2)
        s_hi = max(s1, s2)
        smin = max(smin, s_lo)
        if s_hi < smax:
            smax = s_hi
            jc = i
    if smin > smax or smax < 0.0 or smin > 1.0:
        return -1.0, jc
    return min(smax, 1.0), jc


@njit(cache=True)
def _sns(jh, rh, starts, nh, eta, beta, shape, rtol, lo, hi, y, hscale, counts):  # pragma: no cover
    """Multi-task SNS ((N0)-(N6) of :mod:`methods.sns`); counts = [iterations, at bound,
    dropped, clipped, presaturated]."""
    n = jh.shape[1]
    tol = SNS_TOL
    bounded = np.empty(n, dtype=np.bool_)
    for c in range(n):
        bounded[c] = math.isfinite(lo[c]) or math.isfinite(hi[c])
    null = np.eye(n)
    npre = 0
    for c in range(n):
        y[c] = 0.0
        if bounded[c] and (lo[c] > 0.0 or hi[c] < 0.0):
            y[c] = min(max(0.0, lo[c]), hi[c])
            null[c, c] = 0.0
            npre += 1
    iterations = 0
    dropped = 0
    qdot = np.empty(n)
    a = np.empty(n)
    b = np.empty(n)
    free = np.empty(n, dtype=np.bool_)
    sat = np.empty(n, dtype=np.bool_)
    qn = np.empty(n)
    qt = np.empty(n)
    best_qt = np.empty(n)
    pbar = np.empty((n, n))
    for h in range(nh):
        j = jh[starts[h] : starts[h + 1]]
        xd = rh[starts[h] : starts[h + 1]]
        m = j.shape[0]
        for c in range(n):
            sat[c] = False
            qn[c] = 0.0
            qt[c] = y[c]
        x0 = np.empty((m, n))
        _matmul(j, null, x0)
        xp0 = np.empty((n, m))
        _pinv(x0, np.int64(1), eta, beta, shape, rtol, xp0)
        xp = xp0.copy()
        have_best = False
        best_s = -1.0
        best_xp = xp0.copy()
        done = False
        e = np.empty(m)
        while True:
            iterations += 1
            for i in range(m):
                acc = xd[i]
                for c in range(n):
                    acc -= j[i, c] * qt[c]
                e[i] = acc
            ok = True
            for c in range(n):
                acc = 0.0
                acc_a = 0.0
                for i in range(m):
                    acc += xp[c, i] * e[i]
                    acc_a += xp[c, i] * xd[i]
                qdot[c] = qt[c] + acc
                a[c] = acc_a
                b[c] = qdot[c] - acc_a
                if qdot[c] < lo[c] - tol or qdot[c] > hi[c] + tol:
                    ok = False
            if ok:
                done = True
                break
            for c in range(n):
                free[c] = bounded[c] and not sat[c]
            sc, jc = _scale_interval(a, b, lo, hi, free)
            if sc > best_s:
                best_s = sc
                have_best = True
                _copy1(best_qt, qt)
                _copy2(best_xp, xp)
            if jc < 0:
                break
            sat[jc] = True
            if qdot[jc] > hi[jc]:
                qn[jc] = hi[jc] - y[jc]
            else:
                qn[jc] = lo[jc] - y[jc]
            ns = 0
            for c in range(n):
                if sat[c]:
                    ns += 1
            sp = np.empty((ns, n))
            qs = np.empty(ns)
            k = 0
            for c in range(n):
                if sat[c]:
                    for cc in range(n):
                        sp[k, cc] = null[c, cc]
                    qs[k] = qn[c]
                    k += 1
            spp = np.empty((n, ns))
            if _pinv(sp, np.int64(0), rtol, 0.0, np.int64(0), rtol, spp) < ns:
                break  # saturated joints not independently reachable: keep the best
            # qt = y + N (S N)^+ qn_sat ; pbar = N - N (S N)^+ (S N)
            t1 = np.empty(n)
            _matvec(spp, qs, t1)
            for c in range(n):
                acc = 0.0
                for cc in range(n):
                    acc += null[c, cc] * t1[cc]
                qt[c] = y[c] + acc
            t2 = np.empty((n, n))
            _matmul(spp, sp, t2)
            _matmul(null, t2, pbar)
            for c in range(n):
                for cc in range(n):
                    pbar[c, cc] = null[c, cc] - pbar[c, cc]
            x = np.empty((m, n))
            _matmul(j, pbar, x)
            xq = np.empty((n, m))
            rank = _pinv(x, np.int64(1), eta, beta, shape, rtol, xq)
            _matmul(pbar, xq, xp)  # (N2) in range(Pbar): S Pbar = 0 keeps saturated joints
            if rank < m:
                break  # (N5) no more degrees of freedom: scale the best solution
        if done:
            for c in range(n):
                y[c] = qdot[c]
            hscale[h] = 1.0
        elif have_best and best_s > 0.0:
            for i in range(m):
                acc = best_s * xd[i]
                for c in range(n):
                    acc -= j[i, c] * best_qt[c]
                e[i] = acc
            for c in range(n):
                acc = 0.0
                for i in range(m):
                    acc += best_xp[c, i] * e[i]
                y[c] = best_qt[c] + acc
            hscale[h] = best_s
        else:
            hscale[h] = 0.0
            dropped += 1
            continue
        if h < nh - 1:
            _sub_projection(null, xp0, x0)
    clipped = 0
    at_bound = 0
    for c in range(n):
        if not bounded[c]:
            continue
        if y[c] < lo[c] - tol or y[c] > hi[c] + tol:
            clipped += 1
            y[c] = min(max(y[c], lo[c]), hi[c])
        if abs(y[c] - lo[c]) <= tol or abs(y[c] - hi[c]) <= tol:
            at_bound += 1
    counts[0] = iterations
    counts[1] = at_bound
    counts[2] = dropped
    counts[3] = clipped
    counts[4] = npre
    return _all_finite(y)


@njit(cache=True)
def set_based_kernel(
    jac,
    value,
    params,
    level_objectives,
    codes,
    reals,
    colscale,
    jl_col,
    bparams,
    lo,
    hi,
    y,
    frozen_out,
    diag,
    scales,
):  # pragma: no cover
    """The mode search (S4)-(S5) with the inner solver of ``codes[0]``.

    ``jl_col`` (n_obj,) marks the joint-limit objectives of the SNS bounds (column, or -1)
    and ``bparams`` = (V, A, T) the limits of (N1); ``lo``/``hi`` (n,) are inputs (bounds
    of columns without joint-limit objectives, +-inf) and are overwritten with the bounds
    of this tick where joint limits were found.
    ``colscale`` (n,) are the column weights ``W^-1/2`` of the weighted minimum norm (1 on
    the arm, ``1/sqrt(vehicle_weight)`` on the vehicle): the search runs on ``J W^-1/2`` and
    the command is ``W^-1/2 u``.

    Outputs: ``y`` (n,), ``frozen_out`` (R,) 1.0 for the frozen rows of the selected mode,
    -1.0 for the joint-limit rows of the bounds, 0.0 otherwise, ``diag``
    (10,) in the order of ``methods.set_based._reference.DIAG_KEYS``, ``scales`` (L,) the
    SNS task scale of each Stack level in the selected hierarchy (1 when unscaled, NaN for
    a level not in it). Returns 0, or -1 on non-finite
    input, 1 on a non-finite intermediate.
    """
    if not _input_ok(jac, value):
        return -1
    inner = codes[0]
    selection = codes[1]
    ref_code = codes[2]
    position = codes[3]
    shape = codes[4]
    scale_code = codes[5]
    max_modes = codes[6]
    near_margin = reals[0]
    tol = reals[1]
    dls = reals[2]
    rtol = reals[3]
    eta = reals[4]
    beta = reals[5]
    floor = reals[6]
    r_total, n = jac.shape
    n_levels = level_objectives.shape[0]
    js = np.empty((r_total, n))
    rate = np.empty(r_total)
    kind = np.empty(r_total, dtype=np.int64)
    level = np.empty(r_total, dtype=np.int64)
    near = np.empty(r_total, dtype=np.bool_)
    jq = np.empty((3, n))
    for c in range(n):
        jq[0, c] = np.nan
        jq[1, c] = -np.inf
        jq[2, c] = np.inf
    _prepare_rows(
        jac,
        value,
        params,
        level_objectives,
        scale_code,
        floor,
        near_margin,
        ref_code,
        js,
        rate,
        kind,
        level,
        near,
        jl_col,
        jq,
    )
    for c in range(n):
        if not math.isnan(jq[0, c]):
            lo[c], hi[c] = _rate_bounds(jq[0, c], jq[1, c], jq[2, c], bparams)
    for r in range(r_total):
        for c in range(n):
            js[r, c] *= colscale[c]
    k = 0
    for r in range(r_total):
        if near[r]:
            k += 1
    near_rows = np.empty(k, dtype=np.int64)
    k = 0
    for r in range(r_total):
        if near[r]:
            near_rows[k] = r
            k += 1
    kb = min(k, MAX_NEAR_BITS)
    total = np.int64(1) << np.int64(kb)
    order = np.empty(r_total, dtype=np.int64)
    jh = np.empty((r_total, n))
    rh = np.empty(r_total)
    starts = np.empty(r_total + 1, dtype=np.int64)
    hlevel = np.empty(r_total, dtype=np.int64)
    frozen = np.zeros(r_total, dtype=np.bool_)
    ym = np.empty(n)
    hscale = np.ones(r_total)
    counts = np.zeros(5, dtype=np.int64)
    have_best = False
    best_key = 0.0
    best_y = np.zeros(n)
    best_frozen = np.zeros(r_total, dtype=np.bool_)
    best_scales = np.ones(n_levels)
    best_counts = np.zeros(5, dtype=np.int64)
    have_fb = False
    fb_viol = 0.0
    fb_y = np.zeros(n)
    fb_frozen = np.zeros(r_total, dtype=np.bool_)
    fb_scales = np.ones(n_levels)
    fb_counts = np.zeros(5, dtype=np.int64)
    tried = 0
    stop = False
    capped = False
    for cnt in range(kb + 1):
        if stop:
            break
        mask = (np.int64(1) << np.int64(cnt)) - np.int64(1)
        while mask < total:
            if tried >= max_modes:
                capped = True
                stop = True
                break
            for r in range(r_total):
                frozen[r] = False
            for b in range(kb):
                if (mask >> np.int64(b)) & np.int64(1):
                    frozen[near_rows[b]] = True
            nh = _mode_levels(kind, level, frozen, n_levels, position, order, starts, hlevel)
            nrow = starts[nh]
            for i in range(nrow):
                r = order[i]
                rh[i] = rate[r]
                for c in range(n):
                    jh[i, c] = js[r, c]
            for h in range(nh):
                hscale[h] = 1.0
            if inner == 0:
                fine = _srmtp(jh, rh, starts, nh, dls, rtol, ym)
            elif inner == 1:
                fine = _exact(jh, rh, starts, nh, eta, beta, shape, ym)
            else:
                fine = _sns(jh, rh, starts, nh, eta, beta, shape, rtol, lo, hi, ym, hscale, counts)
            if not fine:
                return 1
            tried += 1
            viol = 0.0
            for b in range(k):
                rr = near_rows[b]
                acc = 0.0
                for c in range(n):
                    acc += js[rr, c] * ym[c]
                out = -acc if kind[rr] == 1 else acc
                if out > tol and out > viol:
                    viol = out
            lvl_scales = np.full(n_levels, np.nan)
            for h in range(nh):
                li = hlevel[h]
                if math.isnan(lvl_scales[li]) or hscale[h] < lvl_scales[li]:
                    lvl_scales[li] = hscale[h]
            if viol == 0.0:
                norm = 0.0
                for c in range(n):
                    norm += ym[c] * ym[c]
                norm = math.sqrt(norm)
                if selection == 0:
                    key = -norm
                elif selection == 1:
                    key = norm
                else:
                    key = 0.0
                if not have_best or key < best_key - TIE * (abs(best_key) + 1e-300):
                    have_best = True
                    best_key = key
                    _copy1(best_y, ym)
                    _copy1(best_frozen, frozen)
                    _copy1(best_scales, lvl_scales)
                    _copy1(best_counts, counts)
                if selection == 2:
                    stop = True
                    break
            elif not have_fb or viol < fb_viol - TIE * fb_viol:
                have_fb = True
                fb_viol = viol
                _copy1(fb_y, ym)
                _copy1(fb_frozen, frozen)
                _copy1(fb_scales, lvl_scales)
                _copy1(fb_counts, counts)
            if cnt == 0:
                break
            low = mask & -mask
            ripple = mask + low
            mask = (((ripple ^ mask) >> np.int64(2)) // low) | ripple
    if have_best:
        for c in range(y.shape[0]):
            y[c] = best_y[c] * colscale[c]
        for r in range(r_total):
            frozen_out[r] = 1.0 if best_frozen[r] else (-1.0 if kind[r] < 0 else 0.0)
        _copy1(scales, best_scales)
        cts = best_counts
    else:
        for c in range(y.shape[0]):
            y[c] = fb_y[c] * colscale[c]
        for r in range(r_total):
            frozen_out[r] = 1.0 if fb_frozen[r] else (-1.0 if kind[r] < 0 else 0.0)
        _copy1(scales, fb_scales)
        cts = fb_counts
    nf = 0
    for r in range(r_total):
        if frozen_out[r] > 0.0:
            nf += 1
    diag[0] = tried
    diag[1] = k
    diag[2] = nf
    diag[3] = 1.0 if capped else 0.0
    diag[4] = 0.0 if have_best else 1.0
    if inner == 2:
        diag[5] = cts[0]
        diag[6] = cts[1]
        diag[7] = cts[2]
        diag[8] = cts[3]
        diag[9] = cts[4]
    return 0


# ------------------------------------------------------------------ idv (methods.idv)
# The intermediate-desired-value kernel shares this file with set_based and sns so that one
# on-disk numba cache covers every helper it calls.


@njit(cache=True)
def _activation(t, code):  # pragma: no cover
    if t <= 0.0:
        return 1.0
    if t >= 1.0:
        return 0.0
    if code == 0:
        return 0.5 * (1.0 + math.cos(math.pi * t))
    return 1.0 - t * t * (3.0 - 2.0 * t)


@njit(cache=True)
def _rec_multi(jf, starts, nh, dmat, skip, eta, beta, shape, yout):  # pragma: no cover
    """(I1) for the right-hand sides in the columns of ``dmat``, row ``skip`` left out
    (-1: none); ``yout`` (n, c) output."""
    n = jf.shape[1]
    c = dmat.shape[1]
    null = np.eye(n)
    for a in range(n):
        for b in range(c):
            yout[a, b] = 0.0
    for h in range(nh):
        r0 = starts[h]
        r1 = starts[h + 1]
        m = r1 - r0
        if skip >= r0 and skip < r1:
            m -= 1
        if m == 0:
            continue
        j = np.empty((m, n))
        d = np.empty((m, c))
        k = 0
        for r in range(r0, r1):
            if r == skip:
                continue
            for a in range(n):
                j[k, a] = jf[r, a]
            for b in range(c):
                d[k, b] = dmat[r, b]
            k += 1
        x = np.empty((m, n))
        _matmul(j, null, x)
        xp = np.empty((n, m))
        _pinv(x, np.int64(1), eta, beta, shape, 0.0, xp)
        # e = d - J y ; y += xp e
        for i in range(m):
            for b in range(c):
                acc = d[i, b]
                for a in range(n):
                    acc -= j[i, a] * yout[a, b]
                d[i, b] = acc
        for a in range(n):
            for b in range(c):
                acc = 0.0
                for i in range(m):
                    acc += xp[a, i] * d[i, b]
                yout[a, b] += acc
        if h < nh - 1:
            _sub_projection(null, xp, x)


@njit(cache=True)
def idv_kernel(
    jac, value, params, level_objectives, codes, reals, y, alpha, diag
):  # pragma: no cover
    """(I1)-(I5) of :mod:`methods.idv` in one call.

    codes: activation (0 cosine, 1 smoothstep), reference point (0 activation start,
    1 bound), bell shape, row scaling, damping correction (I6) (0/1); reals: eta, p_bar(0),
    scale floor, rcond of (I4).
    Outputs: ``y`` (n,), ``alpha`` (R,) h of every row, ``diag`` (2,) = [rows in transition,
    singular (I4) solved by least squares]. Returns 0, -1 on non-finite or huge input,
    1 on a non-finite result.
    """
    if not _input_ok(jac, value):
        return -1
    act_code = codes[0]
    ref_code = codes[1]
    shape = codes[2]
    scale_code = codes[3]
    correct = codes[4] != 0
    eta = reals[0]
    beta = reals[1]
    floor = reals[2]
    rcond = reals[3]
    r_total, n = jac.shape
    jf = np.empty((r_total, n))
    rf = np.empty(r_total)
    hf = np.empty(r_total)
    starts = np.empty(r_total + 1, dtype=np.int64)
    nf = 0
    nh = np.int64(0)
    row = np.int64(0)
    obj = 0
    for lev in range(level_objectives.shape[0]):
        start = nf
        for _ in range(level_objectives[lev]):
            kd = int(params[obj, 0])
            bound = params[obj, 1]
            band = params[obj, 2]
            gain = params[obj, 3]
            m = int(params[obj, 4])
            if kd == 0:
                h = 1.0
            else:
                sigma = value[row]
                t = (sigma - bound) / band if kd == 1 else (bound - sigma) / band
                h = _activation(t, act_code)
            for i in range(row, row + m):
                alpha[i] = h
            if h > 0.0:
                c = _row_scale(jac, row, m, scale_code, floor)
                for i in range(row, row + m):
                    for a in range(n):
                        jf[nf, a] = jac[i, a] / c
                    if kd == 0:
                        rf[nf] = -gain * (value[i] - bound) / c
                    else:
                        sigma = value[row]
                        off = band if ref_code == 0 else 0.0
                        if kd == 1:
                            rf[nf] = gain * max(0.0, bound + off - sigma) / c
                        else:
                            rf[nf] = -gain * max(0.0, sigma - (bound - off)) / c
                    hf[nf] = h
                    nf += 1
            row += m
            obj += 1
        if nf > start:
            starts[nh] = start
            nh += 1
    starts[nh] = nf
    nt = 0
    for r in range(nf):
        if hf[r] < 1.0:
            nt += 1
    trans = np.empty(nt, dtype=np.int64)
    k = 0
    for r in range(nf):
        if hf[r] < 1.0:
            trans[k] = r
            k += 1
    dmat = np.zeros((nf, 1 + nt))
    for r in range(nf):
        if hf[r] >= 1.0:
            dmat[r, 0] = rf[r]
    for col in range(nt):
        dmat[trans[col], 1 + col] = 1.0
    full = np.empty((n, 1 + nt))
    jfc = np.ascontiguousarray(jf[:nf])
    _rec_multi(jfc, starts, nh, dmat, np.int64(-1), eta, beta, shape, full)
    diag[0] = nt
    diag[1] = 0.0
    if nt == 0:
        for a in range(n):
            y[a] = full[a, 0]
        return 0 if _all_finite(y) else 1
    amat = np.eye(nt)
    bvec = np.empty(nt)
    ybars = np.empty((nt, n, 1 + nt))
    for col in range(nt):
        i = trans[col]
        ybar = ybars[col]
        _rec_multi(jfc, starts, nh, dmat, i, eta, beta, shape, ybar)
        hi = hf[i]
        acc = 0.0
        for a in range(n):
            acc += jfc[i, a] * ybar[a, 0]
        bvec[col] = hi * rf[i] + (1.0 - hi) * acc
        for cj in range(nt):
            if cj == col:
                continue
            acc = 0.0
            for a in range(n):
                acc += jfc[i, a] * ybar[a, 1 + cj]
            amat[col, cj] -= (1.0 - hi) * acc
    sv = np.linalg.svd(amat)[1]
    if sv[nt - 1] < rcond * sv[0]:
        diag[1] = 1.0
        dsol = np.linalg.lstsq(amat, bvec, rcond)[0]
    else:
        dsol = np.linalg.solve(amat, bvec)
    yd = np.empty(n)
    for a in range(n):
        acc = full[a, 0]
        for cj in range(nt):
            acc += full[a, 1 + cj] * dsol[cj]
        yd[a] = acc
        y[a] = acc
    if correct:  # (I6)
        yb = np.empty(n)
        for col in range(nt):
            i = trans[col]
            for a in range(n):
                acc = ybars[col, a, 0]
                for cj in range(nt):
                    acc += ybars[col, a, 1 + cj] * dsol[cj]
                yb[a] = acc
            ji = 0.0
            for a in range(n):
                ji += jfc[i, a] * yb[a]
            w = 1.0 - hf[i]
            for a in range(n):
                y[a] += w * (yb[a] - yd[a] - full[a, 1 + col] * (ji - dsol[col]))
    return 0 if _all_finite(y) else 1
