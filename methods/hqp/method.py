"""The exact hierarchical QP method: ``hqp_daqp``, DAQP's hierarchical mode, verified.

The hierarchy of :mod:`methods.hqp.formulation` solved by :mod:`methods.hqp.daqp_solver`.
With soft inequalities in force DAQP can return any point of the last optimal set (on
random conflicting stacks y differed by up to 0.5 between two equivalent row
representations with per-level residuals equal to 1e-9): compare residuals there, not y.

Exact or failed. Every answer is verified before it is returned
(:func:`methods.hqp.verify.certify_lexicographic`: an exact KKT point of every level is
crossed over from the answer, and each level residual of the answer must agree with it to
``verify_tolerance`` times the level scale ``max(1, ||rhs_k||, r_k)``). DAQP returned
lexicographically wrong points with exit flag 1 on 225 of 862 hard problems
(docs/decisions.md, "exactness"). The candidates, in turn:

1. DAQP with ``rho_soft``, then with each ``retry_rho_soft`` (a call that fails or whose
   answer does not verify is retried; ``fallback_rho_soft`` = retried calls);
2. (``polish``) the exact point crossed over from the first DAQP answer that produced one
   (``fallback_polish`` = 1): certified by the KKT conditions of every level, but not
   DAQP's choice in the last optimal set;
3. (``fallback``) the proxsuite cascade (:class:`methods.cascade.proxsuite_backend.
   CascadeQpProxsuite`, same formulation options and last-level damping), its answer
   verified or crossed over the same way (``fallback_proxsuite`` = 1);

and ``Command.failure`` with every candidate's reason when none verifies. An ``hqp_daqp``
row whose ``diag/fallback_polish`` and ``diag/fallback_proxsuite`` are never 1 is DAQP
alone; the variant ``hqp_daqp.strict`` (no polish, no cascade) fails the tick instead, so
its rows are DAQP alone by construction.

With ``last_level_damping`` lambda > 0 the problem verified is the damped one (the last
level with the rows ``sqrt(lambda) I y = 0``, :func:`methods.hqp.formulation.damp_task`), so
the damped optimum is not "corrected" back to the flat undamped level.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from bench.contract import Command, Method, Stack
from bench.params import Param
from bench.registry import register_method, register_variant
from methods.hqp.daqp_solver import solve_hierarchy
from methods.hqp.formulation import (
    ROW_NORMALIZATIONS,
    HierarchicalQP,
    Layout,
    build_hierarchy,
    build_hierarchy_fast,
    damp_task,
)
from methods.hqp.verify import RESIDUAL_TOL, Certificate, certify_lexicographic, unit_rows
from methods.options import BACKEND, FORMULATION_OPTIONS, TupleParam, flag, qp_settings
from methods.qp_formulation import (
    BadNumbersError,
    FormulationOptions,
    LevelTask,
    build_tasks,
    find_bad_numbers,
)

HQP_PARAMS: tuple[Param, ...] = (
    *FORMULATION_OPTIONS,
    Param(
        "row_normalization",
        "exact",
        "exact: the unweighted lexicographic optimum (rows rotated and slacked); daqp: "
        "DAQP's own row normalization weighs the rows of a level",
        type="str",
        choices=ROW_NORMALIZATIONS,
    ),
    Param(
        "last_level_damping",
        0.0,
        "lambda of lambda ||y||^2 added to the last level's cost (a damped lowest level: "
        "unique, continuous optimum; every higher level stays exact) [dimensionless]; 0: "
        "none (docs/decisions.md, qp variants)",
        low=0.0,
    ),
    *qp_settings(
        tolerance=1e-9,
        max_iter=1000,
        regularization=1.0,
        regularization_doc="eps of the final step min 0.5 eps ||x||^2 over y and the "
        "explicit slacks [dimensionless]",
        regularization_positive=True,
    ),
    Param(
        "rho_soft",
        1e-7,
        "DAQP's soft-constraint regularization (docs/decisions.md, DAQP rho_soft)",
        low=0.0,
        low_open=True,
    ),
    TupleParam(
        "retry_rho_soft",
        (1e-6, 1e-8),
        "rho_soft values tried in turn when the DAQP call fails or its answer does not "
        "verify (diag fallback_rho_soft); empty: no retry",
        low=0.0,
        low_open=True,
    ),
    flag(
        "verify",
        True,
        "certify every answer (KKT of every level, methods.hqp.verify) before returning it; "
        "False returns DAQP's answer unchecked (diag unverified = 1): for timing the solver "
        "alone, not exact-or-failed, so not in the compared suites",
    ),
    Param(
        "verify_tolerance",
        RESIDUAL_TOL,
        "an answer is returned only when every level residual agrees with the exact point "
        "crossed over from it to this fraction of the level scale max(1, ||rhs||, r) "
        "(methods.hqp.verify)",
        low=0.0,
        low_open=True,
    ),
    flag(
        "polish",
        True,
        "when no DAQP answer verifies, return the exact point crossed over from one (KKT "
        "of every level; diag fallback_polish)",
    ),
    flag(
        "fallback",
        True,
        "when no DAQP answer verifies (nor its polish), solve the tick with the proxsuite "
        "cascade, verified the same way (diag fallback_proxsuite); False fails the tick",
    ),
    BACKEND.with_default("numba"),
)


@register_method(
    "hqp_daqp",
    family="exact hierarchical QP",
    description="DAQP hierarchical mode: exact lexicographic optimum, inequalities at any level",
    requires=("daqp",),
    tags=("compared", "continuity"),
)
class HqpDaqp(Method):
    """Exact lexicographic optimum of the shared formulation in one DAQP call.

    Parameters: :data:`HQP_PARAMS`; ``backend`` selects the compiled builder or the numpy
    reference builder (both solve with DAQP). ``Command.diagnostics``: ``iterations``,
    ``fallback_rho_soft``, ``fallback_polish``, ``fallback_proxsuite`` (module docstring).
    """

    PARAMS = HQP_PARAMS
    perf_target_us: ClassVar[float | None] = 100.0

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        p = self.params
        self.options = FormulationOptions(p["inequality_bound"], p["inequality_inclusion"])
        self._layouts: dict[Any, Layout] = {}  # level structure -> builder layout
        self._cascade: Method | None = None  # the fallback, created on first use

    def setup(self, stack: Stack) -> None:
        """Compile the builder kernel (numba, cached on disk) with one solve (untimed)."""
        self.solve(stack)

    def build(self, stack: Stack) -> HierarchicalQP:
        """The hierarchical QP of this stack (inspectable without solving).

        Raises:
            BadNumbersError: NaN or absurd entries (a stack built with ``validate=False``).
        """
        p = self.params
        if p["backend"] == "numba":
            return build_hierarchy_fast(
                stack,
                self.options,
                p["regularization"],
                p["row_normalization"],
                self._layouts,
                p["last_level_damping"],
            )
        tasks = build_tasks(stack, self.options)
        bad = find_bad_numbers(tasks)
        if bad:
            raise BadNumbersError(bad)
        return build_hierarchy(
            tasks,
            stack.n,
            p["regularization"],
            p["row_normalization"],
            p["last_level_damping"],
        )

    def solve(self, stack: Stack) -> Command:
        p = self.params
        try:
            hqp = self.build(stack)
        except (BadNumbersError, np.linalg.LinAlgError) as exc:
            return Command.failure(stack, f"building the hierarchy failed: {exc}")
        # the problem the answers are certified against (not needed by the timing variant)
        tasks = self._judged_tasks(stack) if p["verify"] else []
        tol, max_iter, vtol = p["tolerance"], p["max_iter"], p["verify_tolerance"]
        diag = {
            "iterations": 0.0,
            "fallback_rho_soft": 0.0,
            "fallback_polish": 0.0,
            "fallback_proxsuite": 0.0,
        }
        if not p["verify"]:
            diag["unverified"] = 1.0
        reasons: list[str] = []
        polished: Certificate | None = None
        check = p["backend"] != "numba"
        for i, rho in enumerate((p["rho_soft"], *p["retry_rho_soft"])):
            diag["fallback_rho_soft"] = float(i)
            res = solve_hierarchy(hqp, tol, rho, max_iter, check=check and not i)
            diag["iterations"] += res.iterations
            if res.y is None:
                reasons.append(f"rho_soft={rho:g}: {res.reason}")
                if not res.numerical:
                    return Command.failure(stack, res.reason, **diag)
                continue
            if not p["verify"]:  # timing variant: DAQP's answer as it is
                return Command.from_y(res.y, stack.n_arm, diag)
            cert = certify_lexicographic(tasks, res.y, vtol)
            if cert.verified:
                return Command.from_y(res.y, stack.n_arm, diag)
            reasons.append(f"rho_soft={rho:g}: not verified: {cert.reason}")
            if polished is None and cert.exact is not None:
                polished = cert
        if p["polish"] and polished is not None and polished.exact is not None:
            diag["fallback_polish"] = 1.0
            return Command.from_y(polished.exact, stack.n_arm, diag)
        if p["fallback"]:
            tasks = tasks or self._judged_tasks(stack)
            diag["fallback_proxsuite"] = 1.0
            cmd = self._solve_cascade(stack)
            if not cmd.ok:
                reasons.append(f"cascade fallback: {cmd.reason}")
            else:
                y = np.concatenate([cmd.qdot, cmd.v])
                cert = certify_lexicographic(tasks, y, vtol)
                if cert.verified:
                    return Command.from_y(y, stack.n_arm, diag)
                if p["polish"] and cert.exact is not None:
                    diag["fallback_polish"] = 1.0
                    return Command.from_y(cert.exact, stack.n_arm, diag)
                reasons.append(f"cascade fallback: not verified: {cert.reason}")
        return Command.failure(stack, "no verified answer: " + "; ".join(reasons), **diag)

    def _judged_tasks(self, stack: Stack) -> list[LevelTask]:
        """The lexicographic problem an answer is certified against: the Stack's tasks (unit
        rows under DAQP's row normalization), the damped last level with exact weights."""
        tasks = build_tasks(stack, self.options)
        lam = float(self.params["last_level_damping"])
        last = tasks[-1] if lam > 0.0 and tasks else None
        if self.params["row_normalization"] == "daqp":  # DAQP's weighting: unit rows
            tasks = [unit_rows(t) for t in tasks]
        if last is not None:
            tasks = [*tasks[:-1], damp_task(last, stack.n, lam)]
        return tasks

    def _solve_cascade(self, stack: Stack) -> Command:
        """The same lexicographic problem by the proxsuite cascade (created on first use)."""
        if self._cascade is None:
            from methods.cascade.proxsuite_backend import CascadeQpProxsuite

            self._cascade = CascadeQpProxsuite(
                inequality_bound=self.options.inequality_bound,
                inequality_inclusion=self.options.inequality_inclusion,
                last_level_damping=self.params["last_level_damping"],
            )
        return self._cascade.solve(stack)


register_variant(
    "hqp_daqp.strict",
    "hqp_daqp",
    description="hqp_daqp without the polish and the proxsuite fallback: DAQP's own verified "
    "answers, a failure when none verifies",
    fallback=False,
    polish=False,
)

DAMPED_LAST_LEVEL = 1e-3
"""lambda of ``hqp_daqp.damped`` (docs/decisions.md, qp variants: the sweep)."""

register_variant(
    "hqp_daqp.damped",
    "hqp_daqp",
    description="hqp_daqp with the lowest level damped (lambda ||y||^2 in the vehicle-motion "
    "level): continuous, every higher level exact",
    tags=("compared", "continuity"),
    last_level_damping=DAMPED_LAST_LEVEL,
)

register_variant(
    "hqp_daqp.unverified",
    "hqp_daqp",
    description="timing only: hqp_daqp returning DAQP's answer without the certificate "
    "(not exact-or-failed; not in the compared suites), to show the solver's own cost",
    verify=False,
)
