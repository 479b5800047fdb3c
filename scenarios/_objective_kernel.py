"""Compiled evaluation of every objective of section 3.2 (eqs. 1-11) in one call.

:func:`objectives_kernel` writes the values and Jacobians of all objectives into two
preallocated arrays; :class:`scenarios.objectives.ObjectiveComputer` then hands out views of
them as :class:`~bench.contract.Objective`\\ s. The formulas are exactly those of the readable
Python path (``ObjectiveComputer(..., backend="python")``, documented objective by objective
in :mod:`scenarios.objectives`); ``tests/test_objectives.py`` checks that the two agree to
rounding and that both match finite differences. It exists for speed only: a Python-level
assembly of the 23 objectives costs about 50 us per tick, this kernel about 3 us. Compiled
with numba's ``error_model="numpy"``: a division by zero (only reachable from non-finite
input) gives inf/NaN, which ``Stack.check`` reports, as on the Python path.

Layout (row indices; ``n = 7 + n_vehicle``):

- ``vals`` (23 + n_vehicle,): ``[0:7]`` joint angles q (eq. 1, shared by the lower and
  upper limit of each joint); ``[7:17]`` the scalar objectives in the order of
  :data:`SCALAR_ROWS`; ``[17:20]`` the end-effector position error r and ``[20:23]`` the
  attitude error theta (eqs. 11, 43); ``[23:]`` the vehicle-motion value (zeros, eq. 45).
- ``jac`` (23 + n_vehicle, n): ``[0:10]`` the Jacobian rows of the scalar objectives,
  ``[10:13]`` of r, ``[13:16]`` of theta, ``[16:23]`` the joint-limit rows (unit rows of
  the arm columns, eq. 1) and ``[23:]`` the vehicle-motion rows ``[0 | I]`` (eq. 45).

Every value and Jacobian of a tick thus lives in one array, which lets ``Stack.check``
test the finiteness of all of them at once.

Constants (``consts``, float64 (23,)): ``eps``, the manipulability regularization ``delta``,
camera position c (3), camera optical axis k_c (3), arm base position (3), grasp offset in
the object frame (3), grasp rotation in the object frame (9, row-major).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from scenarios.robot import _manipulability_kernel

Array = NDArray[np.float64]

SCALAR_ROWS: tuple[str, ...] = (
    "horizontal_attitude",
    "camera_distance",
    "camera_height_lower",
    "camera_height_upper",
    "camera_centring",
    "manipulability",
    "elbow_angle",
    "occlusion_l",
    "occlusion_tau",
    "occlusion_eta",
)
"""Row order of the scalar objectives (re-exported as ``objectives.SCALAR_OBJECTIVES``)."""

N_VALUES = 23
"""Length of ``vals`` without the vehicle-motion part."""
N_JAC_ROWS = 23
"""Rows of ``jac`` without the vehicle-motion part."""
VAL_SCALAR = 7
VAL_VEHICLE_MOTION = 23
JAC_JOINTS = 16
JAC_VEHICLE_MOTION = 23
VAL_EE_POSITION = 17
VAL_EE_ATTITUDE = 20
JAC_EE_POSITION = 10
JAC_EE_ATTITUDE = 13
N_CONSTS = 23

_HA, _CD, _CHL, _CHU, _CC, _MU, _EA, _OL, _OT, _OE = range(10)

JLOG_SERIES_ANGLE = 1e-4
"""Below this rotation angle [rad], :func:`jlog3` uses the Taylor series of its
coefficients (error below 1e-17), above it the closed form."""


@numba.njit(cache=True, nogil=True, error_model="numpy")
def log3(e: Array, out: Array) -> float:  # pragma: no cover - compiled
    """Rotation vector ``theta`` of a rotation matrix (written into ``out``); returns |theta|.

    Through the unit quaternion (Shepperd's method, scalar part made >= 0), so it is
    accurate over the whole range including angles near 0 and pi; at exactly pi the axis
    sign is arbitrary, as for any logarithm. Same result as ``pinocchio.log3`` to rounding
    away from pi.
    """
    tr = e[0, 0] + e[1, 1] + e[2, 2]
    if tr >= e[0, 0] and tr >= e[1, 1] and tr >= e[2, 2]:
        w = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        f = 0.25 / w
        x = (e[2, 1] - e[1, 2]) * f
        y = (e[0, 2] - e[2, 0]) * f
        z = (e[1, 0] - e[0, 1]) * f
    elif e[0, 0] >= e[1, 1] and e[0, 0] >= e[2, 2]:
        x = 0.5 * math.sqrt(max(1.0 + e[0, 0] - e[1, 1] - e[2, 2], 0.0))
        f = 0.25 / x
        w = (e[2, 1] - e[1, 2]) * f
        y = (e[0, 1] + e[1, 0]) * f
        z = (e[0, 2] + e[2, 0]) * f
    elif e[1, 1] >= e[2, 2]:
        y = 0.5 * math.sqrt(max(1.0 - e[0, 0] + e[1, 1] - e[2, 2], 0.0))
        f = 0.25 / y
        w = (e[0, 2] - e[2, 0]) * f
        x = (e[0, 1] + e[1, 0]) * f
        z = (e[1, 2] + e[2, 1]) * f
    else:
        z = 0.5 * math.sqrt(max(1.0 - e[0, 0] - e[1, 1] + e[2, 2], 0.0))
        f = 0.25 / z
        w = (e[1, 0] - e[0, 1]) * f
        x = (e[0, 2] + e[2, 0]) * f
        y = (e[1, 2] + e[2, 1]) * f
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    vn = math.sqrt(x * x + y * y + z * z)
    if vn < 1e-12:
        s = 2.0 / w  # angle / |v| -> 2 / w, error O(|v|^2)
        ang = vn * s
    else:
        ang = 2.0 * math.atan2(vn, w)
        s = ang / vn
    out[0] = x * s
    out[1] = y * s
    out[2] = z * s
    return ang


@numba.njit(cache=True, nogil=True, error_model="numpy")
def jlog3(t: Array, ang: float, out: Array) -> None:  # pragma: no cover - compiled
    """Inverse right Jacobian of SO(3) at the rotation vector ``t`` (|t| = ``ang``), into
    ``out`` (3, 3): ``beta I + alpha t t^T + [t]x / 2`` with
    ``beta = ang sin(ang) / (2 (1 - cos(ang)))`` and ``alpha = (1 - beta) / ang^2``
    (pinocchio's ``Jlog3``); Taylor series below :data:`JLOG_SERIES_ANGLE`."""
    a2 = ang * ang
    if ang < JLOG_SERIES_ANGLE:
        beta = 1.0 - a2 / 12.0
        alpha = 1.0 / 12.0 + a2 / 720.0
    else:
        sh = math.sin(0.5 * ang)  # 1 - cos(ang) = 2 sin^2(ang / 2), without cancellation
        beta = ang * math.sin(ang) / (4.0 * sh * sh)
        alpha = (1.0 - beta) / a2
    for i in range(3):
        for j in range(3):
            out[i, j] = alpha * t[i] * t[j]
        out[i, i] += beta
    out[0, 1] -= 0.5 * t[2]
    out[1, 0] += 0.5 * t[2]
    out[0, 2] += 0.5 * t[1]
    out[2, 0] -= 0.5 * t[1]
    out[1, 2] -= 0.5 * t[0]
    out[2, 1] += 0.5 * t[0]


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _put_vehicle(
    jac: Array,
    r: int,
    dofs: NDArray[np.intp],
    a0: float,
    a1: float,
    a2: float,
    a3: float,
    a4: float,
    a5: float,
) -> None:  # pragma: no cover - compiled
    """Vehicle columns of row r from the 6 twist coefficients [v (3), w (3)]."""
    na = 7
    for c in range(dofs.shape[0]):
        d = dofs[c]
        if d == 0:
            jac[r, na + c] = a0
        elif d == 1:
            jac[r, na + c] = a1
        elif d == 2:
            jac[r, na + c] = a2
        elif d == 3:
            jac[r, na + c] = a3
        elif d == 4:
            jac[r, na + c] = a4
        else:
            jac[r, na + c] = a5


@numba.njit(cache=True, nogil=True, error_model="numpy")
def objectives_kernel(
    q: Array,
    k0: Array,
    jee: Array,
    jel: Array,
    pee: Array,
    ree: Array,
    pel: Array,
    obj_p: Array,
    obj_r: Array,
    consts: Array,
    dofs: NDArray[np.intp],
    vals: Array,
    jac: Array,
) -> None:  # pragma: no cover - compiled
    """Values and Jacobians of every objective (eqs. 1-11, 43) for one state.

    Args:
        q: (7,) joint angles [rad].
        k0: (3,) world vertical (down) in the vehicle frame (``RobotKinematics.k0``).
        jee, jel: (6, 13) LOCAL_WORLD_ALIGNED Jacobians of the ``ee`` and ``elbow`` sites
            with the free flyer at the identity (arm columns 6..12).
        pee, ree: ``ee`` site position (3,) and rotation (3, 3) in the vehicle frame.
        pel: (3,) ``elbow`` site position in the vehicle frame.
        obj_p, obj_r: object position (3,) and rotation (3, 3) in the vehicle frame.
        consts: see the module docstring.
        dofs: actuated twist components of the vehicle variant.
        vals, jac: outputs, see the module docstring (every entry is written).
    """
    na = 7
    n = jac.shape[1]
    eps = consts[0]
    delta = consts[1]
    cx, cy, cz = consts[2], consts[3], consts[4]
    kx, ky, kz = consts[5], consts[6], consts[7]
    bx, by = consts[8], consts[9]
    for r in range(jac.shape[0]):
        for c in range(n):
            jac[r, c] = 0.0
    nv = n - na
    for i in range(na):  # eq. (1): d q_i / dt = qdot_i
        jac[JAC_JOINTS + i, i] = 1.0
    for c in range(nv):  # eq. (45): s = 0, H = [0 | I]
        jac[JAC_VEHICLE_MOTION + c, na + c] = 1.0
        vals[VAL_VEHICLE_MOTION + c] = 0.0

    # ---- eq. (1): joint angles
    for i in range(na):
        vals[i] = q[i]

    # world vertical in the vehicle frame (third row of the attitude matrix)
    k0x, k0y, k0z = k0[0], k0[1], k0[2]

    # ---- camera objectives, eqs. (7)-(9)
    ox, oy, oz = obj_p[0], obj_p[1], obj_p[2]
    px, py, pz = ox - cx, oy - cy, oz - cz
    # eq. (7): camera centring xi
    pn = math.sqrt(px * px + py * py + pz * pz)
    sx = math.sqrt((ky * pz - kz * py) ** 2 + (kz * px - kx * pz) ** 2 + (kx * py - ky * px) ** 2)
    vals[VAL_SCALAR + _CC] = math.atan2(sx, kx * px + ky * py + kz * pz)
    pf = max(pn, eps)
    ux, uy, uz = px / pf, py / pf, pz / pf
    kd = kx * ux + ky * uy + kz * uz
    wx, wy, wz = kx - kd * ux, ky - kd * uy, kz - kd * uz
    f = 1.0 / (max(math.sqrt(wx * wx + wy * wy + wz * wz), eps) * pf)
    wx, wy, wz = wx * f, wy * f, wz * f
    _put_vehicle(
        jac, _CC, dofs, wx, wy, wz, oy * wz - oz * wy, oz * wx - ox * wz, ox * wy - oy * wx
    )
    # eq. (8): horizontal distance d
    h = k0x * px + k0y * py + k0z * pz
    dx, dy, dz = px - h * k0x, py - h * k0y, pz - h * k0z
    dn = math.sqrt(dx * dx + dy * dy + dz * dz)
    f = 1.0 / max(dn, eps)
    nx, ny, nz = dx * f, dy * f, dz * f
    vals[VAL_SCALAR + _CD] = dn
    _put_vehicle(
        jac, _CD, dofs, -nx, -ny, -nz, ny * cz - nz * cy, nz * cx - nx * cz, nx * cy - ny * cx
    )
    # eq. (9): height h, both sides
    for r in (_CHL, _CHU):
        vals[VAL_SCALAR + r] = h
        _put_vehicle(
            jac,
            r,
            dofs,
            -k0x,
            -k0y,
            -k0z,
            k0y * cz - k0z * cy,
            k0z * cx - k0x * cz,
            k0x * cy - k0y * cx,
        )
    # ---- eq. (10): horizontal attitude phi
    sp = math.sqrt(k0x * k0x + k0y * k0y)
    f = 1.0 / max(sp, eps)
    vals[VAL_SCALAR + _HA] = math.atan2(sp, k0z)
    _put_vehicle(jac, _HA, dofs, 0.0, 0.0, 0.0, k0y * f, -k0x * f, 0.0)

    # ---- eq. (2): manipulability (closed-form gradient)
    ja = jee[:, 6:13]
    vals[VAL_SCALAR + _MU] = _manipulability_kernel(ja, delta, jac[_MU, :na])

    # ---- eq. (6): elbow angle psi
    ex, ey = pel[0] - bx, pel[1] - by
    psi = math.atan2(ey, ex)
    f = (1.0 if psi >= 0.0 else -1.0) / (ex * ex + ey * ey + eps * eps)
    vals[VAL_SCALAR + _EA] = abs(psi)
    for j in range(na):
        jac[_EA, j] = (ex * f) * jel[1, 6 + j] - (ey * f) * jel[0, 6 + j]

    # ---- eqs. (3)-(5): occlusion vectors l, tau and angle eta (vehicle x-y plane)
    lx, ly = pel[0] - cx, pel[1] - cy
    tx, ty = pee[0] - pel[0], pee[1] - pel[1]
    ln = math.hypot(lx, ly)
    fl = 1.0 / max(ln, eps)
    tn = math.hypot(tx, ty)
    ft = 1.0 / max(tn, eps)
    cr = lx * ty - ly * tx
    dt = lx * tx + ly * ty
    ang = math.atan2(cr, dt)
    fe = (1.0 if ang >= 0.0 else -1.0) / (cr * cr + dt * dt + eps**4)
    vals[VAL_SCALAR + _OL] = ln
    vals[VAL_SCALAR + _OT] = tn
    vals[VAL_SCALAR + _OE] = abs(ang)
    for j in range(na):
        dlx, dly = jel[0, 6 + j], jel[1, 6 + j]
        dtx, dty = jee[0, 6 + j] - dlx, jee[1, 6 + j] - dly
        jac[_OL, j] = (lx * fl) * dlx + (ly * fl) * dly
        jac[_OT, j] = (tx * ft) * dtx + (ty * ft) * dty
        dcr = dlx * ty + lx * dty - dly * tx - ly * dtx
        ddt = dlx * tx + lx * dtx + dly * ty + ly * dty
        jac[_OE, j] = (dt * fe) * dcr - (cr * fe) * ddt

    # ---- eqs. (11), (43): end-effector position error r = o_g - p_ee
    og = np.empty(3)
    for i in range(3):
        og[i] = (
            obj_p[i]
            + obj_r[i, 0] * consts[11]
            + obj_r[i, 1] * consts[12]
            + obj_r[i, 2] * consts[13]
        )
        vals[VAL_EE_POSITION + i] = og[i] - pee[i]
        for j in range(na):
            jac[JAC_EE_POSITION + i, j] = -jee[i, 6 + j]
    gx, gy, gz = og[0], og[1], og[2]
    _put_vehicle(jac, JAC_EE_POSITION, dofs, -1.0, 0.0, 0.0, 0.0, -gz, gy)
    _put_vehicle(jac, JAC_EE_POSITION + 1, dofs, 0.0, -1.0, 0.0, gz, 0.0, -gx)
    _put_vehicle(jac, JAC_EE_POSITION + 2, dofs, 0.0, 0.0, -1.0, -gy, gx, 0.0)

    # ---- eqs. (11), (43): attitude error theta = log(E), E = R_o R_grasp R_ee^T
    rg = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            rg[i, j] = (
                obj_r[i, 0] * consts[14 + j]
                + obj_r[i, 1] * consts[17 + j]
                + obj_r[i, 2] * consts[20 + j]
            )
    e = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            e[i, j] = rg[i, 0] * ree[j, 0] + rg[i, 1] * ree[j, 1] + rg[i, 2] * ree[j, 2]
    th = np.empty(3)
    a = log3(e, th)
    jl = np.empty((3, 3))
    jlog3(th, a, jl)
    for i in range(3):
        vals[VAL_EE_ATTITUDE + i] = th[i]
        for j in range(na):
            jac[JAC_EE_ATTITUDE + i, j] = -(
                jl[i, 0] * jee[3, 6 + j] + jl[i, 1] * jee[4, 6 + j] + jl[i, 2] * jee[5, 6 + j]
            )
        # w columns: -Jlog(E) E^T
        for c in range(dofs.shape[0]):
            d = dofs[c]
            if d >= 3:
                k = d - 3
                jac[JAC_EE_ATTITUDE + i, na + c] = -(
                    jl[i, 0] * e[k, 0] + jl[i, 1] * e[k, 1] + jl[i, 2] * e[k, 2]
                )
