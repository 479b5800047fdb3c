"""The level driver of the cascades: one QP per level, optima frozen (Kanoun et al. 2011).

For each level k = 1..L in priority order, with the level's equality rows ``A y = b`` and
rate constraints ``l <= C y <= u`` from :mod:`methods.qp_formulation`::

    min_{y, w}  ||A y - b||^2 + ||w||^2 + eps ||y||^2
    s.t.        l <= C y - w <= u               this level, inequality rows with slacks w
                E y = e                         earlier equality rows at their optimum
                fl <= F y <= fu                 earlier inequality rows, relaxed by their
                                                optimal slacks

(:func:`methods.cascade.frozen.build_cascade_qp`, constraint rows of unit norm, so that the
back-ends' primal tolerances are distances in y on rows of norm 1e-3 and 1e3 alike), then
freeze the optimum. ``eps`` (``regularization``) keeps each QP strictly convex; it is the
per-level Tikhonov term of OpenSoT's iHQP (a regularization task added to every level's
cost), and biases each level's optimum by O(eps). ``last_level_damping`` lambda adds
``lambda ||y||^2`` to the cost of the last level only (the damped lowest level): its optimum
becomes unique and continuous in the data, the levels above keep their optima, and the
minimum-norm step after it changes nothing beyond the solver's tolerance (the damped optimum
is already the minimum-norm point of the last level's optimal set), so the damped variants
switch it off; the answer is then verified against the damped problem (the last level with
the rows ``sqrt(lambda) I y = 0``, :func:`methods.hqp.formulation.damp_task`). A level
without equality rows whose rows the current y already meets is frozen without a QP (zero
cost, the same frozen rows; on the paper's start state 5 of 10 levels). After the last
level, the minimum-norm step of :mod:`methods.cascade.min_norm`.

Exact or failed. The answer is verified (:func:`methods.hqp.verify.certify_lexicographic`:
every level residual within ``verify_tolerance`` of the level scale of an exact optimum
crossed over from it, and, after the minimum-norm step, ``||y||^2`` within
:data:`methods.hqp.verify.MIN_NORM_TOL` ``(1 + ||x||)^2`` of the exact minimum-norm point
x's) before it is returned. Second attempts, counted in
``Command.diagnostics`` (``fallback=True``):

* a level QP that fails (a solver status other than solved) is solved again cold, with a
  fresh solver (``fallback_levels``, the number of such levels); a second failure fails the
  tick with the level and the solver's status;
* an answer that does not verify, warm-started or with a retried level, is solved again
  cold from scratch, every level with a fresh solver (``cold_resolve`` = 1: warm starts may
  not change the answer beyond the tolerance); a cold answer that does not verify fails the
  tick with the reason;
* (``polish``) when neither answer verifies, the exact point crossed over from it is
  returned (``fallback_polish`` = 1): every level certified by its KKT conditions, not
  necessarily the minimum-norm point of the last optimal set. On ``paper_sim`` every
  undamped cascade needs it on the flat vehicle-motion level, whose residual the
  first-order solvers meet only to about the square root of their cost tolerance
  (1e-6 against the 5e-7 of ``verify_tolerance``), and whose cold re-solve may stop at
  the iteration limit;
* a failed minimum-norm step keeps the last level's y, lexicographically optimal but not of
  minimum norm (``fallback_min_norm`` = 1; verified without the minimum-norm claim).

The tick fails (``Command.failure``) on NaN or absurd entries, a solver reporting success
with non-finite numbers, a singular value decomposition that does not converge, and on any
failure with ``fallback=False``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from bench.contract import Array, Command, Method, Stack
from bench.params import Param
from bench.registry import register_variant
from methods.cascade.frozen import Frozen, freeze_level
from methods.cascade.min_norm import StepResult, minimum_norm_step
from methods.hqp.formulation import damp_task
from methods.hqp.verify import Certificate, certify_lexicographic
from methods.options import FORMULATION_OPTIONS, flag
from methods.qp_formulation import FormulationOptions, LevelTask, build_tasks, find_bad_numbers

FAMILY = "cascaded QPs"

MIN_NORM_SLOT = -1
"""Level index of the minimum-norm step's QP (levels use their index)."""
MIN_NORM_MAX_ITER = 100
"""Iteration limit of the minimum-norm step's QP (proxsuite outer and inner; OSQP x 20)."""

CASCADE_PARAMS: tuple[Param, ...] = (
    *FORMULATION_OPTIONS,
    flag(
        "minimum_norm",
        True,
        "after the last level, solve min ||y||^2 over the optimal set of all levels (the "
        "minimum-norm lexicographic optimum)",
    ),
    flag(
        "fallback",
        True,
        "second attempts, counted: a failing level QP solved again cold (diag "
        "fallback_levels), an answer that does not verify solved again cold from scratch "
        "(diag cold_resolve), a failing minimum-norm step replaced by the last level's y "
        "(diag fallback_min_norm); False fails the tick instead",
    ),
    flag(
        "polish",
        True,
        "when neither the warm nor the cold answer verifies, return the exact point crossed "
        "over from it (every level certified by its KKT conditions; diag fallback_polish), "
        "as hqp_daqp does; False fails the tick instead",
    ),
    flag(
        "verify",
        True,
        "certify every answer (KKT of every level, methods.hqp.verify) before returning it; "
        "False returns the cascade's answer unchecked (diag unverified = 1): for timing the "
        "solver alone, not exact-or-failed, so not in the compared suites",
    ),
    Param(
        "verify_tolerance",
        5e-7,
        "an answer is returned only when every level residual agrees with the exact point "
        "crossed over from it to this fraction of the level scale max(1, ||rhs||, r) "
        "(methods.hqp.verify)",
        low=0.0,
        low_open=True,
    ),
    Param(
        "last_level_damping",
        0.0,
        "lambda of lambda ||y||^2 added to the last level's cost, on top of regularization "
        "(a damped lowest level) [dimensionless]; 0: none (docs/decisions.md, qp variants)",
        low=0.0,
    ),
    Param(
        "min_norm_tolerance",
        None,
        "relaxation delta of the frozen bounds in the minimum-norm step [rate units]; None: "
        "10 times the back-end's tolerance",
        low=0.0,
        none_ok=True,
    ),
)
"""Parameters of every cascade back-end (each adds its QP settings)."""

CASCADE_PARAMS_NO_POLISH: tuple[Param, ...] = tuple(
    p.with_default(False) if p.name == "polish" else p for p in CASCADE_PARAMS
)
"""The cascade table with ``polish`` off by default: on the hard generator the polished
point of the osqp and Clarabel cascades was lexicographically worse than the reference on
one problem in 1000 (seed 404, level 4), so those back-ends fail instead of polishing."""


class CascadeMethod(Method):
    """Shared driver: build the tasks, solve level by level, freeze each optimum.

    A back-end implements :meth:`_solve_level` (and :meth:`_solver_tolerance`); its table is
    :data:`CASCADE_PARAMS` plus its QP settings (:func:`methods.options.qp_settings`).
    """

    perf_target_us: ClassVar[float | None] = None

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        p = self.params
        self.options = FormulationOptions(p["inequality_bound"], p["inequality_inclusion"])
        self._last_level = -2  # index of the last level of the stack being solved

    @property
    def min_norm_tolerance(self) -> float:
        """delta of the minimum-norm step [rate units] (default 10 x the solver tolerance)."""
        if self.params["min_norm_tolerance"] is not None:
            return float(self.params["min_norm_tolerance"])
        return 10.0 * self._solver_tolerance()

    def _solver_tolerance(self) -> float:
        """The back-end's absolute tolerance [rate units]."""
        return float(self.params["tolerance"])

    def _eps(self, k: int) -> float:
        """The regularization of QP k: 1 in the minimum-norm step (its whole cost), plus
        ``last_level_damping`` in the last level's QP."""
        if k == MIN_NORM_SLOT:
            return 1.0
        eps = float(self.params["regularization"])
        if k == self._last_level:
            eps += float(self.params["last_level_damping"])
        return eps

    def setup(self, stack: Stack) -> None:
        """Create the per-level solver objects on the first stack (untimed)."""
        self.solve(stack)

    def build(self, stack: Stack) -> list[LevelTask]:
        """The level tasks of this stack (inspectable without solving)."""
        return build_tasks(stack, self.options)

    def _solve_level(
        self, k: int, task: LevelTask, frozen: Frozen, cold: bool = False
    ) -> tuple[Array | None, str]:
        """Solve QP k (a level, or :data:`MIN_NORM_SLOT`); return (y, "") or (None, reason).
        ``cold``: a fresh solver, no warm start (the second attempt)."""
        raise NotImplementedError

    def _reset(self) -> None:
        """Forget every persistent solver (the next solves are cold)."""

    def _call_level(
        self, k: int, task: LevelTask, frozen: Frozen, cold: bool = False
    ) -> StepResult:
        """:meth:`_solve_level` with its outcome classified: a solver status other than
        solved is numerical (the QP is feasible by construction); a non-finite "solution"
        is fatal."""
        y_k, reason = self._solve_level(k, task, frozen, cold)
        if y_k is None:
            return None, reason, True
        if not np.isfinite(y_k).all():
            return None, "non-finite solution", False
        return y_k, "", True

    def solve(self, stack: Stack) -> Command:
        tasks = self.build(stack)
        bad = find_bad_numbers(tasks)
        if bad:
            return Command.failure(stack, bad)
        try:
            return self._solve_tasks(stack, tasks)
        except np.linalg.LinAlgError as exc:  # an SVD of the frozen rows did not converge
            return Command.failure(stack, f"LinAlgError: {exc}")

    def _solve_tasks(self, stack: Stack, tasks: list[LevelTask]) -> Command:
        p = self.params
        fallback = bool(p["fallback"])
        diag = {
            "qp_levels": 0.0,
            "fallback_levels": 0.0,
            "fallback_min_norm": 0.0,
            "cold_resolve": 0.0,
            "fallback_polish": 0.0,
        }
        y, why = self._cascade(stack.n, tasks, diag, cold=False)
        if not p["verify"]:  # timing variant: the solver's answer as it is
            diag["unverified"] = 1.0
            if y is None:
                return Command.failure(stack, why, **diag)
            return Command.from_y(y, stack.n_arm, diag)
        judged = self._judged_tasks(tasks, stack.n)
        cert = self._certify(judged, y, diag)
        if cert is not None and cert.verified and y is not None:
            return Command.from_y(y, stack.n_arm, diag)
        why = f"not verified: {cert.reason}" if cert is not None else why
        polished = cert if cert is not None and cert.exact is not None else None
        if not fallback:
            return Command.failure(stack, why, **diag)
        # the second attempt: every level cold, with a fresh solver
        diag["cold_resolve"] = 1.0
        diag["fallback_min_norm"] = 0.0
        self._reset()
        y, why_cold = self._cascade(stack.n, tasks, diag, cold=True)
        cert = self._certify(judged, y, diag)
        if cert is not None and cert.verified and y is not None:
            return Command.from_y(y, stack.n_arm, diag)
        why_cold = f"not verified: {cert.reason}" if cert is not None else why_cold
        if polished is None and cert is not None and cert.exact is not None:
            polished = cert
        if p["polish"] and polished is not None and polished.exact is not None:
            # the exact point crossed over from the answer: every level certified by its KKT
            # conditions (not necessarily the minimum-norm point of the last optimal set)
            diag["fallback_polish"] = 1.0
            return Command.from_y(polished.exact, stack.n_arm, diag)
        return Command.failure(stack, f"{why}; cold: {why_cold}", **diag)

    def _certify(
        self, judged: list[LevelTask], y: Array | None, diag: dict[str, float]
    ) -> Certificate | None:
        """The certificate of an answer (None without one)."""
        if y is None:
            return None
        return certify_lexicographic(
            judged,
            y,
            self.params["verify_tolerance"],
            minimum_norm=bool(self.params["minimum_norm"]) and not diag["fallback_min_norm"],
        )

    def _judged_tasks(self, tasks: list[LevelTask], n: int) -> list[LevelTask]:
        """The problem the answer is verified against: with a damped last level, that
        level's rows and ``sqrt(lambda) I y = 0`` (the damped lowest level's cost)."""
        lam = float(self.params["last_level_damping"])
        if lam > 0.0 and tasks:
            return [*tasks[:-1], damp_task(tasks[-1], n, lam)]
        return tasks

    def _cascade(
        self, n: int, tasks: list[LevelTask], diag: dict[str, float], cold: bool
    ) -> tuple[Array | None, str]:
        """One pass of the cascade: (y, "") or (None, why). Counts into ``diag``."""
        fallback = bool(self.params["fallback"])
        damped = float(self.params["last_level_damping"]) > 0.0
        self._last_level = len(tasks) - 1
        y = np.zeros(n)
        frozen = Frozen.empty(n)
        solved = 0
        for k, task in enumerate(tasks):
            last_damped = damped and k == self._last_level
            if not task.m and not last_damped:
                continue
            if not task.m_eq and not last_damped:
                cy = task.C @ y
                if bool(((cy >= task.l) & (cy <= task.u)).all()):
                    # y attains the level's optimum (zero cost): freeze it, no QP needed
                    frozen = freeze_level(frozen, task, y)
                    solved += 1
                    continue
            y_k, reason, numerical = self._call_level(k, task, frozen, cold)
            if y_k is None and numerical and fallback and not cold:
                diag["fallback_levels"] += 1.0  # the second attempt: this level cold
                y_k, reason, numerical = self._call_level(k, task, frozen, True)
            if y_k is None:
                return None, f"level {k} ({task.name!r}): {reason}"
            y = y_k
            frozen = freeze_level(frozen, task, y)
            solved += 1
        diag["qp_levels"] = float(solved)
        if self.params["minimum_norm"] and solved:
            y_mn, reason, numerical = self._minimum_norm(frozen, y, cold)
            if y_mn is None:
                if not (numerical and fallback):
                    return None, f"minimum-norm step: {reason}"
                diag["fallback_min_norm"] = 1.0  # y (the last level's) is lexicographically optimal
            else:
                y = y_mn
        return y, ""

    def _minimum_norm(self, frozen: Frozen, y: Array, cold: bool = False) -> StepResult:
        """The minimum-norm step (:func:`methods.cascade.min_norm.minimum_norm_step`) with
        this back-end's QP."""

        def solve(task: LevelTask, relaxed: Frozen) -> StepResult:
            return self._call_level(MIN_NORM_SLOT, task, relaxed, cold)

        return minimum_norm_step(frozen, y, self.min_norm_tolerance, solve)


DAMPED_LAST_LEVEL = 1e-3
"""lambda of the damped cascade (docs/decisions.md, qp variants: the sweep)."""
DAMPED_REGULARIZATION = 1e-6
"""Per-level Tikhonov eps of the damped cascade (docs/decisions.md, qp variants)."""

register_variant(
    "cascade_qp.proxsuite.damped",
    "cascade_qp.proxsuite",
    description="proxsuite cascade with the lowest level damped and per-level Tikhonov "
    "regularization (OpenSoT practice); minimum-norm step off (a no-op after the damping)",
    tags=("compared", "continuity"),
    last_level_damping=DAMPED_LAST_LEVEL,
    regularization=DAMPED_REGULARIZATION,
    minimum_norm=False,
)

register_variant(
    "cascade_qp.proxsuite.unverified",
    "cascade_qp.proxsuite",
    description="timing only: the proxsuite cascade returning its answer without the "
    "certificate (not exact-or-failed; not in the compared suites)",
    verify=False,
)
