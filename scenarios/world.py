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

Around this module: the configuration (:mod:`scenarios.world_config`, re-exported here),
the read-only queries the World inherits (:mod:`scenarios.world_queries`) and the
physical plausibility checks behind :meth:`World.health` (:mod:`scenarios.plausibility`).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from scenarios.disturbances import (
    CurrentConfig,
    SeaCurrent,
    TrackingError,
    TrackingErrorConfig,
    WorldConfigError,
)
from scenarios.plausibility import PlausibilityMonitor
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
from scenarios.state import TrueState
from scenarios.world_config import (
    ARM_JOINTS,
    DEFAULT_MODEL_DIR,
    INTEGRATOR_NAMES,
    TWIST_NAMES,
    VARIANTS,
    ArmServoConfig,
    VehicleServoConfig,
    WorldConfig,
)
from scenarios.world_queries import WorldQueries
from scenarios.world_sensing import WorldSensing, consecutive_index

Array = NDArray[np.float64]

__all__ = [
    "ARM_JOINTS",
    "DEFAULT_MODEL_DIR",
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
    "load_model",
]

INTEGRATORS: dict[str, int] = {
    "implicitfast": int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
    "euler": int(mujoco.mjtIntegrator.mjINT_EULER),
}
"""MuJoCo integrators a World may use (``WorldConfig.integrator``)."""
if tuple(INTEGRATORS) != INTEGRATOR_NAMES:  # one list of names, in world_config
    raise ImportError(f"INTEGRATORS {list(INTEGRATORS)} != INTEGRATOR_NAMES {INTEGRATOR_NAMES}")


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


def _real(cmd: ArrayLike, name: str) -> np.ndarray:
    """``cmd`` as a float array; a complex one is refused (numpy would drop its imaginary
    part with a warning only)."""
    a = np.asarray(cmd)
    if np.iscomplexobj(a):
        raise ValueError(f"{name} must be real [rad/s, m/s], got complex entries {cmd!r}")
    return np.asarray(a, dtype=float)


class World(WorldSensing, WorldQueries):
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

        self._setup_servos()
        # Fixed camera mount on the hull (vehicle frame).
        self._mount_p = m.site_pos[self._camera_site].copy()
        self._mount_r = quat_to_mat(m.site_quat[self._camera_site])
        self._cos_half = math.cos(c.vision.half_angle)

        self.data = mujoco.MjData(m)
        self._bind_views()
        self._vehicle_ctrl = consecutive_index(self._vehicle_act)
        self._geomid = np.zeros(1, dtype=np.int32)
        self._arm_ctrl = slice(int(self._arm_act[0]), int(self._arm_act[0]) + 7)
        if not np.array_equal(self._arm_act, np.arange(self._arm_act[0], self._arm_act[0] + 7)):
            raise WorldConfigError("arm actuators q1..q7 must be consecutive in the scene file")
        self._monitor = PlausibilityMonitor(
            self.data,
            c.physics_dt,
            ARM_JOINTS,
            [TWIST_NAMES[i] for i in self.vehicle_dofs],
            [i < 3 for i in self.vehicle_dofs],
        )
        self.seed = int(seed)
        self._truth: TrueState | None = None
        self._view_flags: tuple[bool, bool] | None = None
        self.reset()

    # --- construction helpers -----------------------------------------------------------

    def _setup_servos(self) -> None:
        """Gains and anti-windup clamps of the vehicle and arm PI servos (from the scene)."""
        c, m = self.config, self.model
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
        q0 = np.asarray(self.config.q_start)
        outside = [
            f"{ARM_JOINTS[i]} = {q0[i]:g} not in [{lo:g}, {hi:g}]"
            for i, (lo, hi) in enumerate(self._arm_range)
            if not lo <= q0[i] <= hi
        ]
        if outside:
            raise WorldConfigError(
                f"q_start is outside the joint stops of {str(path)!r}: " + "; ".join(outside)
            )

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
        self._monitor.reset()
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
        qd = _real(qdot_cmd, "qdot_cmd")
        if qd.shape != (7,) or not all(map(math.isfinite, qd.tolist())):
            raise ValueError(f"qdot_cmd must be 7 finite joint rates [rad/s], got {qdot_cmd!r}")
        if v_cmd is not None:
            vc = _real(v_cmd, "v_cmd")
            if vc.shape != (self.n_vehicle,) or not all(map(math.isfinite, vc.tolist())):
                raise ValueError(
                    f"v_cmd must be {self.n_vehicle} finite body-twist components "
                    f"{[TWIST_NAMES[i] for i in self.vehicle_dofs]}, got {v_cmd!r}"
                )
            self._v_cmd[:] = vc
        m, d, ctrl = self.model, self.data, self._ctrl
        self._qdot_cmd[:] = qd
        self._monitor.check_commands(self.time, qd, self._v_cmd)
        if self._arm_ki > 0.0:
            ai = self._arm_integral
            ai += (qd - self._qvel[self._arm_qdot_ix]) * self.arm_dt
            np.clip(ai, -self._arm_int_limit, self._arm_int_limit, out=ai)
            ctrl[self._arm_ctrl] = qd + self._arm_ki * ai
        else:
            ctrl[self._arm_ctrl] = qd
        # vehicle servo: tracking error on the command, then the integral term (PI servo)
        v_ref = self._tracking.update(self._v_cmd)
        if self._ki_over_kv > 0.0:
            twist = self._twist()
            err = v_ref - twist[self._dof_idx]
            self._integral += err * self.arm_dt
            np.clip(self._integral, -self._int_limit, self._int_limit, out=self._integral)
            ctrl[self._vehicle_ctrl] = v_ref + self._ki_over_kv * self._integral
        else:
            ctrl[self._vehicle_ctrl] = v_ref
        mujoco.mj_step(m, d, nstep=self._substeps)
        # poses of the new state (mj_step leaves them one substep behind qpos); this does
        # not change the dynamics, which recompute everything from qpos and qvel.
        mujoco.mj_kinematics(m, d)
        self._tick += 1
        self._truth = None
        self._wind[:] = self._current.update()
        k = self._tick
        self._sample_sensors(
            k % self._encoder_every == 0, k % self._nav_every == 0, k % self._vision_every == 0
        )

    def health(self) -> str:
        """Why this run is physically unsound, or ``""`` while it is sound.

        Checked since the last :meth:`reset` (see :mod:`scenarios.plausibility`): any
        MuJoCo warning (by kind), a reset of the simulation by MuJoCo, a non-finite
        ``qpos`` or ``qvel``, or a command received by :meth:`step` beyond the plausibility
        bounds (``MAX_QDOT`` rad/s per joint, ``MAX_V_LINEAR`` m/s and ``MAX_V_ANGULAR``
        rad/s per vehicle component). The first reason found is kept. Cheap (a few us):
        the harness calls it every tick and fails the run with the reason.
        """
        return self._monitor.check_state(self._tick * self._substeps * self.config.physics_dt)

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
