"""Action schedules: scenarios whose set of objectives in force changes mid-run.

An *action* (Simetti and Casalino 2016, section 4; the tpik ``ActionManager``) is the set of
priority levels in force; a mission is a sequence of actions. An :class:`ActionSchedule` lists
the actions in order, each with the trigger that completes it; the episode evaluates the
current action's trigger on every tick's Stack (the controller's estimate, never the ground
truth) and moves to the next action when it fires. It fills ``Stack.in_action``:

* objectives of levels that some action names map to True when their level is in the
  current action, False otherwise; levels no action names are in force throughout and are
  left out of the mapping (``Stack.in_action`` treats missing names as True);
* methods with ``Method.transitions`` (iCAT) receive every objective and fade the ones that
  enter or leave (their a_p bell over their own T); the runner hands every other method a
  Stack without the objectives mapped to False, so they see levels appear and disappear at
  the switch tick (a binary task switch).

Triggers (:class:`Trigger`): ``time`` (simulation time >= value [s]), ``elapsed`` (time in
the action >= value [s]), ``below`` (every listed objective's error norm
``||value - bound||`` <= its threshold, in the objective's unit) and ``never`` (the last
action of an open-ended mission). An action may also time out (``Action.timeout``): the
schedule moves on and the action counts as not completed.

The schedule may add vehicle-position objectives (:mod:`scenarios.vehicle_target`), each a
level of its own named in ``vehicle_targets``, inserted in the centralized ordering before
``vehicle_motion`` (the lowest level) and at the end of the DP vehicle-stage ordering.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bench.contract import Level, Stack
from scenarios.state import Estimate
from scenarios.vehicle_target import vehicle_position_objective

TRIGGER_KINDS: tuple[str, ...] = ("time", "elapsed", "below", "never")
"""Valid ``Trigger.kind`` values."""


class ActionError(ValueError):
    """An invalid action schedule (the message names the valid options)."""


def _number(x: Any, what: str) -> float:
    """``x`` as a float, or ActionError naming ``what`` (a boolean or text is no number)."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise ActionError(f"{what} must be a number, got {x!r}")
    return float(x)


def _names(x: Any, what: str) -> tuple[str, ...]:
    """``x`` as a tuple of distinct non-empty names, or ActionError naming ``what``."""
    if isinstance(x, str) or not isinstance(x, Sequence):
        raise ActionError(f"{what} must be a list of names, got {x!r}")
    bad = [n for n in x if not (isinstance(n, str) and n)]
    if bad:
        raise ActionError(f"{what}: {bad} are not names (non-empty text)")
    dup = sorted({n for n in x if list(x).count(n) > 1})
    if dup:
        raise ActionError(f"{what}: {dup} named twice")
    return tuple(x)


def _pairs(below: Any) -> tuple[tuple[str, float], ...]:
    """``below`` as (objective name, threshold) pairs, or ActionError."""
    if isinstance(below, str | Mapping) or not isinstance(below, Sequence):
        raise ActionError(f"trigger 'below': expected (objective, threshold) pairs, got {below!r}")
    for item in below:
        if isinstance(item, str) or not (isinstance(item, Sequence) and len(item) == 2):
            raise ActionError(f"trigger 'below': {item!r} is not an (objective, threshold) pair")
    _names([n for n, _ in below], "trigger 'below' objectives")
    return tuple((n, _number(x, f"trigger 'below' on {n!r}: threshold")) for n, x in below)


@dataclass(frozen=True)
class Trigger:
    """The condition that completes an action.

    Attributes:
        kind: one of :data:`TRIGGER_KINDS`.
        value: ``time``: simulation time [s]; ``elapsed``: time since the action began [s].
        below: ``below``: pairs (objective name, threshold); the trigger fires when every
            listed objective's error norm is at or below its threshold [objective's unit].
    """

    kind: str
    value: float = 0.0
    below: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in TRIGGER_KINDS:
            raise ActionError(f"trigger kind {self.kind!r} is not one of {list(TRIGGER_KINDS)}")
        object.__setattr__(self, "value", _number(self.value, f"trigger {self.kind!r}: value"))
        object.__setattr__(self, "below", _pairs(self.below))
        if self.kind != "below" and self.below:
            raise ActionError(f"trigger {self.kind!r} takes no 'below' pairs (kind 'below' does)")
        if self.kind in ("below", "never") and self.value != 0.0:
            raise ActionError(f"trigger {self.kind!r} takes no value (kinds 'time', 'elapsed' do)")
        if self.kind in ("time", "elapsed") and not (
            math.isfinite(self.value) and self.value >= 0.0
        ):
            raise ActionError(f"trigger {self.kind!r}: value must be >= 0 [s], got {self.value}")
        if self.kind == "below":
            if not self.below:
                raise ActionError("trigger 'below' needs at least one (objective, threshold)")
            for n, x in self.below:
                if not (math.isfinite(x) and x > 0.0):
                    raise ActionError(f"trigger 'below' on {n!r}: threshold must be > 0, got {x}")

    def fired(self, errors: Mapping[str, float], time: float, elapsed: float) -> bool:
        """True when the condition holds (``errors``: objective name -> error norm)."""
        if self.kind == "time":
            return time >= self.value
        if self.kind == "elapsed":
            return elapsed >= self.value
        if self.kind == "below":
            return all(errors[n] <= x for n, x in self.below)
        return False


@dataclass(frozen=True)
class Action:
    """One action: the levels in force and the trigger that completes it.

    Attributes:
        name: action name (unique in its schedule; metric columns use it).
        levels: level names in force during the action (among the levels some action names).
        done: the trigger that completes it.
        timeout: leave the action after this long in it even if ``done`` has not fired [s]
            (the action counts as not completed); ``inf``: never.
    """

    name: str
    levels: tuple[str, ...]
    done: Trigger
    timeout: float = math.inf

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ActionError(f"action name must be non-empty text, got {self.name!r}")
        object.__setattr__(self, "levels", _names(self.levels, f"action {self.name!r}: levels"))
        if not isinstance(self.done, Trigger):
            raise ActionError(f"action {self.name!r}: done must be a Trigger, got {self.done!r}")
        timeout = _number(self.timeout, f"action {self.name!r}: timeout")
        object.__setattr__(self, "timeout", timeout)
        if not (self.timeout > 0.0):
            raise ActionError(f"action {self.name!r}: timeout must be > 0 [s], got {self.timeout}")


@dataclass(frozen=True)
class ActionSchedule:
    """A mission: actions in order, and the vehicle-position objectives it adds.

    Attributes:
        actions: the actions, in order (the first is in force at the start).
        vehicle_targets: name -> (3,) offset of the target point from the object origin in
            the world frame [m] (NED, z down): one vehicle-position objective and level each.
        vehicle_gain: gamma of the vehicle-position objectives [1/s].
    """

    actions: tuple[Action, ...]
    vehicle_targets: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    vehicle_gain: float = 0.5

    def __post_init__(self) -> None:
        if isinstance(self.actions, str) or not isinstance(self.actions, Sequence):
            raise ActionError(f"actions must be a list of Action, got {self.actions!r}")
        object.__setattr__(self, "actions", tuple(self.actions))
        bad = [a for a in self.actions if not isinstance(a, Action)]
        if bad:
            raise ActionError(f"actions must be Action objects, got {bad[0]!r}")
        if not isinstance(self.vehicle_targets, Mapping):
            raise ActionError(
                f"vehicle_targets must map names to offsets [m], got {self.vehicle_targets!r}"
            )
        targets: dict[str, tuple[float, ...]] = {}
        for k, v in self.vehicle_targets.items():
            if isinstance(v, str) or not isinstance(v, Sequence):
                raise ActionError(f"vehicle target {k!r}: expected 3 finite numbers, got {v!r}")
            targets[str(k)] = tuple(_number(c, f"vehicle target {k!r}") for c in v)
        object.__setattr__(self, "vehicle_targets", targets)
        gain = _number(self.vehicle_gain, "vehicle_gain")
        object.__setattr__(self, "vehicle_gain", gain)
        if not self.actions:
            raise ActionError("an action schedule needs at least one action")
        names = [a.name for a in self.actions]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ActionError(f"duplicate action names {dup}")
        for k, off in targets.items():
            if len(off) != 3 or not all(math.isfinite(c) for c in off):
                raise ActionError(f"vehicle target {k!r}: expected 3 finite numbers, got {off}")
        if not (math.isfinite(self.vehicle_gain) and self.vehicle_gain >= 0.0):
            raise ActionError(f"vehicle_gain must be >= 0 [1/s], got {self.vehicle_gain}")

    def scheduled_levels(self) -> tuple[str, ...]:
        """Levels some action names, in first-seen order (the others are always in force)."""
        return tuple(dict.fromkeys(x for a in self.actions for x in a.levels))

    def check(self, levels: Sequence[str], objectives: Mapping[str, Sequence[str]]) -> None:
        """Check every name against the run's levels.

        Args:
            levels: level names of the run's orderings (without the vehicle targets).
            objectives: level name -> its objective names (the vehicle targets included).

        Raises:
            ActionError: a name that is no level, a trigger on no objective.
        """
        valid = list(dict.fromkeys([*levels, *self.vehicle_targets]))
        clash = sorted(set(self.vehicle_targets) & set(levels))
        if clash:
            raise ActionError(f"vehicle targets {clash} reuse level names; valid new names: any")
        every = {o for x in valid for o in objectives.get(x, (x,))}
        for a in self.actions:
            bad = [x for x in a.levels if x not in valid]
            if bad:
                raise ActionError(f"action {a.name!r}: unknown levels {bad}; valid levels: {valid}")
            bad = [n for n, _ in a.done.below if n not in every]
            if bad:
                raise ActionError(
                    f"action {a.name!r}: trigger on unknown objectives {bad}; valid objectives: "
                    f"{sorted(every)}"
                )

    def settings(self) -> dict[str, Any]:
        """JSON-friendly description (hashing, the results sidecar)."""
        return {
            "actions": [
                {
                    "name": a.name,
                    "levels": list(a.levels),
                    "done": {"kind": a.done.kind, "value": a.done.value, "below": a.done.below},
                    "timeout": a.timeout if math.isfinite(a.timeout) else "inf",
                }
                for a in self.actions
            ],
            "vehicle_targets": {k: list(v) for k, v in self.vehicle_targets.items()},
            "vehicle_gain": self.vehicle_gain,
        }


class ActionTracker:
    """Runs an :class:`ActionSchedule` along one episode (call :meth:`update` every tick).

    Args:
        schedule: the mission.
        level_objectives: level name -> its objective names (for the in_action mapping).
        vehicle_dofs: actuated twist components (the vehicle-position Jacobians).
        n_arm: number of arm joints.
    """

    def __init__(
        self,
        schedule: ActionSchedule,
        level_objectives: Mapping[str, Sequence[str]],
        vehicle_dofs: Sequence[int],
        n_arm: int = 7,
    ) -> None:
        self.schedule = schedule
        self.index = 0
        self.start = 0.0
        self.started: list[float] = [0.0] + [math.nan] * (len(schedule.actions) - 1)
        self.completed: list[float] = [math.nan] * len(schedule.actions)
        self._dofs = tuple(vehicle_dofs)
        self._n_arm = n_arm
        members = {**{k: (k,) for k in schedule.vehicle_targets}, **level_objectives}
        self._members = {x: tuple(members.get(x, (x,))) for x in schedule.scheduled_levels()}

    @property
    def action(self) -> Action:
        return self.schedule.actions[self.index]

    def in_action(self) -> dict[str, bool]:
        """Objective name -> in the current action, for every scheduled level's objectives."""
        now = set(self.action.levels)
        return {o: x in now for x, objs in self._members.items() for o in objs}

    def update(self, stack: Stack, time: float) -> None:
        """Evaluate the current action's trigger on this tick's Stack; move on if it fired."""
        a = self.action
        if not math.isnan(self.completed[self.index]):
            return  # the last action is complete: stay in it
        errors = {
            o.name: float(np.linalg.norm(o.value - o.bound))
            for o in stack.objectives()
            if any(o.name == n for n, _ in a.done.below)
        }
        elapsed = time - self.start
        fired = a.done.fired(errors, time, elapsed)
        if fired:
            self.completed[self.index] = time - self.start
        if (fired or elapsed >= a.timeout) and self.index + 1 < len(self.schedule.actions):
            self.index += 1
            self.start = time
            self.started[self.index] = time

    def vehicle_levels(self, estimate: Estimate) -> dict[str, Level]:
        """The schedule's vehicle-position levels for this tick's estimate."""
        s = self.schedule
        return {
            k: Level(k, (vehicle_position_objective(k, estimate, c, s.vehicle_gain, self._dofs),))
            for k, c in s.vehicle_targets.items()
        }

    def extend(self, stack: Stack, estimate: Estimate) -> Stack:
        """``stack`` with the vehicle-position levels (before ``vehicle_motion`` in the
        centralized ordering, at the end of the vehicle stage) and ``in_action`` filled."""
        extra = tuple(self.vehicle_levels(estimate).values())

        def insert(levels: tuple[Level, ...] | None, before: str | None) -> Any:
            if levels is None or not extra:
                return levels
            names = [lv.name for lv in levels]
            k = names.index(before) if before in names else len(levels)
            return (*levels[:k], *extra, *levels[k:])

        return replace(
            stack,
            levels=insert(stack.levels, "vehicle_motion"),
            vehicle_levels=insert(stack.vehicle_levels, None),
            in_action=self.in_action(),
            validate=False,
        )

    def build(self, stack: Stack, estimate: Estimate, time: float) -> Stack:
        """This tick's Stack: extended (:meth:`extend`), the trigger evaluated on it
        (:meth:`update`), ``in_action`` of the action in force after the update."""
        out = self.extend(stack, estimate)
        before = self.index
        self.update(out, time)
        if self.index != before:
            out = replace(out, in_action=self.in_action(), validate=False)
        return out

    def trace_columns(self) -> dict[str, float]:
        """``action`` (index of the current action), ``action_start/<name>`` and
        ``action_time/<name>`` (time to complete, NaN until completed) [s]."""
        row: dict[str, float] = {"action": float(self.index)}
        for k, a in enumerate(self.schedule.actions):
            row[f"action_start/{a.name}"] = self.started[k]
            row[f"action_time/{a.name}"] = self.completed[k]
        return row
