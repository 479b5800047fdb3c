"""The activation-function recursion of Simetti et al. (2014), sections 3.4-3.7.

Per level i, highest priority first: rows J_i (``n^T H``, eq. 15, or H for zeroed vectors,
eq. 43), activations ``A_i`` (eq. 30; 1 for equality rows), reference rates (eq. 16;
``-gamma s`` for zeroed vectors, eqs. 18, 43), the regularized pseudo-inverse of eq. (28)
(multi-row form of :mod:`methods.activation.pinv`) in the recursion of eqs. (38)-(39), and
``y = rho_L`` (eq. 44). The vehicle-motion minimization of eq. (45) is the last level of
the Stack when the scenario includes it.

Choices: each objective's rows and reference rates are divided by its Jacobian norm
(``row_scaling``), which leaves the unregularized solution unchanged and makes eta, the
damping and the activation term of eq. (27) act alike on objectives in rad, m or 1. The
rows of an equality level (the end-effector objectives, eq. 43, and the vehicle-motion
minimization, eq. 45) are scaled direction by direction in the space their higher equality
levels leave (``equality_scaling="directions"``, :mod:`methods.activation.pinv`), so that
p_bar damps an equality only where an inequality in force takes most of a direction or the
rows are ill-conditioned in their own right, as eq. (21) intends, and not for the ratio of
units in y: eq. (45)'s rows, projected, have smallest scaled singular value about 0.09 on
paper_sim with one scale per objective (a vehicle velocity is compensated by several times
the joint rates), which eta = 0.3 damped on every tick (|v| about 2 mm/s where the exact
level gives 0). By direction it is near exact, not exact (1e-5 m/s median): the direction
floor, eta times the objective's norm, binds on eq. (45)'s weak directions
(docs/decisions.md, "Equality levels scaled by direction"; tests/test_vehicle_motion_level.py).
Back-ends: ``"numba"`` runs the whole recursion in one compiled call
(:mod:`methods.activation.kernels`), ``"numpy"`` follows the equations literally
(:mod:`methods.activation.recursion`); they agree to 1e-12.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np

from bench.contract import Array, Command, Level, Method, Stack
from bench.params import Param
from bench.registry import register_method, register_variant
from methods.activation.arrays import LayoutCache, gather_levels, kernel_settings
from methods.activation.functions import (
    ACTIVATIONS,
    EQUALITY_SCALINGS,
    REFERENCE_POINTS,
    alpha_diagnostics,
    compute_level_terms,
)
from methods.activation.kernels import simetti_kernel
from methods.activation.pinv import DEFAULT_DAMPING, DEFAULT_THRESHOLD, resolve_pinv_defaults
from methods.activation.recursion import solve_recursion_numpy
from methods.options import BACKEND, PINV_OPTIONS

PAPER_FORM: dict[str, Any] = {
    "row_scaling": "none",
    "singular_threshold": DEFAULT_THRESHOLD,
    "singular_damping": DEFAULT_DAMPING,
}
"""The seed's law in its paper form: eq. (28) on the raw rows (no row scaling) with an
absolute p_bar (eqs. 21, 27). The paper fixes p_bar's shape (bell-shaped, finite support,
a function of the row's norm) and gives no values; the tuned pair eta = 0.3, p_bar(0) = 0.04
is taken as absolute [row's unit, squared], so that the variant differs from the default by
the scaling alone. The absolute pair first used here (0.05, 0.01) commands 66 rad/s at
t = 0.6 s on smoke_harbour (docs/decisions.md, "Variants of the seed family")."""

PAPER_PARAMS: tuple[Param, ...] = (
    Param(
        "activation",
        "cosine",
        "shape of the activation alpha of an inequality row (eq. 19): raised cosine, cubic "
        "smoothstep, or a binary switch (to show chattering)",
        type="str",
        choices=ACTIVATIONS,
    ),
    Param(
        "reference_point",
        "activation_start",
        "sigma_o of the inequality reference rate (eq. 16): the activation start bound +- "
        "band, or the hard bound",
        type="str",
        choices=REFERENCE_POINTS,
    ),
    *PINV_OPTIONS,
    Param(
        "equality_scaling",
        "directions",
        "scale of an equality level's rows: one number per objective (row_scaling), or "
        "direction by direction in the space its higher equality levels leave, floored at "
        "eta times the objective's norm, so that p_bar damps only what the inequalities in "
        "force take and real ill-conditioning; ours",
        type="str",
        choices=EQUALITY_SCALINGS,
    ),
    BACKEND,
)
"""Parameters of the paper's two methods (simetti, simetti_dp)."""


def with_backend(table: tuple[Param, ...], backend: str) -> tuple[Param, ...]:
    """``table`` with another default ``backend`` (the ``.numpy`` registrations)."""
    return tuple(p.with_default(backend) if p.name == "backend" else p for p in table)


MethodClass = TypeVar("MethodClass", bound=type[Method])


def register_numpy_backend(name: str, family: str) -> Callable[[MethodClass], MethodClass]:
    """Class decorator registering a subclass of method ``name`` as ``name.numpy``.

    The subclass gets its parent's ``PARAMS`` with ``backend="numpy"`` by default
    (:func:`with_backend`) and no perf target (``perf_target_us = None``: the readable numpy
    reference of the numba kernel is not held to the kernel's speed).
    """

    def deco(cls: MethodClass) -> MethodClass:
        if cls.PARAMS is None:
            raise TypeError(f"{cls.__name__}: a .numpy method needs its parent's PARAMS table")
        cls.PARAMS = with_backend(cls.PARAMS, "numpy")
        cls.perf_target_us = None
        return register_method(
            f"{name}.numpy",
            family=family,
            description=f"{name} with the readable numpy back-end (reference for the numba kernel)",
        )(cls)

    return deco


def check_columns(stack: Stack, levels: Sequence[Level]) -> str:
    """Why the rows of ``levels`` do not fit the stack's n columns, or '' when they do."""
    n = stack.n
    for lv in levels:
        for o in lv.objectives:
            if o.jacobian.ndim != 2 or o.jacobian.shape != (o.value.shape[0], n):
                return f"objective {o.name!r}: jacobian shape {o.jacobian.shape} != (m, {n})"
    return ""


class PaperMethod(Method):
    """Shared frame of the paper's methods: the parameter table, back-end dispatch, and
    numerical failures (a singular system in the numpy reference) as ``Command.failure``."""

    PARAMS = PAPER_PARAMS
    perf_target_us: ClassVar[float | None] = None

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.settings = kernel_settings(self.params)
        self._keys: dict[str, str] = {}  # "alpha/<name>" strings, built once per name
        self._flat = LayoutCache()  # flatten_levels, layout kept while the structure holds
        self._diag_keys: dict[int, tuple[list[str], tuple[str, ...]]] = {}

    @classmethod
    def validate_params(cls, params: Mapping[str, Any]) -> dict[str, Any]:
        """The table's check, then the row scaling's defaults of eta and the damping."""
        return resolve_pinv_defaults(super().validate_params(params))

    def setup(self, stack: Stack) -> None:
        """Compile (or load from numba's cache) the kernel with one call on ``stack``."""
        self.solve(stack)

    def solve(self, stack: Stack) -> Command:
        """Command for this tick (see the subclass for the equations)."""
        try:
            if self.params["backend"] == "numpy":
                return self._solve_numpy(stack)
            return self._solve_numba(stack)
        except np.linalg.LinAlgError as exc:
            return Command.failure(stack, f"{self.name}: LinAlgError: {exc}")

    def alpha_diag(self, names: list[str], alpha: Array) -> dict[str, float]:
        """``alpha_diagnostics(names, alpha, self._keys)``; the key tuple is kept per names
        list (a :class:`LayoutCache` hands out the same list while the structure holds)."""
        hit = self._diag_keys.get(id(names))
        if hit is None or hit[0] is not names:
            if len(self._diag_keys) > 8:
                self._diag_keys.clear()
            keys = tuple(alpha_diagnostics(names, np.zeros(len(names)), self._keys))
            self._diag_keys[id(names)] = hit = (names, keys)
        return dict(zip(hit[1], alpha.tolist(), strict=True))

    def _solve_numpy(self, stack: Stack) -> Command:
        raise NotImplementedError

    def _solve_numba(self, stack: Stack) -> Command:
        raise NotImplementedError


@register_method(
    "simetti",
    family="activation-function recursion",
    description="Simetti et al. 2014 regularized pseudo-inverse recursion, eqs. 25-44 (numba)",
    tags=("compared", "continuity", "paper_figures", "perf_reference"),
)
class Simetti(PaperMethod):
    """Activation-function task-priority recursion, eqs. (25)-(44).

    Parameters: :data:`PAPER_PARAMS`. ``Command.diagnostics`` holds
    ``"alpha/<objective name>"`` for every inequality (the paper's fig. 6).
    """

    perf_target_us: ClassVar[float | None] = 50.0

    def _solve_numpy(self, stack: Stack) -> Command:
        p = self.params
        if why := check_columns(stack, stack.levels):
            return Command.failure(stack, why)
        terms, alphas = compute_level_terms(
            stack.levels,
            p["activation"],
            p["reference_point"],
            p["row_scaling"],
            p["scale_floor"],
            equality_scaling=p["equality_scaling"],
            direction_floor=p["singular_threshold"],
        )
        y = solve_recursion_numpy(
            terms, stack.n, p["singular_threshold"], p["singular_damping"], p["singular_shape"]
        )
        if not np.isfinite(y).all():
            return Command.failure(stack, "simetti: non-finite result", **alphas)
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :], diagnostics=alphas)

    def _solve_numba(self, stack: Stack) -> Command:
        flat, why = gather_levels(self._flat, stack)
        if why:
            return Command.failure(stack, f"simetti: {why}")
        y = np.empty(stack.n)
        alpha = np.empty(flat.jacobian.shape[0])
        status = simetti_kernel(flat[:4], self.settings, y, alpha)
        diag = self.alpha_diag(flat.inequality_names, alpha[flat.inequality_rows])
        if status != 0:
            where = "non-finite input" if status < 0 else f"level {status - 1}"
            return Command.failure(stack, f"simetti: numerical failure ({where})", **diag)
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :], diagnostics=diag)


@register_numpy_backend("simetti", "activation-function recursion")
class SimettiNumpy(Simetti):
    """:class:`Simetti` with ``backend="numpy"`` by default (:func:`register_numpy_backend`)."""


register_variant(
    "simetti.binary",
    "simetti",
    description="simetti with binary activation: inequality tasks inserted and removed "
    "(alpha 1 in the band or past the bound, else 0), the switching practice of section 3.4",
    tags=("compared", "continuity"),
    activation="binary",
)

register_variant(
    "simetti.paper",
    "simetti",
    description="simetti in the paper's form: eq. (28) on raw rows (no row scaling), absolute "
    "p_bar eta 0.3, p_bar(0) 0.04 (eqs. 21, 27; the paper gives no values)",
    tags=("compared", "continuity"),
    **PAPER_FORM,
)
