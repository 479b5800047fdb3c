"""Compiled kernel of ``gradient_projection``: eqs. (1)-(3) of :mod:`methods.gradient_projection`
in one call.

The numba twin of :meth:`methods.gradient_projection.GradientProjection.build` and its
``solve`` (the readable numpy reference, ``gradient_projection.numpy``;
``tests/test_gradient_projection.py`` checks that they agree to 1e-12), on the arrays of
:func:`methods.activation.arrays.flatten_levels`. Every helper lives in this file: numba's
on-disk cache only notices changes to the file of the function it compiled.

Per tick (Liegeois 1977, with the module's eqs.): the task rows (equality objectives not
flagged as vehicle motion) divided by their scale c_o and stacked, ``J~ = J D``, the damped
least-squares inverse ``J~^# = V diag(s / (s^2 + p_bar(s))) U^T`` from LAPACK's SVD (gesdd, as
numpy), ``y_task = D J~^# xdot`` and ``P = D (I - J~^# J~) D`` (eq. 1); the gradient of the
inequality cost (eq. 2) and of the vehicle-motion cost at y_task; ``y = y_task + P z``,
``z = -(grad_H + grad_V)`` (eq. 3).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _pbar_nb(s: float, eta: float, beta: float, shape: int) -> float:  # pragma: no cover
    """p_bar(s) (eqs. 21, 27 of the seed paper): 0 raised cosine, 1 quadratic; 0 for s >= eta."""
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
