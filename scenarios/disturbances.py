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

from scenarios.config_fields import flag, number, validate_fields

Array = NDArray[np.float64]


class WorldConfigError(ValueError):
    """A world, sensor or disturbance setting that is invalid (the message names valid ones).

    Defined here, the lowest-level module of the world, and re-exported by
    :mod:`scenarios.world`.
    """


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
        self._n = np.empty(self.sigma.shape[0])  # the draw's buffer (the same stream)

    def update(self) -> Array:
        """Advance one period and return the state (the internal array; do not mutate)."""
        n = self._rng.standard_normal(out=self._n)
        n *= self._b
        self.x *= self._a
        self.x += n
        return self.x


@dataclass(frozen=True)
class CurrentConfig:
    """Sea current: a mean plus a first-order Gauss-Markov variation per world axis.

    The current is the velocity of the water in the world (NED) frame; MuJoCo's fluid model
    subtracts it from every body's velocity (``model.opt.wind``), so a body drifting with
    it feels no drag. It is uniform in space (one value for the whole scene). The paper
    gives no figures for the Port Soller harbour (section 7.3); the defaults are a gentle
    harbour current, horizontal only.

    Each field is declared below with its unit, valid range and meaning (one place; see
    :func:`scenarios.config_fields.describe_fields`).
    """

    enabled: bool = flag(True, "False for still water (current exactly zero)")
    mean_speed: float = number(0.1, 0.0, 1.0, "m/s", "horizontal mean speed")
    direction: float = number(
        0.5, -2 * math.pi, 2 * math.pi, "rad", "heading the water flows toward (0 = north = +x)"
    )
    sigma: float = number(
        0.03, 0.0, 0.5, "m/s", "stationary std of each horizontal component of the variation"
    )
    sigma_vertical: float = number(
        0.0, 0.0, 0.5, "m/s", "stationary std of the vertical component (0: horizontal current)"
    )
    tau: float = number(30.0, 0.0, 3600.0, "s", "correlation time of the variation", lo_open=True)

    def __post_init__(self) -> None:
        validate_fields(self, "current", WorldConfigError)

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

    Each field is declared below with its unit, valid range and meaning.
    """

    enabled: bool = flag(True, "False: the servo receives the command unchanged")
    scale_sigma: float = number(0.03, 0.0, 0.5, "1", "std of the per-run scale error s")
    bias_sigma_linear: float = number(
        0.01, 0.0, 0.5, "m/s", "std of the per-run bias of surge, sway, heave"
    )
    bias_sigma_angular: float = number(
        0.005, 0.0, 0.5, "rad/s", "std of the per-run bias of roll, pitch, yaw rates"
    )
    noise_sigma_linear: float = number(
        0.02, 0.0, 0.5, "m/s", "stationary std of the coloured noise on surge, sway, heave"
    )
    noise_sigma_angular: float = number(
        0.01, 0.0, 0.5, "rad/s", "stationary std of the coloured noise on the rotation rates"
    )
    noise_tau: float = number(
        1.0, 0.0, 3600.0, "s", "correlation time of the coloured noise", lo_open=True
    )

    def __post_init__(self) -> None:
        validate_fields(self, "tracking", WorldConfigError)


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
