"""Compiled kernel of ``classical``: the equality-converted null-space recursion in one call.

The numba twin of :meth:`methods.classical.Classical._solve_numpy` (the readable numpy
reference; ``tests/test_classical.py`` checks that they agree to 1e-12), on the arrays of
:func:`methods.activation.arrays.flatten_levels`. Every helper lives in this file: numba's
on-disk cache only notices changes to the file of the function it compiled.

Per level, highest priority first (Siciliano and Slotine 1991; :mod:`methods.classical`):
rows and reference rates divided by each objective's scale c_o
(:func:`methods.activation.pinv.objective_scale`), ``X = J N``, the damped least-squares
inverse ``X^+ = V diag(s / (s^2 + p_bar(s))) U^T`` (:func:`methods.activation.pinv.
pinv_with_singular_values`; p_bar the bell of eqs. 21, 27), ``y += X^+ (xdot - J y)``,
``N -= X^+ X``. A one-row level takes the closed form of its SVD (``s = ||x||``,
``X^+ = x^T / (s^2 + p_bar(s))``), which is the same number up to rounding without a LAPACK
call; larger levels call LAPACK's SVD (gesdd, as numpy).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Status codes: 0 ok, -1 non-finite input, k > 0 non-finite intermediate at level k (1-based).


@njit(cache=True)
def _pbar_nb(s: float, eta: float, beta: float, shape: int) -> float:  # pragma: no cover
    """p_bar(s) (eqs. 21, 27): ``shape`` 0 raised cosine, 1 quadratic; 0 for s >= eta."""
    if s >= eta:
        return 0.0
    x = max(s / eta, 0.0)
    if shape == 0:
        return beta * 0.5 * (1.0 + math.cos(math.pi * x))
    return beta * (1.0 - x * x) ** 2


@njit(cache=True)
def _finite(x) -> bool:  # pragma: no cover
    for v in x.ravel():
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True)
def _scale(jac, r0, m, code, floor) -> float:  # pragma: no cover
    """c_o of rows ``r0 .. r0 + m`` (code 0 spectral, 1 Frobenius, 2 none)."""
    if code == 2:
        return 1.0
    n = jac.shape[1]
    if code == 1 or m == 1:
        acc = 0.0
        for i in range(r0, r0 + m):
            for c in range(n):
                acc += jac[i, c] * jac[i, c]
        return max(math.sqrt(acc), floor)
    gram = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for c in range(n):
                acc += jac[r0 + i, c] * jac[r0 + j, c]
            gram[i, j] = acc
            gram[j, i] = acc
    top = np.linalg.eigvalsh(gram)[m - 1]
    return max(math.sqrt(max(top, 0.0)), floor)


@njit(cache=True)
def _pinv_nb(x, eta, beta, shape):  # pragma: no cover
    """(n, m) damped least-squares inverse of the (m, n) ``x`` (module docstring)."""
    m, n = x.shape
    out = np.zeros((n, m))
    if m == 1:
        acc = 0.0
        for c in range(n):
            acc += x[0, c] * x[0, c]
        s = math.sqrt(acc)
        d = s * s + _pbar_nb(s, eta, beta, shape)
        if s > 0.0 and d > 0.0:
            g = 1.0 / d
            for c in range(n):
                out[c, 0] = x[0, c] * g
        return out
    u, sv, vt = np.linalg.svd(x, full_matrices=False)
    for k in range(sv.shape[0]):
        s = sv[k]
        d = s * s + _pbar_nb(s, eta, beta, shape)
        if not d > 0.0:
            continue
        g = s / d
        for c in range(n):
            vg = vt[k, c] * g
            for i in range(m):
                out[c, i] += vg * u[i, k]
    return out


@njit(cache=True)
def classical_kernel(levels, settings, y):  # pragma: no cover
    """The recursion of :mod:`methods.classical` on flattened levels; ``y`` (n,) is the output.

    Args:
        levels: ``(jacobian (R, n), value (R,), params (n_obj, 5), level_objectives (L,))``,
            the first four fields of :class:`methods.activation.arrays.FlatLevels`
            (params: kind code 0 equality / 1 lower / 2 upper, bound, band, gain, rows).
        settings: ``(interior_fraction, row_scaling code, scale_floor, eta, damping,
            singular_shape code)``.
        y: (n,) output.

    Returns:
        Status code (0 ok, -1 non-finite input, k > 0 non-finite intermediate at level k).
    """
    jac, value, params, level_objectives = levels
    frac, scale_code, floor, eta, beta, shape = settings
    n = jac.shape[1]
    if not (_finite(jac) and _finite(value)):
        return -1
    js = np.empty_like(jac)
    xd = np.empty(jac.shape[0])
    row = 0
    for k in range(params.shape[0]):  # rows and rates / c_o, toward the interior point
        kind = int(params[k, 0])
        bound = params[k, 1]
        band = params[k, 2]
        gain = params[k, 3]
        m = int(params[k, 4])
        target = bound
        if kind == 1:
            target = bound + frac * band
        elif kind == 2:
            target = bound - frac * band
        c = _scale(jac, row, m, scale_code, floor)
        for i in range(row, row + m):
            for col in range(n):
                js[i, col] = jac[i, col] / c
            xd[i] = -gain * (value[i] - target) / c
        row += m
    null = np.eye(n)
    for c in range(n):
        y[c] = 0.0
    obj = 0
    r0 = 0
    for lev in range(level_objectives.shape[0]):
        m = 0
        for k in range(obj, obj + level_objectives[lev]):
            m += int(params[k, 4])
        obj += level_objectives[lev]
        x = np.empty((m, n))  # X = J N
        e = np.empty(m)  # xdot - J y
        for i in range(m):
            acc_e = xd[r0 + i]
            for c in range(n):
                acc = 0.0
                for j in range(n):
                    acc += js[r0 + i, j] * null[j, c]
                x[i, c] = acc
                acc_e -= js[r0 + i, c] * y[c]
            e[i] = acc_e
        xp = _pinv_nb(x, eta, beta, shape)
        for r in range(n):
            acc = 0.0
            for i in range(m):
                acc += xp[r, i] * e[i]
            y[r] += acc
        for r in range(n):  # N -= X^+ X
            for c in range(n):
                acc = 0.0
                for i in range(m):
                    acc += xp[r, i] * x[i, c]
                null[r, c] -= acc
        if not (_finite(y) and _finite(null)):
            return lev + 1
        r0 += m
    return 0
