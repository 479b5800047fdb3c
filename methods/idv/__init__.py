"""Intermediate desired value (IDV): continuous task transitions in an exact hierarchy.

J. Lee, N. Mansard, J. Park, "Intermediate desired value approach for task transition of
robots in kinematic control", IEEE T-RO 28(6):1260-1277 (2012); the transition problem and
the continuous inverse it is compared with: N. Mansard, O. Khatib, A. Kheddar, "A unified
approach to integrate unilateral constraints in the stack of tasks", IEEE T-RO 25(3):670-685
(2009). The paper texts were not available to us; the equations below are written from the
published formulation as we know it (labels (I1)-(I5) are ours), and the properties the
method rests on are proved below and tested (``tests/test_idv.py``).

The hierarchy (I1)
------------------
Every level of the Stack, in order, with the exact null-space recursion (the classical
method's, with the bell-damped inverse of :mod:`methods.activation.pinv` as its only
regularization):

    y_k = y_{k-1} + X_k^# (d_k - J_k y_{k-1}),   N_k = N_{k-1} - X_k^# X_k,   X_k = J_k N_{k-1}

from ``y_0 = 0, N_0 = I``; ``d_k`` are the desired rates of level k's rows. Rows and rates are
divided by each objective's scale c_o as in the other methods (:mod:`methods.activation.pinv`).

Activation and desired values (I2)-(I3)
---------------------------------------
Equality rows have ``h = 1`` and ``d = r = -gamma (s - s^o)`` (seed eqs. 16/18/43). An
inequality row has the activation ``h = a(t)`` of its normalized position t in the band
(0 at the hard bound, 1 at the activation start; ``a`` the raised cosine, or the cubic
smoothstep, as the smooth activation of the seed's eq. (19)) and the reference rate r of the
seed's eq. (16) (pointing back to ``reference_point``). Rows with h = 0 are left out, rows
with h = 1 are ordinary tasks (d = r), and a row i *in transition* (0 < h_i < 1) gets the
intermediate desired value

    d_i = h_i r_i + (1 - h_i) J_i ybar_i                                            (I2)

where ``ybar_i`` is the command of the same hierarchy *without row i* (with the other rows'
desired values). At h_i = 0 the hierarchy with row i asking for ``J_i ybar_i`` returns
exactly ``ybar_i`` (ybar_i satisfies row i and stays optimal for every other level, at the
level of row i and below: a lexicographic argument, exact for exact pseudo-inverses), so the
command is continuous when a row enters or leaves; at h_i = 1 it is the ordinary task.

Several rows in transition (I4)-(I5)
------------------------------------
The command is affine in the desired values of the rows in transition T:
``y = Y_0 + sum_j Y_j d_j`` (one recursion with 1 + |T| right-hand sides), and so is each
``ybar_i = Ybar_i0 + sum_{j != i} Ybar_ij d_j`` (one recursion without row i). (I2) for all
i in T is then the |T| x |T| linear system

    d_i - (1 - h_i) sum_{j != i} J_i Ybar_ij d_j = h_i r_i + (1 - h_i) J_i Ybar_i0     (I4)

solved exactly (the coupled IDV; when it is singular, the least-squares solution is used and
``idv_singular`` counts it), and ``y = Y_0 + sum_j Y_j d_j`` (I5). With one row in transition,
(I4)-(I5) reduce to ``y = h y_with + (1 - h) y_without`` (the command is affine in d_i).
Cost: |T| + 1 recursions per tick.

Damping correction (I6), ours
-----------------------------
The property "row i at h_i = 0 changes nothing" needs exact pseudo-inverses. With the bell
damping (which this UVMS needs: without it the exact hierarchy of twenty scalar inequality
rows meets algorithmic singularities and commanded 200-550 rad/s on paper_sim, see
docs/decisions.md) the lower levels are damped differently once row i is in the hierarchy,
and a row entering its band made the command jump (3 % of its norm on a synthetic stack).
With ``damping_correction`` the command is

    y = y(d) + sum_{i in T} (1 - h_i) delta_i,   delta_i = ybar_i - y(d; d_i = J_i ybar_i)   (I6)

where ``y(d; d_i = J_i ybar_i)`` is the hierarchy with row i asking for what it gets without
it (affine in d, so free). delta_i is zero in the exact hierarchy (pure IDV) and makes the
limit h_i -> 0 exactly ybar_i with one row in transition (with several, up to products of
defects); at h_i = 1 it vanishes.

Diagnostics: ``alpha/<objective>`` = h of every inequality, ``idv_transitions`` (|T|),
``idv_active`` (inequalities with h = 1) and ``idv_singular``.

Back-ends: ``"numba"`` (one compiled call, ``idv_kernel`` in
:mod:`methods.set_based._kernels`, which holds every compiled helper of the three families
for numba's cache) and ``"numpy"`` (this file, readable); tested to agree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from bench.contract import Command, Level, Method, Stack
from bench.params import Param
from bench.registry import register_method
from methods.activation.arrays import ROW_SCALING_CODES, SHAPE_CODES, LayoutCache, gather_source
from methods.activation.functions import (
    compute_activation,
    compute_position,
    compute_reference_rate,
)
from methods.activation.pinv import objective_scale, p_bar, resolve_pinv_defaults
from methods.activation.simetti import register_numpy_backend
from methods.options import BACKEND, PINV_OPTIONS

Array = NDArray[np.float64]

IDV_PARAMS: tuple[Param, ...] = (
    Param(
        "activation",
        "cosine",
        "activation h over the band: cosine (raised cosine, C^1) or smoothstep (cubic); as "
        "alpha of the seed's eq. (19)",
        type="str",
        choices=("cosine", "smoothstep"),
    ),
    Param(
        "reference_point",
        "activation_start",
        "sigma_o of the inequality reference rate (seed eq. 16): activation_start or bound",
        type="str",
        choices=("activation_start", "bound"),
    ),
    *PINV_OPTIONS,
    Param(
        "singular_tolerance",
        1e-10,
        "reciprocal condition number below which the coupled system (I4) is solved in the "
        "least-squares sense (counted in idv_singular); ours",
        low=0.0,
        low_open=True,
    ),
    Param(
        "damping_correction",
        True,
        "add (I6), the damping defect of each row in transition weighted by 1 - h, so that a "
        "row entering its band changes nothing although the damped inverses are not exact; "
        "ours (zero in the exact hierarchy)",
        type="bool",
    ),
    BACKEND,
)


class IdvRows(NamedTuple):
    """Rows in force at one tick (h > 0), in priority order.

    Attributes:
        jac: (R, n) rows divided by their objective scale.
        rate: (R,) reference rates r (divided by the same scale).
        h: (R,) activations (1 for equalities and fully active inequalities).
        level: (R,) hierarchy level of each row (consecutive integers from 0).
        alphas: h of every inequality objective, by name (diagnostics).
    """

    jac: Array
    rate: Array
    h: Array
    level: NDArray[np.int64]
    alphas: dict[str, float]


def build_idv_rows(
    levels: Sequence[Level],
    activation: str,
    reference_point: str,
    row_scaling: str,
    scale_floor: float,
) -> IdvRows:
    """Activations (I3) and reference rates of every row; rows with h = 0 left out."""
    jacs: list[Array] = []
    rates: list[float] = []
    hs: list[float] = []
    lev: list[int] = []
    alphas: dict[str, float] = {}
    k = 0
    for lv in levels:
        used = False
        for o in lv.objectives:
            if o.kind == "equality":
                c = objective_scale(o.jacobian, row_scaling, scale_floor)
                jacs.append(o.jacobian / c)
                rates.extend((-o.gain * (o.value - o.bound) / c).tolist())
                hs.extend([1.0] * o.m)
                lev.extend([k] * o.m)
                used = True
                continue
            sigma = float(o.value[0])
            h = compute_activation(compute_position(o.kind, sigma, o.bound, o.band), activation)
            alphas[f"alpha/{o.name}"] = h
            if h <= 0.0:
                continue
            c = objective_scale(o.jacobian, row_scaling, scale_floor)
            jacs.append(o.jacobian / c)
            r = compute_reference_rate(o.kind, sigma, o.bound, o.band, o.gain, reference_point)
            rates.append(r / c)
            hs.append(h)
            lev.append(k)
            used = True
        k += used
    n = levels[0].objectives[0].jacobian.shape[1] if levels else 0
    return IdvRows(
        np.vstack(jacs) if jacs else np.zeros((0, n)),
        np.array(rates),
        np.array(hs),
        np.array(lev, dtype=np.int64),
        alphas,
    )


def recursion_multi(
    jac: Array,
    level: NDArray[np.int64],
    desired: Array,
    n: int,
    eta: float,
    damping: float,
    shape: str,
) -> Array:
    """The recursion (I1) for several right-hand sides at once.

    Args:
        jac: (R, n) rows in force; level: (R,) their levels (non-decreasing).
        desired: (R, c) desired rates, one column per right-hand side.
        n: columns; eta, damping, shape: the bell damping.

    Returns:
        (n, c) the command for each right-hand side.
    """
    y = np.zeros((n, desired.shape[1]))
    null = np.eye(n)
    if jac.shape[0] == 0:
        return y
    bounds = np.flatnonzero(np.diff(level)) + 1
    for idx in np.split(np.arange(jac.shape[0]), bounds):
        j = jac[idx]
        x = j @ null
        u, s, vt = np.linalg.svd(x, full_matrices=False)
        d = s * s + p_bar(s, eta, damping, shape)
        inv = np.divide(s, d, out=np.zeros_like(s), where=d > 0.0)
        xp = (vt.T * inv) @ u.T
        y = y + xp @ (desired[idx] - j @ y)
        null = null - xp @ x
    return y


class IdvResult(NamedTuple):
    y: Array
    transitions: int
    singular: bool


def solve_idv(
    rows: IdvRows,
    n: int,
    eta: float,
    damping: float,
    shape: str,
    rcond: float,
    correct: bool = True,
) -> IdvResult:
    """(I4)-(I5), and (I6) when ``correct``: the command with the intermediate desired
    values of the rows in transition."""
    trans = np.flatnonzero(rows.h < 1.0)
    t = trans.size
    rhs = np.zeros((rows.jac.shape[0], 1 + t))
    rhs[:, 0] = np.where(rows.h < 1.0, 0.0, rows.rate)
    for col, i in enumerate(trans):
        rhs[i, 1 + col] = 1.0
    full = recursion_multi(rows.jac, rows.level, rhs, n, eta, damping, shape)
    if t == 0:
        return IdvResult(full[:, 0], 0, False)
    a = np.eye(t)
    b = np.empty(t)
    ybars = []
    for col, i in enumerate(trans):
        keep = np.arange(rows.jac.shape[0]) != i
        ybar = recursion_multi(
            rows.jac[keep], rows.level[keep], rhs[keep], n, eta, damping, shape
        )  # column 1 + col is zero: row i is not there
        ybars.append(ybar)
        hi = rows.h[i]
        ji = rows.jac[i]
        b[col] = hi * rows.rate[i] + (1.0 - hi) * float(ji @ ybar[:, 0])
        coupling = (1.0 - hi) * (ji @ ybar[:, 1:])
        coupling[col] = 0.0
        a[col] -= coupling
    singular = False
    try:
        sv = np.linalg.svd(a, compute_uv=False)
        if sv[-1] < rcond * sv[0]:
            raise np.linalg.LinAlgError("ill-conditioned")
        d = np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        singular = True
        d = np.linalg.lstsq(a, b, rcond=rcond)[0]
    y = full[:, 0] + full[:, 1:] @ d
    if not correct:
        return IdvResult(y, t, singular)
    out = y.copy()
    for col, i in enumerate(trans):  # (I6): the damping defect of each row in transition
        ybar = ybars[col][:, 0] + ybars[col][:, 1:] @ d
        transparent = y + full[:, 1 + col] * (float(rows.jac[i] @ ybar) - d[col])
        out += (1.0 - rows.h[i]) * (ybar - transparent)
    return IdvResult(out, t, singular)


@register_method(
    "idv",
    family="intermediate desired value",
    description=(
        "Lee-Mansard-Park 2012 intermediate desired value: inequalities in an exact hierarchy "
        "with h-blended desired rates, coupled transitions solved exactly (numba)"
    ),
    tags=("compared", "continuity"),
)
class IDV(Method):
    """Exact hierarchy with intermediate desired values (module docstring, (I1)-(I5))."""

    PARAMS = IDV_PARAMS

    @classmethod
    def validate_params(cls, params: Mapping[str, Any]) -> dict[str, Any]:
        """The table's check, then the row scaling's defaults of eta and the damping."""
        return resolve_pinv_defaults(super().validate_params(params))

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        p = self.params
        eta = self.eta = float(p["singular_threshold"])
        beta = self.beta = float(p["singular_damping"])
        self._codes = np.array(
            [
                0 if p["activation"] == "cosine" else 1,
                0 if p["reference_point"] == "activation_start" else 1,
                SHAPE_CODES[p["singular_shape"]],
                ROW_SCALING_CODES[p["row_scaling"]],
                int(p["damping_correction"]),
            ],
            dtype=np.int64,
        )
        self._reals = np.array(
            [
                eta,
                beta,
                p["scale_floor"],
                p["singular_tolerance"],
            ]
        )
        self._alpha_keys: dict[str, str] = {}
        self._flat = LayoutCache()  # flatten_levels, layout kept while the structure holds

    def setup(self, stack: Stack) -> None:
        """Compile (or load from numba's cache) the kernel with one call on ``stack``."""
        self.solve(stack)

    def solve(self, stack: Stack) -> Command:
        """Command for this tick."""
        if self.params["backend"] == "numpy":
            return self._solve_numpy(stack)
        return self._solve_numba(stack)

    def _solve_numba(self, stack: Stack) -> Command:
        from methods.set_based._kernels import idv_kernel

        flat = self._flat(stack.levels, gather_source(stack, "levels"))
        if flat.jacobian.shape[1] != stack.n:
            return Command.failure(stack, f"idv: rows do not have n = {stack.n} columns")
        y = np.empty(stack.n)
        alpha = np.empty(flat.jacobian.shape[0])
        diag = np.zeros(2)
        status = idv_kernel(
            flat.jacobian,
            flat.value,
            flat.params,
            flat.level_objectives,
            self._codes,
            self._reals,
            y,
            alpha,
            diag,
        )
        if status < 0:
            return Command.failure(stack, "idv: non-finite or huge rows or values")
        al = alpha[flat.inequality_rows].tolist()
        keys = self._alpha_keys
        out: dict[str, float] = {}
        n_active = 0.0
        for name, a in zip(flat.inequality_names, al, strict=True):
            key = keys.get(name)
            if key is None:
                key = keys[name] = "alpha/" + name
            out[key] = a
            n_active += a >= 1.0
        if status != 0:
            return Command.failure(stack, "idv: non-finite result", **out)
        out["idv_transitions"] = float(diag[0])
        out["idv_active"] = n_active
        out["idv_singular"] = float(diag[1])
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :], diagnostics=out)

    def _solve_numpy(self, stack: Stack) -> Command:
        p = self.params
        for lv in stack.levels:
            for o in lv.objectives:
                if o.jacobian.shape != (o.m, stack.n):
                    return Command.failure(stack, f"idv: objective {o.name!r} has a bad shape")
                if not (np.isfinite(o.jacobian).all() and np.isfinite(o.value).all()):
                    return Command.failure(stack, "idv: non-finite or huge rows or values")
                if max(np.abs(o.jacobian).max(initial=0.0), np.abs(o.value).max()) > 1e150:
                    return Command.failure(stack, "idv: non-finite or huge rows or values")
        rows = build_idv_rows(
            stack.levels, p["activation"], p["reference_point"], p["row_scaling"], p["scale_floor"]
        )
        try:
            res = solve_idv(
                rows,
                stack.n,
                self.eta,
                self.beta,
                p["singular_shape"],
                p["singular_tolerance"],
                p["damping_correction"],
            )
        except np.linalg.LinAlgError as exc:
            return Command.failure(stack, f"idv: {exc}", **rows.alphas)
        y = res.y
        if not np.isfinite(y).all():
            return Command.failure(stack, "idv: non-finite result", **rows.alphas)
        diag = dict(rows.alphas)
        diag["idv_transitions"] = float(res.transitions)
        diag["idv_active"] = float(sum(1 for v in rows.alphas.values() if v >= 1.0))
        diag["idv_singular"] = float(res.singular)
        return Command(qdot=y[: stack.n_arm].copy(), v=y[stack.n_arm :].copy(), diagnostics=diag)


@register_numpy_backend("idv", "intermediate desired value")
class IDVNumpy(IDV):
    """:class:`IDV` with ``backend="numpy"`` by default (:func:`register_numpy_backend`)."""
