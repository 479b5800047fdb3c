"""Jump anatomy and the open-loop Lipschitz ratio: the mechanism behind a command step.

A large step of the commanded joint rates can come from the law itself (an active set that
switches, an activation bound crossed, a solver's warm start, a fallback) or from the closed
loop (the 10 Hz vehicle update, a vision sample). During a run, :class:`JumpRecorder` keeps
the ``keep`` largest qdot steps with the two Stacks and commands around each; after the run
:func:`anatomy` explains each one:

- when, which joint, whether it is a vehicle tick;
- which objectives changed their *band status* between the two ticks (``inactive``: outside
  its activation band; ``band``: inside it; ``past``: past the hard bound), which is what
  an activation function, an active set or a switching rule reacts to;
- the method's diagnostics that changed most (activations, active-set sizes), and whether a
  fallback or retry diagnostic was nonzero;
- the residual of every level before and after (``Oracle.residuals``, the formulation shared
  with the fidelity oracle), so a step that moves a lower level only is told from one that
  trades a higher level;
- the open-loop Lipschitz ratio of the step (:func:`lipschitz_ratio`).

The Lipschitz ratio is rate-free: the Stack is moved along its own recorded time derivative,
``s(tau) = s_k + tau (s_{k+1} - s_k)`` for tau in [0, 1], and a *fresh* method instance
(no warm start, no history) solves each of ``n + 1`` equally spaced points. The ratio is
``max_i ||y(tau_{i+1}) - y(tau_i)|| / (||s_{k+1} - s_k|| / n)``, with ``||.||`` the Euclidean
norm of y [rad/s, m/s] and of the stacked values and Jacobians. For a law that is Lipschitz
in its data the ratio converges as n grows; for a discontinuous one it grows like n. The
growth exponent ``log(L(n_fine) / L(n_coarse)) / log(n_fine / n_coarse)`` is therefore
about 0 for a continuous law and about 1 for a jump of the solver itself, whatever the
control rate, which separates solver non-smoothness from closed-loop effects.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.contract import Array, Command, Level, Method, Objective, Oracle, Stack

ANATOMY_KEEP = 3
"""Largest steps explained per run."""
LIPSCHITZ_COARSE = 4
LIPSCHITZ_FINE = 16
"""Subdivisions of the step's Stack segment for the coarse and fine Lipschitz ratios."""
FALLBACK_KEYS = ("fallback", "retry", "cold_resolve")
"""Diagnostic names (substrings) that mark a fallback, retry or re-solve."""


def band_status(o: Objective) -> str:
    """``inactive``, ``band`` or ``past`` (equalities: ``equality``)."""
    if o.kind == "equality":
        return "equality"
    x = float(o.value[0])
    if o.kind == "lower":
        return "past" if x < o.bound else ("band" if x < o.bound + o.band else "inactive")
    return "past" if x > o.bound else ("band" if x > o.bound - o.band else "inactive")


@dataclass(order=True)
class _Step:
    size: float
    tick: int
    data: dict[str, Any] = field(compare=False)


class JumpRecorder:
    """Keeps the ``keep`` largest qdot steps of a run with their Stacks and commands."""

    def __init__(self, keep: int = ANATOMY_KEEP) -> None:
        self.keep = keep
        self.heap: list[_Step] = []
        self.initial_step = 0.0
        self._prev: tuple[Stack, Command, list[float]] | None = None  # with qdot's floats

    def add(self, tick: int, stack: Stack, cmd: Command) -> None:
        """Record one tick (after the command passed its checks)."""
        # a few Python floats: cheaper than numpy calls on (7,) arrays, the same numbers
        q1 = np.asarray(cmd.qdot, dtype=float).tolist()
        if self._prev is None:
            self.initial_step = max(map(abs, q1)) if q1 else 0.0
        else:
            s0, c0, q0 = self._prev
            d = [abs(a - b) for a, b in zip(q1, q0, strict=True)]
            size = max(d) if d else 0.0
            if len(self.heap) < self.keep or size > self.heap[0].size:
                item = _Step(size, tick, {"s0": s0, "c0": c0, "s1": stack, "c1": cmd})
                item.data["joint"] = d.index(size) + 1 if d else 0
                if len(self.heap) < self.keep:
                    heapq.heappush(self.heap, item)
                else:
                    heapq.heapreplace(self.heap, item)
        self._prev = (stack, cmd, q1)

    def largest(self) -> list[_Step]:
        return sorted(self.heap, reverse=True)


def _flatten(stack: Stack) -> Array:
    parts = [np.concatenate([o.value, o.jacobian.ravel()]) for o in stack.objectives()]
    parts += [np.asarray(stack.v_measured), np.asarray(stack.v_held)]
    return np.concatenate(parts)


def _same_structure(a: Stack, b: Stack) -> bool:
    oa, ob = a.objectives(), b.objectives()
    return len(oa) == len(ob) and all(
        x.name == y.name and x.kind == y.kind and x.jacobian.shape == y.jacobian.shape
        for x, y in zip(oa, ob, strict=True)
    )


def interpolate(a: Stack, b: Stack, tau: float) -> Stack:
    """The Stack ``a + tau (b - a)`` (same structure; objectives' constants from ``b``)."""
    memo: dict[int, Objective] = {}
    pairs = dict(zip(map(id, b.objectives()), a.objectives(), strict=True))

    def obj(ob: Objective) -> Objective:
        if id(ob) not in memo:
            oa = pairs[id(ob)]
            memo[id(ob)] = Objective(
                name=ob.name,
                kind=ob.kind,
                value=oa.value + tau * (ob.value - oa.value),
                jacobian=oa.jacobian + tau * (ob.jacobian - oa.jacobian),
                bound=ob.bound,
                band=ob.band,
                gain=ob.gain,
                unit=ob.unit,
            )
        return memo[id(ob)]

    def levels(lvs: tuple[Level, ...] | None) -> tuple[Level, ...] | None:
        if lvs is None:
            return None
        return tuple(Level(lv.name, tuple(obj(o) for o in lv.objectives)) for lv in lvs)

    va, vb = np.asarray(a.v_measured), np.asarray(b.v_measured)
    ha, hb = np.asarray(a.v_held), np.asarray(b.v_held)
    return Stack(
        levels=levels(b.levels) or (),
        n_arm=b.n_arm,
        n_vehicle=b.n_vehicle,
        dt=b.dt,
        vehicle_tick=b.vehicle_tick,
        v_measured=va + tau * (vb - va),
        v_held=ha + tau * (hb - ha),
        time=a.time + tau * (b.time - a.time),
        arm_levels=levels(b.arm_levels),
        vehicle_levels=levels(b.vehicle_levels),
        scene=b.scene,
        in_action=b.in_action,
        validate=False,  # a convex combination of two checked Stacks
    )


def lipschitz_ratio(make: Callable[[], Method], a: Stack, b: Stack, n: int) -> tuple[float, bool]:
    """Largest ``||dy|| / ||ds||`` over ``n`` equal sub-steps from ``a`` to ``b``.

    Each point is solved by a fresh instance (``make()``), so warm starts and history do not
    enter. Returns (ratio [units of y per unit of the Stack's data], all solves ok); NaN when
    the Stacks differ in structure or coincide.
    """
    if not _same_structure(a, b):
        return math.nan, True
    ds = float(np.linalg.norm(_flatten(b) - _flatten(a)))
    if not ds > 0.0:
        return math.nan, True
    ys = []
    ok = True
    for i in range(n + 1):
        s = interpolate(a, b, i / n)
        m = make()
        m.setup(s)
        cmd = m.solve(s)
        ok = ok and cmd.ok
        ys.append(cmd.y)
    steps = np.linalg.norm(np.diff(np.array(ys), axis=0), axis=1)
    return float(steps.max() / (ds / n)), ok


def _status_changes(s0: Stack, s1: Stack) -> list[str]:
    before = {o.name: band_status(o) for o in s0.objectives()}
    out = []
    for o in s1.objectives():
        b, a = before.get(o.name, "absent"), band_status(o)
        if a != b:
            out.append(f"{o.name}: {b}->{a}")
    out += [
        f"{n}: {s}->absent" for n, s in before.items() if n not in {o.name for o in s1.objectives()}
    ]
    return out


def _diag_changes(c0: Command, c1: Command, top: int = 3) -> tuple[list[str], list[str]]:
    keys = sorted(set(c0.diagnostics) | set(c1.diagnostics))
    deltas = []
    for k in keys:
        x0, x1 = float(c0.diagnostics.get(k, math.nan)), float(c1.diagnostics.get(k, math.nan))
        if math.isfinite(x0) and math.isfinite(x1) and x0 != x1:
            deltas.append((abs(x1 - x0), f"{k}: {x0:.3g}->{x1:.3g}"))
    deltas.sort(reverse=True)
    fallback = [
        f"{k}={float(c1.diagnostics[k]):g}"
        for k in c1.diagnostics
        if any(f in k for f in FALLBACK_KEYS) and float(c1.diagnostics[k]) != 0.0
    ]
    return [d for _, d in deltas[:top]], fallback


def anatomy(
    rec: JumpRecorder, make: Callable[[], Method], oracle: Oracle | None
) -> list[dict[str, Any]]:
    """The explanation of each recorded step (see the module docstring), largest first."""
    out = []
    for step in rec.largest():
        d = step.data
        s0, s1, c0, c1 = d["s0"], d["s1"], d["c0"], d["c1"]
        changed, fallback = _diag_changes(c0, c1)
        entry: dict[str, Any] = {
            "time": float(s1.time),
            "step_qdot": step.size,
            "joint": f"q{d['joint']}",
            "vehicle_tick": bool(s1.vehicle_tick),
            "status_changes": _status_changes(s0, s1),
            "diagnostics_changed": changed,
            "fallback": fallback,
        }
        if oracle is not None:
            entry["residual_before"] = _residuals(oracle, s0, c0.y)
            entry["residual_after"] = _residuals(oracle, s1, c1.y)
        fine, ok_f = lipschitz_ratio(make, s0, s1, LIPSCHITZ_FINE)
        coarse, ok_c = lipschitz_ratio(make, s0, s1, LIPSCHITZ_COARSE)
        entry["lipschitz"] = fine
        entry["lipschitz_growth"] = (
            math.log(fine / coarse) / math.log(LIPSCHITZ_FINE / LIPSCHITZ_COARSE)
            if coarse > 0 and fine > 0
            else math.nan
        )
        entry["lipschitz_solves_ok"] = ok_f and ok_c
        out.append(entry)
    return out


def _residuals(oracle: Oracle, stack: Stack, y: Array) -> dict[str, float]:
    res = oracle.residuals(stack, y)
    return {lv.name: float(r) for lv, r in zip(stack.levels, res, strict=True)}


def summary(entries: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Row metrics of a run's anatomy: the Lipschitz ratio and growth at its largest step."""
    if not entries:
        return {"lipschitz_max": math.nan, "lipschitz_growth": math.nan}
    lips = [float(e["lipschitz"]) for e in entries if math.isfinite(float(e["lipschitz"]))]
    grows = [float(e["lipschitz_growth"]) for e in entries]
    return {
        "lipschitz_max": max(lips) if lips else math.nan,
        "lipschitz_growth": float(grows[0]),
    }
