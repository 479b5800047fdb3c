"""Verification of a lexicographic optimum: an exact crossover from the candidate, then KKT.

A candidate y (DAQP's answer, a cascade's, the oracle's) is *verified* when its per-level
residuals agree, to :data:`RESIDUAL_TOL` times each level's scale, with those of an exact
lexicographic optimum x built from y and certified by the first-order (KKT) conditions of
every level (:func:`certify_lexicographic`):

1. **Crossover** (level by level, from y). Level k minimizes the convex
   ``f_k = ||A y - b||^2 + ||viol(C y)||^2`` over the optimal set S of the levels before it.
   From y are read off the level's violated inequality rows V (violated by more than
   :data:`GUESS_TOL` s in rows of unit norm, ``s = 1 + ||y||``) and the earlier levels'
   satisfied inequality rows at their bound P; then ``min ||A x - b||^2 + ||C_V x - bnd_V||^2``
   is solved exactly (SVD, relative cuts) on the affine set of the earlier levels' frozen
   rows (their equality rows and violated rows, at their exact values: eliminated, ``x = x_p
   + N z``) and of the rows P (pinned at their bound).
2. **KKT of the exact point.** Every earlier satisfied row is met, the rows of V are violated
   (or at the bound), the others met, each to :data:`FEAS_TOL` s; the level's gradient is
   a non-negative combination of the pinned rows (NNLS), to rounding:
   ``rho <= STATIONARITY ||K||_F ||res|| + ROUNDING ||K||_F (||K||_F s + ||d||)`` with K the
   level's least-squares rows. A failed condition moves one row in or out of V or P (the
   worst first) and the level is solved again (at most :data:`MAX_CHANGES` times).
3. **Freeze**: the level's equality rows and its violated rows join the eliminated rows
   (null space cut :data:`NULL_RTOL` on rows of unit norm, so tiny rows count as much as huge
   ones); its satisfied rows join the earlier inequality rows.

The tolerances are relative: distances in rows of unit norm scaled by ``1 + ||y||``,
stationarity relative to the norms of the rows that produce the gradient, and the verdict
relative to the level scale ``max(1, ||rhs_k||, r_k)`` (every finite right-hand side of the
level: its residual at y = 0 is at most ``||rhs_k||``), the scale of the benchmark's
comparisons. docs/decisions.md ("exactness") gives the measurements.

The certificate runs compiled (:mod:`methods.hqp.certify_kernels`, one call: about 0.3 ms
on the paper Stack where this module's numpy steps take 4 ms); :func:`certify_lexicographic_numpy`
is the reference, kept beside it (tests/test_certify_kernels.py: the same verdicts, levels,
reasons and exact points on the hard problems).

Why not the first-order check of y alone (the former ``verify_lexicographic``): it accepted
eight wrong oracle answers out of 862 hard problems (tests/test_hard_problems.py). Its
threshold ``1e-7 ||[A; C]||_F r`` counts every row of the level (inactive ones of norm 1e3
included) and, more fundamentally, a level's stationarity says nothing about an earlier
level's point in its ill-conditioned directions: a stationarity error of 1e-10 (relative)
at level 0 left y 1e-2 off along a direction of singular value 3e-3, and level 1 off by
0.34. The exact point of the crossover has no such error; comparing residuals with it
bounds the error where the benchmark measures it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from bench.contract import Array
from methods.hqp import certify_kernels as ck
from methods.hqp.certify_input import check_shapes, kernel_reason, not_finite
from methods.hqp.certify_kernels import (
    FEAS_TOL,
    GUESS_TOL,
    LEVEL_RANK_RTOL,
    LSTSQ_RCOND,
    MAX_CHANGES,
    MAX_GROWTH,
    MAX_PRIMAL,
    MIN_NORM_TOL,
    NOISE,
    NULL_RTOL,
    PIN_RCOND,
    RESIDUAL_TOL,
    RESOLUTION,
    ROUNDING,
    STATIONARITY,
    STEP_TOL,
)
from methods.qp_formulation import LevelTask

__all__ = ["MIN_NORM_TOL", "RESIDUAL_TOL", "Certificate", "certify_lexicographic"]
__all__ += ["certify_lexicographic_numpy", "level_scale", "lex_better", "unit_rows"]
__all__ += ["verify_lexicographic"]


def lex_better(r1: list[float], r2: list[float], tol: float) -> bool:
    """True when residuals r1 are lexicographically smaller than r2 (beyond tol)."""
    for a, b in zip(r1, r2, strict=True):
        if a < b - tol:
            return True
        if a > b + tol:
            return False
    return False


class Certificate(NamedTuple):
    """The outcome of :func:`certify_lexicographic`.

    Attributes:
        verified: the candidate's residuals agree with the exact point's (module docstring).
        level: the first level that fails (the crossover's, or the comparison's), -1 if none.
        reason: why not verified ("" when verified).
        exact: (n,) the certified exact point, or None when the crossover did not certify.
        exact_residuals: per-level residuals at ``exact`` (None with it).
        residuals: per-level residuals at the candidate.
        scales: per-level scales ``max(1, ||rhs_k||, r_k)`` of the comparison.
        changes: active-set changes the crossover made (0: the candidate's own pattern).
    """

    verified: bool
    level: int
    reason: str
    exact: Array | None
    exact_residuals: list[float] | None
    residuals: list[float]
    scales: list[float]
    changes: int


def _norm(v: Array) -> float:
    """Euclidean (Frobenius) norm, without numpy.linalg.norm's dispatch overhead."""
    return math.sqrt(float(np.vdot(v, v)))


def _row_norms(M: Array) -> Array:
    """Euclidean norm of every row."""
    return np.sqrt(np.einsum("ij,ij->i", M, M))


def level_scale(task: LevelTask, r: float) -> float:
    """``max(1, ||rhs||, r)``: every finite right-hand side of the level, and a residual."""
    rhs = np.concatenate([task.b, task.l[np.isfinite(task.l)], task.u[np.isfinite(task.u)]])
    return max(1.0, _norm(rhs), r)


def unit_rows(task: LevelTask) -> LevelTask:
    """The level with every row divided by its norm (DAQP's own row normalization weighs
    the rows so: the lexicographic problem that ``row_normalization="daqp"`` solves)."""
    an = _row_norms(task.A)
    cn = _row_norms(task.C)
    an, cn = np.where(an > 0.0, an, 1.0), np.where(cn > 0.0, cn, 1.0)
    return LevelTask(
        task.name,
        task.A / an[:, None],
        task.b / an,
        task.C / cn[:, None],
        task.l / cn,
        task.u / cn,
        task.in_names,
    )


def _signed(task: LevelTask) -> tuple[Array, Array]:
    """The level's inequality rows as ``G y >= h`` (upper rows negated), one per row."""
    lower = np.isfinite(task.l)
    G = np.where(lower[:, None], task.C, -task.C)
    h = np.where(lower, task.l, -task.u)
    return G, h


def _lstsq(K: Array, d: Array, ref: float) -> Array:
    """Minimum-norm least squares with singular values below ``LSTSQ_RCOND * ref`` cut."""
    return _lstsq_cond(K, d, ref)[0]


def _lstsq_cond(K: Array, d: Array, ref: float) -> tuple[Array, float]:
    """:func:`_lstsq` and the condition number of the kept part (1 when empty)."""
    if not K.shape[0] or not K.shape[1]:
        return np.zeros(K.shape[1]), 1.0
    U, sv, Vt = np.linalg.svd(K, full_matrices=False)
    r = int(np.sum(sv > LSTSQ_RCOND * ref))
    if not r:
        return np.zeros(K.shape[1]), 1.0
    return Vt[:r].T @ ((U[:, :r].T @ d) / sv[:r]), float(sv[0] / sv[r - 1])


def _level_lstsq(K: Array, M: Array, d: Array) -> tuple[Array, float]:
    """``min ||M w - d||`` with M = K (N Z) the level's rows K on the free directions: the
    rank is decided on M's rows divided by K's (their norms in y), cut
    :data:`LEVEL_RANK_RTOL`, so a row of norm 1e-3 counts as much as one of norm 1e3 and a
    row that the frozen set makes constant drops out; the least squares (unweighted) are
    then solved on the determined directions. Returns w and the condition number."""
    if not M.shape[0] or not M.shape[1]:
        return np.zeros(M.shape[1]), 1.0
    nrm = _row_norms(K)
    nrm = np.where(nrm > 0.0, nrm, 1.0)
    _, S, Vt = np.linalg.svd(M / nrm[:, None], full_matrices=False)
    r = int(np.sum(S > LEVEL_RANK_RTOL))
    if not r:
        return np.zeros(M.shape[1]), 1.0
    B = Vt[:r].T
    c, kappa = _lstsq_cond(M @ B, d, 0.0)
    return B @ c, kappa


def _noise(K: Array, dd: Array, x: Array, kappa: float) -> float:
    """The rounding noise of a row's residual at the least-squares point x [rate units]:
    ``NOISE (||K||_2 (1 + ||x||) + ||d||)``, the evaluation of ``K x - d``. (The spread of a
    large conflict over tiny rows by rounding, about ``eps kappa ||K x - d||``, is left to the
    resolution ``delta`` of the callers: counting it here kept huge rows pinned at their
    bound that the optimum releases.)"""
    del kappa
    if not K.shape[0]:
        return 0.0
    k2 = _norm(K)  # the Frobenius norm: a cheap upper bound of the spectral one
    return NOISE * (k2 * (1.0 + _norm(x)) + _norm(dd))


def _null_space(rows: Array, N: Array) -> Array:
    """Basis of the part of span(N) on which ``rows`` (each divided by its norm) vanish."""
    nrm = _row_norms(rows)
    keep = nrm > 0.0
    if not keep.any() or not N.shape[1]:
        return N
    M = (rows[keep] @ N) / nrm[keep, None]
    _, S, Vt = np.linalg.svd(M, full_matrices=True)
    r = int(np.sum(S > NULL_RTOL))
    return N @ Vt[r:].T


class _Level(NamedTuple):
    """One level solved exactly: the point, its violated rows (mask), changes, or why not."""

    x: Array
    V: np.ndarray
    changes: int
    reason: str


class _Frozen(NamedTuple):
    """The frozen set of a level's solve in unit rows: ``x + N z``, ``Hu y >= hbu``."""

    N: Array
    Hu: Array
    hbu: Array


def _unit(M: Array, v: Array) -> tuple[Array, Array, Array]:
    """Rows of M and their right-hand sides v divided by the row norms (and the norms)."""
    nrm = _row_norms(M)
    nrm = np.where(nrm > 0.0, nrm, 1.0)
    return M / nrm[:, None], v / nrm, nrm


def _stationarity(
    K: Array, dd: Array, x: Array, fz: _Frozen, P: np.ndarray
) -> tuple[float, float, Array | None]:
    """(rho, limit, free multipliers) of the level's gradient against the pinned rows P."""
    from scipy.optimize import nnls

    res = K @ x - dd
    g = fz.N.T @ (K.T @ res)  # the level's gradient on the free directions
    kn = _norm(K)
    sx = 1.0 + _norm(x)
    lim = STATIONARITY * kn * _norm(res) + ROUNDING * kn * (kn * sx + _norm(dd))
    if not P.any():
        return _norm(g), lim, None
    HP = (fz.Hu @ fz.N)[P]
    try:  # g = HP' nu with nu >= 0: the pinned rows push the right way
        _, rho = nnls(HP.T, g)
    except RuntimeError:  # its iteration limit: no certificate of stationarity
        rho = math.inf
    return float(rho), lim, (_lstsq(HP.T, g, 1e3) if rho > lim else None)


def _pinned_step(fz: _Frozen, P: np.ndarray, x: Array, s: float) -> tuple[Array, Array, int]:
    """(z_p, Z, worst): the pinned rows P met from x by ``x + N (z_p + Z w)``; worst >= 0
    is a pinned row whose bound is inconsistent with the others (-1 when consistent)."""
    d = fz.N.shape[1]
    if not P.any():
        return np.zeros(d), np.eye(d), -1
    HP, qP = (fz.Hu @ fz.N)[P], fz.hbu[P] - fz.Hu[P] @ x
    U, sv, Vt = np.linalg.svd(HP, full_matrices=True)
    r = int(np.sum(sv > PIN_RCOND))  # unit rows: an absolute cut
    zp = Vt[:r].T @ ((U[:, :r].T @ qP) / sv[:r])
    gap = HP @ zp - qP
    if not _norm(gap) <= FEAS_TOL * s * math.sqrt(HP.shape[0]):
        return zp, Vt[r:].T, int(np.flatnonzero(P)[int(np.argmax(np.abs(gap)))])
    return zp, Vt[r:].T, -1


def _crossover(
    t: LevelTask, G: Array, h: Array, x: Array, fz: _Frozen, y: Array, delta: float
) -> _Level:
    """The exact optimum of level t from the candidate's pattern (violated and pinned rows
    read off y), moving one row at a time when a condition fails."""
    s = 1.0 + _norm(y)
    Gu, hu, gn = _unit(G, h)
    V = (Gu @ y - hu) < -GUESS_TOL * s
    P = (fz.Hu @ y - fz.hbu) <= GUESS_TOL * s
    N = fz.N
    for it in range(MAX_CHANGES + 1):
        zp, Z, worst = _pinned_step(fz, P, x, s)
        if worst >= 0:  # dependent pinned rows with inconsistent bounds: release one
            P[worst] = False
            continue
        K = np.vstack([t.A, G[V]])
        dd = np.concatenate([t.b, h[V]])
        base = x + N @ zp
        w, kappa = _level_lstsq(K, K @ N @ Z, dd - K @ base)
        xn = base + N @ (Z @ w)
        sx = 1.0 + _norm(xn)
        if not sx <= MAX_GROWTH * s:
            return _Level(x, V, it, f"exact point of norm {sx - 1.0:.3g} (ill-posed)")
        tau = FEAS_TOL * sx
        slack = fz.Hu @ xn - fz.hbu
        if slack.size and slack.min() < -tau:  # an earlier satisfied row broken: pin it
            P[int(np.argmin(slack))] = True
            continue
        gz = G @ xn - h  # > 0 met, < 0 violated [rate units]
        noise = _noise(K, dd, xn, kappa)
        bad_in = np.flatnonzero(V & (gz > noise))  # in V but met: release the most inside
        if bad_in.size:
            V[bad_in[int(np.argmax(gz[bad_in] / gn[bad_in]))]] = False
            continue
        bad_out = np.flatnonzero(~V & (gz < -max(noise, delta)))
        if bad_out.size:  # not in V but violated beyond the resolution: add the worst
            V[bad_out[int(np.argmin(gz[bad_out] / gn[bad_out]))]] = True
            continue
        rho, lim, nu = _stationarity(K, dd, xn, fz, P)
        if rho <= lim:
            return _Level(xn, V, it, "")
        if nu is not None and nu.min() < 0.0:  # release the most negative multiplier
            P[np.flatnonzero(P)[int(np.argmin(nu))]] = False
            continue
        return _Level(x, V, it, f"stationarity {rho:.3g} > {lim:.3g}")
    return _Level(x, V, MAX_CHANGES, f"no KKT point after {MAX_CHANGES} active-set changes")


def _primal(t: LevelTask, G: Array, h: Array, x: Array, fz: _Frozen, delta: float) -> _Level:
    """The exact optimum of level t by a primal active-set method from x (feasible: the
    previous level's exact point), on the slack form ``min ||A y - b||^2 + ||v||^2`` s.t.
    ``G y + v >= h`` and the frozen rows, with the slacks eliminated: the working set holds
    the soft rows of the quadratic piece (W, v = h - G y free) and the pinned frozen rows
    (P). Newton steps of the piece on the face of P, the ratio test against every other
    row (a soft row reaching its bound joins W, a frozen row joins P), and at the piece's
    optimum a soft row with v < 0 or a pinned row with a negative multiplier is released
    (Nocedal and Wright, Algorithm 16.3)."""
    N = fz.N
    s = 1.0 + _norm(x)
    _, _, gn = _unit(G, h)
    W = (G @ x - h) < 0.0
    P = (fz.Hu @ x - fz.hbu) <= FEAS_TOL * s
    for it in range(MAX_PRIMAL):
        sx = 1.0 + _norm(x)
        zp, Z, worst = _pinned_step(fz, P, x, sx)
        if worst >= 0:
            P[worst] = False
            continue
        K = np.vstack([t.A, G[W]])
        dd = np.concatenate([t.b, h[W]])
        base = x + N @ zp
        w, kappa = _level_lstsq(K, K @ N @ Z, dd - K @ base)
        p = base + N @ (Z @ w) - x
        if _norm(p) <= STEP_TOL * sx:  # the optimum of the piece on P's face
            x = x + p
            v = h - G @ x
            noise = _noise(K, dd, x, kappa)
            out = np.flatnonzero(W & (v < -noise))  # a soft row met: release the most inside
            if out.size:
                W[out[int(np.argmin(v[out] / gn[out]))]] = False
                continue
            rho, lim, nu = _stationarity(K, dd, x, fz, P)
            if rho <= lim:
                return _Level(x, W & (v > 0.0), it, "")
            if nu is not None and nu.min() < 0.0:
                P[np.flatnonzero(P)[int(np.argmin(nu))]] = False
                continue
            return _Level(x, W, it, f"stationarity {rho:.3g} > {lim:.3g} (primal)")
        # ratio test: soft rows outside W must stay met, frozen rows outside P too
        gp, hp = G @ p, fz.Hu @ p
        tiny = 1e-15 * _norm(p)
        soft = ~W & (gp < -tiny)
        hard = ~P & (hp < -tiny)
        r_soft = np.where(soft, np.maximum(G @ x - h, 0.0) / np.where(soft, -gp, 1.0), math.inf)
        r_hard = np.where(
            hard, np.maximum(fz.Hu @ x - fz.hbu, 0.0) / np.where(hard, -hp, 1.0), math.inf
        )
        a_soft = float(r_soft.min()) if r_soft.size else math.inf
        a_hard = float(r_hard.min()) if r_hard.size else math.inf
        a = min(1.0, a_soft, a_hard)
        x = x + a * p
        if a_hard <= a_soft and a_hard < 1.0:
            P[int(np.argmin(r_hard))] = True
        elif a_soft < 1.0:
            W[int(np.argmin(r_soft))] = True
        if not _norm(x) <= MAX_GROWTH * s:
            return _Level(x, W, it, "primal iterate grew without bound (ill-posed)")
    return _Level(x, W, MAX_PRIMAL, f"no KKT point after {MAX_PRIMAL} primal iterations")


def _solve_level(
    t: LevelTask, G: Array, h: Array, x: Array, fz: _Frozen, y: Array, delta: float
) -> _Level:
    """The exact optimum of level t on the frozen set: the crossover from the candidate's
    pattern, else the primal active-set method from the previous level's point."""
    lv = _crossover(t, G, h, x, fz, y, delta)
    if not lv.reason:
        return lv
    pr = _primal(t, G, h, x, fz, delta)
    if not pr.reason:
        return pr._replace(changes=lv.changes + pr.changes)
    return pr._replace(reason=f"{lv.reason}; primal: {pr.reason}")


def certify_lexicographic(
    tasks: list[LevelTask],
    y: Array,
    tol: float = RESIDUAL_TOL,
    minimum_norm: bool = False,
    norm_tol: float = MIN_NORM_TOL,
) -> Certificate:
    """Verify the candidate y against an exact optimum crossed over from it (module docstring),
    in one compiled call (:func:`methods.hqp.certify_kernels.certify_nb`; the numpy reference
    :func:`certify_lexicographic_numpy` does the same steps).

    Args:
        tasks: the levels, highest priority first.
        y: (n,) the candidate.
        tol: residual agreement, relative to the level scale.
        minimum_norm: y claims to be the minimum-norm point of the last optimal set (the
            cascades' final step): the exact point is then that point too (``min ||x||^2``
            over the frozen set, solved as one more level), and ``||y||^2`` may not exceed
            ``||x||^2`` by more than ``norm_tol (1 + ||x||)^2``.
        norm_tol: that excess, relative (:data:`MIN_NORM_TOL`).

    Returns:
        The :class:`Certificate`; ``exact`` is a certified lexicographic optimum whenever
        the crossover succeeded, even when y disagrees with it. A candidate or a level with
        a non-finite entry (bounds may be infinite) is not verified, and nothing is solved.
    """
    y = np.ascontiguousarray(y, dtype=float)
    n = y.size
    levels = [*tasks, _minimum_norm_task(n)] if minimum_norm else list(tasks)
    check_shapes(levels, y)  # the kernel reads without bounds checks
    A = np.concatenate([t.A for t in levels]) if levels else np.zeros((0, n))
    C = np.concatenate([t.C for t in levels]) if levels else np.zeros((0, n))
    b = np.concatenate([t.b for t in levels]) if levels else np.zeros(0)
    lo = np.concatenate([t.l for t in levels]) if levels else np.zeros(0)
    up = np.concatenate([t.u for t in levels]) if levels else np.zeros(0)
    bad = not_finite(tasks, y, (A, b, C), (lo, up))
    if bad:
        return Certificate(False, 0, bad, None, None, [], [], 0)
    eq_off = np.cumsum([0, *(t.m_eq for t in levels)], dtype=np.int64)
    in_off = np.cumsum([0, *(t.m_in for t in levels)], dtype=np.int64)
    x, k, codes, vals, changes, res_y, res_x, rhsn = ck.certify_nb(
        A, b, C, lo, up, eq_off, in_off, len(tasks), y
    )
    ry = res_y.tolist()
    if k >= 0:
        scales = [max(1.0, rn, r) for rn, r in zip(rhsn.tolist(), ry, strict=False)]
        where = f"level {k} ({levels[k].name!r})" if k < len(tasks) else "minimum-norm step"
        why = f"{where}: crossover failed: {kernel_reason(int(codes[0]), vals[0], vals[1], False)}"
        why += f"; primal: {kernel_reason(int(codes[1]), vals[2], vals[3], True)}"
        return Certificate(False, k, why, None, None, ry, scales, int(changes))
    rx = res_x.tolist()
    scales = [max(1.0, rn, r) for rn, r in zip(rhsn.tolist(), rx, strict=False)]
    nt = norm_tol if minimum_norm else None
    return _compare(tasks, y, x, ry, rx, scales, tol, nt, int(changes))


def certify_lexicographic_numpy(
    tasks: list[LevelTask],
    y: Array,
    tol: float = RESIDUAL_TOL,
    minimum_norm: bool = False,
    norm_tol: float = MIN_NORM_TOL,
) -> Certificate:
    """:func:`certify_lexicographic` in numpy (the reference of the compiled kernel)."""
    y = np.asarray(y, dtype=float)
    n = y.size
    res_y = [t.residual(y) for t in tasks]
    if not np.isfinite(y).all():
        return Certificate(
            False, 0, "the candidate has a non-finite entry", None, None, res_y, [], 0
        )
    x = np.zeros(n)
    N = np.eye(n)
    H = np.zeros((0, n))
    hb = np.zeros(0)
    changes = 0
    levels = list(tasks)
    if minimum_norm:
        levels.append(_minimum_norm_task(n))
    for k, t in enumerate(levels):
        if not t.m:
            continue
        G, h = _signed(t)
        if not t.m_eq and bool((G @ x - h >= 0.0).all()):
            # every row met at the exact point: the level's optimum (zero), nothing moves
            H = np.vstack([H, G])
            hb = np.concatenate([hb, h])
            continue
        delta = RESOLUTION * level_scale(t, res_y[k] if k < len(tasks) else 0.0)
        if N.shape[1]:
            Hu, hbu, _ = _unit(H, hb)
            lv = _solve_level(t, G, h, x, _Frozen(N, Hu, hbu), y, delta)
            changes += lv.changes
            if lv.reason:
                scales = [level_scale(tt, r) for tt, r in zip(tasks, res_y, strict=True)]
                where = f"level {k} ({t.name!r})" if k < len(tasks) else "minimum-norm step"
                why = f"{where}: crossover failed: {lv.reason}"
                return Certificate(False, k, why, None, None, res_y, scales, changes)
            x, V = lv.x, lv.V
        else:  # no freedom left: the level's value is what it is
            V = (G @ x - h) < 0.0
        # freeze: equality rows and rows violated beyond the resolution are eliminated
        gn = _row_norms(G)
        s = 1.0 + _norm(x)
        V = V & ((G @ x - h) < -np.maximum(FEAS_TOL * s * np.where(gn > 0.0, gn, 1.0), delta))
        N = _null_space(np.vstack([t.A, G[V]]), N)
        H = np.vstack([H, G[~V]])
        hb = np.concatenate([hb, h[~V]])
    res_x = [t.residual(x) for t in tasks]
    scales = [level_scale(t, r) for t, r in zip(tasks, res_x, strict=True)]
    nt = norm_tol if minimum_norm else None
    return _compare(tasks, y, x, res_y, res_x, scales, tol, nt, changes)


def _compare(
    tasks: list[LevelTask],
    y: Array,
    x: Array,
    res_y: list[float],
    res_x: list[float],
    scales: list[float],
    tol: float,
    norm_tol: float | None,
    changes: int,
) -> Certificate:
    """The certificate of candidate y against the exact point x: every level residual
    (``res_y``, ``res_x``) within ``tol`` of the level scale, and (``norm_tol`` not None) the
    minimum-norm claim."""
    for k, (a, b, sc) in enumerate(zip(res_y, res_x, scales, strict=True)):
        if not abs(a - b) <= tol * sc:
            why = (
                f"level {k} ({tasks[k].name!r}): residual {a:.10g} where the exact "
                f"optimum has {b:.10g} (tolerance {tol:g} x scale {sc:.3g})"
            )
            return Certificate(False, k, why, x, res_x, res_y, scales, changes)
    # the minimum-norm point x is the projection of 0 on the optimal set, so a point z of
    # the set has ||z - x||^2 <= ||z||^2 - ||x||^2: a norm excess bounds the distance
    excess = float(y @ y - x @ x)
    ref = (1.0 + _norm(x)) ** 2
    if norm_tol is not None and excess > norm_tol * ref:
        why = (
            f"not the minimum-norm optimum: ||y||^2 = {float(y @ y):.6g} exceeds the exact "
            f"minimum {float(x @ x):.6g} by more than {norm_tol:g} x (1 + ||x||)^2 "
            f"(distance {_norm(y - x):.3g})"
        )
        return Certificate(False, len(tasks), why, x, res_x, res_y, scales, changes)
    return Certificate(True, -1, "", x, res_x, res_y, scales, changes)


def _minimum_norm_task(n: int) -> LevelTask:
    """``min ||x||^2`` as a level: n equality rows ``I x = 0``."""
    z = np.zeros(0)
    return LevelTask("minimum_norm", np.eye(n), np.zeros(n), np.zeros((0, n)), z, z)


def verify_lexicographic(tasks: list[LevelTask], y: Array) -> int:
    """-1 when y is verified (:func:`certify_lexicographic`), else the first failing level."""
    cert = certify_lexicographic(tasks, y)
    return -1 if cert.verified else max(cert.level, 0)
