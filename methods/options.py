"""The vocabulary of method options: shared groups of declared parameters, one name per idea.

Each method declares its parameters as a tuple of :class:`bench.params.Param` (its
``PARAMS``); the groups here are spliced into those tables, so that the same idea has the
same name, range and meaning everywhere:

* :data:`PINV_OPTIONS`: the regularized pseudo-inverse and the objective scaling of
  :mod:`methods.activation.pinv` (``singular_threshold``, ``singular_damping``,
  ``singular_shape``, ``row_scaling``, ``scale_floor``);
* :data:`FORMULATION_OPTIONS`: the shared QP formulation of :mod:`methods.qp_formulation`
  (``inequality_bound``, ``inequality_inclusion``);
* :func:`qp_settings`: a QP back-end's ``tolerance``, ``max_iter``, ``warm_start`` and
  ``regularization``, with the back-end's own defaults;
* :data:`BACKEND`: ``"numba"`` (compiled kernel) or ``"numpy"`` (readable reference).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from bench.params import Param, ParamError
from methods.activation.pinv import DEFAULT_SCALE_FLOOR, ROW_SCALINGS, SINGULAR_SHAPES
from methods.qp_formulation import INEQUALITY_BOUNDS, INEQUALITY_INCLUSIONS


@dataclass(frozen=True)
class TupleParam(Param):
    """A parameter whose value is a tuple of ``type`` items, each checked against the range,
    or (when ``choices`` is not empty) one of the ``choices`` keywords instead."""

    def range_text(self) -> str:
        items = replace(self, choices=())
        text = f"a list of {self.type}s ({Param.range_text(items)})"
        if self.choices:
            text = f"one of {list(self.choices)} or {text}"
        return text

    def check(self, value: Any, where: str = "") -> Any:
        if self.choices and not isinstance(value, list | tuple):
            if value in self.choices:
                return value
        if not isinstance(value, list | tuple):
            label = f"{where}{': ' if where else ''}{self.name}"
            raise ParamError(f"{label}={value!r} must be {self.range_text()}")
        item = replace(self, choices=())
        return tuple(Param.check(item, v, where) for v in value)


BACKEND = Param(
    "backend",
    "numba",
    "implementation: the compiled kernel or the readable numpy reference (same equations; "
    "tested to agree)",
    type="str",
    choices=("numba", "numpy"),
)

SINGULAR_MAX = 1e6
"""Upper bound of ``singular_threshold`` and ``singular_damping``: far above any useful
value (the rows' singular values are about 1 when scaled, a few units when raw), and below
where their squares overflow in the kernels (about 1e154; idv's kernel then raised)."""

PINV_OPTIONS: tuple[Param, ...] = (
    Param(
        "singular_threshold",
        None,
        "eta, support of the bell-shaped damping p_bar of eq. (21) [1 on scaled rows, else "
        "the row's unit]; None: 0.3 with a row scaling, 0.05 without",
        low=0.0,
        low_open=True,
        high=SINGULAR_MAX,
        none_ok=True,
    ),
    Param(
        "singular_damping",
        None,
        "p_bar(0) of eq. (21) [1 on scaled rows, else the row's unit squared]; None: 0.04 "
        "with a row scaling, 0.01 without",
        low=0.0,
        low_open=True,
        high=SINGULAR_MAX,
        none_ok=True,
    ),
    Param(
        "singular_shape",
        "cosine",
        "shape of p_bar: raised cosine or quadratic bell",
        type="str",
        choices=SINGULAR_SHAPES,
    ),
    Param(
        "row_scaling",
        "spectral",
        "scale c_o = max(||J_o||, scale_floor) dividing each objective's rows and rates "
        "(ours: makes eta and the damping relative); none: eq. (28) on the raw rows",
        type="str",
        choices=ROW_SCALINGS,
    ),
    Param(
        "scale_floor",
        DEFAULT_SCALE_FLOOR,
        "floor of c_o [row's unit per unit of y]: smaller rows are not normalized up",
        low=0.0,
        low_open=True,
    ),
)

FORMULATION_OPTIONS: tuple[Param, ...] = (
    Param(
        "inequality_bound",
        "hard",
        "bound b of the rate constraint J y >= -gamma (sigma - b): the hard bound or the "
        "activation start bound +- band",
        type="str",
        choices=INEQUALITY_BOUNDS,
    ),
    Param(
        "inequality_inclusion",
        "always",
        "which inequality rows enter: always, or only while sigma is in its activation band",
        type="str",
        choices=INEQUALITY_INCLUSIONS,
    ),
)

TOLERANCE = Param(
    "tolerance",
    1e-9,
    "the solver's absolute tolerance [rate units] (DAQP primal_tol, proxsuite and OSQP "
    "eps_abs, Clarabel tol_feas and tol_gap_*)",
    low=0.0,
    low_open=True,
)
MAX_ITER = Param(
    "max_iter",
    1000,
    "the solver's iteration limit (DAQP iter_limit, proxsuite outer iterations, OSQP iterations)",
    type="int",
    low=1,
)
MAX_INNER_ITER = Param(
    "max_inner_iter",
    100,
    "proxsuite's limit of inner iterations per outer one (max_iter_in)",
    type="int",
    low=1,
)
WARM_START = Param(
    "warm_start",
    True,
    "start each solve from the solver's previous solution (persistent solver objects)",
    type="bool",
)
REGULARIZATION = Param(
    "regularization",
    1e-10,
    "eps of eps ||y||^2 in the cost, keeping every QP strictly convex [dimensionless]",
    low=0.0,
)


def qp_settings(
    *,
    tolerance: float,
    max_iter: int | None = None,
    warm_start: bool | None = None,
    regularization: float | None = None,
    regularization_doc: str | None = None,
    regularization_positive: bool = False,
) -> tuple[Param, ...]:
    """The QP settings of a back-end with its defaults; a None default leaves a setting out.

    Args:
        tolerance: default of ``tolerance``.
        max_iter: default of ``max_iter``.
        warm_start: default of ``warm_start``.
        regularization: default of ``regularization``.
        regularization_doc: the method's meaning of ``regularization``, if not the
            generic eps ||y||^2.
        regularization_positive: ``regularization`` must be > 0 (else >= 0).
    """
    out = [TOLERANCE.with_default(tolerance)]
    if max_iter is not None:
        out.append(MAX_ITER.with_default(max_iter))
    if warm_start is not None:
        out.append(WARM_START.with_default(warm_start))
    if regularization is not None:
        reg = replace(
            REGULARIZATION,
            default=regularization,
            doc=regularization_doc or REGULARIZATION.doc,
            low_open=regularization_positive,
        )
        out.append(reg)
    return tuple(out)


def flag(name: str, default: bool, doc: str) -> Param:
    """A boolean parameter."""
    return Param(name, default, doc, type="bool")
