"""The cost curves of ``python -m bench perf --sections cost`` and the calibration probe.

Median solve time of every method on synthetic stacks with the paper's structure
(:func:`scaled_specs`), growing the number of levels and of columns, with the fitted growth
exponents and each failed point's reason; :mod:`bench.perf` runs and prints them. The
calibration probe (a fixed numpy workload) is shared with perf's other sections.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bench import registry
from bench.contract import Command, Method, Stack
from bench.testing import LevelSpec, random_stack


def calibration_probe(repeats: int = 2000) -> float:
    """Median time [us] of a fixed small workload (11x11 matmul + solve) on this host."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((11, 11)) + 11 * np.eye(11)
    b = rng.standard_normal(11)
    times = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter_ns()
        np.linalg.solve(a @ a.T, b)
        times[k] = time.perf_counter_ns() - t0
    return float(np.median(times) / 1e3)


def _raised(exc: Exception) -> str:
    """A method's exception as a perf failure reason (one line)."""
    return f"raised {type(exc).__name__}: {' '.join(str(exc).split())}"


def scaled_specs(levels: int, n_arm: int) -> list[LevelSpec]:
    """The paper's structure grown to ``levels`` levels over ``n_arm`` arm columns.

    The joint limits of every arm joint (2 n_arm rows, rank n_arm) on top; then scalar
    inequalities alternating between vehicle and arm objectives (as the camera,
    manipulability and elbow levels); then the end-effector position and attitude (3 + 3
    rows) and the vehicle-motion level (4 rows) last, as in section 4.5.
    """
    if levels < 4:
        raise ValueError(
            f"levels must be >= 4 (limits, ee position, ee attitude, vehicle), got {levels}"
        )
    middle = [
        LevelSpec(rows=1, kind=("upper", "lower")[i % 2], columns=("vehicle", "arm")[i % 2])
        for i in range(levels - 4)
    ]
    return [
        LevelSpec(rows=2 * n_arm, rank=n_arm, kind="mixed", columns="arm"),
        *middle,
        LevelSpec(rows=3, kind="equality"),
        LevelSpec(rows=3, kind="equality"),
        LevelSpec(rows=4, kind="equality", columns="vehicle"),
    ]


COST_LEVELS = (5, 10, 20, 40)
COST_COLUMNS = (11, 20, 40)
"""Problem sizes of the cost curves: levels at 11 columns, columns at 10 levels (a 4-DOF
vehicle with 7, 16 and 36 arm joints: one to about five arms)."""


def _fit(sizes: Sequence[float], times: Sequence[float]) -> float:
    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(times, float))
    ok = np.isfinite(y)
    return float(np.polyfit(x[ok], y[ok], 1)[0]) if ok.sum() >= 2 else float("nan")


COST_BUDGET_S = 0.5
"""Timed wall per (method, size) point of the cost curves: a point's repeats are cut to fit
it (never below :data:`COST_MIN_REPEATS`; a first call longer than the budget for those is
the point itself, one repeat), so that the slowest methods at 40 levels cost one solve, not
minutes (weighted_qp's slack form ran over 10 minutes per variant at 20 fixed repeats). Each
point's repeat count is recorded beside its median."""

COST_MIN_REPEATS = 5


COST_ROUNDS = 10
"""A method's points are timed in this many interleaved rounds, each point a block of its
calls per round, so that a slow phase of the host (seconds long here) falls on every size
alike: timed one point after the other, `simetti`'s 40-level point once read 269 us
against 395 us at 20 levels (docs/decisions.md, "Cost curves timed in rounds")."""

Point = tuple[float, int, str]
"""A cost point: median solve time [us] (NaN when the last solve failed), the calls timed
and the failed solve's reason ("" when it solved)."""


def _cost_point(stack: Stack, name: str, repeats: int) -> Point:
    """One cost point (:func:`_cost_points` of one stack)."""
    return _cost_points([stack], name, repeats)[0]


def _cost_points(stacks: Sequence[Stack], name: str, repeats: int) -> list[Point]:
    """The cost points of one method on ``stacks``: each its own instance, its repeats cut to
    :data:`COST_BUDGET_S` (at least :data:`COST_MIN_REPEATS`), timed in
    :data:`COST_ROUNDS` interleaved rounds. A first call over ``COST_BUDGET_S *
    COST_MIN_REPEATS`` is its point (1 repeat: weighted_qp's slack form at 40 levels once
    took over 2 minutes a solve); a method that raises fails that point with the exception
    as its reason, and the other points go on."""
    out: list[Point | _Timing] = []
    for stack in stacks:
        try:
            out.append(_start_point(stack, name, repeats))
        except Exception as exc:  # a method that raises: its point failed, the others go on
            out.append((float("nan"), 0, _raised(exc)))
    clock = time.perf_counter_ns
    for r in range(COST_ROUNDS):
        for j, p in enumerate(out):
            if isinstance(p, tuple):  # settled: over budget, or failed
                continue
            try:
                for k in p.blocks[r]:
                    t0 = clock()
                    p.cmd = p.method.solve(p.stack)
                    p.times[k] = clock() - t0
            except Exception as exc:
                out[j] = (float("nan"), 0, _raised(exc))
    return [p if isinstance(p, tuple) else p.point() for p in out]


@dataclass
class _Timing:
    """A cost point being timed: its instance and stack, the last Command, the calls' times
    [ns] and the indices of the calls of each round (even blocks, the larger first)."""

    method: Method
    stack: Stack
    cmd: Command
    times: np.ndarray

    def __post_init__(self) -> None:
        self.blocks = np.array_split(np.arange(len(self.times)), COST_ROUNDS)

    def point(self) -> Point:
        t = float(np.median(self.times) / 1e3) if self.cmd.ok else float("nan")
        return t, len(self.times), _reason(self.cmd)


def _start_point(stack: Stack, name: str, repeats: int) -> Point | _Timing:
    """A new instance's first call (caches, warm starts) and a second to size the repeats:
    the point itself when the first call is over budget, else the point to time."""
    m = registry.resolve_method(name).make()
    m.setup(stack)
    t0 = time.perf_counter()
    cmd = m.solve(stack)
    first = time.perf_counter() - t0
    if first > COST_BUDGET_S * COST_MIN_REPEATS:
        return (first * 1e6 if cmd.ok else float("nan")), 1, _reason(cmd)
    t0 = time.perf_counter()
    cmd = m.solve(stack)
    single = time.perf_counter() - t0
    reps = int(min(repeats, max(COST_MIN_REPEATS, COST_BUDGET_S / max(single, 1e-9))))
    return _Timing(m, stack, cmd, np.empty(reps))


def _reason(cmd: Command) -> str:
    """A failed Command's reason in one line ("" when it solved)."""
    return "" if cmd.ok else " ".join((cmd.reason or "failed without a reason").split())


def cost_curves(names: Sequence[str], repeats: int = 200) -> dict[str, Any]:
    """Median solve time [us] of every method against the number of levels and of columns,
    on synthetic stacks with the paper's structure, and the fitted growth exponents.

    Each point takes ``repeats`` timed calls, or fewer to fit :data:`COST_BUDGET_S` (at
    least :data:`COST_MIN_REPEATS`); ``levels_repeats`` / ``columns_repeats`` record them.
    A method's seven points are timed together, in :data:`COST_ROUNDS` interleaved rounds.
    """
    rng = np.random.default_rng(0)
    by_levels = {L: random_stack(rng, scaled_specs(L, 7), n_arm=7) for L in COST_LEVELS}
    by_cols = {n: random_stack(rng, scaled_specs(10, n - 4), n_arm=n - 4) for n in COST_COLUMNS}
    out: dict[str, Any] = {
        "levels": list(COST_LEVELS),
        "columns": list(COST_COLUMNS),
        "budget_s": COST_BUDGET_S,
        "calibration_us": calibration_probe(),
        "methods": {},
    }
    stacks = [*by_levels.values(), *by_cols.values()]
    for name in names:
        row: dict[str, Any] = {}
        every = _cost_points(stacks, name, repeats)
        for key, points in (
            ("levels", every[: len(by_levels)]),
            ("columns", every[len(by_levels) :]),
        ):
            row[f"{key}_us"] = [t for t, _, _ in points]
            row[f"{key}_repeats"] = [k for _, k, _ in points]
            row[f"{key}_reasons"] = [why for _, _, why in points]
        row["levels_exponent"] = _fit(COST_LEVELS, row["levels_us"])
        row["columns_exponent"] = _fit(COST_COLUMNS, row["columns_us"])
        out["methods"][name] = row
    return out


def format_cost_table(cc: dict[str, Any]) -> str:
    lv = " ".join(f"{L:>7}L" for L in cc["levels"])
    cols = " ".join(f"{n:>7}c" for n in cc["columns"])
    lines = [f"{'method':<24} {lv} {'exp':>5}  {cols} {'exp':>5}   [median us]"]
    for name, r in sorted(cc["methods"].items(), key=lambda kv: kv[1]["levels_us"][0]):
        a = " ".join(f"{t:>8.1f}" for t in r["levels_us"])
        b = " ".join(f"{t:>8.1f}" for t in r["columns_us"])
        lines.append(
            f"{name:<24} {a} {r['levels_exponent']:>5.2f}  {b} {r['columns_exponent']:>5.2f}"
        )
    failed = cost_failures(cc)
    if failed:
        lines.append("failed points (nan above):")
        lines += [f"  {name} at {size}: {why}" for name, size, why in failed]
    return "\n".join(lines)


def cost_failures(cc: dict[str, Any]) -> list[tuple[str, str, str]]:
    """``(method, size, reason)`` of every failed cost point ("20 levels", "40 columns"),
    in method order; points recorded before reasons were (no ``*_reasons`` key) say so."""
    out = []
    for name, r in sorted(cc["methods"].items()):
        for key in ("levels", "columns"):
            reasons = r.get(f"{key}_reasons") or [""] * len(cc[key])
            for size, t, why in zip(cc[key], r[f"{key}_us"], reasons, strict=True):
                if not math.isfinite(t):
                    out.append((name, f"{size} {key}", why or "reason not recorded"))
    return out
