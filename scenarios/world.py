"""The World: the one object that owns MuJoCo (physics, actuation, disturbances, sensors).

Nothing else in the project calls ``mujoco.*``. A World loads the scene of its variant
(``scenarios/models/scene_4dof.xml`` or ``scene_6dof.xml``) into its *own* MjModel (the sea
current lives in ``model.opt.wind``, shared by every MjData of a model), places the object
and the robot, and advances the closed loop one arm period at a time.

Physics (500 Hz by default, ``WorldConfig.physics_dt``):

- drag: MuJoCo's inertia-box fluid model (scene option ``density=1000``, quadratic drag
  ``0.5 rho A |v| v`` per face of each body's equivalent inertia box, Cd = 1, plus a tiny
  Stokes term from ``viscosity``), relative to the sea current;
- buoyancy: ``gravcomp`` (arm links 0.8 of their weight; the jointless ``buoyancy`` body at
  the centre of buoyancy carries the rest, net +1 % of the robot's weight, see uvms.xml);
- added mass: added to ``model.dof_armature`` of the vehicle's free joint after compiling
  (:class:`VehicleServoConfig`; isotropic on the world-frame translational dofs).

Actuation (the paper's dynamic control layer, section 5, is a pair of velocity servos):

- arm: velocity servos ``q1..q7`` (``ctrl`` = qdot command, updated every arm tick, plus
  an integral term that removes the load error, :class:`ArmServoConfig`);
- vehicle: body-velocity servos on site ``vehicle_origin`` (MuJoCo velocity actuators: the
  P term ``kv (ctrl - v)``, thrust saturation = ``forcerange``) plus an integral term added
  here on ``ctrl``: ``ctrl = v_ref + (ki/kv) * integral(v_ref - v)``, anti-windup clamped.
  The vehicle command is held between updates (10 Hz, section 4.4).

Disturbances (:mod:`scenarios.disturbances`) and sensors (:mod:`scenarios.sensors`) are
updated once per arm period (their time constants are far longer than 10 ms), so the
physics substeps run inside one ``mj_step(..., nstep)`` call without Python in between.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from scenarios.disturbances import (
    CurrentConfig,
    SeaCurrent,
    TrackingError,
    TrackingErrorConfig,
    WorldConfigError,
    check_nonnegative,
    check_positive,
)
from scenarios.sensors import (
    EncoderConfig,
    Encoders,
    Navigation,
    NavigationConfig,
    Vision,
    VisionConfig,
    quat_to_mat,
    rpy_to_quat,
)
from scenarios.state import Estimate, TrueState

Array = NDArray[np.float64]

__all__ = [
    "ARM_JOINTS",
    "INTEGRATORS",
    "TWIST_NAMES",
    "VARIANTS",
    "ArmServoConfig",
    "CurrentConfig",
    "EncoderConfig",
    "NavigationConfig",
    "TrackingErrorConfig",
    "VehicleServoConfig",
    "VisionConfig",
    "World",
    "WorldConfig",
    "WorldConfigError",
]

VARIANTS: dict[str, tuple[int, ...]] = {"4dof": (0, 1, 2, 5), "6dof": (0, 1, 2, 3, 4, 5)}
"""Vehicle variants and their actuated body-twist components (paper, section 6: 4-DOF)."""

TWIST_NAMES: tuple[str, ...] = ("surge", "sway", "heave", "roll", "pitch", "yaw")
"""Names of the body-twist components [u, v, w, p, q, r] (also the actuator names)."""

ARM_JOINTS: tuple[str, ...] = ("q1", "q2", "q3", "q4", "q5", "q6", "q7")
"""Arm joint (and arm actuator) names."""

DEFAULT_MODEL_DIR = Path(__file__).resolve().parent / "models"
INTEGRATORS: dict[str, int] = {
    "implicitfast": int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
    "euler": int(mujoco.mjtIntegrator.mjINT_EULER),
}
"""MuJoCo integrators a World may use (``WorldConfig.integrator``)."""
_PERIOD_TOL = 1e-9  # relative tolerance of "integer multiple" checks of periods


@dataclass(frozen=True)
class VehicleServoConfig:
    """The vehicle's body-velocity servo and the added mass it drives.

    The P gain ``kv`` [N s/m, N m s/rad] and the thrust saturation ``forcerange`` [N, N m]
    of each axis come from the scene file's velocity actuators. With the design added mass
    the surge, sway and heave time constants are ``m_eff / kv = (170 + 80) / 500 = 0.5 s``
    (modelling notes: servo lag 0.1-0.5 s).

    Attributes:
        added_mass: hydrodynamic added mass of the vehicle [kg], >= 0, added to the
            armature of the free joint's three translational dofs. Those dofs are
            world-frame, so it must be isotropic (a Girona-500-sized hull has 60-100 kg;
            design value 80 kg).
        added_inertia: (3,) added rotational inertia about the vehicle's body axes
            [kg m^2], >= 0 (design value 10 kg m^2 each).
        ki_over_kv: integral gain over the P gain, ki/kv [1/s], >= 0 (0: P only). With
            1 /s, surge and sway are damped at about 0.7 of critical.
        windup_limit: anti-windup clamp: the integral term alone may ask for at most this
            fraction of the axis's thrust saturation, ``|ki/kv * I| <= windup_limit *
            forcerange / kv`` [1], >= 0.
    """

    added_mass: float = 80.0
    added_inertia: tuple[float, float, float] = (10.0, 10.0, 10.0)
    ki_over_kv: float = 1.0
    windup_limit: float = 1.0

    def __post_init__(self) -> None:
        check_nonnegative(
            "vehicle_servo",
            added_mass=self.added_mass,
            ki_over_kv=self.ki_over_kv,
            windup_limit=self.windup_limit,
        )
        ai = tuple(self.added_inertia)
        if len(ai) != 3:
            raise WorldConfigError(
                f"vehicle_servo.added_inertia must have 3 values [kg m^2], got {ai!r}"
            )
        for i, x in enumerate(ai):
            check_nonnegative("vehicle_servo", **{f"added_inertia[{i}]": x})
        object.__setattr__(self, "added_inertia", tuple(float(x) for x in ai))


@dataclass(frozen=True)
class ArmServoConfig:
    """The arm's joint-velocity servos: MuJoCo velocity actuators plus an integral term.

    The P gain (kv 300 N m s/rad) and the torque saturation (60 N m) come from the scene
    file. A P-only velocity servo has a steady-state error of load / kv: the shoulder
    carries about 13 N m of net weight in the home posture, an error of 0.04 rad/s. The
    arm's own controller removes it; the integral term here does the same:
    ``ctrl = qdot_ref + (ki/kv) * integral(qdot_ref - qdot)``.

    Attributes:
        ki_over_kv: integral gain over the P gain, ki/kv [1/s], >= 0 (0: P only, ctrl =
            qdot command). 10 /s removes a load error with a 0.1 s time constant, far below
            the stability limit of its update at the arm rate (2 arm_rate: 200 /s).
        windup_limit: anti-windup clamp, ``|ki/kv * I| <= windup_limit * forcerange / kv``
            [1], >= 0 (also bounds how hard a joint pushes on its physical stop).
    """

    ki_over_kv: float = 10.0
    windup_limit: float = 0.5

    def __post_init__(self) -> None:
        check_nonnegative("arm_servo", ki_over_kv=self.ki_over_kv, windup_limit=self.windup_limit)


def _vector(owner: str, value: object, n: int, unit: str) -> tuple[float, ...]:
    try:
        t = tuple(float(x) for x in value)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise WorldConfigError(f"{owner} must be {n} numbers [{unit}], got {value!r}") from None
    if len(t) != n or not all(math.isfinite(x) for x in t):
        raise WorldConfigError(f"{owner} must be {n} finite numbers [{unit}], got {value!r}")
    return t


def _multiple(period: float, base: float) -> int | None:
    """``period / base`` if it is a positive integer (within a relative 1e-9), else None."""
    k = round(period / base)
    if k >= 1 and abs(period - k * base) <= _PERIOD_TOL * period:
        return int(k)
    return None


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines a world. Validated on construction (WorldConfigError).

    Timing: the arm period ``1/arm_rate`` must be an integer multiple of ``physics_dt``;
    the vehicle period and every sensor period must be integer multiples of the arm
    period (sensors are sampled on control ticks, at the start of the tick, so a period
    that is not a multiple would be aliased; it is rejected instead).

    Attributes:
        variant: ``"4dof"`` (surge, sway, heave, yaw; the paper's simulation, section 6) or
            ``"6dof"`` (all six twist components).
        physics_dt: MuJoCo time step [s] (0.002: 500 Hz).
        integrator: ``"implicitfast"`` (the scene's choice: velocity-servo and drag
            derivatives integrated implicitly) or ``"euler"`` (semi-implicit Euler, about 1.4
            times faster here; stable because every servo has kv * dt / inertia < 2 at
            2 ms; the 60 s demo run agrees with implicitfast to 0.3 mm in vehicle position).
        arm_rate: arm control rate [Hz] (100, section 4.4).
        vehicle_rate: vehicle control rate [Hz] (10, section 4.4).
        encoder_rate: joint encoder rate [Hz].
        nav_rate: navigation (pose, DVL, gyro) rate [Hz].
        vision_rate: vision rate [Hz] (2, section 7.2).
        vehicle_start: (3,) initial vehicle position [m], world NED (section 6).
        vehicle_rpy: (3,) initial roll, pitch, yaw [rad] (R = Rz Ry Rx).
        q_start: (7,) initial joint angles [rad] (a comfortable posture of the arm).
        object_position: (3,) object-frame origin (box centre) [m], world NED (section 6).
            Only the object moves: the sea floor stays at 4.815 m depth, so keep the box
            resting on it (centre 0.065 m above: 4.75 m).
        object_yaw: rotation of the object about the world z axis [rad].
        current: sea current (:class:`CurrentConfig`).
        tracking: vehicle velocity tracking error (:class:`TrackingErrorConfig`).
        encoders: joint encoders (:class:`EncoderConfig`).
        navigation: navigation sensor (:class:`NavigationConfig`).
        vision: vision sensor (:class:`VisionConfig`).
        vehicle_servo: vehicle velocity servo and added mass (:class:`VehicleServoConfig`).
        arm_servo: arm joint-velocity servos (:class:`ArmServoConfig`).
        model_dir: directory with ``scene_<variant>.xml`` (None: the packaged models).
    """

    variant: str = "4dof"
    physics_dt: float = 0.002
    integrator: str = "implicitfast"
    arm_rate: float = 100.0
    vehicle_rate: float = 10.0
    encoder_rate: float = 100.0
    nav_rate: float = 10.0
    vision_rate: float = 2.0
    vehicle_start: tuple[float, float, float] = (2.15, 1.0, 3.0)
    vehicle_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q_start: tuple[float, ...] = (0.0, 1.26, 0.0, -1.25, 0.0, 0.09, 0.0)
    object_position: tuple[float, float, float] = (2.5, 2.0, 4.75)
    object_yaw: float = 0.0
    current: CurrentConfig = field(default_factory=CurrentConfig)
    tracking: TrackingErrorConfig = field(default_factory=TrackingErrorConfig)
    encoders: EncoderConfig = field(default_factory=EncoderConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    vehicle_servo: VehicleServoConfig = field(default_factory=VehicleServoConfig)
    arm_servo: ArmServoConfig = field(default_factory=ArmServoConfig)
    model_dir: str | None = None

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise WorldConfigError(
                f"variant {self.variant!r} is not a vehicle variant; valid: {list(VARIANTS)}"
            )
        if self.integrator not in INTEGRATORS:
            raise WorldConfigError(
                f"integrator {self.integrator!r} is not supported; valid: {list(INTEGRATORS)}"
            )
        check_positive(
            "world",
            physics_dt=self.physics_dt,
            arm_rate=self.arm_rate,
            vehicle_rate=self.vehicle_rate,
            encoder_rate=self.encoder_rate,
            nav_rate=self.nav_rate,
            vision_rate=self.vision_rate,
        )
        if _multiple(1.0 / self.arm_rate, self.physics_dt) is None:
            k = max(1, round(1.0 / (self.arm_rate * self.physics_dt)))
            dt_ok = 1.0 / self.arm_rate / math.ceil(1.0 / (self.arm_rate * self.physics_dt))
            raise WorldConfigError(
                f"the arm period 1/arm_rate = {1.0 / self.arm_rate:g} s is not an integer "
                f"multiple of physics_dt = {self.physics_dt:g} s; valid arm rates are "
                f"1/(k physics_dt), e.g. {1.0 / (k * self.physics_dt):g} or "
                f"{1.0 / ((k + 1) * self.physics_dt):g} Hz (or a physics_dt that divides "
                f"the arm period, e.g. {dt_ok:g} s)"
            )
        for name in ("vehicle_rate", "encoder_rate", "nav_rate", "vision_rate"):
            rate = getattr(self, name)
            if _multiple(1.0 / rate, 1.0 / self.arm_rate) is None:
                k = max(1, round(self.arm_rate / rate))
                raise WorldConfigError(
                    f"{name} = {rate:g} Hz: its period must be an integer multiple of the arm "
                    f"period 1/arm_rate = {1.0 / self.arm_rate:g} s; valid rates are "
                    f"arm_rate/k, e.g. {self.arm_rate / k:g} or {self.arm_rate / (k + 1):g} Hz"
                )
        object.__setattr__(
            self, "vehicle_start", _vector("vehicle_start", self.vehicle_start, 3, "m")
        )
        object.__setattr__(self, "vehicle_rpy", _vector("vehicle_rpy", self.vehicle_rpy, 3, "rad"))
        object.__setattr__(self, "q_start", _vector("q_start", self.q_start, 7, "rad"))
        object.__setattr__(
            self, "object_position", _vector("object_position", self.object_position, 3, "m")
        )
        if not (isinstance(self.object_yaw, int | float) and math.isfinite(self.object_yaw)):
            raise WorldConfigError(
                f"object_yaw must be a finite angle [rad], got {self.object_yaw!r}"
            )
        for f, cls in (
            ("current", CurrentConfig),
            ("tracking", TrackingErrorConfig),
            ("encoders", EncoderConfig),
            ("navigation", NavigationConfig),
            ("vision", VisionConfig),
            ("vehicle_servo", VehicleServoConfig),
            ("arm_servo", ArmServoConfig),
        ):
            if not isinstance(getattr(self, f), cls):
                raise WorldConfigError(
                    f"{f} must be a {cls.__name__}, got {type(getattr(self, f)).__name__}"
                )
        ki_max = 2.0 * self.arm_rate
        if self.arm_servo.ki_over_kv >= ki_max:
            raise WorldConfigError(
                f"arm_servo.ki_over_kv = {self.arm_servo.ki_over_kv:g} /s is unstable when "
                f"updated at arm_rate = {self.arm_rate:g} Hz; valid: 0 <= ki_over_kv < "
                f"2 arm_rate = {ki_max:g} /s"
            )
        if self.model_dir is not None and not isinstance(self.model_dir, str | Path):
            raise WorldConfigError(f"model_dir must be a path or None, got {self.model_dir!r}")

    @classmethod
    def ideal(cls, **changes: object) -> WorldConfig:
        """Ideal sensing and no disturbances (the paper's simulation, section 6).

        Args:
            **changes: other WorldConfig fields to set (e.g. ``variant="6dof"``).
        """
        base: dict[str, object] = {
            "current": CurrentConfig(enabled=False),
            "tracking": TrackingErrorConfig(enabled=False),
            "encoders": EncoderConfig(),
            "navigation": NavigationConfig(ideal=True),
            "vision": VisionConfig(ideal=True),
        }
        base.update(changes)
        return cls(**base)  # type: ignore[arg-type]

    @property
    def arm_dt(self) -> float:
        """Arm control period [s]."""
        return 1.0 / self.arm_rate

    @property
    def substeps(self) -> int:
        """Physics steps per arm period."""
        return round(1.0 / (self.arm_rate * self.physics_dt))

    def every(self, rate: float) -> int:
        """Arm ticks per period of a sensor or controller running at ``rate`` [Hz]."""
        return round(self.arm_rate / rate)

    def scene_path(self) -> Path:
        """Path of the scene file of this variant."""
        base = DEFAULT_MODEL_DIR if self.model_dir is None else Path(self.model_dir)
        return base / f"scene_{self.variant}.xml"


def load_model(config: WorldConfig) -> mujoco.MjModel:
    """Compile the scene of ``config.variant`` into a new MjModel (WorldConfigError if bad)."""
    path = config.scene_path()
    if not path.is_file():
        found = (
            sorted(p.name for p in path.parent.glob("scene_*.xml")) if path.parent.is_dir() else []
        )
        raise WorldConfigError(
            f"model file {str(path)!r} not found (variant {config.variant!r}); expected "
            f"scene_<variant>.xml for variants {list(VARIANTS)} in model_dir; found: "
            f"{found or 'nothing'}"
        )
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise WorldConfigError(f"model file {str(path)!r} could not be compiled: {exc}") from exc


class World:
    """One simulated UVMS world: MuJoCo model and data, disturbances, sensors.

    Attributes:
        model: this world's own MjModel (changed at construction: time step, added mass,
            object placement; ``opt.wind`` follows the sea current).
        data: its MjData.
        config: the WorldConfig.
        seed: seed of the disturbance and sensor streams.
        time: simulation time [s], ``ticks * arm_dt``.
        arm_dt: arm control period [s].
        vehicle_dt: vehicle control period [s].
        n_vehicle: number of actuated vehicle twist components (4 or 6).
        vehicle_dofs: their indices in the body twist [u, v, w, p, q, r].

    Args:
        config: world settings (default ``WorldConfig()``: realistic sensing, current and
            tracking error on).
        seed: seed of every random stream (one numpy Generator per disturbance and per
            sensor, spawned from this seed).
    """

    def __init__(self, config: WorldConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else WorldConfig()
        if not isinstance(self.config, WorldConfig):
            raise WorldConfigError(f"config must be a WorldConfig, got {type(config).__name__}")
        c = self.config
        self.model = load_model(c)
        m = self.model
        self._lookup_names()
        self.arm_dt = c.arm_dt
        self.vehicle_dt = 1.0 / c.vehicle_rate
        self._substeps = c.substeps
        self._vehicle_every = c.every(c.vehicle_rate)
        self._encoder_every = c.every(c.encoder_rate)
        self._nav_every = c.every(c.nav_rate)
        self._vision_every = c.every(c.vision_rate)
        self.vehicle_dofs: tuple[int, ...] = VARIANTS[c.variant]
        self.n_vehicle = len(self.vehicle_dofs)
        self._dof_idx = np.array(self.vehicle_dofs)

        m.opt.timestep = c.physics_dt
        m.opt.integrator = INTEGRATORS[c.integrator]
        # Added mass (modelling notes): world-frame translational dofs (isotropic) and
        # body-frame rotational dofs of the free joint.
        dof = int(m.jnt_dofadr[self._free_joint])
        m.dof_armature[dof : dof + 3] += c.vehicle_servo.added_mass
        m.dof_armature[dof + 3 : dof + 6] += np.asarray(c.vehicle_servo.added_inertia)
        # Object placement (a static body: only body_pos / body_quat).
        m.body_pos[self._object_body] = c.object_position
        m.body_quat[self._object_body] = rpy_to_quat(0.0, 0.0, c.object_yaw)

        self._kv = m.actuator_gainprm[self._vehicle_act, 0].copy()
        fr = m.actuator_forcerange[self._vehicle_act]
        limited = m.actuator_forcelimited[self._vehicle_act].astype(bool)
        thrust = np.where(limited, np.maximum(np.abs(fr[:, 0]), np.abs(fr[:, 1])), np.inf)
        ki = c.vehicle_servo.ki_over_kv
        self._ki_over_kv = ki
        self._int_limit = (
            c.vehicle_servo.windup_limit * thrust / self._kv / ki
            if ki > 0
            else np.zeros(self.n_vehicle)
        )
        arm_kv = m.actuator_gainprm[self._arm_act, 0]
        arm_fr = np.abs(m.actuator_forcerange[self._arm_act]).max(axis=1)
        arm_fr = np.where(m.actuator_forcelimited[self._arm_act].astype(bool), arm_fr, np.inf)
        self._arm_ki = c.arm_servo.ki_over_kv
        self._arm_int_limit = (
            c.arm_servo.windup_limit * arm_fr / arm_kv / self._arm_ki
            if self._arm_ki > 0
            else np.zeros(7)
        )
        # Fixed camera mount on the hull (vehicle frame).
        self._mount_p = m.site_pos[self._camera_site].copy()
        self._mount_r = quat_to_mat(m.site_quat[self._camera_site])
        self._cos_half = math.cos(c.vision.half_angle)

        self.data = mujoco.MjData(m)
        self._geomid = np.zeros(1, dtype=np.int32)
        self._arm_ctrl = slice(int(self._arm_act[0]), int(self._arm_act[0]) + 7)
        if not np.array_equal(self._arm_act, np.arange(self._arm_act[0], self._arm_act[0] + 7)):
            raise WorldConfigError("arm actuators q1..q7 must be consecutive in the scene file")
        self.seed = int(seed)
        self._truth: TrueState | None = None
        self.reset()

    # --- construction helpers -----------------------------------------------------------

    def _lookup_names(self) -> None:
        m = self.model
        path = self.config.scene_path()

        def need(kind: mujoco.mjtObj, name: str, what: str) -> int:
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise WorldConfigError(f"model file {str(path)!r} has no {what} named {name!r}")
            return int(i)

        self._vehicle_body = need(mujoco.mjtObj.mjOBJ_BODY, "vehicle", "body")
        self._object_body = need(mujoco.mjtObj.mjOBJ_BODY, "object", "body")
        self._free_joint = need(mujoco.mjtObj.mjOBJ_JOINT, "vehicle", "free joint")
        if m.jnt_type[self._free_joint] != mujoco.mjtJoint.mjJNT_FREE:
            raise WorldConfigError(f"joint 'vehicle' of {str(path)!r} must be a free joint")
        self._camera_site = need(mujoco.mjtObj.mjOBJ_SITE, "camera", "site")
        self._ee_site = need(mujoco.mjtObj.mjOBJ_SITE, "ee", "site")
        joints = [need(mujoco.mjtObj.mjOBJ_JOINT, j, "joint") for j in ARM_JOINTS]
        self._arm_qpos = np.array([m.jnt_qposadr[j] for j in joints])
        self._arm_dof = np.array([m.jnt_dofadr[j] for j in joints])
        self._arm_range = m.jnt_range[joints].copy()
        self._arm_act = np.array(
            [need(mujoco.mjtObj.mjOBJ_ACTUATOR, j, "actuator") for j in ARM_JOINTS]
        )
        dofs = VARIANTS[self.config.variant]
        self._vehicle_act = np.array(
            [need(mujoco.mjtObj.mjOBJ_ACTUATOR, TWIST_NAMES[d], "actuator") for d in dofs]
        )
        extra = [
            TWIST_NAMES[d]
            for d in range(6)
            if d not in dofs
            and mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, TWIST_NAMES[d]) >= 0
        ]
        if extra:
            raise WorldConfigError(
                f"model file {str(path)!r} actuates {extra}, which variant "
                f"{self.config.variant!r} does not"
            )
        self._site_names = {m.site(i).name: i for i in range(m.nsite)}

    # --- state --------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> None:
        """Back to the configured start; re-seed every stream (same seed: same run).

        Args:
            seed: new seed, or None to keep the World's seed.
        """
        if seed is not None:
            self.seed = int(seed)
        c = self.config
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[0:3] = c.vehicle_start
        d.qpos[3:7] = rpy_to_quat(*c.vehicle_rpy)
        d.qpos[self._arm_qpos] = c.q_start
        streams = [np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(6)]
        self._current = SeaCurrent(c.current, self.arm_dt, streams[0])
        self._tracking = TrackingError(c.tracking, self.vehicle_dofs, self.arm_dt, streams[1])
        self._encoders = Encoders(c.encoders, streams[2], 7)
        self._nav = Navigation(c.navigation, streams[3])
        self._vision = Vision(c.vision, self._mount_p, self._mount_r, streams[4], streams[5])
        m.opt.wind[:] = self._current.value
        self._tick = 0
        self._qdot_cmd = np.zeros(7)
        self._v_cmd = np.zeros(self.n_vehicle)
        self._integral = np.zeros(self.n_vehicle)
        self._arm_integral = np.zeros(7)
        mujoco.mj_forward(m, d)
        self._restart_sensors()

    def set_state(
        self,
        q: ArrayLike,
        vehicle_position: ArrayLike,
        vehicle_quat: ArrayLike,
        object_position: ArrayLike | None = None,
        *,
        qdot: ArrayLike | None = None,
        v: ArrayLike | None = None,
    ) -> None:
        """Place the robot (and the object) for a test; recompute kinematics (mj_forward).

        Velocities are zero unless given; the held commands are set to them (so the servos
        keep them) and the servo integral is cleared. Every sensor takes a fresh sample at
        the current time; the vision history (last accepted sample, odometry) is kept, as
        if the robot had moved there.

        Args:
            q: (7,) joint angles [rad].
            vehicle_position: (3,) [m], world NED.
            vehicle_quat: (4,) attitude (w, x, y, z) (normalized here).
            object_position: (3,) new object-frame origin [m], or None to keep it.
            qdot: (7,) joint rates [rad/s], default zero.
            v: (6,) vehicle body twist [m/s, rad/s], default zero.
        """
        m, d = self.model, self.data
        quat = np.asarray(vehicle_quat, dtype=float)
        quat = quat / np.linalg.norm(quat)
        d.qpos[0:3] = vehicle_position
        d.qpos[3:7] = quat
        d.qpos[self._arm_qpos] = q
        d.qvel[:] = 0.0
        twist = np.zeros(6) if v is None else np.asarray(v, dtype=float).reshape(6)
        d.qvel[0:3] = quat_to_mat(quat) @ twist[0:3]
        d.qvel[3:6] = twist[3:6]
        qd = np.zeros(7) if qdot is None else np.asarray(qdot, dtype=float).reshape(7)
        d.qvel[self._arm_dof] = qd
        d.qacc_warmstart[:] = 0.0
        if object_position is not None:
            m.body_pos[self._object_body] = np.asarray(object_position, dtype=float)
        self._qdot_cmd[:] = qd
        self._v_cmd[:] = twist[self._dof_idx]
        self._integral[:] = 0.0
        self._arm_integral[:] = 0.0
        d.ctrl[self._arm_ctrl] = qd
        d.ctrl[self._vehicle_act] = self._v_cmd
        mujoco.mj_forward(m, d)
        self._truth = None
        self._sample_sensors(True, True, True)

    # --- stepping -----------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return self._tick * self.arm_dt

    @property
    def ticks(self) -> int:
        """Arm periods since the last reset."""
        return self._tick

    def is_vehicle_tick(self) -> bool:
        """True when the control tick starting now is a vehicle tick (section 4.4)."""
        return self._tick % self._vehicle_every == 0

    def step(self, qdot_cmd: ArrayLike, v_cmd: ArrayLike | None = None) -> None:
        """Advance exactly one arm period.

        Args:
            qdot_cmd: (7,) arm joint-rate command [rad/s], held for this period.
            v_cmd: (n_vehicle,) vehicle body-twist command [m/s, rad/s] of the actuated
                components (``vehicle_dofs``); applied now and held until the next one.
                None keeps the held command.
        """
        qd = np.asarray(qdot_cmd, dtype=float)
        if qd.shape != (7,) or not np.isfinite(qd).all():
            raise ValueError(f"qdot_cmd must be 7 finite joint rates [rad/s], got {qdot_cmd!r}")
        if v_cmd is not None:
            vc = np.asarray(v_cmd, dtype=float)
            if vc.shape != (self.n_vehicle,) or not np.isfinite(vc).all():
                raise ValueError(
                    f"v_cmd must be {self.n_vehicle} finite body-twist components "
                    f"{[TWIST_NAMES[i] for i in self.vehicle_dofs]}, got {v_cmd!r}"
                )
            self._v_cmd[:] = vc
        m, d = self.model, self.data
        self._qdot_cmd[:] = qd
        if self._arm_ki > 0.0:
            ai = self._arm_integral
            ai += (qd - d.qvel[self._arm_dof]) * self.arm_dt
            np.clip(ai, -self._arm_int_limit, self._arm_int_limit, out=ai)
            d.ctrl[self._arm_ctrl] = qd + self._arm_ki * ai
        else:
            d.ctrl[self._arm_ctrl] = qd
        # vehicle servo: tracking error on the command, then the integral term (PI servo)
        v_ref = self._tracking.update(self._v_cmd)
        if self._ki_over_kv > 0.0:
            twist = self._twist()
            err = v_ref - twist[self._dof_idx]
            self._integral += err * self.arm_dt
            np.clip(self._integral, -self._int_limit, self._int_limit, out=self._integral)
            d.ctrl[self._vehicle_act] = v_ref + self._ki_over_kv * self._integral
        else:
            d.ctrl[self._vehicle_act] = v_ref
        mujoco.mj_step(m, d, nstep=self._substeps)
        # poses of the new state (mj_step leaves them one substep behind qpos); this does
        # not change the dynamics, which recompute everything from qpos and qvel.
        mujoco.mj_kinematics(m, d)
        self._tick += 1
        self._truth = None
        m.opt.wind[:] = self._current.update()
        k = self._tick
        self._sample_sensors(
            k % self._encoder_every == 0, k % self._nav_every == 0, k % self._vision_every == 0
        )

    def _twist(self) -> Array:
        """(6,) true body twist [u, v, w, p, q, r] of the vehicle (vehicle frame)."""
        d = self.data
        r = d.xmat[self._vehicle_body].reshape(3, 3)
        out = np.empty(6)
        out[0:3] = r.T @ d.qvel[0:3]
        out[3:6] = d.qvel[3:6]
        return out

    def _vehicle_pose(self) -> tuple[Array, Array]:
        d = self.data
        return d.xpos[self._vehicle_body], d.xmat[self._vehicle_body].reshape(3, 3)

    # --- sensing ------------------------------------------------------------------------

    def _view(self) -> tuple[Array, Array, bool, bool]:
        """True object pose in the camera frame and the view tests.

        Returns:
            (3,) object position and (3, 3) rotation in the camera frame, in_cone (the
            object centre within ``vision.half_angle`` of the optical axis, +z of site
            ``camera``), occluded (``mj_ray`` from the camera to the object centre, hull
            excluded, first hits a geom that is not the object).
        """
        d = self.data
        pc = d.site_xpos[self._camera_site]
        rc = d.site_xmat[self._camera_site].reshape(3, 3)
        po = d.xpos[self._object_body]
        ro = d.xmat[self._object_body].reshape(3, 3)
        delta = po - pc
        dist = float(np.linalg.norm(delta))
        p_co = rc.T @ delta
        r_co = rc.T @ ro
        in_cone = dist > 0.0 and p_co[2] >= self._cos_half * dist
        occluded = False
        if dist > 0.0:
            hit = mujoco.mj_ray(
                self.model, d, pc, delta / dist, None, 1, self._vehicle_body, self._geomid
            )
            g = int(self._geomid[0])
            if g >= 0 and 0.0 <= hit < dist:
                occluded = int(self.model.geom_bodyid[g]) != self._object_body
        return p_co, r_co, bool(in_cone), occluded

    def _restart_sensors(self) -> None:
        """Fresh samples after a reset; the vision prior is the true relative pose."""
        p, r = self._vehicle_pose()
        p_vo, r_vo = self._true_object_in_vehicle()
        self._vision.set_prior(p_vo, r_vo, p, r)
        self._truth = None
        self._nav_t = self.time
        self._sample_sensors(True, True, True)

    def _true_object_in_vehicle(self) -> tuple[Array, Array]:
        d = self.data
        p, r = self._vehicle_pose()
        po = d.xpos[self._object_body]
        ro = d.xmat[self._object_body].reshape(3, 3)
        return r.T @ (po - p), r.T @ ro

    def _sample_sensors(self, encoders: bool, nav: bool, vision: bool) -> None:
        d = self.data
        if encoders:
            self._encoders.sample(d.qpos[self._arm_qpos])
        if nav or vision:
            p, r = self._vehicle_pose()
        if nav:
            t = self.time
            self._vision.propagate(p, r, self._nav.v_noise, t - self._nav_t)
            self._nav_t = t
            quat = d.qpos[3:7] / np.linalg.norm(d.qpos[3:7])
            self._nav.sample(p, r, quat, self._twist())
        if vision:
            p_co, r_co, in_cone, occluded = self._view()
            self._vision.sample(self.time, p_co, r_co, in_cone, occluded, p, r)

    def estimate(self) -> Estimate:
        """What the sensors say now (held samples; see :mod:`scenarios.sensors`)."""
        p_vo, r_vo = self._vision.object_pose()
        return Estimate(
            time=self.time,
            q=self._encoders.q.copy(),
            vehicle_position=self._nav.position.copy(),
            vehicle_quat=self._nav.quat.copy(),
            v=self._nav.v.copy(),
            object_position=p_vo,
            object_rotation=r_vo,
            vision=self._vision.status,
            vision_age=self._vision.age(self.time),
        )

    def true_estimate(self) -> Estimate:
        """An Estimate from ground truth, without noise, holds or losses.

        ``vision`` is ``"ok"`` when the object is in the cone and unoccluded, else
        ``"outside"`` or ``"occluded"`` (geometry only; ``vision_age`` is 0).
        """
        t = self.truth()
        p, r = self._vehicle_pose()
        status = (
            "ok" if (t.in_cone and not t.occluded) else ("outside" if not t.in_cone else "occluded")
        )
        return Estimate(
            time=t.time,
            q=t.q,
            vehicle_position=t.vehicle_position,
            vehicle_quat=t.vehicle_quat,
            v=t.v,
            object_position=r.T @ (t.object_position - p),
            object_rotation=r.T @ t.object_rotation,
            vision=status,
            vision_age=0.0,
        )

    def truth(self) -> TrueState:
        """Ground truth now (cached until the next step; do not mutate its arrays)."""
        if self._truth is not None:
            return self._truth
        d = self.data
        _, _, in_cone, occluded = self._view()
        quat = d.qpos[3:7] / np.linalg.norm(d.qpos[3:7])
        self._truth = TrueState(
            time=self.time,
            q=d.qpos[self._arm_qpos].copy(),
            qdot=d.qvel[self._arm_dof].copy(),
            vehicle_position=d.qpos[0:3].copy(),
            vehicle_quat=quat,
            v=self._twist(),
            object_position=d.xpos[self._object_body].copy(),
            object_rotation=d.xmat[self._object_body].reshape(3, 3).copy(),
            ee_position=d.site_xpos[self._ee_site].copy(),
            ee_rotation=d.site_xmat[self._ee_site].reshape(3, 3).copy(),
            current=self._current.value.copy(),
            in_cone=in_cone,
            occluded=occluded,
        )
        return self._truth

    # --- queries ------------------------------------------------------------------------

    @property
    def vision_outcome(self) -> str:
        """Outcome of the latest vision sample: ``ok``, ``dropout``, ``outside``, ``occluded``.

        Tells why vision is lost when ``Estimate.vision`` is ``"odometry"`` or ``"none"``.
        """
        return self._vision.outcome

    @property
    def v_command(self) -> Array:
        """(n_vehicle,) vehicle command currently held [m/s, rad/s] (copy)."""
        return self._v_cmd.copy()

    @property
    def v_servo_reference(self) -> Array:
        """(n_vehicle,) servo reference after the tracking error, last tick (copy)."""
        return self._tracking.out.copy()

    def warnings(self) -> dict[str, int]:
        """MuJoCo warning counts since the last reset, by warning name (``mjWARN_*``)."""
        return {
            mujoco.mjtWarning(i).name: int(self.data.warning[i].number)
            for i in range(len(self.data.warning))
        }

    def joint_limits(self) -> tuple[Array, Array]:
        """(7,) lower and (7,) upper physical joint stops [rad] of q1..q7 (from the model)."""
        return self._arm_range[:, 0].copy(), self._arm_range[:, 1].copy()

    def site_pose(self, name: str) -> tuple[Array, Array]:
        """(3,) position [m] and (3, 3) rotation of a site in the world (copies).

        Raises:
            ValueError: unknown site name (the message lists the sites).
        """
        i = self._site_names.get(name)
        if i is None:
            raise ValueError(f"{name!r} is not a site; available: {', '.join(self._site_names)}")
        return self.data.site_xpos[i].copy(), self.data.site_xmat[i].reshape(3, 3).copy()

    _renderers: dict[tuple[int, int], mujoco.Renderer] | None = None  # by render(), by size

    def render(
        self, camera: str, width: int = 640, height: int = 480, *, shadows: bool = True
    ) -> NDArray[np.uint8]:
        """An RGB image of the current state seen from a camera of the model (offscreen).

        The first call of each image size creates a ``mujoco.Renderer`` (kept for later
        calls; the offscreen buffer of this world's model grows if needed). It needs an
        OpenGL context: the backend is chosen by the ``MUJOCO_GL`` environment variable
        (``egl`` or ``osmesa`` headless), read when ``mujoco`` is first imported;
        :func:`bench.render.select_gl_backend` sets it. Rendering only reads the state,
        so a rendered run is identical to an unrendered one.

        Args:
            camera: camera name, e.g. ``"overview"`` (environment) or ``"camera"`` (the
                vehicle's downward-looking camera).
            width: image width [px], >= 1.
            height: image height [px], >= 1.
            shadows: draw the lights' shadows (MuJoCo's ``mjRND_SHADOW``). Off, a
                640x480 frame renders about 2.3 times faster on the CPU (55 against
                128 ms measured with EGL on the 2-core benchmark machine).

        Returns:
            (height, width, 3) uint8 array.

        Raises:
            ValueError: unknown camera (the message lists the cameras) or a bad size.
            mujoco.FatalError, RuntimeError, ...: whatever MuJoCo raises when no OpenGL
                context can be created.
        """
        m = self.model
        cams = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(m.ncam)]
        if camera not in cams:
            raise ValueError(f"{camera!r} is not a camera; available: {', '.join(cams)}")
        width, height = int(width), int(height)
        if width < 1 or height < 1:
            raise ValueError(f"image size must be positive, got {width}x{height} px")
        if self._renderers is None:
            self._renderers = {}
        r = self._renderers.get((width, height))
        if r is None:
            m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
            m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
            r = self._renderers[width, height] = mujoco.Renderer(m, height=height, width=width)
        r.update_scene(self.data, camera=camera)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        return r.render()

    def forces(self) -> dict[str, Array]:
        """Generalized forces of the current state, for physics checks (copies).

        Keys: ``fluid`` (drag, MuJoCo's ``qfrc_fluid``), ``passive`` (``qfrc_passive``:
        fluid, gravcomp buoyancy, joint damping), ``bias`` (``qfrc_bias``: gravity and
        Coriolis), ``actuator`` (``qfrc_actuator``), each (nv,); the free joint's first
        three entries are world-frame forces [N], the next three body-frame moments about
        the vehicle origin [N m]. ``vehicle_actuator_force`` is the (n_vehicle,) force of
        each vehicle servo [N, N m].
        """
        d = self.data
        return {
            "fluid": d.qfrc_fluid.copy(),
            "passive": d.qfrc_passive.copy(),
            "bias": d.qfrc_bias.copy(),
            "actuator": d.qfrc_actuator.copy(),
            "vehicle_actuator_force": d.actuator_force[self._vehicle_act].copy(),
        }

    def mass_summary(self) -> dict[str, float]:
        """Robot mass [kg], buoyancy-carried mass [kg] (sum of gravcomp * mass), added mass."""
        m = self.model
        robot = [b for b in range(m.nbody) if b != 0 and b != self._object_body]
        mass = float(sum(m.body_mass[b] for b in robot))
        lift = float(sum(m.body_mass[b] * m.body_gravcomp[b] for b in robot))
        return {
            "mass": mass,
            "buoyancy_mass": lift,
            "added_mass": float(self.config.vehicle_servo.added_mass),
        }
