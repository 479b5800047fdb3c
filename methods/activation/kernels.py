"""Compiled kernels of the paper's recursions (eqs. 16, 19, 21, 28, 38-39, 44, 47-55).

The numba twins of :mod:`methods.activation.functions` (activations, reference rates),
:mod:`methods.activation.pinv` (scaling, regularized pseudo-inverse) and
:mod:`methods.activation.recursion` (the recursions), each recursion in one call on the
arrays of :func:`methods.activation.arrays.flatten_levels`; the tests check that they agree
with the numpy reference to 1e-12. They are kept in this one file because numba's on-disk
cache only notices changes to the file of the function it compiled.

In the multi-row step, when every singular value of ``W H~`` is at least eta (a Cholesky
test of ``W K W - eta^2 I``), p_bar = 0 and no eigen-decomposition is needed.

Arrays are copied by loops, never by slice assignment (``a[i:j] = b``): numba compiles, in
every process, the f-string error message of a slice assignment's shape check (about 7 s of
compile here; docs/decisions.md, "Cold compile time of the kernels").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Status codes returned by the kernels: 0 ok, -1 non-finite input, k > 0 failure at level k
# (1-based) of the (arm) recursion, VEHICLE_FAIL + k at level k of the vehicle recursion.
VEHICLE_FAIL = 100000


@njit(cache=True)
def _pbar_nb(s: float, eta: float, beta: float, shape: int) -> float:  # pragma: no cover
    if s >= eta:
        return 0.0
    x = s / eta
    if shape == 0:
        return beta * 0.5 * (1.0 + math.cos(math.pi * x))
    return beta * (1.0 - x * x) ** 2


@njit(cache=True)
def _activation_nb(t: float, code: int) -> float:  # pragma: no cover
    if code == 2:
        return 1.0 if t < 1.0 else 0.0
    if t <= 0.0:
        return 1.0
    if t >= 1.0:
        return 0.0
    if code == 0:
        return 0.5 * (1.0 + math.cos(math.pi * t))
    return 1.0 - t * t * (3.0 - 2.0 * t)


@njit(cache=True)
def row_terms_nb(value, params, act_code, ref_code, alpha, sref):  # pragma: no cover
    """Activations (eq. 19) and reference rates (eq. 16) of every row, in place."""
    row = 0
    for k in range(params.shape[0]):
        kind = int(params[k, 0])
        bound = params[k, 1]
        band = params[k, 2]
        gain = params[k, 3]
        m = int(params[k, 4])
        if kind == 0:
            for j in range(m):
                alpha[row + j] = 1.0
                sref[row + j] = -gain * (value[row + j] - bound)
        else:
            sigma = value[row]
            off = band if ref_code == 0 else 0.0
            if kind == 1:
                t = (sigma - bound) / band
                sref[row] = gain * max(0.0, bound + off - sigma)
            else:
                t = (bound - sigma) / band
                sref[row] = -gain * max(0.0, sigma - (bound - off))
            alpha[row] = _activation_nb(t, act_code)
        row += m


@njit(cache=True)
def _all_finite(x) -> bool:  # pragma: no cover
    for v in x.ravel():
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True)
def scale_rows_nb(jac, sref, params, code, floor, out, ncols, scales):  # pragma: no cover
    """Rows and reference rates divided by their objective's scale c_o, in place of ``out``
    and ``sref`` (:func:`methods.activation.pinv.objective_scale`; ``code`` from
    :data:`methods.activation.arrays.ROW_SCALING_CODES`); c_o from the first ``ncols``
    columns (all n, or the arm columns of the DP arm recursion), written to ``scales``."""
    n = jac.shape[1]
    row = 0
    for k in range(params.shape[0]):
        m = int(params[k, 4])
        c = 1.0
        if code != 2:
            if code == 1 or m == 1:
                acc = 0.0
                for i in range(row, row + m):
                    for j in range(ncols):
                        acc += jac[i, j] * jac[i, j]
                norm = math.sqrt(acc)
            else:
                gram = np.empty((m, m))
                for i in range(m):
                    for r in range(i + 1):
                        acc = 0.0
                        for j in range(ncols):
                            acc += jac[row + i, j] * jac[row + r, j]
                        gram[i, r] = acc
                        gram[r, i] = acc
                w = _sym_eig_nb(gram)[0]  # no LAPACK call: its overhead exceeds the work
                norm = math.sqrt(max(w.max(), 0.0))
            c = max(norm, floor)
        scales[k] = c
        inv = 1.0 / c
        for i in range(row, row + m):
            for j in range(n):
                out[i, j] = jac[i, j] * inv
            sref[i] *= inv
        row += m


@njit(cache=True)
def _sym_eig_nb(a):  # pragma: no cover
    """Eigenvalues and eigenvectors (columns) of a small symmetric matrix by cyclic Jacobi
    rotations: a few microseconds below LAPACK's call overhead for m <= 6, to round-off."""
    m = a.shape[0]
    b = a.copy()
    v = np.eye(m)
    scale = 0.0
    for i in range(m):
        for j in range(m):
            scale += b[i, j] * b[i, j]
    for _ in range(60):
        off = 0.0
        for i in range(m):
            for j in range(i + 1, m):
                off += b[i, j] * b[i, j]
        if off <= 1e-32 * scale or off == 0.0:
            break
        for p in range(m):
            for q in range(p + 1, m):
                if b[p, q] == 0.0:
                    continue
                theta = (b[q, q] - b[p, p]) / (2.0 * b[p, q])
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                sn = t * c
                for k in range(m):  # columns p, q
                    bkp = b[k, p]
                    bkq = b[k, q]
                    b[k, p] = c * bkp - sn * bkq
                    b[k, q] = sn * bkp + c * bkq
                for k in range(m):  # rows p, q
                    bpk = b[p, k]
                    bqk = b[q, k]
                    b[p, k] = c * bpk - sn * bqk
                    b[q, k] = sn * bpk + c * bqk
                for k in range(m):
                    vkp = v[k, p]
                    vkq = v[k, q]
                    v[k, p] = c * vkp - sn * vkq
                    v[k, q] = sn * vkp + c * vkq
    w = np.empty(m)
    for i in range(m):
        w[i] = b[i, i]
    return w, v


@njit(cache=True)
def _matmul_nb(a, b):  # pragma: no cover
    """``a @ b`` of small (m, k) and (k, p) arrays, without a BLAS call."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            x = a[i, j]
            if x != 0.0:
                for c in range(b.shape[1]):
                    out[i, c] += x * b[j, c]
    return out


@njit(cache=True)
def _gram_nb(rows):  # pragma: no cover
    """``rows rows^T`` of a small (m, k) array."""
    m = rows.shape[0]
    out = np.empty((m, m))
    for i in range(m):
        for r in range(i + 1):
            acc = 0.0
            for c in range(rows.shape[1]):
                acc += rows[i, c] * rows[r, c]
            out[i, r] = acc
            out[r, i] = acc
    return out


@njit(cache=True)
def equality_directions_nb(
    jac, sref, params, level_objectives, ncols, ratio, floor, scales, out, sout
):  # pragma: no cover
    """Direction-wise scale of the equality levels' rows, in place of ``out`` and ``sout``
    (``equality_scaling="directions"`` of
    :func:`methods.activation.functions.compute_level_terms`): each equality objective's raw
    rows ``jac`` and rates ``sref`` multiplied by ``M = U diag(1 / d) U^T`` from its first
    ``ncols`` columns in the smooth null space N of the equality levels above it, with
    ``d >= ratio * scales[k]`` (its scale c_o) and ``d >= floor``."""
    n_lev = level_objectives.shape[0]
    equality = np.ones(n_lev, dtype=np.bool_)
    obj = np.int64(0)
    for lev in range(n_lev):
        for k in range(obj, obj + level_objectives[lev]):
            equality[lev] = equality[lev] and params[k, 0] == 0.0
        obj += level_objectives[lev]
    null = np.eye(ncols)
    first = True
    obj = np.int64(0)
    r0 = 0
    for lev in range(n_lev):
        m_lev = _level_rows(params, level_objectives, lev, obj)
        if equality[lev]:
            rows = np.ascontiguousarray(jac[r0 : r0 + m_lev, :ncols])
            proj = rows if first else _matmul_nb(rows, null)
            g = r0
            for k in range(obj, obj + level_objectives[lev]):
                m = int(params[k, 4])
                w, u = _sym_eig_nb(_gram_nb(proj[g - r0 : g - r0 + m]))
                scale = np.zeros((m, m))
                for c in range(m):
                    d = max(math.sqrt(max(w[c], 0.0)), ratio * scales[k], floor)
                    for i in range(m):
                        for j in range(m):
                            scale[i, j] += u[i, c] * u[j, c] / d
                sg = _matmul_nb(scale, sref[g : g + m].reshape((m, 1)))
                og = _matmul_nb(scale, jac[g : g + m])
                for i in range(m):  # loops, not slice assignment (module docstring)
                    sout[g + i] = sg[i, 0]
                    for c in range(og.shape[1]):
                        out[g + i, c] = og[i, c]
                g += m
            if equality[lev + 1 :].any():  # N -= P^T (P P^T + floor^2 I)^{-1} P, P = J N
                gram = _gram_nb(proj)
                for i in range(m_lev):
                    gram[i, i] += floor * floor
                lo = np.empty((m_lev, m_lev))
                _chol_nb(gram, lo)  # positive definite: floor^2 > 0 on the diagonal
                null -= _matmul_nb(proj.T, _chol_solve_nb(lo, proj))
                first = False
        obj += level_objectives[lev]
        r0 += m_lev


@njit(cache=True)
def _chol_solve_nb(lo, rhs):  # pragma: no cover
    """``(L L^T)^{-1} rhs`` for the lower Cholesky factor ``lo`` (m, m) and rhs (m, k)."""
    m, k = rhs.shape
    out = np.empty((m, k))
    z = np.empty(m)
    for c in range(k):
        for i in range(m):
            acc = rhs[i, c]
            for r in range(i):
                acc -= lo[i, r] * z[r]
            z[i] = acc / lo[i, i]
        for i in range(m - 1, -1, -1):
            acc = z[i]
            for r in range(i + 1, m):
                acc -= lo[r, i] * z[r]
            z[i] = acc / lo[i, i]
        for i in range(m):
            out[i, c] = z[i]
    return out


@njit(cache=True)
def _chol_nb(a, out) -> bool:  # pragma: no cover
    """Lower Cholesky factor of the symmetric (m, m) ``a`` into ``out``; False if not PD."""
    m = a.shape[0]
    for j in range(m):
        d = a[j, j]
        for r in range(j):
            d -= out[j, r] * out[j, r]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        out[j, j] = d
        for i in range(j + 1, m):
            acc = a[i, j]
            for r in range(j):
                acc -= out[i, r] * out[j, r]
            out[i, j] = acc / d
        for i in range(j):
            out[i, j] = 0.0
    return True


@njit(cache=True)
def _step_nb(jl, a, s, q, rho, eta, beta, shape, w):  # pragma: no cover
    """One level of eq. (39) in place: rho += Q G^#(zeta - G rho); Q -= Q G^# G Q.

    ``jl`` (m, k) rows in the solving space, ``a`` (m,) activations, ``s`` (m,) reference
    rates, ``q`` (k, k), ``rho`` (k,), ``w`` (k, m) output ``Q_{i-1} (A H~)^#``. Rows with
    alpha = 0 contribute exactly nothing (:mod:`methods.activation.pinv`) and are skipped.
    When every singular value of ``W H~`` is >= eta (a Cholesky test of ``W K W - eta^2 I``),
    p_bar = 0 and no eigen-decomposition is needed. Returns False on a non-finite
    intermediate.
    """
    m = jl.shape[0]
    k = q.shape[0]
    for r in range(k):
        for i in range(m):
            w[r, i] = 0.0
    act = np.empty(m, dtype=np.int64)
    na = 0
    amax = 0.0
    for i in range(m):
        if a[i] > 0.0:
            act[na] = i
            na += 1
            amax = max(amax, a[i])
    if na == 0:  # A = 0: (A H~)^# = 0, Q_i = Q_{i-1}, rho_i = rho_{i-1} (eq. 23)
        return True
    ht = np.empty((na, k))  # H~ = J Q_{i-1} on the active rows
    for ii in range(na):
        i = act[ii]
        for c in range(k):
            acc = 0.0
            for j in range(k):
                acc += jl[i, j] * q[j, c]
            ht[ii, c] = acc
    kk = _gram_nb(ht)  # H~ H~^T
    if not _all_finite(kk):
        return False
    aa = np.empty(na)
    for ii in range(na):
        aa[ii] = a[act[ii]]
    xp = np.empty((k, na))  # (A H~)^#
    if na == 1:  # eq. (28) as written
        a0 = aa[0]
        sv = math.sqrt(max(kk[0, 0], 0.0))
        den = a0 * a0 * kk[0, 0] + (1.0 - a0) + _pbar_nb(sv, eta, beta, shape)
        if not den > 0.0:
            return False
        for c in range(k):
            xp[c, 0] = a0 * ht[0, c] / den
    else:
        mm = np.empty((na, na))
        kw = np.empty((na, na))  # W K W - eta^2 I, W = A / max(A)
        for i in range(na):
            for j in range(na):
                kw[i, j] = kk[i, j] * aa[i] * aa[j] / (amax * amax)
                mm[i, j] = aa[i] * aa[j] * kk[i, j]
            kw[i, i] -= eta * eta
            mm[i, i] += 1.0 - aa[i]
        lo = np.empty((na, na))
        if not _chol_nb(kw, lo):  # some singular value < eta: add U p_bar(S) U^T
            for i in range(na):
                kw[i, i] += eta * eta
            if na <= 6:  # Jacobi below LAPACK's call overhead for small levels
                ev, u = _sym_eig_nb(kw)
            else:
                ev, u = np.linalg.eigh(kw)
            for r in range(na):
                pb = _pbar_nb(math.sqrt(max(ev[r], 0.0)), eta, beta, shape)
                if pb > 0.0:
                    for i in range(na):
                        for j in range(na):
                            mm[i, j] += u[i, r] * pb * u[j, r]
        if not _chol_nb(mm, lo):
            return False
        # xp^T = M^{-1} A H~ by forward and back substitution, column by column
        ah = np.empty((na, k))
        for i in range(na):
            for c in range(k):
                ah[i, c] = aa[i] * ht[i, c]
        sol = _chol_solve_nb(lo, ah)
        for i in range(na):
            for c in range(k):
                xp[c, i] = sol[i, c]
    # W = Q_{i-1} (A H~)^#
    for r in range(k):
        for ii in range(na):
            acc = 0.0
            for c in range(k):
                acc += q[r, c] * xp[c, ii]
            w[r, act[ii]] = acc
    if not _all_finite(w):
        return False
    # e = zeta - G rho = A (sigma_dot_ref - J rho), active rows
    e = np.empty(na)
    for ii in range(na):
        i = act[ii]
        acc = s[i]
        for c in range(k):
            acc -= jl[i, c] * rho[c]
        e[ii] = aa[ii] * acc
    for r in range(k):
        acc = 0.0
        for ii in range(na):
            acc += w[r, act[ii]] * e[ii]
        rho[r] += acc
    # Q_i = Q_{i-1} - W A H~
    for r in range(k):
        for c in range(k):
            acc = 0.0
            for ii in range(na):
                acc += w[r, act[ii]] * aa[ii] * ht[ii, c]
            q[r, c] -= acc
    return True


@njit(cache=True)
def _level_rows(params, level_objectives, lev, obj0):  # pragma: no cover
    m = 0
    for k in range(obj0, obj0 + level_objectives[lev]):
        m += int(params[k, 4])
    return m


@njit(cache=True)
def simetti_kernel(levels, settings, y, alpha):  # pragma: no cover
    """The recursion of eqs. (38)-(39), (44) on flattened levels; y and alpha are outputs.

    Args:
        levels: ``(jacobian (R, n), value (R,), params (n_obj, 5), level_objectives (L,))``,
            the first four fields of :class:`methods.activation.arrays.FlatLevels`.
        settings: :data:`methods.activation.arrays.KernelSettings`.
        y: (n,) output, the command rho_L (eq. 44).
        alpha: (R,) output, the activation of every row.

    Returns:
        Status code (0 ok, -1 non-finite input, k > 0 failure at level k).
    """
    jac, value, params, level_objectives = levels
    act_code, ref_code, shape, eta, beta, scale_code, scale_floor, eq_code = settings
    n = jac.shape[1]
    if not (_all_finite(jac) and _all_finite(value)):
        return -1
    r_total = jac.shape[0]
    sref = np.empty(r_total)
    row_terms_nb(value, params, act_code, ref_code, alpha, sref)
    raw_sref = sref.copy()
    js = np.empty_like(jac)
    scales = np.ones(params.shape[0])
    scale_rows_nb(jac, sref, params, scale_code, scale_floor, js, n, scales)
    if eq_code == 1 and scale_code != 2:
        equality_directions_nb(
            jac, raw_sref, params, level_objectives, n, eta, scale_floor, scales, js, sref
        )
    q = np.eye(n)
    for c in range(n):
        y[c] = 0.0
    obj = np.int64(0)
    r0 = 0
    for lev in range(level_objectives.shape[0]):
        m = _level_rows(params, level_objectives, lev, obj)
        obj += level_objectives[lev]
        w = np.empty((n, m))
        ok = _step_nb(
            js[r0 : r0 + m], alpha[r0 : r0 + m], sref[r0 : r0 + m], q, y, eta, beta, shape, w
        )
        if not ok:
            return lev + 1
        r0 += m
    if not _all_finite(y):
        return level_objectives.shape[0]
    return 0


@njit(cache=True)
def dp_kernel(arm, vehicle, state, settings, out):  # pragma: no cover
    """The DP coordinator, eqs. (47)-(49), (52)-(55), on flattened arm and vehicle levels.

    Arm recursion (eq. 48) on the arm columns with v as a parameter gives
    ``qdot = rho_a + P v`` (eq. 49); on vehicle ticks the vehicle recursion (eq. 53) with
    ``F_i = G_i^v + G_i^a P`` gives ``v_bar = rho_v`` (eq. 54). The arm command uses
    ``v_measured`` when ``use_measured`` (section 4.3), else ``v_bar`` on vehicle ticks
    (eq. 55) and ``v_held`` on arm-only ticks (section 4.4). ``v_out`` is v_bar on vehicle
    ticks and ``v_held`` otherwise. Every objective's rows and reference rates are first
    divided by its scale c_o (:mod:`methods.activation.pinv`), taken in the arm recursion
    from the arm columns when ``arm_scale`` (else from the full row), with the equality
    levels scaled by direction when the settings say so (:func:`equality_directions_nb`);
    the vehicle recursion uses each objective's full-row norm.

    Args:
        arm: the arm list's levels, as ``levels`` of :func:`simetti_kernel`.
        vehicle: the vehicle list's levels, likewise.
        state: ``(n_arm, vehicle_tick, use_measured, v_measured (nv,), v_held (nv,),
            arm_scale)``.
        settings: :data:`methods.activation.arrays.KernelSettings`.
        out: outputs ``(qdot (n_arm,), v_out (nv,), alpha_a (R_a,), alpha_v (R_v,))``.

    Returns:
        Status code (0 ok, -1 non-finite input, k arm level k, VEHICLE_FAIL + k vehicle).
    """
    jac_a, value_a, params_a, levels_a = arm
    jac_v, value_v, params_v, levels_v = vehicle
    n_arm, vehicle_tick, use_measured, v_measured, v_held, arm_scale = state
    act_code, ref_code, shape, eta, beta, scale_code, scale_floor, eq_code = settings
    qdot, v_out, alpha_a, alpha_v = out
    n = jac_a.shape[1]
    nv = n - n_arm
    if not (
        _all_finite(jac_a)
        and _all_finite(value_a)
        and _all_finite(jac_v)
        and _all_finite(value_v)
        and _all_finite(v_measured)
        and _all_finite(v_held)
    ):
        return -1
    # ---- arm recursion, eqs. (47)-(48)
    sref_a = np.empty(jac_a.shape[0])
    row_terms_nb(value_a, params_a, act_code, ref_code, alpha_a, sref_a)
    ja_all = np.empty_like(jac_a)  # rows and rates divided by their objective scales
    raw_sref = sref_a.copy()
    ncols = n_arm if arm_scale else n
    scales = np.ones(params_a.shape[0])
    scale_rows_nb(jac_a, sref_a, params_a, scale_code, scale_floor, ja_all, ncols, scales)
    if eq_code == 1 and scale_code != 2:
        equality_directions_nb(
            jac_a, raw_sref, params_a, levels_a, ncols, eta, scale_floor, scales, ja_all, sref_a
        )
    jac_a = ja_all
    q = np.eye(n_arm)
    rho = np.zeros(n_arm)
    p = np.zeros((n_arm, nv))
    obj = np.int64(0)
    r0 = 0
    for lev in range(levels_a.shape[0]):
        m = _level_rows(params_a, levels_a, lev, obj)
        obj += levels_a[lev]
        ja = np.ascontiguousarray(jac_a[r0 : r0 + m, :n_arm])
        jv = jac_a[r0 : r0 + m, n_arm:]
        al = alpha_a[r0 : r0 + m]
        w = np.empty((n_arm, m))
        if not _step_nb(ja, al, sref_a[r0 : r0 + m], q, rho, eta, beta, shape, w):
            return lev + 1
        # P_i = T_i P_{i-1} - Q_{i-1} G^# G^v = P - W A (J^a P + J^v)
        tmp = np.empty((m, nv))
        for i in range(m):
            for c in range(nv):
                acc = jv[i, c]
                for j in range(n_arm):
                    acc += ja[i, j] * p[j, c]
                tmp[i, c] = al[i] * acc
        for r in range(n_arm):
            for c in range(nv):
                acc = 0.0
                for i in range(m):
                    acc += w[r, i] * tmp[i, c]
                p[r, c] -= acc
        r0 += m
    # ---- vehicle recursion, eqs. (52)-(54)
    sref_v = np.empty(jac_v.shape[0])
    row_terms_nb(value_v, params_v, act_code, ref_code, alpha_v, sref_v)
    jv_all = np.empty_like(jac_v)
    scales_v = np.ones(params_v.shape[0])
    scale_rows_nb(jac_v, sref_v, params_v, scale_code, scale_floor, jv_all, n, scales_v)
    jac_v = jv_all
    if vehicle_tick:
        qv = np.eye(nv)
        rv = np.zeros(nv)
        obj = np.int64(0)
        r0 = 0
        for lev in range(levels_v.shape[0]):
            m = _level_rows(params_v, levels_v, lev, obj)
            obj += levels_v[lev]
            f = np.empty((m, nv))  # F_i = J^v + J^a P (unactivated)
            s2 = np.empty(m)  # sigma_dot_ref - J^a rho_a
            for i in range(m):
                ri = r0 + i
                acc2 = sref_v[ri]
                for j in range(n_arm):
                    acc2 -= jac_v[ri, j] * rho[j]
                s2[i] = acc2
                for c in range(nv):
                    acc = jac_v[ri, n_arm + c]
                    for j in range(n_arm):
                        acc += jac_v[ri, j] * p[j, c]
                    f[i, c] = acc
            w = np.empty((nv, m))
            if not _step_nb(f, alpha_v[r0 : r0 + m], s2, qv, rv, eta, beta, shape, w):
                return VEHICLE_FAIL + lev + 1
            r0 += m
        for c in range(nv):
            v_out[c] = rv[c]
    else:
        for c in range(nv):
            v_out[c] = v_held[c]
    # ---- forward substitution, eqs. (49), (55) / section 4.3
    for r in range(n_arm):
        acc = rho[r]
        for c in range(nv):
            vc = v_measured[c] if use_measured else v_out[c]
            acc += p[r, c] * vc
        qdot[r] = acc
    if not (_all_finite(qdot) and _all_finite(v_out)):
        return VEHICLE_FAIL
    return 0
