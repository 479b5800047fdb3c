"""Scenario catalog and suites, registered with the framework (``bench.registry``).

A :class:`Scenario` is a named, tagged set of overrides of the world configuration
(:class:`scenarios.world.WorldConfig`), of the objective parameters
(:class:`scenarios.objectives.ObjectiveParams`) and of the priority orderings, plus a
duration and, for randomized families, a seeded sampler. :meth:`Scenario.resolve` turns it
into a validated, picklable :class:`scenarios.episode.UvmsRun` for one run. Suites are
selections of scenarios and methods by tag (dm_control style), never copies.

Every scenario's parameters live in one place: its entry below; every range lives in the
config dataclasses' field metadata (:mod:`scenarios.config_fields`). Adding a scenario is one
``register_scenario(Scenario(...))`` call in a plug-in module.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import scenarios.paper_claims  # noqa: F401  (registers the report's reproduction section)
from bench import registry
from bench.overrides import OverrideError, apply_overrides, flatten
from bench.scenario import ScenarioPlugin, Suite
from scenarios.world_config import WORKSPACE as _WORLD_BOX

SamplerFn = Callable[[np.random.Generator], dict[str, Any]]


class ScenarioError(ValueError):
    """An unknown scenario or suite, or a parameter outside its documented range."""


@dataclass(frozen=True)
class Scenario(ScenarioPlugin):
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
        actions: the action schedule of a mission with action changes
            (:class:`scenarios.actions.ActionSchedule`), None for one action throughout.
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
    actions: Any = None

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
            actions=self.actions,
        )

    def resolve(
        self,
        seed: int,
        world: Mapping[str, Any] | None = None,
        objectives: Mapping[str, Any] | None = None,
        priorities: Mapping[str, Any] | None = None,
        duration: float | None = None,
    ) -> Any:
        """The validated, picklable configuration of one run (:class:`UvmsRun`).

        Raises:
            ScenarioError: a parameter outside its documented range or an unknown key.
        """
        from scenarios.episode import UvmsRun

        sc = self.with_overrides(world, objectives, duration, priorities)
        try:
            wcfg, params, prio = build_configs(sc, seed)
            if sc.actions is not None:
                from scenarios.priorities import LEVEL_OBJECTIVES

                sc.actions.check(prio.level_names(), LEVEL_OBJECTIVES)
        except ScenarioError:
            raise
        except (ValueError, TypeError) as exc:
            raise ScenarioError(str(exc)) from exc
        return UvmsRun(
            name=self.name,
            duration=float(sc.duration),
            world=wcfg,
            objectives=params,
            priorities=prio,
            description={**sc.settings(), "world": sc.world_overrides(seed)},
            actions=sc.actions,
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
            **({} if self.actions is None else {"actions": self.actions.settings()}),
        }


WORKSPACE = _WORLD_BOX
"""World box the vehicle must start in [m] (x, y, z NED; above the sea floor at 4.815 m);
the range lives in ``WorldConfig.vehicle_start``'s field metadata."""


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
"""This catalog's scenarios (also registered with ``bench.registry``)."""


def register_scenario(s: Scenario) -> Scenario:
    """Add a scenario to the catalog and the framework's registry (names are unique)."""
    if s.name in SCENARIOS:
        raise ValueError(f"scenario {s.name!r} registered twice")
    registry.register_scenario(s)
    SCENARIOS[s.name] = s
    return s


register_scenario(
    Scenario(
        name="paper_sim",
        description="Section 6: 4-DOF vehicle, object at [2.5, 2, 4.75] m, start [2.15, 1, 3] m, "
        "60 s, ideal vision, no current",
        tags=("paper", "standard", "figures", "perf"),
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
        tags=("paper", "standard", "perf_world"),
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
            # the committed sweep: 50 and 200 Hz (a factor 4); continuity_full adds 100, 400
            tags=("continuity", "continuity_full") if _hz in (50, 200) else ("continuity_full",),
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
CAMERA_LEVELS = ("camera_distance", "camera_height_lower", "camera_height_upper", "camera_centring")
"""The camera-keeping levels (eqs. 7-9): in force while the object must stay in view."""


def transition_mission(
    approach: tuple[float, float, float] = (-0.6, -0.6, -1.75),
    retreat: tuple[float, float, float] = (-0.6, -0.6, -2.55),
    arrive_tol: float = 0.05,
    grasp_pos_tol: float = 0.03,
    grasp_rot_tol: float = 0.1,
    timeout: float = 20.0,
) -> Any:
    """Approach with the vehicle, grasp with the arm, retreat (:mod:`scenarios.actions`).

    Args:
        approach: vehicle target of the approach, offset from the box centre (world NED)
            [m]: where ``paper_sim``'s vehicle settles at its grasp (-0.51, -0.53, -1.74 m
            with ``simetti``), a little further back, so the grasp needs the arm.
        retreat: vehicle target of the retreat [m]: 0.8 m above the approach point, past
            the camera-height bound (1.5 m), so the camera levels leave with the grasp.
        arrive_tol: vehicle within this of its target completes approach and retreat [m].
        grasp_pos_tol, grasp_rot_tol: end-effector errors that complete the grasp [m, rad]
            (the estimate's; the metrics' reach tolerances are 0.02 m and 0.05 rad).
        timeout: each action gives up after this long [s].
    """
    from scenarios.actions import Action, ActionSchedule, Trigger

    return ActionSchedule(
        actions=(
            Action(
                "approach",
                (*CAMERA_LEVELS, "vehicle_approach"),
                Trigger("below", below=(("vehicle_approach", arrive_tol),)),
                timeout,
            ),
            Action(
                "grasp",
                (*CAMERA_LEVELS, "ee_position", "ee_attitude"),
                Trigger(
                    "below", below=(("ee_position", grasp_pos_tol), ("ee_attitude", grasp_rot_tol))
                ),
                timeout,
            ),
            Action(
                "retreat",
                ("vehicle_retreat",),
                Trigger("below", below=(("vehicle_retreat", arrive_tol),)),
                timeout,
            ),
        ),
        vehicle_targets={"vehicle_approach": approach, "vehicle_retreat": retreat},
    )


register_scenario(
    Scenario(
        name="transitions",
        description="Action changes mid-run: approach with the vehicle (vehicle position on, "
        "end-effector off), grasp with the arm (end-effector on, vehicle position off), "
        "retreat 0.8 m up (end-effector and camera levels off); paper_sim's world",
        tags=("transitions", "standard"),
        duration=25.0,
        world={**IDEAL_SENSING},
        actions=transition_mission(),
    )
)
register_scenario(
    Scenario(
        name="smoke_paper",
        description="paper_sim for 3 s (tests)",
        tags=("smoke", "figures"),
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


SUITES: dict[str, Suite] = {}
"""This catalog's suites (also registered with ``bench.registry``). Methods are chosen by
tag where they are registered: ``compared`` (one entry per method, without aliases and
reference back-ends that compute the same commands) and ``continuity`` (the rate sweep's
45,000 control ticks per method leave out the slow modelling references)."""


def register_suite(s: Suite) -> Suite:
    registry.register_suite(s)
    SUITES[s.name] = s
    return s


register_suite(Suite("smoke", "a few seconds each, used by the tests", scenario_tag="smoke"))
register_suite(
    Suite(
        "paper",
        "the paper's three trials (sections 6, 7.2, 7.3)",
        scenario_tag="paper",
        method_tag="compared",
    )
)
register_suite(
    Suite(
        "standard",
        "every scenario, 3 seeds",
        scenario_tag="standard",
        method_tag="compared",
        seeds=3,
    )
)
register_suite(
    Suite(
        "transitions",
        "the action-change mission (approach, grasp, retreat)",
        scenario_tag="transitions",
        method_tag="compared",
    )
)
register_suite(
    Suite(
        "continuity",
        "paper_sim at 50 and 200 Hz control with ideal sensing (a factor 4 in the rate)",
        scenario_tag="continuity",
        method_tag="continuity",
    )
)
register_suite(
    Suite(
        "continuity_full",
        "paper_sim at 50, 100, 200 and 400 Hz control with ideal sensing",
        scenario_tag="continuity_full",
        method_tag="continuity",
    )
)
register_suite(
    Suite(
        "montecarlo",
        "the random family, 50 seeds",
        scenario_tag="random",
        method_tag="continuity",
        seeds=50,
    )
)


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


def suite_scenarios(name: str) -> tuple[str, ...]:
    """The scenario names of a suite, in registration order."""
    tag = get_suite(name).scenario_tag
    return tuple(n for n, s in SCENARIOS.items() if tag in s.tags)


def build_configs(scenario: Scenario, seed: int) -> tuple[Any, Any, Any]:
    """(WorldConfig, ObjectiveParams, Priorities) of a run, validated before it starts."""
    from scenarios.objectives import ObjectiveParams
    from scenarios.priorities import Priorities
    from scenarios.world import WorldConfig

    over = scenario.world_overrides(seed)
    try:  # every range lives in the config dataclasses' field metadata
        wcfg = apply_overrides(WorldConfig(), over, "world")
        params = apply_overrides(ObjectiveParams(), flatten(scenario.objectives), "objectives")
    except OverrideError as exc:
        raise ScenarioError(f"scenario {scenario.name!r}: {exc}") from exc
    from scenarios.priorities import ORDERINGS

    bad = [k for k in scenario.priorities if k not in ORDERINGS]
    if bad:
        raise ScenarioError(
            f"unknown key 'priorities.{bad[0]}'; valid keys: "
            + ", ".join(f"priorities.{k}" for k in ORDERINGS)
        )
    try:
        prio = Priorities.from_config(dict(scenario.priorities) or None, wcfg.variant)
    except ValueError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith("priorities") else f"priorities.{msg}") from exc
    return wcfg, params, prio
