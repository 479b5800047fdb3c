"""Exact hierarchical QP: DAQP's hierarchical mode on the shared formulation.

All levels go to one ``daqp.solve(H, f, A, bupper, blower, sense, break_points)`` call.
DAQP solves the lexicographic problem

    for k = 1..L:  min ||slack_k||^2  over the optimal set of levels 1..k-1

with the constraint rows of level k split off by ``break_points`` (the first, here usually
empty, block is hard), and finally ``min 0.5 y' H y`` over what is left: with ``H = eps I``
(``regularization``; ``H=None`` failed in daqp 0.11.0) the answer is the minimum-norm point
of the last optimal set. The rows are those of :mod:`methods._qp_formulation`: equality
rows ``J y = -gamma (value - bound)`` and one rate constraint per inequality objective.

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

Single-row levels (every inequality of the paper except the joint limits) and levels whose
rows already have equal norms need neither. ``row_normalization="daqp"`` passes the rows as
built and accepts DAQP's weighting (cheaper; differs only on levels whose rows conflict
among themselves and have different norms).

Also provides :func:`lexicographic_optimum`, the oracle of the priority-fidelity metrics.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from bench.contract import Array, Command, Method, Stack
from bench.registry import register_method
from methods._qp_formulation import (
    DEFAULT_OPTIONS,
    INEQUALITY_BOUNDS,
    INEQUALITY_INCLUSIONS,
    FormulationOptions,
    LevelTask,
    build_tasks,
    check_choice,
    check_positive,
    find_bad_numbers,
)

ROW_NORMALIZATIONS: tuple[str, ...] = ("exact", "daqp")

_SENSE_INEQ = 0
_SENSE_EQ = 5
_BIG = 1e30  # DAQP's infinity
_ZERO_ROW = 1e-14
_RANK_TOL = 1e-10  # relative singular-value threshold of the compression
_EXIT_OK = (1, 2)  # optimal, soft optimal (some slack non-zero)
_EXIT_NAMES = {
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
        if m_eq > 1:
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


def solve_hierarchy(
    hqp: HierarchicalQP, primal_tol: float, rho_soft: float, iter_limit: int
) -> tuple[Array | None, str, int]:
    """Solve a :class:`HierarchicalQP` with DAQP.

    Returns:
        (y or None, reason when None, DAQP iteration count).
    """
    import daqp

    bp = hqp.break_points
    M = hqp.A.shape[0]
    if (  # DAQP reads out of bounds on inconsistent input: refuse it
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


def lexicographic_optimum(
    stack: Stack,
    options: FormulationOptions = DEFAULT_OPTIONS,
    primal_tol: float = 1e-9,
    rho_soft: float = 1e-6,
    cross_check: bool = True,
) -> tuple[Array, list[float]]:
    """The exact lexicographic optimum of ``stack.levels`` (oracle of priority fidelity).

    DAQP's hierarchical mode (this module), cross-checked by default against the proxsuite
    Kanoun cascade at tight tolerance: the lexicographically better of the two is returned
    (DAQP 0.11 returned a suboptimal level on about 1 in 200 random conflicting stacks).

    Args:
        stack: the Stack.
        options: the formulation (default: hard bounds, every inequality included).
        primal_tol: DAQP's primal tolerance.
        rho_soft: DAQP's soft-constraint regularization.
        cross_check: also solve the cascade and keep the better answer (default True).

    Returns:
        (y (n,), per-level residual norms of :func:`methods._qp_formulation.level_residuals`).

    Raises:
        RuntimeError: when every solver fails (an oracle must not fail silently).
    """
    tasks = build_tasks(stack, options)
    hqp = build_hierarchy(tasks, stack.n, 1.0, "exact")
    y, reason, _ = solve_hierarchy(hqp, primal_tol, rho_soft, 1000)
    res = [t.residual(y) for t in tasks] if y is not None else None
    if cross_check:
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
        regularization: eps of the final ``min 0.5 eps ||y||^2`` step (default 1e-10).
        primal_tol: DAQP primal feasibility tolerance (default 1e-10) [rate units].
        rho_soft: DAQP soft-constraint regularization (default 1e-10); constraints of soft
            levels are met to about this much, so keep it near ``primal_tol``.
        iter_limit: DAQP iteration limit (default 1000).
    """

    def __init__(
        self,
        inequality_bound: str = "hard",
        inequality_inclusion: str = "always",
        row_normalization: str = "exact",
        regularization: float = 1.0,
        primal_tol: float = 1e-9,
        rho_soft: float = 1e-6,
        iter_limit: int = 1000,
        **params: Any,
    ) -> None:
        super().__init__(**params)
        check_choice("inequality_bound", inequality_bound, INEQUALITY_BOUNDS)
        check_choice("inequality_inclusion", inequality_inclusion, INEQUALITY_INCLUSIONS)
        self.options = FormulationOptions(inequality_bound, inequality_inclusion)
        self.row_normalization = check_choice(
            "row_normalization", row_normalization, ROW_NORMALIZATIONS
        )
        self.regularization = check_positive("regularization", regularization)
        self.primal_tol = check_positive("primal_tol", primal_tol)
        self.rho_soft = check_positive("rho_soft", rho_soft)
        if int(iter_limit) < 1:
            raise ValueError(f"iter_limit must be a positive integer, got {iter_limit!r}")
        self.iter_limit = int(iter_limit)

    def build(self, stack: Stack) -> HierarchicalQP:
        """The hierarchical QP of this stack (inspectable without solving).

        Raises:
            ValueError: on NaN or absurd entries (a stack built with ``validate=False``).
        """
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
        y, reason, iters = solve_hierarchy(hqp, self.primal_tol, self.rho_soft, self.iter_limit)
        if y is None:
            return Command.failure(stack, reason, iterations=float(iters))
        return Command.from_y(y, stack.n_arm, {"iterations": float(iters)})
