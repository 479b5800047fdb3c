"""Equality-converted priorities: the classical null-space recursion the paper improves on.

Siciliano and Slotine (1991) / Nakamura (1991), the baseline of the paper's sections 2 and
3.1: every inequality is converted into an always-active equality toward a fixed interior
point, so its task keeps imposing a rate even when the inequality is satisfied (the
over-constraining the activation functions of section 3.4 remove).

Interior point of an inequality (parameter ``interior_fraction``, f >= 0):
``target = bound + f * band`` for a lower objective and ``bound - f * band`` for an upper one.
The default f = 1 is the activation start, the "comfort" edge at which the activation-function
methods stop acting. For a joint whose lower- and upper-limit rows share a level (the paper's
joint-limit level), the two parallel rows with their two targets are solved in the
least-squares sense, which drives the joint to the midpoint of the two interior points (the
middle of the range when both bands are equal) although no Objective states the range.

Reference rate of every row: ``xdot = -gamma (sigma - target)`` (eq. 16 with beta = 1; for
equalities target = bound, ``-gamma s`` for zeroed vectors as in eqs. 18/43).

Recursion, from ``y_0 = 0, N_0 = I``, per level i with rows J_i:

    X_i = J_i N_{i-1}
    y_i = y_{i-1} + X_i^+ (xdot_i - J_i y_{i-1})
    N_i = N_{i-1} - X_i^+ X_i

with X^+ the damped least-squares inverse ``V diag(s / (s^2 + p_bar(s))) U^T`` from the SVD
of X_i: the damping p_bar(s) is the bell-shaped, finite-support function of
:mod:`methods.activation.pinv` (Nakamura-style singular-value damping: zero for singular
values at or above ``singular_threshold``, ``singular_damping`` at s = 0). Away from
singularities X^+ is the exact pseudo-inverse and N_i the exact null-space projector of the
levels so far.

As for the paper's methods, every objective's rows J_o and reference rates are first divided
by its scale ``c_o = max(||J_o||, floor)`` (``row_scaling``, documented in
:mod:`methods.activation.pinv`), so that eta and the damping are relative and act
alike on rows in rad, m or 1. Without damping this leaves the solution unchanged (a scalar
row and its rate scaled together, or a vector objective scaled uniformly, keep their
least-squares minimizers); it only reweights conflicting objectives of one level (e.g. the
lower- and upper-limit rows of a joint, both of unit norm, are unaffected).

Back-ends: ``"numba"`` runs the whole recursion in one compiled call
(:mod:`methods._dls_kernels`, on the rows gathered as for the paper's methods),
``"numpy"`` follows the equations literally (``classical.numpy``); they agree to 1e-12. The
compiled form is the default so that the cost comparison measures the recursion, not the
interpreter: the numpy form took 27 times ``simetti``'s time on the paper Stack
(docs/decisions.md, "Compiled classical and gradient-projection laws").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from bench.contract import Command, Level, Method, Stack
from bench.params import Param
from bench.registry import register_method
from methods._dls_kernels import classical_kernel
from methods.activation.arrays import ROW_SCALING_CODES, SHAPE_CODES, LayoutCache, gather_levels
from methods.activation.pinv import (
    objective_scale,
    pinv_with_singular_values,
    resolve_pinv_defaults,
)
from methods.activation.simetti import register_numpy_backend
from methods.options import BACKEND, PINV_OPTIONS


def _finite_level(level: Level) -> bool:
    return all(
        np.isfinite(o.value).all() and np.isfinite(o.jacobian).all() for o in level.objectives
    )


@register_method(
    "classical",
    family="equality-converted priorities",
    description="Siciliano-Slotine null-space recursion, inequalities as equalities (numba)",
    tags=("compared", "continuity"),
)
class Classical(Method):
    """Null-space task-priority recursion with inequalities converted to equalities.

    Parameters: ``interior_fraction`` and the pseudo-inverse options
    (:data:`methods.options.PINV_OPTIONS`).
    """

    PARAMS = (
        Param(
            "interior_fraction",
            1.0,
            "f: the interior point of an inequality is bound +- f band (1: the activation start)",
            low=0.0,
        ),
        *PINV_OPTIONS,
        BACKEND,
    )
    perf_target_us: ClassVar[float | None] = None

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        p = self.params
        self.settings = (
            float(p["interior_fraction"]),
            ROW_SCALING_CODES[p["row_scaling"]],
            float(p["scale_floor"]),
            float(p["singular_threshold"]),
            float(p["singular_damping"]),
            SHAPE_CODES[p["singular_shape"]],
        )
        self._flat = LayoutCache()

    def setup(self, stack: Stack) -> None:
        """Compile (or load from numba's cache) the kernel with one call on ``stack``."""
        self.solve(stack)

    @classmethod
    def validate_params(cls, params: Mapping[str, Any]) -> dict[str, Any]:
        """The table's check, then the row scaling's defaults of eta and the damping."""
        return resolve_pinv_defaults(super().validate_params(params))

    def compute_target(self, kind: str, bound: float, band: float) -> float:
        """Interior point of an objective [its unit]: the bound for equalities."""
        f = self.params["interior_fraction"]
        if kind == "lower":
            return bound + f * band
        if kind == "upper":
            return bound - f * band
        return bound

    def solve(self, stack: Stack) -> Command:
        """Command for this tick (the recursion of the module docstring)."""
        try:
            if self.params["backend"] == "numpy":
                return self._solve_numpy(stack)
            return self._solve_numba(stack)
        except np.linalg.LinAlgError as exc:  # an SVD that did not converge
            return Command.failure(stack, f"classical: LinAlgError: {exc}")

    def _solve_numba(self, stack: Stack) -> Command:
        flat, why = gather_levels(self._flat, stack)
        if why:
            return Command.failure(stack, f"classical: {why}")
        y = np.empty(stack.n)
        status = classical_kernel(flat[:4], self.settings, y)
        if status < 0:
            bad = next((lv.name for lv in stack.levels if not _finite_level(lv)), "?")
            return Command.failure(stack, f"classical: bad rows in level {bad!r}")
        if status > 0:
            name = stack.levels[status - 1].name
            return Command.failure(stack, f"classical: non-finite result at level {name!r}")
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :])

    def _solve_numpy(self, stack: Stack) -> Command:
        p = self.params
        scaling, floor = p["row_scaling"], p["scale_floor"]
        pinv = (p["singular_threshold"], p["singular_damping"], p["singular_shape"])
        n = stack.n
        y = np.zeros(n)
        null = np.eye(n)
        for lv in stack.levels:
            jacs = []
            rates = []
            for o in lv.objectives:
                c = objective_scale(o.jacobian, scaling, floor)
                jacs.append(o.jacobian / c)
                rates.append(-o.gain * (o.value - self.compute_target(o.kind, o.bound, o.band)) / c)
            jac = np.vstack(jacs)
            xdot = np.concatenate(rates)
            if jac.shape != (xdot.shape[0], n) or not (
                np.isfinite(jac).all() and np.isfinite(xdot).all()
            ):
                return Command.failure(stack, f"classical: bad rows in level {lv.name!r}")
            x = jac @ null
            x_pinv, _ = pinv_with_singular_values(x, *pinv)
            y = y + x_pinv @ (xdot - jac @ y)
            null = null - x_pinv @ x
        if not np.isfinite(y).all():
            return Command.failure(stack, "classical: non-finite result")
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :])


@register_numpy_backend("classical", "equality-converted priorities")
class ClassicalNumpy(Classical):
    """:class:`Classical` with ``backend="numpy"`` by default (:func:`register_numpy_backend`)."""
