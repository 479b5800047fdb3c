"""Saturation in the null space (SNS): Flacco, De Luca, Khatib (2012, 2015).

F. Flacco, A. De Luca, O. Khatib, "Prioritized multi-task motion control of redundant robots
under hard joint constraints", IEEE/RSJ IROS 2012 (the multi-task SNS), and "Control of
redundant robots under hard joint constraints: saturation in the null space", IEEE T-RO
31(3):637-654 (2015). The algorithm as read in the authors' code
(RethinkRobotics-opensource/sns_ik, ``sns_ik_lib/src/sns_velocity_ik.cpp`` SNSsingle and
getTaskScalingFactor, ``sns_vel_ik_base.cpp``), written anew here; the paper texts were not
available to us, so equation labels (N0)-(N6) are ours.

Rate bounds of the tick (N1)
----------------------------
The joint limits are hard box constraints on the joint rates, not tasks. For an arm joint
with hard position limits ``[Q_min, Q_max]`` (the ``bound`` of its ``joint_limit_q<i>_lower``
and ``_upper`` objectives, whose value is q), velocity limit V and acceleration limit A:

    qdot_min = max( (Q_min - q) / T, -V, -sqrt(2 A (q - Q_min)) )
    qdot_max = min( (Q_max - q) / T,  V,  sqrt(2 A (Q_max - q)) )

(position reached within one period T, velocity, and the braking distance at A; sns_ik
``shapeJointVelocityBound``). T is ``position_horizon`` (default: the control period, as in
the paper). Past a limit (ours): the position terms are clipped to [-V, V] and the square
root is taken of 0, so the joint must come back, at most at V; should the interval still be
empty, its lower end is lowered to the upper one. Vehicle columns and joints without limit
objectives are unbounded.

The algorithm, per hierarchy level k (N2)-(N6)
----------------------------------------------
With ``qdot_{k-1}``, ``P_{k-1}`` from the levels above (``qdot_0 = 0``, ``P_0 = I``), the
task ``(J_k, xdot_k)`` and the selection ``S`` of the joints saturated so far (none at first),

    qt = qdot_{k-1} + P (S P)^+ qn,    Pbar = P - P (S P)^+ S P                   (N3)
    qdot_k = qt + Pbar (J_k Pbar)^# (xdot_k - J_k qt)                             (N2)

where ``qn_j = bound_j - qdot_{k-1,j}`` holds each saturated joint at the bound it exceeded
(with S empty, qt = qdot_{k-1}, Pbar = P and the leading Pbar is dropped: the plain
recursion). The leading Pbar is ours: the papers write ``(J_k Pbar)^#`` alone, which is the
same when P is an exact orthogonal projector; with the damped inverses P is symmetric but
not idempotent, and only ``Pbar (.)`` keeps ``S qdot_k`` exactly at the bounds (S Pbar = 0).
If qdot_k respects every bound, done (scale 1). Otherwise, with
``a = Pbar (J_k Pbar)^# xdot_k`` and ``b = qdot_k - a``, every free bounded joint gives the
interval of scales s with ``lo <= b + s a <= hi`` (N4); the smallest upper end is the task
scale and its joint the most critical one. The best scale so far is kept with its qt and
inverse, the critical joint is saturated, and the loop repeats. When ``J_k Pbar`` loses rank
(fewer than m_k singular values above ``rank_tolerance``), or the saturated joints cannot be
set independently, the best solution is used, scaled (N5):

    qdot_k = qt* + Pbar* (J_k Pbar*)^# (s* xdot_k - J_k qt*),   0 < s* <= 1.

A task with no feasible scale is left out (scale 0, counted in ``sns_tasks_dropped``). Then
``P_k = P_{k-1} - (J_k P_{k-1})^# J_k P_{k-1}`` (N6: the projector of the unsaturated task,
as in sns_ik). (N0), ours: joints whose interval excludes zero (past a limit) start
saturated at the nearest bound, with ``P_0 = I - S``. A final check clips any bounded joint
still out of its interval (projection round-off; counted in ``sns_clipped``, normally 0).
The pseudo-inverses ``#`` are the bell-damped ones of the exact recursion
(:mod:`methods.activation.pinv`; the authors damp singular tasks too, ``pinv_damped_P``).

Other inequality objectives
---------------------------
Everything else that is an inequality (camera, manipulability, elbow, and joint-limit-like
objectives that are not unit joint rows) is a set task handled exactly as in
:mod:`methods.set_based` (near its bound: left out or frozen at top priority, 2^k modes,
inward modes kept), each mode solved with the SNS above. The default selection is
``"fewest_frozen"``: on the exact recursion a constrained solution has the larger norm, so
the norm rules would pick the most constrained mode (see :mod:`methods.set_based`).

Arm and vehicle share the motion by the weighted minimum norm of :mod:`methods.set_based`
(``vehicle_weight`` w; vehicle columns scaled by ``1/sqrt(w)``); SNS itself, written for a
fixed base, has no such weight, so the default is w = 1 (the plain pseudo-inverse). The variant
``sns.weighted`` runs w = :data:`WEIGHTED_VEHICLE_WEIGHT`, ``set_based``'s swept value (on
``transitions`` the w = 1 path presses a finger against the box 0.109 m from the
grasp point and the grasp times out, with no joint saturated; docs/decisions.md, section sns).

Diagnostics: those of ``set_based`` plus ``sns_iterations`` (passes of (N2) in the selected
mode), ``sns_saturated`` (bounded joints at a bound in the command), ``sns_tasks_dropped``,
``sns_clipped``, ``sns_presaturated``, and ``scale/<level>`` (task scale factor of every
Stack level in the selected hierarchy, in (0, 1]; 0 for a task that could not be executed).
"""

from __future__ import annotations

import math
import re
from typing import Any, ClassVar

import numpy as np

from bench.contract import Level, Objective, Stack
from bench.params import Param
from bench.registry import register_method, register_variant
from methods.activation.simetti import register_numpy_backend
from methods.set_based import PINV_PARAMS, SET_TASK_PARAMS, SetTaskMethod
from methods.set_based._reference import SELECTIONS

JOINT_LIMIT = re.compile(r"joint_limit_q(\d+)_(lower|upper)$")

VELOCITY_LIMIT = 1.0
"""Default joint velocity limit V [rad/s]. The robot file declares none (velocity servos,
kv 300 N m s/rad, 60 N m saturation); ours: 1.6 times the largest joint rate simetti commands
on paper_sim (0.63 rad/s), within what electric underwater arms reach."""

ACCELERATION_LIMIT = 4.0
"""Default joint acceleration limit A [rad/s^2], from the arm model: the shoulder (q2), the
worst joint, has 60 N m of torque (scene file), about 13 N m of it held by net weight, and a
largest inertia of 10.7 kg m^2 over the joint range (MuJoCo mass matrix): (60 - 13) / 10.7 =
4.4 rad/s^2, rounded down. The wrist joints could do 20-100 rad/s^2."""


WEIGHTED_VEHICLE_WEIGHT = 10.0
"""vehicle_weight of the variant ``sns.weighted``: the value of ``set_based``'s sweep
(docs/decisions.md, section set_based), the UVMS weighted minimum norm."""


def joint_limit_column(o: Objective, n_arm: int) -> int:
    """Arm column of a joint-limit objective (unit row on one arm joint), else -1."""
    if JOINT_LIMIT.match(o.name) is None or o.m != 1:
        return -1
    row = o.jacobian[0]
    nz = np.flatnonzero(row)
    if nz.size != 1 or nz[0] >= n_arm or row[nz[0]] != 1.0:
        return -1
    return int(nz[0])


def compute_rate_bounds(
    q: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    velocity: float,
    acceleration: float,
    horizon: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint-rate bounds (N1) [rad/s] from positions [rad] and limits; inf entries give
    unbounded sides (a joint with no lower limit objective has ``q_min = -inf``).

    Args:
        q, q_min, q_max: (k,) joint positions and hard limits [rad].
        velocity: V [rad/s]; acceleration: A [rad/s^2]; horizon: T [s].
    """
    with np.errstate(invalid="ignore"):  # inf - inf for joints without a limit
        pos_lo = np.clip((q_min - q) / horizon, -velocity, velocity)
        pos_hi = np.clip((q_max - q) / horizon, -velocity, velocity)
    lo = np.maximum(
        np.maximum(pos_lo, -velocity), -np.sqrt(2.0 * acceleration * np.maximum(q - q_min, 0.0))
    )
    hi = np.minimum(
        np.minimum(pos_hi, velocity), np.sqrt(2.0 * acceleration * np.maximum(q_max - q, 0.0))
    )
    return np.minimum(lo, hi), hi


SNS_PARAMS: tuple[Param, ...] = (
    Param(
        "velocity_limit",
        VELOCITY_LIMIT,
        "joint velocity limit V [rad/s]; ours (methods.sns.VELOCITY_LIMIT)",
        low=0.0,
        low_open=True,
    ),
    Param(
        "acceleration_limit",
        ACCELERATION_LIMIT,
        "joint acceleration limit A of the braking bound [rad/s^2]; from the arm model "
        "(methods.sns.ACCELERATION_LIMIT)",
        low=0.0,
        low_open=True,
    ),
    Param(
        "position_horizon",
        None,
        "T of the position bound (Q - q) / T [s]; None: the control period (T-RO 2015)",
        low=0.0,
        low_open=True,
        none_ok=True,
    ),
    Param(
        "selection",
        "fewest_frozen",
        "rule among valid set-task modes (methods.set_based): fewest_frozen (default on the "
        "exact recursion), max_norm, min_norm",
        type="str",
        choices=SELECTIONS,
    ),
    *SET_TASK_PARAMS,
    *PINV_PARAMS,
)
"""Parameters of ``sns``: the rate bounds (N1), the set-task selection, and the tables
shared with :mod:`methods.set_based`."""


@register_method(
    "sns",
    family="saturation in the null space",
    description=(
        "Flacco-De Luca-Khatib 2015 multi-task SNS: joint limits as rate bounds from position, "
        "velocity, acceleration; other inequalities as set_based tasks (numba)"
    ),
    tags=("compared", "continuity"),
)
class SNS(SetTaskMethod):
    """Multi-task saturation in the null space (module docstring) with set-based handling of
    the other inequalities (:mod:`methods.set_based`)."""

    label = "sns"
    PARAMS = SNS_PARAMS
    perf_target_us: ClassVar[float | None] = 150.0  # 3 x simetti's target (50 us)

    def inner_solver(self) -> str:
        return "sns"

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._jl_names: dict[str, int] = {}
        self._bparams: dict[tuple[float, int], np.ndarray] = {}

    def prepare(self, stack: Stack) -> tuple[tuple[Level, ...], tuple[np.ndarray, np.ndarray]]:
        """The levels without the joint-limit rows, and the (n,) rate bounds (N1) of this
        tick (+-inf for the vehicle and for joints without limit objectives)."""
        levels: list[Level] = []
        info: dict[int, list[float]] = {}
        for lv in stack.levels:
            keep = []
            for o in lv.objectives:
                col = joint_limit_column(o, stack.n_arm) if o.kind != "equality" else -1
                if col < 0:
                    keep.append(o)
                    continue
                entry = info.setdefault(col, [float(o.value[0]), -math.inf, math.inf])
                entry[1 if o.kind == "lower" else 2] = o.bound
            if len(keep) == len(lv.objectives):
                levels.append(lv)
            elif keep:
                levels.append(Level(lv.name, tuple(keep)))
        n = stack.n
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        if info:
            cols = np.array(sorted(info), dtype=np.int64)
            table = np.array([info[c] for c in cols.tolist()])
            p = self.params
            horizon = p["position_horizon"] or stack.dt
            lo[cols], hi[cols] = compute_rate_bounds(
                table[:, 0],
                table[:, 1],
                table[:, 2],
                p["velocity_limit"],
                p["acceleration_limit"],
                horizon,
            )
        return tuple(levels), (lo, hi)

    def joint_limit_columns(self, stack: Stack, n_obj: int) -> tuple[np.ndarray, np.ndarray]:
        """(n_obj,) candidate arm column of every objective (by name; the kernel checks the
        unit row), and (V, A, T) of (N1)."""
        names = self._jl_names
        cols = []
        for lv in stack.levels:
            for o in lv.objectives:
                c = names.get(o.name)
                if c is None:
                    mt = JOINT_LIMIT.match(o.name)
                    c = names[o.name] = int(mt.group(1)) - 1 if mt is not None else -1
                cols.append(c if c < stack.n_arm else -1)
        p = self.params
        horizon = p["position_horizon"] or stack.dt
        key = (horizon, stack.n_arm)
        bp = self._bparams.get(key)
        if bp is None:
            bp = self._bparams[key] = np.array(
                [p["velocity_limit"], p["acceleration_limit"], horizon]
            )
        return np.array(cols, dtype=np.int64), bp

    def extra_diagnostics(self, stack: Stack, levels: Any, scales: np.ndarray) -> dict[str, float]:
        keys = self._scale_keys
        out = {}
        for lv, s in zip(levels, scales.tolist(), strict=True):
            if s != s:  # NaN: the level is not in the selected hierarchy
                continue
            key = keys.get(lv.name)
            if key is None:
                key = keys[lv.name] = "scale/" + lv.name
            out[key] = float(s)
        return out


register_variant(
    "sns.weighted",
    "sns",
    description=(
        "sns with the vehicle weighted in the minimum norm (w = 10, set_based's value): the "
        "vehicle takes a smaller share of every correction"
    ),
    vehicle_weight=WEIGHTED_VEHICLE_WEIGHT,
)


@register_numpy_backend("sns", "saturation in the null space")
class SNSNumpy(SNS):
    """:class:`SNS` with ``backend="numpy"`` by default."""
