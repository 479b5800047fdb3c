"""Priority orderings of section 4.5 as data, and the Stack builder.

A *level* groups objectives of equal priority (``bench.contract.Level``). Level names:

- ``joint_limits``: the 14 joint-limit rows (eq. 1), one level (they are decoupled);
- every other inequality is its own level, named like its objective: ``horizontal_attitude``,
  ``camera_distance``, ``camera_height_lower``, ``camera_height_upper``, ``camera_centring``,
  ``manipulability``, ``elbow_angle``, ``occlusion_l``, ``occlusion_tau``, ``occlusion_eta``.
  The two camera-height objectives are two levels, following the paper's rule that every
  inequality has its own level (section 3.1); they are never active together (their bands do
  not overlap, see ``ObjectiveParams``), so the choice does not change the solution. In a
  configuration the alias ``camera_height`` stands for both, lower first.
- the equalities ``ee_position``, ``ee_attitude`` and ``vehicle_motion`` (eq. 45).

Three orderings (highest priority first), :func:`default_priorities`:

- ``centralized`` (the activation-function recursion of sections 3.4-3.7): joint limits,
  [horizontal attitude, 6-DOF], camera distance, camera height (lower, upper), camera
  centring, manipulability, elbow angle, [occlusion l, tau, eta if enabled], end-effector
  position, end-effector attitude, vehicle motion minimization;
- ``arm`` (DP coordinator, arm stage, section 4.5): joint limits, manipulability, elbow
  angle, end-effector position, end-effector attitude;
- ``vehicle`` (DP coordinator, vehicle stage, section 4.5): joint limits, camera distance,
  camera height, camera centring, manipulability, elbow angle, end-effector position,
  end-effector attitude.

Reordering or dropping objectives needs no code: ``Priorities.from_config`` takes plain lists
or a dict ``{"centralized": [...], "arm": [...], "vehicle": [...]}`` (e.g. from TOML/JSON).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from bench.contract import GATHER_KEY, Level, Objective, Scene, Stack
from scenarios.objectives import (
    EQUALITY_OBJECTIVES,
    JOINT_LIMIT_NAMES,
    SCALAR_OBJECTIVES,
    SIX_DOF_ONLY,
    ObjectiveComputer,
    ObjectiveError,
    ObjectiveParams,
)
from scenarios.robot import EE_SITE, VEHICLE_BODY, RobotKinematics
from scenarios.state import Estimate

LEVEL_NAMES: tuple[str, ...] = ("joint_limits", *SCALAR_OBJECTIVES, *EQUALITY_OBJECTIVES)
"""Every level name a Priorities may use."""

LEVEL_OBJECTIVES: dict[str, tuple[str, ...]] = {
    name: (JOINT_LIMIT_NAMES if name == "joint_limits" else (name,)) for name in LEVEL_NAMES
}
"""Objective names of each level, in row order."""

ALIASES: dict[str, tuple[str, ...]] = {
    "camera_height": ("camera_height_lower", "camera_height_upper"),
}
"""Configuration shorthands expanded by :meth:`Priorities.from_config`."""

ORDERINGS: tuple[str, ...] = ("centralized", "arm", "vehicle")
OCCLUSION_LEVELS: tuple[str, ...] = ("occlusion_l", "occlusion_tau", "occlusion_eta")


class PriorityError(ValueError):
    """An invalid priority ordering (unknown, duplicate or missing level names)."""


def _check_ordering(which: str, names: Sequence[str]) -> tuple[str, ...]:
    if isinstance(names, str):
        raise PriorityError(f"{which}: expected a list of level names, got the string {names!r}")
    out: list[str] = []
    for x in names:
        if not isinstance(x, str):
            raise PriorityError(f"{which}: level names are strings, got {x!r}")
        out.extend(ALIASES.get(x, (x,)))
    if not out:
        raise PriorityError(f"{which}: the ordering is empty; valid levels: {list(LEVEL_NAMES)}")
    unknown = [x for x in out if x not in LEVEL_NAMES]
    if unknown:
        raise PriorityError(
            f"{which}: unknown level names {unknown}; valid levels: {list(LEVEL_NAMES)} "
            f"(aliases: {sorted(ALIASES)})"
        )
    dup = sorted({x for x in out if out.count(x) > 1})
    if dup:
        raise PriorityError(f"{which}: duplicate level names {dup}")
    return tuple(out)


@dataclass(frozen=True)
class Priorities:
    """The three priority orderings, highest priority first (level names).

    Attributes:
        centralized: ordering of ``Stack.levels`` (the centralized recursion).
        arm: ordering of ``Stack.arm_levels`` (DP coordinator, arm stage, eqs. 46-49).
        vehicle: ordering of ``Stack.vehicle_levels`` (DP coordinator, vehicle stage,
            eqs. 50-54).

    Raises:
        PriorityError: unknown or duplicate names, an empty ordering.
    """

    centralized: tuple[str, ...]
    arm: tuple[str, ...]
    vehicle: tuple[str, ...]

    def __post_init__(self) -> None:
        for which in ORDERINGS:
            object.__setattr__(self, which, _check_ordering(which, getattr(self, which)))

    @classmethod
    def default(cls, variant: str = "4dof", *, occlusion: bool = False) -> Priorities:
        """The orderings of section 4.5 (see :func:`default_priorities`)."""
        return default_priorities(variant, occlusion=occlusion)

    @classmethod
    def from_config(
        cls,
        config: Mapping[str, Any] | Sequence[str] | Priorities | None,
        variant: str = "4dof",
        *,
        occlusion: bool = False,
    ) -> Priorities:
        """Priorities from plain data.

        Args:
            config: ``None`` (defaults), a list of level names (the centralized ordering;
                the DP orderings stay at their defaults), or a dict with any of the keys
                ``centralized``, ``arm``, ``vehicle`` (missing keys take the defaults), or a
                Priorities (returned as is).
            variant: ``"4dof"`` or ``"6dof"``, for the defaults.
            occlusion: include the occlusion levels in the default centralized ordering.

        Raises:
            PriorityError: unknown keys or level names, duplicates, empty orderings.
        """
        if isinstance(config, Priorities):
            return config
        base = default_priorities(variant, occlusion=occlusion)
        if config is None:
            return base
        if isinstance(config, Mapping):
            bad = sorted(set(config) - set(ORDERINGS))
            if bad:
                raise PriorityError(f"unknown priority keys {bad}; valid keys: {list(ORDERINGS)}")
            parts = [config.get(k, getattr(base, k)) for k in ORDERINGS]
            for k, v in zip(ORDERINGS, parts, strict=True):
                if isinstance(v, str):
                    raise PriorityError(
                        f"{k}: expected a list of level names, got the string {v!r}"
                    )
            return cls(*(tuple(v) for v in parts))
        if isinstance(config, str):
            raise PriorityError(
                f"priorities: expected a list of level names or a dict, got the string {config!r}"
            )
        return cls(centralized=tuple(config), arm=base.arm, vehicle=base.vehicle)

    def to_dict(self) -> dict[str, list[str]]:
        """Plain-data form (round-trips through :meth:`from_config`)."""
        return {k: list(getattr(self, k)) for k in ORDERINGS}

    def level_names(self) -> tuple[str, ...]:
        """Distinct levels of the three orderings, in first-seen order."""
        seen: dict[str, None] = {}
        for which in ORDERINGS:
            for x in getattr(self, which):
                seen.setdefault(x, None)
        return tuple(seen)

    def objective_names(self) -> tuple[str, ...]:
        """Distinct objectives needed by the three orderings."""
        return tuple(o for lv in self.level_names() for o in LEVEL_OBJECTIVES[lv])


def default_priorities(variant: str = "4dof", *, occlusion: bool = False) -> Priorities:
    """The task scheduling of the paper's section 4.5.

    Args:
        variant: ``"4dof"`` (no horizontal-attitude level, as in the paper's trials) or
            ``"6dof"`` (horizontal attitude right after the joint limits).
        occlusion: add the occlusion levels (eqs. 3-5) after the elbow angle in the
            centralized ordering (off in the paper's field trials, section 3.2).

    Returns:
        The three orderings.
    """
    if variant not in ("4dof", "6dof"):
        raise PriorityError(f"variant {variant!r} is not one of ['4dof', '6dof']")
    attitude = ("horizontal_attitude",) if variant == "6dof" else ()
    occl = OCCLUSION_LEVELS if occlusion else ()
    camera = ("camera_distance", "camera_height_lower", "camera_height_upper", "camera_centring")
    arm_inequalities = ("manipulability", "elbow_angle")
    ee = ("ee_position", "ee_attitude")
    centralized = (
        "joint_limits",
        *attitude,
        *camera,
        *arm_inequalities,
        *occl,
        *ee,
        "vehicle_motion",
    )
    arm = ("joint_limits", *arm_inequalities, *ee)
    vehicle = ("joint_limits", *camera, *arm_inequalities, *ee)
    return Priorities(centralized=centralized, arm=arm, vehicle=vehicle)


@numba.njit(cache=True, nogil=True)
def _world_goal_kernel(
    vp: np.ndarray,
    quat: np.ndarray,
    op: np.ndarray,
    orot: np.ndarray,
    offset: np.ndarray,
    grot: np.ndarray,
    goal_p: np.ndarray,
    goal_r: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Grasp target in the world: ``goal_p = vp + R (op + orot offset)``,
    ``goal_r = R orot grot`` with R the rotation of the (w, x, y, z) quaternion ``quat``
    (vehicle to world), written into ``goal_p`` (3,) and ``goal_r`` (3, 3). One compiled call
    instead of about ten small numpy ones (the Stack build is timed)."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    s = 2.0 / (w * w + x * x + y * y + z * z)
    r = np.empty((3, 3))
    r[0, 0] = 1.0 - s * (y * y + z * z)
    r[0, 1] = s * (x * y - w * z)
    r[0, 2] = s * (x * z + w * y)
    r[1, 0] = s * (x * y + w * z)
    r[1, 1] = 1.0 - s * (x * x + z * z)
    r[1, 2] = s * (y * z - w * x)
    r[2, 0] = s * (x * z - w * y)
    r[2, 1] = s * (y * z + w * x)
    r[2, 2] = 1.0 - s * (x * x + y * y)
    og = np.empty(3)
    m = np.empty((3, 3))
    for i in range(3):
        og[i] = op[i] + orot[i, 0] * offset[0] + orot[i, 1] * offset[1] + orot[i, 2] * offset[2]
        for j in range(3):
            m[i, j] = orot[i, 0] * grot[0, j] + orot[i, 1] * grot[1, j] + orot[i, 2] * grot[2, j]
    for i in range(3):
        goal_p[i] = vp[i] + r[i, 0] * og[0] + r[i, 1] * og[1] + r[i, 2] * og[2]
        for j in range(3):
            goal_r[i, j] = r[i, 0] * m[0, j] + r[i, 1] * m[1, j] + r[i, 2] * m[2, j]


class StackBuilder:
    """Builds the Stack of one control tick from an Estimate.

    Objectives are computed once per tick (only those some ordering uses) and the same
    Level objects are shared by the three orderings.

    Args:
        robot: the kinematics (fixes the variant and the vehicle columns).
        params: objective thresholds, bands and gains (default ``ObjectiveParams()``).
        priorities: the orderings; a Priorities, plain data for
            :meth:`Priorities.from_config`, or None for the defaults of the robot's variant.
        fast: reuse the validated static part of each Objective and Level after the first
            build (see :class:`~scenarios.objectives.ObjectiveComputer`); every Stack is
            still validated (:meth:`_validate`: the full check on a layout's first build,
            its numbers on the next ones).
        backend: how the objectives are evaluated, ``"compiled"`` (default, one compiled
            call per tick writing every value and Jacobian into one buffer) or ``"python"``
            (the readable reference); see :data:`scenarios.objectives.BACKENDS`.

    Raises:
        PriorityError: a level the variant cannot provide (horizontal attitude on 4-DOF).
        ObjectiveError: joint bounds outside the robot's joint ranges, or an unknown backend.
    """

    def __init__(
        self,
        robot: RobotKinematics,
        params: ObjectiveParams | None = None,
        priorities: Priorities | Mapping[str, Any] | Sequence[str] | None = None,
        *,
        fast: bool = True,
        backend: str = "compiled",
    ) -> None:
        self.robot = robot
        self.params = params or ObjectiveParams()
        self.priorities = Priorities.from_config(priorities, robot.variant)
        for which in ORDERINGS:
            bad = [x for x in getattr(self.priorities, which) if x in SIX_DOF_ONLY]
            if bad and robot.variant != "6dof":
                raise PriorityError(
                    f"{which}: levels {bad} need the 6-DOF vehicle (actuated roll and pitch); "
                    f"the robot is {robot.variant}. Valid levels for {robot.variant}: "
                    f"{[x for x in LEVEL_NAMES if x not in SIX_DOF_ONLY]}"
                )
        self.computer = ObjectiveComputer(robot, self.params, fast=fast, backend=backend)
        self.fast = fast
        self._levels = self.priorities.level_names()
        self._objectives = frozenset(self.priorities.objective_names())
        self._dofs = np.array(robot.vehicle_dofs, dtype=np.intp)
        self._level_templates: dict[str, dict[str, Any]] = {}
        self._gathers: dict[int, tuple[dict[str, Any], dict[str, tuple[Any, ...]]]] = {}
        self._checked: dict[int, dict[str, Any]] = {}  # layouts whose first Stack checked
        self._members = tuple((x, LEVEL_OBJECTIVES[x]) for x in self._levels)
        self._scene_static: dict[str, Any] = {
            "model_path": str(robot.model_path),
            "scene_path": str(robot.scene_path),
            "variant": robot.variant,
            "arm_joints": robot.arm_joints,
            "ee_site": EE_SITE,
            "vehicle_body": VEHICLE_BODY,
            "vehicle_dofs": robot.vehicle_dofs,
        }

    def build_objectives(self, estimate: Estimate) -> dict[str, Objective]:
        """All objectives the orderings use, ``{name: Objective}``."""
        return self.computer.compute(estimate, self._objectives)

    def build_levels(self, estimate: Estimate) -> dict[str, Level]:
        """``{level name: Level}`` for every level of the orderings.

        The first build of each level runs the validating Level constructor; later ones
        (``fast``) set the two fields of a new Level directly.
        """
        objs = self.build_objectives(estimate)
        get = objs.__getitem__
        out: dict[str, Level] = {}
        if not (self.fast and self._level_templates):
            for name, members in self._members:
                out[name] = Level(name, tuple(map(get, members)))
            if self.fast:
                self._level_templates = {name: {"name": name} for name, _ in self._members}
            return out
        new = object.__new__
        for name, members in self._members:
            lv = new(Level)
            d = lv.__dict__
            d["name"] = name
            d["objectives"] = tuple(map(get, members))
            out[name] = lv
        return out

    def build(
        self,
        estimate: Estimate,
        *,
        dt: float,
        vehicle_tick: bool,
        v_held: np.ndarray,
        time: float,
    ) -> Stack:
        """The Stack of one tick.

        Args:
            estimate: the controller's state estimate.
            dt: control period of this tick [s].
            vehicle_tick: True when the vehicle command computed now is applied.
            v_held: (n_vehicle,) vehicle command currently held [m/s, rad/s].
            time: simulation time [s].

        Returns:
            Stack with ``levels`` (centralized ordering), ``arm_levels`` and
            ``vehicle_levels`` (DP orderings), ``v_measured = estimate.v[vehicle_dofs]`` and
            ``scene`` (the robot file and the estimate, for the peer libraries: the grasp
            target in the world is the estimated object pose composed with the vehicle pose).
        """
        lv = self.build_levels(estimate)
        pr = self.priorities
        goal_p, goal_r = np.empty(3), np.empty((3, 3))
        _world_goal_kernel(
            estimate.vehicle_position,
            estimate.vehicle_quat,
            estimate.object_position,
            estimate.object_rotation,
            self.computer._grasp_offset,
            self.computer._grasp_rot,
            goal_p,
            goal_r,
        )
        scene = object.__new__(Scene)  # Scene validates nothing: skip the frozen __init__
        d = scene.__dict__
        d.update(self._scene_static)
        d["q_arm"] = self.robot.q
        d["vehicle_position"] = estimate.vehicle_position
        d["vehicle_quat"] = estimate.vehicle_quat
        d["goal_position"] = goal_p
        d["goal_rotation"] = goal_r
        stack = Stack(
            levels=tuple(lv[x] for x in pr.centralized),
            n_arm=self.robot.n_arm,
            n_vehicle=self.robot.n_vehicle,
            dt=dt,
            vehicle_tick=vehicle_tick,
            v_measured=np.asarray(estimate.v, dtype=float)[self._dofs],
            v_held=np.asarray(v_held, dtype=float),
            time=time,
            arm_levels=tuple(lv[x] for x in pr.arm),
            vehicle_levels=tuple(lv[x] for x in pr.vehicle),
            scene=scene,
            validate=False,
        )
        bufs = self.computer.last_buffers
        self._validate(stack, bufs)
        object.__setattr__(stack, "validate", True)  # as a validated Stack's field reads
        if bufs is not None:
            stack.__dict__[GATHER_KEY] = (bufs[0], bufs[1], self._gather(bufs[2]))
        return stack

    def _validate(self, stack: Stack, bufs: tuple[Any, ...] | None) -> None:
        """:meth:`Stack.check`, or its same verdict at less cost on a known layout.

        The shapes of a Stack built from the compiled objectives' buffers are fixed by the
        buffers' layout (``plan``): the first Stack of each layout gets the full check; later
        ones (with ``fast``) only their numbers (:meth:`Stack.numbers_pass` on the buffer
        every value and Jacobian is a view of). Anything else, or any doubt, runs the full
        check, which raises the contract's error (about 70 us of a 300 us build here).
        """
        if bufs is not None and self.fast:
            vals, jac, plan = bufs
            base = vals.base
            if (
                self._checked.get(id(plan)) is plan
                and jac.base is base
                and stack.numbers_pass(base)
            ):
                return
        stack.check()
        if bufs is not None:
            self._checked[id(bufs[2])] = bufs[2]

    def _gather(self, plan: dict[str, Any]) -> dict[str, tuple[Any, ...]]:
        """Per ordering, ``(token, value index, Jacobian row index)`` into the objectives'
        buffers, the rows of its levels in order (cached per plan; the token is this
        cache entry, fixed with the builder's structure and static fields)."""
        hit = self._gathers.get(id(plan))
        if hit is not None and hit[0] is plan:
            return hit[1]
        rows = self.computer.slot_rows(plan)
        out: dict[str, tuple[Any, ...]] = {}
        for attr, names in (
            ("levels", self.priorities.centralized),
            ("arm_levels", self.priorities.arm),
            ("vehicle_levels", self.priorities.vehicle),
        ):
            objs = [o for x in names for o in LEVEL_OBJECTIVES[x]]
            vidx = np.array([i for o in objs for i in rows[o][0]], dtype=np.intp)
            jidx = np.array([i for o in objs for i in rows[o][1]], dtype=np.intp)
            out[attr] = (object(), vidx, jidx)
        self._gathers[id(plan)] = (plan, out)
        return out


def builder_from_config(
    variant: str = "4dof",
    params: Mapping[str, Any] | ObjectiveParams | None = None,
    priorities: Mapping[str, Any] | Sequence[str] | Priorities | None = None,
    *,
    occlusion: bool = False,
) -> StackBuilder:
    """A StackBuilder from plain configuration data.

    Args:
        variant: ``"4dof"`` or ``"6dof"``.
        params: ObjectiveParams fields as a dict (unknown keys are an error), or an instance.
        priorities: see :meth:`Priorities.from_config`.
        occlusion: include the occlusion levels in the default centralized ordering.
    """
    if isinstance(params, Mapping):
        valid = set(ObjectiveParams.__dataclass_fields__)
        bad = sorted(set(params) - valid)
        if bad:
            raise ObjectiveError(f"unknown objective parameters {bad}; valid: {sorted(valid)}")
        params = ObjectiveParams(**params)
    robot = RobotKinematics(variant)
    return StackBuilder(
        robot, params, Priorities.from_config(priorities, variant, occlusion=occlusion)
    )
