"""The control objectives of the paper (section 3.2, eqs. 1-11, and eq. 45) as Objectives.

Every objective is evaluated in the vehicle frame from an :class:`~scenarios.state.Estimate`
(arm posture, object pose in the vehicle frame, vehicle attitude for the world vertical),
as the paper does (section 3.2, last paragraph). Each value is defined so that

    d(value)/dt = jacobian @ y,    y = [qdot (7); v (n_vehicle)]            (eqs. 14, 15)

holds exactly when the arm moves with qdot and the vehicle with the body twist v, the object
staying fixed in the world. A world-fixed point o seen from the vehicle moves as
``do/dt = -v_lin - w x o``; a world-fixed direction (the vertical k0) as ``dk0/dt = -w x k0``.

Objective names (the Stack's ``Objective.name``):

==========================  =========  ========  ===================================
name                        paper      kind      value [unit]
==========================  =========  ========  ===================================
joint_limit_q{i}_lower      eq. (1)    lower     q_i [rad]
joint_limit_q{i}_upper      eq. (1)    upper     q_i [rad]
manipulability              eq. (2)    lower     mu = sqrt(det(J J^T)) [1]
occlusion_l                 eq. (3)    lower     ||l|| [m]
occlusion_tau               eq. (4)    lower     ||tau|| [m]
occlusion_eta               eq. (5)    upper     ||eta|| [rad]
elbow_angle                 eq. (6)    upper     |psi| [rad]
camera_centring             eq. (7)    upper     xi [rad]
camera_distance             eq. (8)    upper     ||d|| [m]
camera_height_lower         eq. (9)    lower     h [m]
camera_height_upper         eq. (9)    upper     h [m]
horizontal_attitude         eq. (10)   upper     phi [rad] (6-DOF vehicle only)
ee_position                 eq. (11)   equality  r (3,) [m], zeroed (eq. 43)
ee_attitude                 eq. (11)   equality  theta (3,) [rad], zeroed (eq. 43)
vehicle_motion              eq. (45)   equality  zeros(n_vehicle) [m/s, rad/s]
==========================  =========  ========  ===================================

Degenerate geometry never produces NaN: norms in denominators are floored at
``ObjectiveParams.eps`` (see each objective), so a unit vector of a vanishing vector shrinks
smoothly to zero and the Jacobian of a norm-like value goes to zero where the value has its
kink (d = 0, xi = 0, psi = 0, ...), which is always deep inside the safe side of its
inequality.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from bench.contract import Objective
from scenarios import _objective_kernel as _kernel
from scenarios.robot import (
    MANIPULABILITY_REGULARIZATION,
    N_ARM,
    RobotKinematics,
    _manipulability_kernel,
)
from scenarios.state import Estimate

Array = NDArray[np.float64]

JOINT_LIMIT_NAMES: tuple[str, ...] = tuple(
    f"joint_limit_q{i + 1}_{side}" for i in range(N_ARM) for side in ("lower", "upper")
)
"""The 14 joint-limit objectives, in row order of the ``joint_limits`` level."""

SCALAR_OBJECTIVES: tuple[str, ...] = _kernel.SCALAR_ROWS
"""Scalar inequality objectives other than the joint limits (in the compiled kernel's row
order): horizontal_attitude, camera_distance, camera_height_lower, camera_height_upper,
camera_centring, manipulability, elbow_angle, occlusion_l, occlusion_tau, occlusion_eta."""

EQUALITY_OBJECTIVES: tuple[str, ...] = ("ee_position", "ee_attitude", "vehicle_motion")
"""Zeroed vector equality objectives (eq. 43) and vehicle-motion minimization (eq. 45)."""

OBJECTIVE_NAMES: tuple[str, ...] = JOINT_LIMIT_NAMES + SCALAR_OBJECTIVES + EQUALITY_OBJECTIVES
"""Every objective this module can compute."""

SIX_DOF_ONLY: frozenset[str] = frozenset({"horizontal_attitude"})
"""Objectives that need actuated roll and pitch (the 6-DOF vehicle)."""

_FOUR_DOF_OBJECTIVES: tuple[str, ...] = tuple(x for x in OBJECTIVE_NAMES if x not in SIX_DOF_ONLY)


class ObjectiveError(ValueError):
    """Invalid objective parameters or an unknown objective name."""


@dataclass(frozen=True)
class ObjectiveParams:
    """Thresholds, bands and gains of every objective (frozen; validated on construction).

    Bounds are the paper's hard thresholds (``sigma^o`` of eq. 16); a band is the width over
    which the inequality comes into force (a lower objective activates below
    ``bound + band``, an upper one above ``bound - band``); gains are gamma of eq. (16) and
    (43) [1/s]. Where the paper gives no number the value is ours, chosen for this vehicle
    and arm (camera at [0.45, 0.25, 0.45] m and arm base at [0.55, 0, 0.45] m in the
    vehicle frame, 70 deg camera field of view, arm reach about 1.1 m below the shoulder).

    Attributes:
        joint_limit_margin: distance of the hard joint bound inside each physical stop of the
            robot file [rad]. Ours: 0.05 rad (about 3 deg) leaves room for servo overshoot
            before the stop, so "past the bound" and "at the stop" are different metrics.
        joint_limit_band: activation band of every joint limit [rad]. Ours: 0.2 rad (about
            11 deg), large enough to slow a joint moving at 0.5 rad/s within a few ticks.
        joint_lower_bounds: optional (7,) explicit hard lower bounds [rad] overriding the
            margin (must lie inside the joint range).
        joint_upper_bounds: optional (7,) explicit hard upper bounds [rad].
        gain_joint_limits: gamma [1/s]. Ours: 1.0 (safety objective, fastest recovery).
        manipulability_min: mu_m of eq. (2) [1]. Paper (section 6): 0.05.
        manipulability_band: [1]. Paper: activation from 0.08, so 0.03.
        gain_manipulability: [1/s]. Ours: 0.5.
        elbow_angle_max: psi_M of eq. (6) [rad]. Ours: 0.7 rad (40 deg): with the elbow about
            0.37 m from the arm base horizontally and 0.55 m below the camera, the 70 deg
            camera cone reaches the elbow's path from about 0.7 rad to starboard.
        elbow_angle_band: [rad]. Ours: 0.2 rad.
        gain_elbow_angle: [1/s]. Ours: 0.5.
        occlusion_l_min: l_m of eq. (3) [m]. Ours: 0.4 m, the camera cone radius at the
            elbow's depth (0.55 m below the camera, tan(35 deg) * 0.55 = 0.385 m).
        occlusion_l_band: [m]. Ours: 0.1 m.
        occlusion_tau_min: tau_m of eq. (4) [m]. Ours: 0.1 m (keeps eta well defined).
        occlusion_tau_band: [m]. Ours: 0.05 m.
        occlusion_eta_max: eta_M of eq. (5) [rad]. Ours: 1.0 rad (the forearm points away
            from the camera within about 57 deg).
        occlusion_eta_band: [rad]. Ours: 0.3 rad.
        gain_occlusion: [1/s] of the three occlusion objectives. Ours: 0.5.
        camera_centring_max: xi_M of eq. (7) [rad]. Ours: 0.4 rad (23 deg), well inside the
            35 deg half field of view, so a centred object stays seen under noise.
        camera_centring_band: [rad]. Ours: 0.2 rad (activation from 11.5 deg).
        camera_distance_max: d_M of eq. (8) [m]. Ours: 0.6 m. In the start posture the grasp
            point is about 0.3 m horizontally from the camera (camera 0.1 m aft and 0.25 m to
            starboard of the arm base); 0.6 m leaves the arm room to extend while the object
            stays well inside the view cone.
        camera_distance_band: [m]. Ours: 0.2 m.
        camera_height_min: h_m of eq. (9) [m]. Ours: 0.8 m (the arm comfortably reaches the
            grasp point 0.7-1.2 m below the camera; closer, the object fills the image).
        camera_height_max: h_M of eq. (9) [m]. Ours: 1.5 m (beyond, the grasp point is out of
            the arm's comfortable reach; the paper starts 1.3 m above the box centre and the
            grasp itself happens about 1.28 m above it, outside the 1.35 m activation start).
        camera_height_band: [m] of both height objectives. Ours: 0.15 m.
        gain_camera: [1/s] of camera centring, distance and height. Ours: 0.5.
        horizontal_attitude_max: phi_m of eq. (10) [rad]. Ours: 0.15 rad (8.6 deg).
        horizontal_attitude_band: [rad]. Ours: 0.1 rad (activation from 2.9 deg).
        gain_horizontal_attitude: [1/s]. Ours: 0.5.
        grasp_offset: (3,) grasp target in the object frame [m]. Ours: (0, 0, -0.125), the
            ``grasp`` site of ``environment.xml``: the pre-grasp pose where the grasp frame
            (the palm) is 0.06 m above the box top and the fingertips, 0.05 m beyond it, are
            1 cm above the box (z is down). The grasp itself is the hand's job (section 1).
        grasp_rotation: (3,) rotation vector of the grasp frame in the object frame [rad].
            Ours: zero, the ``grasp`` site's orientation (hand z along the object's z, i.e.
            approaching from above).
        gain_ee_position: gamma of the position error r (eq. 43) [1/s]. Ours: 0.5.
        gain_ee_attitude: gamma of the attitude error theta [1/s]. Ours: 0.5.
        gain_vehicle_motion: gamma of eq. (45) [1/s]; its value is zero, so the gain only
            matters to methods that scale the level. Ours: 1.0.
        eps: floor of norms in denominators [m or rad], the degenerate-geometry
            regularization. Ours: 1e-6.
    """

    joint_limit_margin: float = 0.05
    joint_limit_band: float = 0.2
    joint_lower_bounds: tuple[float, ...] | None = None
    joint_upper_bounds: tuple[float, ...] | None = None
    gain_joint_limits: float = 1.0
    manipulability_min: float = 0.05
    manipulability_band: float = 0.03
    gain_manipulability: float = 0.5
    elbow_angle_max: float = 0.7
    elbow_angle_band: float = 0.2
    gain_elbow_angle: float = 0.5
    occlusion_l_min: float = 0.4
    occlusion_l_band: float = 0.1
    occlusion_tau_min: float = 0.1
    occlusion_tau_band: float = 0.05
    occlusion_eta_max: float = 1.0
    occlusion_eta_band: float = 0.3
    gain_occlusion: float = 0.5
    camera_centring_max: float = 0.4
    camera_centring_band: float = 0.2
    camera_distance_max: float = 0.6
    camera_distance_band: float = 0.2
    camera_height_min: float = 0.8
    camera_height_max: float = 1.5
    camera_height_band: float = 0.15
    gain_camera: float = 0.5
    horizontal_attitude_max: float = 0.15
    horizontal_attitude_band: float = 0.1
    gain_horizontal_attitude: float = 0.5
    grasp_offset: tuple[float, float, float] = (0.0, 0.0, -0.125)
    grasp_rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gain_ee_position: float = 0.5
    gain_ee_attitude: float = 0.5
    gain_vehicle_motion: float = 1.0
    eps: float = 1e-6

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if f.name in ("joint_lower_bounds", "joint_upper_bounds"):
                if val is not None:
                    t = tuple(float(x) for x in val)
                    if len(t) != N_ARM or not all(math.isfinite(x) for x in t):
                        raise ObjectiveError(f"{f.name}: expected {N_ARM} finite numbers [rad]")
                    object.__setattr__(self, f.name, t)
                continue
            if f.name in ("grasp_offset", "grasp_rotation"):
                t = tuple(float(x) for x in val)
                if len(t) != 3 or not all(math.isfinite(x) for x in t):
                    raise ObjectiveError(f"{f.name}: expected 3 finite numbers, got {val!r}")
                object.__setattr__(self, f.name, t)
                continue
            x = float(val)
            if not math.isfinite(x):
                raise ObjectiveError(f"{f.name} must be finite, got {val!r}")
            object.__setattr__(self, f.name, x)
            if f.name.endswith("_band") and x <= 0.0:
                raise ObjectiveError(f"{f.name} must be > 0 (an activation band), got {x}")
            if f.name.startswith("gain_") and x < 0.0:
                raise ObjectiveError(f"{f.name} must be >= 0 [1/s], got {x}")
        if self.eps <= 0.0:
            raise ObjectiveError(f"eps must be > 0, got {self.eps}")
        if self.joint_limit_margin < 0.0:
            raise ObjectiveError(
                f"joint_limit_margin must be >= 0 (a negative margin puts the bound outside "
                f"the joint range), got {self.joint_limit_margin}"
            )
        if self.manipulability_min < 0.0:
            raise ObjectiveError(
                f"manipulability_min must be >= 0 (mu is never negative), got "
                f"{self.manipulability_min}"
            )
        for name in (
            "elbow_angle_max",
            "occlusion_eta_max",
            "camera_centring_max",
            "horizontal_attitude_max",
        ):
            x = getattr(self, name)
            if not 0.0 <= x <= math.pi:
                raise ObjectiveError(f"{name} is an angle in [0, pi] rad, got {x}")
        for name in ("occlusion_l_min", "occlusion_tau_min", "camera_distance_max"):
            if getattr(self, name) < 0.0:
                raise ObjectiveError(f"{name} is a distance >= 0 m, got {getattr(self, name)}")
        if self.camera_height_min < 0.0:
            raise ObjectiveError(
                f"camera_height_min must be >= 0 m (the object is below the camera), got "
                f"{self.camera_height_min}"
            )
        if self.camera_height_min >= self.camera_height_max:
            raise ObjectiveError(
                f"camera_height_min ({self.camera_height_min}) must be < camera_height_max "
                f"({self.camera_height_max})"
            )
        if self.camera_height_min + self.camera_height_band > (
            self.camera_height_max - self.camera_height_band
        ):
            raise ObjectiveError(
                "camera height bands overlap: need camera_height_min + band <= "
                "camera_height_max - band"
            )

    def joint_bounds(self, q_lower: Array, q_upper: Array) -> tuple[Array, Array]:
        """Hard joint bounds (eq. 1) for a robot's joint ranges.

        Args:
            q_lower, q_upper: (7,) physical joint ranges [rad].

        Returns:
            ``(lower, upper)`` (7,) hard bounds [rad].

        Raises:
            ObjectiveError: a bound outside the joint's range, or the two bands overlapping.
        """
        lo = np.asarray(q_lower, dtype=float) + self.joint_limit_margin
        hi = np.asarray(q_upper, dtype=float) - self.joint_limit_margin
        if self.joint_lower_bounds is not None:
            lo = np.array(self.joint_lower_bounds)
        if self.joint_upper_bounds is not None:
            hi = np.array(self.joint_upper_bounds)
        for i in range(N_ARM):
            if not (q_lower[i] <= lo[i] <= q_upper[i] and q_lower[i] <= hi[i] <= q_upper[i]):
                raise ObjectiveError(
                    f"joint q{i + 1}: bounds [{lo[i]:.4g}, {hi[i]:.4g}] rad are outside its "
                    f"range [{q_lower[i]:.4g}, {q_upper[i]:.4g}] rad"
                )
            if lo[i] + self.joint_limit_band > hi[i] - self.joint_limit_band:
                raise ObjectiveError(
                    f"joint q{i + 1}: the activation bands of width {self.joint_limit_band} "
                    f"rad overlap inside [{lo[i]:.4g}, {hi[i]:.4g}] rad"
                )
        return lo, hi


_SPECS: dict[str, tuple[str, str, str | None, str | None, str, str]] = {
    # name: (paper, kind, bound field, band field, gain field, unit); the fields are those
    # of ObjectiveParams (None: 0, the zeroed vectors' target and band)
    "manipulability": (
        "eq. (2)", "lower", "manipulability_min", "manipulability_band",
        "gain_manipulability", "1",
    ),
    "occlusion_l": (
        "eq. (3)", "lower", "occlusion_l_min", "occlusion_l_band", "gain_occlusion", "m",
    ),
    "occlusion_tau": (
        "eq. (4)", "lower", "occlusion_tau_min", "occlusion_tau_band", "gain_occlusion", "m",
    ),
    "occlusion_eta": (
        "eq. (5)", "upper", "occlusion_eta_max", "occlusion_eta_band", "gain_occlusion", "rad",
    ),
    "elbow_angle": (
        "eq. (6)", "upper", "elbow_angle_max", "elbow_angle_band", "gain_elbow_angle", "rad",
    ),
    "camera_centring": (
        "eq. (7)", "upper", "camera_centring_max", "camera_centring_band", "gain_camera", "rad",
    ),
    "camera_distance": (
        "eq. (8)", "upper", "camera_distance_max", "camera_distance_band", "gain_camera", "m",
    ),
    "camera_height_lower": (
        "eq. (9)", "lower", "camera_height_min", "camera_height_band", "gain_camera", "m",
    ),
    "camera_height_upper": (
        "eq. (9)", "upper", "camera_height_max", "camera_height_band", "gain_camera", "m",
    ),
    "horizontal_attitude": (
        "eq. (10)", "upper", "horizontal_attitude_max", "horizontal_attitude_band",
        "gain_horizontal_attitude", "rad",
    ),
    "ee_position": ("eqs. (11), (43)", "equality", None, None, "gain_ee_position", "m"),
    "ee_attitude": ("eqs. (11), (43)", "equality", None, None, "gain_ee_attitude", "rad"),
    "vehicle_motion": (
        "eq. (45)", "equality", None, None, "gain_vehicle_motion", "m/s, rad/s",
    ),
}  # fmt: skip
"""Equation, kind, parameter fields and unit of every objective but the joint limits, in
the order of the README's table of defaults."""


def _static_fields(p: ObjectiveParams, name: str) -> tuple[str, float, float, float, str]:
    """``(kind, bound, band, gain, unit)`` of a non-joint objective under ``p``."""
    _paper, kind, *params, unit = _SPECS[name]
    bound, band, gain = (0.0 if f is None else float(getattr(p, f)) for f in params)
    return kind, bound, band, gain, unit


def objective_defaults_table(params: ObjectiveParams | None = None) -> list[dict[str, Any]]:
    """Thresholds, bands and gains of every objective, for the README.

    Args:
        params: parameters to tabulate (default: the defaults).

    Returns:
        One dict per objective (two-sided ones as two rows) with keys ``name``, ``paper``
        (equation), ``kind``, ``bound``, ``band``, ``gain``, ``unit``, ``source``.
    """
    p = params or ObjectiveParams()
    ours = "ours: "
    sources = {
        "manipulability": "paper (section 6: hard 0.05, activation from 0.08); gain ours",
        "occlusion_l": ours + "camera cone radius at the elbow's depth (set off by default)",
        "occlusion_tau": ours + "keeps the direction of tau defined (set off by default)",
        "occlusion_eta": ours + "forearm points away from the camera (set off by default)",
        "elbow_angle": ours + "the camera cone reaches the elbow's path from about 0.7 rad",
        "camera_centring": ours + "well inside the 35 deg half field of view",
        "camera_distance": ours
        + "grasp point about 0.3 m from the camera, room for the arm to extend",
        "camera_height_lower": ours + "closest comfortable grasp height below the camera",
        "camera_height_upper": ours
        + "farthest comfortable grasp height (grasp happens about 1.28 m below)",
        "horizontal_attitude": ours + "8.6 deg of roll/pitch; 6-DOF vehicle only",
        "ee_position": ours + f"target = object frame + grasp offset {p.grasp_offset} m",
        "ee_attitude": ours + "target = object frame (the grasp site's orientation)",
        "vehicle_motion": "paper (minimize ||v||); gain irrelevant (value is zero)",
    }
    rows: list[dict[str, Any]] = [
        dict(
            name="joint_limit_q{i}_lower / _upper",
            paper="eq. (1)",
            kind="lower / upper",
            bound=f"stop +- {p.joint_limit_margin}",
            band=p.joint_limit_band,
            gain=p.gain_joint_limits,
            unit="rad",
            source=ours + "margin of 3 deg before each physical stop; band of 11 deg",
        )
    ]
    for name, spec in _SPECS.items():
        kind, bound, band, gain, unit = _static_fields(p, name)
        rows.append(
            dict(
                name=name,
                paper=spec[0],
                kind=kind,
                bound=bound,
                band=band,
                gain=gain,
                unit=unit,
                source=sources[name],
            )
        )
    return rows


_ZERO6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _kernel_input(x: Any, shape: tuple[int, ...], name: str) -> Array:
    """An Estimate field as the kernel needs it: float64, C-contiguous, writable (one
    compiled signature; numba would compile a new one, about 2.5 s, for any other layout),
    of the expected shape (the kernel does not check bounds).

    Raises:
        ObjectiveError: a wrong shape.
    """
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        raise ObjectiveError(f"estimate {name}: expected shape {shape}, got {a.shape}")
    if not (a.flags.c_contiguous and a.flags.writeable):
        a = np.array(a, order="C")
    return a


BACKENDS: tuple[str, ...] = ("compiled", "python")
"""Evaluation paths of :class:`ObjectiveComputer` (identical formulas)."""


class ObjectiveComputer:
    """Computes the objectives of section 3.2 from an Estimate (one call per tick).

    Args:
        robot: the kinematics (its variant fixes the vehicle columns of every Jacobian).
        params: thresholds, bands and gains.
        fast: after the first, validated construction of each Objective, build later ones
            from the validated template by setting only value and jacobian (about 2 us
            saved per objective; ``Stack.check`` still verifies shapes and finiteness).
            ``False`` runs the full Objective constructor every time (identical result).
        backend: ``"compiled"`` (default) evaluates every objective in one compiled call
            (:mod:`scenarios._objective_kernel`) writing into one buffer per tick, of which
            the Objectives' values and Jacobians are views; ``"python"`` is the readable
            reference path below (same formulas, same results to rounding, about 15 times
            slower). See :data:`BACKENDS`.

    Raises:
        ObjectiveError: joint bounds outside the robot's joint ranges, or an unknown backend.
    """

    def __init__(
        self,
        robot: RobotKinematics,
        params: ObjectiveParams | None = None,
        *,
        fast: bool = True,
        backend: str = "compiled",
    ) -> None:
        if backend not in BACKENDS:
            raise ObjectiveError(f"backend {backend!r} is not one of {list(BACKENDS)}")
        self.robot = robot
        self.params = p = params or ObjectiveParams()
        self.fast = fast
        self.backend = backend
        self.joint_lower, self.joint_upper = p.joint_bounds(robot.q_lower, robot.q_upper)
        n, na = robot.n, robot.n_arm
        self.n = n
        self.dofs = robot.vehicle_dofs
        self._dofs_idx = np.array(self.dofs, dtype=np.intp)
        eye = np.zeros((na, n))
        eye[:, :na] = np.eye(na)
        eye.flags.writeable = False
        self._joint_rows = eye
        vm = np.zeros((robot.n_vehicle, n))
        vm[:, na:] = np.eye(robot.n_vehicle)
        vm.flags.writeable = False
        self._vm_jac = vm
        zero = np.zeros(robot.n_vehicle)
        zero.flags.writeable = False
        self._vm_value = zero
        self._grasp_offset = np.array(p.grasp_offset)
        self._grasp_rot = pin.exp3(np.array(p.grasp_rotation))
        self._c = tuple(float(x) for x in robot.camera_position)
        self._kc = tuple(float(x) for x in robot.camera_rotation[:, 2])
        self._base = tuple(float(x) for x in robot.arm_base_position)
        # constants of the compiled kernel (layout in scenarios/_objective_kernel.py)
        self._consts = np.array(
            [
                p.eps,
                MANIPULABILITY_REGULARIZATION,
                *self._c,
                *self._kc,
                *self._base,
                *self._grasp_offset,
                *np.asarray(self._grasp_rot, dtype=float).ravel(),
            ]
        )
        assert self._consts.shape == (_kernel.N_CONSTS,)
        nvals = _kernel.N_VALUES + robot.n_vehicle
        self._split = (nvals, _kernel.N_JAC_ROWS + robot.n_vehicle, n)
        self._nbuf = nvals + (_kernel.N_JAC_ROWS + robot.n_vehicle) * n
        self._templates: dict[str, dict[str, Any]] = {}
        self._plans: dict[frozenset[str], dict[str, Any]] = {}
        self._static: dict[str, tuple[str, float, float, float, str]] = {}
        for i in range(N_ARM):
            self._static[JOINT_LIMIT_NAMES[2 * i]] = (
                "lower",
                float(self.joint_lower[i]),
                p.joint_limit_band,
                p.gain_joint_limits,
                "rad",
            )
            self._static[JOINT_LIMIT_NAMES[2 * i + 1]] = (
                "upper",
                float(self.joint_upper[i]),
                p.joint_limit_band,
                p.gain_joint_limits,
                "rad",
            )
        for name in _SPECS:
            self._static[name] = _static_fields(p, name)

    # ----------------------------------------------------------------- helpers
    def _make(self, name: str, value: Array, jacobian: Array) -> Objective:
        """An Objective with the static fields of ``name``; see the ``fast`` argument."""
        tpl = self._templates.get(name) if self.fast else None
        if tpl is None:
            kind, bound, band, gain, unit = self._static[name]
            obj = Objective(name, kind, value, jacobian, bound, band, gain, unit)
            if self.fast:
                self._templates[name] = dict(obj.__dict__)
            return obj
        obj = object.__new__(Objective)
        d = obj.__dict__
        d.update(tpl)
        d["value"] = value
        d["jacobian"] = jacobian
        return obj

    def _vehicle_part(self, c6: Iterable[float]) -> list[float]:
        c = list(c6)
        return [c[k] for k in self.dofs]

    # ----------------------------------------------------------------- compute
    def _plan(self, names: Iterable[str] | None) -> dict[str, Any]:
        """What to compute for a set of objective names (cached per set)."""
        key = frozenset(self.available() if names is None else names)
        plan = self._plans.get(key)
        if plan is not None:
            return plan
        bad = key - set(OBJECTIVE_NAMES)
        if bad:
            raise ObjectiveError(
                f"unknown objectives {sorted(bad)}; available: {list(self.available())}"
            )
        if self.robot.variant != "6dof" and key & SIX_DOF_ONLY:
            raise ObjectiveError(
                f"{sorted(key & SIX_DOF_ONLY)} needs actuated roll and pitch (variant "
                f"'6dof'); the {self.robot.variant} vehicle cannot control it"
            )
        scalar = tuple(x for x in SCALAR_OBJECTIVES if x in key)
        plan = {
            "want": key,
            "joints": tuple(
                (i, tuple(x for x in JOINT_LIMIT_NAMES[2 * i : 2 * i + 2] if x in key))
                for i in range(N_ARM)
            ),
            "scalar": scalar,
            "row": {x: r for r, x in enumerate(scalar)},
            "ee": bool(
                key
                & {
                    "manipulability",
                    "ee_position",
                    "ee_attitude",
                    "occlusion_l",
                    "occlusion_tau",
                    "occlusion_eta",
                }
            ),
            "elbow": bool(key & {"elbow_angle", "occlusion_l", "occlusion_tau", "occlusion_eta"}),
            "camera": bool(
                key
                & {
                    "camera_centring",
                    "camera_distance",
                    "camera_height_lower",
                    "camera_height_upper",
                    "horizontal_attitude",
                }
            ),
            "height": tuple(x for x in ("camera_height_lower", "camera_height_upper") if x in key),
            "occlusion": bool(key & {"occlusion_l", "occlusion_tau", "occlusion_eta"}),
        }
        self._plans[key] = plan
        return plan

    def compute(
        self, estimate: Estimate, names: Iterable[str] | None = None
    ) -> dict[str, Objective]:
        """Objectives for one Estimate.

        Args:
            estimate: the controller's state estimate (object pose in the vehicle frame).
            names: objectives to compute (default: all those available for the variant).

        Returns:
            ``{name: Objective}``: joint limits, then scalar objectives in the order of
            :data:`SCALAR_OBJECTIVES`, then the equalities.

        Raises:
            ObjectiveError: an unknown name, or a 6-DOF-only objective on the 4-DOF vehicle.
        """
        plan = self._plan(names)
        if self.backend == "compiled":
            return self._compute_compiled(estimate, plan)
        return self._compute_python(estimate, plan)

    def _slots(self, plan: dict[str, Any]) -> tuple[tuple[Any, ...], ...]:
        """Where the wanted objectives' values and Jacobians come from in the compiled path:
        ``(names, value slice, jacobian row slice)`` (the two limits of a joint share one
        entry), in the order of :meth:`compute`'s result (cached in the plan)."""
        slots = plan.get("slots")
        if slots is not None:
            return slots
        k = _kernel
        out: list[tuple[Any, ...]] = []
        for i, jnames in plan["joints"]:
            if jnames:
                r = k.JAC_JOINTS + i
                out.append((jnames, slice(i, i + 1), slice(r, r + 1)))
        for name in plan["scalar"]:
            r = SCALAR_OBJECTIVES.index(name)
            out.append(((name,), slice(k.VAL_SCALAR + r, k.VAL_SCALAR + r + 1), slice(r, r + 1)))
        want = plan["want"]
        if "ee_position" in want:
            a, b = k.VAL_EE_POSITION, k.JAC_EE_POSITION
            out.append((("ee_position",), slice(a, a + 3), slice(b, b + 3)))
        if "ee_attitude" in want:
            a, b = k.VAL_EE_ATTITUDE, k.JAC_EE_ATTITUDE
            out.append((("ee_attitude",), slice(a, a + 3), slice(b, b + 3)))
        if "vehicle_motion" in want:
            nv = self.robot.n_vehicle
            a, b = k.VAL_VEHICLE_MOTION, k.JAC_VEHICLE_MOTION
            out.append((("vehicle_motion",), slice(a, a + nv), slice(b, b + nv)))
        plan["slots"] = slots = tuple(out)
        return slots

    def _compute_compiled(self, estimate: Estimate, plan: dict[str, Any]) -> dict[str, Objective]:
        """:meth:`compute` through :func:`scenarios._objective_kernel.objectives_kernel`."""
        slots = self._slots(plan)
        robot = self.robot
        robot.update(estimate.q, estimate.vehicle_quat)
        model, data = robot.model, robot.data
        lwa = pin.LOCAL_WORLD_ALIGNED
        mee = data.oMf[robot._fid_ee]
        nvals, nrows, n = self._split
        buf = np.empty(self._nbuf)  # every entry is written by the kernel
        vals = buf[:nvals]
        jac = buf[nvals:].reshape(nrows, n)
        _kernel.objectives_kernel(
            robot.q,
            robot.k0,
            pin.getFrameJacobian(model, data, robot._fid_ee, lwa),
            pin.getFrameJacobian(model, data, robot._fid_elbow, lwa),
            mee.translation,
            mee.rotation,
            data.oMf[robot._fid_elbow].translation,
            _kernel_input(estimate.object_position, (3,), "object_position"),
            _kernel_input(estimate.object_rotation, (3, 3), "object_rotation"),
            self._consts,
            self._dofs_idx,
            vals,
            jac,
        )
        out: dict[str, Objective] = {}
        tpls = self._templates if self.fast else {}
        new = object.__new__
        for names, vsl, jsl in slots:
            value = vals[vsl]
            jacobian = jac[jsl]
            for name in names:
                tpl = tpls.get(name)
                if tpl is None:
                    out[name] = self._make(name, value, jacobian)
                else:
                    obj = new(Objective)
                    d = obj.__dict__
                    d.update(tpl)
                    d["value"] = value
                    d["jacobian"] = jacobian
                    out[name] = obj
        return out

    def _compute_python(self, estimate: Estimate, plan: dict[str, Any]) -> dict[str, Objective]:
        """:meth:`compute` in plain Python and numpy (the readable reference)."""
        want = plan["want"]
        robot = self.robot
        robot.update(estimate.q, estimate.vehicle_quat)
        model, data = robot.model, robot.data
        lwa = pin.LOCAL_WORLD_ALIGNED
        eps = self.params.eps
        n, na = self.n, N_ARM
        out: dict[str, Objective] = {}
        make = self._make

        # ---- joint limits, eq. (1): sigma = q_i, d sigma/dt = qdot_i
        qv = robot.q
        rows = self._joint_rows
        for i, jnames in plan["joints"]:
            for name in jnames:
                out[name] = make(name, qv[i : i + 1], rows[i : i + 1])

        if plan["ee"]:
            ja = pin.getFrameJacobian(model, data, robot._fid_ee, lwa)[:, 6:]
            mee = data.oMf[robot._fid_ee]
        if plan["elbow"]:
            jel = pin.getFrameJacobian(model, data, robot._fid_elbow, lwa)[:3, 6:]
            pel = data.oMf[robot._fid_elbow].translation

        # Scalar objectives: values in `vals`, arm Jacobian rows in `jrows`, vehicle twist
        # coefficients [v (3), w (3)] in `v6` (restricted to the actuated ones at the end).
        scalar = plan["scalar"]
        row = plan["row"]
        k = len(scalar)
        vals = [0.0] * k
        v6 = [_ZERO6] * k
        jrows = np.zeros((k, n))

        # ---- camera objectives (eqs. 7-9) and horizontal attitude (eq. 10)
        if plan["camera"]:
            ox, oy, oz = estimate.object_position.tolist()
            cx, cy, cz = self._c
            px, py, pz = ox - cx, oy - cy, oz - cz  # camera -> object, vehicle frame
            k0x, k0y, k0z = robot.k0_tuple
            if "camera_centring" in want:
                # eq. (7): xi = angle(k_c, p). d xi/dt = -w_hat . dp/dt / |p| with w_hat the
                # unit component of k_c orthogonal to p, dp/dt = -v - w x o:
                # v coefficients w_hat/|p|, w coefficients (o x w_hat)/|p|.
                # |p| and |k_c x p| are floored at eps (object at the camera, xi = 0).
                kx, ky, kz = self._kc
                pn = math.sqrt(px * px + py * py + pz * pz)
                sx = math.sqrt(
                    (ky * pz - kz * py) ** 2 + (kz * px - kx * pz) ** 2 + (kx * py - ky * px) ** 2
                )
                xi = math.atan2(sx, kx * px + ky * py + kz * pz)
                pf = max(pn, eps)
                ux, uy, uz = px / pf, py / pf, pz / pf
                kd = kx * ux + ky * uy + kz * uz
                wx, wy, wz = kx - kd * ux, ky - kd * uy, kz - kd * uz
                f = 1.0 / (max(math.sqrt(wx * wx + wy * wy + wz * wz), eps) * pf)
                wx, wy, wz = wx * f, wy * f, wz * f
                r = row["camera_centring"]
                vals[r] = xi
                v6[r] = (wx, wy, wz, oy * wz - oz * wy, oz * wx - ox * wz, ox * wy - oy * wx)
            h = k0x * px + k0y * py + k0z * pz
            if "camera_distance" in want:
                # eq. (8): d = |p - h k0| (world-horizontal part of p). dd/dt = -n_d . u_c with
                # u_c = v + w x c the camera velocity: v coefficients -n_d, w coefficients
                # n_d x c. n_d = d_vec / max(|d_vec|, eps): the Jacobian vanishes at d = 0.
                dx, dy, dz = px - h * k0x, py - h * k0y, pz - h * k0z
                dn = math.sqrt(dx * dx + dy * dy + dz * dz)
                f = 1.0 / max(dn, eps)
                nx, ny, nz = dx * f, dy * f, dz * f
                r = row["camera_distance"]
                vals[r] = dn
                v6[r] = (-nx, -ny, -nz, ny * cz - nz * cy, nz * cx - nx * cz, nx * cy - ny * cx)
            if plan["height"]:
                # eq. (9): h = k0 . p (> 0 with the object below the camera). dh/dt = -k0 . u_c:
                # v coefficients -k0, w coefficients k0 x c.
                c6 = (
                    -k0x,
                    -k0y,
                    -k0z,
                    k0y * cz - k0z * cy,
                    k0z * cx - k0x * cz,
                    k0x * cy - k0y * cx,
                )
                for name in plan["height"]:
                    r = row[name]
                    vals[r] = h
                    v6[r] = c6
            if "horizontal_attitude" in want:
                # eq. (10): phi = angle(k0, k_v), k_v = e_z. dphi/dt = w . (k0 x e_z) / sin(phi);
                # sin(phi) floored at eps (Jacobian zero when level).
                sp = math.sqrt(k0x * k0x + k0y * k0y)
                f = 1.0 / max(sp, eps)
                r = row["horizontal_attitude"]
                vals[r] = math.atan2(sp, k0z)
                v6[r] = (0.0, 0.0, 0.0, k0y * f, -k0x * f, 0.0)

        # ---- manipulability, eq. (2) (closed-form gradient, see RobotKinematics)
        if "manipulability" in want:
            r = row["manipulability"]
            vals[r] = _manipulability_kernel(ja, MANIPULABILITY_REGULARIZATION, jrows[r, :na])

        # ---- elbow angle, eq. (6): psi = atan2(e_y, e_x), e = elbow - arm base (vehicle x-y);
        # value |psi| (sign +1 at psi = 0); r^2 regularized by eps^2.
        if plan["elbow"]:
            ex, ey = float(pel[0]) - self._base[0], float(pel[1]) - self._base[1]
            if "elbow_angle" in want:
                psi = math.atan2(ey, ex)
                f = (1.0 if psi >= 0.0 else -1.0) / (ex * ex + ey * ey + eps * eps)
                r = row["elbow_angle"]
                vals[r] = abs(psi)
                jrows[r, :na] = (ex * f) * jel[1] - (ey * f) * jel[0]
            if plan["occlusion"]:
                self._occlusion(want, row, vals, jrows, pel, jel, mee.translation, ja)

        if k:
            jrows[:, na:] = np.array(v6)[:, self._dofs_idx]
            varr = np.array(vals)
            for r, name in enumerate(scalar):
                out[name] = make(name, varr[r : r + 1], jrows[r : r + 1])

        # ---- end-effector position and attitude errors, eqs. (11), (43)
        if "ee_position" in want:
            # r = o_g - p_ee, o_g = o + R_o offset; dr/dt = -v - w x o_g - Jv qdot, i.e.
            # arm columns -Jv, v columns -I, w columns [o_g]x.
            og = estimate.object_position + estimate.object_rotation @ self._grasp_offset
            gx, gy, gz = og.tolist()
            jac = np.empty((3, n))
            jac[:, :na] = -ja[:3]
            jac[:, na:] = np.array(
                [
                    [-1.0, 0.0, 0.0, 0.0, -gz, gy],
                    [0.0, -1.0, 0.0, gz, 0.0, -gx],
                    [0.0, 0.0, -1.0, -gy, gx, 0.0],
                ]
            )[:, self._dofs_idx]
            out["ee_position"] = make("ee_position", og - mee.translation, jac)
        if "ee_attitude" in want:
            # theta = log(E), E = R_g R_ee^T (rotation from the ee to the goal, vehicle frame).
            # dE/dt = -[w + E w_a]x E (left velocity w_E); dtheta/dt = Jlog(E) E^T w_E with
            # pinocchio's Jlog3 (right Jacobian inverse), so the arm columns are -Jlog(E) Jw
            # and the w columns -Jlog(E) E^T. Finite everywhere; at |theta| = pi the axis of
            # the log is ambiguous (the error is then as large as it gets).
            e = (estimate.object_rotation @ self._grasp_rot) @ mee.rotation.T
            jl = pin.Jlog3(e)
            jac = np.zeros((3, n))
            jac[:, :na] = -(jl @ ja[3:])
            jw = -(jl @ e.T)
            for c, dof in enumerate(self.dofs):
                if dof >= 3:
                    jac[:, na + c] = jw[:, dof - 3]
            out["ee_attitude"] = make("ee_attitude", pin.log3(e), jac)

        # ---- vehicle motion minimization, eq. (45): s = 0, H = [0 | I]
        if "vehicle_motion" in want:
            out["vehicle_motion"] = make("vehicle_motion", self._vm_value, self._vm_jac)
        return out

    def _occlusion(
        self,
        want: set[str],
        row: dict[str, int],
        vals: list[float],
        jrows: Array,
        pel: Array,
        jel: Array,
        pee: Array,
        ja: Array,
    ) -> None:
        """Occlusion objectives, eqs. (3)-(5), in the vehicle x-y plane.

        ``l`` = elbow minus the camera's vertical (vehicle z) line; ``tau`` = end effector
        minus elbow; ``eta`` = angle between tau and l (our reading of "the misalignment
        vector formed by tau": the forearm should point away from the camera line). All three
        depend on the arm only (vehicle columns zero).
        """
        eps = self.params.eps
        na = N_ARM
        lx, ly = float(pel[0]) - self._c[0], float(pel[1]) - self._c[1]
        dlx, dly = jel[0], jel[1]
        tx, ty = float(pee[0] - pel[0]), float(pee[1] - pel[1])
        dtx, dty = ja[0] - jel[0], ja[1] - jel[1]
        if "occlusion_l" in want:
            ln = math.hypot(lx, ly)
            f = 1.0 / max(ln, eps)
            r = row["occlusion_l"]
            vals[r] = ln
            jrows[r, :na] = (lx * f) * dlx + (ly * f) * dly
        if "occlusion_tau" in want:
            tn = math.hypot(tx, ty)
            f = 1.0 / max(tn, eps)
            r = row["occlusion_tau"]
            vals[r] = tn
            jrows[r, :na] = (tx * f) * dtx + (ty * f) * dty
        if "occlusion_eta" in want:
            cr = lx * ty - ly * tx
            dt = lx * tx + ly * ty
            ang = math.atan2(cr, dt)
            sgn = 1.0 if ang >= 0.0 else -1.0
            dcr = dlx * ty + lx * dty - dly * tx - ly * dtx
            ddt = dlx * tx + lx * dtx + dly * ty + ly * dty
            f = sgn / (cr * cr + dt * dt + eps**4)
            r = row["occlusion_eta"]
            vals[r] = abs(ang)
            jrows[r, :na] = (dt * f) * dcr - (cr * f) * ddt

    def available(self) -> tuple[str, ...]:
        """Objective names available for this robot's variant."""
        if self.robot.variant == "6dof":
            return OBJECTIVE_NAMES
        return _FOUR_DOF_OBJECTIVES

    def params_dict(self) -> dict[str, Any]:
        """The parameters as a plain dict (for result sidecars)."""
        return asdict(self.params)
