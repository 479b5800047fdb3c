"""The task-priority and dynamic-programming coordinator of Simetti et al. (2014), section 4.

The arm is the first subchain (section 4.2). Over the arm's priority list (``stack.arm_levels``,
else ``stack.levels``), with ``G_i = A_i J_i`` split into arm and vehicle columns
``G_i^a, G_i^v``, from ``rho_0 = 0, Q_0 = I, P_0 = 0`` (eq. 47):

    G^_i^a = G_i^a Q_{i-1}
    T_i = I - Q_{i-1} (G^_i^a)^# G_i^a
    P_i = T_i P_{i-1} - Q_{i-1} (G^_i^a)^# G_i^v                       (48)
    rho_i = T_i rho_{i-1} + Q_{i-1} (G^_i^a)^# zeta_i
    Q_i = Q_{i-1} (I - (G^_i^a)^# G^_i^a)

giving the arm law ``qdot = rho_a + P v`` for any vehicle velocity v (eq. 49). Then over the
vehicle's list (``stack.vehicle_levels``, else ``stack.levels``), with
``F_i = G_i^v + G_i^a P`` and from ``rho_0 = 0, Q_0 = I`` (eq. 52):

    F^_i = F_i Q_{i-1}
    T_i = I - Q_{i-1} F^_i^# F_i
    rho_i = T_i rho_{i-1} + Q_{i-1} F^_i^# (zeta_i - G_i^a rho_a)       (53)
    Q_i = Q_{i-1} (I - F^_i^# F^_i)

and ``v_bar = rho_v`` (eq. 54). The forward substitution of eq. (55) would command
``qdot = rho_a + P v_bar``; by default the arm law is evaluated at the *measured* vehicle
velocity instead (section 4.3), which compensates vehicle tracking errors and currents.
Multi-rate (section 4.4): on ticks where ``stack.vehicle_tick`` is False only the arm
recursion runs, with the measured (or held) vehicle velocity, and the returned v is
``stack.v_held``.

Activations, reference rates and the regularized pseudo-inverse are those of
:mod:`methods.simetti` (shared code in :mod:`methods._activation` and :mod:`methods._pinv`);
the pseudo-inverses here act on the arm columns (arm recursion) or on the vehicle columns
(vehicle recursion). The objective scaling (``row_scaling``) divides each objective's full
row (all n columns) and reference rate by its norm once, before both recursions: in the
vehicle recursion ``F_i`` is then measured relative to the objective's whole sensitivity, so
an objective the arm already fulfils (``F_i`` near 0) stays damped rather than normalized up.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from bench.contract import Array, Command, Stack
from bench.registry import register_method
from methods._activation import (
    LevelTerms,
    alpha_diagnostics,
    compute_level_terms,
    flatten_levels,
)
from methods._checks import check_choice
from methods._pinv import VEHICLE_FAIL, dp_kernel, regularized_pinv
from methods.simetti import PaperMethod, PaperParams, check_columns

ARM_VELOCITIES: tuple[str, ...] = ("measured", "computed")
"""Vehicle velocity fed to the arm law (eq. 49): the measured one (section 4.3, default) or
the computed v_bar (eq. 55; the held command ``stack.v_held`` on arm-only ticks)."""


class ArmLaw(NamedTuple):
    """The parametrized arm law ``qdot = rho + P v`` of eq. (49).

    Attributes:
        rho: (n_arm,) rho_a [rad/s].
        p: (n_arm, n_vehicle) P [rad/s per (m/s or rad/s)].
    """

    rho: Array
    p: Array


def compute_arm_law_numpy(terms: Sequence[LevelTerms], n_arm: int, params: PaperParams) -> ArmLaw:
    """Arm recursion, eqs. (47)-(48), as written (numpy reference).

    Args:
        terms: per level, rows (m, n), activations and reference rates.
        n_arm: number of arm columns (the first ones of every row).
        params: activation and regularization parameters.
    """
    n = terms[0].jacobian.shape[1] if terms else n_arm
    nv = n - n_arm
    eye = np.eye(n_arm)
    rho = np.zeros(n_arm)  # eq. (47)
    q = eye.copy()
    p = np.zeros((n_arm, nv))
    for jac, alpha, reference in terms:
        ja, jv = jac[:, :n_arm], jac[:, n_arm:]
        ga, gv = alpha[:, None] * ja, alpha[:, None] * jv
        zeta = alpha * reference  # eq. (29)
        g_pinv = regularized_pinv(
            ja @ q,
            alpha,
            params.singular_threshold,
            params.singular_damping,
            params.singular_shape,
        )  # (G^_i^a)^#, eq. (28)
        t = eye - q @ g_pinv @ ga  # eq. (48)
        p = t @ p - q @ g_pinv @ gv
        rho = t @ rho + q @ g_pinv @ zeta
        q = q @ (eye - g_pinv @ (ga @ q))
    return ArmLaw(rho, p)


def compute_vehicle_velocity_numpy(
    terms: Sequence[LevelTerms], law: ArmLaw, n_arm: int, params: PaperParams
) -> Array:
    """Vehicle recursion, eqs. (51)-(54), as written (numpy reference).

    Returns:
        (n_vehicle,) v_bar = rho_v [m/s, rad/s].
    """
    nv = law.p.shape[1]
    eye = np.eye(nv)
    rho = np.zeros(nv)  # eq. (52)
    q = eye.copy()
    for jac, alpha, reference in terms:
        ja, jv = jac[:, :n_arm], jac[:, n_arm:]
        f_raw = jv + ja @ law.p  # unactivated F_i
        f = alpha[:, None] * f_raw  # F_i = G_i^v + G_i^a P, eq. (51)
        zeta = alpha * reference
        ga = alpha[:, None] * ja
        f_pinv = regularized_pinv(
            f_raw @ q,
            alpha,
            params.singular_threshold,
            params.singular_damping,
            params.singular_shape,
        )  # F^_i^#
        t = eye - q @ f_pinv @ f  # eq. (53)
        rho = t @ rho + q @ f_pinv @ (zeta - ga @ law.rho)
        q = q @ (eye - f_pinv @ (f @ q))
    return rho  # eq. (54)


@register_method(
    "simetti_dp",
    family="DP coordinator",
    description="Simetti et al. 2014 arm-then-vehicle DP coordinator, eqs. 46-55, multi-rate",
)
class SimettiDP(PaperMethod):
    """DP coordinator of section 4: arm law with v as parameter, then vehicle (eqs. 46-55).

    Args:
        arm_velocity: vehicle velocity used in the arm law, ``"measured"`` (default,
            ``stack.v_measured``, section 4.3) or ``"computed"`` (v_bar, eq. 55, and the held
            ``stack.v_held`` on arm-only ticks).
        activation, reference_point, singular_threshold, singular_damping, singular_shape,
            row_scaling, scale_floor, backend: as for :class:`methods.simetti.Simetti` (same
            defaults). The objective scale c_o is that of the whole row (all n columns), so
            the arm and the vehicle recursions see the same scaled objectives.

    ``Command.diagnostics`` holds ``"alpha/<objective name>"`` for every inequality of the
    arm and vehicle lists.
    """

    centralized = False
    label = "simetti_dp"
    extra_params = ("arm_velocity",)

    def __init__(self, arm_velocity: str = "measured", **params: Any) -> None:
        self.arm_velocity = check_choice("arm_velocity", arm_velocity, ARM_VELOCITIES)
        super().__init__(**params)

    def _solve_numpy(self, stack: Stack) -> Command:
        p = self.params
        arm_levels = stack.arm_levels or stack.levels
        veh_levels = stack.vehicle_levels or stack.levels
        if why := check_columns(stack, arm_levels) or check_columns(stack, veh_levels):
            return Command.failure(stack, why)
        arm_terms, alphas = compute_level_terms(
            arm_levels, p.activation, p.reference_point, p.row_scaling, p.scale_floor
        )
        law = compute_arm_law_numpy(arm_terms, stack.n_arm, p)
        veh_terms, valphas = compute_level_terms(
            veh_levels, p.activation, p.reference_point, p.row_scaling, p.scale_floor
        )
        alphas.update(valphas)
        if stack.vehicle_tick:
            v_out = compute_vehicle_velocity_numpy(veh_terms, law, stack.n_arm, p)
        else:
            v_out = np.asarray(stack.v_held, dtype=float).copy()
        v_arm = np.asarray(stack.v_measured if self.arm_velocity == "measured" else v_out)
        qdot = law.rho + law.p @ v_arm  # eq. (49) / (55)
        if not (np.isfinite(qdot).all() and np.isfinite(v_out).all()):
            return Command.failure(stack, "simetti_dp: non-finite result", **alphas)
        return Command(qdot=qdot, v=v_out, diagnostics=alphas)

    def _solve_numba(self, stack: Stack) -> Command:
        p = self.params
        fa = flatten_levels(stack.arm_levels or stack.levels)
        if stack.vehicle_levels is None and stack.arm_levels is None:
            fv = fa
        else:
            fv = flatten_levels(stack.vehicle_levels or stack.levels)
        n = stack.n
        if fa.jacobian.shape[1] != n or fv.jacobian.shape[1] != n:
            return Command.failure(stack, f"simetti_dp: rows do not have n = {n} columns")
        qdot = np.empty(stack.n_arm)
        v_out = np.empty(stack.n_vehicle)
        alpha_a = np.empty(fa.jacobian.shape[0])
        alpha_v = np.zeros(fv.jacobian.shape[0])
        act, ref, shape = p.codes
        status = dp_kernel(
            fa.jacobian,
            fa.value,
            fa.params,
            fa.level_objectives,
            fv.jacobian,
            fv.value,
            fv.params,
            fv.level_objectives,
            stack.n_arm,
            bool(stack.vehicle_tick),
            self.arm_velocity == "measured",
            np.asarray(stack.v_measured, dtype=float),
            np.asarray(stack.v_held, dtype=float),
            act,
            ref,
            shape,
            p.singular_threshold,
            p.singular_damping,
            p.scale_code,
            p.scale_floor,
            qdot,
            v_out,
            alpha_a,
            alpha_v,
        )
        diag = alpha_diagnostics(fa.inequality_names, alpha_a[fa.inequality_rows], self._keys)
        if fv is not fa:
            diag.update(
                alpha_diagnostics(fv.inequality_names, alpha_v[fv.inequality_rows], self._keys)
            )
        if status != 0:
            if status < 0:
                where = "non-finite input"
            elif status > VEHICLE_FAIL:
                where = f"vehicle level {status - VEHICLE_FAIL - 1}"
            elif status == VEHICLE_FAIL:
                where = "non-finite result"
            else:
                where = f"arm level {status - 1}"
            return Command.failure(stack, f"simetti_dp: numerical failure ({where})", **diag)
        return Command(qdot=qdot, v=v_out, diagnostics=diag)


@register_method(
    "simetti_dp.numpy",
    family="DP coordinator",
    description="simetti_dp with the readable numpy back-end (reference for the numba kernel)",
)
class SimettiDPNumpy(SimettiDP):
    """:class:`SimettiDP` with ``backend="numpy"`` by default."""

    default_backend = "numpy"
