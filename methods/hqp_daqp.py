"""Exact hierarchical QP: DAQP's hierarchical mode on the shared formulation.

All levels go to one ``daqp.solve(H, f, A, bupper, blower, sense, break_points)`` call.
DAQP solves the lexicographic problem

    for k = 1..L:  min ||slack_k||^2  over the optimal set of levels 1..k-1

with the constraint rows of level k split off by ``break_points`` (the first, here usually
empty, block is hard), and finally ``min 0.5 y' H y`` over what is left: with ``H = eps I``
(``regularization``; ``H=None`` failed in daqp 0.11.0) the answer is the minimum-norm point
of the last optimal set on equality hierarchies. With soft inequalities in force DAQP can
return another point of that set: on random conflicting stacks y differed by up to 0.5
between two equivalent row representations (and from the cascade's minimum-norm y) with
per-level residuals equal to 1e-9, so compare residuals there, not y. The rows are those
of :mod:`methods._qp_formulation`: equality rows ``J y = -gamma (value - bound)`` and one
rate constraint per inequality objective.

**Row normalization.** DAQP normalizes every constraint row internally, so the slack it
minimizes for row i is ``(a_i y - b_i) / ||a_i||``: within a level of rows of different
norms it weighs them differently from the unweighted cascade (Kanoun 2011) and from the
pseudo-inverse methods. ``row_normalization="exact"`` (default) undoes this:

* the equality rows of a level are rotated by an orthogonal Q (Bendel-Mickey rotations)
  so that all rows of ``Q A`` have the same norm t, then divided by t; since
  ``||Q(A y - b)|| = ||A y - b||`` the level's cost is the unweighted one divided by t^2,
  and a uniform factor does not change the lexicographic optimum;
* the inequality rows of a level with several rows of different norms get explicit slack
  variables: a hard row ``l/t <= (C/t) y - w <= u/t`` and a soft row ``w = 0`` (unit norm)
  in the level, so the level's cost is ``(||A y - b||^2 + ||viol||^2) / t^2``.

The equality rows of a level are first compressed to an orthogonal basis of their row
space (rank-revealing, relative threshold 1e-10; DAQP errs on rank-deficient levels): rows
``S_r V_r'`` and right-hand sides ``U_r' b`` of the SVD ``A = U S V'``. This includes a level
with one equality row and inequalities, whose row is divided by its norm like the others
(scale t = its norm). Single-row levels (every inequality of the paper except the joint
limits) and inequality levels whose rows already have equal norms (the paper's joint
limits: unit rows) need neither rotation nor slacks. ``row_normalization="daqp"`` passes the rows as
built and accepts DAQP's weighting (cheaper; differs only on levels whose rows conflict
among themselves and have different norms).

Rows of zero norm are dropped (their residual does not depend on y); the level keeps its
(possibly empty) block.

**Builders.** ``builder="numba"`` (default) goes from the Stack straight to DAQP's arrays
in one compiled kernel (:func:`build_hierarchy_fast`; the compression is a one-sided Jacobi
orthogonalization of the level's rows, equal to the SVD's rows up to order and signs),
with the level structure's layout cached between ticks: about 25 us instead of about
300 us of numpy set-up on the paper's stack. ``builder="numpy"`` is the readable reference
(:func:`methods._qp_formulation.build_tasks`, :func:`find_bad_numbers`,
:func:`build_hierarchy`); the tests check that both give the same blocks and costs.

**Failures and fallback.** In daqp 0.11 the hierarchical driver (``daqp_hiqp``) returns exit
flag 3 when the LDP of some level fails (infeasible, cycling or iteration limit, also the
iteration limit summed over levels): it then restores the point of the levels above that
level, which is *not* a solution of the whole hierarchy. It is a numerical failure of the
soft-to-hard hand-over between levels (each level's soft rows become hard with their
right-hand sides moved by ``lambda rho_soft``), not of the problem: on the closed-loop stacks
of ``conflict`` (step 2) and ``singular`` (step 791) it happened at ``rho_soft = 1e-6``
and ``1e-4`` (not at 1e-7 or 1e-8) in the last multi-row equality level, whatever the
iteration limit, pivot or tolerance settings. Hence the default ``rho_soft = 1e-7``: on 700
random conflicting and paper-like stacks plus those two it had no failure (1e-6: the two;
1e-9 and 1e-10: 7 and 26) and the fewest answers failing :func:`verify_lexicographic`
(3, against 6 at 1e-6 and 9 at 1e-8). A tick whose DAQP call still fails is retried with
``retry_rho_soft`` (1e-6, then 1e-8; ``diagnostics["rho_retries"]``), and when these fail
too the same lexicographic problem goes to the proxsuite cascade
(:class:`methods.cascade_qp.CascadeQpProxsuite`, same formulation options), reported as
``diagnostics["fallback"] = 1.0`` and counted in ``HqpDaqp.fallbacks``. The command fails
only when DAQP and the cascade both fail (``fallback=False`` disables the cascade).

Also provides :func:`lexicographic_optimum`, the oracle of the priority-fidelity metrics,
with the KKT verification :func:`verify_lexicographic` that spares it the cascade.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from bench.contract import Array, Command, Level, Method, Objective, Stack
from bench.registry import register_method
from methods._checks import check_choice, check_positive, check_positive_int
from methods._qp_formulation import (
    ABSURD,
    DEFAULT_OPTIONS,
    INEQUALITY_BOUNDS,
    INEQUALITY_INCLUSIONS,
    FormulationOptions,
    LevelTask,
    build_tasks,
    compute_row_basis,
    find_bad_numbers,
)

ROW_NORMALIZATIONS: tuple[str, ...] = ("exact", "daqp")
BUILDERS: tuple[str, ...] = ("numba", "numpy")

_SENSE_INEQ = 0
_SENSE_EQ = 5
_BIG = 1e30  # DAQP's infinity
_ZERO_ROW = 1e-14
_RANK_TOL = 1e-10  # relative singular-value threshold of the compression
_EXIT_OK = (1, 2)  # optimal, soft optimal (some slack non-zero)
_EXIT_NAMES = {
    3: "a level's subproblem failed; DAQP returned the optimum of the levels above it",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
}


class HierarchicalQP(NamedTuple):
    """Arguments of one hierarchical ``daqp.solve`` call.

    Attributes:
        H: (N, N) final-level Hessian ``eps I``; N = n + number of explicit slacks.
        f: (N,) zero linear cost.
        A: (M, N) constraint rows, hard block first, then level by level.
        bupper: (M,) upper bounds (+1e30 for none).
        blower: (M,) lower bounds (-1e30 for none).
        sense: (M,) int32 row types (0 inequality, 5 equality).
        break_points: (L + 1,) int32 end row of each block (hard block, then levels).
        n_y: n, the length of the y part of the variables.
        levels: indices (into the task list) of the levels present in the blocks.
    """

    H: Array
    f: Array
    A: Array
    bupper: Array
    blower: Array
    sense: np.ndarray
    break_points: np.ndarray
    n_y: int
    levels: tuple[int, ...]


def compute_equal_norm_rotation(gram: Array) -> Array:
    """Orthogonal Q such that ``Q G Q'`` has a constant diagonal (Bendel-Mickey 1978).

    With ``G = A A'`` the rows of ``Q A`` then all have the norm ``sqrt(trace(G) / m)``.
    At most m - 1 Givens rotations, each fixing one diagonal entry to the mean.

    Args:
        gram: (m, m) symmetric positive semi-definite matrix.

    Returns:
        (m, m) orthogonal matrix.
    """
    G = [list(map(float, row)) for row in gram]
    m = len(G)
    Q = [[1.0 if i == j else 0.0 for j in range(m)] for i in range(m)]
    t = sum(G[i][i] for i in range(m)) / m
    tol = 1e-13 * max(t, 1e-300)
    for _ in range(m):
        lo = [i for i in range(m) if G[i][i] < t - tol]
        hi = [j for j in range(m) if G[j][j] > t + tol]
        if not lo or not hi:
            break
        i, j = lo[0], hi[0]
        gii, gjj, gij = G[i][i], G[j][j], G[i][j]
        # new row i = c a_i + s a_j with ||.||^2 = t: x^2 (gjj - t) + 2 x gij + (gii - t) = 0
        disc = gij * gij - (gjj - t) * (gii - t)
        x = (-gij + math.sqrt(max(disc, 0.0))) / (gjj - t)
        c = 1.0 / math.sqrt(1.0 + x * x)
        s = c * x
        for M in (G, Q):  # rows
            ri, rj = M[i], M[j]
            M[i] = [c * a + s * b for a, b in zip(ri, rj, strict=True)]
            M[j] = [-s * a + c * b for a, b in zip(ri, rj, strict=True)]
        for row in G:  # columns
            a, b = row[i], row[j]
            row[i] = c * a + s * b
            row[j] = -s * a + c * b
    return np.array(Q)


def build_hierarchy(
    tasks: list[LevelTask], n: int, regularization: float, row_normalization: str = "exact"
) -> HierarchicalQP:
    """Assemble the hierarchical QP of DAQP from the level tasks (no solving).

    Args:
        tasks: the levels, highest priority first.
        n: number of columns of y.
        regularization: eps of the final ``0.5 eps ||x||^2`` [dimensionless].
        row_normalization: ``"exact"`` or ``"daqp"`` (see the module docstring).

    Returns:
        The arguments of ``daqp.solve``. Rows of zero norm are dropped: their residual
        does not depend on y.
    """
    exact = row_normalization == "exact"
    y_rows: list[Array] = []  # hard block first, filled below
    lo: list[Array] = []
    up: list[Array] = []
    sense: list[int] = []
    hard_rows: list[Array] = []
    hard_lo: list[Array] = []
    hard_up: list[Array] = []
    soft_slack_rows: list[int] = []  # row index (within the level blocks) of each "w = 0"
    bps: list[int] = []
    present: list[int] = []
    r0 = 0
    for k, t in enumerate(tasks):
        A, b, C, cl, cu = t.A, t.b, t.C, t.l, t.u
        m_eq, m_in = t.m_eq, t.m_in
        if m_eq + m_in == 1:  # one row: DAQP's normalization is a uniform factor
            if m_eq:
                y_rows.append(A)
                lo.append(b)
                up.append(b)
                sense.append(_SENSE_EQ)
            else:
                y_rows.append(C)
                lo.append(cl)
                up.append(cu)
                sense.append(_SENSE_INEQ)
            r0 += 1
            bps.append(r0)
            present.append(k)
            continue
        scale = 1.0
        if m_eq:
            # rank-revealing compression (DAQP errs on rank-deficient levels): with
            # A = U S V', the rows S_r V_r' are orthogonal with norms s_i, b -> U_r' b
            U, S, Vt = np.linalg.svd(A, full_matrices=False)
            r = int(np.sum(S > _RANK_TOL * S[0])) if S[0] > 0.0 else 0
            A, b, lam = S[:r, None] * Vt[:r], U[:, :r].T @ b, S[:r] ** 2
            m_eq = A.shape[0]
            if exact and m_eq > 1:
                Q = compute_equal_norm_rotation(np.diag(lam))
                A, b = Q @ A, Q @ b
            if m_eq:
                scale = math.sqrt(float(lam.sum()) / m_eq) if exact else 1.0
                if scale != 1.0:
                    A, b = A / scale, b / scale
        slack = exact and m_in > 0 and m_eq + m_in > 1
        if slack and m_eq == 0:
            cn2 = np.einsum("ij,ij->i", C, C)
            slack = bool(np.ptp(cn2) > 1e-12 * cn2.max())  # equal norms: uniform weight
        if m_eq:
            y_rows.append(A)
            lo.append(b)
            up.append(b)
            sense.extend([_SENSE_EQ] * m_eq)
        if slack:
            hard_rows.append(C / scale if scale != 1.0 else C)
            hard_lo.append(cl / scale if scale != 1.0 else cl)
            hard_up.append(cu / scale if scale != 1.0 else cu)
            y_rows.append(np.zeros((m_in, n)))
            zeros = np.zeros(m_in)
            lo.append(zeros)
            up.append(zeros)
            sense.extend([_SENSE_EQ] * m_in)
            soft_slack_rows.extend(range(r0 + m_eq, r0 + m_eq + m_in))
        elif m_in:
            y_rows.append(C)
            lo.append(cl)
            up.append(cu)
            sense.extend([_SENSE_INEQ] * m_in)
        r0 += m_eq + m_in
        if m_eq + m_in:
            bps.append(r0)
            present.append(k)
    n_hard = sum(h.shape[0] for h in hard_rows)
    n_slack = n_hard
    M = n_hard + r0
    N = n + n_slack
    Ay = np.vstack(hard_rows + y_rows) if M else np.zeros((0, n))
    if n_slack:
        Amat = np.zeros((M, N))
        Amat[:, :n] = Ay
        cols = np.arange(n, N)
        Amat[np.arange(n_hard), cols] = -1.0
        Amat[n_hard + np.array(soft_slack_rows), cols] = 1.0
    else:
        Amat = Ay
    lo_all = np.concatenate(hard_lo + lo) if M else np.zeros(0)
    up_all = np.concatenate(hard_up + up) if M else np.zeros(0)
    np.clip(lo_all, -_BIG, _BIG, out=lo_all)
    np.clip(up_all, -_BIG, _BIG, out=up_all)
    # zero rows: their residual does not depend on y, and DAQP cannot normalize them
    norms2 = np.einsum("ij,ij->i", Amat, Amat)
    if (norms2 <= _ZERO_ROW**2).any():
        keep = norms2 > _ZERO_ROW**2
        bp_all = np.array([n_hard, *(b + n_hard for b in bps)], dtype=np.int64)
        bps_new = np.concatenate([[0], np.cumsum(keep)])[bp_all]
        sense_arr = np.array([_SENSE_INEQ] * n_hard + sense, dtype=np.int32)[keep]
        Amat, lo_all, up_all = Amat[keep], lo_all[keep], up_all[keep]
        break_points = np.asarray(bps_new, dtype=np.int32)
    else:
        sense_arr = np.array([_SENSE_INEQ] * n_hard + sense, dtype=np.int32)
        break_points = np.array([n_hard, *(b + n_hard for b in bps)], dtype=np.int32)
    H = np.zeros((N, N))
    H.flat[:: N + 1] = regularization
    return HierarchicalQP(
        H=H,
        f=np.zeros(N),
        A=Amat,
        bupper=up_all,
        blower=lo_all,
        sense=sense_arr,
        break_points=break_points,
        n_y=n,
        levels=tuple(present),
    )


# ----------------------------------------------------------------------------- numba kernel
# Codes of the kernel's inputs and outputs.
_KIND_CODES = {"equality": 0, "lower": 1, "upper": 2}
_ABSURD = ABSURD


@njit(cache=True, nogil=True)
def _orthogonalize_rows_nb(W: Array, m: int, n: int) -> None:  # pragma: no cover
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
def _clip_nb(x: float) -> float:  # pragma: no cover
    return min(max(x, -_BIG), _BIG)


@njit(cache=True, nogil=True)
def _build_hierarchy_nb(  # pragma: no cover
    J: Array,
    val: Array,
    par: Array,
    obj_start: np.ndarray,
    obj_kind: np.ndarray,
    lvl_start: np.ndarray,
    activation: bool,
    in_band: bool,
    exact: bool,
    eps: float,
):
    """The arrays of :func:`build_hierarchy` straight from the stacked objective data.

    Args:
        J: (R, n) Jacobian rows of every objective, level by level, in objective order.
        val: (R,) their values.
        par: (3, K) gain, bound and band of each objective.
        obj_start: (K + 1,) first row of each objective in J.
        obj_kind: (K,) 0 equality, 1 lower, 2 upper.
        lvl_start: (L + 1,) first objective of each level.
        activation, in_band, exact: the formulation and row-normalization choices.
        eps: the final-level regularization.

    Returns:
        (status, level, H, f, A, bupper, blower, sense, break_points, present): status 0 ok,
        1 when level ``level`` holds NaN or absurd entries (the arrays are then empty).
    """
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
    zero2 = _ZERO_ROW * _ZERO_ROW
    rtol2 = _RANK_TOL * _RANK_TOL
    for lv in range(L):
        m_eq = 0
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
                    if not abs(rhs) < _ABSURD:
                        bad = True
                    for c in range(n):
                        x = J[row, c]
                        if not abs(x) < _ABSURD:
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
            if not (abs(rhs) < _ABSURD or rhs == (-math.inf if kind == 1 else math.inf)):
                bad = True
            for c in range(n):
                if not abs(J[row, c]) < _ABSURD:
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
                    blk_sense[nb] = _SENSE_EQ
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
                    blk_lo[nb] = r if in_kind[0] == 1 else -_BIG
                    blk_up[nb] = r if in_kind[0] == 2 else _BIG
                    blk_sense[nb] = _SENSE_INEQ
                    blk_slack[nb] = -1
                    nb += 1
            bp_lvl[nl] = nb
            present[nl] = lv
            nl += 1
            continue
        scale = 1.0
        r_eq = 0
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
            if exact and r_eq:
                # Bendel-Mickey on the diagonal Gram s2: rows of equal norm sqrt(t)
                t = 0.0
                for i in range(r_eq):
                    t += s2[i]
                t /= r_eq
                tol = 1e-13 * max(t, 1e-300)
                for _it in range(r_eq):
                    i = -1
                    j = -1
                    for q in range(r_eq):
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
                        wi = work[i, c]
                        wj = work[j, c]
                        work[i, c] = cs * wi + sn * wj
                        work[j, c] = -sn * wi + cs * wj
                    s2[j] = s2[i] + s2[j] - t
                    s2[i] = t
                scale = math.sqrt(t)
            for i in range(r_eq):
                for c in range(n):
                    blk[nb, c] = work[i, c] / scale
                blk_lo[nb] = _clip_nb(work[i, n] / scale)
                blk_up[nb] = blk_lo[nb]
                blk_sense[nb] = _SENSE_EQ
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
                hard_lo[nh] = r if kind == 1 else -_BIG
                hard_up[nh] = r if kind == 2 else _BIG
                for c in range(n1):
                    blk[nb, c] = 0.0
                blk_lo[nb] = 0.0
                blk_up[nb] = 0.0
                blk_sense[nb] = _SENSE_EQ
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
            blk_lo[nb] = r if kind == 1 else -_BIG
            blk_up[nb] = r if kind == 2 else _BIG
            blk_sense[nb] = _SENSE_INEQ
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
        sense[h] = _SENSE_INEQ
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


_LAYOUTS: dict[tuple[Any, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_MAX_LAYOUTS = 64


def _layout(levels: tuple[Level, ...], objs: list[Objective]) -> tuple[np.ndarray, ...]:
    """(obj_start, obj_kind, lvl_start) of a level structure, cached between ticks.

    The key is the structure only (objectives per level, their kinds and row counts), which
    is constant over a run; values, Jacobians, gains, bounds and bands are read every tick.
    """
    key = (
        tuple([len(lv.objectives) for lv in levels]),
        tuple([o.kind for o in objs]),
        tuple([o.value.shape[0] for o in objs]),
    )
    layout = _LAYOUTS.get(key)
    if layout is None:
        if len(_LAYOUTS) >= _MAX_LAYOUTS:
            _LAYOUTS.clear()
        counts, kinds, rows = key
        layout = (
            np.concatenate([[0], np.cumsum(rows, dtype=np.int64)]).astype(np.int64),
            np.array([_KIND_CODES[k] for k in kinds], dtype=np.int64),
            np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int64),
        )
        _LAYOUTS[key] = layout
    return layout


def build_hierarchy_fast(
    stack: Stack,
    options: FormulationOptions = DEFAULT_OPTIONS,
    regularization: float = 1.0,
    row_normalization: str = "exact",
) -> HierarchicalQP:
    """:func:`build_tasks` + :func:`find_bad_numbers` + :func:`build_hierarchy` in one pass.

    The same hierarchical QP (the same rows up to an orthogonal rotation within each
    multi-row equality level, which leaves the level's cost unchanged), built by one compiled
    kernel from the stacked objective data: one ``np.concatenate`` each for the Jacobians
    and the values, one array of gains, bounds and bands, and a layout cached per level
    structure. The rank-revealing compression of a multi-row equality level is a one-sided
    Jacobi orthogonalization of its rows (Hestenes), equivalent to the SVD of the
    reference: it yields rows ``S_r V_r'`` and right-hand sides ``U_r' b`` up to the order
    and signs of the rows.

    Raises:
        ValueError: on NaN or absurd entries, or Jacobians of the wrong shape.
    """
    levels = stack.levels
    objs = [o for lv in levels for o in lv.objectives]
    obj_start, obj_kind, lvl_start = _layout(levels, objs)
    J = np.concatenate([o.jacobian for o in objs], dtype=np.float64)
    val = np.concatenate([o.value for o in objs], dtype=np.float64)
    par = np.array(
        [[o.gain for o in objs], [o.bound for o in objs], [o.band for o in objs]], dtype=np.float64
    )
    R = int(obj_start[-1])
    if J.shape != (R, stack.n) or val.shape != (R,):
        raise ValueError(
            f"stacked Jacobians {J.shape} and values {val.shape} do not match "
            f"({R}, {stack.n}) rows and columns"
        )
    status, lv, H, f, A, bu, bl, sense, bp, present = _build_hierarchy_nb(
        J,
        val,
        par,
        obj_start,
        obj_kind,
        lvl_start,
        options.inequality_bound == "activation",
        options.inequality_inclusion == "in_band",
        row_normalization == "exact",
        float(regularization),
    )
    if status:
        raise ValueError(
            f"level {levels[lv].name!r}: non-finite or absurd entries (NaN or beyond {ABSURD:g})"
        )
    return HierarchicalQP(
        H=H,
        f=f,
        A=A,
        bupper=bu,
        blower=bl,
        sense=sense,
        break_points=bp,
        n_y=stack.n,
        levels=tuple(present.tolist()),
    )


def solve_hierarchy(
    hqp: HierarchicalQP,
    primal_tol: float,
    rho_soft: float,
    iter_limit: int,
    check: bool = True,
) -> tuple[Array | None, str, int]:
    """Solve a :class:`HierarchicalQP` with DAQP.

    Args:
        hqp: the hierarchical QP.
        primal_tol, rho_soft, iter_limit: DAQP settings.
        check: verify that sizes and break points are consistent first (DAQP reads out of
            bounds otherwise); False only for QPs of :func:`build_hierarchy_fast`, which
            are consistent by construction.

    Returns:
        (y or None, reason when None, DAQP iteration count).
    """
    import daqp

    bp = hqp.break_points
    M = hqp.A.shape[0]
    if check and (  # DAQP reads out of bounds on inconsistent input: refuse it
        hqp.sense.shape != (M,)
        or hqp.bupper.shape != (M,)
        or hqp.blower.shape != (M,)
        or (bp.size and (bp[-1] != M or (np.diff(bp) < 0).any() or bp[0] < 0))
    ):
        return None, "inconsistent hierarchical QP (break points or sizes)", 0
    try:
        x, _fval, flag, info = daqp.solve(
            hqp.H,
            hqp.f,
            hqp.A,
            hqp.bupper,
            hqp.blower,
            hqp.sense,
            hqp.break_points,
            primal_tol=primal_tol,
            rho_soft=rho_soft,
            iter_limit=iter_limit,
        )
    except Exception as exc:  # the extension raises on malformed input
        return None, f"daqp raised {type(exc).__name__}: {exc}", 0
    iters = int(info.get("iterations", 0))
    if flag not in _EXIT_OK:
        return None, f"daqp exit flag {flag} ({_EXIT_NAMES.get(flag, 'unknown')})", iters
    y = np.asarray(x[: hqp.n_y], dtype=float)
    if not np.isfinite(y).all():
        return None, "daqp returned non-finite values", iters
    return y, "", iters


def _lex_better(r1: list[float], r2: list[float], tol: float) -> bool:
    """True when residuals r1 are lexicographically smaller than r2 (beyond tol)."""
    for a, b in zip(r1, r2, strict=True):
        if a < b - tol:
            return True
        if a > b + tol:
            return False
    return False


_DAQP_NUMERICAL = ("daqp exit flag", "daqp returned non-finite")
"""Reasons of :func:`solve_hierarchy` that a retry or the cascade may cure."""

VERIFY_ZERO = 1e-8
"""A level whose residual at y is at most this [rate units] counts as optimal (its cost
cannot go below 0, so it is within 1e-8 of its optimum, under the 1e-7 tie tolerance)."""

VERIFY_ACTIVE = 1e-7
"""An earlier inequality row within this of its bound at y counts as active [rate units]."""

VERIFY_STATIONARITY = 1e-7
"""Largest accepted relative stationarity error ``||rho|| / (||[A; C]||_F r)`` of a level
with residual r > :data:`VERIFY_ZERO` (see :func:`verify_lexicographic`)."""


def verify_lexicographic(tasks: list[LevelTask], y: Array) -> int:
    """Check the first-order optimality (KKT) of ``y`` level by level; -1 when it passes.

    Level k minimizes the convex, differentiable ``f_k(y) = ||A y - b||^2 + ||viol(C y)||^2``
    over the optimal set S of the levels before it. When y is optimal for those levels, S
    near y is the polyhedron of the cascade's frozen constraints (:func:`freeze_level`):
    ``E y' = E y`` for every earlier equality row, and ``C_i y' >= C_i y`` (lower) or
    ``<= C_i y`` (upper) for every earlier inequality row at or past its bound at y (within
    :data:`VERIFY_ACTIVE`); rows strictly inside their bounds are not active. y minimizes
    f_k over S if and only if

        g = A'(A y - b) + C' viol = E' mu + sum_i nu_i s_i C_i',   nu >= 0

    (s_i = +1 lower, -1 upper). The check removes the free part ``E' mu`` by projecting on
    the null space of E, solves the sign-constrained part by NNLS, and accepts when the
    remaining error rho satisfies ``||rho|| <= VERIFY_STATIONARITY ||[A; C]||_F r`` (r the
    level's residual). By convexity ``f_k(y) - f_k* <= 2 ||rho|| ||y - y*||`` (plus
    ``2 nu' VERIFY_ACTIVE`` for near-active rows), so the residual is within about
    ``2e-7 ||[A; C]|| ||y - y*||`` of its optimum; levels with ``r <= VERIFY_ZERO`` pass
    outright. Going down the levels, each pass certifies the set S of the next one.

    Measured on 1460 random conflicting stacks (``tests/test_qp_methods._random_specs``)
    and the paper's start state: DAQP's answers reach at most 1.4e-8, and answers moved by
    1e-5 in a random direction (lexicographically worse by more than 1e-7) at least 1.3e-5.
    A failed check is not a proof of suboptimality (degenerate multipliers, or a point
    optimal only to DAQP's tolerance): the caller then runs the cascade.

    Returns:
        -1 when every level passes, else the index (into tasks) of the first that fails.
    """
    from scipy.optimize import nnls

    n = y.shape[0]
    E = np.zeros((0, n))  # orthonormal basis of the earlier equality rows
    F = np.zeros((0, n))  # signed normals of the earlier active inequality rows
    for k, t in enumerate(tasks):
        if not t.m:
            continue
        r_eq = t.A @ y - t.b
        cy = t.C @ y
        viol = np.maximum(cy - t.u, 0.0) - np.maximum(t.l - cy, 0.0)
        r = math.sqrt(float(r_eq @ r_eq + viol @ viol))
        if r > VERIFY_ZERO:
            g = t.A.T @ r_eq + t.C.T @ viol
            scale = math.sqrt(float(np.sum(t.A * t.A) + np.sum(t.C * t.C))) * r
            gp = g - E.T @ (E @ g) if E.shape[0] else g
            if F.shape[0]:
                Fp = F - (F @ E.T) @ E if E.shape[0] else F
                _, rho = nnls(Fp.T, gp)
            else:
                rho = float(np.linalg.norm(gp))
            if not rho <= VERIFY_STATIONARITY * scale:
                return k
        if t.m_eq:
            E = compute_row_basis(np.vstack([E, t.A]) if E.shape[0] else t.A)
        if t.m_in:
            F = np.vstack([F, t.C[cy <= t.l + VERIFY_ACTIVE], -t.C[cy >= t.u - VERIFY_ACTIVE]])
    return -1


def lexicographic_optimum(
    stack: Stack,
    options: FormulationOptions = DEFAULT_OPTIONS,
    primal_tol: float = 1e-9,
    rho_soft: float = 1e-6,
    cross_check: bool = True,
    verify: bool = True,
) -> tuple[Array, list[float]]:
    """The exact lexicographic optimum of ``stack.levels`` (oracle of priority fidelity).

    DAQP's hierarchical mode (this module), cross-checked by default against the proxsuite
    Kanoun cascade at tight tolerance: the lexicographically better of the two is returned
    (DAQP 0.11 returned a suboptimal level on about 1 in 200 random conflicting stacks).
    With ``verify`` (default) the cascade is skipped when DAQP's answer passes the KKT
    check of :func:`verify_lexicographic` (about 0.1-0.3 ms instead of 5-15 ms for the
    cascade); an answer that fails it, or a DAQP failure, still goes to the cascade.

    Args:
        stack: the Stack.
        options: the formulation (default: hard bounds, every inequality included).
        primal_tol: DAQP's primal tolerance.
        rho_soft: DAQP's soft-constraint regularization.
        cross_check: cross-check DAQP's answer (default True); False returns it unchecked.
        verify: cross-check by the KKT verification first and solve the cascade only when
            it fails (default True); False always solves the cascade too.

    Returns:
        (y (n,), per-level residual norms of :func:`methods._qp_formulation.level_residuals`).

    Raises:
        RuntimeError: when every solver fails (an oracle must not fail silently).
    """
    tasks = build_tasks(stack, options)
    try:
        hqp = build_hierarchy_fast(stack, options, 1.0, "exact")
    except (ValueError, FloatingPointError) as exc:
        y, reason = None, f"building the hierarchy failed: {exc}"
    else:
        y, reason, _ = solve_hierarchy(hqp, primal_tol, rho_soft, 1000, check=False)
    res = [t.residual(y) for t in tasks] if y is not None else None
    if cross_check and not (verify and y is not None and verify_lexicographic(tasks, y) < 0):
        from methods.cascade_qp import CascadeQpProxsuite

        cmd = CascadeQpProxsuite(
            options.inequality_bound, options.inequality_inclusion, eps_abs=1e-10
        ).solve(stack)
        if cmd.ok:
            y2 = cmd.y
            res2 = [t.residual(y2) for t in tasks]
            if res is None or _lex_better(res2, res, 1e-7):
                y, res = y2, res2
        elif y is None:
            reason += f"; cascade: {cmd.reason}"
    if y is None or res is None:
        raise RuntimeError(f"lexicographic_optimum: {reason}")
    return y, res


@register_method(
    "hqp_daqp",
    family="exact hierarchical QP",
    description="DAQP hierarchical mode: exact lexicographic optimum, inequalities at any level",
    requires=("daqp",),
)
class HqpDaqp(Method):
    """Exact lexicographic optimum of the shared formulation in one DAQP call.

    See the module docstring for the formulation and the row normalization.

    Args:
        inequality_bound: ``"hard"`` (default) or ``"activation"``: the bound in the rate
            constraint ``J y >= -gamma (sigma - b)``.
        inequality_inclusion: ``"always"`` (default) or ``"in_band"``.
        row_normalization: ``"exact"`` (default, unweighted lexicographic optimum) or
            ``"daqp"`` (DAQP's internal row normalization weighs the rows of a level).
        regularization: eps of the final ``min 0.5 eps ||x||^2`` step over y and the
            explicit slacks (default 1.0) [dimensionless].
        primal_tol: DAQP primal feasibility tolerance (default 1e-9) [rate units].
        rho_soft: DAQP soft-constraint regularization (default 1e-7, module docstring);
            per-level residuals agree with the cascade to about 1e-5.
        retry_rho_soft: rho_soft values tried in turn when the DAQP call fails (default
            (1e-6, 1e-8)); ``()`` disables the retries.
        iter_limit: DAQP iteration limit (default 1000).
        fallback: solve the tick with the proxsuite cascade when every DAQP call fails
            (default True; module docstring); False fails the tick instead.
        builder: ``"numba"`` (default, compiled one-pass builder) or ``"numpy"``
            (reference builder); see the module docstring.
    """

    def __init__(
        self,
        inequality_bound: str = "hard",
        inequality_inclusion: str = "always",
        row_normalization: str = "exact",
        regularization: float = 1.0,
        primal_tol: float = 1e-9,
        rho_soft: float = 1e-7,
        retry_rho_soft: tuple[float, ...] = (1e-6, 1e-8),
        iter_limit: int = 1000,
        fallback: bool = True,
        builder: str = "numba",
        **params: Any,
    ) -> None:
        super().__init__(**params)
        self.builder = check_choice("builder", builder, BUILDERS)
        check_choice("inequality_bound", inequality_bound, INEQUALITY_BOUNDS)
        check_choice("inequality_inclusion", inequality_inclusion, INEQUALITY_INCLUSIONS)
        self.options = FormulationOptions(inequality_bound, inequality_inclusion)
        self.row_normalization = check_choice(
            "row_normalization", row_normalization, ROW_NORMALIZATIONS
        )
        self.regularization = check_positive("regularization", regularization)
        self.primal_tol = check_positive("primal_tol", primal_tol)
        self.rho_soft = check_positive("rho_soft", rho_soft)
        self.retry_rho_soft = tuple(
            check_positive("retry_rho_soft", r) for r in tuple(retry_rho_soft)
        )
        self.iter_limit = check_positive_int("iter_limit", iter_limit)
        if not isinstance(fallback, bool):
            raise ValueError(f"fallback must be True or False, got {fallback!r}")
        self.fallback = fallback
        self._cascade: Method | None = None
        self.retries = 0  # ticks solved by a retry_rho_soft value (since the last reset)
        self.fallbacks = 0  # ticks solved by the cascade (since the last reset)

    def reset(self) -> None:
        self.retries = 0
        self.fallbacks = 0
        if self._cascade is not None:
            self._cascade.reset()

    def setup(self, stack: Stack) -> None:
        """Compile the builder kernel (numba, cached on disk) on the first stack (untimed)."""
        try:
            self.build(stack)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            pass  # solve reports it

    def build(self, stack: Stack) -> HierarchicalQP:
        """The hierarchical QP of this stack (inspectable without solving).

        Raises:
            ValueError: on NaN or absurd entries (a stack built with ``validate=False``).
        """
        if self.builder == "numba":
            return build_hierarchy_fast(
                stack, self.options, self.regularization, self.row_normalization
            )
        tasks = build_tasks(stack, self.options)
        bad = find_bad_numbers(tasks)
        if bad:
            raise ValueError(bad)
        return build_hierarchy(tasks, stack.n, self.regularization, self.row_normalization)

    def solve(self, stack: Stack) -> Command:
        try:
            hqp = self.build(stack)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            return Command.failure(stack, f"building the hierarchy failed: {exc}")
        y, reason, iters = solve_hierarchy(
            hqp, self.primal_tol, self.rho_soft, self.iter_limit, check=self.builder != "numba"
        )
        retries = 0
        if y is None and reason.startswith(_DAQP_NUMERICAL):
            for rho in self.retry_rho_soft:
                retries += 1
                y, _, it = solve_hierarchy(hqp, self.primal_tol, rho, self.iter_limit, False)
                iters += it
                if y is not None:
                    self.retries += 1
                    break
        diag = {"iterations": float(iters), "rho_retries": float(retries), "fallback": 0.0}
        if y is None and self.fallback:
            cmd = self._solve_cascade(stack)
            if cmd.ok:
                self.fallbacks += 1
                diag["fallback"] = 1.0
                return Command.from_y(cmd.y, stack.n_arm, diag)
            reason += f"; cascade fallback: {cmd.reason}"
        if y is None:
            return Command.failure(stack, reason, **diag)
        return Command.from_y(y, stack.n_arm, diag)

    def _solve_cascade(self, stack: Stack) -> Command:
        """The same lexicographic problem by the proxsuite cascade (created on first use)."""
        if self._cascade is None:
            from methods.cascade_qp import CascadeQpProxsuite

            self._cascade = CascadeQpProxsuite(
                self.options.inequality_bound, self.options.inequality_inclusion
            )
        try:
            return self._cascade.solve(stack)
        except Exception as exc:  # the fallback must not stop the run either
            return Command.failure(stack, f"{type(exc).__name__}: {exc}")
