"""The activation-function recursion of Simetti et al. (2014), sections 3.4-3.7.

Per level i (highest priority first), with rows J_i (``n^T H`` of eq. 15 for scalars, H for
zeroed vectors as in eq. 43), activations ``A_i = diag(alpha)`` (eq. 30; alpha = 1 for
equality rows) and reference rates sigma_dot_ref (eq. 16; ``-gamma s`` for zeroed vectors,
eqs. 18/43):

    G_i = A_i J_i                                           (30), (43)
    zeta_i = A_i sigma_dot_ref                              (29)
    G^_i = G_i Q_{i-1}                                      (35)
    T_i = I - Q_{i-1} G^_i^# G_i
    rho_i = T_i rho_{i-1} + Q_{i-1} G^_i^# zeta_i           (39)
    Q_i = Q_{i-1} (I - G^_i^# G^_i)

from ``rho_0 = 0, Q_0 = I`` (eq. 38), and ``y = rho_L`` (eq. 44). The pseudo-inverse is the
regularized one of eq. (28), generalised to multi-row levels as documented in
:mod:`methods._pinv`. By default every objective's rows and reference rates are first divided
by the objective's Jacobian norm (``row_scaling``, documented in :mod:`methods._pinv`), which
leaves the unregularized solution unchanged and makes eta, damping and the activation term of
eq. (27) act alike on objectives in rad, m or 1. The vehicle-motion minimization of eq. (45)
is the last level of the Stack when the scenario includes it (a zeroed-vector equality on v).

Two back-ends compute the same thing: ``"numpy"`` follows the equations literally (a readable
reference, about 0.3 ms per solve), ``"numba"`` runs the whole recursion in one compiled
call (agreeing with numpy to 1e-12; tested).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from bench.contract import Array, Command, Level, Method, Stack
from bench.registry import register_method
from methods._activation import (
    ACTIVATIONS,
    REFERENCE_POINTS,
    LevelTerms,
    alpha_diagnostics,
    compute_level_terms,
    flatten_levels,
)
from methods._checks import check_choice
from methods._pinv import (
    ACTIVATION_CODES,
    DEFAULT_DAMPING,
    DEFAULT_SCALE_FLOOR,
    DEFAULT_THRESHOLD,
    REFERENCE_CODES,
    ROW_SCALING_CODES,
    SHAPE_CODES,
    check_pinv_params,
    regularized_pinv,
    simetti_kernel,
)

BACKENDS: tuple[str, ...] = ("numba", "numpy")


class PaperParams:
    """Parameters shared by the paper's two methods (simetti, simetti_dp), validated.

    Args:
        activation: shape of the activation function alpha of an inequality row
            (:data:`methods._activation.ACTIVATIONS`): ``"cosine"`` (raised cosine, default),
            ``"smoothstep"`` (cubic), or ``"binary"`` (on/off switch, to show chattering).
        reference_point: sigma_o of eq. (16) for inequalities
            (:data:`methods._activation.REFERENCE_POINTS`): ``"activation_start"`` (default,
            bound +- band) or ``"bound"``.
        singular_threshold: eta, support of the bell-shaped damping p_bar (eq. 21): singular
            values of a level's (projected, activation-weighted) rows below it are damped.
            Relative [1] with the default row scaling, else in the row's unit. Default
            :data:`methods._pinv.DEFAULT_THRESHOLD` (reasoning there).
        singular_damping: p_bar(0) (eq. 21) [1, or the row's unit squared without scaling],
            > 0. Default :data:`methods._pinv.DEFAULT_DAMPING`.
        singular_shape: ``"cosine"`` (default) or ``"quadratic"``
            (:data:`methods._pinv.SINGULAR_SHAPES`).
        row_scaling: objective scale c_o by which every objective's rows and reference rates
            are divided before the recursion (:mod:`methods._pinv`, "Objective scaling"):
            ``"spectral"`` (default, ``max(||J_o||_2, floor)``), ``"frobenius"`` or
            ``"none"`` (the raw rows: eq. (28) literally, with eta in each row's unit).
        scale_floor: floor of c_o [row's unit per unit of y] (default
            :data:`methods._pinv.DEFAULT_SCALE_FLOOR` = 1e-3), > 0.
        backend: ``"numba"`` (default, compiled kernel) or ``"numpy"`` (reference).
    """

    def __init__(
        self,
        activation: str = "cosine",
        reference_point: str = "activation_start",
        singular_threshold: float | None = None,
        singular_damping: float | None = None,
        singular_shape: str = "cosine",
        row_scaling: str = "spectral",
        scale_floor: float = DEFAULT_SCALE_FLOOR,
        backend: str = "numba",
    ) -> None:
        self.activation = check_choice("activation", activation, ACTIVATIONS)
        self.reference_point = check_choice("reference_point", reference_point, REFERENCE_POINTS)
        (
            self.row_scaling,
            self.singular_threshold,
            self.singular_damping,
            self.singular_shape,
            self.scale_floor,
        ) = check_pinv_params(
            row_scaling, singular_threshold, singular_damping, singular_shape, scale_floor
        )
        self.backend = check_choice("backend", backend, BACKENDS)
        self.codes = (
            ACTIVATION_CODES[self.activation],
            REFERENCE_CODES[self.reference_point],
            SHAPE_CODES[self.singular_shape],
        )
        self.scale_code = ROW_SCALING_CODES[self.row_scaling]

    def as_dict(self) -> dict[str, Any]:
        """The parameters as keyword arguments."""
        return {
            "activation": self.activation,
            "reference_point": self.reference_point,
            "singular_threshold": self.singular_threshold,
            "singular_damping": self.singular_damping,
            "singular_shape": self.singular_shape,
            "row_scaling": self.row_scaling,
            "scale_floor": self.scale_floor,
            "backend": self.backend,
        }


def solve_recursion_numpy(
    terms: Sequence[LevelTerms],
    n: int,
    singular_threshold: float = DEFAULT_THRESHOLD,
    singular_damping: float = DEFAULT_DAMPING,
    singular_shape: str = "cosine",
) -> Array:
    """Eqs. (38)-(39) and (44) written as in the paper (numpy reference).

    Args:
        terms: per level, the rows J_i (m, n), activations (m,) and reference rates (m,)
            (:func:`methods._activation.compute_level_terms`, which also applies the
            objective scaling).
        n: number of columns of y.
        singular_threshold, singular_damping, singular_shape: p_bar (see
            :mod:`methods._pinv`).

    Returns:
        (n,) y = rho_L [rad/s, m/s].
    """
    eye = np.eye(n)
    rho = np.zeros(n)  # eq. (38)
    q = eye.copy()
    for jac, alpha, reference in terms:
        g = alpha[:, None] * jac  # G_i, eq. (30)
        zeta = alpha * reference  # eq. (29)
        g_hat = g @ q  # eq. (35)
        g_pinv = regularized_pinv(
            jac @ q, alpha, singular_threshold, singular_damping, singular_shape
        )  # eq. (28)
        t = eye - q @ g_pinv @ g  # eq. (39)
        rho = t @ rho + q @ g_pinv @ zeta
        q = q @ (eye - g_pinv @ g_hat)
    return rho  # eq. (44)


def check_columns(stack: Stack, levels: Sequence[Level]) -> str:
    """Why the rows of ``levels`` do not fit the stack's n columns, or '' when they do."""
    n = stack.n
    for lv in levels:
        for o in lv.objectives:
            if o.jacobian.ndim != 2 or o.jacobian.shape != (o.value.shape[0], n):
                return f"objective {o.name!r}: jacobian shape {o.jacobian.shape} != (m, {n})"
    return ""


class PaperMethod(Method):
    """Shared frame of the paper's methods: :class:`PaperParams`, back-end dispatch, and
    numerical failures returned as ``Command.failure`` (never raised)."""

    default_backend = "numba"
    label = "paper method"
    extra_params: tuple[str, ...] = ()
    """Keyword parameters a subclass takes besides :class:`PaperParams` (for the error)."""

    def __init__(self, **params: Any) -> None:
        params.setdefault("backend", self.default_backend)
        try:
            self.params = PaperParams(**params)
        except TypeError as exc:
            valid = sorted([*self.extra_params, *PaperParams().as_dict()])
            raise TypeError(f"method {self.name!r}: {exc}; valid parameters: {valid}") from None
        self._keys: dict[str, str] = {}

    def setup(self, stack: Stack) -> None:
        """Compile (or load from numba's cache) the kernel with one call on ``stack``."""
        self.solve(stack)

    def solve(self, stack: Stack) -> Command:
        """Command for this tick (see the subclass for the equations)."""
        try:
            if self.params.backend == "numpy":
                return self._solve_numpy(stack)
            return self._solve_numba(stack)
        except Exception as exc:  # numerical failure must be a result, not an exception
            return Command.failure(stack, f"{self.label}: {type(exc).__name__}: {exc}")

    def _solve_numpy(self, stack: Stack) -> Command:
        raise NotImplementedError

    def _solve_numba(self, stack: Stack) -> Command:
        raise NotImplementedError


@register_method(
    "simetti",
    family="activation-function recursion",
    description="Simetti et al. 2014 regularized pseudo-inverse recursion, eqs. 25-44 (numba)",
)
class Simetti(PaperMethod):
    """Activation-function task-priority recursion, eqs. (25)-(44).

    Args:
        activation: activation shape, ``"cosine"`` (default), ``"smoothstep"`` or
            ``"binary"``.
        reference_point: sigma_o of eq. (16) for inequalities, ``"activation_start"``
            (default) or ``"bound"``.
        singular_threshold: support eta of p_bar (default
            :data:`methods._pinv.DEFAULT_THRESHOLD`, relative;
            :data:`methods._pinv.RAW_THRESHOLD` with ``row_scaling="none"``).
        singular_damping: p_bar(0) (default :data:`methods._pinv.DEFAULT_DAMPING`;
            :data:`methods._pinv.RAW_DAMPING` with ``row_scaling="none"``).
        singular_shape: p_bar shape, ``"cosine"`` (default) or ``"quadratic"``.
        row_scaling: ``"spectral"`` (default), ``"frobenius"`` or ``"none"``: the objective
            scale by which rows and reference rates are divided (:class:`PaperParams`).
        scale_floor: floor of the objective scale (default 1e-3).
        backend: ``"numba"`` (default) or ``"numpy"`` (readable reference).

    ``Command.diagnostics`` holds ``"alpha/<objective name>"`` for every inequality.
    """

    label = "simetti"

    def _solve_numpy(self, stack: Stack) -> Command:
        p = self.params
        if why := check_columns(stack, stack.levels):
            return Command.failure(stack, why)
        terms, alphas = compute_level_terms(
            stack.levels, p.activation, p.reference_point, p.row_scaling, p.scale_floor
        )
        y = solve_recursion_numpy(
            terms, stack.n, p.singular_threshold, p.singular_damping, p.singular_shape
        )
        if not np.isfinite(y).all():
            return Command.failure(stack, "simetti: non-finite result", **alphas)
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :], diagnostics=alphas)

    def _solve_numba(self, stack: Stack) -> Command:
        p = self.params
        flat = flatten_levels(stack.levels)
        jac = flat.jacobian
        if jac.shape[1] != stack.n:
            return Command.failure(stack, f"simetti: rows have {jac.shape[1]} != n columns")
        y = np.empty(stack.n)
        alpha = np.empty(jac.shape[0])
        act, ref, shape = p.codes
        status = simetti_kernel(
            jac,
            flat.value,
            flat.params,
            flat.level_objectives,
            act,
            ref,
            shape,
            p.singular_threshold,
            p.singular_damping,
            p.scale_code,
            p.scale_floor,
            y,
            alpha,
        )
        diag = alpha_diagnostics(flat.inequality_names, alpha[flat.inequality_rows], self._keys)
        if status != 0:
            where = "non-finite input" if status < 0 else f"level {status - 1}"
            return Command.failure(stack, f"simetti: numerical failure ({where})", **diag)
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :], diagnostics=diag)


@register_method(
    "simetti.numpy",
    family="activation-function recursion",
    description="simetti with the readable numpy back-end (reference for the numba kernel)",
)
class SimettiNumpy(Simetti):
    """:class:`Simetti` with ``backend="numpy"`` by default."""

    default_backend = "numpy"
