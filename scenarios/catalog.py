"""Scenario catalog and suites.

A :class:`Scenario` is a named, tagged set of overrides of the world configuration
(:class:`scenarios.world.WorldConfig`), of the objective parameters
(:class:`scenarios.objectives.ObjectiveParams`) and of the priority orderings, plus a
duration and, for randomized families, a seeded sampler. Suites are selections of
scenarios (dm_control style), never copies.

Every scenario's parameters live in one place: its entry below. Documented ranges
(``RANGES``) are checked before a run starts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.overrides import apply_overrides, flatten

SamplerFn = Callable[[np.random.Generator], dict[str, Any]]


class ScenarioError(ValueError):
    """An unknown scenario or suite, or a parameter outside its documented range."""


@dataclass(frozen=True)
class Scenario:
    """One benchmark scenario.

    Attributes:
        name: registry name.
        description: one line.
        tags: selection tags (``paper``, ``stress``, ``random``, ``continuity``, ...).
        duration: simulated time [s].
        world: overrides of ``WorldConfig`` (dotted or nested keys).
        objectives: overrides of ``ObjectiveParams``.
        priorities: overrides of the priority orderings (``centralized``, ``arm``,
            ``vehicle``: lists of level names), empty for the paper's section 4.5.
        sampler: for randomized families, draws extra world overrides from the run's seed.
        paper: the section of the paper this scenario reproduces, if any.
    """

    name: str
    description: str
    tags: tuple[str, ...]
    duration: float = 60.0
    world: Mapping[str, Any] = field(default_factory=dict)
    objectives: Mapping[str, Any] = field(default_factory=dict)
    priorities: Mapping[str, Any] = field(default_factory=dict)
    sampler: SamplerFn | None = None
    paper: str = ""

    def world_overrides(self, seed: int) -> dict[str, Any]:
        """World overrides for a run with ``seed`` (sampler drawn from that seed)."""
        over = flatten(self.world)
        if self.sampler is not None:
            over.update(flatten(self.sampler(np.random.default_rng([seed, 7919]))))
        return over

    def with_overrides(
        self,
        world: Mapping[str, Any] | None = None,
        objectives: Mapping[str, Any] | None = None,
        duration: float | None = None,
        priorities: Mapping[str, Any] | None = None,
    ) -> Scenario:
        """A copy with extra overrides (configuration files, ``--set``).

        ``priorities`` replaces whole orderings (``centralized``, ``arm``, ``vehicle``);
        orderings it does not name keep the scenario's.
        """
        return Scenario(
            name=self.name,
            description=self.description,
            tags=self.tags,
            duration=self.duration if duration is None else float(duration),
            world={**flatten(self.world), **flatten(world or {})},
            objectives={**flatten(self.objectives), **flatten(objectives or {})},
            priorities={**dict(self.priorities), **dict(priorities or {})},
            sampler=self.sampler,
            paper=self.paper,
        )

    def settings(self) -> dict[str, Any]:
        """JSON-friendly description (for hashing and the results sidecar)."""
        return {
            "name": self.name,
            "duration": self.duration,
            "world": flatten(self.world),
            "objectives": flatten(self.objectives),
            "priorities": dict(self.priorities),
            "sampler": None if self.sampler is None else self.sampler.__name__,
        }


# --- documented ranges of scenario parameters (checked before a run) -------------------

RANGES: dict[str, tuple[float, float]] = {
    "current.mean_speed": (0.0, 1.0),  # [m/s] sea current mean speed
    "current.sigma": (0.0, 0.5),  # [m/s] Gauss-Markov standard deviation
    "vision_rate": (0.1, 1000.0),  # [Hz]
    "arm_rate": (10.0, 1000.0),  # [Hz]
    "vehicle_rate": (1.0, 1000.0),  # [Hz]
}
WORKSPACE = ((-20.0, 20.0), (-20.0, 20.0), (0.5, 4.6))
"""World box the vehicle must start in [m] (x, y, z NED; above the sea floor at 4.815 m)."""


def _check_ranges(name: str, over: Mapping[str, Any]) -> None:
    for key, (lo, hi) in RANGES.items():
        if key in over:
            x = over[key]
            vals = x if isinstance(x, list | tuple) else [x]
            for val in vals:
                if not (isinstance(val, int | float) and lo <= float(val) <= hi):
                    raise ScenarioError(
                        f"scenario {name!r}: {key} = {x!r} is outside its documented range "
                        f"[{lo}, {hi}]"
                    )
    start = over.get("vehicle_start")
    if start is not None:
        for i, (lo, hi) in enumerate(WORKSPACE):
            if not lo <= float(start[i]) <= hi:
                raise ScenarioError(
                    f"scenario {name!r}: vehicle_start {tuple(start)} is outside the world "
                    f"(x in {WORKSPACE[0]}, y in {WORKSPACE[1]}, z in {WORKSPACE[2]} m)"
                )
    obj = over.get("object_position")
    if obj is not None:
        if not 4.6 <= float(obj[2]) <= 4.8:
            raise ScenarioError(
                f"scenario {name!r}: object_position z = {obj[2]} must rest on the sea floor "
                "(centre depth in [4.6, 4.8] m)"
            )
        vs = start if start is not None else (2.15, 1.0, 3.0)
        if math.dist(tuple(map(float, obj)), tuple(map(float, vs))) < 0.9:
            raise ScenarioError(
                f"scenario {name!r}: object_position {tuple(obj)} is inside the vehicle "
                f"(vehicle start {tuple(vs)}; keep at least 0.9 m between centres)"
            )


# --- the catalog ------------------------------------------------------------------------

START_POSTURE = (0.0, 1.1, 0.0, -1.7, 0.0, 0.6, 0.0)
"""Arm start posture [rad] of the paper-like scenarios: tool pointing straight down, grasp
frame 0.63 m ahead of and 1.64 m below the vehicle origin, manipulability 0.097 (above the
0.08 activation start, so alpha_mu = 0 at the start as in the paper's section 6)."""

IDEAL_SENSING: dict[str, Any] = {
    "q_start": START_POSTURE,
    "vision_rate": 100.0,
    "vision.ideal": True,
    "navigation.ideal": True,
    "current.enabled": False,
    "tracking.enabled": False,
}
"""Ideal vision (at the arm rate) and navigation (10 Hz), no disturbances: the paper's
simulation (section 6), where the only multi-rate effect is the 10 Hz vehicle feedback."""


def _random_start(rng: np.random.Generator) -> dict[str, Any]:
    """Random family: vehicle start and object placement within documented ranges.

    Object centre: x in [2.0, 3.0] m, y in [1.5, 2.5] m, resting on the floor (4.75 m),
    yaw in [-pi, pi]. Vehicle start: 0.6-1.2 m horizontally from the object in a random
    direction, depth 2.9-3.3 m, yaw in [-0.5, 0.5] rad.
    """
    ox, oy = rng.uniform(2.0, 3.0), rng.uniform(1.5, 2.5)
    r, ang = rng.uniform(0.6, 1.2), rng.uniform(-math.pi, math.pi)
    return {
        "object_position": (float(ox), float(oy), 4.75),
        "object_yaw": float(rng.uniform(-math.pi, math.pi)),
        "vehicle_start": (
            float(ox - r * math.cos(ang)),
            float(oy - r * math.sin(ang)),
            float(rng.uniform(2.9, 3.3)),
        ),
        "vehicle_rpy": (0.0, 0.0, float(rng.uniform(-0.5, 0.5))),
    }


SCENARIOS: dict[str, Scenario] = {}


def register_scenario(s: Scenario) -> Scenario:
    """Add a scenario to the catalog (name must be unique)."""
    if s.name in SCENARIOS:
        raise ValueError(f"scenario {s.name!r} registered twice")
    SCENARIOS[s.name] = s
    return s


register_scenario(
    Scenario(
        name="paper_sim",
        description="Section 6: 4-DOF vehicle, object at [2.5, 2, 4.75] m, start [2.15, 1, 3] m, "
        "60 s, ideal vision, no current",
        tags=("paper", "standard"),
        duration=60.0,
        world={**IDEAL_SENSING, "variant": "4dof"},
        paper="section 6",
    )
)
register_scenario(
    Scenario(
        name="pool",
        description="Section 7.2: vision at 2 Hz with noise and dropouts; occlusions do not "
        "stop the estimate (feature-rich pool floor)",
        tags=("paper", "standard"),
        duration=60.0,
        world={
            "variant": "4dof",
            "q_start": START_POSTURE,
            "vision.ideal": False,
            "vision.occlusion_blocks": False,
            "vision.on_loss": "hold",
            "navigation.ideal": False,
            "current.enabled": False,
            "tracking.enabled": False,
        },
        paper="section 7.2",
    )
)
register_scenario(
    Scenario(
        name="harbour",
        description="Section 7.3: sea current, vehicle velocity tracking error (fig. 16), "
        "vision lost under occlusion and replaced by odometry",
        tags=("paper", "standard"),
        duration=60.0,
        world={
            "variant": "4dof",
            "q_start": START_POSTURE,
            "vision.ideal": False,
            "vision.occlusion_blocks": True,
            "vision.on_loss": "odometry",
            "navigation.ideal": False,
            "current.enabled": True,
            "tracking.enabled": True,
        },
        paper="section 7.3",
    )
)
register_scenario(
    Scenario(
        name="joint_limits",
        description="Stress: joint 7 (wrist roll) starts inside its activation band (2.6 rad; "
        "band from 2.55 to the bound 2.75) and the grasp attitude (object yaw 3.0 rad) pushes "
        "it outward",
        tags=("stress", "standard"),
        duration=30.0,
        world={
            **IDEAL_SENSING,
            "q_start": (0.0, 1.1, 0.0, -1.7, 0.0, 0.6, 2.6),
            "object_yaw": 3.0,
        },
    )
)
register_scenario(
    Scenario(
        name="singular",
        description="Stress: the arm starts nearly stretched (elbow almost straight), "
        "manipulability near its bound",
        tags=("stress", "standard"),
        duration=30.0,
        world={**IDEAL_SENSING, "q_start": (0.0, 0.9, 0.0, -0.08, 0.0, 0.05, 0.0)},
    )
)
register_scenario(
    Scenario(
        name="conflict",
        description="Stress: object beyond reach while the camera objectives hold the vehicle "
        "back; higher priorities must hold and nothing may blow up",
        tags=("stress", "standard"),
        duration=30.0,
        world={**IDEAL_SENSING, "object_position": (4.4, 3.6, 4.75)},
    )
)
register_scenario(
    Scenario(
        name="six_dof",
        description="Stress: 6-DOF vehicle with the horizontal-attitude objective and an "
        "initial tilt of 0.2 rad roll, -0.15 rad pitch",
        tags=("stress", "standard"),
        duration=30.0,
        world={**IDEAL_SENSING, "variant": "6dof", "vehicle_rpy": (0.2, -0.15, 0.0)},
    )
)
register_scenario(
    Scenario(
        name="random",
        description="Randomized start poses and object placements (seeded; ranges in "
        "scenarios.catalog._random_start)",
        tags=("random", "standard"),
        duration=40.0,
        world={**IDEAL_SENSING},
        sampler=_random_start,
    )
)
for _hz in (50, 100, 200, 400):
    register_scenario(
        Scenario(
            name=f"continuity_{_hz}hz",
            description=f"paper_sim with ideal sensing at the control rate and the arm controlled "
            f"at {_hz} Hz (vehicle at 10 Hz; physics at 400 Hz so every rate divides it)",
            tags=("continuity",),
            duration=60.0,
            world={
                **IDEAL_SENSING,
                "physics_dt": 0.0025,
                "arm_rate": float(_hz),
                "encoder_rate": float(_hz),
                "nav_rate": float(_hz),
                "vision_rate": float(_hz),
            },
        )
    )
register_scenario(
    Scenario(
        name="smoke_paper",
        description="paper_sim for 3 s (tests)",
        tags=("smoke",),
        duration=3.0,
        world={**IDEAL_SENSING},
    )
)
register_scenario(
    Scenario(
        name="smoke_harbour",
        description="harbour for 3 s (tests)",
        tags=("smoke",),
        duration=3.0,
        world={
            "q_start": START_POSTURE,
            "vision.ideal": False,
            "vision.on_loss": "odometry",
            "navigation.ideal": False,
            "current.enabled": True,
            "tracking.enabled": True,
        },
    )
)


@dataclass(frozen=True)
class Suite:
    """A named selection of scenarios with default seeds.

    Attributes:
        name: suite name.
        description: one line.
        scenarios: scenario names, in report order.
        seeds: default number of seeds per (scenario, method).
        methods: default methods (empty: every available method).
    """

    name: str
    description: str
    scenarios: tuple[str, ...]
    seeds: int = 1
    methods: tuple[str, ...] = ()


COMPARED_METHODS: tuple[str, ...] = (
    "simetti",
    "simetti_dp",
    "classical",
    "cascade_qp.proxsuite",
    "cascade_qp.osqp",
    "cascade_qp.cvxpy",
    "hqp_daqp",
    "weighted_qp",
)
"""The methods the committed suites compare: one entry per method, without the aliases
(``cascade_qp``) and numpy reference back-ends (``simetti.numpy``, ``simetti_dp.numpy``)
that compute the same commands."""

FAST_METHODS: tuple[str, ...] = tuple(m for m in COMPARED_METHODS if m != "cascade_qp.cvxpy")
"""The rate sweep of the continuity suite runs 45,000 control ticks per method; the cvxpy
cascade (the modelling reference, about 10-30 ms a tick, same solution as the proxsuite and
OSQP cascades to solver tolerance) is left out of it by default."""


def _tagged(tag: str) -> tuple[str, ...]:
    return tuple(n for n, s in SCENARIOS.items() if tag in s.tags)


SUITES: dict[str, Suite] = {
    "smoke": Suite("smoke", "a few seconds each, used by the tests", _tagged("smoke")),
    "paper": Suite(
        "paper",
        "the paper's three trials (sections 6, 7.2, 7.3)",
        _tagged("paper"),
        methods=COMPARED_METHODS,
    ),
    "standard": Suite(
        "standard",
        "every scenario, 3 seeds",
        _tagged("standard"),
        seeds=3,
        methods=COMPARED_METHODS,
    ),
    "continuity": Suite(
        "continuity",
        "paper_sim at 50, 100, 200 and 400 Hz control with ideal sensing",
        _tagged("continuity"),
        methods=FAST_METHODS,
    ),
    "montecarlo": Suite(
        "montecarlo", "the random family, 50 seeds", ("random",), seeds=50, methods=FAST_METHODS
    ),
}


def get_scenario(name: str) -> Scenario:
    """Look up a scenario; unknown names list the valid ones."""
    if name not in SCENARIOS:
        raise ScenarioError(f"{name!r} is not a scenario; available: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


def get_suite(name: str) -> Suite:
    """Look up a suite; unknown names list the valid ones."""
    if name not in SUITES:
        raise ScenarioError(f"{name!r} is not a suite; available: {', '.join(SUITES)}")
    return SUITES[name]


def build_configs(scenario: Scenario, seed: int) -> tuple[Any, Any, Any]:
    """(WorldConfig, ObjectiveParams, Priorities) of a run, validated before it starts."""
    from scenarios.objectives import ObjectiveParams
    from scenarios.priorities import Priorities
    from scenarios.world import WorldConfig

    over = scenario.world_overrides(seed)
    _check_ranges(scenario.name, over)
    wcfg = apply_overrides(WorldConfig(), over, "world")
    params = apply_overrides(ObjectiveParams(), flatten(scenario.objectives), "objectives")
    prio = Priorities.from_config(dict(scenario.priorities) or None, wcfg.variant)
    return wcfg, params, prio
