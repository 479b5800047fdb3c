"""Seeded disturbances of the world: sea current and vehicle velocity tracking error.

Both are driven by first-order Gauss-Markov processes (discrete Ornstein-Uhlenbeck), updated
once per arm period by the :class:`scenarios.world.World`. The time constants involved
(tens of seconds for the current, about a second for the tracking noise) are two to three
orders of magnitude longer than the arm period (10 ms), so updating at the arm rate
instead of at every physics substep changes nothing measurable and keeps ``World.step``
cheap. The update is the exact discretization of the continuous process, so the
statistics do not depend on the update period.

This module is pure numpy: it never calls MuJoCo (the World writes the current into
``model.opt.wind`` and the corrupted command into the servo ``ctrl``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class WorldConfigError(ValueError):
    """A world, sensor or disturbance setting that is invalid (the message names valid ones).

    Defined here, the lowest-level module of the world, and re-exported by
    :mod:`scenarios.world`.
    """


def check_nonnegative(owner: str, **values: float) -> None:
    """Raise WorldConfigError unless every value is a finite number >= 0."""
    for name, x in values.items():
        if not (isinstance(x, int | float) and math.isfinite(x) and x >= 0.0):
            raise WorldConfigError(f"{owner}.{name} must be a finite number >= 0, got {x!r}")


def check_positive(owner: str, **values: float) -> None:
    """Raise WorldConfigError unless every value is a finite number > 0."""
    for name, x in values.items():
        if not (isinstance(x, int | float) and math.isfinite(x) and x > 0.0):
            raise WorldConfigError(f"{owner}.{name} must be a finite number > 0, got {x!r}")


def check_bool(owner: str, **values: object) -> None:
    """Raise WorldConfigError unless every value is a bool."""
    for name, x in values.items():
        if not isinstance(x, bool):
            raise WorldConfigError(f"{owner}.{name} must be true or false, got {x!r}")


class GaussMarkov:
    """Vector first-order Gauss-Markov process x' = -x / tau + w, stationary std ``sigma``.

    Discretized exactly: ``x[k+1] = a x[k] + sigma sqrt(1 - a^2) n[k]``, ``a = exp(-dt/tau)``,
    ``n[k] ~ N(0, I)``. The initial state is drawn from the stationary distribution
    N(0, sigma^2), so the process is stationary from t = 0.

    Args:
        sigma: (d,) stationary standard deviation per component (0 switches it off).
        tau: correlation time [s], > 0.
        dt: update period [s], > 0.
        rng: generator owned by this process (one stream per disturbance).
    """

    def __init__(self, sigma: Array, tau: float, dt: float, rng: np.random.Generator) -> None:
        self.sigma = np.asarray(sigma, dtype=float).copy()
        self._a = math.exp(-dt / tau)
        self._b = self.sigma * math.sqrt(1.0 - self._a * self._a)
        self._rng = rng
        self.x = self.sigma * rng.standard_normal(self.sigma.shape[0])

    def update(self) -> Array:
        """Advance one period and return the state (the internal array; do not mutate)."""
        n = self._rng.standard_normal(self.sigma.shape[0])
        self.x *= self._a
        self.x += self._b * n
        return self.x


@dataclass(frozen=True)
class CurrentConfig:
    """Sea current: a mean plus a first-order Gauss-Markov variation per world axis.

    The current is the velocity of the water in the world (NED) frame; MuJoCo's fluid model
    subtracts it from every body's velocity (``model.opt.wind``), so a body drifting with
    it feels no drag. It is uniform in space (one value for the whole scene). The paper
    gives no figures for the Port Soller harbour (section 7.3); the defaults are a gentle
    harbour current, horizontal only.

    Attributes:
        enabled: False for still water (current exactly zero).
        mean_speed: horizontal mean speed [m/s], >= 0.
        direction: direction the water flows toward, as a heading [rad] (0 = north = +x,
            pi/2 = east = +y).
        sigma: stationary standard deviation of each horizontal component [m/s], >= 0.
        sigma_vertical: stationary standard deviation of the vertical component [m/s]
            (0: horizontal current, the default).
        tau: correlation time of the variation [s], > 0 (slowly varying).
    """

    enabled: bool = True
    mean_speed: float = 0.1
    direction: float = 0.5
    sigma: float = 0.03
    sigma_vertical: float = 0.0
    tau: float = 30.0

    def __post_init__(self) -> None:
        check_bool("current", enabled=self.enabled)
        check_nonnegative(
            "current",
            mean_speed=self.mean_speed,
            sigma=self.sigma,
            sigma_vertical=self.sigma_vertical,
        )
        check_positive("current", tau=self.tau)
        if not math.isfinite(self.direction):
            raise WorldConfigError(f"current.direction must be finite, got {self.direction!r}")

    @property
    def mean(self) -> Array:
        """(3,) mean current in the world frame [m/s]."""
        return np.array(
            [
                self.mean_speed * math.cos(self.direction),
                self.mean_speed * math.sin(self.direction),
                0.0,
            ]
        )


class SeaCurrent:
    """The sea current of one world (see :class:`CurrentConfig`).

    Args:
        config: current settings.
        dt: update period [s] (the arm period).
        rng: the current's own generator.
    """

    def __init__(self, config: CurrentConfig, dt: float, rng: np.random.Generator) -> None:
        self.config = config
        self.value = np.zeros(3)
        self._mean = config.mean
        sigma = np.array([config.sigma, config.sigma, config.sigma_vertical])
        self._process = GaussMarkov(sigma, config.tau, dt, rng)
        self._compute()

    def _compute(self) -> None:
        if self.config.enabled:
            np.add(self._mean, self._process.x, out=self.value)
        else:
            self.value[:] = 0.0

    def update(self) -> Array:
        """Advance one period; return the (3,) current in the world [m/s] (internal array)."""
        if self.config.enabled:
            self._process.update()
        self._compute()
        return self.value


@dataclass(frozen=True)
class TrackingErrorConfig:
    """Vehicle velocity tracking error, applied to the *commanded* body velocity.

    The reference reaching the vehicle's velocity servo is

        v_servo = (1 + s) * v_cmd + b + n(t)        (component-wise, actuated dofs)

    with ``s`` a scale error and ``b`` a bias, each drawn once per run (per reset) from
    N(0, sigma^2) per component, and ``n`` a first-order Gauss-Markov (coloured) noise. With
    the servo lag and saturation of the velocity actuators and the drag of the current,
    this makes the actual vehicle velocity differ from the command, as in the paper's
    fig. 16 (section 7.3). The paper gives no figures; the defaults are a few percent of
    scale error and a few cm/s of bias and noise (modelling notes).

    Attributes:
        enabled: False: the servo receives the command unchanged.
        scale_sigma: std of the per-run scale error s of each component [1].
        bias_sigma_linear: std of the per-run bias of surge, sway, heave [m/s].
        bias_sigma_angular: std of the per-run bias of roll, pitch, yaw rates [rad/s].
        noise_sigma_linear: stationary std of the coloured noise on surge, sway, heave [m/s].
        noise_sigma_angular: stationary std of the coloured noise on the rotation rates
            [rad/s].
        noise_tau: correlation time of the coloured noise [s], > 0.
    """

    enabled: bool = True
    scale_sigma: float = 0.03
    bias_sigma_linear: float = 0.01
    bias_sigma_angular: float = 0.005
    noise_sigma_linear: float = 0.02
    noise_sigma_angular: float = 0.01
    noise_tau: float = 1.0

    def __post_init__(self) -> None:
        check_bool("tracking", enabled=self.enabled)
        check_nonnegative(
            "tracking",
            scale_sigma=self.scale_sigma,
            bias_sigma_linear=self.bias_sigma_linear,
            bias_sigma_angular=self.bias_sigma_angular,
            noise_sigma_linear=self.noise_sigma_linear,
            noise_sigma_angular=self.noise_sigma_angular,
        )
        check_positive("tracking", noise_tau=self.noise_tau)


class TrackingError:
    """Corrupts the commanded body velocity of the actuated dofs (see TrackingErrorConfig).

    Args:
        config: tracking-error settings.
        dofs: indices of the actuated twist components (0..5: u, v, w, p, q, r).
        dt: update period [s] (the arm period).
        rng: the tracking error's own generator.
    """

    def __init__(
        self,
        config: TrackingErrorConfig,
        dofs: tuple[int, ...],
        dt: float,
        rng: np.random.Generator,
    ) -> None:
        self.config = config
        n = len(dofs)
        linear = np.array([d < 3 for d in dofs])
        bias_sigma = np.where(linear, config.bias_sigma_linear, config.bias_sigma_angular)
        noise_sigma = np.where(linear, config.noise_sigma_linear, config.noise_sigma_angular)
        # Draw order is fixed (scale, bias, then the noise process) for reproducibility.
        self.scale = 1.0 + config.scale_sigma * rng.standard_normal(n)
        self.bias = bias_sigma * rng.standard_normal(n)
        self._noise = GaussMarkov(noise_sigma, config.noise_tau, dt, rng)
        self.out = np.zeros(n)

    def update(self, v_cmd: Array) -> Array:
        """Advance the noise one period; return the (n,) servo reference (internal array)."""
        if not self.config.enabled:
            self.out[:] = v_cmd
            return self.out
        noise = self._noise.update()
        np.multiply(self.scale, v_cmd, out=self.out)
        self.out += self.bias
        self.out += noise
        return self.out
