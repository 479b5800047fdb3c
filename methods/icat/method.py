"""``icat``: the iCAT task-priority recursion of Simetti & Casalino (2016), the authors'
successor of the 2014 activation-function method, as in the GRAAL-Lab ``tpik`` library.

Equations (Simetti & Casalino 2016, J. Intell. Robot. Syst. 84:877-902, section 3; the same
iCAT in Simetti, Casalino, Wanderlingh, Aicardi 2018, Ocean Eng. 164:40-54; tpik
``src/iCAT.cpp``, ``src/Solver.cpp``, ``src/ActionManager.cpp``; rml ``src/PseudoInverse.cc``):

* pseudo-inverse ``X^{#,A,Q} = (X^T A X + eta (I-Q)^T (I-Q) + V^T P V)^# X^T A A``
  (:mod:`methods.icat.regpinv`; ``pinv_form`` picks the paper's damping or tpik's
  ``RegPinv``);
* recursion from ``rho_0 = 0, Q_0 = I``: ``W_k = X_k X_k^{#,A_k,Q_{k-1}}``,
  ``Q_k = Q_{k-1} (I - X_k^{#,A_k,I} X_k)``,
  ``rho_k = rho_{k-1} + Sat(Q_{k-1} X_k^{#,A_k,I} W_k (xdot_k - J_k rho_{k-1}))`` with
  ``X_k = J_k Q_{k-1}``, then the last level J = I, A = I, xdot = 0, and ``y = rho``
  (:mod:`methods.icat.recursion`, which also says where tpik and the paper differ: tpik's
  last level is a no-op);
* activations ``A = a_p A_int``: the raised-cosine A_int of inequality rows and the
  reference rates toward the activation start are the 2014 paper's (eqs. 16, 19;
  tpik ``ReactiveTask``), a_p the task-transition bell in time (section 4 of the 2016 paper;
  tpik ``ActionManager``), from ``Stack.in_action`` (:mod:`methods.icat.terms`);
* per-level saturation of the step to the remaining velocity budget (tpik
  ``iCAT::Saturate``).

Ours (named parameters, defaults tuned on ``paper_sim``, docs/decisions.md, "## icat"): the
objective scaling (as the 2014 method's, :mod:`methods.icat.terms`), the singular-value
threshold and damping on those scaled rows, the velocity budget. Levels are
``Stack.levels`` (the centralized list, whose last level is the 2014 paper's vehicle-motion
minimization, eq. 45, when the scenario includes it).

Diagnostics: ``alpha/<name>`` (A_int of every inequality), ``a_p/<name>`` (every objective,
when the Stack carries actions), ``icat/saturation_factor`` (smallest per-level factor of the
tick, 1 when nothing saturated), ``icat/saturated_levels``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from operator import attrgetter
from typing import Any, NamedTuple

import numpy as np

from bench.contract import Array, Command, Level, Method, Stack
from bench.registry import register_method, register_variant
from methods.activation.arrays import FlatLevels, LayoutCache, flatten_levels, gather_source
from methods.icat.kernel import FINAL_FAIL, icat_kernel
from methods.icat.recursion import ICAT_PARAMS, compute_budget, solve_recursion_numpy
from methods.icat.regpinv import PINV_FORM_CODES
from methods.icat.terms import (
    ROW_SCALING_CODES,
    LevelRows,
    TransitionTracker,
    compute_level_rows,
)

_LEVEL_NAME = attrgetter("name")


class PassResult(NamedTuple):
    """One run of the recursion over a list of levels.

    Attributes:
        y: (n,) the recursion's output, or None on numerical failure.
        reason: why it failed ('' when it did not).
        diagnostics: ``alpha/<name>`` of the inequalities, and the saturation figures.
    """

    y: Array | None
    reason: str
    diagnostics: dict[str, float]


def _levels_finite(levels: Sequence[Level]) -> bool:
    return all(
        np.isfinite(o.value).all() and np.isfinite(o.jacobian).all()
        for lv in levels
        for o in lv.objectives
    )


class IcatBase(Method):
    """Shared frame of ``icat`` and ``icat_dp``: parameters, transitions, the two back-ends.

    Numerical failures (non-finite inputs or intermediates, an eigen-decomposition that does
    not converge) are returned as ``Command.failure``.
    """

    PARAMS = ICAT_PARAMS
    transitions = True

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        p = self.params
        self._tracker = TransitionTracker(p["transition_time"])
        self._form = PINV_FORM_CODES[p["pinv_form"]]
        self._scale = ROW_SCALING_CODES[p["row_scaling"]]
        self._keys: dict[str, str] = {}
        self._alpha_keys: dict[tuple[str, ...], tuple[str, ...]] = {}
        self._budget: dict[tuple[int, int], Array] = {}
        self._empty: dict[int, tuple[Array, Array, Array]] = {}
        self._flat_cache: tuple[Sequence[Level], FlatLevels] | None = None
        self._layouts: dict[tuple[str, ...], LayoutCache] = {}  # one per hierarchy solved
        self._stack: Stack | None = None  # the Stack being solved, for its gather entry

    def _no_top(self, n: int) -> tuple[Array, Array, Array]:
        """Empty top-level arrays (no tpik pass-2 vehicle level) and an unused zero budget,
        for n columns."""
        t = self._empty.get(n)
        if t is None:
            t = self._empty[n] = (np.zeros((0, n)), np.zeros(0), np.zeros(n))
        return t

    def setup(self, stack: Stack) -> None:
        """Compile (or load from numba's cache) the kernel; start the transitions afresh."""
        self.solve(stack)
        self._tracker.reset()

    # -- per-tick pieces ------------------------------------------------------------------

    def compute_transitions(self, stack: Stack) -> dict[str, float] | None:
        """a_p of every objective of the Stack (None when it carries no actions)."""
        if stack.in_action is None:
            self._tracker.compute((), None, stack.time)
            return None
        names = [o.name for o in stack.objectives()]
        return self._tracker.compute(names, stack.in_action, stack.time)

    def budget(self, stack: Stack) -> Array | None:
        """(n,) velocity budget s_max, or None without saturation."""
        if not self.params["saturation"]:
            return None
        key = (stack.n_arm, stack.n_vehicle)
        b = self._budget.get(key)
        if b is None:
            b = self._budget[key] = compute_budget(stack.n_arm, stack.n_vehicle, self.params)
        return b

    def _alpha_key(self, prefix: str, name: str) -> str:
        k = self._keys.get(prefix + name)
        if k is None:
            k = self._keys[prefix + name] = prefix + name
        return k

    def run_pass(
        self,
        levels: Sequence[Level],
        n: int,
        a_p: Mapping[str, float] | None,
        budget: Array | None,
        top: LevelRows | None = None,
    ) -> PassResult:
        """The recursion over ``levels`` (after the optional top level ``top``)."""
        if self.params["backend"] == "numpy":
            return self._pass_numpy(levels, n, a_p, budget, top)
        return self._pass_numba(levels, n, a_p, budget, top)

    def _pass_numpy(
        self,
        levels: Sequence[Level],
        n: int,
        a_p: Mapping[str, float] | None,
        budget: Array | None,
        top: LevelRows | None,
    ) -> PassResult:
        p = self.params
        if not _levels_finite(levels) or (top is not None and not np.isfinite(top[2]).all()):
            return PassResult(None, "non-finite input", {})
        with np.errstate(all="ignore"):
            rows, alphas = compute_level_rows(levels, a_p, p["row_scaling"], p["scale_floor"])
            if top is not None:
                rows = [top, *rows]
            if not all(
                np.isfinite(r.jacobian).all() and np.isfinite(r.reference).all() for r in rows
            ):
                return PassResult(None, "non-finite input", alphas)
            try:
                res = solve_recursion_numpy(rows, n, p, budget)
            except np.linalg.LinAlgError as exc:
                return PassResult(None, f"LinAlgError: {exc}", alphas)
        diag = dict(alphas)
        diag["icat/saturation_factor"] = float(res.factors.min())
        diag["icat/saturated_levels"] = float(np.sum(res.factors < 1.0))
        if not np.isfinite(res.y).all():
            return PassResult(None, "non-finite result", diag)
        return PassResult(res.y, "", diag)

    def _source(self, levels: Sequence[Level]) -> Any:
        """The builder's gather entry for ``levels`` when they are an ordering of the Stack
        being solved (:func:`methods.activation.arrays.gather_source`), else None."""
        stack = self._stack
        if stack is not None:
            for attr in ("levels", "arm_levels", "vehicle_levels"):
                if getattr(stack, attr) is levels:
                    return gather_source(stack, attr)
        return None

    def _flat(self, levels: Sequence[Level]) -> FlatLevels:
        """``flatten_levels(levels)``, reused when the same level tuple is solved again within
        one tick (the two passes of ``icat_dp`` over one hierarchy; ``solve`` clears it);
        across ticks, the layout of each hierarchy (by level names) is kept while its
        structure holds (:class:`methods.activation.arrays.LayoutCache`)."""
        cached = self._flat_cache
        if cached is not None and cached[0] is levels:
            return cached[1]
        key = tuple(map(_LEVEL_NAME, levels))
        cache = self._layouts.get(key)
        if cache is None:
            cache = self._layouts[key] = LayoutCache(flatten_levels)
        flat = cache(levels, self._source(levels))
        self._flat_cache = (levels, flat)
        return flat

    def _pass_numba(
        self,
        levels: Sequence[Level],
        n: int,
        a_p: Mapping[str, float] | None,
        budget: Array | None,
        top: LevelRows | None,
    ) -> PassResult:
        p = self.params
        flat = self._flat(levels)
        if flat.jacobian.shape[1] != n:
            return PassResult(None, f"rows have {flat.jacobian.shape[1]} != {n} columns", {})
        if a_p is None:
            ap = np.ones(len(flat.names))
        else:
            ap = np.array([a_p.get(name, 1.0) for name in flat.names], dtype=float)
        top_jac, top_ref, no_budget = self._no_top(n)
        if top is not None:
            top_jac, top_ref = top.jacobian, top.reference
        sat = budget is not None
        y = np.empty(n)
        alpha = np.empty(flat.jacobian.shape[0])
        diag_out = np.empty(2)
        try:
            status = icat_kernel(
                flat.jacobian,
                flat.value,
                flat.params,
                flat.level_objectives,
                ap,
                top_jac,
                top_ref,
                self._scale,
                p["scale_floor"],
                p["eta"],
                p["singular_threshold"],
                p["singular_damping"],
                self._form,
                p["final_level"],
                sat,
                budget if budget is not None else no_budget,
                p["budget_floor"],
                y,
                alpha,
                diag_out,
            )
        except np.linalg.LinAlgError as exc:
            return PassResult(None, f"LinAlgError: {exc}", {})
        names = tuple(flat.inequality_names)
        keys = self._alpha_keys.get(names)
        if keys is None:
            keys = self._alpha_keys[names] = tuple("alpha/" + k for k in names)
        diag: dict[str, float] = dict(zip(keys, alpha[flat.inequality_rows].tolist(), strict=True))
        if status != 0:
            if status < 0:
                why = "non-finite input"
            elif status == FINAL_FAIL:
                why = "non-finite value in the final level"
            else:
                why = f"non-finite value at level {status - 1}"
            return PassResult(None, why, diag)
        diag["icat/saturation_factor"] = float(diag_out[0])
        diag["icat/saturated_levels"] = float(diag_out[1])
        return PassResult(y, "", diag)

    def transition_diagnostics(self, a_p: Mapping[str, float] | None) -> dict[str, float]:
        """``{"a_p/<name>": a_p}`` when the Stack carries actions."""
        if a_p is None:
            return {}
        return {self._alpha_key("a_p/", k): float(v) for k, v in a_p.items()}


@register_method(
    "icat",
    family="iCAT task priority",
    description="Simetti & Casalino 2016 iCAT recursion (tpik): W_k, eta(I-Q), a_p, per-level Sat",
    tags=("compared", "continuity"),
)
class Icat(IcatBase):
    """iCAT task priority over ``Stack.levels`` (module docstring for the equations).

    Parameters: :data:`methods.icat.recursion.ICAT_PARAMS`.
    """

    def solve(self, stack: Stack) -> Command:
        """Command for this tick: the recursion over the centralized list."""
        self._flat_cache = None
        self._stack = stack
        a_p = self.compute_transitions(stack)
        res = self.run_pass(stack.levels, stack.n, a_p, self.budget(stack))
        diag = res.diagnostics | self.transition_diagnostics(a_p)
        if res.y is None:
            return Command.failure(stack, f"icat: {res.reason}", **diag)
        return Command(qdot=res.y[: stack.n_arm], v=res.y[stack.n_arm :], diagnostics=diag)


register_variant(
    "icat.numpy",
    "icat",
    description="icat with the readable numpy back-end (reference for the numba kernel)",
    backend="numpy",
)
