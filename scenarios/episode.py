"""The UVMS scenarios as the framework drives them: a resolved run and its episode.

:class:`UvmsRun` is a scenario resolved for one run (its ``WorldConfig``, ``ObjectiveParams``,
``Priorities`` and duration, all validated): picklable, so it travels to worker processes.
:class:`UvmsEpisode` implements :class:`bench.contract.Episode` on the MuJoCo world
(:mod:`scenarios.world`) and the pinocchio kinematics (:mod:`scenarios.robot`): per arm
tick it builds the Stack from the *estimate* (encoders, navigation, vision) and reports the
ground truth for the trace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from bench.contract import Array, Stack
from bench.overrides import to_plain
from bench.scenario import Episode, RunScenario
from scenarios.actions import ActionSchedule, ActionTracker
from scenarios.objectives import ObjectiveComputer, ObjectiveParams
from scenarios.priorities import LEVEL_OBJECTIVES, Priorities, StackBuilder
from scenarios.robot import RobotKinematics
from scenarios.state import Estimate
from scenarios.world import World, WorldConfig

JOINTS = tuple(f"q{i}" for i in range(1, 8))
TWIST = ("u", "v", "w", "p", "q", "r")


def _rpy(quat: Array) -> tuple[float, float, float]:
    w, x, y, z = quat.tolist()
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _rot_angle(r: Array) -> float:
    e = r.ravel().tolist()
    c = (e[0] + e[4] + e[8] - 1.0) / 2.0  # the trace, summed in np.trace's order
    return math.acos(max(-1.0, min(1.0, c)))


def grasp_rotation(params: ObjectiveParams) -> Array:
    """Rotation of the grasp frame in the object frame (from its rotation vector)."""
    w = np.asarray(params.grasp_rotation, dtype=float)
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(th) * kx + (1.0 - math.cos(th)) * (kx @ kx)


@dataclass(frozen=True)
class UvmsRun(RunScenario):
    """A UVMS scenario resolved for one run (picklable).

    Attributes:
        name: scenario name.
        duration: simulated time [s].
        world: the validated world configuration.
        objectives: the validated objective parameters.
        priorities: the priority orderings.
        description: the scenario's settings record (overrides as given, sampler).
        actions: the action schedule (:mod:`scenarios.actions`), None for a single action
            with every objective in force.
    """

    name: str
    duration: float
    world: WorldConfig
    objectives: ObjectiveParams
    priorities: Priorities
    description: dict[str, Any]
    actions: ActionSchedule | None = None

    @property
    def control_rate(self) -> float:  # type: ignore[override]
        return float(self.world.arm_rate)

    def settings(self) -> dict[str, Any]:
        return to_plain(self.description)

    def open(self, seed: int) -> UvmsEpisode:
        return UvmsEpisode(self, seed)

    def prewarm(self) -> None:
        """Load the compiled objective kernel into this process (before forking runs).

        Every run builds its Stacks through :mod:`scenarios._objective_kernel`; loading it
        from numba's on-disk cache takes about 0.3 s, which every forked child would
        otherwise pay again. Errors propagate (the executor warns and goes on).
        """
        ObjectiveComputer(RobotKinematics("4dof")).compute(
            Estimate(
                time=0.0,
                q=np.zeros(7),
                vehicle_position=np.zeros(3),
                vehicle_quat=np.array([1.0, 0.0, 0.0, 0.0]),
                v=np.zeros(6),
                object_position=np.array([0.5, 0.0, 1.5]),
                object_rotation=np.eye(3),
            )
        )


class UvmsEpisode(Episode):
    """One run of a UVMS scenario: World (MuJoCo) + StackBuilder (pinocchio, objectives)."""

    def __init__(self, run: UvmsRun, seed: int) -> None:
        self.run = run
        self.world = World(run.world, seed=seed)
        self.builder = StackBuilder(
            RobotKinematics(variant=run.world.variant), run.objectives, run.priorities
        )
        self.arm_dt = self.world.arm_dt
        self.n_arm = 7
        self.twist_names = tuple(TWIST[i] for i in self.world.vehicle_dofs)
        self._dofs = tuple(self.world.vehicle_dofs)
        self._q_keys = tuple(f"q/{name}" for name in JOINTS)  # trace keys, built once
        self._v_keys = tuple(f"v_true/{name}" for name in self.twist_names)
        self._grasp_rot = grasp_rotation(run.objectives)
        self._grasp_off = np.asarray(run.objectives.grasp_offset, dtype=float)
        self._est: Any = None
        self.actions = (
            None
            if run.actions is None
            else ActionTracker(run.actions, LEVEL_OBJECTIVES, self._dofs, self.n_arm)
        )

    @property
    def time(self) -> float:
        return self.world.time

    def is_vehicle_tick(self) -> bool:
        return self.world.is_vehicle_tick()

    def build_stack(self, v_held: Array) -> Stack:
        est = self.world.estimate()
        self._est = est
        stack = self.builder.build(
            est,
            dt=self.world.arm_dt,
            vehicle_tick=self.world.is_vehicle_tick(),
            v_held=v_held,
            time=self.world.time,
        )
        if self.actions is not None:
            stack = self.actions.build(stack, est, self.world.time)
        return stack

    def observe(self) -> dict[str, float]:
        truth = self.world.truth()
        row: dict[str, Any] = dict(zip(self._q_keys, truth.q.tolist()[: len(JOINTS)], strict=True))
        v = truth.v.tolist()
        for key, dof in zip(self._v_keys, self._dofs, strict=True):
            row[key] = v[dof]
        row["pos/x"], row["pos/y"], row["pos/z"] = truth.vehicle_position.tolist()
        row["att/roll"], row["att/pitch"], row["att/yaw"] = _rpy(truth.vehicle_quat)
        goal = truth.object_rotation @ self._grasp_rot
        target = truth.object_position + truth.object_rotation @ self._grasp_off
        gap = truth.ee_position - target
        row["ee_pos_err"] = math.sqrt(gap.dot(gap))  # = np.linalg.norm, bit for bit
        row["ee_rot_err"] = _rot_angle(goal.T @ truth.ee_rotation)
        row["in_cone"] = bool(truth.in_cone)
        row["occluded"] = bool(truth.occluded)
        row["vision"] = self._est.vision if self._est is not None else True
        row["current"] = math.sqrt(truth.current.dot(truth.current))
        if self.actions is not None:
            row.update(self.actions.trace_columns())
        return row

    def step(self, qdot: Array, v: Array | None) -> None:
        self.world.step(qdot, v)

    def joint_limits(self) -> tuple[Array, Array]:
        return self.world.joint_limits()

    def health(self) -> str:
        check = getattr(self.world, "health", None)
        return check() if check is not None else ""

    def warnings(self) -> dict[str, int]:
        return dict(self.world.warnings())

    # --- rendering (bench.render) ------------------------------------------------------

    cameras = ("overview", "camera")

    def render(self, camera: str, width: int, height: int, shadows: bool = True) -> Any:
        """One RGB frame of ``camera`` (see :meth:`scenarios.world.World.render`)."""
        return self.world.render(camera, width, height, shadows=shadows)
