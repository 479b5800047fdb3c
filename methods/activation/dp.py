"""The task-priority and dynamic-programming coordinator of Simetti et al. (2014), section 4.

The arm is the first subchain (section 4.2): the arm recursion over ``stack.arm_levels``
(else ``stack.levels``) with v as a parameter gives ``qdot = rho_a + P v`` (eqs. 47-49);
the vehicle recursion over ``stack.vehicle_levels`` (else ``stack.levels``) with the arm
law substituted gives ``v_bar = rho_v`` (eqs. 51-54); both written out in
:mod:`methods.activation.recursion`. By default the arm law is evaluated at the *measured*
vehicle velocity (section 4.3) instead of the forward substitution ``qdot = rho_a + P v_bar``
of eq. (55). Multi-rate (section 4.4): on ticks where ``stack.vehicle_tick`` is False only
the arm recursion runs and the returned v is ``stack.v_held``.

**The compensation property (section 4.3) and what it asks of the regularization.** P is
the map of eq. (49) from the vehicle velocity parameter to the arm command. An objective
with rows ``J = [J^a J^v]`` moves at ``J^a rho_a + (J^v + J^a P) v``: the arm law makes its
rate independent of the vehicle's motion when the leak ``J^v + J^a P`` is zero. From
eq. (48), with ``G^_i = G_i^a Q_{i-1}`` and ``G_i^a Q_{i-1} G^_i^# = G^_i G^_i^#``,

    G_i^a P_i + G_i^v = (I - G^_i G^_i^#) (G_i^a P_{i-1} + G_i^v),

and a lower level j > i keeps it when ``G_i^a Q_i = (I - G^_i G^_i^#) G^_i = 0``. For an
equality level (alpha = 1), the multi-row pseudo-inverse of :mod:`methods.activation.pinv`
gives ``I - G^ G^# = U diag(p_bar(s) / (s^2 + p_bar(s))) U^T`` on the singular values s
of the level's scaled, projected arm rows: the level's leak is exactly zero when every s is
at or above eta, and p_bar turns it on below. (Inequality rows with 0 < alpha < 1 leak by
construction, through the (1 - alpha) term of eq. (27); rows without vehicle columns, as
the joint limits, manipulability and elbow, leave P at zero.) So the scaling decides:

* Former coordinator (:data:`FORMER_PARAMS`): every objective divided by the norm of its
  *full* row. The vehicle columns, which the arm recursion does not invert, inflate the
  scale, and a vector objective's directions are measured against its strongest one: on
  paper_sim and harbour the end-effector position rows had smallest scaled singular values
  0.01-0.14, the attitude rows 0.06-0.27, below eta = 0.3 on every tick; the leak was 0.64
  (paper_sim) and 0.87 (harbour) median for position (docs/decisions.md, "DP compensation").
* ``dp_row_scaling="arm"``: the scale from the arm columns, the sensitivity ``G^_i^a``
  inverts. Not enough alone: a 7-joint arm's end-effector Jacobian is anisotropic (smallest
  over largest singular value 0.15-0.22 for position) and the attitude rows keep 16-40 % of
  their sensitivity after the position level.
* ``equality_scaling="directions"`` (default): each equality objective's rows are
  scaled direction by direction, from its arm columns in the smooth null space of the arm
  list's equality levels above it, each direction floored at eta times the objective's
  arm norm (:func:`methods.activation.functions.compute_level_terms`). Then a direction
  has scaled singular value 1 unless the inequalities in force above it take part of it,
  and p_bar damps it only when they take more than 1 - eta = 70 % (a conflict) or when the
  arm itself is ill-conditioned there (below eta^2 = 0.09 of the objective's strongest
  direction): the real singularities. Away from those the compensation is exact (measured:
  at most 1.1e-14, tests/test_dp_property.py; over 60 s runs such ticks are 94 % of
  paper_sim's and 71 % of harbour's for position, 96 % and 57 % for attitude); at them
  the arm damps the direction and the vehicle recursion, whose ``F_i = G_i^v + G_i^a P`` is
  no longer zero, takes it over, as section 4.2 intends. The vehicle recursion keeps each
  objective's full-row norm, so that an objective the arm fulfils (``F_i`` near 0) stays
  damped there.

Activations, reference rates and the rest of the regularization are those of
:mod:`methods.activation.simetti`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from bench.contract import Command, Stack
from bench.params import Param
from bench.registry import register_method, register_variant
from methods.activation.arrays import LayoutCache, gather_source
from methods.activation.functions import LevelTerms, compute_level_terms
from methods.activation.kernels import VEHICLE_FAIL, dp_kernel
from methods.activation.recursion import (
    ArmLaw,
    compute_arm_law_numpy,
    compute_vehicle_velocity_numpy,
)
from methods.activation.simetti import (
    PAPER_FORM,
    PAPER_PARAMS,
    PaperMethod,
    check_columns,
    register_numpy_backend,
)

DP_ROW_SCALINGS: tuple[str, ...] = ("arm", "full_row")
"""Where the arm recursion takes each objective's scale from: its arm columns (default) or
its full row (the former coordinator)."""

FORMER_PARAMS: dict[str, Any] = {"dp_row_scaling": "full_row", "equality_scaling": "objective"}
"""The former coordinator (every objective scaled by its full row's norm, one number each),
kept for comparison (variant ``simetti_dp.full_row``)."""

ARM_VELOCITIES: tuple[str, ...] = ("measured", "computed")
"""Vehicle velocity fed to the arm law (eq. 49): the measured one (section 4.3, default) or
the computed v_bar (eq. 55; the held command ``stack.v_held`` on arm-only ticks)."""

DP_PARAMS: tuple[Param, ...] = (
    Param(
        "arm_velocity",
        "measured",
        "vehicle velocity in the arm law qdot = rho + P v (eq. 49): the measured one "
        "(section 4.3) or the computed v_bar (eq. 55)",
        type="str",
        choices=ARM_VELOCITIES,
    ),
    Param(
        "dp_row_scaling",
        "arm",
        "columns the arm recursion (eq. 48) takes each objective's scale from: its arm "
        "columns, which it inverts, or its full row (the former coordinator); ours",
        type="str",
        choices=DP_ROW_SCALINGS,
    ),
    *PAPER_PARAMS,
)


def _failure_site(status: int) -> str:
    """Where the DP kernel's ``status`` says it failed."""
    if status < 0:
        return "non-finite input"
    if status > VEHICLE_FAIL:
        return f"vehicle level {status - VEHICLE_FAIL - 1}"
    if status == VEHICLE_FAIL:
        return "non-finite result"
    return f"arm level {status - 1}"


@register_method(
    "simetti_dp",
    family="DP coordinator",
    description="Simetti et al. 2014 arm-then-vehicle DP coordinator, eqs. 46-55, multi-rate",
    tags=("compared", "continuity", "paper_figures"),
)
class SimettiDP(PaperMethod):
    """DP coordinator of section 4: arm law with v as parameter, then vehicle (eqs. 46-55).

    Parameters: :data:`DP_PARAMS` (``arm_velocity``, ``dp_row_scaling`` and those of
    :class:`methods.activation.simetti.Simetti`).
    ``Command.diagnostics`` holds ``"alpha/<objective name>"`` for every inequality of the
    arm and vehicle lists. :meth:`build_arm_terms` and :meth:`compute_arm_law` expose the arm
    recursion (numpy reference) for inspection.
    """

    PARAMS = DP_PARAMS
    centralized = False
    perf_target_us: ClassVar[float | None] = 100.0

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._flat_arm = LayoutCache()  # one layout per ordering (they differ)
        self._flat_vehicle = LayoutCache()

    def build_arm_terms(self, stack: Stack) -> tuple[list[LevelTerms], dict[str, float]]:
        """The arm recursion's problem (numpy reference), without solving it: the scaled
        terms of every level of the arm list (eqs. 29-30, scales from the columns
        ``dp_row_scaling`` names, ``equality_scaling`` on its equality levels) and the
        activations."""
        p = self.params
        return compute_level_terms(
            stack.arm_levels or stack.levels,
            p["activation"],
            p["reference_point"],
            p["row_scaling"],
            p["scale_floor"],
            scale_columns=stack.n_arm if p["dp_row_scaling"] == "arm" else None,
            equality_scaling=p["equality_scaling"],
            direction_floor=p["singular_threshold"],
        )

    def compute_arm_law(self, stack: Stack) -> ArmLaw:
        """The arm law ``qdot = rho_a + P v`` of eq. (49) (numpy reference)."""
        terms, _ = self.build_arm_terms(stack)
        p = self.params
        return compute_arm_law_numpy(
            terms, stack.n_arm, p["singular_threshold"], p["singular_damping"], p["singular_shape"]
        )

    def _solve_numpy(self, stack: Stack) -> Command:
        p = self.params
        pinv = (p["singular_threshold"], p["singular_damping"], p["singular_shape"])
        arm_levels = stack.arm_levels or stack.levels
        veh_levels = stack.vehicle_levels or stack.levels
        if why := check_columns(stack, arm_levels) or check_columns(stack, veh_levels):
            return Command.failure(stack, why)
        arm_terms, alphas = self.build_arm_terms(stack)
        law = compute_arm_law_numpy(arm_terms, stack.n_arm, *pinv)
        choice = (p["activation"], p["reference_point"], p["row_scaling"], p["scale_floor"])
        veh_terms, valphas = compute_level_terms(veh_levels, *choice)
        alphas.update(valphas)
        if stack.vehicle_tick:
            v_out = compute_vehicle_velocity_numpy(veh_terms, law, stack.n_arm, *pinv)
        else:
            v_out = np.asarray(stack.v_held, dtype=float).copy()
        v_arm = np.asarray(stack.v_measured if p["arm_velocity"] == "measured" else v_out)
        qdot = law.rho + law.p @ v_arm  # eq. (49) / (55)
        if not (np.isfinite(qdot).all() and np.isfinite(v_out).all()):
            return Command.failure(stack, "simetti_dp: non-finite result", **alphas)
        return Command(qdot=qdot, v=v_out, diagnostics=alphas)

    def _solve_numba(self, stack: Stack) -> Command:
        arm = "arm_levels" if stack.arm_levels else "levels"
        fa = self._flat_arm(getattr(stack, arm), gather_source(stack, arm))
        if stack.vehicle_levels is None and stack.arm_levels is None:
            fv = fa
        else:
            veh = "vehicle_levels" if stack.vehicle_levels else "levels"
            fv = self._flat_vehicle(getattr(stack, veh), gather_source(stack, veh))
        n = stack.n
        if fa.jacobian.shape[1] != n or fv.jacobian.shape[1] != n:
            return Command.failure(stack, f"simetti_dp: rows do not have n = {n} columns")
        qdot = np.empty(stack.n_arm)
        v_out = np.empty(stack.n_vehicle)
        alpha_a = np.empty(fa.jacobian.shape[0])
        alpha_v = np.zeros(fv.jacobian.shape[0])
        state = (
            stack.n_arm,
            bool(stack.vehicle_tick),
            self.params["arm_velocity"] == "measured",
            np.asarray(stack.v_measured, dtype=float),
            np.asarray(stack.v_held, dtype=float),
            self.params["dp_row_scaling"] == "arm",
        )
        status = dp_kernel(fa[:4], fv[:4], state, self.settings, (qdot, v_out, alpha_a, alpha_v))
        diag = self.alpha_diag(fa.inequality_names, alpha_a[fa.inequality_rows])
        if fv is not fa:
            diag.update(self.alpha_diag(fv.inequality_names, alpha_v[fv.inequality_rows]))
        if status != 0:
            where = _failure_site(status)
            return Command.failure(stack, f"simetti_dp: numerical failure ({where})", **diag)
        return Command(qdot=qdot, v=v_out, diagnostics=diag)


@register_numpy_backend("simetti_dp", "DP coordinator")
class SimettiDPNumpy(SimettiDP):
    """:class:`SimettiDP` with ``backend="numpy"`` by default (:func:`register_numpy_backend`)."""


register_variant(
    "simetti_dp.paper",
    "simetti_dp",
    description="simetti_dp in the paper's form: eq. (28) on raw rows (no row scaling), "
    "absolute p_bar eta 0.3, p_bar(0) 0.04 (eqs. 21, 27; the paper gives no values)",
    tags=("compared", "continuity"),
    **PAPER_FORM,
)

register_variant(
    "simetti_dp.full_row",
    "simetti_dp",
    description="the former simetti_dp: every objective scaled by its full row's norm, so the "
    "arm-only rows are damped and the compensation of section 4.3 leaks (comparison only)",
    **FORMER_PARAMS,
)
