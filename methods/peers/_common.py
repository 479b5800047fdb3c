"""What the pink and mink methods share: parameters, the split of a Stack into library
mechanisms and custom rows, the priority weights, and the frame of the method
(:class:`PeerMethod`, :func:`register_peer`, the per-tick custom rows and joint bounds).

No pink or mink import here (the package must import without the extra).

Split of ``stack.levels`` (the centralized ordering) when the Stack carries a scene:

* ``joint_limit*`` inequalities whose Jacobian row is a unit vector on arm column i: the
  hard bound of joint i, given to the library's own **configuration limit**;
* ``ee_position`` and ``ee_attitude``: the library's **frame task** on ``Scene.ee_site``
  toward ``Scene.goal_position`` / ``goal_rotation``;
* ``camera_height_lower`` / ``camera_height_upper`` (pink only, ``camera_frame`` set): pink's
  ``PositionBarrier`` on the camera frame's world z (``h = z_object - z_camera``, so
  ``camera_height >= h_m`` is ``z_camera <= z_object - h_m``);
* every other inequality: a **custom row** for the library's inequality mechanism (a pink
  ``Barrier``, a mink ``Limit``) with ``h = sigma - bound`` (lower) or ``bound - sigma``
  (upper) and the CBF condition ``dh/dt >= -gamma h``;
* every other equality (``vehicle_motion``): a **custom task** ``J y = -gamma (s - bound)``.

Without a scene (synthetic stacks) every objective becomes a custom row or task on a
placeholder model whose tangent is ``y`` itself (reported as ``diagnostics["stack_only"]``).

Weights: level k of L has weight ``w_k = base^(L-1-k)`` (as ``weighted_qp``), and a task's
cost is ``sqrt(w_k)`` (pink and mink square their costs).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

import numpy as np

from bench.contract import Array, Command, Method, Objective, Stack
from bench.params import Param
from bench.registry import register_method

SOLVERS: tuple[str, ...] = ("daqp", "proxqp", "osqp", "clarabel")
"""qpsolvers back-ends offered (installed with the project). Default daqp: mink installs it
(``qpsolvers[daqp]``) and its docstrings use it; pink takes any qpsolvers back-end."""

ABSURD = 1e150  # entries beyond this overflow when squared: refused as numerical failure


def common_params(config_limit_gain: float, library: str) -> tuple[Param, ...]:
    """The parameter table shared by the two methods (library defaults where they have one)."""
    return (
        Param(
            "solver",
            "daqp",
            "qpsolvers back-end passed to solve_ik (daqp: the one mink installs)",
            type="str",
            choices=SOLVERS,
        ),
        Param(
            "damping",
            1e-12,
            f"Tikhonov damping of solve_ik over the whole tangent ({library} default 1e-12)",
            low=0.0,
        ),
        Param(
            "config_limit_gain",
            config_limit_gain,
            f"gain of {library}'s ConfigurationLimit, step fraction toward a joint bound "
            f"per tick ({library} default {config_limit_gain:g})",
            low=0.0,
            high=1.0,
            low_open=True,
        ),
        Param(
            "max_joint_velocity",
            1.0,
            "the library's VelocityLimit on every arm joint [rad/s] (ours: about 57 deg/s, "
            "a typical electric underwater arm)",
            low=0.0,
            low_open=True,
        ),
        Param(
            "damping_cost",
            1e-3,
            "cost of the library's DampingTask on the arm joints (squared: weight 1e-6 "
            "on qdot, weighted_qp's damping; mink's PostureTask example uses cost 1e-3)",
            low=0.0,
        ),
        Param(
            "base",
            4.0,
            "priority weights w_k = base^(L-1-k) of the cost levels, costs sqrt(w_k) "
            "(as weighted_qp)",
            low=1.0,
            low_open=True,
        ),
        Param(
            "joint_bounds",
            "stack",
            "bounds given to the configuration limit: 'stack' (the joint-limit objectives' "
            "hard bounds) or 'model' (the robot file's ranges)",
            type="str",
            choices=("stack", "model"),
        ),
    )


@dataclass
class Split:
    """Where each objective of ``stack.levels`` goes (cached per Stack layout).

    Attributes:
        joint_lower, joint_upper: arm column -> (level, objective) position of its bound.
        ee_position, ee_attitude: positions of the frame-task objectives, or None.
        height_lower, height_upper: positions of the camera-height objectives (pink's
            PositionBarrier), or None.
        rows: positions of the custom inequality rows.
        tasks: positions of the custom equality tasks.
        weights: (L,) level weights.
    """

    joint_lower: dict[int, tuple[int, int]] = field(default_factory=dict)
    joint_upper: dict[int, tuple[int, int]] = field(default_factory=dict)
    ee_position: tuple[int, int] | None = None
    ee_attitude: tuple[int, int] | None = None
    height_lower: tuple[int, int] | None = None
    height_upper: tuple[int, int] | None = None
    rows: list[tuple[int, int]] = field(default_factory=list)
    tasks: list[tuple[int, int]] = field(default_factory=list)
    weights: Array = field(default_factory=lambda: np.zeros(0))


def layout_key(stack: Stack) -> tuple[Any, ...]:
    """Identity of a Stack's layout for the cached split: its levels' objective names, in
    order (an objective's kind is part of what its name means; row counts may vary, the
    rows are read every tick)."""
    return (len(stack.levels), *[o.name for lv in stack.levels for o in lv.objectives])


def _unit_arm_column(o: Objective, n_arm: int) -> int | None:
    """Arm column i when the objective's Jacobian is the unit row e_i, else None."""
    row = o.jacobian[0]
    nz = np.flatnonzero(row)
    if nz.size == 1 and nz[0] < n_arm and row[nz[0]] == 1.0:
        return int(nz[0])
    return None


def split_stack(stack: Stack, base: float, *, scene: bool, position_barrier: bool = False) -> Split:
    """Assign every objective of ``stack.levels`` to a mechanism (module docstring)."""
    L = len(stack.levels)
    out = Split(weights=base ** np.arange(L - 1, -1, -1, dtype=float))
    for k, lv in enumerate(stack.levels):
        for j, o in enumerate(lv.objectives):
            pos = (k, j)
            if scene and o.kind != "equality" and o.name.startswith("joint_limit"):
                col = _unit_arm_column(o, stack.n_arm)
                if col is not None:
                    (out.joint_lower if o.kind == "lower" else out.joint_upper)[col] = pos
                    continue
            if scene and o.name == "ee_position" and o.m == 3:
                out.ee_position = pos
            elif scene and o.name == "ee_attitude" and o.m == 3:
                out.ee_attitude = pos
            elif scene and position_barrier and o.name == "camera_height_lower":
                out.height_lower = pos
            elif scene and position_barrier and o.name == "camera_height_upper":
                out.height_upper = pos
            elif o.kind == "equality":
                out.tasks.append(pos)
            else:
                out.rows.append(pos)
    return out


def objective_at(stack: Stack, pos: tuple[int, int]) -> Objective:
    return stack.levels[pos[0]].objectives[pos[1]]


def barrier_rows(stack: Stack, rows: list[tuple[int, int]]) -> tuple[Array, Array, Array]:
    """The custom inequality rows as CBF data.

    Returns:
        ``(h, J_h, gamma)``: (k,) barrier values ``sigma - bound`` (lower) or
        ``bound - sigma`` (upper), (k, n) their Jacobians with respect to y, (k,) gains;
        the condition is ``J_h y >= -gamma h``.
    """
    k = len(rows)
    h = np.empty(k)
    jac = np.empty((k, stack.n))
    gam = np.empty(k)
    for i, pos in enumerate(rows):
        o = objective_at(stack, pos)
        sign = 1.0 if o.kind == "lower" else -1.0
        h[i] = sign * (float(o.value[0]) - o.bound)
        jac[i] = sign * o.jacobian[0]
        gam[i] = o.gain
    return h, jac, gam


def all_sane(*arrays: Array) -> bool:
    """True when every entry is finite and below ``ABSURD`` in magnitude."""
    for a in arrays:
        if a.size and not bool(np.abs(a).max() < ABSURD):  # NaN compares False
            return False
    return True


def joint_bounds_from_stack(
    stack: Stack, split: Split, lower: Array, upper: Array
) -> tuple[Array, Array]:
    """(n_arm,) bounds: the joint-limit objectives' hard bounds where present, else the
    given (model) ranges."""
    lo = np.array(lower, dtype=float)
    up = np.array(upper, dtype=float)
    for col, pos in split.joint_lower.items():
        lo[col] = objective_at(stack, pos).bound
    for col, pos in split.joint_upper.items():
        up[col] = objective_at(stack, pos).bound
    return lo, up


def task_gain(gamma: float, dt: float) -> float:
    """The libraries' per-step task gain alpha = gamma dt, clipped to their range [0, 1]."""
    return min(1.0, max(0.0, gamma * dt)) if math.isfinite(gamma * dt) else 1.0


TaskRow = tuple[Array, Array, float, float]
"""A custom equality task's numbers: (error ``s - bound``, Jacobian, gain gamma, weight)."""


def custom_rows(stack: Stack, split: Split) -> tuple[Array, Array, Array, list[TaskRow]] | None:
    """The custom barrier rows (:func:`barrier_rows`) and custom task rows of this tick, or
    None when any of their entries is non-finite or absurd (checked before any solver call)."""
    h, jac, gam = barrier_rows(stack, split.rows)
    task_rows: list[TaskRow] = []
    for pos in split.tasks:
        o = objective_at(stack, pos)
        task_rows.append((o.value - o.bound, o.jacobian, o.gain, split.weights[pos[0]]))
    if not all_sane(h, jac, gam, *(a for r in task_rows for a in r[:2])):
        return None
    return h, jac, gam, task_rows


def set_task_rows(row_tasks: list[Any], task_rows: list[TaskRow], P: Array, dt: float) -> None:
    """Hand each custom task its row of this tick, mapped to the library's tangent by ``P``,
    with cost ``sqrt(w)`` and gain :func:`task_gain`."""
    for task, (err, jrow, gamma, w) in zip(row_tasks, task_rows, strict=True):
        task.set_row(err, jrow @ P, math.sqrt(w), task_gain(gamma, dt))


def frame_task_costs(split: Split) -> tuple[tuple[int, int] | None, float, float]:
    """(lead objective whose gain drives the frame task, position cost, orientation cost):
    the costs are ``sqrt(w)`` of the ``ee_position`` / ``ee_attitude`` levels, 0 when absent;
    the lead is ``ee_position`` when present, else ``ee_attitude`` (None: no frame task)."""
    lead = split.ee_position if split.ee_position is not None else split.ee_attitude
    w = split.weights
    pos_cost = math.sqrt(w[split.ee_position[0]]) if split.ee_position else 0.0
    att_cost = math.sqrt(w[split.ee_attitude[0]]) if split.ee_attitude else 0.0
    return lead, pos_cost, att_cost


def changed_joint_bounds(
    st: dict[str, Any], stack: Stack, split: Split
) -> tuple[Array, Array] | None:
    """The Stack's joint bounds (:func:`joint_bounds_from_stack` over ``st["model_bounds"]``)
    when they differ from the ones last given to the library (``st["bounds"]``, updated),
    else None."""
    lo, up = joint_bounds_from_stack(stack, split, *st["model_bounds"])
    old = st["bounds"]
    if old is not None and np.array_equal(old[0], lo) and np.array_equal(old[1], up):
        return None
    st["bounds"] = (lo, up)
    return lo, up


FAMILY = "IK library (weighted QP)"
"""Family of the methods that run an IK library."""

TAGS: tuple[str, ...] = ("compared", "continuity")
"""Selection tags of every peer method (both in the comparison and the rate sweep)."""

PM = TypeVar("PM", bound=type[Method])


def register_peer(name: str, *, library: str, description: str) -> Callable[[PM], PM]:
    """``register_method`` with what the peer methods share: family, requirement, tags."""
    return register_method(
        name, family=FAMILY, description=description, requires=(library,), tags=TAGS
    )


DAMPED_COST = 0.1
"""DampingTask cost of ``pink.damped`` and ``mink.damped``: the smallest of the sweep 1e-3,
1e-2, 1e-1, 0.3 (paper_sim, 30 s) with no qdot step above 0.5 rad/s after the start (weight
1e-2 on qdot). With the default 1e-3 (weight 1e-6, the cost of mink's PostureTask example)
the arm's redundant direction is nearly free and the solution jumps between the two faces of
the velocity box (steps of 2 v_max, hundreds of them)."""

DAMPED_DESCRIPTION = (
    f"with DampingTask cost {DAMPED_COST:g} on the arm (the regularization that removes "
    "the velocity-box chattering, from a documented sweep)"
)


def damped_params(params: tuple[Param, ...]) -> tuple[Param, ...]:
    """``params`` with ``damping_cost`` defaulting to :data:`DAMPED_COST`."""
    return tuple(q.with_default(DAMPED_COST) if q.name == "damping_cost" else q for q in params)


class PeerMethod(Method):
    """The frame of a method running an IK library: a state built per Stack layout
    (untimed, rebuilt when the layout changes) and the shared end of a solve.

    Subclasses set ``LIBRARY`` and implement ``_build(stack) -> state`` (a dict holding at
    least ``"key"``, :func:`state_key` of the Stack it was built for).
    """

    LIBRARY: ClassVar[str] = ""

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._state: dict[str, Any] | None = None

    # ------------------------------------------------------------------ build (untimed)
    def setup(self, stack: Stack) -> None:
        self._state = self._build(stack)

    def _build(self, stack: Stack) -> dict[str, Any]:
        raise NotImplementedError

    def _current_state(self, stack: Stack) -> dict[str, Any]:
        """The state for ``stack``'s layout, rebuilt when it changed."""
        st = self._state
        if st is None or st["key"] != state_key(stack):
            st = self._state = self._build(stack)
        return st

    # ------------------------------------------------------------------ solve (timed)
    def _command(self, y: Array, stack: Stack, diag: dict[str, float]) -> Command:
        """The Command of the library's answer ``y``, or a failure when it is non-finite."""
        if not np.isfinite(y).all():
            return Command.failure(stack, f"{self.LIBRARY}.solve_ik returned non-finite velocities")
        return Command.from_y(y, stack.n_arm, diag)


def state_key(stack: Stack) -> tuple[Any, ...]:
    """What a peer method's built state depends on: layout, scene or not, arm columns."""
    return (layout_key(stack), stack.scene is not None, stack.n_arm)
