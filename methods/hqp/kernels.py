"""Compiled kernels of the hierarchical QP's builder (:mod:`methods.hqp.formulation`).

:func:`build_hierarchy_nb` goes from the stacked objective data straight to DAQP's arrays
in one pass; its rank-revealing compression of a multi-row equality level is a one-sided
Jacobi orthogonalization of the rows (Hestenes), equal to the SVD's rows ``S_r V_r'`` and
right-hand sides ``U_r' b`` of the numpy reference up to the order and signs of the rows.
The Bendel-Mickey rotation :func:`equalize_row_norms_nb` serves both builders. DAQP's
constants live here because numba's cache only notices changes to this file.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from methods.qp_formulation import ABSURD

Array = NDArray[np.float64]

SENSE_INEQ = 0
SENSE_EQ = 5
BIG = 1e30  # DAQP's infinity
ZERO_ROW = 1e-14  # rows of smaller norm are dropped (their residual does not depend on y)
RANK_TOL = 1e-10  # relative singular-value threshold of the compression


@njit(cache=True, nogil=True)
def _orthogonalize_rows_nb(W: Array, m: int | np.int64, n: int) -> None:  # pragma: no cover
    """One-sided Jacobi (Hestenes): rotate rows 0..m-1 of W until ``W[:, :n]`` has orthogonal
    rows; every rotation is applied to all columns of W (the right-hand side rides along)."""
    ncol = W.shape[1]
    for _sweep in range(60):
        rotated = False
        for i in range(m - 1):
            for j in range(i + 1, m):
                a = 0.0
                b = 0.0
                g = 0.0
                for c in range(n):
                    wi = W[i, c]
                    wj = W[j, c]
                    a += wi * wi
                    b += wj * wj
                    g += wi * wj
                if g == 0.0 or abs(g) <= 1e-15 * math.sqrt(a * b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = 1.0 / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                if zeta < 0.0:
                    t = -t
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                for c in range(ncol):
                    wi = W[i, c]
                    wj = W[j, c]
                    W[i, c] = cs * wi - sn * wj
                    W[j, c] = sn * wi + cs * wj
        if not rotated:
            break


@njit(cache=True, nogil=True)
def equalize_row_norms_nb(W: Array, s2: Array, m: int | np.int64) -> float:  # pragma: no cover
    """Rotate rows 0..m-1 of W to equal norms (Bendel and Mickey 1978), in place.

    The y-parts of the rows must be mutually orthogonal with squared norms ``s2[:m]`` (the
    rows of a rank-revealing compression). At most m - 1 Givens rotations, each fixing one
    squared norm to the mean t: a row below t is combined with one above it, ``c a_i + s
    a_j`` with ``c^2 s2_i + s^2 s2_j = t``; the rotated pair stays orthogonal to the other
    rows. Every rotation is applied to all columns of W (the right-hand side rides along),
    so ``||Q (A y - b)|| = ||A y - b||`` and the level's cost is unchanged.

    Returns:
        t, the common squared norm of the rows (``s2[:m]`` is set to it).
    """
    n1 = W.shape[1]
    t = 0.0
    for i in range(m):
        t += s2[i]
    t /= m
    tol = 1e-13 * max(t, 1e-300)
    for _it in range(m):
        i = -1
        j = -1
        for q in range(m):
            if i < 0 and s2[q] < t - tol:
                i = q
            if j < 0 and s2[q] > t + tol:
                j = q
        if i < 0 or j < 0:
            break
        x = math.sqrt((t - s2[i]) / (s2[j] - t))
        cs = 1.0 / math.sqrt(1.0 + x * x)
        sn = cs * x
        for c in range(n1):
            wi = W[i, c]
            wj = W[j, c]
            W[i, c] = cs * wi + sn * wj
            W[j, c] = -sn * wi + cs * wj
        s2[j] = s2[i] + s2[j] - t
        s2[i] = t
    return t


@njit(cache=True, nogil=True)
def _clip_nb(x: float) -> float:  # pragma: no cover
    return min(max(x, -BIG), BIG)


@njit(cache=True, nogil=True)
def build_hierarchy_nb(rows, choices):  # pragma: no cover
    """The arrays of :func:`methods.hqp.formulation.build_hierarchy` from the stacked rows.

    Args:
        rows: ``(J, val, par, obj_start, obj_kind, lvl_start)``: J (R, n) Jacobian rows of
            every objective, level by level, in objective order; val (R,) their values;
            par (3, K) gain, bound and band of each objective; obj_start (K + 1,) first row
            of each objective in J; obj_kind (K,) 0 equality, 1 lower, 2 upper; lvl_start
            (L + 1,) first objective of each level.
        choices: ``(activation, in_band, exact, eps)``: the formulation and
            row-normalization choices, and the final-level regularization.

    Returns:
        (status, level, H, f, A, bupper, blower, sense, break_points, present): status 0 ok,
        1 when level ``level`` holds NaN or absurd entries (the arrays are then empty).
    """
    J, val, par, obj_start, obj_kind, lvl_start = rows
    activation, in_band, exact, eps = choices
    R, n = J.shape
    L = lvl_start.shape[0] - 1
    n1 = n + 1
    blk = np.zeros((2 * R, n1))  # level-block rows: y part, then the right-hand side
    blk_lo = np.empty(2 * R)
    blk_up = np.empty(2 * R)
    blk_sense = np.empty(2 * R, np.int32)
    blk_slack = np.full(2 * R, -1)  # slack index of a "w = 0" row
    hard = np.zeros((R, n))
    hard_lo = np.empty(R)
    hard_up = np.empty(R)
    work = np.empty((R, n1))
    s2 = np.empty(R)
    in_row = np.empty(R, np.int64)
    in_rhs = np.empty(R)
    in_kind = np.empty(R, np.int64)
    bp_lvl = np.empty(L, np.int64)
    present = np.empty(L, np.int64)
    nb = 0
    nh = 0
    nl = 0
    zero2 = ZERO_ROW * ZERO_ROW
    rtol2 = RANK_TOL * RANK_TOL
    for lv in range(L):
        m_eq = np.int64(0)
        m_in = 0
        bad = False
        for k in range(lvl_start[lv], lvl_start[lv + 1]):
            kind = obj_kind[k]
            gain = par[0, k]
            bound = par[1, k]
            band = par[2, k]
            if kind == 0:
                for row in range(obj_start[k], obj_start[k + 1]):
                    rhs = -gain * (val[row] - bound)
                    if not abs(rhs) < ABSURD:
                        bad = True
                    for c in range(n):
                        x = J[row, c]
                        if not abs(x) < ABSURD:
                            bad = True
                        work[m_eq, c] = x
                    work[m_eq, n] = rhs
                    m_eq += 1
                continue
            row = obj_start[k]
            sigma = val[row]
            start = bound + band if kind == 1 else bound - band
            if in_band and (sigma >= start if kind == 1 else sigma <= start):
                continue
            rhs = -gain * (sigma - (start if activation else bound))
            # a lower bound of -inf (upper of +inf) is no constraint; anything else
            # non-finite or absurd is refused, as by find_bad_numbers
            if not (abs(rhs) < ABSURD or rhs == (-math.inf if kind == 1 else math.inf)):
                bad = True
            for c in range(n):
                if not abs(J[row, c]) < ABSURD:
                    bad = True
            in_row[m_in] = row
            in_rhs[m_in] = rhs
            in_kind[m_in] = kind
            m_in += 1
        if bad:
            e2 = np.zeros((0, 0))
            e1 = np.zeros(0)
            ei = np.zeros(0, np.int32)
            return 1, lv, e2, e1, e2, e1, e1, ei, ei, np.zeros(0, np.int64)
        if m_eq + m_in == 0:
            continue
        if m_eq + m_in == 1:  # one row: DAQP's normalization is a uniform factor
            if m_eq:
                nrm = 0.0
                for c in range(n):
                    nrm += work[0, c] * work[0, c]
                if nrm > zero2:
                    for c in range(n):
                        blk[nb, c] = work[0, c]
                    blk_lo[nb] = _clip_nb(work[0, n])
                    blk_up[nb] = blk_lo[nb]
                    blk_sense[nb] = SENSE_EQ
                    blk_slack[nb] = -1
                    nb += 1
            else:
                row = in_row[0]
                nrm = 0.0
                for c in range(n):
                    nrm += J[row, c] * J[row, c]
                if nrm > zero2:
                    for c in range(n):
                        blk[nb, c] = J[row, c]
                    r = _clip_nb(in_rhs[0])
                    blk_lo[nb] = r if in_kind[0] == 1 else -BIG
                    blk_up[nb] = r if in_kind[0] == 2 else BIG
                    blk_sense[nb] = SENSE_INEQ
                    blk_slack[nb] = -1
                    nb += 1
            bp_lvl[nl] = nb
            present[nl] = lv
            nl += 1
            continue
        scale = 1.0
        r_eq = np.int64(0)
        if m_eq:
            # rank-revealing compression: orthogonal rows (norms = singular values)
            _orthogonalize_rows_nb(work, m_eq, n)
            smax2 = 0.0
            for i in range(m_eq):
                a = 0.0
                for c in range(n):
                    a += work[i, c] * work[i, c]
                s2[i] = a
                smax2 = max(smax2, a)
            for i in range(m_eq):
                if smax2 > 0.0 and s2[i] > rtol2 * smax2:
                    if i != r_eq:
                        for c in range(n1):
                            work[r_eq, c] = work[i, c]
                        s2[r_eq] = s2[i]
                    r_eq += 1
            if exact and r_eq:  # rows of equal norm sqrt(t)
                scale = math.sqrt(equalize_row_norms_nb(work, s2, r_eq))
            for i in range(r_eq):
                for c in range(n):
                    blk[nb, c] = work[i, c] / scale
                blk_lo[nb] = _clip_nb(work[i, n] / scale)
                blk_up[nb] = blk_lo[nb]
                blk_sense[nb] = SENSE_EQ
                blk_slack[nb] = -1
                nb += 1
        slack = exact and m_in > 0 and r_eq + m_in > 1
        if slack and r_eq == 0:  # equal norms: DAQP's normalization is a uniform factor
            cmax = 0.0
            cmin = math.inf
            for q in range(m_in):
                row = in_row[q]
                a = 0.0
                for c in range(n):
                    a += J[row, c] * J[row, c]
                cmax = max(cmax, a)
                cmin = min(cmin, a)
            slack = cmax - cmin > 1e-12 * cmax
        for q in range(m_in):
            row = in_row[q]
            kind = in_kind[q]
            if slack:  # hard row  l/t <= (C/t) y - w <= u/t, soft row  w = 0
                for c in range(n):
                    hard[nh, c] = J[row, c] / scale
                r = _clip_nb(in_rhs[q] / scale)
                hard_lo[nh] = r if kind == 1 else -BIG
                hard_up[nh] = r if kind == 2 else BIG
                for c in range(n1):
                    blk[nb, c] = 0.0
                blk_lo[nb] = 0.0
                blk_up[nb] = 0.0
                blk_sense[nb] = SENSE_EQ
                blk_slack[nb] = nh
                nh += 1
                nb += 1
                continue
            nrm = 0.0
            for c in range(n):
                nrm += J[row, c] * J[row, c]
            if nrm <= zero2:  # its residual does not depend on y; DAQP cannot normalize it
                continue
            for c in range(n):
                blk[nb, c] = J[row, c]
            r = _clip_nb(in_rhs[q])
            blk_lo[nb] = r if kind == 1 else -BIG
            blk_up[nb] = r if kind == 2 else BIG
            blk_sense[nb] = SENSE_INEQ
            blk_slack[nb] = -1
            nb += 1
        if r_eq + m_in:
            bp_lvl[nl] = nb
            present[nl] = lv
            nl += 1
    M = nh + nb
    N = n + nh
    A = np.zeros((M, N))
    bu = np.empty(M)
    bl = np.empty(M)
    sense = np.empty(M, np.int32)
    for h in range(nh):
        for c in range(n):
            A[h, c] = hard[h, c]
        A[h, n + h] = -1.0
        bl[h] = hard_lo[h]
        bu[h] = hard_up[h]
        sense[h] = SENSE_INEQ
    for i in range(nb):
        row = nh + i
        for c in range(n):
            A[row, c] = blk[i, c]
        if blk_slack[i] >= 0:
            A[row, n + blk_slack[i]] = 1.0
        bl[row] = blk_lo[i]
        bu[row] = blk_up[i]
        sense[row] = blk_sense[i]
    bp = np.empty(nl + 1, np.int32)
    bp[0] = nh
    for q in range(nl):
        bp[q + 1] = nh + bp_lvl[q]
    H = np.zeros((N, N))
    for i in range(N):
        H[i, i] = eps
    return 0, -1, H, np.zeros(N), A, bu, bl, sense, bp, present[:nl].copy()
