"""Per-row terms of the iCAT recursion: activations, reference rates, objective scaling, and
the task-transition factors a_p.

Activation of a level (Simetti & Casalino 2016, section 3; tpik ``src/ActionManager.cpp``,
``src/PriorityLevel.cpp``): ``A = a_p A_int`` (tpik also multiplies an external activation,
always 1 here), diagonal, one entry per row:

* ``A_int`` (the "internal" activation of an inequality row; tpik ``src/ReactiveTask.cpp``
  with ``rml`` ``IncreasingBellShapedFunction``/``DecreasingBellShapedFunction``): a raised
  cosine, 1 at and past the hard bound, 0 beyond the activation band, ``(1 + cos(pi t)) / 2``
  in between, with t the normalized position in the band (``t = (sigma - bound) / band`` for a
  lower objective, ``(bound - sigma) / band`` for an upper one). This is the 2014 paper's
  activation of eq. (19) with the shape ``"cosine"`` of :mod:`methods._activation`; equality
  rows have ``A_int = 1``.
* ``a_p`` (task transitions, section 4 of the 2016 paper): a bell in time over T (tpik's
  default 500 ms) when an action change inserts or removes the objective
  (:class:`TransitionTracker`); 1 when the Stack carries no actions.

Reference rate (tpik ``ReactiveTask``): ``xdot = gain (xbar - x)`` where A > 0, with xbar the
far end of the activation band (``bound + band`` for a lower objective, ``bound - band`` for
an upper one): the 2014 paper's eq. (16) with sigma_o the activation start and the one-sided
cut beta (inactive where A > 0). Zeroed vectors (end-effector errors, vehicle motion) use
``-gain s`` (2014 eqs. 18, 43). The values are the 2014 method's, written here again so that
this package does not depend on the restructuring of the shared modules.

Objective scaling (ours, as in :mod:`methods._pinv` for the 2014 method): before the
recursion each objective's rows and reference rates are divided by
``c_o = max(||J_o||_2, floor)``. Without regularization (A in {0, 1}, lambda = 0) the solution
is unchanged; with it, the thresholds of the singular-value damping act relative to each
objective's own sensitivity instead of in its unit (a manipulability gradient of norm 0.1 and
an elbow-angle row of norm 2.7 rad/m are damped alike). ``row_scaling="none"`` gives the raw
rows, as tpik uses them (the authors tune th and lambda per priority level instead).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from bench.contract import Level, Objective
from methods.icat.regpinv import bell_increasing

Array = NDArray[np.float64]

ROW_SCALINGS: tuple[str, ...] = ("spectral", "none")
ROW_SCALING_CODES: dict[str, int] = {"spectral": 0, "none": 1}


def compute_activation(kind: str, value: float, bound: float, band: float) -> float:
    """Internal activation A_int of one scalar row (module docstring) [1]."""
    if kind == "equality":
        return 1.0
    t = (value - bound) / band if kind == "lower" else (bound - value) / band
    if t <= 0.0:
        return 1.0
    if t >= 1.0:
        return 0.0
    return 0.5 * (1.0 + math.cos(math.pi * t))


def compute_reference(kind: str, value: float, bound: float, band: float, gain: float) -> float:
    """Reference rate of one scalar row [unit/s] (module docstring; 2014 eq. 16)."""
    if kind == "equality":
        return -gain * (value - bound)
    if kind == "lower":
        return gain * max(0.0, bound + band - value)
    return -gain * max(0.0, value - (bound - band))


def compute_scale(jacobian: Array, row_scaling: str = "spectral", floor: float = 1e-3) -> float:
    """Objective scale c_o = max(||J_o||_2, floor), or 1 for ``"none"``."""
    if row_scaling == "none":
        return 1.0
    j = np.asarray(jacobian, dtype=float)
    if j.shape[0] == 1:
        norm = math.sqrt(float(np.sum(j * j)))
    else:
        norm = math.sqrt(max(float(np.linalg.eigvalsh(j @ j.T)[-1]), 0.0))
    return max(norm, floor)


class LevelRows(NamedTuple):
    """One level as the numpy reference recursion consumes it.

    Attributes:
        jacobian: (m, n) rows J_k (each objective's divided by its scale c_o).
        activation: (m,) A = a_p A_int.
        reference: (m,) reference rates xdot_k (divided by c_o) [unit/s].
    """

    jacobian: Array
    activation: Array
    reference: Array


def compute_level_rows(
    levels: Sequence[Level],
    a_p: Mapping[str, float] | None = None,
    row_scaling: str = "spectral",
    scale_floor: float = 1e-3,
) -> tuple[list[LevelRows], dict[str, float]]:
    """Rows, activations and reference rates of every level (numpy reference).

    Args:
        levels: highest priority first.
        a_p: objective name -> transition factor (missing names: 1); None for all 1.
        row_scaling: one of :data:`ROW_SCALINGS`.
        scale_floor: floor of c_o.

    Returns:
        The levels' rows, and ``{"alpha/<name>": A_int}`` for every inequality objective.
    """
    out: list[LevelRows] = []
    alphas: dict[str, float] = {}
    for lv in levels:
        jacs, act, ref = [], [], []
        for o in lv.objectives:
            c = compute_scale(o.jacobian, row_scaling, scale_floor)
            ap = 1.0 if a_p is None else float(a_p.get(o.name, 1.0))
            jacs.append(o.jacobian / c)
            for v in o.value:
                act.append(ap * compute_activation(o.kind, float(v), o.bound, o.band))
                ref.append(compute_reference(o.kind, float(v), o.bound, o.band, o.gain) / c)
            if o.is_inequality:
                alphas[f"alpha/{o.name}"] = compute_activation(
                    o.kind, float(o.value[0]), o.bound, o.band
                )
        out.append(LevelRows(np.vstack(jacs), np.array(act), np.array(ref)))
    return out, alphas


class _Ramp(NamedTuple):
    target: bool  # in the current action
    start: float  # time the ramp started [s]
    a0: float  # a_p when it started


class TransitionTracker:
    """Task-transition factors a_p from ``Stack.in_action`` (2016 paper, section 4; tpik
    ``ActionManager::ComputeActionTransitionActivation``).

    tpik gives each priority level ``a_p = 1`` when it is in the old and the new action,
    ``IncBell(0, T, t - t_switch)`` when it enters, ``DecBell(0, T, t - t_switch)`` when it
    leaves, 0 otherwise. Here the factor is per objective (``Stack.in_action`` names
    objectives; a level whose objectives share one flag gets tpik's per-level factor):

    * an objective whose flag turns True, or that appears in the Stack after the first tick
      with the flag True, ramps ``a_p`` up to 1 over T;
    * one whose flag turns False ramps down to 0 over T; at 0 its rows are dropped (they
      contribute nothing, ``iCAT::ComputeYSingleLevel``'s ``A.isZero()`` branch);
    * names missing from ``in_action`` count as True (in every action);
    * at the first tick of a run (and when time goes backwards: a new run) the objectives in
      force start at 1, the others at 0: the run starts in its first action, not in a
      transition from an empty one (tpik starts from an empty ``DEFAULT_ACTION``);
    * a flag that changes again during a ramp starts the new ramp from the current value
      (ours: tpik restarts the bell from 0 or 1, a jump), so a_p stays continuous in time;
    * ``in_action=None``: every a_p is 1.

    The shape is rml's ``IncreasingBellShapedFunction``: ``a_p = a0 + (target - a0) b`` with
    ``b = 0.5 (1 - cos(pi (t - t_switch) / T))`` for ``0 <= t - t_switch <= T``; T = 0 switches
    at once (tpik's ``transition = false``).
    """

    def __init__(self, duration: float = 0.5) -> None:
        self.duration = float(duration)
        self._ramps: dict[str, _Ramp] = {}
        self._last_time: float | None = None

    def reset(self) -> None:
        """Forget every objective (a new run)."""
        self._ramps.clear()
        self._last_time = None

    def _value(self, r: _Ramp, time: float) -> float:
        goal = 1.0 if r.target else 0.0
        if self.duration <= 0.0:
            return goal
        b = bell_increasing((time - r.start) / self.duration)
        return r.a0 + (goal - r.a0) * b

    def compute(
        self, names: Sequence[str], in_action: Mapping[str, bool] | None, time: float
    ) -> dict[str, float]:
        """a_p of each objective at ``time`` [s]; updates the ramps (call once per tick)."""
        if in_action is None:
            self._last_time = time
            return dict.fromkeys(names, 1.0)
        first = self._last_time is None or time < self._last_time
        if first:
            self._ramps.clear()
        self._last_time = time
        ramps = self._ramps
        out: dict[str, float] = {}
        for name in names:
            flag = bool(in_action.get(name, True))
            r = ramps.get(name)
            if r is None:
                start = 1.0 if (first and flag) else 0.0
                r = _Ramp(flag, -math.inf if first else time, start)
                ramps[name] = r
            elif r.target != flag:
                r = _Ramp(flag, time, self._value(r, time))
                ramps[name] = r
            out[name] = self._value(r, time)
        if len(ramps) != len(out):  # objectives that left the Stack are forgotten
            for gone in [k for k in ramps if k not in out]:
                del ramps[gone]
        return out


def objective_names(levels: Sequence[Level]) -> list[str]:
    """Names of the objectives of ``levels``, in order, without repeats."""
    return list(dict.fromkeys(o.name for lv in levels for o in lv.objectives))


def find_objective(levels: Sequence[Level], name: str) -> Objective | None:
    """The objective called ``name`` in ``levels`` (tests and diagnostics)."""
    for lv in levels:
        for o in lv.objectives:
            if o.name == name:
                return o
    return None
