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
:mod:`methods._pinv` (Nakamura-style singular-value damping: zero for singular values at or
above ``singular_threshold``, ``singular_damping`` at s = 0). Away from singularities X^+ is
the exact pseudo-inverse and N_i the exact null-space projector of the levels so far.

As for the paper's methods, every objective's rows J_o and reference rates are first divided
by its scale ``c_o = max(||J_o||, floor)`` (``row_scaling``, documented in
:mod:`methods._pinv`, "Objective scaling"), so that eta and the damping are relative and act
alike on rows in rad, m or 1. Without damping this leaves the solution unchanged (a scalar
row and its rate scaled together, or a vector objective scaled uniformly, keep their
least-squares minimizers); it only reweights conflicting objectives of one level (e.g. the
lower- and upper-limit rows of a joint, both of unit norm, are unaffected).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.contract import Command, Method, Stack
from bench.registry import register_method
from methods._checks import check_positive
from methods._pinv import (
    DEFAULT_SCALE_FLOOR,
    check_pinv_params,
    objective_scale,
    pinv_with_singular_values,
)


@register_method(
    "classical",
    family="equality-converted priorities",
    description="Siciliano-Slotine null-space recursion, inequalities as equalities (numpy)",
)
class Classical(Method):
    """Null-space task-priority recursion with inequalities converted to equalities.

    Args:
        interior_fraction: f >= 0, the interior point of an inequality as ``bound +- f band``
            [1] (default 1.0: the activation start).
        singular_threshold: singular values below it are damped [1 on scaled rows, else the
            row's unit] (default :data:`methods._pinv.DEFAULT_THRESHOLD`;
            :data:`methods._pinv.RAW_THRESHOLD` with ``row_scaling="none"``).
        singular_damping: damping p_bar(0) added to s^2 at s = 0 [unit of s squared]
            (default :data:`methods._pinv.DEFAULT_DAMPING`; :data:`methods._pinv.RAW_DAMPING`
            with ``row_scaling="none"``), > 0.
        singular_shape: ``"cosine"`` (default) or ``"quadratic"`` bell.
        row_scaling: ``"spectral"`` (default), ``"frobenius"`` or ``"none"``: the objective
            scale c_o dividing rows and rates (:func:`methods._pinv.objective_scale`).
        scale_floor: floor of c_o [row's unit per unit of y] (default 1e-3), > 0.
    """

    def __init__(
        self,
        interior_fraction: float = 1.0,
        singular_threshold: float | None = None,
        singular_damping: float | None = None,
        singular_shape: str = "cosine",
        row_scaling: str = "spectral",
        scale_floor: float = DEFAULT_SCALE_FLOOR,
        **unknown: Any,
    ) -> None:
        super().__init__(**unknown)
        self.interior_fraction = check_positive(
            "interior_fraction", interior_fraction, allow_zero=True
        )
        (
            self.row_scaling,
            self.singular_threshold,
            self.singular_damping,
            self.singular_shape,
            self.scale_floor,
        ) = check_pinv_params(
            row_scaling, singular_threshold, singular_damping, singular_shape, scale_floor
        )

    def compute_target(self, kind: str, bound: float, band: float) -> float:
        """Interior point of an objective [its unit]: the bound for equalities."""
        if kind == "lower":
            return bound + self.interior_fraction * band
        if kind == "upper":
            return bound - self.interior_fraction * band
        return bound

    def solve(self, stack: Stack) -> Command:
        """Command for this tick (the recursion of the module docstring)."""
        try:
            return self._solve(stack)
        except Exception as exc:  # numerical failure must be a result, not an exception
            return Command.failure(stack, f"classical: {type(exc).__name__}: {exc}")

    def _solve(self, stack: Stack) -> Command:
        n = stack.n
        y = np.zeros(n)
        null = np.eye(n)
        for lv in stack.levels:
            jacs = []
            rates = []
            for o in lv.objectives:
                c = objective_scale(o.jacobian, self.row_scaling, self.scale_floor)
                jacs.append(o.jacobian / c)
                rates.append(-o.gain * (o.value - self.compute_target(o.kind, o.bound, o.band)) / c)
            jac = np.vstack(jacs)
            xdot = np.concatenate(rates)
            if jac.shape != (xdot.shape[0], n) or not (
                np.isfinite(jac).all() and np.isfinite(xdot).all()
            ):
                return Command.failure(stack, f"classical: bad rows in level {lv.name!r}")
            x = jac @ null
            x_pinv, _ = pinv_with_singular_values(
                x, self.singular_threshold, self.singular_damping, self.singular_shape
            )
            y = y + x_pinv @ (xdot - jac @ y)
            null = null - x_pinv @ x
        if not np.isfinite(y).all():
            return Command.failure(stack, "classical: non-finite result")
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :])
