"""The regularized pseudo-inverse of the paper (eqs. 21, 27, 28) and the compiled recursions.

Multi-row generalisation of eq. (28)
------------------------------------
For one row, eq. (28) reads, with ``h = n^T H Q_{i-1}`` the level's (projected) row and
``alpha`` its activation,

    (alpha h)^# = alpha h^T / (alpha^2 h h^T + (1 - alpha) + p_bar(||h||)).

For a level of m rows ``H~ = J_i Q_{i-1}`` (m, n) with activations ``A = diag(alpha)`` we use
the row-space form

    (A H~)^# = (A H~)^T (A H~ H~^T A + (I - A) + U p_bar(S) U^T)^{-1},

where ``W H~ H~^T W = U S^2 U^T`` is an m x m eigen-decomposition with the row weights
``W = A / max(alpha)`` (no n x n SVD is needed: the singular values of ``W H~`` are the
square roots of its eigenvalues). The regularizer ``(I - A) + U p_bar(S) U^T`` is the
rowwise activation regularization ``(1 - alpha_k)`` of eq. (27), one per row, plus the
bell-shaped singular-value damping of eq. (21) on the singular values of the level's rows
weighted by how much each is in force. Properties:

* m = 1 (or one active row): W = 1 and this is eq. (28) exactly;
* A = I and every nonzero singular value of H~ at or above the threshold eta: the exact
  Moore-Penrose pseudo-inverse (zero singular directions contribute nothing, whatever p_bar
  is there);
* rows with alpha = 0 contribute exactly nothing, not even to the damping of the others
  (a joint's inactive lower-limit row does not damp its active upper-limit row, although
  the two rows are parallel); A = 0 gives 0 and Q_i = Q_{i-1} (eq. 23);
* the matrix in brackets is positive definite (``p_bar(0) > 0``), and the result is
  continuous in alpha and H~.

Bell-shaped damping p_bar (eqs. 21, 27)
---------------------------------------
``p_bar(s)`` is ``damping`` at s = 0, decreases to 0 at ``s = threshold`` with zero slope
(C^1) and is 0 beyond (finite support). Shapes: ``"cosine"``,
``damping (1 + cos(pi s / threshold)) / 2``, and ``"quadratic"``,
``damping (1 - (s / threshold)^2)^2``. Both are smooth functions of s^2, so the matrix
function ``U p_bar(S) U^T`` is smooth in ``H~``.

Objective scaling (an open choice of the paper)
-----------------------------------------------
p_bar and the activation term ``(1 - alpha)`` of eq. (27) are compared with ``alpha^2 h h^T``
(eq. 28), which carries the unit of the row squared: on the raw rows a manipulability
gradient (norm about 0.1) and an elbow-angle row (about 2.7 rad/m) would be regularized and
activated very differently by the same eta, damping and alpha. The paper leaves the units
open; we make the regularization scale-invariant. Before the recursion each objective's rows
J_o AND its reference rates are divided by its scale

    c_o = max(||J_o||, floor)

(:func:`objective_scales`), with ``||.||`` the spectral norm (``"spectral"``, default: the
largest singular value, which for a scalar row is its Euclidean norm ``||n^T H||``), the
Frobenius norm (``"frobenius"``) or no scaling (``"none"``, c_o = 1: the raw rows, eq. (28)
literally). ``floor`` (default :data:`DEFAULT_SCALE_FLOOR`, in the row's unit per unit of y)
keeps a zero or near-zero row from being blown up: such a row stays (near) zero and is
damped by p_bar as before. After scaling, every objective whose Jacobian norm is above the
floor has largest singular value exactly 1 (spectral), so eta and damping are relative
(dimensionless): a projected singular value s means "s times the objective's own best
sensitivity is left in the current arbitrariness space".

Without regularization the solution is unchanged by the scaling: a scalar row and its
reference divided by the same c > 0 define the same set ``{y : n^T H y = sigma_dot_ref}``,
so eq. (26) at alpha = 1 and the recursion of eq. (39) give the same rho_i and Q_i; a vector
objective multiplied by a uniform 1/c has the same least-squares minimizers
``argmin ||(s_ref - H y) / c||``. For 0 < alpha < 1 the term ``(1 - alpha)`` of eq. (28) now
acts on the unit-norm row, so the transition of eq. (28) between cases 1 and 2 follows alpha
alike for every objective (with the raw rows a row of norm 0.1 is only 8 % effective at
alpha = 0.9); ``row_scaling="none"`` keeps eq. (28) literally. When a level holds several
objectives that conflict with each other (rank-deficient level), the scaling also sets their
relative weight in the level's least squares to "per unit of each objective's own
sensitivity" instead of "per raw unit".

Compiled kernels
----------------
The numba kernels at the end of this module implement the whole recursion of eq. (39) (and
eqs. 48 and 53 of the DP coordinator) in one call on the arrays of
:func:`methods._activation.flatten_levels`. They are kept in this one file so that numba's
on-disk cache is invalidated whenever any of them changes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from methods._checks import check_choice, check_positive

Array = NDArray[np.float64]

SINGULAR_SHAPES: tuple[str, ...] = ("cosine", "quadratic")
"""Shapes of the bell-shaped singular-value damping p_bar."""

SHAPE_CODES: dict[str, int] = {"cosine": 0, "quadratic": 1}
ACTIVATION_CODES: dict[str, int] = {"cosine": 0, "smoothstep": 1, "binary": 2}
REFERENCE_CODES: dict[str, int] = {"activation_start": 0, "bound": 1}

ROW_SCALINGS: tuple[str, ...] = ("spectral", "frobenius", "none")
"""Objective scales c_o of the row scaling (module docstring): spectral norm, Frobenius norm
or none (c_o = 1)."""

ROW_SCALING_CODES: dict[str, int] = {"spectral": 0, "frobenius": 1, "none": 2}

DEFAULT_SCALE_FLOOR = 1e-3
"""Default floor of the objective scale c_o [row's unit per unit of y]. Below it a row is
treated as degenerate (not normalized up), so its damping by p_bar stays in force. It is well
below every non-degenerate row of the paper's objectives (the smallest, the manipulability
gradient, is about 0.05)."""

DEFAULT_THRESHOLD = 0.3
"""Default eta of p_bar on scaled rows [1, relative to each objective's own norm].

On a scaled scalar row of (projected) norm s the regularized inverse amplifies its reference
by ``g(s) = s / (s^2 + p_bar(s))``. For s >= eta, g = 1/s <= 1/eta; below eta the damping
takes over, g(0) = 0 and the largest slope is ``dg/ds = 1 / damping`` at s = 0; if
``sqrt(damping)`` is well inside the support, g peaks at about ``1 / (2 sqrt(damping))`` at
``s = sqrt(damping)``. With eta = 0.3 and damping = 0.04 (cosine bell): g never exceeds 4.0
(at s = 0.21; 1/eta = 3.3, 1/(2 sqrt(damping)) = 2.5), |dg/ds| <= 25. So no objective is
ever asked for more than 4 times its reference rate per unit of its own sensitivity, and
a 10 ms change of s by 0.01 changes the command by at most 25 % of the reference. A row
keeping 30 % or more of its own sensitivity after the higher priorities is not damped at
all. Closed loop (paper_sim, 60 s): the former absolute 0.05 / 0.01 gave joint-rate jumps of
up to 336 rad/s per tick and mu down to 0.017; relative 0.1 / 0.01 left simetti_dp with
vehicle commands of several m/s (a camera-centring row conflicting with the camera distance
and height rows, s = 0.09); relative 0.2 / 0.04 and 0.3 / 0.04 kept every claim of section 6
and 0.3 / 0.04 gave the smallest rates in the conflict scenario."""

DEFAULT_DAMPING = 0.04
"""Default p_bar(0) on scaled rows [1] (see :data:`DEFAULT_THRESHOLD`)."""

RAW_THRESHOLD = 0.05
"""Default eta with ``row_scaling="none"`` [row's unit] (the former default)."""

RAW_DAMPING = 0.01
"""Default p_bar(0) with ``row_scaling="none"`` [row's unit squared] (the former default)."""


class PinvParams(NamedTuple):
    """Validated parameters of the regularized pseudo-inverse (eqs. 21, 28) and of the
    objective scaling, shared by the methods that use it (see :func:`check_pinv_params`)."""

    row_scaling: str
    singular_threshold: float
    singular_damping: float
    singular_shape: str
    scale_floor: float


def check_pinv_params(
    row_scaling: str,
    singular_threshold: float | None,
    singular_damping: float | None,
    singular_shape: str,
    scale_floor: float,
) -> PinvParams:
    """Validate the pseudo-inverse parameters; a None threshold or damping takes the default
    of the row scaling (:data:`DEFAULT_THRESHOLD` / :data:`DEFAULT_DAMPING` on scaled rows,
    :data:`RAW_THRESHOLD` / :data:`RAW_DAMPING` with ``row_scaling="none"``).

    Raises:
        ValueError: a value out of range or a choice not among the valid ones (listed).
    """
    row_scaling = check_choice("row_scaling", row_scaling, ROW_SCALINGS)
    scaled = row_scaling != "none"
    if singular_threshold is None:
        singular_threshold = DEFAULT_THRESHOLD if scaled else RAW_THRESHOLD
    if singular_damping is None:
        singular_damping = DEFAULT_DAMPING if scaled else RAW_DAMPING
    return PinvParams(
        row_scaling,
        check_positive("singular_threshold", singular_threshold),
        check_positive("singular_damping", singular_damping),
        check_choice("singular_shape", singular_shape, SINGULAR_SHAPES),
        check_positive("scale_floor", scale_floor),
    )


def objective_scale(jacobian: Array, row_scaling: str = "spectral", floor: float = 1e-3) -> float:
    """Scale c_o of one objective's (m, n) rows (module docstring, "Objective scaling").

    Args:
        jacobian: (m, n) rows J_o (``n^T H`` for a scalar, H for a vector objective).
        row_scaling: one of :data:`ROW_SCALINGS`.
        floor: smallest scale returned for ``"spectral"`` and ``"frobenius"`` (> 0).

    Returns:
        ``max(||J_o||, floor)``, or 1 for ``"none"``.
    """
    if row_scaling == "none":
        return 1.0
    j = np.asarray(jacobian, dtype=float)
    if row_scaling == "frobenius" or j.shape[0] == 1:
        norm = math.sqrt(float(np.sum(j * j)))
    else:  # largest eigenvalue of the m x m Gram matrix, as in the compiled kernel
        norm = math.sqrt(max(float(np.linalg.eigvalsh(j @ j.T)[-1]), 0.0))
    return max(norm, floor)


def p_bar(s: Array, threshold: float, damping: float, shape: str = "cosine") -> Array:
    """Bell-shaped, finite-support damping of singular values (eqs. 21, 27).

    Args:
        s: (k,) singular values [1 on scaled rows, else the row's unit].
        threshold: eta, the support [same unit as s]: p_bar = 0 for s >= eta.
        damping: p_bar(0) [unit of s squared].
        shape: one of :data:`SINGULAR_SHAPES`.

    Returns:
        (k,) damping values, in [0, damping].
    """
    x = np.clip(np.asarray(s, dtype=float) / threshold, 0.0, 1.0)
    if shape == "cosine":
        return damping * 0.5 * (1.0 + np.cos(np.pi * x))
    return damping * (1.0 - x * x) ** 2


def regularized_pinv(
    h: Array, alpha: Array, threshold: float, damping: float, shape: str = "cosine"
) -> Array:
    """Regularized pseudo-inverse of ``diag(alpha) @ h`` (eq. 28, multi-row form above).

    Args:
        h: (m, n) unactivated rows of the level in the current arbitrariness space
            (``J_i Q_{i-1}``).
        alpha: (m,) activations in [0, 1].
        threshold: eta of p_bar.
        damping: p_bar(0).
        shape: p_bar shape.

    Returns:
        (n, m) the regularized pseudo-inverse ``(A h)^#``.
    """
    amax = float(alpha.max()) if alpha.size else 0.0
    if amax <= 0.0:
        return np.zeros((h.shape[1], h.shape[0]))
    hw = (alpha / amax)[:, None] * h  # W H~
    w, u = np.linalg.eigh(hw @ hw.T)
    s = np.sqrt(np.clip(w, 0.0, None))
    reg = (u * p_bar(s, threshold, damping, shape)) @ u.T + np.diag(1.0 - alpha)
    g = alpha[:, None] * h
    m = g @ g.T + reg
    return np.linalg.solve(m, g).T


def pinv_with_singular_values(
    x: Array, threshold: float, damping: float, shape: str = "cosine"
) -> tuple[Array, Array]:
    """Damped least-squares inverse ``V diag(s / (s^2 + p_bar(s))) U^T`` from an SVD.

    Used by the classical method (Nakamura-style singular-value damping with the same
    bell-shaped p_bar). Returns the (n, m) inverse and the singular values.
    """
    u, s, vt = np.linalg.svd(x, full_matrices=False)
    d = s * s + p_bar(s, threshold, damping, shape)
    inv = np.divide(s, d, out=np.zeros_like(s), where=d > 0.0)
    return (vt.T * inv) @ u.T, s


# ----------------------------------------------------------------------------- numba kernels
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
def scale_rows_nb(jac, sref, params, code, floor, out):  # pragma: no cover
    """Rows and reference rates divided by their objective's scale c_o, in place of ``out``
    and ``sref`` (see :func:`objective_scale`; ``code`` from :data:`ROW_SCALING_CODES`)."""
    n = jac.shape[1]
    row = 0
    for k in range(params.shape[0]):
        m = int(params[k, 4])
        c = 1.0
        if code != 2:
            if code == 1 or m == 1:
                acc = 0.0
                for i in range(row, row + m):
                    for j in range(n):
                        acc += jac[i, j] * jac[i, j]
                norm = math.sqrt(acc)
            else:
                gram = np.empty((m, m))
                for i in range(m):
                    for r in range(i + 1):
                        acc = 0.0
                        for j in range(n):
                            acc += jac[row + i, j] * jac[row + r, j]
                        gram[i, r] = acc
                        gram[r, i] = acc
                norm = math.sqrt(max(np.linalg.eigvalsh(gram)[m - 1], 0.0))
            c = max(norm, floor)
        inv = 1.0 / c
        for i in range(row, row + m):
            for j in range(n):
                out[i, j] = jac[i, j] * inv
            sref[i] *= inv
        row += m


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
    alpha = 0 contribute exactly nothing (see the module docstring) and are skipped. When
    every singular value of ``W H~`` is >= eta (a Cholesky test of ``W K W - eta^2 I``),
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
    kk = np.empty((na, na))  # H~ H~^T
    for i in range(na):
        for j in range(i + 1):
            acc = 0.0
            for c in range(k):
                acc += ht[i, c] * ht[j, c]
            kk[i, j] = acc
            kk[j, i] = acc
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
        z = np.empty(na)
        for c in range(k):
            for i in range(na):
                acc = aa[i] * ht[i, c]
                for r in range(i):
                    acc -= lo[i, r] * z[r]
                z[i] = acc / lo[i, i]
            for i in range(na - 1, -1, -1):
                acc = z[i]
                for r in range(i + 1, na):
                    acc -= lo[r, i] * z[r]
                z[i] = acc / lo[i, i]
            for i in range(na):
                xp[c, i] = z[i]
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
def simetti_kernel(
    jac,
    value,
    params,
    level_objectives,
    act_code,
    ref_code,
    shape,
    eta,
    beta,
    scale_code,
    scale_floor,
    y,
    alpha,
):  # pragma: no cover
    """The recursion of eqs. (38)-(39), (44) on flattened levels; y and alpha are outputs.

    Args:
        jac: (R, n) rows; value: (R,); params: (n_obj, 5); level_objectives: (L,) — see
            :class:`methods._activation.FlatLevels`.
        act_code, ref_code, shape: codes of the activation, reference point and p_bar shape.
        eta, beta: p_bar threshold and damping.
        scale_code, scale_floor: objective scaling (:data:`ROW_SCALING_CODES`) and its floor.
        y: (n,) output, the command rho_L (eq. 44).
        alpha: (R,) output, the activation of every row.

    Returns:
        Status code (0 ok, -1 non-finite input, k > 0 failure at level k).
    """
    n = jac.shape[1]
    if not (_all_finite(jac) and _all_finite(value)):
        return -1
    r_total = jac.shape[0]
    sref = np.empty(r_total)
    row_terms_nb(value, params, act_code, ref_code, alpha, sref)
    js = np.empty_like(jac)
    scale_rows_nb(jac, sref, params, scale_code, scale_floor, js)
    q = np.eye(n)
    for c in range(n):
        y[c] = 0.0
    obj = 0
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
def dp_kernel(
    jac_a,
    value_a,
    params_a,
    levels_a,
    jac_v,
    value_v,
    params_v,
    levels_v,
    n_arm,
    vehicle_tick,
    use_measured,
    v_measured,
    v_held,
    act_code,
    ref_code,
    shape,
    eta,
    beta,
    scale_code,
    scale_floor,
    qdot,
    v_out,
    alpha_a,
    alpha_v,
):  # pragma: no cover
    """The DP coordinator, eqs. (47)-(49), (52)-(55), on flattened arm and vehicle levels.

    Arm recursion (eq. 48) on the arm columns with v as a parameter gives
    ``qdot = rho_a + P v`` (eq. 49); on vehicle ticks the vehicle recursion (eq. 53) with
    ``F_i = G_i^v + G_i^a P`` gives ``v_bar = rho_v`` (eq. 54). The arm command uses
    ``v_measured`` when ``use_measured`` (section 4.3), else ``v_bar`` on vehicle ticks
    (eq. 55) and ``v_held`` on arm-only ticks (section 4.4). ``v_out`` is v_bar on vehicle
    ticks and ``v_held`` otherwise. Every objective's rows (all n columns) and reference rates
    are first divided by its scale c_o (``scale_code``, ``scale_floor``; module docstring):
    both recursions see the same scaled objectives.

    Returns:
        Status code (0 ok, -1 non-finite input, k arm level k, VEHICLE_FAIL + k vehicle).
    """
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
    scale_rows_nb(jac_a, sref_a, params_a, scale_code, scale_floor, ja_all)
    jac_a = ja_all
    q = np.eye(n_arm)
    rho = np.zeros(n_arm)
    p = np.zeros((n_arm, nv))
    obj = 0
    r0 = 0
    for lev in range(levels_a.shape[0]):
        m = _level_rows(params_a, levels_a, lev, obj)
        obj += levels_a[lev]
        ja = jac_a[r0 : r0 + m, :n_arm]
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
    scale_rows_nb(jac_v, sref_v, params_v, scale_code, scale_floor, jv_all)
    jac_v = jv_all
    if vehicle_tick:
        qv = np.eye(nv)
        rv = np.zeros(nv)
        obj = 0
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
