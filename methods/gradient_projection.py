"""Gradient projection (Liegeois 1977): the end-effector task on top, the gradients of the
inequality objectives projected into its null space.

A. Liegeois, "Automatic supervisory control of the configuration and behavior of multibody
mechanisms", IEEE Trans. SMC 7(12), 1977: ``qdot = J^+ xdot + (I - J^+ J) z`` with z the
negative gradient of a cost of the configuration, so the secondary objectives act only in
the task's null space and never change the task rate. The baseline the seed paper's
introduction starts from, beside ``classical``; its inequality objectives are costs, not
priorities, so nothing prevents a violation when they conflict with the task.

Per tick, with y = [qdot; v] (paper, eq. 14):

* **Task** (top): the equality objectives except the vehicle-motion one (``ee_position``,
  ``ee_attitude`` on the paper's stacks), each divided by its scale
  ``c_o = max(||J_o||, floor)`` (``row_scaling``, as in :mod:`methods.activation.pinv`), and
  stacked: J (m, n), ``xdot = -gamma (s - bound) / c`` (eqs. 18, 43).
  The task is resolved in the metric ``||y||_W^2 = ||qdot||^2 + w ||v||^2`` (w =
  ``vehicle_weight`` >= 1; w = 1 is Liegeois's Euclidean form): with ``D = W^(-1/2)``
  (1 on the arm columns, ``1 / sqrt(w)`` on the vehicle ones) and ``J~ = J D``,
  ``J~^# = V diag(s / (s^2 + p_bar(s))) U^T`` is the damped least-squares inverse of J~ with
  the bell-shaped damping p_bar of eq. (21) (zero for singular values at or above
  ``singular_threshold``: the exact pseudo-inverse away from singularities), and

      y_task = D J~^# xdot,        P = D (I - J~^# J~) D                                (1)

  P maps a gradient to its projection into the task's null space in the metric W: when
  every singular value is at or above the threshold ``J P = 0`` (the secondary term leaves
  the task rate exactly unchanged); near singularities it is a continuous damped version.
  A weight w > 1 is the weighted pseudo-inverse of UVMS practice: the vehicle moves only
  for the part of the task the arm cannot do cheaply.
* **Inequality cost** (configuration-dependent, active within the band only). For every
  inequality objective o (value sigma, bound b, band beta, gain gamma, Jacobian row J_o),
  the penetration into its activation band

      e_o = max(0, b + beta - sigma)  (lower),     e_o = max(0, sigma - (b - beta))  (upper)

  is 0 outside the band, beta at the hard bound and grows past it. The cost

      H = kappa sum_o gamma_o e_o^2 / (2 c_o^2),        c_o = max(||J_o||, floor)       (2)

  (weights frozen at the tick) is a sum of penalty terms that switch on smoothly (C1) at the
  band's edge and grow towards the bound, like the barrier-like joint-limit costs of the
  gradient-projection literature; Liegeois's own cost, the squared distance from the middle
  of the joint range, acts everywhere and is the limit of a band as wide as the range. Its
  gradient with respect to the motion y (``dH/dt = grad_H . y``) is

      grad_H = -kappa sum_o gamma_o e_o t_o J_o^T / c_o^2,   t_o = +1 (lower), -1 (upper)

  so ``-grad_H`` alone would move each objective away from its bound at ``kappa gamma_o e_o``
  (the activation-function methods' reference rate towards the activation start, times
  kappa = ``gradient_gain``).
* **Vehicle motion** (eq. 45) as a damping of v: the equality objectives named in
  ``vehicle_objectives`` (rows J_v, reference ``ref_v = -gamma s``) enter as the cost
  ``(c_v / 2) ||J_v y - ref_v||^2`` evaluated at y_task, gradient
  ``grad_V = c_v J_v^T (J_v y_task - ref_v)`` (c_v = ``vehicle_damping``): it moves vehicle
  motion into arm self-motion inside the task's null space (c_v = 1 is one full gradient
  step; with the paper's selection rows J_v the vehicle part never grows, for any w).
* **Command**

      z = -(grad_H + grad_V),        y = y_task + P z                                   (3)

  To first order the secondary term changes the combined cost by
  ``(grad_H + grad_V) . P z = -||(I - J~^# J~) D z||^2 <= 0`` (the projector symmetric and
  idempotent away from singularities): the projected gradient never increases it.

The law is continuous in the data (e_o is continuous, p_bar is continuous). Parameters:
:data:`GRADIENT_PROJECTION_PARAMS`; ``gradient_projection`` is the plain form (kappa = 1,
w = 1), kept by a sweep of kappa and w (docs/decisions.md, "Gradient projection"; w = 10
leaves the task inexact under the damping and misses the grasp).

Back-ends: ``"numba"`` computes eqs. (1)-(3) in one compiled call
(:mod:`methods._dls_kernels`, on the rows gathered as for the paper's methods),
``"numpy"`` follows them literally (:meth:`GradientProjection.build`,
``gradient_projection.numpy``); they agree to 1e-12. The compiled form is the default so that
the cost comparison measures the law, not the interpreter (docs/decisions.md, "Compiled
classical and gradient-projection laws").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple

import numpy as np

from bench.contract import Array, Command, Method, Objective, Stack
from bench.params import Param
from bench.registry import register_method
from methods._dls_kernels import gradient_projection_kernel
from methods.activation.arrays import ROW_SCALING_CODES, SHAPE_CODES, LayoutCache, gather_levels
from methods.activation.pinv import (
    objective_scale,
    pinv_with_singular_values,
    resolve_pinv_defaults,
)
from methods.activation.simetti import register_numpy_backend
from methods.options import BACKEND, PINV_OPTIONS, TupleParam

GRADIENT_PROJECTION_PARAMS: tuple[Param, ...] = (
    Param(
        "gradient_gain",
        1.0,
        "kappa of eq. (2): the secondary term asks each objective in its band for kappa "
        "gamma_o e_o away from its bound [dimensionless] (docs/decisions.md, Gradient "
        "projection)",
        low=0.0,
    ),
    Param(
        "vehicle_damping",
        1.0,
        "c_v: weight of the vehicle-motion cost (c_v / 2) ||J_v y - ref_v||^2 whose gradient "
        "at the task solution is projected (1: one full gradient step) [dimensionless]",
        low=0.0,
        high=1.0,
    ),
    Param(
        "vehicle_weight",
        1.0,
        "w of the task's metric ||qdot||^2 + w ||v||^2 (weighted pseudo-inverse; 1: "
        "Liegeois's Euclidean form) [dimensionless]",
        low=1.0,
    ),
    TupleParam(
        "vehicle_objectives",
        ("vehicle_motion",),
        "equality objectives treated as the vehicle-motion damping rather than as the task",
        type="str",
    ),
    *PINV_OPTIONS,
    BACKEND,
)
"""Parameters of :class:`GradientProjection` (the task's damped least squares: PINV_OPTIONS)."""


class ProjectedGradient(NamedTuple):
    """The pieces of eqs. (1)-(3) at one tick (inspectable without solving).

    Attributes:
        J: (m, n) scaled task rows (m = 0 without a task).
        xdot: (m,) scaled task reference rates [task unit / s / c].
        y_task: (n,) ``D J~^# xdot`` of eq. (1) [rad/s, m/s].
        N: (n, n) P of eq. (1), the projection of a gradient into the task's null space
            (``I - J^# J`` when w = 1).
        grad_H: (n,) gradient of the inequality cost (2) with respect to y.
        grad_V: (n,) gradient of the vehicle-motion cost at y_task.
        cost: H of eq. (2) [dimensionless].
        in_band: number of inequality objectives inside their band (e_o > 0).
    """

    J: Array
    xdot: Array
    y_task: Array
    N: Array
    grad_H: Array
    grad_V: Array
    cost: float
    in_band: int

    @property
    def z(self) -> Array:
        """(n,) the secondary velocity of eq. (3), before projection."""
        return -(self.grad_H + self.grad_V)

    @property
    def y(self) -> Array:
        """(n,) the command of eq. (3)."""
        return self.y_task + self.N @ self.z


def compute_penetration(kind: str, value: float, bound: float, band: float) -> float:
    """e_o of eq. (2): how far an inequality is inside its activation band [its unit]."""
    if kind == "lower":
        return max(0.0, bound + band - value)
    if kind == "upper":
        return max(0.0, value - (bound - band))
    return 0.0


@register_method(
    "gradient_projection",
    family="gradient projection",
    description="Liegeois 1977: end-effector task by damped least squares, inequality and "
    "vehicle-motion gradients projected into its null space (numba)",
    tags=("compared", "continuity"),
)
class GradientProjection(Method):
    """The gradient-projection baseline (module docstring, eqs. 1-3).

    Parameters: :data:`GRADIENT_PROJECTION_PARAMS`. ``Command.diagnostics``: ``cost`` (H),
    ``in_band`` (objectives inside their band), ``secondary_norm`` (||N z|| [y units]).
    """

    PARAMS = GRADIENT_PROJECTION_PARAMS
    perf_target_us: ClassVar[float | None] = None

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        p = self.params
        self.settings = (
            float(p["gradient_gain"]),
            float(p["vehicle_damping"]),
            float(p["vehicle_weight"]),
            ROW_SCALING_CODES[p["row_scaling"]],
            float(p["scale_floor"]),
            float(p["singular_threshold"]),
            float(p["singular_damping"]),
            SHAPE_CODES[p["singular_shape"]],
        )
        self._flat = LayoutCache()
        self._vehicle: tuple[list[str], np.ndarray] | None = None

    def setup(self, stack: Stack) -> None:
        """Compile (or load from numba's cache) the kernel with one call on ``stack``."""
        self.solve(stack)

    @classmethod
    def validate_params(cls, params: Mapping[str, Any]) -> dict[str, Any]:
        """The table's check, then the row scaling's defaults of eta and the damping."""
        return resolve_pinv_defaults(super().validate_params(params))

    def build(self, stack: Stack) -> ProjectedGradient:
        """Eqs. (1)-(2) on this stack.

        Raises:
            np.linalg.LinAlgError: the SVD of the task rows did not converge.
        """
        p = self.params
        scaling, floor = p["row_scaling"], p["scale_floor"]
        vehicle = set(p["vehicle_objectives"])
        n = stack.n
        task_rows: list[Array] = []
        task_rates: list[Array] = []
        veh_rows: list[Array] = []
        veh_rates: list[Array] = []
        inequalities: list[Objective] = []
        for lv in stack.levels:
            for o in lv.objectives:
                if o.kind != "equality":
                    inequalities.append(o)
                    continue
                ref = -o.gain * (o.value - o.bound)
                if o.name in vehicle:
                    veh_rows.append(o.jacobian)
                    veh_rates.append(ref)
                else:
                    c = objective_scale(o.jacobian, scaling, floor)
                    task_rows.append(o.jacobian / c)
                    task_rates.append(ref / c)
        grad_H, cost, in_band = self._inequality_gradient(inequalities, n)
        if task_rows:
            J = np.vstack(task_rows)
            xdot = np.concatenate(task_rates)
            d = np.ones(n)
            d[stack.n_arm :] = 1.0 / np.sqrt(p["vehicle_weight"])
            Jd = J * d
            pinv, _ = pinv_with_singular_values(
                Jd, p["singular_threshold"], p["singular_damping"], p["singular_shape"]
            )
            y_task = d * (pinv @ xdot)
            N = d[:, None] * (np.eye(n) - pinv @ Jd) * d
        else:
            J, xdot = np.zeros((0, n)), np.zeros(0)
            y_task, N = np.zeros(n), np.eye(n)
        grad_V = np.zeros(n)
        if veh_rows and p["vehicle_damping"] > 0.0:
            Jv = np.vstack(veh_rows)
            grad_V = p["vehicle_damping"] * (Jv.T @ (Jv @ y_task - np.concatenate(veh_rates)))
        return ProjectedGradient(J, xdot, y_task, N, grad_H, grad_V, cost, in_band)

    def _inequality_gradient(self, objectives: list[Objective], n: int) -> tuple[Array, float, int]:
        """(grad_H (n,), H, number in band) of eq. (2) over the inequality objectives."""
        if not objectives:
            return np.zeros(n), 0.0, 0
        sigma = np.array([o.value[0] for o in objectives])
        start = np.array([o.activation_start for o in objectives])
        side = np.array([1.0 if o.kind == "lower" else -1.0 for o in objectives])
        e = np.maximum(0.0, side * (start - sigma))  # compute_penetration, vectorized
        act = np.flatnonzero(e > 0.0)
        if not act.size:
            return np.zeros(n), 0.0, 0
        J = np.vstack([objectives[i].jacobian for i in act])
        gain = np.array([objectives[i].gain for i in act])
        c = np.maximum(np.sqrt(np.einsum("ij,ij->i", J, J)), self.params["scale_floor"])
        w = self.params["gradient_gain"] * gain / (c * c)
        ea = e[act]
        grad_H = -((w * ea * side[act]) @ J)
        return grad_H, float(0.5 * np.sum(w * ea * ea)), int(act.size)

    def solve(self, stack: Stack) -> Command:
        """Command of eq. (3)."""
        if self.params["backend"] == "numba":
            return self._solve_numba(stack)
        return self._solve_numpy(stack)

    def _vehicle_flags(self, names: list[str]) -> np.ndarray:
        """(n_obj,) bool: the objectives of ``vehicle_objectives``, kept per names list (the
        layout cache hands out the same list while the structure holds)."""
        hit = self._vehicle
        if hit is None or hit[0] is not names:
            wanted = set(self.params["vehicle_objectives"])
            hit = self._vehicle = (names, np.array([x in wanted for x in names], dtype=bool))
        return hit[1]

    def _solve_numba(self, stack: Stack) -> Command:
        flat, why = gather_levels(self._flat, stack)
        if why:
            return Command.failure(stack, f"gradient_projection: {why}")
        y = np.empty(stack.n)
        diag = np.empty(3)
        vehicle = self._vehicle_flags(flat.names)
        try:
            status = gradient_projection_kernel(
                flat[:4], vehicle, self.settings, stack.n_arm, y, diag
            )
        except np.linalg.LinAlgError as exc:  # an SVD that did not converge
            return Command.failure(stack, f"gradient_projection: LinAlgError: {exc}")
        if status != 0:
            return Command.failure(stack, "gradient_projection: non-finite result")
        cost, in_band, secondary = diag.tolist()
        return Command.from_y(
            y, stack.n_arm, {"cost": cost, "in_band": in_band, "secondary_norm": secondary}
        )

    def _solve_numpy(self, stack: Stack) -> Command:
        try:
            # absurd entries (a stack built with validate=False) overflow: reported below
            with np.errstate(over="ignore", invalid="ignore"):
                pg = self.build(stack)
                secondary = pg.N @ pg.z
                y = pg.y_task + secondary
        except np.linalg.LinAlgError as exc:  # an SVD that did not converge
            return Command.failure(stack, f"gradient_projection: LinAlgError: {exc}")
        if not np.isfinite(y).all():
            return Command.failure(stack, "gradient_projection: non-finite result")
        diag = {
            "cost": pg.cost,
            "in_band": float(pg.in_band),
            "secondary_norm": float(np.linalg.norm(secondary)),
        }
        return Command.from_y(y, stack.n_arm, diag)


@register_numpy_backend("gradient_projection", "gradient projection")
class GradientProjectionNumpy(GradientProjection):
    """:class:`GradientProjection` with ``backend="numpy"`` by default
    (:func:`register_numpy_backend`)."""
