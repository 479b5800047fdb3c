"""The Kanoun cascade on proxsuite's dense proxqp: ``cascade_qp.proxsuite`` and ``cascade_qp``.

One persistent ``proxsuite.proxqp.dense.QP`` per level, re-``init``-ed when its dimensions
change and otherwise ``update``-d and warm-started from the previous tick's result. The
effort per QP is bounded: a warm attempt gets :data:`WARM_MAX_ITER` outer iterations before
the cold retry, a cold solve ``max_iter`` outer and ``max_inner_iter`` inner ones (a
well-posed level converges in 10-30; docs/decisions.md, "Cascade effort bounds").
proxsuite's answers differ between solver objects by about 1e-16 on identical arrays
(README, Known limitations): the proxsuite back-ends are not bitwise reproducible.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from bench.contract import Array
from bench.params import Param
from bench.registry import register_method
from methods.cascade.driver import (
    CASCADE_PARAMS,
    FAMILY,
    MIN_NORM_MAX_ITER,
    MIN_NORM_SLOT,
    CascadeMethod,
)
from methods.cascade.frozen import Frozen, build_cascade_qp
from methods.options import MAX_INNER_ITER, qp_settings
from methods.qp_formulation import LevelTask

WARM_MAX_ITER = 50
"""Outer-iteration limit of a warm-started solve before the cold retry."""
SECOND_ATTEMPT_TOL = 1e-2
"""Tolerance factor of the driver's second attempts (``cold``): measured on 1132 recorded
paper_sim ticks, a cold solve at the default 1e-9 missed the exact last-level residual by
up to 1.8e-6 on 39 ticks (the warm-started ones, refined tick after tick, on none); at
1e-11 on none."""

PROXSUITE_PARAMS: tuple[Param, ...] = (
    *CASCADE_PARAMS,
    *qp_settings(tolerance=1e-9, max_iter=1000, warm_start=True, regularization=1e-12),
    Param(
        "relative_tolerance",
        1e-12,
        "proxsuite's relative tolerance eps_rel (0: the absolute dual tolerance alone, "
        "which cannot be met when the level's rows reach norms of 1e3)",
        low=0.0,
    ),
    MAX_INNER_ITER,
)


@register_method(
    "cascade_qp.proxsuite",
    family=FAMILY,
    description="Kanoun 2011 cascade of slack QPs, proxsuite dense, warm-started per level",
    requires=("proxsuite",),
    tags=("compared", "continuity"),
)
class CascadeQpProxsuite(CascadeMethod):
    """Kanoun cascade with persistent warm-started proxsuite dense QPs (module docstring).

    Parameters: :data:`PROXSUITE_PARAMS`.
    """

    PARAMS = PROXSUITE_PARAMS
    perf_target_us: ClassVar[float | None] = 1000.0

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._qps: dict[int, tuple[tuple[int, int, int], Any]] = {}  # level -> (dims, QP)

    def _reset(self) -> None:
        self._qps.clear()

    def _solve_level(
        self, k: int, task: LevelTask, frozen: Frozen, cold: bool = False
    ) -> tuple[Array | None, str]:
        import proxsuite

        solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        qp = build_cascade_qp(task, frozen, self._eps(k))
        N, n_eq, n_in = qp.H.shape[0], qp.A.shape[0], qp.C.shape[0]
        A, b = (qp.A, qp.b) if n_eq else (None, None)
        C, lo, up = (qp.C, qp.l, qp.u) if n_in else (None, None, None)
        key = (N, n_eq, n_in)
        entry = self._qps.get(k)
        solver = None
        if self.params["warm_start"] and not cold and entry is not None and entry[0] == key:
            solver = entry[1]
            solver.update(H=qp.H, g=qp.g, A=A, b=b, C=C, l=lo, u=up)
            # a warm start that does not converge quickly will not: cap it, then go cold
            solver.settings.max_iter = min(solver.settings.max_iter, WARM_MAX_ITER)
            solver.solve()
            if solver.results.info.status != solved:
                solver = None  # a warm start from a very different tick can fail: go cold
        if solver is None:
            solver = self._new_solver(proxsuite, key, k == MIN_NORM_SLOT, cold)
            solver.init(qp.H, qp.g, A, b, C, lo, up)
            if cold:
                self._qps.pop(k, None)  # a cold solver is not kept for warm starts
            else:
                self._qps[k] = (key, solver)
            solver.solve()
        status = solver.results.info.status
        if status != solved:
            self._qps.pop(k, None)
            return None, f"proxsuite status {status.name}"
        return np.array(solver.results.x[: qp.n_y]), ""

    def _new_solver(
        self, proxsuite: Any, key: tuple[int, int, int], final: bool, cold: bool = False
    ) -> Any:
        """A cold proxsuite QP of dimensions ``key`` with this method's settings (``cold``:
        no warm start of its later solves either)."""
        p = self.params
        solver = proxsuite.proxqp.dense.QP(*key)
        s = solver.settings
        factor = SECOND_ATTEMPT_TOL if cold else 1.0
        s.eps_abs = p["tolerance"] * factor
        s.eps_rel = p["relative_tolerance"] * factor
        s.max_iter = p["max_iter"]
        s.max_iter_in = p["max_inner_iter"]
        if final:  # a refinement with a fallback: bounded effort
            s.max_iter = min(p["max_iter"], MIN_NORM_MAX_ITER)
            s.max_iter_in = MIN_NORM_MAX_ITER
        s.verbose = False
        # feasible and bounded by construction; the default thresholds (1e-4) report false
        # infeasibility on the degenerate frozen sets of conflicting levels
        s.eps_primal_inf = 1e-12
        s.eps_dual_inf = 1e-12
        guess = proxsuite.proxqp.InitialGuess
        warm = p["warm_start"] and not cold
        s.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT if warm else guess.NO_INITIAL_GUESS
        return solver


@register_method(
    "cascade_qp",
    family=FAMILY,
    description="Kanoun 2011 cascade of slack QPs (alias of cascade_qp.proxsuite)",
    requires=("proxsuite",),
)
class CascadeQp(CascadeQpProxsuite):
    """Alias of :class:`CascadeQpProxsuite`, the default (fastest accurate) back-end."""

    perf_target_us: ClassVar[float | None] = None
