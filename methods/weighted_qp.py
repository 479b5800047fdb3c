"""Weighted single QP: every objective in one cost with priority weights, hard joint limits.

What pink and mink do, and what most users run today. With the rows of
:mod:`methods.qp_formulation` (equality rows ``A_k y = b_k``, rate constraints
``l_k <= C_k y <= u_k``) and levels k = 0..L-1, highest priority first::

    min_{y, s}  sum_k w_k ||A_k y - b_k||^2  +  sum_{soft rows i} w_k(i) s_i^2  +  eps ||y||^2
    s.t.        l_h <= C_h y <= u_h                     hard rows (joint-limit levels)
                l_i <= C_i y - s_i <= u_i               soft inequality rows

* **Weights** ``w_k = base^(L-1-k)`` (geometric; the last level has weight 1). Default
  ``base = 4``: with the paper's ten levels the weights span 4^9 = 2.6e5, the range of the
  handful of task costs pink and mink users set; a larger base approaches strict priority
  but ill-conditions the QP (docs/decisions.md, "Weighted QP base"), and no finite base
  gives strict priorities.
* **Hard rows**: the inequality rows of the joint-limit levels (``hard_levels``) are hard
  constraints, as pink's and mink's configuration limits are; their equality rows (if any)
  stay weighted costs.
* **Soft inequalities**: every other inequality is a slack-relaxed rate constraint whose
  squared violation is weighted by its level's weight. By default only rows in their
  activation region enter (``inequality_inclusion="in_band"``), the way a user switches a
  limit task on near the limit. This is *not* only a smaller QP than ``"always"``: a row
  outside its band is still a rate constraint ``J y >= -gamma (sigma - b)`` under
  ``"always"``, and it is met or not depending on how fast sigma approaches its bound. When
  sigma enters the band faster than gamma times its distance to the bound, the row switches
  on already violated under ``"in_band"``: its weighted squared slack appears at once in the
  cost and the command jumps (``weighted_qp.damped`` on ``paper_sim``: the elbow row at
  t = 0.55 s, a 0.82 rad/s step at 100 and at 400 Hz). Under ``"always"`` the row was
  already in the QP, its slack grows continuously, and the damped law is continuous
  (docs/decisions.md, "qp variants").
* **Regularization** ``eps ||y||^2`` (default 1e-6) keeps the QP strictly convex on
  rank-deficient stacks, like pink's and mink's damping terms; the variants
  ``weighted_qp.damped`` and ``weighted_qp.always`` use the damping chosen by a sweep.

Back-ends: ``solver="daqp"`` (default; dense dual active set) or ``"proxsuite"`` (dense
proxqp, persistent, warm-started with ``warm_start``). When DAQP fails numerically (any exit
flag but optimal and infeasible) the same QP goes to proxsuite (``fallback``), counted as
``diagnostics["fallback_proxsuite"] = 1``. A QP whose hard rows are infeasible
(rank-deficient joint-limit rows asking for incompatible rates) returns ``Command.failure``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from bench.contract import Array, Command, Method, Stack
from bench.params import Param
from bench.registry import register_method, register_variant
from methods.options import (
    FORMULATION_OPTIONS,
    MAX_INNER_ITER,
    TupleParam,
    flag,
    qp_settings,
)
from methods.qp_formulation import (
    BadNumbersError,
    DenseQP,
    FormulationOptions,
    LevelTask,
    build_tasks,
    find_bad_numbers,
)

SOLVERS: tuple[str, ...] = ("daqp", "proxsuite")
_BIG = 1e30

WEIGHTED_PARAMS: tuple[Param, ...] = (
    Param(
        "base",
        4.0,
        "geometric weight base, w_k = base^(L-1-k) (docs/decisions.md, Weighted QP base)",
        low=1.0,
        low_open=True,
    ),
    TupleParam(
        "hard_levels",
        "auto",
        "levels whose inequality rows are hard constraints: auto (the joint-limit levels), "
        "none, or a list of level names",
        type="str",
        choices=("auto", "none"),
    ),
    FORMULATION_OPTIONS[0],
    FORMULATION_OPTIONS[1].with_default("in_band"),
    Param("solver", "daqp", "QP solver", type="str", choices=SOLVERS),
    *qp_settings(
        tolerance=1e-9,
        max_iter=1000,
        warm_start=True,
        regularization=1e-6,
        regularization_positive=True,
    ),
    MAX_INNER_ITER,
    flag(
        "fallback",
        True,
        "with solver daqp, solve the QP with proxsuite when DAQP fails numerically and count "
        "it (diag fallback_proxsuite); False fails the tick",
    ),
)


def select_hard_levels(stack: Stack, hard_levels: str | tuple[str, ...]) -> list[bool]:
    """Which levels of ``stack.levels`` have hard inequality rows.

    Args:
        stack: the Stack.
        hard_levels: ``"auto"``: levels named ``"joint_limits"`` or whose objectives are all
            named ``"joint_limit*"``, else the first level when it holds only inequalities
            (the paper puts the joint limits first); ``"none"``; or a tuple of level names.
    """
    levels = stack.levels
    if hard_levels == "none":
        return [False] * len(levels)
    if isinstance(hard_levels, tuple):
        names = set(hard_levels)
        return [lv.name in names for lv in levels]
    flags = [
        lv.name == "joint_limits" or all(o.name.startswith("joint_limit") for o in lv.objectives)
        for lv in levels
    ]
    if not any(flags) and levels and levels[0].is_inequality:
        flags[0] = True
    return flags


def build_weighted_qp(
    tasks: list[LevelTask], hard: list[bool], weights: Array, regularization: float
) -> DenseQP:
    """The single weighted QP (no equality constraints) over ``x = [y; s]``.

    Args:
        tasks: the level tasks, highest priority first.
        hard: per level, True when its inequality rows are hard constraints.
        weights: (L,) level weights.
        regularization: eps of ``eps ||y||^2``.

    Returns:
        The QP, with ``0.5 x'Hx + g'x`` equal to half the cost above plus a constant.
    """
    n = tasks[0].A.shape[1] if tasks else 0
    soft = [t.m_in if not h else 0 for t, h in zip(tasks, hard, strict=True)]
    p = sum(soft)
    N = n + p
    H = np.zeros((N, N))
    g = np.zeros(N)
    Hy = H[:n, :n]
    Hy.flat[:: n + 1] = regularization
    rows: list[Array] = []
    lo: list[Array] = []
    up: list[Array] = []
    j = n
    for t, h, w, ps in zip(tasks, hard, weights, soft, strict=True):
        if t.m_eq:
            Hy += w * (t.A.T @ t.A)
            g[:n] -= w * (t.A.T @ t.b)
        if not t.m_in:
            continue
        block = np.zeros((t.m_in, N))
        block[:, :n] = t.C
        if not h:
            block[:, j : j + ps].flat[:: ps + 1] = -1.0
            H[j : j + ps, j : j + ps].flat[:: ps + 1] = w
            j += ps
        rows.append(block)
        lo.append(t.l)
        up.append(t.u)
    C = np.vstack(rows) if rows else np.zeros((0, N))
    return DenseQP(
        H=H,
        g=g,
        A=np.zeros((0, N)),
        b=np.zeros(0),
        C=C,
        l=np.concatenate(lo) if lo else np.zeros(0),
        u=np.concatenate(up) if up else np.zeros(0),
        n_y=n,
    )


@register_method(
    "weighted_qp",
    family="weighted QP",
    description="all objectives in one weighted QP (geometric weights), hard joint limits",
    requires=("daqp",),
    tags=("compared", "continuity"),
)
class WeightedQp(Method):
    """One weighted QP per tick (module docstring). Parameters: :data:`WEIGHTED_PARAMS`;
    ``max_iter`` bounds DAQP's iterations and proxsuite's outer ones (with
    ``max_inner_iter`` its inner ones: unbounded, a fallback solve at 20 levels of the cost
    curves ran 10000 outer iterations, 159 s); ``warm_start`` is proxsuite's."""

    PARAMS = WEIGHTED_PARAMS
    perf_target_us: ClassVar[float | None] = None

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        p = self.params
        self.options = FormulationOptions(p["inequality_bound"], p["inequality_inclusion"])
        self._hard_options = FormulationOptions(p["inequality_bound"], "always")
        self._prox: tuple[tuple[int, int], Any] | None = None  # (dims, persistent solver)

    def build(self, stack: Stack) -> DenseQP:
        """The weighted QP of this stack (inspectable without solving).

        Raises:
            BadNumbersError: NaN or absurd entries (a stack built with ``validate=False``).
        """
        hard = select_hard_levels(stack, self.params["hard_levels"])
        soft_tasks = build_tasks(stack, self.options)
        if any(hard) and self.options.inequality_inclusion != "always":
            hard_tasks = build_tasks(stack, self._hard_options)
            tasks = [
                ht if h else st for h, ht, st in zip(hard, hard_tasks, soft_tasks, strict=True)
            ]
        else:
            tasks = soft_tasks
        bad = find_bad_numbers(tasks)
        if bad:
            raise BadNumbersError(bad)
        L = len(tasks)
        weights = self.params["base"] ** np.arange(L - 1, -1, -1, dtype=float)
        return build_weighted_qp(tasks, hard, weights, self.params["regularization"])

    def solve(self, stack: Stack) -> Command:
        try:
            qp = self.build(stack)
        except BadNumbersError as exc:
            return Command.failure(stack, f"building the weighted QP failed: {exc}")
        solver = self.params["solver"]
        x, reason, numerical = self._call(solver, qp)
        diag = {"fallback_proxsuite": 0.0}
        if x is None and numerical and self.params["fallback"] and solver == "daqp":
            x, reason2, _ = self._call("proxsuite", qp)
            if x is None:
                reason += f"; proxsuite fallback: {reason2}"
            else:
                diag["fallback_proxsuite"] = 1.0
        if x is None:
            return Command.failure(stack, reason, **diag)
        return Command.from_y(x[: qp.n_y], stack.n_arm, diag)

    def _call(self, solver: str, qp: DenseQP) -> tuple[Array | None, str, bool]:
        """(x, "", True) or (None, reason, numerical); numerical is False when the hard rows
        are infeasible (no other solver can help)."""
        x, reason = self._solve_daqp(qp) if solver == "daqp" else self._solve_prox(qp)
        if x is None:
            return None, reason, "infeasible" not in reason
        if not np.isfinite(x[: qp.n_y]).all():
            return None, f"{solver} returned non-finite values", True
        return x, "", True

    def _solve_daqp(self, qp: DenseQP) -> tuple[Array | None, str]:
        import daqp

        bu = np.clip(qp.u, -_BIG, _BIG)
        bl = np.clip(qp.l, -_BIG, _BIG)
        sense = np.zeros(qp.C.shape[0], dtype=np.int32)
        x, _f, flag, _info = daqp.solve(
            qp.H,
            qp.g,
            qp.C,
            bu,
            bl,
            sense,
            primal_tol=self.params["tolerance"],
            iter_limit=self.params["max_iter"],
        )
        if flag not in (1, 2):
            return None, f"daqp exit flag {flag}" + (
                " (hard rows infeasible)" if flag == -1 else ""
            )
        return np.asarray(x, dtype=float), ""

    def _solve_prox(self, qp: DenseQP) -> tuple[Array | None, str]:
        import proxsuite

        N, n_in = qp.H.shape[0], qp.C.shape[0]
        C, lo, up = (qp.C, qp.l, qp.u) if n_in else (None, None, None)
        key = (N, n_in)
        if self.params["warm_start"] and self._prox is not None and self._prox[0] == key:
            solver = self._prox[1]
            solver.update(H=qp.H, g=qp.g, C=C, l=lo, u=up)
        else:
            solver = proxsuite.proxqp.dense.QP(N, 0, n_in)
            s = solver.settings
            s.eps_abs = self.params["tolerance"]
            s.eps_rel = 0.0
            s.max_iter = self.params["max_iter"]
            s.max_iter_in = self.params["max_inner_iter"]
            s.verbose = False
            s.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            solver.init(qp.H, qp.g, None, None, C, lo, up)
            self._prox = (key, solver)
        solver.solve()
        status = solver.results.info.status
        if status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            self._prox = None
            return None, f"proxsuite status {status.name}"
        return np.array(solver.results.x), ""


DAMPING = 1e-3
"""The damping eps of ``weighted_qp.damped`` and ``weighted_qp.always`` (docs/decisions.md,
qp variants: the sweep)."""

register_variant(
    "weighted_qp.damped",
    "weighted_qp",
    description="weighted_qp with the damping eps ||y||^2 chosen by a sweep (rows in band only)",
    tags=("compared", "continuity"),
    regularization=DAMPING,
)
register_variant(
    "weighted_qp.always",
    "weighted_qp",
    description="weighted_qp.damped with every inequality row in the QP "
    "(inequality_inclusion='always'): no row switches on already violated",
    tags=("compared", "continuity"),
    regularization=DAMPING,
    inequality_inclusion="always",
)
