"""Sensor models of the world: joint encoders, navigation, vision with odometry fallback.

Each sensor has its own rate (``WorldConfig.*_rate``, sampled on control ticks), its own
seeded generator, and a switch to ideal. The World samples the ground truth and hands it to
these models; they add noise, drop samples and keep what the controller is allowed to know
between samples (zero-order hold). This module is pure numpy: it never calls MuJoCo (the
World does the geometric tests, the view cone and the ``mj_ray`` occlusion test).

Conventions (as in :mod:`scenarios.state`): world NED, vehicle frame x forward / y starboard
/ z down, quaternions (w, x, y, z) rotating vehicle-frame vectors into the world, body
twist [u, v, w, p, q, r] in the vehicle frame [m/s, rad/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from scenarios.config_fields import choice, flag, number, validate_fields
from scenarios.disturbances import WorldConfigError

Array = NDArray[np.float64]

LOSS_MODES: tuple[str, ...] = ("hold", "odometry")
"""What the object estimate does while vision is lost (``VisionConfig.on_loss``)."""

VISION_OUTCOMES: tuple[str, ...] = ("ok", "dropout", "outside", "occluded")
"""Outcome of one vision sample (the reason a sample was not accepted)."""


# --- rotations (numpy, no MuJoCo) ------------------------------------------------------

_I3 = np.eye(3)
_I3.flags.writeable = False  # the identity the functions below add to (never written)


def quat_to_mat(q: Array) -> Array:
    """(3, 3) rotation matrix of a unit quaternion (w, x, y, z) (normalized here)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def mat_to_quat(r: Array) -> Array:
    """(4,) unit quaternion (w, x, y, z), w >= 0, of a (3, 3) rotation matrix (Shepperd)."""
    t = r[0, 0] + r[1, 1] + r[2, 2]
    if t > max(r[0, 0], r[1, 1], r[2, 2]):
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        s = 2.0 * math.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2]))
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] >= r[2, 2]:
        s = 2.0 * math.sqrt(max(0.0, 1.0 + r[1, 1] - r[0, 0] - r[2, 2]))
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(max(0.0, 1.0 + r[2, 2] - r[0, 0] - r[1, 1]))
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    out = np.array(q)
    out /= np.linalg.norm(out)
    return -out if out[0] < 0.0 else out


def so3_exp(phi: Array) -> Array:
    """(3, 3) rotation exp([phi]x) of a rotation vector phi [rad] (Rodrigues)."""
    th = math.sqrt(float(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]))
    k = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if th < 1e-8:
        return _I3 + k + 0.5 * (k @ k)
    return _I3 + (math.sin(th) / th) * k + ((1.0 - math.cos(th)) / (th * th)) * (k @ k)


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> Array:
    """(4,) quaternion (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll) [rad] (ZYX, marine)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


# --- configuration ----------------------------------------------------------------------


@dataclass(frozen=True)
class EncoderConfig:
    """Arm joint encoders (rate: ``WorldConfig.encoder_rate``, 100 Hz as the arm loop).

    Default ideal: the paper reports no encoder error, and joint encoders of electric arms
    are precise to well below the other error sources.

    Each field is declared below with its unit, valid range and meaning.
    """

    noise_sigma: float = number(0.0, 0.0, 0.1, "rad", "white Gaussian noise per sample (0: none)")
    resolution: float = number(
        0.0, 0.0, 0.1, "rad", "quantization step (0: none), e.g. 2 pi / 2**16"
    )

    def __post_init__(self) -> None:
        validate_fields(self, "encoders", WorldConfigError)

    @property
    def ideal(self) -> bool:
        """True when the encoders return the exact joint angles."""
        return self.noise_sigma == 0.0 and self.resolution == 0.0


@dataclass(frozen=True)
class NavigationConfig:
    """Navigation: vehicle pose and body velocity (rate ``WorldConfig.nav_rate``, 10 Hz).

    Each sample is the truth plus white Gaussian noise (a navigation filter's output error),
    held until the next sample. The paper gives no figures (TRIDENT used a DVL, gyroscopes
    and the navigation filter of the Girona 500); the defaults are typical of a DVL/AHRS
    navigation in a pool or harbour.

    Each field is declared below with its unit, valid range and meaning.
    """

    ideal: bool = flag(False, "True: exact samples (no noise)")
    position_sigma: float = number(0.02, 0.0, 1.0, "m", "noise of each position component")
    attitude_sigma: float = number(
        math.radians(0.2),
        0.0,
        0.5,
        "rad",
        "noise of each component of the attitude error rotation vector (vehicle frame)",
    )
    velocity_sigma: float = number(
        0.005, 0.0, 0.5, "m/s", "DVL noise of each linear body-velocity component"
    )
    gyro_sigma: float = number(
        0.002, 0.0, 0.5, "rad/s", "gyroscope noise of each angular body-velocity component"
    )

    def __post_init__(self) -> None:
        validate_fields(self, "navigation", WorldConfigError)


@dataclass(frozen=True)
class VisionConfig:
    """Vision: object pose in the camera frame (rate ``WorldConfig.vision_rate``, 2 Hz).

    Analytic (no rendering): at each vision tick the sample is lost when the object centre
    is outside the view cone, when a robot geom blocks the camera-object line of sight (if
    ``occlusion_blocks``), or at random (dropout); otherwise it is the true pose plus noise.
    The object estimate in the vehicle frame is the camera mount (fixed on the hull, known)
    composed with the measurement, held between samples (the 2 Hz steps of the paper's
    fig. 15, section 7.3). While vision is lost the estimate is held (``"hold"``: pool trial,
    section 7.2) or propagated by the vehicle's odometry (``"odometry"``: harbour trial,
    section 7.3, DVL and gyroscope integration).

    ``occlusion_blocks`` True models the harbour (an arm occlusion loses the sample, section
    7.3); False the pool, whose feature-rich floor lets the pose estimator cope with
    occlusions (section 7.2). Each field is declared below with its unit, valid range and
    meaning.
    """

    ideal: bool = flag(
        False, "True: every sample is exact and accepted (no noise, cone, occlusion or dropout)"
    )
    position_sigma: float = number(
        0.01, 0.0, 1.0, "m", "noise of each position component of the measurement (section 7)"
    )
    rotation_sigma: float = number(
        math.radians(1.0),
        0.0,
        0.5,
        "rad",
        "noise of each component of the attitude error rotation vector",
    )
    dropout_probability: float = number(
        0.05, 0.0, 1.0, "1", "probability that a sample is lost at random"
    )
    half_angle: float = number(
        math.radians(40.0),
        0.0,
        math.pi / 2,
        "rad",
        "half-angle of the view cone around the optical axis (+z of site camera)",
        lo_open=True,
    )
    occlusion_blocks: bool = flag(True, "True: an arm occlusion loses the sample")
    on_loss: str = choice(
        "hold", LOSS_MODES, "estimate while vision is lost: held, or propagated by odometry"
    )

    def __post_init__(self) -> None:
        validate_fields(self, "vision", WorldConfigError)


# --- sensor models ------------------------------------------------------------------------


class Encoders:
    """Joint encoders: truth + noise, then quantization; held between samples.

    Args:
        config: encoder settings.
        rng: the encoders' own generator.
        n: number of joints.
    """

    def __init__(self, config: EncoderConfig, rng: np.random.Generator, n: int = 7) -> None:
        self.config = config
        self._rng = rng
        self.q = np.zeros(n)

    def sample(self, q: Array) -> None:
        """Take a sample of the (n,) true joint angles [rad]."""
        c = self.config
        self.q[:] = q
        if c.noise_sigma > 0.0:
            self.q += c.noise_sigma * self._rng.standard_normal(self.q.shape[0])
        if c.resolution > 0.0:
            np.round(self.q / c.resolution, out=self.q)
            self.q *= c.resolution


class Navigation:
    """Navigation samples: pose and body twist with white noise, held between samples.

    Attributes:
        position: (3,) held vehicle position [m].
        quat: (4,) held attitude (w, x, y, z).
        v: (6,) held body twist [m/s, rad/s].
        v_noise: (6,) noise of the held twist (used for the odometry error).

    Args:
        config: navigation settings.
        rng: navigation's own generator.
    """

    def __init__(self, config: NavigationConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self.position = np.zeros(3)
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.v = np.zeros(6)
        self.v_noise = np.zeros(6)
        c = config
        zero = c.ideal
        self._sig = (
            np.zeros(12)
            if zero
            else np.repeat([c.position_sigma, c.attitude_sigma, c.velocity_sigma, c.gyro_sigma], 3)
        )
        self._noisy = bool(self._sig.any())

    def sample(self, position: Array, rotation: Array, quat: Array, twist: Array) -> None:
        """Take a sample of the true pose ((3,), (3, 3) and (4,)) and (6,) body twist."""
        if not self._noisy:
            self.position[:] = position
            self.quat[:] = quat
            self.v[:] = twist
            return
        n = self._sig * self._rng.standard_normal(12)
        self.position[:] = position + n[0:3]
        self.quat[:] = mat_to_quat(rotation @ so3_exp(n[3:6]))
        self.v_noise[:] = n[6:12]
        self.v[:] = twist + self.v_noise


class Vision:
    """Vision samples and the object estimate in the vehicle frame (see VisionConfig).

    The estimate after an accepted sample is ``T_vo = T_vc T_co`` with ``T_vc`` the fixed
    camera mount and ``T_co`` the measurement. Odometry keeps ``T_acc``, the pose of the
    current vehicle frame in the vehicle frame of the last accepted sample; while vision is
    lost in ``"odometry"`` mode the estimate is ``T_acc^-1 T_vo``. ``T_acc`` is updated at
    every navigation tick by the vehicle's motion since the previous one (what a DVL and
    gyroscope integrated at their internal rate measure), composed with the error of
    integrating the held navigation velocity noise over that period,
    ``exp(n_v dt)``; with noise off, the propagation is exact.

    Args:
        config: vision settings.
        mount_position: (3,) camera-site position in the vehicle frame [m].
        mount_rotation: (3, 3) camera-site rotation in the vehicle frame.
        rng_noise: generator of the measurement noise.
        rng_dropout: generator of the random dropouts (a separate stream, so changing
            the dropout probability leaves the noise sequence unchanged).
    """

    def __init__(
        self,
        config: VisionConfig,
        mount_position: Array,
        mount_rotation: Array,
        rng_noise: np.random.Generator,
        rng_dropout: np.random.Generator,
    ) -> None:
        self.config = config
        self._p_vc = np.asarray(mount_position, dtype=float).copy()
        self._r_vc = np.asarray(mount_rotation, dtype=float).copy()
        self._rng_noise = rng_noise
        self._rng_drop = rng_dropout
        self.status = "none"
        self.outcome = "none"
        self.received = False
        self.t_last = -math.inf
        self._p_vo = np.zeros(3)
        self._r_vo = np.eye(3)
        self._acc_p = np.zeros(3)
        self._acc_r = np.eye(3)
        self._last_p = np.zeros(3)
        self._last_r = np.eye(3)
        self._propagating = False

    def set_prior(
        self, p_vo: Array, r_vo: Array, vehicle_position: Array, vehicle_rotation: Array
    ) -> None:
        """Start from a prior object pose in the vehicle frame (status ``"none"``).

        The prior plays the role of the mission's initial object estimate until the first
        accepted sample; it is propagated by odometry in ``"odometry"`` mode.
        """
        self._p_vo[:] = p_vo
        self._r_vo[:] = r_vo
        self._reset_odometry(vehicle_position, vehicle_rotation)
        self.received = False
        self.status = "none"
        self.outcome = "none"
        self.t_last = -math.inf
        self._propagating = self.config.on_loss == "odometry"

    def _reset_odometry(self, p: Array, r: Array) -> None:
        self._acc_p[:] = 0.0
        self._acc_r[:] = _I3
        self._last_p[:] = p
        self._last_r[:] = r

    def propagate(self, p: Array, r: Array, v_noise: Array, dt: float) -> None:
        """Odometry update at a navigation tick.

        Args:
            p: (3,) true vehicle position now [m] (world).
            r: (3, 3) true vehicle rotation now.
            v_noise: (6,) noise of the navigation twist held over the period just ended.
            dt: length of that period [s].
        """
        # increment = T_last^-1 T_now, in the previous vehicle frame
        inc_r = self._last_r.T @ r
        inc_p = self._last_r.T @ (p - self._last_p)
        if v_noise.any():
            inc_p = inc_p + inc_r @ (v_noise[0:3] * dt)
            inc_r = inc_r @ so3_exp(v_noise[3:6] * dt)
        self._acc_p += self._acc_r @ inc_p
        self._acc_r = self._acc_r @ inc_r
        self._last_p[:] = p
        self._last_r[:] = r

    def sample(
        self,
        time: float,
        p_co: Array,
        r_co: Array,
        in_cone: bool,
        occluded: bool,
        vehicle_position: Array,
        vehicle_rotation: Array,
    ) -> str:
        """Take a vision sample; return its outcome (one of :data:`VISION_OUTCOMES`).

        Args:
            time: simulation time [s].
            p_co: (3,) true object position in the camera frame [m].
            r_co: (3, 3) true object rotation in the camera frame.
            in_cone: the object centre is inside the view cone.
            occluded: a robot geom blocks the line of sight.
            vehicle_position: (3,) true vehicle position [m] (odometry reference).
            vehicle_rotation: (3, 3) true vehicle rotation (odometry reference).
        """
        c = self.config
        # Both streams are drawn at every sample, whatever the outcome, so that the
        # random sequence does not depend on the geometry of the run.
        u = float(self._rng_drop.random())
        n = self._rng_noise.standard_normal(6)
        if c.ideal:
            outcome = "ok"
        elif not in_cone:
            outcome = "outside"
        elif c.occlusion_blocks and occluded:
            outcome = "occluded"
        elif u < c.dropout_probability:
            outcome = "dropout"
        else:
            outcome = "ok"
        self.outcome = outcome
        if outcome == "ok":
            p_meas = np.asarray(p_co, dtype=float)
            r_meas = np.asarray(r_co, dtype=float)
            if not c.ideal:
                p_meas = p_meas + c.position_sigma * n[0:3]
                r_meas = r_meas @ so3_exp(c.rotation_sigma * n[3:6])
            self._p_vo[:] = self._p_vc + self._r_vc @ p_meas
            self._r_vo[:] = self._r_vc @ r_meas
            self._reset_odometry(vehicle_position, vehicle_rotation)
            self.received = True
            self.t_last = time
            self.status = "ok"
            self._propagating = False
        else:
            self._propagating = c.on_loss == "odometry"
            if not self.received:
                self.status = "none"
            elif self._propagating:
                self.status = "odometry"
            else:
                self.status = outcome
        return outcome

    def object_pose(self) -> tuple[Array, Array]:
        """(3,) position and (3, 3) rotation of the object in the vehicle frame (new arrays)."""
        if not self._propagating:
            return self._p_vo.copy(), self._r_vo.copy()
        rt = self._acc_r.T
        return rt @ (self._p_vo - self._acc_p), rt @ self._r_vo

    def age(self, time: float) -> float:
        """Time since the last accepted sample [s] (inf if none)."""
        return time - self.t_last if self.received else math.inf
