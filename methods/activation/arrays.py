"""Levels flattened into contiguous arrays, and the integer codes of the compiled kernels.

:func:`flatten_levels` turns levels of Objectives into a few arrays with as few numpy calls
as possible; :class:`LayoutCache` does the same and keeps the per-objective part between
calls whose levels have the same structure (the ticks of a run); :func:`kernel_settings`
encodes the method's choices once. The kernels of :mod:`methods.activation.kernels` take
both as plain tuples (numba dispatches a plain tuple as fast as positional arguments, a
NamedTuple about 2 us slower per call).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from itertools import chain
from operator import attrgetter, is_
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from bench.contract import GATHER_KEY, Level, Stack

Array = NDArray[np.float64]

KIND_CODES: dict[str, int] = {"equality": 0, "lower": 1, "upper": 2}
ACTIVATION_CODES: dict[str, int] = {"cosine": 0, "smoothstep": 1, "binary": 2}
REFERENCE_CODES: dict[str, int] = {"activation_start": 0, "bound": 1}
SHAPE_CODES: dict[str, int] = {"cosine": 0, "quadratic": 1}
ROW_SCALING_CODES: dict[str, int] = {"spectral": 0, "frobenius": 1, "none": 2}
EQUALITY_SCALING_CODES: dict[str, int] = {"objective": 0, "directions": 1}

KernelSettings = tuple[int, int, int, float, float, int, float, int]
"""``(activation, reference_point, singular_shape, eta, damping, row_scaling, scale_floor,
equality_scaling)``: the codes above and the p_bar and scaling parameters, in this order."""


def kernel_settings(params: Mapping[str, Any]) -> KernelSettings:
    """The kernels' settings tuple from a paper method's validated parameters."""
    return (
        ACTIVATION_CODES[params["activation"]],
        REFERENCE_CODES[params["reference_point"]],
        SHAPE_CODES[params["singular_shape"]],
        float(params["singular_threshold"]),
        float(params["singular_damping"]),
        ROW_SCALING_CODES[params["row_scaling"]],
        float(params["scale_floor"]),
        EQUALITY_SCALING_CODES[params["equality_scaling"]],
    )


class FlatLevels(NamedTuple):
    """Levels flattened into contiguous arrays for the compiled kernels.

    ``flat[:4]`` (a plain tuple) is what the kernels take.

    Attributes:
        jacobian: (R, n) all rows of all levels, in priority order.
        value: (R,) all values (sigma, or the components of s).
        params: (n_obj, 5) per objective: kind code (:data:`KIND_CODES`), bound, band,
            gain [1/s], number of rows.
        level_objectives: (L,) number of objectives in each level.
        inequality_names: names of the inequality objectives, in row order.
        inequality_rows: (n_ineq,) row index of each inequality objective.
        names: every objective's name, in order (icat's a_p vector).
    """

    jacobian: Array
    value: Array
    params: Array
    level_objectives: NDArray[np.int64]
    inequality_names: list[str]
    inequality_rows: NDArray[np.int64]
    names: list[str]


def flatten_levels(levels: Sequence[Level]) -> FlatLevels:
    """Flatten levels into :class:`FlatLevels` (one Python pass, five numpy calls).

    The simetti, simetti_dp, icat, icat_dp, set_based and idv methods all read it."""
    jacs = []
    vals = []
    flat: list[float] = []
    counts = []
    names = []
    ineq = []
    ineq_rows = []
    row = 0
    codes = KIND_CODES
    for lv in levels:
        objs = lv.objectives
        counts.append(len(objs))
        for o in objs:
            v = o.value
            m = len(v)
            jacs.append(o.jacobian)
            vals.append(v)
            kind = o.kind
            flat += (codes[kind], o.bound, o.band, o.gain, m)
            names.append(o.name)
            if kind != "equality":
                ineq.append(o.name)
                ineq_rows.append(row)
            row += m
    return FlatLevels(
        np.concatenate(jacs),
        np.concatenate(vals),
        np.array(flat).reshape(-1, 5),
        np.array(counts, dtype=np.int64),
        ineq,
        np.array(ineq_rows, dtype=np.int64),
        names,
    )


def gather_levels(cache: LayoutCache, stack: Stack, attr: str = "levels") -> tuple[Any, str]:
    """``stack``'s ``attr`` levels flattened through ``cache`` (one gather of the builder's
    buffer while its layout holds), and why their rows do not fit the stack's n columns
    ("" when they do): the kernels read without bounds checks."""
    flat = cache(getattr(stack, attr), gather_source(stack, attr))
    k = flat.jacobian.shape[1]
    return flat, ("" if k == stack.n else f"rows have {k} != {stack.n} columns")


def gather_source(stack: Stack, attr: str) -> Any:
    """The builder's gather entry of ordering ``attr`` (``"levels"``, ``"arm_levels"``,
    ``"vehicle_levels"``) for :class:`LayoutCache`, or None (:data:`GATHER_KEY`)."""
    entry = stack.__dict__.get(GATHER_KEY)
    if entry is None:
        return None
    return (entry[0], entry[1], entry[2][attr])


_OBJECTIVES = attrgetter("objectives")
_VALUE = attrgetter("value")
_JACOBIAN = attrgetter("jacobian")
_STATIC = attrgetter("name", "kind", "bound", "band", "gain")


class LayoutCache:
    """:func:`flatten_levels` that reuses the per-objective part of the previous call.

    ``flatten`` is any function of that form whose result is a NamedTuple starting with
    the stacked Jacobian and values, the rest depending only on the structure.

    The per-objective parameters, level counts, inequality names and rows depend only on
    the levels' structure: the number of levels and objectives, each level's objective
    count, each objective's rows and its name, kind, bound, band and gain. Every call reads
    these fields (C-level ``map``s, no Python loop) and reuses the previous layout when
    each one is the *same object* as before (``is``; the cache holds references, so an
    identical object has an identical value, and ``0.0``/``-0.0`` cannot be confused).
    The Stack builder hands out every tick objectives whose static fields are the same
    objects (``scenarios.objectives``' templates), so a run hits on every tick after the
    first; any other change (hand-made Stacks with new floats, a level removed by an
    action switch) rebuilds through :func:`flatten_levels`. The Jacobians and values are
    concatenated anew on every call, so the result equals ``flatten_levels(levels)``
    exactly (tests/test_layout_cache.py).
    """

    __slots__ = ("_flatten", "_layout", "_signature", "_token")

    def __init__(self, flatten: Callable[[Sequence[Level]], Any] = flatten_levels) -> None:
        self._flatten = flatten
        self._signature: list[Any] = []
        self._layout: tuple[Any, ...] | None = None
        self._token: object = None

    def __call__(self, levels: Sequence[Level], source: Any = None) -> Any:
        """``flatten_levels(levels)``, with the cached layout when the structure is the same.

        ``source``: ``(values, rows, (token, value index, row index))`` from a builder's
        gather entry (:data:`bench.contract.GATHER_KEY`) for ``levels``, or None. While the
        token is the one recorded, the arrays are one gather of each buffer; a new token is
        recorded only after its gather equals the concatenation exactly.
        """
        if source is not None:
            vbuf, jbuf, (token, vidx, jidx) = source
            if token is self._token and self._layout is not None:
                make, *rest = self._layout  # take: the rows' gather at a third of jbuf[jidx]
                return make(jbuf.take(jidx, axis=0), vbuf.take(vidx), *rest)
        flat = self._by_signature(levels)
        if source is not None and (
            np.array_equal(flat[0], jbuf[jidx]) and np.array_equal(flat[1], vbuf[vidx])
        ):
            self._token = token
        return flat

    def _by_signature(self, levels: Sequence[Level]) -> Any:
        """The layout reused when every static field is the same object as before."""
        groups = tuple(map(_OBJECTIVES, levels))
        objs = tuple(chain.from_iterable(groups))
        vals = list(map(_VALUE, objs))
        sig = [len(groups), len(objs), *map(len, groups), *map(len, vals)]
        sig.extend(chain.from_iterable(map(_STATIC, objs)))
        old = self._signature
        layout = self._layout
        if layout is None or len(sig) != len(old) or not all(map(is_, sig, old)):
            flat = self._flatten(levels)
            self._token = None
            self._signature = sig
            self._layout = (type(flat), *flat[2:])
            return flat
        make, *rest = layout
        return make(np.concatenate(list(map(_JACOBIAN, objs))), np.concatenate(vals), *rest)
