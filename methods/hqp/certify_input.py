"""The compiled certificate's input checks and reasons (``verify.certify_lexicographic``).

The kernel (:mod:`methods.hqp.certify_kernels`) reads its packed arrays without bounds checks
and returns codes: these check the arrays before it and turn its codes into the reference's
reasons (:func:`methods.hqp.verify.certify_lexicographic_numpy`).
"""

from __future__ import annotations

import numpy as np

from bench.contract import Array
from methods.hqp import certify_kernels as ck
from methods.hqp.certify_kernels import MAX_CHANGES, MAX_PRIMAL
from methods.qp_formulation import LevelTask, find_bad_numbers


def check_shapes(levels: list[LevelTask], y: Array) -> None:
    """Raise ValueError naming the first level whose arrays do not fit the candidate y."""
    n = y.size
    if y.ndim != 1:
        raise ValueError(f"the candidate must be a vector, got shape {y.shape}")
    for k, t in enumerate(levels):
        A, b, C, lo, up = t.A, t.b, t.C, t.l, t.u
        if (
            A.ndim != 2
            or C.ndim != 2
            or A.shape[1] != n
            or C.shape[1] != n
            or b.shape != (A.shape[0],)
            or lo.shape != (C.shape[0],)
            or up.shape != (C.shape[0],)
        ):
            raise ValueError(
                f"level {k} ({t.name!r}): A {A.shape}, b {b.shape}, C {C.shape}, l {lo.shape}, "
                f"u {up.shape} do not fit a candidate of {n} entries"
            )


def not_finite(
    tasks: list[LevelTask], y: Array, rows: tuple[Array, ...], bounds: tuple[Array, Array]
) -> str:
    """Why the certificate cannot be made ("" when every number is usable): a non-finite
    candidate entry, or (checked on the packed ``rows`` and ``bounds``) a non-finite row or
    a NaN bound, named by the formulation's own check (:func:`find_bad_numbers`)."""
    if not np.isfinite(y).all():
        return "the candidate has a non-finite entry"
    if all(np.isfinite(M).all() for M in rows) and not any(np.isnan(v).any() for v in bounds):
        return ""
    return find_bad_numbers(tasks) or "a level has a non-finite entry"


def kernel_reason(code: int, v1: float, v2: float, primal: bool) -> str:
    """The reference's reason for a level's failed solve (:mod:`methods.hqp.certify_kernels`)."""
    if code == ck.ILL_POSED:
        return f"exact point of norm {v1:.3g} (ill-posed)"
    if code == ck.STATIONARY:
        return f"stationarity {v1:.3g} > {v2:.3g}" + (" (primal)" if primal else "")
    if code == ck.GREW:
        return "primal iterate grew without bound (ill-posed)"
    if primal:
        return f"no KKT point after {MAX_PRIMAL} primal iterations"
    return f"no KKT point after {MAX_CHANGES} active-set changes"
