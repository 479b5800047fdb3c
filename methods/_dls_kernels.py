"""Compiled kernels of ``classical`` and ``gradient_projection``: each law in one call.

The numba twins of :meth:`methods.classical.Classical._solve_numpy` and of
:meth:`methods.gradient_projection.GradientProjection.build` with its ``solve`` (the readable
numpy references ``classical.numpy`` and ``gradient_projection.numpy``;
``tests/test_classical.py`` and ``tests/test_gradient_projection.py`` check that they agree to
1e-12), on the arrays of :func:`methods.activation.arrays.flatten_levels`. Both laws are
damped least squares with the seed's bell p_bar and share their helpers here: numba's on-disk
cache only notices changes to the file of the function it compiled, so the helpers live in
the file of the kernels that call them.

``classical`` (Siciliano and Slotine 1991; :mod:`methods.classical`), per level, highest
priority first: rows and reference rates divided by each objective's scale c_o
(:func:`methods.activation.pinv.objective_scale`), ``X = J N``, the damped least-squares
inverse ``X^+ = V diag(s / (s^2 + p_bar(s))) U^T`` (:func:`methods.activation.pinv.
pinv_with_singular_values`; p_bar the bell of eqs. 21, 27), ``y += X^+ (xdot - J y)``,
``N -= X^+ X``. A one-row level takes the closed form of its SVD (``s = ||x||``,
``X^+ = x^T / (s^2 + p_bar(s))``), which is the same number up to rounding without a LAPACK
call; larger levels call LAPACK's SVD (gesdd, as numpy).

``gradient_projection`` (Liegeois 1977; :mod:`methods.gradient_projection`, eqs. 1-3): the
task rows (equality objectives not flagged as vehicle motion) divided by their scale c_o and
stacked, ``J~ = J D``, ``J~^#`` from LAPACK's SVD with the same damping, ``y_task = D J~^#
xdot`` and ``P = D (I - J~^# J~) D`` (eq. 1); the gradient of the inequality cost (eq. 2) and
of the vehicle-motion cost at y_task; ``y = y_task + P z``, ``z = -(grad_H + grad_V)`` (eq. 3).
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


@njit(cache=True)
def _count_rows(params, vehicle, code):  # pragma: no cover
    """Rows of the task (``code`` 0) or of the vehicle-motion objectives (1)."""
    total = 0
    for k in range(params.shape[0]):
        if params[k, 0] == 0.0 and vehicle[k] == (code == 1):
            total += int(params[k, 4])
    return total


@njit(cache=True)
def gradient_projection_kernel(levels, vehicle, settings, n_arm, y, diag):  # pragma: no cover
    """Eqs. (1)-(3) on flattened levels; ``y`` (n,) and ``diag`` (3,) are outputs.

    Args:
        levels: ``(jacobian (R, n), value (R,), params (n_obj, 5), level_objectives (L,))``,
            the first four fields of :class:`methods.activation.arrays.FlatLevels`.
        vehicle: (n_obj,) bool, the equality objectives taken as the vehicle-motion cost.
        settings: ``(gradient_gain, vehicle_damping, vehicle_weight, row_scaling code,
            scale_floor, eta, damping, singular_shape code)``.
        n_arm: arm columns (the vehicle weight applies to the others).
        y: (n,) output, the command.
        diag: (3,) output: H (eq. 2), the number of objectives in their band, ||P z||.

    Returns:
        0 ok, -1 non-finite input, 1 non-finite result.
    """
    jac, value, params, _ = levels
    kappa, c_v, w_veh, scale_code, floor, eta, beta, shape = settings
    n = jac.shape[1]
    if not (_finite(jac) and _finite(value)):
        return -1
    mt = _count_rows(params, vehicle, 0)
    mv = _count_rows(params, vehicle, 1)
    jt = np.empty((mt, n))  # task rows J D (scaled), rates
    xt = np.empty(mt)
    jv = np.empty((mv, n))
    xv = np.empty(mv)
    d = np.ones(n)
    for c in range(n_arm, n):
        d[c] = 1.0 / math.sqrt(w_veh)
    grad = np.zeros(n)  # grad_H
    cost = 0.0
    in_band = 0
    row = 0
    it = 0
    iv = 0
    for k in range(params.shape[0]):
        kind = int(params[k, 0])
        bound = params[k, 1]
        band = params[k, 2]
        gain = params[k, 3]
        m = int(params[k, 4])
        if kind != 0:  # eq. (2): e_o = max(0, side (start - sigma))
            side = 1.0 if kind == 1 else -1.0
            start = bound + band if kind == 1 else bound - band
            e = max(0.0, side * (start - value[row]))
            if e > 0.0:
                acc = 0.0
                for c in range(n):
                    acc += jac[row, c] * jac[row, c]
                cs = max(math.sqrt(acc), floor)
                wo = kappa * gain / (cs * cs)
                for c in range(n):
                    grad[c] -= wo * e * side * jac[row, c]
                cost += 0.5 * wo * e * e
                in_band += 1
        elif vehicle[k]:
            for i in range(m):
                for c in range(n):
                    jv[iv, c] = jac[row + i, c]
                xv[iv] = -gain * (value[row + i] - bound)
                iv += 1
        else:
            cs = _scale(jac, row, m, scale_code, floor)
            for i in range(m):
                for c in range(n):
                    jt[it, c] = jac[row + i, c] / cs * d[c]
                xt[it] = -gain * (value[row + i] - bound) / cs
                it += 1
        row += m
    y_task = np.zeros(n)
    proj = np.zeros((n, n))  # P of eq. (1)
    for c in range(n):
        proj[c, c] = d[c] * d[c]
    if mt > 0:
        u, sv, vt = np.linalg.svd(jt, full_matrices=False)
        tmp = np.zeros(n)  # J~^# xdot
        for q in range(sv.shape[0]):
            s = sv[q]
            den = s * s + _pbar_nb(s, eta, beta, shape)
            if not den > 0.0:
                continue
            g = s / den
            ux = 0.0
            for i in range(mt):
                ux += u[i, q] * xt[i]
            for c in range(n):
                tmp[c] += vt[q, c] * g * ux
            # P -= D (V g S U^T ... ) : J~^# J~ = sum_q v_q (g s) v_q^T
            gs = g * s
            for r in range(n):
                vr = vt[q, r] * gs * d[r]
                for c in range(n):
                    proj[r, c] -= vr * vt[q, c] * d[c]
        for c in range(n):
            y_task[c] = d[c] * tmp[c]
    if mv > 0 and c_v > 0.0:  # grad_V = c_v J_v^T (J_v y_task - ref_v)
        for i in range(mv):
            acc = -xv[i]
            for c in range(n):
                acc += jv[i, c] * y_task[c]
            for c in range(n):
                grad[c] += c_v * jv[i, c] * acc
    sec2 = 0.0
    for r in range(n):  # y = y_task + P z, z = -(grad_H + grad_V)
        acc = 0.0
        for c in range(n):
            acc -= proj[r, c] * grad[c]
        y[r] = y_task[r] + acc
        sec2 += acc * acc
    diag[0] = cost
    diag[1] = in_band
    diag[2] = math.sqrt(sec2)
    if not (_finite(y) and math.isfinite(diag[2])):
        return 1
    return 0
